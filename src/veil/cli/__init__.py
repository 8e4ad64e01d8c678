"""The ``veil`` command line.

Each area of the library adds its subcommands from a module of this package (listed in
``_COMMAND_MODULES``); heavy imports happen inside the commands so ``veil --help`` is fast.
Errors the user can fix (:class:`veil.VeilError`, missing files, bad options) end the
program with one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import importlib
import logging
import re
import sys

import click

from .. import __version__
from .._errors import VeilError
from .._optional import MissingDependencyError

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


def _invoked_command(argv: list[str]) -> click.Command:
    """The (sub)command that ``argv`` runs: the deepest group member its words name."""
    command: click.Command = cli
    for word in argv:
        if not isinstance(command, click.Group):
            break
        sub = command.commands.get(word)
        if sub is not None:
            command = sub
    return command


_ASSIGNMENT = re.compile(r"(?<![-\w])([A-Za-z_][A-Za-z0-9_]*)=('[^']*'|\"[^\"]*\"|[^\s,;)]*)")
_LEADING_NAME = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?= (?:must|is|has|needs) )")


def cli_terms(message: str, command: click.Command) -> str:
    """Say a library message in the terms of ``command``'s options.

    ``use model='ggd'`` becomes ``use --model ggd``, ``q=1.5 is out of range`` becomes
    ``--q 1.5 is out of range``, ``pass overwrite=True`` becomes ``pass --overwrite``; names
    that are no option of the command (``channel_axis=``) stay as they are.
    """
    options = {p.name: p for p in command.params
               if isinstance(p, click.Option) and p.name is not None}

    def flag(name: str) -> str | None:
        opt = options.get(name)
        return None if opt is None else max(opt.opts, key=len)

    def replace(match: re.Match[str]) -> str:
        name, value = match.group(1), match.group(2)
        opt, text = options.get(name), flag(name)
        if opt is None or text is None:
            return match.group(0)
        if opt.is_flag:
            return text if value in ("True", "") else match.group(0)
        value = value.strip("'\"")
        return f"{text} {value}" if value else text

    out = _ASSIGNMENT.sub(replace, message)
    lead = _LEADING_NAME.match(out)
    if lead and flag(lead.group(1)):
        out = f"{flag(lead.group(1))}{out[lead.end():]}"
    for opt in options.values():
        text = max(opt.opts, key=len)
        out = out.replace(f"{text} ({text})", text)
        if isinstance(opt.type, click.Choice) and text in out:
            for choice in opt.type.choices:
                out = out.replace(f"'{choice}'", str(choice))
    return out


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the CLI, turning user errors into one line."""
    args = list(sys.argv[1:] if argv is None else argv)
    # tifffile logs its parse warnings on stderr before raising; the error line says it all
    logging.getLogger("tifffile").setLevel(logging.ERROR + 10)
    try:
        cli.main(args=args, prog_name="veil", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("veil: aborted", err=True)
        return 130
    except click.ClickException as exc:
        click.echo(f"veil: {exc.format_message()}", err=True)
        return exc.exit_code
    except VeilError as exc:
        message = " ".join(cli_terms(str(exc), _invoked_command(args)).split())
        click.echo(f"veil: error: {message}", err=True)
        return 2
    except MissingDependencyError as exc:
        # an optional package is missing: the message names the extra to install
        click.echo(f"veil: error: {exc}", err=True)
        return 1
    except (OSError, MemoryError) as exc:
        click.echo(f"veil: error: {exc}", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("veil: interrupted", err=True)
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
