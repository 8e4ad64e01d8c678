"""Helpers shared by the CLI commands: output checks, machine-readable output, progress."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import click

from .._errors import VeilError

__all__ = ["apply_to_colour", "check_output", "echo_err", "emit_table", "output_path",
           "progress", "read_input", "write_output"]


def check_output(path: str | Path, overwrite: bool) -> Path:
    """Refuse to replace an existing file unless ``--overwrite`` was given."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise VeilError(f"{p}: already exists; pass --overwrite to replace it")
    return p


def output_path(dst: str) -> Path:
    """The output path, refused when its suffix names no image format veil writes.

    A suffix other than the input's converts on writing (``in.png`` → ``out.jpg``: 8-bit
    RGB; see :func:`veil.io.convert_for`).
    """
    from ..io import IMAGE_SUFFIXES

    out = Path(dst)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise VeilError(f"{dst}: unknown image suffix {out.suffix!r}; accepted: "
                        + ", ".join(IMAGE_SUFFIXES))
    return out


def read_input(path: str) -> Any:
    """An input image in its file's dtype (:func:`veil.io.read_image`)."""
    from ..io import read_image

    return read_image(path)


def apply_to_colour(image: Any, fn: Callable[[Any], Any]) -> Any:
    """Apply ``fn`` to the colour channels, keeping an alpha channel as it is."""
    import numpy as np

    if image.ndim == 3 and image.shape[-1] in (2, 4):
        out = fn(image[..., :-1])
        out = out if out.ndim == 3 else out[..., None]
        return np.concatenate([out, image[..., -1:]], axis=-1)
    if image.ndim == 3 and image.shape[-1] == 1:
        return fn(image[..., 0])[..., None]
    return fn(image)


def write_output(dst: Path, image: Any, overwrite: bool) -> None:
    """Write a result atomically, converted to ``dst``'s format, and print its path."""
    from ..io import write_image

    write_image(dst, image, overwrite=overwrite, convert=True)
    click.echo(str(dst))


def emit_table(rows: Sequence[dict[str, Any]], fmt: str, out: Any = None) -> None:
    """Write records as CSV or JSON (one document) to ``out`` (stdout by default)."""
    out = out or sys.stdout
    if fmt == "json":
        json.dump(list(rows), out, indent=2, default=float)
        out.write("\n")
        return
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    out.write(buf.getvalue())


def progress(items: Iterable[Any], *, desc: str, total: int | None = None,
             disable: bool | None = None) -> Iterable[Any]:
    """A tqdm progress bar on stderr, hidden when stderr is not a terminal (unless forced)."""
    from tqdm.auto import tqdm

    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(items, desc=desc, total=total, disable=disable, file=sys.stderr,
                unit="img", dynamic_ncols=True)


@contextlib.contextmanager
def fit_progress(desc: str, *, disable: bool | None = None) -> Iterator[Callable[[int], None]]:
    """A tqdm counter without a total for callbacks ``step(n_done)`` (terminal only)."""
    from tqdm.auto import tqdm

    if disable is None:
        disable = not sys.stderr.isatty()
    bar = tqdm(desc=desc, total=None, disable=disable, file=sys.stderr, unit="eval",
               dynamic_ncols=True)

    def step(done: int) -> None:
        bar.update(max(0, int(done) - bar.n))

    try:
        yield step
    finally:
        bar.close()


def echo_err(msg: str) -> None:
    """One message line on stderr."""
    click.echo(msg, err=True)
