"""Blur degradations: any kernel, Gaussian, pillbox (kernels symmetric about both diagonals)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage, signal

from .._errors import VeilError
from .._validate import as_float_image, check_int, check_scalar
from ._frame import Pad, check_pad, grow_pad, prepare_frame

__all__ = ["blur", "gaussian_blur", "pillbox_blur", "pillbox_kernel"]


def blur(image: Any, kernel: Any, *, pad: Pad = "auto",
         channel_axis: int | None = None) -> np.ndarray:
    """Convolve with a given kernel, zero outside the frame (e.g. an APSF kernel).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``; the kernel is applied to every
        channel).
    kernel : array_like
        2-D kernel with odd sides (its centre pixel is the origin); it is used as given (not
        normalized: normalize it yourself if the mass must be kept).
    pad : "auto" or int
        Zero border policy; ``"auto"`` pads by the kernel's half-width where the zero margin
        is smaller, so the whole blurred object stays in the frame.
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        ``image * kernel`` (FFT convolution, :func:`scipy.signal.fftconvolve`).

    Raises
    ------
    VeilError
        A kernel that is not 2-D with odd sides, non-finite, or a bad image / ``pad``.

    Warnings
    --------
    The invariants k, P, B are only *approximately* blur invariant (SPEC §2 honesty note); the
    blur invariants of Flusser & Suk and E1 need a centrosymmetric kernel.

    Examples
    --------
    >>> from veil.degrade import embed
    >>> f = embed(np.ones((1, 1)), pad=2)
    >>> g = blur(f, np.full((3, 3), 1 / 9), pad=0)
    >>> round(float(g.sum()), 12)
    1.0
    """
    k = as_float_image(kernel, "kernel", min_ndim=2, max_ndim=2)
    if k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        raise VeilError(f"kernel must have odd sides so that its centre is a pixel, "
                        f"got shape {k.shape}")
    pad = check_pad(pad)
    work, finish = prepare_frame(image, channel_axis)
    work = grow_pad(work, (k.shape[0] // 2, k.shape[1] // 2), pad)
    if k.size == 1:
        return finish(work * k[0, 0])
    out = signal.fftconvolve(work, k[..., None], mode="same", axes=(0, 1))
    return finish(out)


def gaussian_blur(image: Any, sigma: float, *, truncate: float = 4.0, pad: Pad = "auto",
                  channel_axis: int | None = None) -> np.ndarray:
    """Isotropic Gaussian blur of standard deviation ``sigma`` pixels.

    The Gaussian is symmetric about both diagonals (SPEC §2), normalized to sum 1, and
    truncated at ``truncate · sigma`` (:func:`scipy.ndimage.gaussian_filter`, zero outside the
    frame).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    sigma : float
        Standard deviation in pixels, ``[0, 500]`` (0 returns the image).
    truncate : float
        Kernel half-width in units of ``sigma``, ``[1, 10]``.
    pad : "auto" or int
        Zero border policy (module docstring).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The blurred image; with enough zero border its sum equals the input's.

    Raises
    ------
    VeilError
        ``sigma`` or ``truncate`` out of range, bad image or ``pad``.

    Examples
    --------
    >>> from veil.degrade import embed
    >>> f = embed(np.ones((3, 3)), pad=10)
    >>> g = gaussian_blur(f, 1.5)
    >>> round(float(g.sum()), 10), g.shape
    (9.0, (23, 23))
    """
    sigma = check_scalar(sigma, "sigma", low=0.0, high=500.0)
    truncate = check_scalar(truncate, "truncate", low=1.0, high=10.0)
    pad = check_pad(pad)
    work, finish = prepare_frame(image, channel_axis)
    if sigma == 0:
        return finish(work)
    work = grow_pad(work, int(truncate * sigma + 0.5) + 1, pad)
    out = ndimage.gaussian_filter(work, sigma=(sigma, sigma, 0.0), truncate=truncate,
                                  mode="constant", cval=0.0)
    return finish(out)


def pillbox_kernel(radius: float, *, oversample: int | None = None) -> np.ndarray:
    """Pixel-area integrated disk of ``radius`` pixels, normalized to sum 1.

    Each kernel pixel holds the fraction of its unit square covered by the disk centred on the
    centre pixel's centre, estimated on an ``oversample × oversample`` sub-grid (error of a
    boundary pixel about ``1 / oversample``; the kernel stays exactly symmetric about both
    diagonals because the sub-grid is).

    Parameters
    ----------
    radius : float
        Disk radius in pixels, ``(0, 200]``.
    oversample : int, optional
        Sub-samples per pixel side (default: 64 for small disks, fewer for large ones,
        at least 8).

    Returns
    -------
    ndarray
        Square kernel of odd side ``2 ⌈radius⌉ + 1``.

    Raises
    ------
    VeilError
        ``radius`` or ``oversample`` out of range.

    Examples
    --------
    >>> k = pillbox_kernel(1.0)
    >>> k.shape, bool(np.allclose(k, k.T)), round(float(k.sum()), 12)
    ((3, 3), True, 1.0)
    """
    radius = check_scalar(radius, "radius", low=0.0, high=200.0, low_open=True)
    half = max(1, math.ceil(radius))
    side = 2 * half + 1
    if oversample is None:
        oversample = max(8, min(64, 2048 // side))
    s = check_int(oversample, "oversample", minimum=1, maximum=256)
    # sub-sample centres, symmetric about 0
    u = (np.arange(side * s) + 0.5) / s - side / 2.0
    inside = (u[:, None] ** 2 + u[None, :] ** 2) <= radius**2
    k = inside.reshape(side, s, side, s).sum(axis=(1, 3)).astype(np.float64)
    if k.sum() == 0:  # a disk smaller than the sub-grid: a delta
        k[half, half] = 1.0
    return k / k.sum()


def pillbox_blur(image: Any, radius: float, *, pad: Pad = "auto",
                 channel_axis: int | None = None) -> np.ndarray:
    """Uniform-disk (defocus) blur of ``radius`` pixels (kernel: :func:`pillbox_kernel`).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    radius : float
        Disk radius in pixels, ``(0, 200]``.
    pad : "auto" or int
        Zero border policy (module docstring).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The blurred image (mass kept when the zero border suffices).

    Raises
    ------
    VeilError
        ``radius`` out of range, bad image or ``pad``.

    Examples
    --------
    >>> from veil.degrade import embed
    >>> f = embed(np.ones((3, 3)), pad=4)
    >>> round(float(pillbox_blur(f, 2.5).sum()), 10)
    9.0
    """
    return blur(image, pillbox_kernel(radius), pad=pad, channel_axis=channel_axis)
