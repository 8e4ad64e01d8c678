"""Working-memory guard: estimate before allocating, refuse over a limit.

A private leaf (imports only NumPy, ``_errors``). The limit is ``VEIL_MEMORY_LIMIT`` when set
(bytes, or with a suffix ``K``, ``M``, ``G``, ``T``; ``0`` / ``none`` / ``off`` disables it),
otherwise :data:`AVAILABLE_FRACTION` of the memory available now (``MemAvailable`` of
``/proc/meminfo``, else the free physical pages); where neither can be read there is no
limit.
"""

from __future__ import annotations

import os
import re
from typing import Any

import numpy as np

from ._errors import VeilError

__all__ = ["AVAILABLE_FRACTION", "ENV", "available_memory", "check_memory", "image_bytes",
           "memory_limit"]

#: The environment variable that sets the limit.
ENV = "VEIL_MEMORY_LIMIT"

#: Share of the available memory one call may plan to use when no limit is set.
AVAILABLE_FRACTION: float = 0.8

_UNITS = {"": 1, "B": 1, "K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30, "T": 2 ** 40}


def available_memory() -> int | None:
    """Bytes of memory available to new allocations now, or None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def _parse(text: str) -> int | None:
    value = text.strip().upper()
    if value in ("0", "NONE", "OFF", "INF", ""):
        return None
    m = re.fullmatch(r"([0-9]*\.?[0-9]+)\s*([KMGT]?)I?B?", value)
    if not m:
        raise VeilError(f"{ENV}={text!r} is not a size: give bytes or a number with K, M, G "
                        "or T (e.g. 4G); 0 or 'none' disables the limit")
    return int(float(m.group(1)) * _UNITS[m.group(2)])


def memory_limit() -> tuple[int | None, str]:
    """``(limit in bytes or None, where it comes from)``."""
    env = os.environ.get(ENV)
    if env is not None:
        return _parse(env), f"{ENV}={env}"
    avail = available_memory()
    if avail is None:
        return None, "available memory unknown"
    return int(AVAILABLE_FRACTION * avail), (
        f"{AVAILABLE_FRACTION:.0%} of the {_size(avail)} available")


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"


def check_memory(nbytes: float, what: str) -> None:
    """Raise :class:`veil.VeilError` when ``what`` would need more than the limit.

    Examples
    --------
    >>> check_memory(1024, "a tiny image")  # far below any limit
    """
    limit, source = memory_limit()
    if limit is not None and nbytes > limit:
        raise VeilError(f"{what} needs about {_size(nbytes)} of working memory, more than "
                        f"the limit of {_size(limit)} ({source}); process the image in tiles "
                        f"(veil.batch), use a smaller image, or raise {ENV} (e.g. {ENV}=16G)")


def image_bytes(image: Any) -> tuple[float, bool]:
    """``(bytes of the image as float64, whether it is float64 already)`` without copying.

    Objects without a shape (nested lists) are converted to find it.
    """
    shape = getattr(image, "shape", None)
    dtype = getattr(image, "dtype", None)
    try:
        if shape is None or dtype is None:
            arr = np.asarray(image)
            shape, dtype = arr.shape, arr.dtype
        n = 1
        for d in shape:
            n *= int(d)
        return 8.0 * n, np.dtype(dtype) == np.float64
    except (TypeError, ValueError):
        return 0.0, True  # not an array: the image check that follows says why
