"""Guided image filter (He, Sun & Tang) on box filters — a private helper.

A small implementation on box means (:func:`veil._opencv.box_mean`: ``cv2.boxFilter`` when
OpenCV is installed, :func:`scipy.ndimage.uniform_filter` otherwise), cross-checked against a
brute-force filter in ``tests/restore/test_restore_medium.py``. ``cv2.ximgproc.guidedFilter``
(opencv-contrib only) is not used: its borders differ from these ('nearest'), and the box
means give most of its speed.

References
----------
K. He, J. Sun, X. Tang, "Guided image filtering", IEEE TPAMI 35(6), 1397–1409, 2013,
eqs. (7)–(8) (gray guide) and (19)–(21) (colour guide).
K. He, J. Sun, "Fast guided filter", arXiv:1505.00996, 2015 (the ``subsample`` option).
"""

from __future__ import annotations

import numpy as np

from ._grid import downsample, upsample
from ._opencv import box_mean

__all__ = ["auto_subsample", "guided_filter"]


def auto_subsample(shape: tuple[int, int], radius: int) -> int:
    """Subsampling of the fast guided filter: 1 up to 2^17 pixels, else min(4, radius // 8)."""
    return 1 if shape[0] * shape[1] <= 2 ** 17 else max(1, min(4, radius // 8))


def _block_mean(x: np.ndarray, s: int) -> np.ndarray:
    # Block means over s x s (pixel centres stay aligned: coarse centre at (k + 0.5)·s).
    out = downsample(x if x.ndim == 3 else x[..., None], s).astype(np.float64)
    return out if x.ndim == 3 else out[..., 0]


def _bilinear_up(x: np.ndarray, shape: tuple[int, int], s: int) -> np.ndarray:
    # Bilinear interpolation back to the full grid.
    out = upsample(x if x.ndim == 3 else x[..., None], shape, s).astype(np.float64)
    return out if x.ndim == 3 else out[..., 0]


def _solve_symmetric3(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    # Symmetric 3x3 systems per pixel by the adjugate (Cramer): several times faster than
    # np.linalg.solve on millions of tiny systems; Σ + εI is positive definite.
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 1], m[..., 1, 2], m[..., 2, 2]
    i00 = d * f - e * e
    i01 = c * e - b * f
    i02 = b * e - c * d
    i11 = a * f - c * c
    i12 = b * c - a * e
    i22 = a * d - b * b
    det = a * i00 + b * i01 + c * i02
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = np.stack([i00 * x + i01 * y + i02 * z,
                    i01 * x + i11 * y + i12 * z,
                    i02 * x + i12 * y + i22 * z], axis=-1)
    return out / det[..., None]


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
        guide = _block_mean(guide, subsample)
        src = _block_mean(src, subsample)
        radius = max(1, round(radius / subsample))
    r = int(radius)
    mean_p = box_mean(src, r)
    if guide.ndim == 2:
        mean_i = box_mean(guide, r)
        cov_ip = box_mean(guide * src, r) - mean_i * mean_p
        var_i = box_mean(guide * guide, r) - mean_i * mean_i
        a = cov_ip / (var_i + eps)
        b = mean_p - a * mean_i
        mean_a, mean_b = box_mean(a, r), box_mean(b, r)
        if subsample > 1:
            mean_a = _bilinear_up(mean_a, shape, subsample)
            mean_b = _bilinear_up(mean_b, shape, subsample)
        return mean_a * full_guide + mean_b
    # Colour guide: a is a 3-vector per pixel, (Σ + εU)^{-1} cov(I, p)  (eq. 19).
    mean_i = box_mean(guide, r)
    cov_ip = box_mean(guide * src[..., None], r) - mean_i * mean_p[..., None]
    c = guide.shape[-1]
    sigma = np.empty((*guide.shape[:2], c, c))
    for m in range(c):
        for n in range(m, c):
            v = box_mean(guide[..., m] * guide[..., n], r) - mean_i[..., m] * mean_i[..., n]
            sigma[..., m, n] = v
            sigma[..., n, m] = v
    sigma += eps * np.eye(c)
    if c == 3:
        a = _solve_symmetric3(sigma, cov_ip)
    else:
        a = np.linalg.solve(sigma, cov_ip[..., None])[..., 0]
    b = mean_p - np.einsum("...c,...c->...", a, mean_i)
    mean_a, mean_b = box_mean(a, r), box_mean(b, r)
    if subsample > 1:
        mean_a = _bilinear_up(mean_a, shape, subsample)
        mean_b = _bilinear_up(mean_b, shape, subsample)
    return np.einsum("...c,...c->...", mean_a, full_guide) + mean_b
