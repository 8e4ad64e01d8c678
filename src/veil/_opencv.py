"""OpenCV fast paths, when OpenCV is installed (``pip install 'veil[fast]'``).

A private leaf: :func:`box_mean` and :func:`minimum_filter` call ``cv2.boxFilter`` /
``cv2.erode`` when ``cv2`` imports, else SciPy's ``uniform_filter`` / ``minimum_filter`` —
the same windows and the same 'nearest' (replicate) borders. The minimum filter is exact
either way; the box mean differs by rounding only (≤ 1e-14 for values in [0, 1]; OpenCV
sums running windows). Setting the environment variable ``VEIL_NO_OPENCV=1`` forces the
SciPy path (tests and benchmarks compare the two).
"""

from __future__ import annotations

import functools
import os
from types import ModuleType

import numpy as np
from scipy import ndimage

__all__ = ["box_mean", "minimum_filter", "opencv"]

#: Largest channel count OpenCV's filters take in one call (CV_CN_MAX).
_MAX_CHANNELS = 512


@functools.lru_cache(maxsize=1)
def _import_cv2() -> ModuleType | None:
    try:
        import cv2
    except ImportError:
        return None
    return cv2


def opencv() -> ModuleType | None:
    """The ``cv2`` module, or None when it is not installed or ``VEIL_NO_OPENCV`` is set."""
    if os.environ.get("VEIL_NO_OPENCV", "") not in ("", "0"):
        return None
    return _import_cv2()


def _usable(cv2: ModuleType | None, x: np.ndarray) -> bool:
    return (cv2 is not None and x.dtype in (np.float32, np.float64) and 2 <= x.ndim <= 3
            and (x.ndim == 2 or x.shape[2] <= _MAX_CHANNELS) and min(x.shape[:2]) > 0)


def box_mean(x: np.ndarray, radius: int) -> np.ndarray:
    """Mean over a ``(2r+1)²`` window of each channel of ``x`` ((H, W) or (H, W, C)),
    'nearest' borders (the mean of a constant stays exact)."""
    cv2 = opencv()
    size = 2 * int(radius) + 1
    if _usable(cv2, x):
        assert cv2 is not None
        out = cv2.boxFilter(np.ascontiguousarray(x), -1, (size, size), normalize=True,
                            borderType=cv2.BORDER_REPLICATE)
        return out.reshape(x.shape)
    return ndimage.uniform_filter(x, size=(size, size) + (1,) * (x.ndim - 2), mode="nearest")


def minimum_filter(x: np.ndarray, size: int) -> np.ndarray:
    """Minimum over a ``size × size`` window of a 2-D array, 'nearest' borders (exact)."""
    cv2 = opencv()
    size = int(size)
    if _usable(cv2, x) and x.ndim == 2 and size % 2 == 1:
        assert cv2 is not None
        return cv2.erode(np.ascontiguousarray(x), np.ones((size, size), np.uint8),
                         borderType=cv2.BORDER_REPLICATE)
    return ndimage.minimum_filter(x, size=size, mode="nearest")
