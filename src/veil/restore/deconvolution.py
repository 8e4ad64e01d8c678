"""Deconvolution with a known or estimated APSF (SPEC §4 application 3).

- :func:`deconvolve` — Wiener, Tikhonov (GCV) or Richardson–Lucy with a known kernel.
- :func:`unweather` — undo :func:`veil.simulate.weather` for given (T, q).
- :func:`estimate_noise` — white-noise σ from the image alone.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from .. import _validate
from .._convolution import (
    as_channels,
    check_image,
    check_image_scratch,
    check_kernel,
    convolve_array,
    convolve_eigen,
    dct_forward,
    dct_inverse,
    dct_lambda,
    finish_output,
    from_channels,
    is_symmetric,
    work_dtype,
)
from .._errors import VeilError
from .._noise import haar_mad, noise_floor
from ..simulate import weather_eigenvalues

#: Methods accepted by :func:`deconvolve`.
DECONVOLVE_METHODS = ("wiener", "richardson_lucy", "tikhonov")


def estimate_noise(image: Any, *, channel_axis: int | None = -1,
                   average: bool = True) -> float | np.ndarray:
    """Standard deviation of additive white Gaussian noise, from the image alone.

    Wavelet median absolute deviation (Donoho & Johnstone 1994): the finest diagonal
    (HH) Haar detail coefficients are mostly noise, and their median absolute value divided
    by 0.6745 estimates σ. The same estimator as :func:`skimage.restoration.estimate_sigma`,
    with the Haar wavelet so that PyWavelets is not needed.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Integer images are scaled to [0, 1] first, so σ is in those units.
    channel_axis : int or None
        Colour axis of a 3-D image.
    average : bool
        Return the mean σ over channels (True) or one σ per channel.

    Returns
    -------
    float or (C,) ndarray

    Raises
    ------
    VeilError
        Bad image.

    Notes
    -----
    Weak point: fine diagonal texture (or a blur-free checkerboard) reads as noise, so σ is
    over-estimated on such images; strongly blurred images have almost no HH signal and are
    estimated well.

    References
    ----------
    D. L. Donoho and I. M. Johnstone, "Ideal spatial adaptation by wavelet shrinkage",
    Biometrika 81(3), 1994.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> noisy = 0.5 + rng.normal(0, 0.05, (256, 256))
    >>> round(estimate_noise(noisy), 2)
    0.05
    """
    if not isinstance(average, (bool, np.bool_)):
        raise VeilError(f"average must be True or False, got {average!r}")
    arr = check_image(image, channel_axis)
    if arr.ndim == 2:
        return haar_mad(arr)
    sig = np.array([haar_mad(arr[..., c]) for c in range(arr.shape[-1])])
    return float(sig.mean()) if average else sig


_BIN_CACHE: dict[tuple[int, int], tuple[np.ndarray, int]] = {}


def _radial_bins(shape: tuple[int, int]) -> tuple[np.ndarray, int]:
    # Log-spaced radial bins of DCT frequency rho = sqrt((k/H)^2 + (l/W)^2); bin 0 is DC.
    hit = _BIN_CACHE.get(shape)
    if hit is not None:
        return hit
    h, w = shape
    rho = np.hypot(np.arange(h)[:, None] / h, np.arange(w)[None, :] / w)
    lo = 1.0 / max(h, w)
    edges = np.geomspace(lo * 0.999, np.sqrt(2.0) * 1.001, 65)
    idx = np.searchsorted(edges, rho.ravel(), side="right").astype(np.intp)
    idx[rho.ravel() == 0] = 0
    out = (idx.reshape(shape), int(edges.size + 1))
    if len(_BIN_CACHE) > 8:
        _BIN_CACHE.clear()
    _BIN_CACHE[shape] = out
    return out


#: Per-bin counts and mean λ² of cached (read-only) eigenvalue arrays, by identity.
_LAM_BIN_CACHE: dict[int, tuple[Any, np.ndarray, np.ndarray]] = {}


def _lam_bins(lam: np.ndarray, flat: np.ndarray, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients per radial bin and the bin means of ``λ²`` (kept for a read-only ``lam``:
    the spectrum cache hands the same array to every call)."""
    hit = _LAM_BIN_CACHE.get(id(lam))
    if hit is not None and hit[0]() is lam and hit[1].size == nb:
        return hit[1], hit[2]
    counts = np.bincount(flat, minlength=nb).astype(np.float64)
    counts[counts == 0] = 1.0
    lam2 = np.bincount(flat, weights=(lam.astype(np.float64) ** 2).ravel(), minlength=nb) / counts
    lam2 = np.maximum(lam2, 1e-300)
    if not lam.flags.writeable:
        if len(_LAM_BIN_CACHE) > 8:
            _LAM_BIN_CACHE.clear()
        _LAM_BIN_CACHE[id(lam)] = (weakref.ref(lam), counts, lam2)
    return counts, lam2


def _wiener_gain(spec: np.ndarray, lam: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Per-coefficient Wiener filter from the observed power (no hand tuning).

    Model ``G = λ F + N`` with white noise ``E|N|² = σ²`` per orthonormal coefficient. The
    radially averaged observed power ``S_g(ρ)`` gives the signal power
    ``S_f(ρ) = max(S_g − σ², 0) / mean(λ²)`` and ``W = λ S_f / (λ² S_f + σ²)``.
    """
    idx, nb = _radial_bins(lam.shape)
    flat = idx.ravel()
    counts, lam2 = _lam_bins(lam, flat, nb)
    gains = np.empty(spec.shape, dtype=spec.dtype)
    den = np.empty(lam.shape, dtype=spec.dtype)
    lam_sq = lam * lam
    for c in range(spec.shape[0]):
        pw = np.bincount(flat, weights=(spec[c].astype(np.float64) ** 2).ravel(),
                         minlength=nb) / counts
        s2 = float(sigma[c]) ** 2
        sf = (np.maximum(pw - s2, 0.0) / lam2).astype(spec.dtype)
        # W = λ S_f / (λ² S_f + σ²) without full-size temporaries (same operations)
        sf_px = gains[c]
        np.take(sf, idx, out=sf_px)
        np.multiply(lam_sq, sf_px, out=den)
        den += spec.dtype.type(s2)
        sf_px *= lam
        np.divide(sf_px, den, out=sf_px)
    return gains


def _laplacian_eigs(shape: tuple[int, int], dtype: np.dtype) -> np.ndarray:
    h, w = shape
    ky = 2.0 - 2.0 * np.cos(np.pi * np.arange(h) / h)
    kx = 2.0 - 2.0 * np.cos(np.pi * np.arange(w) / w)
    return (ky[:, None] + kx[None, :]).astype(dtype)


def _gcv_alpha(spec: np.ndarray, lam: np.ndarray, reg: np.ndarray) -> float:
    # Generalized cross-validation (Golub, Heath & Wahba 1979) on a log grid; the filter is
    # diagonal in the DCT basis, so each trial costs a few vector operations.
    lam2 = (lam.astype(np.float64) ** 2).ravel()
    reg2 = (reg.astype(np.float64) ** 2).ravel()
    g2 = (spec.astype(np.float64) ** 2).reshape(spec.shape[0], -1).sum(axis=0)
    best, best_alpha = np.inf, 1e-3
    for alpha in np.geomspace(1e-9, 1e1, 41):
        one_minus = alpha * reg2 / (lam2 + alpha * reg2)
        score = float(np.dot(one_minus**2, g2)) / float(one_minus.sum()) ** 2
        if score < best:
            best, best_alpha = score, float(alpha)
    return best_alpha


def _richardson_lucy(arr: np.ndarray, operator: tuple[str, np.ndarray], iterations: int,
                     sigma: float, dtype: np.dtype, workers: int) -> tuple[np.ndarray, int]:
    # Richardson (1972), Lucy (1974): x <- x * (h^T * (g / (h * x))). Early stop
    # (discrepancy principle): once the residual's RMS reaches the noise level, further
    # iterations only fit noise.
    kind, value = operator
    prec = "double" if dtype == np.float64 else "single"

    def forward(x: np.ndarray) -> np.ndarray:
        if kind == "eigen":
            return convolve_eigen(x, value, workers)
        return convolve_array(x, value, precision=prec, workers=workers)

    def adjoint(x: np.ndarray) -> np.ndarray:
        if kind == "eigen":  # symmetric: h^T = h
            return convolve_eigen(x, value, workers)
        return convolve_array(x, value[::-1, ::-1], precision=prec, workers=workers)

    g = np.maximum(arr.astype(dtype, copy=False), 0)
    eps = dtype.type(1e-6)
    x = np.full_like(g, g.mean()) if g.mean() > 0 else g.copy()
    for it in range(1, iterations + 1):
        est = forward(x)
        resid = float(np.sqrt(np.mean((est - g) ** 2)))
        if resid <= sigma:
            return x, it - 1
        x = x * adjoint(g / np.maximum(est, eps))
    return x, iterations


def deconvolve(
    image: Any,
    kernel: Any,
    *,
    method: str = "wiener",
    balance: float | None = None,
    noise: float | None = None,
    iterations: int = 50,
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Restore ``f`` from ``g = f * h + n`` with a known kernel ``h`` (SPEC §4 app. 3).

    The blur model is the one :func:`veil.simulate.convolve` applies: reflect borders. For a
    kernel symmetric about both axes (every APSF kernel) the orthonormal DCT diagonalizes it
    exactly (``DCT(g) = λ DCT(f)``, :func:`veil.simulate.dct_eigenvalues`), so the linear
    methods are exact filters in that basis and border ringing of a periodic FFT is avoided;
    other kernels are handled by the FFT of the image's mirror extension (2H × 2W).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Degraded image; uint8 / uint16 / float (dtype kept).
    kernel : (kh, kw) array_like
        The blur kernel, odd-sized, e.g. :func:`veil.simulate.weather_kernel`.
    method : {"wiener", "richardson_lucy", "tikhonov"}
        ``"wiener"``: with ``balance=None`` the filter ``λ S_f / (λ² S_f + σ²)``, the signal
        power ``S_f`` estimated from the image's radially averaged power spectrum minus the
        noise (no tuning); with a number, ``λ / (λ² + balance)``. ``"tikhonov"``:
        ``λ / (λ² + α |Δ|²)`` (Laplacian smoothness), ``α = balance`` or chosen by
        generalized cross-validation. ``"richardson_lucy"``: the multiplicative EM
        iteration for non-negative images, stopped early when the residual reaches the noise
        level (discrepancy principle) or after ``iterations``.
    balance : float or None
        Regularization weight (see ``method``); ``None``: automatic.
    noise : float or None
        Noise σ in float-image units; ``None``: :func:`estimate_noise` per channel, floored at
        the quantization noise of integer inputs (1e-4 for floats).
    iterations : int
        Maximum Richardson–Lucy iterations.
    precision : {"auto", "single", "double"}
        ``"auto"``: float32 unless the input is float64.
    channel_axis : int or None
        Colour axis of a 3-D image.
    workers : int
        Threads for :mod:`scipy.fft`.

    Returns
    -------
    ndarray
        Same shape and dtype as ``image``; integer outputs are clipped, float outputs are not
        (ringing may leave values slightly outside [0, 1]).

    Raises
    ------
    VeilError
        Bad image or kernel, unknown method, negative ``balance`` / ``noise``.

    Notes
    -----
    Weak points: the noise estimate assumes white noise (JPEG artefacts are not white); the
    automatic Wiener filter uses a radially averaged power spectrum (anisotropic scenes lose
    a little); deconvolution amplifies any error in the kernel — a wrong T or q makes halos.

    References
    ----------
    N. Wiener, *Extrapolation, Interpolation, and Smoothing of Stationary Time Series*, 1949.
    W. H. Richardson, JOSA 62(1), 1972; L. B. Lucy, Astron. J. 79, 1974.
    G. H. Golub, M. Heath, G. Wahba, Technometrics 21(2), 1979 (GCV).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.simulate import convolve
    >>> rng = np.random.default_rng(0)
    >>> f = rng.random((64, 64))
    >>> k = np.outer([1, 4, 6, 4, 1], [1, 4, 6, 4, 1]) / 256.0
    >>> g = convolve(f, k)
    >>> r = deconvolve(g, k, method="tikhonov")
    >>> bool(np.abs(r - f).mean() < np.abs(g - f).mean())
    True
    """
    dtype = np.dtype(work_dtype(image, precision))
    arr, owned = _checked(image, channel_axis, dtype, method)
    k = check_kernel(kernel)
    return _deconvolve(image, arr, ("kernel", k), dtype, method=method, balance=balance,
                       noise=noise, iterations=iterations, channel_axis=channel_axis,
                       workers=workers, owned=owned)


def _checked(image: Any, channel_axis: int | None, dtype: np.dtype, method: str
             ) -> tuple[np.ndarray, bool]:
    """The checked image and whether it may serve as the DCT's scratch. Richardson–Lucy keeps
    the channels-last layout: its means (the early stop) sum in memory order."""
    if isinstance(method, str) and method == "richardson_lucy":
        return check_image(image, channel_axis, dtype=dtype.type), False
    return check_image_scratch(image, channel_axis, dtype=dtype.type)


def _deconvolve(image: Any, arr: np.ndarray, operator: tuple[str, np.ndarray],
                dtype: np.dtype, *, method: str, balance: float | None, noise: float | None,
                iterations: int, channel_axis: int | None, workers: int,
                owned: bool = False) -> np.ndarray:
    """:func:`deconvolve` of the checked image ``arr`` by ``("kernel", k)`` or by a
    symmetric operator's DCT eigenvalues ``("eigen", λ)`` (:func:`unweather`'s split
    kernel)."""
    from scipy import fft as sfft

    _validate.check_choice(method, "method", DECONVOLVE_METHODS)
    iterations = _validate.check_int(iterations, "iterations", minimum=1)
    workers = _validate.check_int(workers, "workers")
    if balance is not None:
        balance = _validate.check_scalar(balance, "balance", low=0.0)
    kind, k = operator
    if noise is None:
        sig = np.atleast_1d(estimate_noise(arr, channel_axis=-1, average=False))
        sigma = np.maximum(sig, noise_floor(image))
    else:
        sigma = np.full(1 if arr.ndim == 2 else arr.shape[-1],
                        _validate.check_scalar(noise, "noise", low=0.0))
    if method == "richardson_lucy":
        out, _ = _richardson_lucy(arr, operator, iterations, float(np.mean(sigma)), dtype,
                                  workers)
        return finish_output(out, image, channel_axis)

    if kind == "eigen" or is_symmetric(k):
        lam = k.astype(dtype, copy=False) if kind == "eigen" else dct_lambda(k, arr.shape[:2],
                                                                             dtype)
        # the converted copy is the transform's scratch (never the caller's own array)
        spec = dct_forward(arr, workers, scratch=owned)
        back = lambda s: dct_inverse(s, arr.ndim, workers)  # noqa: E731
        real = True
    else:
        # Mirror extension to 2H x 2W is periodic, so the circular FFT model matches the
        # reflect-border blur exactly.
        h, w = arr.shape[:2]
        stack = as_channels(arr)
        ext = np.concatenate([stack, stack[:, ::-1]], axis=1)
        ext = np.concatenate([ext, ext[:, :, ::-1]], axis=2)
        kp = np.zeros((2 * h, 2 * w))
        kh, kw = k.shape
        big = np.pad(k, ((0, max(0, 2 * h - kh)), (0, max(0, 2 * w - kw))))
        for i in range(0, big.shape[0], 2 * h):  # fold kernels wider than the period
            for j in range(0, big.shape[1], 2 * w):
                blk = big[i:i + 2 * h, j:j + 2 * w]
                kp[:blk.shape[0], :blk.shape[1]] += blk
        kp = np.roll(kp, (-(kh // 2), -(kw // 2)), axis=(0, 1))
        lam = sfft.rfft2(kp, workers=workers)
        spec = sfft.rfft2(ext, workers=workers)
        real = False

        def back(s: np.ndarray) -> np.ndarray:
            full = sfft.irfft2(s, s=(2 * h, 2 * w), workers=workers)[:, :h, :w]
            return from_channels(full, arr.ndim)

    if method == "wiener" and balance is None:
        if real:
            gain = _wiener_gain(spec, lam, sigma)
        else:
            # Same estimator on the mirror-extended spectrum (power per rFFT coefficient
            # scales with the 4HW samples).
            n = 4.0 * arr.shape[0] * arr.shape[1]
            mag = np.abs(lam)
            pw = np.abs(spec) ** 2 / n
            sf = np.maximum(pw.mean(axis=0) - np.mean(sigma) ** 2, 0) / np.maximum(
                mag**2, 1e-300)
            sf = np.maximum(sf, 0)
            gain = np.conj(lam) * sf / (mag**2 * sf + np.mean(sigma) ** 2)
    else:
        if method == "wiener":
            reg = np.ones(lam.shape, dtype=np.float64)
            alpha = float(balance or 0.0)
        else:
            shape = arr.shape[:2] if real else (2 * arr.shape[0], 2 * arr.shape[1])
            if real:
                reg = _laplacian_eigs(shape, dtype)
            else:
                fy = np.fft.fftfreq(shape[0])[:, None]
                fx = np.fft.rfftfreq(shape[1])[None, :]
                reg = (2 - 2 * np.cos(2 * np.pi * fy)) + (2 - 2 * np.cos(2 * np.pi * fx))
            alpha = float(balance) if balance is not None else _gcv_alpha(
                spec if real else np.abs(spec), np.abs(lam), reg)
        lam_c = lam if real else np.conj(lam)
        gain = lam_c / (np.abs(lam) ** 2 + alpha * reg**2)
    if real:
        # in place: the spectrum is this call's own (no full-size copies)
        spec *= gain.astype(spec.dtype, copy=False)
        out = back(spec.astype(dtype, copy=False))
    else:
        out = back(spec * gain.astype(np.complex128, copy=False))
    return finish_output(out.astype(dtype, copy=False), image, channel_axis)


def unweather(
    image: Any,
    T: float,
    q: float,
    *,
    model: str = "calibrated",
    pixel_angle: float | None = None,
    pixel_scale: float | None = None,
    form: str = "radial",
    energy: float = 0.995,
    max_size: int | None = None,
    glow_scale: int | str = "auto",
    method: str = "wiener",
    balance: float | None = None,
    noise: float | None = None,
    iterations: int = 50,
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Undo :func:`veil.simulate.weather`: deconvolve with the APSF of (T, q).

    Inverts the operator :func:`veil.simulate.weather` applies — the energy-conserving
    image-formation kernel (:func:`veil.simulate.weather_kernel`, ``include_direct=True``),
    its wide glow on a coarse grid where the full-resolution kernel would be too large
    (``glow_scale``), so any image size and pixel angle works — and deconvolves as
    :func:`deconvolve` does. ``pixel_angle=None`` (and no ``pixel_scale``):
    :func:`veil.media.default_pixel_angle` of the image width, a 60° lens, as in
    :func:`veil.simulate.weather`. Other parameters as in those functions.

    Returns
    -------
    ndarray
        Same shape and dtype as ``image``.

    Raises
    ------
    VeilError
        Bad image or parameters.

    Notes
    -----
    The direct part (weight ``e^{−T}`` relative to the scattered light) keeps the kernel's
    spectrum away from zero, so moderate T restores well; at large T the direct part
    vanishes, the problem becomes ill-posed, and noise is amplified.

    References
    ----------
    The thesis, chapter 2, §2.3.3 (restoration); S. G. Narasimhan and S. K. Nayar,
    CVPR 2003.

    Examples
    --------
    >>> import numpy as np
    >>> from skimage import data
    >>> from veil.simulate import weather
    >>> f = data.camera()[::4, ::4] / 255.0
    >>> g = weather(f, 1.5, 0.9, pixel_angle=0.01)
    >>> r = unweather(g, 1.5, 0.9, pixel_angle=0.01)
    >>> bool(np.abs(r - f).mean() < 0.2 * np.abs(g - f).mean())
    True
    """
    dtype = np.dtype(work_dtype(image, precision))
    arr, owned = _checked(image, channel_axis, dtype, method)
    lam = weather_eigenvalues(T, q, arr.shape[:2], model=model, pixel_angle=pixel_angle,
                              pixel_scale=pixel_scale, form=form, energy=energy,
                              max_size=max_size, glow_scale=glow_scale,
                              precision="double" if dtype == np.float64 else "single")
    return _deconvolve(image, arr, ("eigen", lam), dtype, method=method, balance=balance,
                       noise=noise, iterations=iterations, channel_axis=channel_axis,
                       workers=workers, owned=owned)


