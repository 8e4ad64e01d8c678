"""Noise rules shared by restoration and estimation: the Haar wavelet MAD estimate and the
quantization noise of integer (or integer-valued) images. Imports only NumPy."""

from __future__ import annotations

from typing import Any

import numpy as np

#: Median absolute deviation of a standard normal variable (the MAD-to-σ factor).
_MAD_NORMAL = 0.6744897501960817


def haar_mad(channel: np.ndarray) -> float:
    """Noise σ of a 2-D channel from its finest diagonal Haar detail (Donoho–Johnstone).

    ``σ = median(|HH|) / 0.6745``: the orthonormal transform keeps white noise's σ there, and
    edges barely move the median.
    """
    h, w = channel.shape
    if h < 2 or w < 2:
        return 0.0
    c = channel[: h // 2 * 2, : w // 2 * 2].astype(np.float64, copy=False)
    hh = (c[0::2, 0::2] - c[0::2, 1::2] - c[1::2, 0::2] + c[1::2, 1::2]) / 2.0
    return float(np.median(np.abs(hh)) / _MAD_NORMAL)


def noise_floor(image: Any) -> float:
    """Smallest noise σ to assume for ``image`` (float units).

    Quantization noise of integer images (step / sqrt(12)); a tiny floor for floats, so a
    noiseless float image is treated as nearly noiseless but never divides by zero.
    """
    dt = np.asarray(image).dtype
    if dt.kind in "iu":
        return 1.0 / (float(np.iinfo(dt).max) * np.sqrt(12.0))
    return 1e-4


def quantization_variance(image: Any, arr: np.ndarray) -> float:
    """Variance of uniform quantization noise (step² / 12) for integer or quantized input.

    ``image`` is the input as given (its dtype), ``arr`` its float values: float data on an
    8- or 16-bit grid (e.g. read from a file and divided by 255) counts as quantized.
    """
    dt = np.asarray(image).dtype
    if dt.kind in "iu":
        step = 1.0 / float(np.iinfo(dt).max)
        return step * step / 12.0
    if dt.kind == "f":
        sample = arr.ravel()[:: max(1, arr.size // 20000)]
        for levels in (255.0, 65535.0):
            if np.allclose(sample * levels, np.round(sample * levels), atol=1e-4, rtol=0):
                return 1.0 / (levels * levels * 12.0)
    return 0.0
