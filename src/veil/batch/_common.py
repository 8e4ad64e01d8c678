"""Small helpers shared by the modules of :mod:`veil.batch` (no public API)."""

from __future__ import annotations

from typing import Any

import numpy as np


def plain(value: Any) -> Any:
    """NumPy scalars → Python scalars (JSON-able, and equal after a JSON round trip)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    return value


def error_text(exc: BaseException) -> str:
    """``"Type: message"`` on one line, for the manifest and the command line."""
    text = str(exc).strip().replace("\n", " ")
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
