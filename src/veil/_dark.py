"""The dark channel prior's two statistics (He, Sun & Tang), shared by the single-scattering
baseline and restoration. A private leaf: imports only NumPy, SciPy and the optional
OpenCV fast path (``cv2.erode``, identical output).

References
----------
K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", IEEE TPAMI
33(12), 2011.
"""

from __future__ import annotations

import numpy as np

from ._opencv import minimum_filter

__all__ = ["airlight", "dark_channel"]


def dark_channel(img: np.ndarray, patch: int) -> np.ndarray:
    """He, Sun & Tang eq. (5): minimum over colour, then a ``patch × patch`` minimum filter.

    ``img`` is (H, W, C); the result is (H, W).
    """
    return minimum_filter(img.min(axis=-1), patch)


def airlight(img: np.ndarray, dark: np.ndarray, fraction: float = 0.001) -> np.ndarray:
    """He, Sun & Tang §4.4: the colour of the brightest input pixel among the brightest
    ``fraction`` of the dark channel (a copy, shape (C,))."""
    n = max(1, round(fraction * dark.size))
    idx = np.argpartition(dark.reshape(-1), dark.size - n)[-n:]
    flat = img.reshape(-1, img.shape[-1])[idx]
    return flat[np.argmax(flat.sum(axis=-1))].copy()
