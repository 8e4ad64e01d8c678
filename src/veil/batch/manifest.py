"""The manifest: one JSON record per image and event, appended by the client process only.

``manifest.jsonl`` in the output folder starts with a header record (so a file veil did not
write is never mistaken for one) and gets a record per image as results arrive, written,
flushed and fsync'ed. Its latest record per input says what a re-run may skip.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .._errors import VeilError
from ._common import error_text

__all__ = ["MANIFEST_FORMAT", "MANIFEST_NAME", "ManifestWriter", "read_manifest", "sha256_file"]

MANIFEST_NAME = "manifest.jsonl"


#: ``format`` of the first record of every manifest veil writes (the header).
MANIFEST_FORMAT = "veil.batch manifest"
_STATUSES = ("pending", "done", "failed")


def _is_record(rec: Any) -> bool:
    return (isinstance(rec, dict) and isinstance(rec.get("input"), str)
            and rec.get("status") in _STATUSES and "job" in rec)


def _is_header(rec: Any) -> bool:
    return isinstance(rec, dict) and rec.get("format") == MANIFEST_FORMAT


def _foreign(p: Path, why: str) -> VeilError:
    return VeilError(f"{p}: {why}, so it was not written by veil; refusing to touch it "
                     "(move it away or choose another --out)")


def _parse(p: Path) -> tuple[list[dict[str, Any]], bool]:
    """The records of a manifest veil wrote, and whether its last line was cut short.

    A manifest starts with a header record (``{"format": "veil.batch manifest", ...}``);
    one written before headers existed is recognised by every line being a veil record.
    Anything else is someone else's file.
    """
    if p.is_symlink():
        raise _foreign(p, f"is a symbolic link (to {os.readlink(p)})")
    if not p.is_file():
        raise _foreign(p, "is not a regular file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise VeilError(f"manifest {p}: not readable ({error_text(exc)})") from None
    if not data:
        return [], False
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise _foreign(p, "is not a UTF-8 text file") from None
    lines = text.split("\n")
    cut = lines.pop()  # "" when the file ends with a newline
    records: list[dict[str, Any]] = []
    seen_first = False
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            rec = None
        if not seen_first:
            seen_first = True
            if _is_header(rec):
                continue
            if not _is_record(rec):
                raise _foreign(p, "does not start with a veil manifest record")
        if not _is_record(rec):
            raise VeilError(f"manifest {p}: line {i + 1} is not a veil manifest record; the "
                            "manifest is damaged (move it away to start afresh)")
        records.append(rec)
    if not seen_first:
        raise _foreign(p, "holds no complete veil manifest record")
    if cut and not cut.startswith('{"'):
        raise _foreign(p, "ends with a line that is not a veil manifest record")
    return records, bool(cut)


def read_manifest(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """The latest record of each input in a manifest (``manifest.jsonl``).

    A last line cut short by a crash is ignored (it never completed).

    Parameters
    ----------
    path : str or path-like
        The manifest file, or the output folder that holds it.

    Returns
    -------
    dict
        Input (relative path) → its latest record (``input``, ``output``, ``job``,
        ``params``, ``status``, ``checksum``, ``error``, ``seconds``, ...).

    Raises
    ------
    VeilError
        A file veil did not write (a symbolic link, a note, another program's JSON lines),
        or a damaged line other than the last one.
    """
    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    if not os.path.lexists(p):
        return {}
    records, _ = _parse(p)
    return {rec["input"]: rec for rec in records}


class ManifestWriter:
    """Append-only JSON-lines writer; one instance, in the client process.

    A new manifest starts with a header record; an existing one is appended to only when
    veil wrote it (see :func:`read_manifest`), never through a symbolic link.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        if os.path.lexists(path):
            _, cut = _parse(path)  # refuses someone else's file
            if cut:
                # A previous run killed in the middle of a line left an incomplete record
                # (which read_manifest ignores): cut it off, so every line is one record.
                with open(path, "rb+") as fh:
                    data = fh.read()
                    fh.truncate(data.rfind(b"\n") + 1)
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0))
            fresh = os.fstat(fd).st_size == 0
        else:
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_EXCL, 0o666)
            fresh = True
        self._fh = os.fdopen(fd, "a", encoding="utf-8")
        if fresh:
            from .. import __version__

            self.write([{"format": MANIFEST_FORMAT, "version": 1, "veil": __version__,
                         "created": time.time()}])

    def write(self, records: Iterable[dict[str, Any]]) -> None:
        """Append records, then flush and fsync (a result is on disk once written)."""
        for rec in records:
            self._fh.write(json.dumps(rec, sort_keys=True, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    except (OSError, TypeError) as exc:
        raise VeilError(f"{path}: cannot be read for hashing ({error_text(exc)})") from None
    return digest.hexdigest()
