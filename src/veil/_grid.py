"""Coarse-grid helpers shared by every renderer: the glow-scale rule, block means, and the
linear interpolation back to full resolution.

The wide multiple-scattering glow (tens of degrees) varies on a scale of hundreds of pixels,
so it is computed on a grid ``s`` times coarser and interpolated back; the direct signal stays
at full resolution. NumPy, ``veil.augment`` and ``veil.torch`` all take the rule from here so
they cannot drift apart. Imports only NumPy and ``_validate``.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from . import _validate

#: Largest number of pixels of the coarse glow grid chosen by :func:`glow_scale`
#: (1080p -> 8, 741x500 -> 4); the error against full resolution is in docs/media.md.
GLOW_GRID_PIXELS: int = 2 ** 15

#: Smallest side (pixels) the coarse grid keeps: small images stay at full resolution.
GLOW_GRID_MIN_SIDE: int = 32


def glow_scale(shape: tuple[int, int]) -> int:
    """Block size ``s`` (a power of two) of the coarse glow grid for an image of ``shape``."""
    s = 1
    while (shape[0] * shape[1] / (s * s) > GLOW_GRID_PIXELS
           and min(shape) / (2 * s) >= GLOW_GRID_MIN_SIDE):
        s *= 2
    return s


def kernel_scale(shape: tuple[int, int], radius: float, max_side: int) -> int:
    """Coarse-grid factor for a kernel of ``radius`` full-resolution pixels.

    :func:`glow_scale`, doubled until the kernel on the coarse grid (``radius / s``) has a side
    of at most ``max_side`` pixels, so no image size or pixel angle needs an oversized kernel.
    """
    s = glow_scale(shape)
    while 2 * math.ceil(radius / s) + 1 > max_side:
        s *= 2
    return s


def check_glow_scale(scale: Any, shape: tuple[int, int]) -> int:
    """``glow_scale=`` argument: ``"auto"`` / ``None`` for :func:`glow_scale`, else an int."""
    if scale is None or (isinstance(scale, str) and scale == "auto"):
        return glow_scale(shape)
    return _validate.check_int(scale, "glow_scale", minimum=1, maximum=max(1, min(shape)))


def downsample(x: np.ndarray, s: int) -> np.ndarray:
    """Block mean of an ``(H, W, C)`` array over ``s × s`` (edge-padded to a multiple of s).

    Pixel-area integration, the same as the kernels' (a coarse kernel with pixel angle s·α).
    """
    if s == 1:
        return x
    h, w = x.shape[:2]
    hp, wp = -(-h // s) * s, -(-w // s) * s
    if (hp, wp) != (h, w):
        x = np.pad(x, ((0, hp - h), (0, wp - w), (0, 0)), mode="edge")
    # Sums of strided slices: ~10x faster than .mean over two axes of a 5-D reshape.
    rows = x[0::s].copy()
    for i in range(1, s):
        rows += x[i::s]
    out = rows[:, 0::s].copy()
    for j in range(1, s):
        out += rows[:, j::s]
    out *= 1.0 / (s * s)
    return out


@functools.lru_cache(maxsize=32)
def interp_taps(n: int, nc: int, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation from ``nc`` coarse centres ``(k + 0.5)·s`` to ``n`` pixels.

    Returns the two coarse neighbours of every full pixel and the weight of the second
    (read-only arrays; clamped at the borders).
    """
    pos = np.clip((np.arange(n) + 0.5) / s - 0.5, 0.0, nc - 1.0)
    lo = np.minimum(np.floor(pos).astype(np.intp), max(nc - 2, 0))
    hi = np.minimum(lo + 1, nc - 1)
    frac = (pos - lo).astype(np.float32)
    for a in (lo, hi, frac):
        a.setflags(write=False)
    return lo, hi, frac


def upsample(x: np.ndarray, shape: tuple[int, int], s: int) -> np.ndarray:
    """Bilinear interpolation of a coarse ``(h, w, C)`` array back to ``shape`` (float32)."""
    if s == 1:
        return x
    return _interp_rows(x.astype(np.float32, copy=False), shape, s, 0, shape[0])


def _interp_rows(x: np.ndarray, shape: tuple[int, int], s: int, r0: int, r1: int
                 ) -> np.ndarray:
    # a + frac · (b − a) along each axis, in place on the gathered neighbours
    lo_r, hi_r, fr_r = interp_taps(shape[0], x.shape[0], s)
    lo_c, hi_c, fr_c = interp_taps(shape[1], x.shape[1], s)
    band = np.take(x, lo_r[r0:r1], axis=0)
    d = np.take(x, hi_r[r0:r1], axis=0)
    d -= band
    d *= fr_r[r0:r1, None, None]
    band += d
    b = np.take(band, lo_c, axis=1)
    e = np.take(band, hi_c, axis=1)
    e -= b
    e *= fr_c[None, :, None]
    b += e
    return b


def upsample_rows(x: np.ndarray, shape: tuple[int, int], s: int, r0: int, r1: int
                  ) -> np.ndarray:
    """Rows ``r0:r1`` of :func:`upsample` (float32), without the other rows.

    With OpenCV, where the grid divides the image and the band starts on a coarse row,
    ``cv2.resize`` (INTER_LINEAR: the same half-pixel alignment and edge clamping) of the
    coarse rows around the band (the same numbers, computed in one OpenCV call).
    """
    x = x.astype(np.float32, copy=False)
    if s == 1:
        return x[r0:r1]
    h, w = shape
    if (x.shape[0] * s == h and x.shape[1] * s == w and r0 % s == 0 and r1 % s == 0
            and 0 < x.shape[-1] <= 4):
        from ._opencv import opencv

        cv2 = opencv()
        if cv2 is not None:
            c0, c1 = r0 // s, r1 // s
            lo, hi = max(c0 - 1, 0), min(c1 + 1, x.shape[0])
            slab = np.ascontiguousarray(x[lo:hi])
            up = cv2.resize(slab, (w, (hi - lo) * s), interpolation=cv2.INTER_LINEAR)
            up = up.reshape((hi - lo) * s, w, -1)
            return up[(c0 - lo) * s:(c1 - lo) * s]
    return _interp_rows(x, shape, s, r0, r1)


def upsample_add(x: np.ndarray, out: np.ndarray, s: int, rows: int = 128) -> None:
    """``out += upsample(x, out.shape[:2], s)`` in blocks of ``rows`` rows.

    The same float32 interpolation as :func:`upsample`, without a full-size temporary.
    """
    if s == 1:
        out += x
        return
    h, w = out.shape[:2]
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        out[r0:r1] += upsample_rows(x, (h, w), s, r0, r1)
