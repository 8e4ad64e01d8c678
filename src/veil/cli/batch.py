"""``veil batch``: a job over a whole collection of images, locally or on a Dask cluster."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import click

EXAMPLES = """\b
Examples:
  veil batch simulate photos/ --out foggy/ --medium fog --workers 2   # synthetic road depth
  veil batch simulate photos/ --out foggy_50m/ --medium fog --depth 50 --workers 2
  veil batch simulate photos/ --out foggy_random/ --medium fog --depth 30 --visibility 20:200
  veil batch simulate 'photos/**/*.jpg' --out glow/ --T 2 --q 0.9
  veil batch restore foggy/ --out clear/ --medium fog --params per_image.csv
  veil batch describe list.txt --out features/ --family central

\b
INPUTS: a folder (recursive), a quoted glob, a list file (one path per line) or image
files. A value LO:HI (e.g. --visibility 20:200) is drawn uniformly per image with a seed
from (--seed, the image's relative path): the same whatever the scheduling. --params CSV:
a 'path' column plus one column per parameter, overriding the options per image.
Results go to --out with the inputs' relative paths, plus manifest.jsonl (input, output,
parameters, sha256, status, error, seconds); describe writes features.parquet. A re-run
skips images already done and verified; failed images are listed and the exit status
is non-zero when any failed. One run at a time per --out (a lock, taken over when the run
that left it is gone); results of another job or other parameters in --out are refused
unless --overwrite. --scheduler tcp://HOST:PORT runs on an existing Dask cluster.
"""

#: Relative paths of the images :func:`example_inputs` writes under ``photos/``.
EXAMPLE_IMAGES = ("street.png", "night/lamps.jpg", "night/road.png", "park/trees.jpg")


def example_inputs(folder: str | os.PathLike) -> list[Path]:
    """Write the small inputs the ``--help`` examples name, so they run as written.

    In ``folder``: ``photos/`` (PNG and JPEG images, 32 × 24 RGB, some in subfolders),
    ``list.txt`` (the PNGs of ``photos/``, one per line) and ``per_image.csv`` (a
    ``visibility`` per image of ``foggy/``, the output of the first example). Run the
    examples in order from ``folder`` (the restore example reads the first one's output).

    Returns
    -------
    list of Path
        The files written.
    """
    import numpy as np

    from ..io import write_image

    base = Path(folder)
    rng = np.random.default_rng(0)
    written = []
    for rel in EXAMPLE_IMAGES:
        image = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
        (base / "photos" / rel).parent.mkdir(parents=True, exist_ok=True)
        written.append(write_image(base / "photos" / rel, image, overwrite=True))
    pngs = [f"photos/{rel}" for rel in EXAMPLE_IMAGES if rel.endswith(".png")]
    (base / "list.txt").write_text("# images to describe\n" + "\n".join(pngs) + "\n")
    rows = [f"{rel},{40 + 20 * i}" for i, rel in enumerate(EXAMPLE_IMAGES)]
    (base / "per_image.csv").write_text("path,visibility\n" + "\n".join(rows) + "\n")
    return [*written, base / "list.txt", base / "per_image.csv"]


def _value(text: str) -> Any:
    """A command-line value: number, JSON (lists), or the string itself."""
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    if text[:1] in "[{":
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            pass
    return text


def _param(name: str, text: str) -> Any:
    """``LO:HI`` → a per-image uniform draw; ``log:LO:HI`` → log-uniform; else a value."""
    from .._errors import VeilError
    from ..batch import LogUniform, Uniform

    parts = text.split(":")
    if len(parts) in (2, 3) and (len(parts) == 2 or parts[0] == "log"):
        lo, hi = (_value(p) for p in parts[-2:])
        if all(isinstance(v, (int, float)) for v in (lo, hi)):
            return LogUniform(lo, hi) if len(parts) == 3 else Uniform(lo, hi)
        if len(parts) == 3:
            raise VeilError(f"--{name} {text!r}: log:LO:HI needs two numbers")
    return _value(text)


@click.command(epilog=EXAMPLES)
@click.argument("job")
@click.argument("inputs", nargs=-1, required=True)
@click.option("--out", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder (created if needed).")
@click.option("--medium", help="Medium preset for simulate/restore (fog, haze, underwater, ...).")
@click.option("--visibility", help="Visibility in metres (a value or LO:HI) for the medium.")
@click.option("--depth", help="Scene distance in metres (a value or LO:HI) for simulate "
              "--medium; per-image depth maps: a 'depth' column of --params.")
@click.option("--T", "T", help="Optical thickness (a value or LO:HI), without --medium.")
@click.option("--q", "q", help="Forward-scattering parameter (a value or LO:HI).")
@click.option("--family", help="Descriptor family for describe (central, mellin, hu, ...).")
@click.option("--param", "extra", multiple=True, metavar="NAME=VALUE",
              help="Any other job parameter (VALUE may be LO:HI or log:LO:HI); repeatable.")
@click.option("--params", "params_csv", type=click.Path(dir_okay=False),
              help="CSV of per-image parameters (a 'path' column).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the per-image draws.")
@click.option("--workers", type=click.IntRange(min=1),
              help="Local workers (default: one per core).")
@click.option("--scheduler",
              help="'tcp://HOST:PORT' of a Dask scheduler, or serial / threads / processes.")
@click.option("--overwrite", is_flag=True, help="Redo every image and replace outputs.")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar on stderr (default: when stderr is a terminal).")
def batch(job: str, inputs: tuple[str, ...], out: str, medium: str | None,
          visibility: str | None, depth: str | None, T: str | None, q: str | None,
          family: str | None,
          extra: tuple[str, ...], params_csv: str | None, seed: int, workers: int | None,
          scheduler: str | None, overwrite: bool, progress: bool | None) -> None:
    """Run JOB (simulate, restore or describe) on every image of INPUTS.

    Runs on a local pool sized to the cores — worker processes for simulate / restore,
    threads for describe — unless --scheduler names an existing Dask cluster (or serial /
    threads / processes); see docs/scale.md.
    """
    import sys

    from .._errors import VeilError
    from ..batch import jobs, run

    if job not in jobs():
        raise VeilError(f"unknown job {job!r}; choose one of " + ", ".join(jobs()))
    params: dict[str, Any] = {}
    for name, text in (("medium", medium), ("visibility", visibility), ("depth", depth),
                       ("T", T), ("q", q), ("family", family)):
        if text is not None:
            params[name] = _param(name, text)
    for item in extra:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise VeilError(f"--param {item!r}: expected NAME=VALUE")
        params[name.strip()] = _param(name.strip(), text.strip())
    if progress is None:
        progress = sys.stderr.isatty()
    source: Any = inputs[0] if len(inputs) == 1 else list(inputs)
    result = run(job, source, out, params=params, params_csv=params_csv, seed=seed,
                 scheduler=scheduler, workers=workers, overwrite=overwrite,
                 progress=progress)
    for path, error in result.failures:
        click.echo(f"veil batch: failed: {path}: {error}", err=True)
    click.echo(result.summary())
    if result.failed:
        raise click.ClickException(f"{result.failed} image(s) failed (listed above and in "
                                   f"{result.manifest})")


def register(group: click.Group) -> None:
    group.add_command(batch)
