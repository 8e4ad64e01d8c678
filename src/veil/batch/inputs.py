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

#: Suffixes of image formats veil does not read: such files in a folder or a glob are inputs
#: that fail with "unsupported", rather than files silently passed over.
OTHER_IMAGE_SUFFIXES = (".gif", ".heic", ".heif", ".avif", ".jxl", ".jp2", ".j2k", ".ico",
                        ".psd", ".svg", ".exr", ".hdr", ".ppm", ".pgm", ".pbm", ".pnm", ".tga",
                        ".dng", ".cr2", ".nef", ".arw", ".raw")


def _is_image(path: Path) -> bool:
    """An image file veil reads, or one it should say it cannot read (a dangling link too)."""
    return (path.suffix.lower() in vio.IMAGE_SUFFIXES + OTHER_IMAGE_SUFFIXES
            and not path.name.startswith(".") and (path.is_file() or path.is_symlink()))


def _absolute(path: Path) -> Path:
    """``path`` made absolute with its folders resolved but its own name kept.

    A symbolic link among the inputs keeps its name (its relative path and output path are
    the link's), and a dangling one stays in the list, to be reported as failed.
    """
    path = path.expanduser()
    return path.parent.resolve() / path.name


def _unsupported(text: str, path: Path) -> VeilError:
    return VeilError(f"inputs {text!r}: unsupported image suffix {path.suffix!r}; accepted: "
                     + ", ".join(vio.IMAGE_SUFFIXES))


def collect_inputs(inputs: str | os.PathLike | Sequence[str | os.PathLike],
                   ) -> tuple[Path, list[Path]]:
    """List the input images and the root their relative paths are taken from.

    Parameters
    ----------
    inputs : str, path-like or sequence of them
        A folder (searched recursively for the suffixes in :data:`veil.io.IMAGE_SUFFIXES`;
        hidden files are skipped), a glob pattern (``"photos/**/*.jpg"``), a list file (any
        other suffix: one path per line, relative to the list file's folder; blank lines and
        ``#`` comments ignored), a single image, or a sequence of image paths. Files of
        image formats veil does not read (``.gif``, ...) and dangling symbolic links found
        in a folder or by a glob are listed too, so that the batch reports them as failed.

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
        Nothing found; a missing folder, list file or pattern; a single input that is a
        dangling link, an unsupported image format, or neither an image nor a text list.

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
            files = [p for p in root.rglob("*") if _is_image(p)
                     and not any(part.startswith(".") for part in p.relative_to(root).parts)]
            if not files:
                raise VeilError(f"inputs {text!r}: no images in that folder (accepted "
                                "suffixes: " + ", ".join(vio.IMAGE_SUFFIXES) + ")")
            return root, sorted(files)
        if _GLOB_CHARS & set(text):
            files = [_absolute(Path(p)) for p in glob.glob(text, recursive=True)]
            files = [p for p in files if _is_image(p)]
            if not files:
                raise VeilError(f"inputs {text!r}: the pattern matches no image files")
            parts = Path(text).parts
            fixed = list(parts[:next(i for i, p in enumerate(parts) if _GLOB_CHARS & set(p))])
            root = Path(*fixed).resolve() if fixed else Path.cwd().resolve()
            return root, sorted(set(files))
        if path.is_symlink() and not path.exists():
            raise VeilError(f"inputs {text!r}: dangling symbolic link (to "
                            f"{os.readlink(path)})")
        if not path.exists():
            raise VeilError(f"inputs {text!r}: no such file, folder or pattern")
        suffix = path.suffix.lower()
        if suffix in vio.IMAGE_SUFFIXES:
            path = _absolute(path)
            return path.parent, [path]
        if suffix in OTHER_IMAGE_SUFFIXES:
            raise _unsupported(text, path)
        base = path.resolve().parent
        try:
            data = path.read_bytes()
            if b"\0" in data:
                raise UnicodeDecodeError("utf-8", data[:1], 0, 1, "a NUL byte")
            lines = data.decode("utf-8").splitlines()
        except UnicodeDecodeError:
            raise VeilError(f"inputs {text!r}: neither an image (suffix {path.suffix!r}; "
                            "accepted: " + ", ".join(vio.IMAGE_SUFFIXES) + ") nor a text "
                            "list file of paths") from None
        except OSError as exc:
            raise VeilError(f"inputs {text!r}: not a readable list file ({exc})") from None
        entries = [ln.strip() for ln in lines]
        listed = [Path(e).expanduser() for e in entries if e and not e.startswith("#")]
        if not listed:
            raise VeilError(f"inputs {text!r}: the list file names no images")
        files = sorted({_absolute(p if p.is_absolute() else base / p) for p in listed})
        return _common_root(files), files
    try:
        seq = [_absolute(Path(os.fspath(p))) for p in inputs]
    except TypeError:
        raise VeilError("inputs must be a folder, a glob, a list file or a sequence of paths, "
                        f"got {type(inputs).__name__}") from None
    if not seq:
        raise VeilError("inputs is an empty list; give at least one image path")
    files = sorted(set(seq))
    return _common_root(files), files


def _common_root(files: Sequence[Path]) -> Path:
    return Path(os.path.commonpath([str(f.parent) for f in files]))
