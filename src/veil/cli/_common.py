"""Helpers shared by the CLI commands: output checks, machine-readable output, progress."""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import click

from .._errors import VeilError

__all__ = ["check_output", "emit_table", "progress"]


def check_output(path: str | Path, overwrite: bool) -> Path:
    """Refuse to replace an existing file unless ``--overwrite`` was given."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise VeilError(f"{p}: already exists; pass --overwrite to replace it")
    return p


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


def echo_err(msg: str) -> None:
    click.echo(msg, err=True)
