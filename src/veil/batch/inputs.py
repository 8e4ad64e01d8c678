"""The input images of a batch: a folder, a glob, a list file or a list of paths."""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from pathlib import Path

from .. import io as vio
from .._errors import VeilError

__all__ = ["collect_inputs"]

_GLOB_CHARS = set("*?[")


def _is_image(path: Path) -> bool:
    return path.suffix.lower() in vio.IMAGE_SUFFIXES and not path.name.startswith(".")


def collect_inputs(inputs: str | os.PathLike | Sequence[str | os.PathLike],
                   ) -> tuple[Path, list[Path]]:
    """List the input images and the root their relative paths are taken from.

    Parameters
    ----------
    inputs : str, path-like or sequence of them
        A folder (searched recursively for the suffixes in :data:`veil.io.IMAGE_SUFFIXES`;
        hidden files are skipped), a glob pattern (``"photos/**/*.jpg"``), a list file (any
        other suffix: one path per line, relative to the list file's folder; blank lines and
        ``#`` comments ignored), a single image, or a sequence of image paths.

    Returns
    -------
    root : Path
        The folder relative paths are measured from (the folder itself, the glob's fixed
        prefix, the list file's folder, or the common folder of the paths).
    files : list of Path
        Absolute paths, sorted, without duplicates. Listed files need not exist: a missing
        one fails in the batch (and is reported) instead of stopping it.

    Raises
    ------
    VeilError
        Nothing found, or a missing folder, list file or pattern.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for name in ("a.png", "sub/b.png", "notes.txt"):
    ...     (d / name).parent.mkdir(exist_ok=True); (d / name).touch()
    >>> root, files = collect_inputs(d)
    >>> [f.relative_to(root).as_posix() for f in files]
    ['a.png', 'sub/b.png']
    """
    if isinstance(inputs, (str, os.PathLike)):
        text = os.fspath(inputs)
        path = Path(text).expanduser()
        if path.is_dir():
            root = path.resolve()
            files = [p for p in root.rglob("*") if p.is_file() and _is_image(p)
                     and not any(part.startswith(".") for part in p.relative_to(root).parts)]
            if not files:
                raise VeilError(f"inputs {text!r}: no images in that folder (accepted "
                                "suffixes: " + ", ".join(vio.IMAGE_SUFFIXES) + ")")
            return root, sorted(files)
        if _GLOB_CHARS & set(text):
            files = [Path(p).resolve() for p in glob.glob(text, recursive=True)]
            files = [p for p in files if p.is_file() and _is_image(p)]
            if not files:
                raise VeilError(f"inputs {text!r}: the pattern matches no image files")
            parts = Path(text).parts
            fixed = list(parts[:next(i for i, p in enumerate(parts) if _GLOB_CHARS & set(p))])
            root = Path(*fixed).resolve() if fixed else Path.cwd().resolve()
            return root, sorted(set(files))
        if not path.exists():
            raise VeilError(f"inputs {text!r}: no such file, folder or pattern")
        if path.suffix.lower() in vio.IMAGE_SUFFIXES:
            path = path.resolve()
            return path.parent, [path]
        base = path.resolve().parent
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise VeilError(f"inputs {text!r}: not a readable list file ({exc})") from None
        entries = [ln.strip() for ln in lines]
        listed = [Path(e).expanduser() for e in entries if e and not e.startswith("#")]
        if not listed:
            raise VeilError(f"inputs {text!r}: the list file names no images")
        files = sorted({(p if p.is_absolute() else base / p).resolve() for p in listed})
        return _common_root(files), files
    try:
        seq = [Path(os.fspath(p)).expanduser().resolve() for p in inputs]
    except TypeError:
        raise VeilError("inputs must be a folder, a glob, a list file or a sequence of paths, "
                        f"got {type(inputs).__name__}") from None
    if not seq:
        raise VeilError("inputs is an empty list; give at least one image path")
    files = sorted(set(seq))
    return _common_root(files), files


def _common_root(files: Sequence[Path]) -> Path:
    return Path(os.path.commonpath([str(f.parent) for f in files]))
