"""The manifest: one JSON record per image and event, appended by the client process only.

``manifest.jsonl`` in the output folder gets a record per image as results arrive, written,
flushed and fsync'ed. Its latest record per input says what a re-run may skip.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .._errors import VeilError
from ._common import error_text

__all__ = ["MANIFEST_NAME", "ManifestWriter", "read_manifest", "sha256_file"]

MANIFEST_NAME = "manifest.jsonl"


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
        A damaged line other than the last one (the manifest was edited or corrupted).
    """
    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    latest: dict[str, dict[str, Any]] = {}
    if not p.exists():
        return latest
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise VeilError(f"manifest {p}: not a readable text file ({error_text(exc)})"
                        ) from None
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or not isinstance(rec.get("input"), str):
                raise json.JSONDecodeError("not a record with an 'input' path", line, 0)
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break  # an interrupted write
            raise VeilError(f"manifest {p}: line {i + 1} is not valid JSON; the manifest is "
                            "damaged (move it away to start afresh)") from None
        latest[rec["input"]] = rec
    return latest


class ManifestWriter:
    """Append-only JSON-lines writer; one instance, in the client process."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # A previous run killed in the middle of a line left an incomplete record (which
        # read_manifest ignores): cut it off, so that every line stays one whole record.
        if path.exists() and path.stat().st_size > 0:
            with open(path, "rb+") as fh:
                data = fh.read()
                if not data.endswith(b"\n"):
                    fh.truncate(data.rfind(b"\n") + 1)
        self._fh = open(path, "a", encoding="utf-8")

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
