"""Estimation of medium parameters from images (SPEC §4 application 2)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

# ---------------------------------------------------------------------------------------------
# Two-image estimation of the weather (weather developer; SPEC §4 application 2).
# ---------------------------------------------------------------------------------------------

#: Methods accepted by :func:`from_pair`.
PAIR_METHODS = ("fourier", "mellin")
#: Mellin orders (s, v) used by the thesis-style variant (real orders, pixel units).
MELLIN_PAIR_ORDERS = ((1.5, 1.5), (2.0, 2.0), (2.5, 2.5), (3.0, 3.0), (2.0, 3.0), (1.5, 3.0),
                      (3.5, 3.5), (4.0, 4.0))


@dataclass(frozen=True)
class PairEstimate:
    """Weather parameters of two images of one scene, estimated together.

    Attributes
    ----------
    T1, q1, T2, q2 : float
        Optical thickness and forward-scattering parameter of image 1 and image 2 (NaN when
        the pair says nothing, e.g. identical conditions).
    T1_se, q1_se, T2_se, q2_se : float
        Standard errors from the Jacobian at the solution (``inf`` when undetermined).
    residual : float
        RMS of the noise-weighted residuals at the solution (about 1 when the model explains
        the pair down to the noise).
    determined : bool
        Whether the pair determines all four numbers.
    reason : str
        Why not (empty when determined).
    method : str
        ``"fourier"`` or ``"mellin"``.
    n_bands : int
        Number of frequency bands (Fourier) or Mellin orders used.
    """

    T1: float
    q1: float
    T2: float
    q2: float
    T1_se: float
    q1_se: float
    T2_se: float
    q2_se: float
    residual: float
    determined: bool
    reason: str
    method: str
    n_bands: int

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for JSON / CSV)."""
        return dict(asdict(self))


def _check_pair(g1: Any, g2: Any, channel_axis: int | None) -> tuple[np.ndarray, np.ndarray]:
    from .simulate import _check_image

    a = _check_image(g1, channel_axis, "g1")
    b = _check_image(g2, channel_axis, "g2")
    if a.shape != b.shape:
        raise VeilError(f"g1 and g2 must have the same shape (a registered pair), got "
                        f"{a.shape} and {b.shape}")
    if min(a.shape[:2]) < 16:
        raise VeilError(f"g1 and g2 must be at least 16x16 pixels, got {a.shape[:2]}")
    for arr, name in ((a, "g1"), (b, "g2")):
        if np.ptp(arr) == 0:
            raise VeilError(f"{name} is constant; a pair of constant images carries no "
                            "information about the blur")
        if arr.min() < 0:
            raise VeilError(f"{name} has negative values; images are non-negative "
                            "intensities (no ambient-light removal is done here)")
    return a, b


def _registration(a: np.ndarray, b: np.ndarray) -> tuple[float, tuple[int, int]]:
    """Normalized cross-correlation at zero shift and the phase-correlation peak offset."""
    ga = a if a.ndim == 2 else a.mean(axis=-1)
    gb = b if b.ndim == 2 else b.mean(axis=-1)
    da, db = ga - ga.mean(), gb - gb.mean()
    ncc = float((da * db).sum() / np.sqrt((da**2).sum() * (db**2).sum()))
    fa, fb = np.fft.rfft2(da), np.fft.rfft2(db)
    cross = fa * np.conj(fb)
    cross /= np.maximum(np.abs(cross), 1e-30)
    corr = np.fft.irfft2(cross, s=ga.shape)
    i, j = np.unravel_index(int(np.argmax(corr)), corr.shape)
    h, w = ga.shape
    return ncc, (int(i if i <= h // 2 else i - h), int(j if j <= w // 2 else j - w))


def _kernel_fn(model: Any, pixel_angle: float | None, pixel_scale: float | None,
               form: str, max_size: int | None) -> Callable[[float, float], np.ndarray]:
    if callable(model):
        return lambda T, q: np.asarray(model(T, q), dtype=np.float64)
    from .simulate import weather_kernel

    return lambda T, q: weather_kernel(T, q, model=model, pixel_angle=pixel_angle,
                                       pixel_scale=pixel_scale, form=form,
                                       include_direct=True, max_size=max_size)


def _solve(residual_fn: Callable[[np.ndarray], np.ndarray], starts: list[np.ndarray],
           lo: np.ndarray, hi: np.ndarray):
    from scipy.optimize import least_squares

    best = None
    for x0 in starts:
        x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
        res = least_squares(residual_fn, x0, bounds=(lo, hi), x_scale=np.array(
            [1.0, 0.05, 1.0, 0.05]), diff_step=1e-4, max_nfev=80, method="trf")
        if best is None or res.cost < best.cost:
            best = res
    return best


def _uncertainty(res, m: int) -> tuple[np.ndarray, bool, str]:
    scale = np.array([1.0, 0.05, 1.0, 0.05])  # typical magnitudes of changes in T and q
    jac = np.asarray(res.jac) * scale
    sv = np.linalg.svd(jac, compute_uv=False)
    dof = max(m - 4, 1)
    s2 = max(2.0 * res.cost / dof, 1e-300)
    if sv[0] == 0 or sv[-1] < 1e-6 * sv[0]:
        _, _, vt = np.linalg.svd(jac)
        v = vt[-1] * scale
        v = v / np.abs(v).max()
        combo = ", ".join(f"{c:+.2f}·{n}" for c, n in zip(v, ("T1", "q1", "T2", "q2")))
        return (np.full(4, np.inf), False,
                f"the pair does not determine all four parameters: the data are "
                f"insensitive to the direction ({combo}) (Jacobian singular values "
                f"{sv[-1]:.2g} / {sv[0]:.2g})")
    cov = np.linalg.pinv(jac.T @ jac) * s2
    se = np.sqrt(np.maximum(np.diag(cov), 0)) * scale
    return se, True, ""


def from_pair(
    g1: Any,
    g2: Any,
    *,
    model: Any = "calibrated",
    method: str = "fourier",
    pixel_angle: float | None = None,
    pixel_scale: float | None = None,
    form: str = "radial",
    max_size: int | None = None,
    T_range: tuple[float, float] | None = None,
    q_range: tuple[float, float] | None = None,
    noise: tuple[float, float] | None = None,
    channel_axis: int | None = -1,
    min_ncc: float = 0.3,
) -> PairEstimate:
    """Estimate both images' weather (T, q) from two registered images of one scene.

    SPEC §4 application 2 (thesis §2.3.2): ``g1 = f * h1``, ``g2 = f * h2`` with ``f``
    unknown. In the DCT basis (reflect borders, symmetric kernels; see
    :func:`veil.simulate.dct_eigenvalues`) ``G_i = λ_i F`` exactly, so the scene cancels
    in the ratio ``G1 / G2 = λ1 / λ2``.

    ``method="fourier"`` (default, correct for ordinary convolution): radial frequency bands
    ``b`` give ``R_b = Σ G1 G2 / (Σ G2² − n_b σ2²)`` (noise-debiased), and the model band
    value is ``Σ_b (λ1/λ2) G2² / Σ_b G2²`` — identical to ``R_b`` for noiseless data, so no
    binning bias. Residuals are weighted by their noise variance
    ``(σ1² + R_b² σ2²) / Σ_b G2²`` (bands with power below 4× the noise are dropped) and
    :func:`scipy.optimize.least_squares` fits ``(T1, q1, T2, q2)`` within the ranges from a
    few starts.

    ``method="mellin"``: the thesis's variant, which assumes ``M(f * h) = M(f) M(h)``
    (thesis eq. 1.3) and fits ``M(g1)(s, v) / M(g2)(s, v) = M(h1)(s, v) / M(h2)(s, v)``
    over :data:`MELLIN_PAIR_ORDERS`, the kernels' Mellin transforms taken over their positive
    quadrant. That identity holds for Mellin convolution, not for ordinary convolution, so
    this variant is biased; it is offered to reproduce the thesis and measured in
    ``docs/weather.md``.

    Identifiability: the data fix only the ratio ``λ1/λ2``. When the two conditions are the
    same the ratio is 1 for every ``(T, q)`` (nothing is determined); when the
    ratio is insensitive to some combination of the parameters the Jacobian is (nearly)
    singular. Both are reported with ``determined=False`` and a ``reason``; standard errors
    come from the Jacobian, ``cov = s² (JᵀJ)⁻¹``.

    Parameters
    ----------
    g1, g2 : (H, W) or (H, W, C) array_like
        The registered pair, same shape, non-negative intensities (at least 16×16). Their
        means are equalized first (an exposure difference cancels).
    model : str or callable
        Kernel model of :func:`veil.apsf.kernel`, or a function ``(T, q) -> kernel`` (odd,
        symmetric, summing to one).
    method : {"fourier", "mellin"}
    pixel_angle, pixel_scale, form, max_size
        Passed to :func:`veil.apsf.kernel`.
    T_range, q_range : (float, float) or None
        Search ranges; ``None``: the calibrated range of :mod:`veil.apsf` (the direct/glow
        energy split needs it for every model), or (0.3, 8) and (0.5, 0.98) for a callable
        ``model``.
    noise : (float, float) or None
        Noise σ of each image (float units); ``None``: :func:`veil.restore.estimate_noise`.
    channel_axis : int or None
        Colour axis of 3-D images (channels are used together).
    min_ncc : float
        Refuse pairs whose normalized cross-correlation is below this.

    Returns
    -------
    PairEstimate

    Raises
    ------
    VeilError
        Mismatched shapes, non-finite or negative values, constant images, an unregistered
        pair (phase-correlation peak away from zero shift, or correlation below
        ``min_ncc``), bad ranges or method.

    Notes
    -----
    Weak points: real image pairs also differ by airlight (not modelled here — subtract it
    first) and by noise; the kernels must be resolved (T and q that give a glow narrower
    than a pixel are not identifiable); the Mellin variant is biased by construction.

    References
    ----------
    The thesis, chapter 2, §2.3.2 (cooperative and simultaneous estimation of visual cues).
    S. A. Martucci, IEEE Trans. Signal Processing 42(5), 1994 (DCT diagonalization).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.simulate import convolve
    >>> def ggd(T, q):  # a toy symmetric kernel family: delta + Gaussian glow
    ...     x = np.arange(-15, 16)
    ...     g = np.exp(-0.5 * (x / (8 * (1 - q))) ** 2)
    ...     k = np.outer(g, g) / np.outer(g, g).sum() * (1 - np.exp(-T))
    ...     k[15, 15] += np.exp(-T)
    ...     return k
    >>> f = np.random.default_rng(0).random((64, 64))  # white texture: give the noise level
    >>> est = from_pair(convolve(f, ggd(2.0, 0.8)), convolve(f, ggd(1.0, 0.7)), model=ggd,
    ...                 noise=(1e-4, 1e-4))
    >>> round(est.T1, 2), round(est.q1, 2), round(est.T2, 2), round(est.q2, 2)
    (2.0, 0.8, 1.0, 0.7)
    """
    _validate.check_choice(method, "method", PAIR_METHODS)
    if T_range is None or q_range is None:
        if callable(model):
            dt, dq = (0.3, 8.0), (0.5, 0.98)
        else:
            from .apsf import calibration_table

            cal = calibration_table()
            dt, dq = (min(cal["T"]), max(cal["T"])), (min(cal["q"]), max(cal["q"]))
        T_range = dt if T_range is None else T_range
        q_range = dq if q_range is None else q_range
    t_lo = _validate.check_scalar(T_range[0], "T_range[0]", low=0.0, low_open=True)
    t_hi = _validate.check_scalar(T_range[1], "T_range[1]", low=t_lo, low_open=True)
    q_lo = _validate.check_scalar(q_range[0], "q_range[0]", low=0.0, high=1.0, low_open=True)
    q_hi = _validate.check_scalar(q_range[1], "q_range[1]", low=q_lo, high=1.0,
                                  low_open=True, high_open=True)
    min_ncc = _validate.check_scalar(min_ncc, "min_ncc", low=-1.0, high=1.0)
    a, b = _check_pair(g1, g2, channel_axis)
    ncc, shift = _registration(a, b)
    if ncc < min_ncc or shift != (0, 0):
        raise VeilError(f"g1 and g2 do not look like a registered pair of one scene "
                        f"(normalized cross-correlation {ncc:.2f}, needs >= {min_ncc:g}; "
                        f"phase-correlation offset {shift}, needs (0, 0)); register them "
                        "first")
    b = b * (a.mean() / b.mean())
    kfn = _kernel_fn(model, pixel_angle, pixel_scale, form, max_size)
    lo = np.array([t_lo, q_lo, t_lo, q_lo])
    hi = np.array([t_hi, q_hi, t_hi, q_hi])
    if noise is None:
        from .restore import _noise_floor, estimate_noise

        floor = max(_noise_floor(g1), _noise_floor(g2))
        sig1 = max(float(estimate_noise(a, channel_axis=-1)), floor)
        sig2 = max(float(estimate_noise(b, channel_axis=-1)), floor)
    else:
        sig1 = _validate.check_scalar(noise[0], "noise[0]", low=0.0)
        sig2 = _validate.check_scalar(noise[1], "noise[1]", low=0.0)
    tm, qm = 0.5 * (t_lo + t_hi), 0.5 * (q_lo + q_hi)
    if method == "fourier":
        return _fit_fourier(a, b, kfn, lo, hi, sig1, sig2, tm, qm)
    return _fit_mellin(a, b, kfn, lo, hi, sig1, sig2, tm, qm)


def _undetermined(reason: str, method: str, n: int, residual: float = float("nan"),
                  x: np.ndarray | None = None) -> PairEstimate:
    v = np.full(4, np.nan) if x is None else x
    return PairEstimate(*map(float, v), *([float("inf")] * 4), residual=residual,
                        determined=False, reason=reason, method=method, n_bands=n)


def _spectral_noise(spec: np.ndarray, shape: tuple[int, int], sigma: float) -> float:
    """Tighten a wavelet noise estimate with the flattest high-frequency DCT band.

    A band's mean power is signal plus σ², so the smallest one among the top quarter of
    frequencies bounds σ² from above; weathered images have little signal there, while the
    wavelet estimate reads fine texture as noise. The ratio σ1/σ2 weights the fit, so this
    matters more than σ itself.
    """
    from .restore import _radial_bins

    idx, nb = _radial_bins(shape)
    flat = idx.ravel()
    counts = np.bincount(flat, minlength=nb).astype(np.float64) * spec.shape[0]
    power = np.bincount(flat, weights=(spec**2).sum(axis=0), minlength=nb)
    top = (np.arange(nb) >= int(0.75 * nb)) & (counts > 0)
    if not np.any(top):
        return sigma
    floor = float(np.sqrt(np.min(power[top] / counts[top])))
    return max(min(sigma, floor), 1e-7)


def _fit_fourier(a, b, kfn, lo, hi, sig1, sig2, tm, qm) -> PairEstimate:
    from .simulate import _dct_forward, dct_eigenvalues

    # Profile likelihood with the scene's spectrum as a nuisance: for each DCT coefficient
    # G_i = λ_i F + n_i, and minimizing over F leaves
    # r = (λ2 G1 − λ1 G2) / sqrt(λ2² σ1² + λ1² σ2²), pure unit noise at the true kernels.
    # No division by a noisy spectrum (zero crossings of λ are harmless) and no binning.
    nc = 1 if a.ndim == 2 else a.shape[-1]
    g1 = _dct_forward(a.astype(np.float64), -1).reshape(nc, -1)
    g2 = _dct_forward(b.astype(np.float64), -1).reshape(nc, -1)
    shape = a.shape[:2]
    sig1 = _spectral_noise(g1, shape, sig1)
    sig2 = _spectral_noise(g2, shape, sig2)
    v1, v2 = sig1**2, sig2**2
    n = g1.size

    var = [v1, v2]

    def res_of(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
        den = np.sqrt(l2 * l2 * var[0] + l1 * l1 * var[1])
        return ((l2 * g1 - l1 * g2) / den).ravel()

    ones = np.ones(g1.shape[1])
    chi_one = float(np.mean(res_of(ones, ones) ** 2))
    if chi_one < 1.5:
        return _undetermined("the two images are equally degraded (their difference is at "
                             f"the noise level, chi2 per coefficient {chi_one:.3g}): identical "
                             "conditions determine neither (T, q)", "fourier", n)

    def lam(t: float, q: float) -> np.ndarray:
        return dct_eigenvalues(kfn(t, q), shape).ravel()

    def resid(x: np.ndarray) -> np.ndarray:
        return res_of(lam(x[0], x[1]), lam(x[2], x[3]))

    # Coarse grid search for starting points: 5 x 3 kernels give 210 ordered pairs, each a
    # cheap residual once the 15 spectra are known (avoids local minima).
    grid = [(t, q) for t in np.geomspace(lo[0], hi[0], 5) for q in np.linspace(lo[1], hi[1], 3)]
    lams = [lam(t, q) for t, q in grid]
    scored = sorted((float(np.sum(res_of(li, lj) ** 2)), i, j)
                    for i, li in enumerate(lams) for j, lj in enumerate(lams) if i != j)
    starts = [np.array([*grid[i], *grid[j]]) for _, i, j in scored[:3]]
    res = _solve(resid, starts[:1], lo, hi)
    # The other grid starts only when the first fit is not at the noise level or hits a bound
    # (each fit costs ~70 kernel builds).
    at_edge = np.any(np.isclose(res.x, lo, atol=1e-3 * (hi - lo))
                     | np.isclose(res.x, hi, atol=1e-3 * (hi - lo)))
    if np.sqrt(2 * res.cost / n) > 1.3 or at_edge:
        other = _solve(resid, starts[1:], lo, hi)
        res = other if other.cost < res.cost else res
    se, ok, reason = _uncertainty(res, n)
    rms = float(np.sqrt(2 * res.cost / n))
    edge = np.isclose(res.x, lo, rtol=0, atol=1e-3 * (hi - lo)) | np.isclose(
        res.x, hi, rtol=0, atol=1e-3 * (hi - lo))
    if ok and np.any(edge):
        names = ", ".join(n for n, e in zip(("T1", "q1", "T2", "q2"), edge) if e)
        ok, reason = False, (f"{names} at the edge of the search range (T_range, q_range): "
                             "the optimum may lie outside, or the data cannot tell")
    if ok and rms > 3.0:
        ok, reason = False, (f"poor fit (RMS residual {rms:.3g} noise units, about 1 "
                             "expected): the kernel model does not explain the pair — check "
                             "the model and pixel_angle, airlight (not modelled) and "
                             "registration")
    return PairEstimate(*map(float, res.x), *map(float, se), residual=rms, determined=ok,
                        reason=reason, method="fourier", n_bands=n)


def _kernel_mellin(k: np.ndarray, orders: np.ndarray) -> np.ndarray:
    c0, c1 = k.shape[0] // 2, k.shape[1] // 2
    quad = k[c0:, c1:]
    y = np.arange(quad.shape[0]) + 0.5
    x = np.arange(quad.shape[1]) + 0.5
    return np.array([(y[:, None] ** (v - 1) * x[None, :] ** (s - 1) * quad).sum()
                     for s, v in orders])


def _fit_mellin(a, b, kfn, lo, hi, sig1, sig2, tm, qm) -> PairEstimate:
    from .moments import mellin_transform

    orders = np.array(MELLIN_PAIR_ORDERS)
    ga = a if a.ndim == 2 else a.mean(axis=-1)
    gb = b if b.ndim == 2 else b.mean(axis=-1)
    m1 = mellin_transform(ga, orders[:, 0], orders[:, 1])
    m2 = mellin_transform(gb, orders[:, 0], orders[:, 1])
    data = np.log(m1 / m2)
    # Noise of a Mellin sum: sigma^2 * sum of squared weights, relative to the value.
    hh, ww = ga.shape
    yy = (np.arange(hh) + 0.5)[:, None]
    xx = (np.arange(ww) + 0.5)[None, :]
    rel = np.array([np.sqrt(((xx ** (s - 1)) ** 2).sum() * ((yy ** (v - 1)) ** 2).sum())
                    for s, v in orders])
    sd = np.sqrt((sig1 * rel / m1) ** 2 + (sig2 * rel / m2) ** 2) + 1e-9 * np.abs(data) \
        + 1e-12
    n = orders.shape[0]
    # No early exit for "equal transforms": under ordinary convolution the Mellin ratio of
    # the images is close to 1 for any pair (the identity it relies on does not hold), and
    # the fit below is what the thesis's method returns.

    def resid(x: np.ndarray) -> np.ndarray:
        k1 = _kernel_mellin(kfn(x[0], x[1]), orders)
        k2 = _kernel_mellin(kfn(x[2], x[3]), orders)
        return (np.log(k1 / k2) - data) / sd

    starts = [np.array(s) for s in ((tm * 1.3, qm, tm * 0.6, qm), (tm * 0.6, qm, tm * 1.3, qm))]
    res = _solve(resid, starts, lo, hi)
    se, ok, reason = _uncertainty(res, n)
    return PairEstimate(*map(float, res.x), *map(float, se),
                        residual=float(np.sqrt(2 * res.cost / n)), determined=ok,
                        reason=reason, method="mellin", n_bands=n)
