"""Radiometric degradations: contrast change ``g = η f`` and additive Gaussian noise."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_bool, check_scalar
from ._frame import prepare_frame, rng_from_seed

__all__ = ["add_noise", "contrast"]


def contrast(image: Any, eta: float, *, channel_axis: int | None = None) -> np.ndarray:
    """Global contrast change ``g = η f`` (thesis §1.1, SPEC §2).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    eta : float
        Gain, ``0 < η ≤ 1e6``.
    channel_axis : int, optional
        Channel axis of a colour image; every channel gets the same gain.

    Returns
    -------
    ndarray
        ``η · image``, in the input's dtype family (integers clip at their maximum).

    Raises
    ------
    VeilError
        ``eta`` not in ``(0, 1e6]`` or a bad image.

    Examples
    --------
    >>> contrast(np.ones((2, 2)), 0.5)
    array([[0.5, 0.5],
           [0.5, 0.5]])
    """
    eta = check_scalar(eta, "eta", low=0.0, high=1e6, low_open=True)
    work, finish = prepare_frame(image, channel_axis)
    return finish(work * eta)


def add_noise(image: Any, sigma: float | None = None, *, snr_db: float | None = None,
              seed: int | np.random.Generator | None = None, clip: bool = False,
              where: Any = None, channel_axis: int | None = None) -> np.ndarray:
    """Add white Gaussian noise of standard deviation ``sigma`` (or at ``snr_db``).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``; independent noise per channel).
    sigma : float, optional
        Noise standard deviation in image units (``[0, 1]`` scale for integer images; the
        thesis's σ = 3.18 grey levels is ``3.18 / 255 ≈ 0.0125``), ``[0, 1e6]``.
    snr_db : float, optional
        Instead of ``sigma``: signal-to-noise ratio ``10 log10(mean(f²) / σ²)`` in decibels,
        ``[-60, 200]``, with ``mean(f²)`` over every pixel of the array as given (so a large
        zero background lowers the signal power; compute before embedding if that matters).
    seed : int or numpy.random.Generator, optional
        Random seed or generator (results are reproducible for a given seed).
    clip : bool
        Clip negative results to 0 (the noise is otherwise zero-mean and unclipped).
    where : array_like of bool, optional
        ``(H, W)`` mask of the pixels that get noise (default: all). Use it to model a sensor
        that covers only the image frame, not the zero background an image is embedded in
        (the SNR's signal power is then taken over the masked pixels).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The noisy image (integer input comes back clipped and rounded).

    Raises
    ------
    VeilError
        Neither or both of ``sigma`` / ``snr_db``, out of range, or ``snr_db`` on an all-zero
        image.

    Warnings
    --------
    The noise covers the zero background too: with moments of high order, far-away noisy
    background pixels carry large weights, which is the main reason moment invariants degrade
    under noise.

    Examples
    --------
    >>> g = add_noise(np.zeros((100, 100)), 0.1, seed=0)
    >>> round(float(g.std()), 1)
    0.1
    """
    if (sigma is None) == (snr_db is None):
        raise VeilError("give exactly one of sigma or snr_db")
    work, finish = prepare_frame(image, channel_axis)
    mask = None
    if where is not None:
        mask = np.asarray(where)
        if mask.dtype != bool or mask.shape != work.shape[:2]:
            raise VeilError(f"where must be a boolean mask of shape {work.shape[:2]}, got "
                            f"{mask.dtype} {mask.shape}")
        if not mask.any():
            raise VeilError("where selects no pixel; give a mask with at least one True")
    if sigma is not None:
        s = check_scalar(sigma, "sigma", low=0.0, high=1e6)
    else:
        snr = check_scalar(snr_db, "snr_db", low=-60.0, high=200.0)
        power = float(np.mean(work**2 if mask is None else work[mask] ** 2))
        if power == 0:
            raise VeilError("snr_db needs a non-zero image (its mean power is 0); "
                            "give sigma instead")
        s = math.sqrt(power / 10.0 ** (snr / 10.0))
    rng = rng_from_seed(seed)
    noise = rng.normal(0.0, s, size=work.shape) if s > 0 else np.zeros_like(work)
    if mask is not None:
        noise *= mask[..., None]
    out = work + noise
    if check_bool(clip, "clip"):
        np.maximum(out, 0.0, out=out)
    return finish(out)
