"""The ``veil`` command line.

Each area of the library adds its subcommands from a module of this package (listed in
``_COMMAND_MODULES``); heavy imports happen inside the commands so ``veil --help`` is fast.
Errors the user can fix (:class:`veil.VeilError`, missing files, bad options) end the
program with one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import importlib
import sys

import click

from .. import __version__
from .._errors import VeilError

# Modules that define click commands and a ``register(group)`` function.
_COMMAND_MODULES: list[str] = ["demo", "report", "batch", "weather", "media", "recognition"]

EPILOG = """\b
Examples:
  veil demo                       # the main job on embedded data
  veil simulate weather in.png out.png --T 2 --q 0.85
  veil describe *.png --format csv > features.csv
"""


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
             epilog=EPILOG)
@click.version_option(__version__, prog_name="veil")
def cli() -> None:
    """veil — vision through participating media (fog, haze, glow, water, glass, lens)."""


for _name in _COMMAND_MODULES:
    importlib.import_module(f"{__name__}.{_name}").register(cli)


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the CLI, turning user errors into one line."""
    try:
        cli.main(args=argv, prog_name="veil", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("veil: aborted", err=True)
        return 130
    except click.ClickException as exc:
        click.echo(f"veil: {exc.format_message()}", err=True)
        return exc.exit_code
    except VeilError as exc:
        click.echo(f"veil: error: {exc}", err=True)
        return 2
    except (OSError, MemoryError) as exc:
        click.echo(f"veil: error: {exc}", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("veil: interrupted", err=True)
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
