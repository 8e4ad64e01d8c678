"""``veil describe`` and ``veil match``: invariant features of image files, and matching.

Images are read with :func:`veil.io.read_image` ``(as_gray=True)``: colour images become their
luminance ``0.2125 R + 0.7154 G + 0.0721 B`` (ITU-R BT.709, an alpha channel is dropped),
integer images are scaled to [0, 1] (uint8 / 255, uint16 / 65535). A folder argument stands
for the image files directly inside it (sorted by name; suffixes of
:data:`veil.io.IMAGE_SUFFIXES`).

Feature files (``veil describe --format csv|json``) hold one record per image: ``file``,
``family``, ``n`` and one column per feature named like ``P(6,3)``; ``veil match --db`` reads
them back (the descriptor is recovered from the column names), so a collection is described
once and matched many times.

Problems with individual files (missing, unreadable, not an image, a feature undefined for
that image) are reported one line each on stderr; then the command fails with a non-zero exit
and writes nothing.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

import click

from .._errors import VeilError
from ._common import check_output, echo_err, emit_table, progress

DESCRIBE_EXAMPLES = """\b
Examples:
  veil describe photos/ --format csv --output features.csv
  veil describe a.png b.png --descriptor central --orders 6,3 4,3 11,1
  veil describe moon.png --descriptor complex --n 2 --format json
"""

MATCH_EXAMPLES = """\b
Examples:
  veil match query.png --db photos/ --top 5
  veil match blurred/*.png --db features.csv --format json
  veil match q.png --db photos/ --descriptor blur_combined
"""

# veil.matching.FAMILIES, spelled out so that `veil --help` does not import NumPy
# (tests/test_cli_recognition.py checks the two agree).
_FAMILIES = ["mellin", "central", "combined", "complex", "hu", "blur", "blur_ratio",
             "blur_combined"]
_PAIR = re.compile(r"^\s*(-?\d+(?:\.\d+)?)\s*,\s*(-?\d+(?:\.\d+)?)\s*$")
_NAME = re.compile(r"^[A-Za-z0-9]+\(\s*([^,;()]+)\s*,\s*([^,;()]+?)\s*(?:;n=\d+)?\)$")


def _parse_orders(values: tuple[str, ...]) -> list[tuple[float, float]] | None:
    if not values:
        return None
    pairs = []
    for value in values:
        for token in re.split(r"[\s;]+", value.strip()):
            if not token:
                continue
            m = _PAIR.match(token)
            if m is None:
                raise VeilError(f"--orders: {token!r} is not an order pair; write s,v (e.g. "
                                "6,3), several separated by spaces")
            s, v = (float(g) for g in m.groups())
            pairs.append((int(s) if s.is_integer() else s, int(v) if v.is_integer() else v))
    return pairs


def _split_orders_from_paths(paths: tuple[str, ...], orders: tuple[str, ...]
                             ) -> tuple[list[str], tuple[str, ...]]:
    """``--orders 6,3 4,3 a.png``: pairs after --orders arrive as paths; take them back."""
    if not orders:
        return list(paths), orders
    files, extra = [], []
    for p in paths:
        if _PAIR.match(p) and not Path(p).exists():
            extra.append(p)
        else:
            files.append(p)
    return files, orders + tuple(extra)


def _image_files(paths: list[str], what: str) -> tuple[list[Path], list[str]]:
    """Files from files and folders, and the problems met (one line each)."""
    from ..io import IMAGE_SUFFIXES

    if not paths:
        raise VeilError(f"no {what} given")
    out: list[Path] = []
    problems = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                problems.append(f"{p}: folder has no image files (accepted suffixes: "
                                + ", ".join(IMAGE_SUFFIXES) + ")")
            out.extend(found)
        elif not p.exists():
            problems.append(f"{p}: no such file")
        else:
            out.append(p)
    return out, problems


def _fail_if(problems: list[str], what: str) -> None:
    if len(problems) == 1:     # one problem, one line (no separate summary)
        raise VeilError(f"{problems[0]}; nothing was written")
    if problems:
        for line in problems:
            echo_err(f"veil: error: {line}")
        raise VeilError(f"{len(problems)} problem(s) with the {what} (listed above); "
                        "nothing was written")


def _descriptor(family: str, orders: list[Any] | None, n: int) -> Any:
    from ..matching import Descriptor

    return Descriptor(family, orders, n)


def _describe_files(found: tuple[list[Path], list[str]], desc: Any, what: str, *,
                    quiet: bool) -> Any:
    """Features of every file; all problems (missing, unreadable, undefined) then fail."""
    import numpy as np

    from ..io import read_image
    from ..matching import describe

    files, earlier = found
    feats = np.empty((len(files), desc.n_features))
    problems = list(earlier)
    for i, path in enumerate(progress(files, desc=f"describe {what}", total=len(files),
                                      disable=True if quiet else None)):
        try:
            img = read_image(path, as_gray=True)
            feats[i] = describe([img], desc)[0]
        except VeilError as exc:
            msg = str(exc)
            if msg.startswith("image 0: "):
                msg = msg[len("image 0: "):]
            problems.append(msg if msg.startswith(str(path)) else f"{path}: {msg}")
    _fail_if(problems, what)
    return feats


def _records(files: list[Path], feats: Any, desc: Any) -> list[dict[str, Any]]:
    names = desc.feature_names
    return [{"file": str(f), "family": desc.family, "n": desc.n,
             **{k: float(v) for k, v in zip(names, row)}} for f, row in zip(files, feats)]


def _write(rows: list[dict[str, Any]], fmt: str, output: str | None, overwrite: bool) -> None:
    if output is None:
        emit_table(rows, fmt, sys.stdout)
        return
    from ..io import atomic_write

    target = check_output(output, overwrite)

    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            emit_table(rows, fmt, fh)

    atomic_write(target, writer, overwrite=overwrite)


def _output_format(fmt: str | None, output: str | None) -> str:
    if fmt is not None:
        return fmt
    if output is not None and Path(output).suffix.lower() == ".json":
        return "json"
    return "csv"


def _common_options(fn: Any) -> Any:
    fn = click.option("--n", "n", type=int, default=1, show_default=True,
                      help="Order shift n of the combined families (combined, complex, "
                           "blur_combined).")(fn)
    fn = click.option("--orders", multiple=True, metavar="S,V [S,V ...]",
                      help="Orders s,v (several separated by spaces, or the option "
                           "repeated); default: the thesis's table orders.")(fn)
    fn = click.option("--descriptor", "family", type=click.Choice(_FAMILIES), default=None,
                      help="Invariant family [default: central; for match with a feature "
                           "file: the file's].")(fn)
    return fn


@click.command(epilog=DESCRIBE_EXAMPLES)
@click.argument("images", nargs=-1, metavar="IMAGES...")
@_common_options
@click.option("--format", "fmt", type=click.Choice(["csv", "json"]), default=None,
              help="Output format [default: csv, or json for an --output ending in .json].")
@click.option("--output", "-o", type=click.Path(dir_okay=False), default=None,
              help="Write to this file (atomically) instead of stdout.")
@click.option("--overwrite", is_flag=True, help="Replace an existing --output file.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def describe(images: tuple[str, ...], family: str | None, orders: tuple[str, ...], n: int,
             fmt: str | None, output: str | None, overwrite: bool, quiet: bool) -> None:
    """Invariant feature vectors of image files (one row per image).

    IMAGES are image files or folders of them; colour is converted to gray (BT.709
    luminance). Features: the chosen descriptor family at its orders (Z as phases in
    radians). See docs/invariance.md for which family suits which degradation.
    """
    files_raw, orders = _split_orders_from_paths(images, orders)
    desc = _descriptor(family or "central", _parse_orders(orders), n)
    if output is not None:
        check_output(output, overwrite)
    found = _image_files(files_raw, "images")
    feats = _describe_files(found, desc, "images", quiet=quiet)
    _write(_records(found[0], feats, desc), _output_format(fmt, output), output, overwrite)


def _read_feature_file(path: Path) -> tuple[list[str], Any, Any]:
    """(files, features, descriptor) from a CSV / JSON written by ``veil describe``."""
    import numpy as np
    import pandas as pd

    from ..matching import FAMILIES

    try:
        if path.suffix.lower() == ".json":
            with open(path, encoding="utf-8") as fh:
                df = pd.DataFrame.from_records(json.load(fh))
        else:
            df = pd.read_csv(path)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise VeilError(f"{path}: not a feature file written by 'veil describe' "
                        f"({type(exc).__name__}: {exc})") from None
    need = {"file", "family", "n"}
    if df.empty or not need.issubset(df.columns):
        raise VeilError(f"{path}: not a feature file written by 'veil describe' (needs "
                        "the columns file, family, n and at least one row)")
    fams = df["family"].unique()
    if len(fams) != 1 or fams[0] not in FAMILIES:
        raise VeilError(f"{path}: the family column must hold one known family, got "
                        f"{list(fams)[:3]}")
    family = str(fams[0])
    cols = [c for c in df.columns if c not in need]
    if family == "hu":
        orders = None
    else:
        orders = []
        for c in cols:
            m = _NAME.match(str(c))
            if m is None:
                raise VeilError(f"{path}: column {c!r} is not a feature name like P(6,3)")
            s, v = (float(g) for g in m.groups())
            orders.append((int(s) if s.is_integer() else s, int(v) if v.is_integer() else v))
    try:
        n = int(df["n"].iloc[0])
        feats = df[cols].to_numpy(dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise VeilError(f"{path}: non-numeric feature values ({exc})") from None
    desc = _descriptor(family, orders, n)
    if list(desc.feature_names) != [str(c) for c in cols]:
        raise VeilError(f"{path}: columns {cols[:3]}... do not match the {family} descriptor")
    return [str(f) for f in df["file"]], feats, desc


@click.command(epilog=MATCH_EXAMPLES)
@click.argument("queries", nargs=-1, metavar="QUERY...")
@click.option("--db", "db", required=True, type=click.Path(),
              help="A folder of images, or a CSV / JSON feature file from 'veil describe'.")
@click.option("--top", "top", type=int, default=1, show_default=True,
              help="Matches per query (nearest first).")
@_common_options
@click.option("--format", "fmt", type=click.Choice(["csv", "json"]), default=None,
              help="Output format [default: csv, or json for an --output ending in .json].")
@click.option("--output", "-o", type=click.Path(dir_okay=False), default=None,
              help="Write to this file (atomically) instead of stdout.")
@click.option("--overwrite", is_flag=True, help="Replace an existing --output file.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def match(queries: tuple[str, ...], db: str, top: int, family: str | None,
          orders: tuple[str, ...], n: int, fmt: str | None, output: str | None,
          overwrite: bool, quiet: bool) -> None:
    """Find the database images nearest to each query image.

    Distances: sign-preserving log of the invariants, standardized per feature over the
    database (Z phases on the circle); see veil.matching.match. Output: one row per query and
    rank with the matched file and the distance.
    """
    from ..matching import match as nn

    files_raw, orders = _split_orders_from_paths(queries, orders)
    if output is not None:
        check_output(output, overwrite)
    dbp = Path(db)
    if not dbp.exists():
        raise VeilError(f"{dbp}: no such file or folder (--db)")
    if dbp.is_dir():
        desc = _descriptor(family or "central", _parse_orders(orders), n)
        found = _image_files([str(dbp)], "database images")
        db_feats = _describe_files(found, desc, "database images", quiet=quiet)
        db_files = [str(p) for p in found[0]]
    else:
        db_files, db_feats, desc = _read_feature_file(dbp)
        wanted = _parse_orders(orders)
        if (family is not None and family != desc.family) or (
                wanted is not None and tuple(map(tuple, wanted)) != desc.orders):
            raise VeilError(f"{dbp}: holds {desc.family} features at orders {desc.orders}; "
                            "drop --descriptor/--orders or describe the database again")
    if top < 1 or top > len(db_files):
        raise VeilError(f"--top {top} is out of range; accepted: 1..{len(db_files)} "
                        "(the database size)")
    found = _image_files(files_raw, "queries")
    q_feats = _describe_files(found, desc, "queries", quiet=quiet)
    q_files = found[0]
    idx, dist = nn(q_feats, db_feats, top, descriptor=desc)
    rows = [{"query": str(q), "rank": r + 1, "match": db_files[int(idx[i, r])],
             "distance": float(dist[i, r])}
            for i, q in enumerate(q_files) for r in range(top)]
    _write(rows, _output_format(fmt, output), output, overwrite)


def register(group: click.Group) -> None:
    group.add_command(describe)
    group.add_command(match)
