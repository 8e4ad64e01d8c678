"""Guarding the output folder: one run at a time, and no write that leaves it.

- :class:`OutputLock` — a lock file in ``--out`` created atomically (``O_CREAT | O_EXCL``)
  that records the pid, the host, the boot and the start time of the process holding it. A
  lock whose process is gone (same host: the pid is dead, was started after the lock, or the
  machine rebooted) is stale and taken over, so a run killed with ``kill -9`` does not block
  the next one; a live lock makes a second run refuse with one line.
- :func:`check_inside` — the real path of a file about to be written (every symbolic link
  resolved) must lie inside the real path of ``--out``, so a symlinked subfolder cannot carry
  writes elsewhere.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import uuid
from pathlib import Path
from types import TracebackType
from typing import Any

from .._errors import VeilError

__all__ = ["LOCK_NAME", "OutputLock", "check_inside"]

LOCK_NAME = ".veil-batch.lock"


def check_inside(out_dir: str | os.PathLike, target: str | os.PathLike) -> Path:
    """Refuse a write whose real destination is outside ``out_dir``.

    Parameters
    ----------
    out_dir : str or path-like
        The output folder (resolved: a symbolic link given as ``--out`` itself is followed).
    target : str or path-like
        The file about to be written, inside ``out_dir`` by name.

    Returns
    -------
    Path
        The real path the write would reach.

    Raises
    ------
    VeilError
        A symbolic link on the way (a folder or the file itself) leads outside ``out_dir``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> check_inside(out, out / "a" / "b.png") == out.resolve() / "a" / "b.png"
    True
    """
    root = Path(os.path.realpath(out_dir))
    real = Path(os.path.realpath(target))
    if real == root or root in real.parents:
        return real
    link = _first_link(Path(out_dir), Path(target))
    via = f" through the symbolic link {link} -> {os.readlink(link)}" if link else ""
    raise VeilError(f"{target}: the write would leave --out {root}{via} (it leads to {real}); "
                    "refusing: remove the link or choose another --out")


def _first_link(out_dir: Path, target: Path) -> Path | None:
    """The first symbolic link below ``out_dir`` on the way to ``target`` (for the message)."""
    base, path = Path(os.path.abspath(out_dir)), Path(os.path.abspath(target))
    if base not in path.parents:
        return None
    for part in path.relative_to(base).parts:
        base = base / part
        if base.is_symlink():
            return base
    return None


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def _start_ticks(pid: int) -> int | None:
    """Start time of a process in clock ticks after boot (Linux), or None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) may hold spaces and parentheses: split after the last ')'.
    fields = stat.rsplit(")", 1)[-1].split()
    try:
        return int(fields[19])  # field 22 of the whole line
    except (IndexError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    except OSError:
        return False
    return True


class OutputLock:
    """An exclusive lock on an output folder, held by this process (a context manager).

    Parameters
    ----------
    out_dir : str or path-like
        The output folder (it must exist).
    what : str
        What holds the lock, recorded in the lock file and shown to a second run
        (e.g. ``"veil batch simulate"``).

    Raises
    ------
    VeilError
        On :meth:`acquire`: a live process holds the lock (or one on another host that this
        process cannot check), or the lock file cannot be created.

    Examples
    --------
    >>> import tempfile
    >>> out = tempfile.mkdtemp()
    >>> with OutputLock(out, "example") as lock:
    ...     lock.path.exists()
    True
    >>> lock.path.exists()
    False
    """

    def __init__(self, out_dir: str | os.PathLike, what: str = "veil batch") -> None:
        self.path = Path(out_dir) / LOCK_NAME
        self.what = what
        self.token = uuid.uuid4().hex
        self.held = False

    def _record(self) -> dict[str, Any]:
        pid = os.getpid()
        return {"pid": pid, "host": socket.gethostname(), "boot": _boot_id(),
                "start_ticks": _start_ticks(pid), "started": time.time(), "what": self.what,
                "token": self.token}

    def _stale(self, rec: dict[str, Any]) -> bool:
        """True when the process named by a lock record is certainly gone."""
        if rec.get("host") != socket.gethostname():
            return False  # another machine (shared file system): cannot tell
        boot = _boot_id()
        if boot and rec.get("boot") and rec["boot"] != boot:
            return True  # the machine rebooted since
        pid = rec.get("pid")
        if not isinstance(pid, int) or pid <= 0:
            return True
        if not _alive(pid):
            return True
        ticks = rec.get("start_ticks")
        now_ticks = _start_ticks(pid)
        # The pid is alive but belongs to a process started later: the pid was reused.
        return ticks is not None and now_ticks is not None and now_ticks != ticks

    def _read(self) -> dict[str, Any] | None:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError):
            return {}
        try:
            rec = json.loads(text)
        except json.JSONDecodeError:
            return {}
        return rec if isinstance(rec, dict) else {}

    def acquire(self) -> OutputLock:
        """Take the lock, or take over a stale one; refuse while another run holds it."""
        if self.path.is_symlink():
            raise VeilError(f"{self.path}: the lock file is a symbolic link; refusing to use "
                            "this --out (remove the link)")
        for _ in range(5):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                rec = self._read()
                if rec is None:
                    continue  # released meanwhile: try again
                if not rec:
                    # Empty or half-written: a run killed while creating it, or one that is
                    # writing it right now. Give a writer a moment, then call it stale.
                    time.sleep(0.2)
                    again = self._read()
                    if again:
                        rec = again
                    elif again is None:
                        continue
                if rec and not self._stale(rec):
                    raise VeilError(self._busy_message(rec)) from None
                self._take_over(rec)
                continue
            except OSError as exc:
                raise VeilError(f"{self.path}: cannot create the lock file ({exc})") from None
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(self._record(), fh)
                fh.flush()
                os.fsync(fh.fileno())
            self.held = True
            return self
        raise VeilError(f"{self.path}: could not take the lock (other runs keep taking it)")

    def _take_over(self, rec: dict[str, Any]) -> None:
        """Remove a stale lock, unless another run replaced it meanwhile."""
        aside = self.path.with_name(f"{LOCK_NAME}.stale-{uuid.uuid4().hex}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return  # another run took it over first
        moved = self._read_file(aside)
        if rec and moved.get("token") != rec.get("token"):
            # A live lock was created between our read and our rename: put it back.
            with contextlib.suppress(OSError):
                os.link(aside, self.path)
        with contextlib.suppress(OSError):
            os.unlink(aside)

    @staticmethod
    def _read_file(path: Path) -> dict[str, Any]:
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return {}
        return rec if isinstance(rec, dict) else {}

    def _busy_message(self, rec: dict[str, Any]) -> str:
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(rec.get("started") or 0))
        holder = rec.get("what") or "another run"
        where = f"pid {rec.get('pid')} on {rec.get('host')}"
        hint = ("" if rec.get("host") == socket.gethostname() else
                f"; if that run is gone, delete {self.path}")
        return (f"--out {self.path.parent} is in use by {holder} ({where}, since {since}); "
                f"wait for it to finish or choose another --out{hint}")

    def release(self) -> None:
        """Remove the lock file if it is still ours."""
        if not self.held:
            return
        self.held = False
        if self._read_file(self.path).get("token") == self.token:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()
