"""Restoration of clear images (SPEC §4 application 3, §5).

- :func:`deconvolve`, :func:`unweather` — deconvolution with a known or estimated APSF.
- :func:`medium`, :func:`dark_channel` — depth-aware restoration and the dark channel prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

# ---------------------------------------------------------------------------------------------
# Deconvolution (weather developer; SPEC §4 application 3).
# ---------------------------------------------------------------------------------------------

#: Methods accepted by :func:`deconvolve`.
DECONVOLVE_METHODS = ("wiener", "richardson_lucy", "tikhonov")


def _haar_mad(channel: np.ndarray) -> float:
    # Donoho–Johnstone: sigma = median(|HH|) / 0.6745 on the finest diagonal Haar detail
    # (orthonormal, so white noise keeps its sigma there; edges barely move the median).
    h, w = channel.shape
    if h < 2 or w < 2:
        return 0.0
    c = channel[: h // 2 * 2, : w // 2 * 2].astype(np.float64, copy=False)
    hh = (c[0::2, 0::2] - c[0::2, 1::2] - c[1::2, 0::2] + c[1::2, 1::2]) / 2.0
    return float(np.median(np.abs(hh)) / 0.6744897501960817)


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
    from .simulate import _check_image

    if not isinstance(average, (bool, np.bool_)):
        raise VeilError(f"average must be True or False, got {average!r}")
    arr = _check_image(image, channel_axis)
    if arr.ndim == 2:
        return _haar_mad(arr)
    sig = np.array([_haar_mad(arr[..., c]) for c in range(arr.shape[-1])])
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


def _wiener_gain(spec: np.ndarray, lam: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Per-coefficient Wiener filter from the observed power (no hand tuning).

    Model ``G = λ F + N`` with white noise ``E|N|² = σ²`` per orthonormal coefficient. The
    radially averaged observed power ``S_g(ρ)`` gives the signal power
    ``S_f(ρ) = max(S_g − σ², 0) / mean(λ²)`` and ``W = λ S_f / (λ² S_f + σ²)``.
    """
    idx, nb = _radial_bins(lam.shape)
    flat = idx.ravel()
    counts = np.bincount(flat, minlength=nb).astype(np.float64)
    counts[counts == 0] = 1.0
    lam2 = np.bincount(flat, weights=(lam.astype(np.float64) ** 2).ravel(), minlength=nb) / counts
    lam2 = np.maximum(lam2, 1e-300)
    gains = np.empty(spec.shape, dtype=spec.dtype)
    for c in range(spec.shape[0]):
        pw = np.bincount(flat, weights=(spec[c].astype(np.float64) ** 2).ravel(),
                         minlength=nb) / counts
        s2 = float(sigma[c]) ** 2
        sf = np.maximum(pw - s2, 0.0) / lam2
        sf_px = sf[idx].astype(spec.dtype)
        gains[c] = lam * sf_px / (lam * lam * sf_px + spec.dtype.type(s2))
    return gains


def _noise_floor(image: Any) -> float:
    # Quantization noise of integer images (step / sqrt(12)); a tiny floor for floats, so a
    # noiseless float image is treated as nearly noiseless but never divides by zero.
    dt = np.asarray(image).dtype
    if dt.kind in "iu":
        return 1.0 / (float(np.iinfo(dt).max) * np.sqrt(12.0))
    return 1e-4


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


def _richardson_lucy(arr: np.ndarray, kernel: np.ndarray, iterations: int, sigma: float,
                     dtype: np.dtype, workers: int) -> tuple[np.ndarray, int]:
    from .simulate import _convolve

    # Richardson (1972), Lucy (1974): x <- x * (h^T * (g / (h * x))). The APSF kernel is
    # symmetric, so h^T = h. Early stop (discrepancy principle): once the residual's RMS
    # reaches the noise level, further iterations only fit noise.
    g = np.maximum(arr.astype(dtype, copy=False), 0)
    eps = dtype.type(1e-6)
    x = np.full_like(g, g.mean()) if g.mean() > 0 else g.copy()
    prec = "double" if dtype == np.float64 else "single"
    for it in range(1, iterations + 1):
        est = _convolve(x, kernel, precision=prec, workers=workers)
        resid = float(np.sqrt(np.mean((est - g) ** 2)))
        if resid <= sigma:
            return x, it - 1
        x = x * _convolve(g / np.maximum(est, eps), kernel[::-1, ::-1], precision=prec,
                          workers=workers)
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
    from scipy import fft as sfft

    from . import simulate as _sim

    _validate.check_choice(method, "method", DECONVOLVE_METHODS)
    _validate.check_choice(precision, "precision", ("auto", "single", "double"))
    iterations = _validate.check_int(iterations, "iterations", minimum=1)
    workers = _validate.check_int(workers, "workers")
    if balance is not None:
        balance = _validate.check_scalar(balance, "balance", low=0.0)
    dtype = np.dtype(np.float64 if precision == "double" or (
        precision == "auto" and np.asarray(image).dtype == np.float64) else np.float32)
    arr = _sim._check_image(image, channel_axis, dtype=dtype.type)
    k = _sim._check_kernel(kernel)
    if noise is None:
        sig = np.atleast_1d(estimate_noise(arr, channel_axis=-1, average=False))
        sigma = np.maximum(sig, _noise_floor(image))
    else:
        sigma = np.full(1 if arr.ndim == 2 else arr.shape[-1],
                        _validate.check_scalar(noise, "noise", low=0.0))
    if method == "richardson_lucy":
        out, _ = _richardson_lucy(arr, k, iterations, float(np.mean(sigma)), dtype, workers)
        return _sim._output(out, image, channel_axis)

    if _sim._is_symmetric(k):
        lam = _sim._dct_lambda(k, arr.shape[:2], dtype)
        spec = _sim._dct_forward(arr, workers)
        back = lambda s: _sim._dct_inverse(s, arr.ndim, workers)  # noqa: E731
        real = True
    else:
        # Mirror extension to 2H x 2W is periodic, so the circular FFT model matches the
        # reflect-border blur exactly.
        h, w = arr.shape[:2]
        stack = _sim._as_channels(arr)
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
            return _sim._from_channels(full, arr.ndim)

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
    spec = spec * gain.astype(spec.dtype if real else np.complex128, copy=False)
    out = back(spec.astype(dtype) if real else spec)
    return _sim._output(out.astype(dtype, copy=False), image, channel_axis)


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
    method: str = "wiener",
    balance: float | None = None,
    noise: float | None = None,
    iterations: int = 50,
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Undo :func:`veil.simulate.weather`: deconvolve with the APSF of (T, q).

    Builds the energy-conserving image-formation kernel
    (:func:`veil.simulate.weather_kernel`, ``include_direct=True``) and calls
    :func:`deconvolve`. Parameters as in those two functions.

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
    from .simulate import weather_kernel

    k = weather_kernel(T, q, model=model, pixel_angle=pixel_angle, pixel_scale=pixel_scale,
                       form=form, energy=energy, include_direct=True, max_size=max_size)
    return deconvolve(image, k, method=method, balance=balance, noise=noise,
                      iterations=iterations, precision=precision, channel_axis=channel_axis,
                      workers=workers)


# ---------------------------------------------------------------------------------------------
# Participating media with depth and the dark channel prior (media developer; SPEC §5, §5.1).
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MediumRestoration:
    """Result of :func:`medium` and :func:`dark_channel` (``return_estimates=True``).

    Attributes
    ----------
    image : ndarray
        The restored image (same shape and dtype family as the input).
    ambient : (C,) ndarray
        The ambient colour used (given, from the medium, or estimated).
    transmission : (H, W, C) ndarray
        Direct transmission ``t_c = exp(−T_c)`` used (0 on the sky). For the dark channel
        prior: its refined transmission, repeated over the channels.
    medium : veil.media.Medium or None
        The medium used (None for the plain dark channel prior).
    distance : (H, W) ndarray or None
        Distance along the ray (m) when depth was given; for a prior-based estimate the
        optical thickness per unit extinction (pseudo-distance ``T / mean(β)``).
    dark : (H, W) ndarray or None
        The dark channel of the input, when the prior was used.
    method : str
        ``"depth"`` (depth and medium), ``"constant"`` (a thin layer of known thickness),
        ``"dark_channel"`` (transmission from the prior).
    """

    image: np.ndarray
    ambient: np.ndarray
    transmission: np.ndarray
    medium: Any = None
    distance: np.ndarray | None = None
    dark: np.ndarray | None = None
    method: str = "depth"


def _guided_subsample(subsample: Any, shape: tuple[int, int], radius: int) -> int:
    if subsample == "auto" or subsample is None:
        from ._guided import auto_subsample

        return auto_subsample(shape, radius)
    return _validate.check_int(subsample, "subsample", minimum=1)


def _check_ambient(ambient: Any, n: int) -> np.ndarray:
    from .simulate import _channel_values

    a = _channel_values(ambient, "ambient")
    if a.size not in (1, n):
        raise VeilError(f"ambient must be a scalar or {n} values (one per channel), "
                        f"got {ambient!r}")
    for v in a:
        _validate.check_scalar(v, "ambient", low=0.0)
    return np.broadcast_to(a, (n,)).astype(np.float64)


def _dcp_transmission(f: np.ndarray, amb: np.ndarray, patch: int, omega: float, refine: bool,
                      radius: int, eps: float, subsample: int) -> np.ndarray:
    # He, Sun & Tang eq. (12): t = 1 − ω · dark(I / A); refined by the guided filter (TPAMI
    # 2013 §4.2, replacing the soft matting of the 2009 paper).
    from ._guided import guided_filter
    from .simulate import _dark_channel

    t = 1.0 - omega * _dark_channel(f / np.maximum(amb, 1e-6), patch)
    if refine:
        guide = f if f.shape[-1] == 3 else f.mean(axis=-1)
        t = guided_filter(guide, t, radius, eps, subsample=subsample)
    return np.clip(t, 0.0, 1.0)


def dark_channel(
    image: Any,
    *,
    patch: int = 15,
    omega: float = 0.95,
    t0: float = 0.1,
    radius: int = 60,
    eps: float = 1e-3,
    fraction: float = 0.001,
    ambient: Any = None,
    refine: bool = True,
    subsample: int | str = "auto",
    return_estimates: bool = False,
    channel_axis: int | None = -1,
) -> Any:
    """Dehaze with the dark channel prior (He, Sun & Tang), guided-filter refinement.

    ``dark(I) = min_{y ∈ Ω(x)} min_c I_c(y)`` (a ``patch × patch`` window); the airlight A
    is the brightest input pixel among the brightest ``fraction`` of the dark channel; the
    transmission ``t = 1 − ω · dark(I / A)`` is refined with a guided filter (guide: the
    input) and the scene radiance is ``J = (I − A) / max(t, t0) + A`` (He et al. 2011,
    eqs. 5, 12, 22; SPEC §5.1). The restoration anchor veil is measured against.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        Hazy image; uint8 / uint16 / float (dtype kept). Gray images work (the prior is weaker).
    patch : int, default 15
        Side of the minimum-filter window, pixels (≥ 1).
    omega : float, default 0.95
        In (0, 1]: the fraction of the haze removed (keeping a little helps depth perception).
    t0 : float, default 0.1
        Lower bound of t in (0, 1], against noise amplification.
    radius : int, default 60
        Guided-filter radius (≥ 1).
    eps : float, default 1e-3
        Guided-filter regularization (> 0); 1e-3 to 1e-4 in the paper.
    fraction : float, default 0.001
        Brightest fraction of the dark channel searched for the airlight, in (0, 1].
    ambient : float or sequence, optional
        The airlight A, if known (skips the estimate).
    refine : bool, default True
        Refine t with the guided filter (False: the raw, blocky transmission).
    subsample : int or "auto"
        Fast guided filter (He & Sun 2015) factor: "auto" is 1 up to 2^17 pixels
        (≈ 362×362) and ``min(4, radius // 8)`` above.
    return_estimates : bool, default False
        Return a :class:`MediumRestoration` (image, ambient, transmission, dark channel)
        instead of the image.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray or MediumRestoration
        The dehazed image (dtype of the input), or the full result.

    Raises
    ------
    VeilError
        Bad image or parameters.

    Notes
    -----
    Weak points: the prior fails on scene objects that resemble the airlight (white walls,
    snow, the sky: their haze is over-estimated, they turn dark); a single A; it models single
    scattering only, so the multiple-scattering blur of dense fog stays; t0 clips the far
    field.

    References
    ----------
    K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", IEEE TPAMI
    33(12), 2341–2353, 2011. K. He, J. Sun, X. Tang, "Guided image filtering", IEEE TPAMI
    35(6), 2013.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.5
    >>> hazy = clear * 0.6 + 0.8 * 0.4
    >>> out = dark_channel(hazy, ambient=0.8)
    >>> bool(np.abs(out - clear).mean() < np.abs(hazy - clear).mean())
    True
    """
    from .simulate import _airlight, _check_image, _dark_channel

    arr = _check_image(image, channel_axis)
    refine = _validate.check_bool(refine, "refine")
    return_estimates = _validate.check_bool(return_estimates, "return_estimates")
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    patch = _validate.check_int(patch, "patch", minimum=1)
    omega = _validate.check_scalar(omega, "omega", low=0.0, high=1.0, low_open=True)
    t0 = _validate.check_scalar(t0, "t0", low=0.0, high=1.0, low_open=True)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    sub = _guided_subsample(subsample, f.shape[:2], radius)
    dark = _dark_channel(f, patch)
    amb = _airlight(f, dark, fraction) if ambient is None else _check_ambient(ambient,
                                                                               f.shape[-1])
    t = _dcp_transmission(f, amb, patch, omega, refine, radius, eps, sub)
    out = (f - amb) / np.maximum(t, t0)[..., None] + amb
    out = np.clip(out, 0.0, max(1.0, float(f.max())))
    res = out[..., 0] if gray else out
    res = _restore_output(res, image, channel_axis)
    if not return_estimates:
        return res
    return MediumRestoration(image=res, ambient=amb,
                             transmission=np.repeat(t[..., None], f.shape[-1], axis=-1),
                             medium=None, distance=None, dark=dark, method="dark_channel")


def _restore_output(out: np.ndarray, image: Any, channel_axis: int | None) -> np.ndarray:
    if np.ndim(image) == 3 and channel_axis is not None and channel_axis not in (-1, 2):
        out = np.moveaxis(out, -1, channel_axis)
    return _validate.restore_dtype(out, image)


def _tau_to_T(tau: np.ndarray, q: float, glow_limit: float) -> np.ndarray:
    """Invert the object-light transmission ``τ(T) = e^{−T} + S_eff(T, q)`` for T.

    ``S_eff = min(S, glow_limit · e^{−T})`` as in :func:`veil.simulate.medium`; τ is made
    monotone (non-increasing) before the inversion, so a flat stretch (where the glow
    replaces the veil) maps to its smallest T.
    """
    from .simulate import _energy_weights

    grid = np.geomspace(1e-3, 30.0, 160)
    vals = np.array([math.exp(-T) + min(_energy_weights(float(T), q)[1],
                                        glow_limit * math.exp(-T)) for T in grid])
    vals = np.minimum.accumulate(np.minimum(vals, 1.0))
    xs = np.concatenate([[0.0], grid])
    ys = np.concatenate([[1.0], vals])
    # np.interp needs increasing abscissae: T as a function of τ, reversed.
    return np.interp(tau, ys[::-1], xs[::-1])


def _invert_medium(I: np.ndarray, ell: np.ndarray, beta: np.ndarray, beta_b: np.ndarray,
                   amb: np.ndarray, ill: np.ndarray, q: float, model: str,
                   pixel_angle: float | None, layers: int, scale: int, t0: float,
                   iterations: int, glow: bool, glow_limit: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``I = ι (t f + G f) + L (1 − t_B) − G L`` for f (the model of simulate.medium).

    Preconditioned Richardson iteration ``f ← f + P (y − t f − G f)``: ``P`` divides by the
    per-pixel ``t`` (floored at ``t0``) and subtracts, per depth layer, the exact inverse of
    that layer's low-frequency glow ``−S λ / (t (t + S λ))`` in the DCT basis, blended with
    the layers' (coarse) weights.
    """
    from scipy import fft as sfft

    from .simulate import _Glow, _layer_nodes, _upsample

    h, w, nch = I.shape
    # float32 arithmetic above 2^20 pixels (as simulate.medium's precision="auto")
    work = np.float64 if h * w <= 2 ** 20 else np.float32
    I = I.astype(work, copy=False)
    sky = ~np.isfinite(ell)
    ell0 = np.where(sky, 0.0, ell).astype(work)[..., None]
    t = np.exp(ell0 * (-beta).astype(work))
    t_b = t.copy() if np.array_equal(beta, beta_b) else np.exp(ell0 * (-beta_b).astype(work))
    t[sky] = 0.0
    t_b[sky] = 0.0
    tp = np.maximum(t, work(t0))
    y = I - (amb * (1.0 - t_b)).astype(work, copy=False)
    if not glow or not np.any(beta > 0) or np.all(sky):
        f = y / (ill * tp)
        f[sky] = I[sky]
        return f, t
    nodes = _layer_nodes(ell, layers)
    G = _Glow(ell, (h, w), nodes[:, None] * beta[None, :], nodes, q, model, pixel_angle, scale,
              glow_limit)
    wbar = G.layer_stack(np.ones((h, w), np.float32))  # coarse layer weights (K, Hc, Wc)
    # G applied to the constant ambient: its layer stacks are L_c · wbar (no full-size pass)
    y = (y + G.apply_stacks([np.float32(a) * wbar for a in amb])) / ill
    tk = np.maximum(np.exp(-nodes[:, None] * beta[None, :]), t0)[:, :, None, None]  # (K,C,1,1)
    E = G.eig  # (K, C, Hc, Wc) = S λ
    mu = -E / (tk * np.maximum(tk + E, 0.5 * tk))

    def precondition(r: np.ndarray) -> np.ndarray:
        from .simulate import _downsample

        corr = np.empty((*G.coarse, nch), np.float32)
        spec = sfft.dctn(_downsample(r, scale).astype(np.float32), type=2, axes=(0, 1),
                         norm="ortho", workers=-1)
        for c in range(nch):
            layers_c = sfft.idctn(mu[:, c] * spec[None, ..., c], type=2, axes=(1, 2),
                                  norm="ortho", workers=-1)
            corr[..., c] = np.einsum("kij,kij->ij", layers_c, wbar)
        return r / tp + _upsample(corr, (h, w), scale)

    f = precondition(y)
    for _ in range(iterations):
        f = f + precondition(y - t * f - G.apply(f))
    f[sky] = I[sky]
    return f, t


def medium(
    image: Any,
    medium: Any = None,
    depth: Any = None,
    *,
    camera: Any = None,
    ambient: Any = None,
    layers: int = 8,
    iterations: int = 1,
    t0: float = 0.05,
    deconvolve: bool = True,
    patch: int = 15,
    omega: float = 0.95,
    radius: int = 60,
    eps: float = 1e-3,
    glow_scale: int | str = "auto",
    channel_axis: int | None = -1,
) -> MediumRestoration:
    """Restore a clear image through a participating medium (SPEC §5 applications).

    Inverts the model of :func:`veil.simulate.medium`
    ``I = ι (t f + G f) + L (1 − t^B) − G L`` (``G`` the layered glow):

    1. **Ambient L** — ``ambient`` if given; else the medium's ``ambient``; else, with a
       depth map that has sky (inf / NaN), the median colour of the sky pixels; else the
       most opaque pixels: the brightest input pixel among the brightest 0.1 % of the dark
       channel (He et al.).
    2. **Transmission** — from ``depth`` and the medium (``t_c = exp(−β_c ℓ)``, ℓ along the
       ray with ``camera``), or the medium's constant thickness (misty glass); otherwise the
       dark channel prior refined by a guided filter. The prior measures the *object-light*
       transmission ``τ = t + S`` (direct plus forward-scattered light, the veil is
       ``L (1 − τ)``), which is inverted for T through ``τ(T) = exp(−T) + S(T, q)``; the
       channels' T follow the medium's β ratios.
    3. **Ambient term** removed, then **the spread deconvolved**: the glow is low-frequency
       and depth-dependent, so instead of one average kernel the operator is inverted per
       depth layer in the DCT basis (each layer's exact inverse ``1/(t + Sλ)``), blended
       between layers and corrected by ``iterations`` preconditioned Richardson steps
       against the full forward model (so depth edges are handled consistently with the
       simulation).

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        Degraded image (dtype kept).
    medium : veil.media.Medium or str, optional
        The medium (or a preset name). ``None``: fog-like defaults (q of fog, ι = 1, grey,
        ambient estimated) with the transmission from the prior.
    depth : float or (H, W) array_like, optional
        z-depth in metres (inf / NaN = sky: those pixels are returned as observed). Needs a
        medium.
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the distance along the ray.
    ambient : float, sequence or "estimate", optional
        The ambient colour; "estimate" ignores the medium's.
    layers : int, default 8
        Depth layers of the glow operator (as in :func:`veil.simulate.medium`).
    iterations : int, default 1
        Richardson refinement steps (0: the layered inverse only). Noiseless, on the
        motorcycle crop of the tests: 57 dB with 0, 97 dB with 1, 127 dB with 2.
    t0 : float, default 0.05
        Floor of t in the division (noise amplification ≤ 1/t0); pixels with t < t0 are
        only partly restored.
    deconvolve : bool, default True
        Invert the glow; False removes the ambient term only (``(I − L(1 − t^B)) / (ι t)``).
    patch, omega, radius, eps
        Dark channel prior settings (see :func:`dark_channel`), used without depth.
    glow_scale : int or "auto"
        Coarse-grid factor of the glow (see :func:`veil.simulate.medium`).
    channel_axis : int or None, default -1

    Returns
    -------
    MediumRestoration

    Raises
    ------
    VeilError
        Bad image, depth (shape, negative values), medium or parameters; ``depth`` without a
        medium.

    Notes
    -----
    Weak points: with noise, ``1/t`` amplifies it in the far field (``t0`` bounds it); the
    illumination factor ι is taken from the medium — a wrong ι scales the result; without
    depth the prior's errors (bright objects read as haze) pass into T and the glow inverse.

    References
    ----------
    K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", TPAMI 2011.
    D. Akkaynak, T. Treibitz, "A revised underwater image formation model", CVPR 2018.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.media import Medium
    >>> from veil import simulate
    >>> rng = np.random.default_rng(1)
    >>> clear = rng.random((48, 48, 3))
    >>> fog = Medium(beta=(0.05, 0.05, 0.05), q=0.875, ambient=(0.8, 0.8, 0.8),
    ...              pixel_angle=0.02)
    >>> hazy = simulate.medium(clear, fog, 20.0)
    >>> res = medium(hazy, fog, 20.0)
    >>> bool(np.abs(res.image - clear).max() < 1e-3)
    True
    """
    from .simulate import (
        _airlight,
        _as_medium,
        _check_depth,
        _check_image,
        _check_scale,
        _dark_channel,
        _medium_channels,
        _ray_length,
    )

    arr = _check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    layers = _validate.check_int(layers, "layers", minimum=1)
    deconvolve = _validate.check_bool(deconvolve, "deconvolve")
    iterations = _validate.check_int(iterations, "iterations", minimum=0)
    t0 = _validate.check_scalar(t0, "t0", low=0.0, high=1.0, low_open=True)
    patch = _validate.check_int(patch, "patch", minimum=1)
    omega = _validate.check_scalar(omega, "omega", low=0.0, high=1.0, low_open=True)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    scale = _check_scale(glow_scale, (h, w))
    if medium is None:
        if depth is not None:
            raise VeilError("depth needs a medium (its extinction β turns depth into "
                            "transmission); pass medium=, e.g. veil.media.preset('fog')")
        from .media import WEATHER_DEFAULTS, Medium

        med = Medium(beta=(1.0,) * nch, q=WEATHER_DEFAULTS["fog"].q, ambient=(0.8,) * nch,
                     illumination=(1.0,) * nch, name="unknown")
        known_ambient = False
    else:
        med = _as_medium(medium)
        known_ambient = med.ambient is not None
    p = _medium_channels(med, nch)
    if med.kind == "lens":
        raise VeilError("restoring a lens blur: use veil.restore.unweather / deconvolve with "
                        "its kernel (restore.medium inverts media with airlight)")

    z = None if depth is None else _check_depth(depth, (h, w))
    # 1. Ambient.
    dark = None
    if isinstance(ambient, str):
        _validate.check_choice(ambient, "ambient", ["estimate"])
        known_ambient = False
        ambient = None
    if ambient is not None:
        amb = _check_ambient(ambient, nch)
    elif known_ambient:
        amb = p["ambient"]
    else:
        sky = None if z is None else ~np.isfinite(np.broadcast_to(z, (h, w)))
        if sky is not None and sky.any():
            amb = np.median(f[sky], axis=0)
        else:
            dark = _dark_channel(f, patch)
            amb = _airlight(f, dark, 0.001)
    # 2. Transmission (as a distance map ℓ and per-channel extinction).
    if p["thickness"] is not None:
        T = p["thickness"]
        ell = np.ones((h, w))
        beta, beta_b, method = T, T, "constant"
    elif z is not None:
        ell = np.broadcast_to(np.asarray(_ray_length(z, (h, w), camera), float), (h, w))
        beta, beta_b, method = p["beta"], p["beta_b"], "depth"
    else:
        sub = _guided_subsample("auto", (h, w), radius)
        if dark is None:
            dark = _dark_channel(f, patch)
        tau = _dcp_transmission(f, amb, patch, omega, True, radius, eps, sub)
        tau = np.clip(tau, 1e-3, 1.0)
        bmean = float(np.mean(p["beta"])) if np.any(p["beta"] > 0) else 1.0
        ratio = p["beta"] / bmean if np.any(p["beta"] > 0) else np.ones(nch)
        Tref = _tau_to_T(tau, med.q, med.glow_limit) if deconvolve else -np.log(tau)
        ell = Tref  # pseudo-distance: optical thickness per unit of mean extinction
        beta = ratio
        beta_b = p["beta_b"] / bmean if np.any(p["beta"] > 0) else ratio
        method = "dark_channel"
    out, t = _invert_medium(f, np.asarray(ell, dtype=np.float64), np.asarray(beta, float),
                            np.asarray(beta_b, float), amb, p["illum"], med.q, med.model,
                            med.pixel_angle, layers, scale, t0, iterations, deconvolve,
                            med.glow_limit)
    out = np.clip(out, 0.0, max(1.0, float(f.max())))
    res = out[..., 0] if gray else out
    res = _restore_output(res, image, channel_axis)
    return MediumRestoration(image=res, ambient=np.asarray(amb, dtype=np.float64),
                             transmission=t, medium=med,
                             distance=None if method == "constant" else np.asarray(ell),
                             dark=dark, method=method)
