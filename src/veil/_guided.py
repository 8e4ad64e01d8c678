"""Guided image filter (He, Sun & Tang) on box filters — a private helper.

No maintained guided filter is among veil's dependencies (``cv2.ximgproc`` ships only with
opencv-contrib, which is not installed), so this is a small implementation on
:func:`scipy.ndimage.uniform_filter`, cross-checked in ``tests/test_restore_medium.py``.

References
----------
K. He, J. Sun, X. Tang, "Guided image filtering", IEEE TPAMI 35(6), 1397–1409, 2013,
eqs. (7)–(8) (gray guide) and (19)–(21) (colour guide).
K. He, J. Sun, "Fast guided filter", arXiv:1505.00996, 2015 (the ``subsample`` option).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["guided_filter"]


def _box(x: np.ndarray, r: int) -> np.ndarray:
    # Mean over a (2r+1)^2 window; 'nearest' borders keep the mean of a constant exact.
    size = (2 * r + 1, 2 * r + 1) + (1,) * (x.ndim - 2)
    return ndimage.uniform_filter(x, size=size, mode="nearest")


def _resize(x: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    # Bilinear resampling with pixel centres aligned (x = j + 0.5 convention).
    zy, zx = shape[0] / x.shape[0], shape[1] / x.shape[1]
    iy = (np.arange(shape[0]) + 0.5) / zy - 0.5
    ix = (np.arange(shape[1]) + 0.5) / zx - 0.5
    coords = np.meshgrid(iy, ix, indexing="ij")
    if x.ndim == 2:
        return ndimage.map_coordinates(x, coords, order=1, mode="nearest")
    return np.stack([ndimage.map_coordinates(x[..., c], coords, order=1, mode="nearest")
                     for c in range(x.shape[-1])], axis=-1)


def guided_filter(guide: np.ndarray, src: np.ndarray, radius: int, eps: float, *,
                  subsample: int = 1) -> np.ndarray:
    """Filter ``src`` (H, W) edge-preservingly, following the edges of ``guide``.

    ``guide`` is (H, W) or (H, W, 3); the output is ``mean(a)·I + mean(b)`` with the local
    linear coefficients (a, b) of He et al. (2013), eqs. (7)–(8) or (19)–(21).
    ``subsample > 1`` computes (a, b) on a grid ``subsample`` times coarser and upsamples
    them bilinearly (He & Sun 2015): an approximation, close when ``radius`` is large.
    """
    guide = np.asarray(guide, dtype=np.float64)
    src = np.asarray(src, dtype=np.float64)
    full_guide = guide
    shape = src.shape
    if subsample > 1:
        small = (max(1, round(shape[0] / subsample)), max(1, round(shape[1] / subsample)))
        guide = _resize(guide, small)
        src = _resize(src, small)
        radius = max(1, round(radius / subsample))
    r = int(radius)
    mean_p = _box(src, r)
    if guide.ndim == 2:
        mean_i = _box(guide, r)
        cov_ip = _box(guide * src, r) - mean_i * mean_p
        var_i = _box(guide * guide, r) - mean_i * mean_i
        a = cov_ip / (var_i + eps)
        b = mean_p - a * mean_i
        mean_a, mean_b = _box(a, r), _box(b, r)
        if subsample > 1:
            mean_a, mean_b = _resize(mean_a, shape), _resize(mean_b, shape)
        return mean_a * full_guide + mean_b
    # Colour guide: a is a 3-vector per pixel, (Σ + εU)^{-1} cov(I, p)  (eq. 19).
    mean_i = _box(guide, r)
    cov_ip = _box(guide * src[..., None], r) - mean_i * mean_p[..., None]
    c = guide.shape[-1]
    sigma = np.empty((*guide.shape[:2], c, c))
    for m in range(c):
        for n in range(m, c):
            v = _box(guide[..., m] * guide[..., n], r) - mean_i[..., m] * mean_i[..., n]
            sigma[..., m, n] = v
            sigma[..., n, m] = v
    sigma += eps * np.eye(c)
    a = np.linalg.solve(sigma, cov_ip[..., None])[..., 0]
    b = mean_p - np.einsum("...c,...c->...", a, mean_i)
    mean_a, mean_b = _box(a, r), _box(b, r)
    if subsample > 1:
        mean_a, mean_b = _resize(mean_a, shape), _resize(mean_b, shape)
    return np.einsum("...c,...c->...", mean_a, full_guide) + mean_b
