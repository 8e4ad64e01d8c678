"""Working-memory estimates checked before the chunked paths allocate anything.

The limit is ``max_memory=`` when given, else the ``VEIL_MAX_MEMORY`` environment variable
(bytes, or a number with a K / M / G / T suffix), else 90 % of the memory the system reports
as available (``MemAvailable`` on Linux).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from .._errors import VeilError

_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation, or None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:
        return None


def parse_bytes(value: object, name: str) -> int:
    """``123``, ``"4G"``, ``"512 MiB"`` → bytes (a positive integer)."""
    if isinstance(value, bool):
        raise VeilError(f"{name} must be a number of bytes (e.g. 4e9 or '4G'), got {value!r}")
    if isinstance(value, (int, float)) and value > 0:
        return int(value)
    if isinstance(value, str):
        match = re.fullmatch(r"\s*([0-9.]+(?:e[0-9]+)?)\s*([KMGT]?)i?B?\s*", value, re.I)
        if match:
            number = float(match.group(1)) * _UNITS[match.group(2).upper()]
            if number > 0:
                return int(number)
    raise VeilError(f"{name} must be a positive number of bytes (e.g. 4e9 or '4G'), got "
                    f"{value!r}")


def format_bytes(n: float) -> str:
    """Bytes for a message: ``"1.5 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def memory_limit(max_memory: object = None) -> tuple[int | None, str]:
    """The limit in bytes (None: unknown, no check) and where it came from, for messages."""
    if max_memory is not None:
        return parse_bytes(max_memory, "max_memory"), "max_memory"
    env = os.environ.get("VEIL_MAX_MEMORY")
    if env:
        return parse_bytes(env, "VEIL_MAX_MEMORY"), "VEIL_MAX_MEMORY"
    available = available_memory()
    if available is None:
        return None, "unknown"
    return int(0.9 * available), f"90 % of the available {format_bytes(available)}"


def check_memory(needed: int, what: str, max_memory: object = None, hint: str = "") -> None:
    """Raise a :class:`VeilError` when ``needed`` bytes exceed the limit.

    ``what`` says what needs them (the message starts with it); ``hint`` says how to need
    less.
    """
    limit, source = memory_limit(max_memory)
    if limit is None or needed <= limit:
        return
    raise VeilError(f"{what} needs about {format_bytes(needed)} of working memory, more than "
                    f"the limit of {format_bytes(limit)} ({source}); {hint or 'use less data'}"
                    " (or raise max_memory= / VEIL_MAX_MEMORY)")
