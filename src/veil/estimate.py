"""Estimation of medium parameters from images (SPEC §4 application 2)."""

from __future__ import annotations

from collections import OrderedDict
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
#: Fits from this many grid starts in distinct basins (see ``from_pair``).
_N_STARTS = 3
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
    fit_noise: bool = True,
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
        Noise σ of each image (float units); ``None``: :func:`veil.restore.estimate_noise`
        capped by the high-frequency band statistics. For ``"fourier"`` these only start
        the weights unless ``fit_noise=False``: the fit re-estimates both noise variances.
    fit_noise : bool
        ``"fourier"``: estimate the two noise variances with the weather (default). False
        with ``noise`` given: hold them at ``noise²`` (a wrong value then biases the fit).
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
    >>> est = from_pair(convolve(f, ggd(2.0, 0.8)), convolve(f, ggd(1.0, 0.7)), model=ggd)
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
    if shift != (0, 0) and ncc >= min_ncc:
        # Phase correlation of two strongly blurred, quantized images can peak one pixel off
        # (measured on an 8-bit pair with correlation 1.00); refuse only if the images
        # really agree better at that offset than unshifted.
        ga = a if a.ndim == 2 else a.mean(axis=-1)
        gb = b if b.ndim == 2 else b.mean(axis=-1)
        moved = np.roll(gb, shift, axis=(0, 1))
        da, dm = ga - ga.mean(), moved - moved.mean()
        ncc_shift = float((da * dm).sum() / np.sqrt((da**2).sum() * (dm**2).sum()))
        if ncc_shift <= ncc:
            shift = (0, 0)
    if ncc < min_ncc or shift != (0, 0):
        raise VeilError(f"g1 and g2 do not look like a registered pair of one scene "
                        f"(normalized cross-correlation {ncc:.2f}, needs >= {min_ncc:g}; "
                        f"phase-correlation offset {shift}, needs (0, 0)); register them "
                        "first")
    b0, gain = b, float(a.mean() / b.mean())
    b = b * gain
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
        vq = max(_quantization_variance(g1, a), _quantization_variance(g2, b0))
        fixed = None if noise is None or fit_noise else (sig1**2, (sig2 * gain) ** 2)
        return _fit_fourier(a, b, kfn, lo, hi, sig1, sig2 * gain, tm, qm, v_floor=0.5 * vq,
                            noise=fixed)
    return _fit_mellin(a, b, kfn, lo, hi, sig1, sig2, tm, qm)


def _undetermined(reason: str, method: str, n: int, residual: float = float("nan"),
                  x: np.ndarray | None = None) -> PairEstimate:
    v = np.full(4, np.nan) if x is None else x
    return _estimate(v, np.full(4, np.inf), residual=residual, determined=False,
                     reason=reason, method=method, n_bands=n)


def _estimate(x: Any, se: Any, **kw: Any) -> PairEstimate:
    t1, q1, t2, q2 = (float(v) for v in x)
    s1, sq1, s2, sq2 = (float(v) for v in se)
    return PairEstimate(T1=t1, q1=q1, T2=t2, q2=q2, T1_se=s1, q1_se=sq1, T2_se=s2,
                        q2_se=sq2, **kw)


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


_BAND_CACHE: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, int]] = {}


def _bands(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, int]:
    """Radial bands of DCT frequency ``ρ = hypot(k/H, l/W)`` (label 0: DC, dropped).

    One DCT index wide at low frequencies, where the kernels' eigenvalues change fastest,
    2 % of ρ wide above: 110–230 bands for 128–1024 px, so the fit works on a few hundred
    band statistics instead of every coefficient.
    """
    hit = _BAND_CACHE.get(shape)
    if hit is not None:
        return hit
    h, w = shape
    rho = np.hypot(np.arange(h)[:, None] / h, np.arange(w)[None, :] / w).ravel()
    d = 1.0 / max(h, w)
    edges = [0.5 * d]
    top = float(rho.max())
    while edges[-1] <= top:
        edges.append(edges[-1] + max(d, 0.02 * edges[-1]))
    raw = np.searchsorted(np.asarray(edges), rho, side="right")  # 0 only for DC
    counts = np.bincount(raw, minlength=len(edges) + 1)
    used = np.flatnonzero(counts[1:]) + 1
    remap = np.zeros(len(edges) + 1, dtype=np.intp)
    remap[used] = np.arange(1, used.size + 1)
    labels = remap[raw]
    out = (labels, counts[used].astype(np.float64), int(used.size))
    if len(_BAND_CACHE) > 8:
        _BAND_CACHE.clear()
    _BAND_CACHE[shape] = out
    return out


def _quantization_variance(image: Any, arr: np.ndarray) -> float:
    """Variance of uniform quantization noise (step² / 12) for integer or quantized input."""
    dt = np.asarray(image).dtype
    if dt.kind in "iu":
        step = 1.0 / float(np.iinfo(dt).max)
        return step * step / 12.0
    if dt.kind == "f":
        # Float data on an 8- or 16-bit grid (e.g. read from a file and divided by 255).
        sample = arr.ravel()[:: max(1, arr.size // 20000)]
        for levels in (255.0, 65535.0):
            if np.allclose(sample * levels, np.round(sample * levels), atol=1e-4, rtol=0):
                return 1.0 / (levels * levels * 12.0)
    return 0.0


_COS_CACHE: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()


def _cos_matrix(n: int, r: int) -> np.ndarray:
    # C[k, m] = c_m cos(π k m / n), c_0 = 1, c_m = 2 (offsets ±m of a symmetric kernel)
    hit = _COS_CACHE.get((n, r))
    if hit is None:
        c = np.cos(np.pi * np.outer(np.arange(n), np.arange(r + 1)) / n)
        c[:, 1:] *= 2.0
        hit = _COS_CACHE[(n, r)] = c
        while len(_COS_CACHE) > 8:
            _COS_CACHE.popitem(last=False)
    return hit


def _eigenvalues(kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """:func:`veil.simulate.dct_eigenvalues` as two small matrix products.

    ``λ[k, l] = Σ h[m, n] cos(π k m / H) cos(π l n / W)`` over the kernel's quadrant (exact
    for any kernel size: the cosines are 2H-periodic); for kernels much smaller than the
    image this is several times cheaper than the DCT-I of the folded kernel.
    """
    from .simulate import _check_kernel, _is_symmetric, dct_eigenvalues

    k = _check_kernel(kernel)
    rh, rw = k.shape[0] // 2, k.shape[1] // 2
    h, w = shape
    if not _is_symmetric(k) or 4 * (rh + rw) > h + w:
        return dct_eigenvalues(k, shape)  # validates, or folds a kernel as wide as the image
    quad = k[rh:, rw:]
    return (_cos_matrix(h, rh) @ quad) @ _cos_matrix(w, rw).T


class _BandModel:
    """Second-moment model of the band statistics of a pair (the weighted fit's data).

    Per DCT coefficient ``G_i = λ_i F + n_i`` with white noise of variance ``v_i``. In a band
    ``b`` (``n_b`` coefficients) the observed means ``m11, m22, m12`` of ``G1², G2², G1 G2``
    give, with ``ρ = λ1 / λ2`` (band means of the eigenvalues), the scene-free statistics
    ``d1 = m11 − ρ m12`` and ``d2 = m22 − m12 / ρ`` whose expectation is ``(v1, v2)`` in every
    band. Their 2×2 covariance given F (derived from Gaussian noise moments) is
    ``Var d1 = ((λ1² s + v1)(v1 + ρ² v2) + v1²) / n_b``,
    ``Var d2 = ((λ2² s + v2)(v2 + v1 / ρ²) + v2²) / n_b``,
    ``Cov = (v1 v2 − λ1 λ2 s (v1 / ρ + ρ v2)) / n_b``, ``s`` the scene power ``m12 / (λ1 λ2)``.
    The noise variances are intercepts, solved in closed form for every trial kernel pair
    (variable projection), so they need no separate estimate; the weights are refreshed
    between rounds (iteratively reweighted least squares).
    """

    def __init__(self, g1: np.ndarray, g2: np.ndarray, shape: tuple[int, int],
                 v_floor: float, noise: tuple[float, float] | None) -> None:
        self.labels, counts, self.nb = _bands(shape)
        nc = g1.shape[0]
        self.counts = counts  # coefficients per band per channel (for eigenvalue means)
        self.n = counts * nc
        lab = self.labels

        def band(x: np.ndarray) -> np.ndarray:
            return np.bincount(lab, weights=x, minlength=self.nb + 1)[1:] / self.n

        p11, p22 = (g1 * g1).sum(axis=0), (g2 * g2).sum(axis=0)
        self.m11, self.m22 = band(p11), band(p22)
        self.p11, self.p22 = p11, p22
        p12 = (g1 * g2).sum(axis=0)
        self.m12 = band(p12)
        self.p12 = p12
        self._band = band
        self.v_floor = v_floor
        h, w = shape
        rho = np.hypot(np.arange(h)[:, None] / h, np.arange(w)[None, :] / w).ravel()
        low = np.flatnonzero((rho < 16.0 / max(h, w)) & (rho > 0))
        rest = np.flatnonzero(rho >= 16.0 / max(h, w))
        self.subset = np.concatenate([low, rest[:: max(1, rest.size // 6000)]])
        self.fixed = None if noise is None else np.array(noise, dtype=np.float64)

    def hf_intercept(self, mii: np.ndarray) -> float:
        """Noise variance from the top half of the bands: ``m_ii = slope · m12 + v_i``.

        There the glow has faded and ``λ1/λ2`` is nearly the flat direct-weight ratio, so the
        scene's power enters both through ``m12``; the intercept is the noise (a start only).
        """
        top = slice(self.nb // 2, None)
        x, y, wt = self.m12[top], mii[top], np.sqrt(self.n[top])
        if x.size < 3:
            return float("inf")
        A = np.stack([x, np.ones_like(x)], axis=1) * wt[:, None]
        coef = np.linalg.lstsq(A, y * wt, rcond=None)[0]
        return float(coef[1]) if coef[1] > 0 else float("inf")

    def lam(self, full: np.ndarray) -> np.ndarray:
        return np.bincount(self.labels, weights=full.ravel(),
                           minlength=self.nb + 1)[1:] / self.counts

    def weights(self, l1: np.ndarray, l2: np.ndarray, v: np.ndarray,
                full: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, ...]:
        v1, v2 = max(v[0], self.v_floor), max(v[1], self.v_floor)
        if full is None:
            rho = l1 / l2
            s = np.maximum(self.m12 / (l1 * l2), 0.0)
            c11 = (l1 * l1 * s + v1) * (v1 + rho * rho * v2) + v1 * v1
            c22 = (l2 * l2 * s + v2) * (v2 + v1 / (rho * rho)) + v2 * v2
            c12 = v1 * v2 - l1 * l2 * s * (v1 / rho + rho * v2)
        else:
            # Per coefficient with its own λ1, λ2: the band's covariance keeps the spread of
            # the ratio inside the band (it is far from rank one at low frequency).
            # The scene power enters per band (F² ≈ m12 / (λ1 λ2) of the band), not per
            # coefficient: weights built from each coefficient's own G² follow the noise of
            # the statistics they weight, which biased T and q low at 30 dB (measured).
            rk = full[0] / full[1]
            band = self._band
            sk = np.concatenate([[0.0], np.maximum(self.m12 / (l1 * l2), 0.0)])[self.labels]
            k1, k2 = full[0], full[1]
            c11 = band((k1 * k1 * sk + v1) * (v1 + rk * rk * v2)) + v1 * v1
            c22 = band((k2 * k2 * sk + v2) * (v2 + v1 / (rk * rk))) + v2 * v2
            c12 = v1 * v2 - band(k1 * k2 * sk * (v1 / rk + rk * v2))
            c11 = np.maximum(c11, v1 * v1)
            c22 = np.maximum(c22, v2 * v2)
        det = np.maximum(c11 * c22 - c12 * c12, 1e-12 * c11 * c22)
        # W = n C^-1, as (a, b, c) of [[a, b], [b, c]]
        return self.n * c22 / det, -self.n * c12 / det, self.n * c11 / det

    def resid(self, l1: np.ndarray, l2: np.ndarray, w: tuple[np.ndarray, ...],
              full: tuple[np.ndarray, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        if full is None:  # band-mean eigenvalues (quick, for ranking grid starts)
            rho = l1 / l2
            d1 = self.m11 - rho * self.m12
            d2 = self.m22 - self.m12 / rho
        else:  # every coefficient's own ratio: exact, whatever the width of the bands
            rk = full[0] / full[1]
            d1 = self.m11 - self._band(rk * self.p12)
            d2 = self.m22 - self._band(self.p12 / rk)
        a, b, c = w
        if self.fixed is not None:
            v = self.fixed
        else:  # weighted least-squares intercepts, (Σ W) v = Σ W d
            sa, sb, sc = a.sum(), b.sum(), c.sum()
            r1, r2 = (a * d1 + b * d2).sum(), (b * d1 + c * d2).sum()
            det = sa * sc - sb * sb
            v = np.array([(sc * r1 - sb * r2) / det, (sa * r2 - sb * r1) / det])
            v = np.maximum(v, self.v_floor)
        e1, e2 = d1 - v[0], d2 - v[1]
        ra = np.sqrt(a)
        out = np.concatenate([ra * e1 + (b / ra) * e2,
                              np.sqrt(np.maximum(c - b * b / a, 0.0)) * e2])
        return out, v


def _valley_errors(res: Any, se: np.ndarray, others: list[np.ndarray], fit: Any,
                   exact: Any, lamf: Any, bm: _BandModel, v: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, s: float) -> np.ndarray:
    """Standard errors that also cover the shallow valley of the fit.

    The pair nearly fixes only ``λ1/λ2``, so a common change of both kernels is a curved,
    flat-bottomed valley where the linearized ``(JᵀJ)⁻¹`` is far too small (measured: truths
    at Δχ² ≈ 5 lay 6 linear SE away). Two profile fits hold T1 at ±15 % and refit the other
    three (they follow the curved valley); every solution found (these and the other
    starts'), at Δχ² = D (all under the weights at the best fit) and offset d, bounds the
    error from below by ``|d| / sqrt(max(D, 1))`` (a quadratic through both points).
    """
    probes = []
    for f in (1.15, 1 / 1.15):
        t1 = float(np.clip(res.x[0] * f, lo[0], hi[0]))
        if abs(t1 - res.x[0]) < 1e-3:
            continue
        blo, bhi = lo.copy(), hi.copy()
        blo[0], bhi[0] = t1 - 1e-6, t1 + 1e-6
        x0 = res.x.copy()
        x0[0] = t1
        x0[2] = float(np.clip(res.x[2] * f, lo[2], hi[2]))  # the valley moves both T
        probes.append(fit(x0, v, rounds=1, nfev=20, bounds=(blo, bhi))[0].x)
    f1, b1 = lamf(res.x[0], res.x[1])
    f2, b2 = lamf(res.x[2], res.x[3])
    wts = bm.weights(b1, b2, v, (f1, f2))
    c0 = float(np.sum(exact(res.x, wts)[0] ** 2))
    out = se.copy()
    for x in [*others, *probes]:
        d = np.abs(np.asarray(x) - res.x)
        dchi = (float(np.sum(exact(x, wts)[0] ** 2)) - c0) / (s * s)
        if dchi < 25.0:  # beyond 5 σ the point says nothing about the valley
            out = np.maximum(out, d / np.sqrt(max(dchi, 1.0)))
    return out


def _fit_fourier(a, b, kfn, lo, hi, sig1, sig2, tm, qm, *, v_floor=0.0, noise=None
                 ) -> PairEstimate:
    from .simulate import _dct_forward

    nc = 1 if a.ndim == 2 else a.shape[-1]
    g1 = _dct_forward(a.astype(np.float64), -1).reshape(nc, -1)
    g2 = _dct_forward(b.astype(np.float64), -1).reshape(nc, -1)
    shape = a.shape[:2]
    scale_v = float(max(np.var(a), np.var(b)))
    floor = max(v_floor, 1e-14 * scale_v)
    bm = _BandModel(g1, g2, shape, floor, noise)
    m = 2 * bm.nb
    fmemo: OrderedDict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def lamf(t: float, q: float) -> tuple[np.ndarray, np.ndarray]:
        # (every coefficient's eigenvalue, band means); a few kept (finite differences)
        key = (float(t), float(q))
        hit = fmemo.get(key)
        if hit is None:
            full = np.maximum(_eigenvalues(kfn(t, q), shape).ravel(), 1e-9)
            hit = (full, np.maximum(bm.lam(full), 1e-9))
            fmemo[key] = hit
            while len(fmemo) > 8:
                fmemo.popitem(last=False)
        return hit

    def exact(x: np.ndarray, wts: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
        f1, b1 = lamf(x[0], x[1])
        f2, b2 = lamf(x[2], x[3])
        return bm.resid(b1, b2, wts, (f1, f2))

    # Starting noise variances: the wavelet/spectral estimates (only the weights of the
    # first round use them; the fit re-estimates both variances).
    v = np.array([max(sig1**2, floor), max(sig2**2, floor)])
    if bm.fixed is not None:
        v = bm.fixed
    else:
        v = np.array([min(v[0], bm.hf_intercept(bm.m11)), min(v[1], bm.hf_intercept(bm.m22))])
        v = np.maximum(v, floor)
    ones = np.ones(bm.nb)
    # identical conditions: λ1 = λ2 explains the pair down to the noise
    w1 = bm.weights(ones, ones, v)
    r1, v = bm.resid(ones, ones, w1)
    w1 = bm.weights(ones, ones, v)
    r1, _ = bm.resid(ones, ones, w1)
    chi_one = float(np.mean(r1**2))
    if chi_one < 1.5:
        return _undetermined("the two images are equally degraded (their difference is at "
                             f"the noise level, chi2 per band statistic {chi_one:.3g}): "
                             "identical conditions determine neither (T, q)", "fourier",
                             bm.nb)

    grid = [(t, q) for t in np.geomspace(lo[0], hi[0], 8) for q in np.linspace(lo[1], hi[1], 5)]
    # Rank the grid pairs by the profile chi² (λ2 G1 − λ1 G2)² / (λ2² v1 + λ1² v2) on a
    # subset of coefficients (every low-frequency one, a stride of the rest): cheap, and
    # exact per coefficient (band means of λ are too coarse at low frequency for ranking).
    sub = bm.subset
    gs1, gs2 = g1[:, sub], g2[:, sub]
    subl: list[np.ndarray] = [np.maximum(_eigenvalues(kfn(t, q), shape).ravel()[sub], 1e-9)
                              for t, q in grid]
    scored = []
    for i, li in enumerate(subl):
        for j, lj in enumerate(subl):
            if i != j:
                rr = (lj * gs1 - li * gs2) ** 2 / (lj * lj * v[0] + li * li * v[1])
                scored.append((float(rr.sum()), i, j))
    scored.sort()

    from scipy.optimize import least_squares

    xs = np.array([1.0, 0.05, 1.0, 0.05])

    def fit(x0: np.ndarray, v0: np.ndarray, rounds: int = 2, nfev: int = 40,
            bounds: tuple[np.ndarray, np.ndarray] | None = None):
        blo, bhi = (lo, hi) if bounds is None else bounds
        x0 = np.clip(x0, blo + 1e-6 * (bhi - blo), bhi - 1e-6 * (bhi - blo))
        vv = v0
        res = None
        for _ in range(rounds):
            f1, b1 = lamf(x0[0], x0[1])
            f2, b2 = lamf(x0[2], x0[3])
            wts = bm.weights(b1, b2, vv, (f1, f2))

            def resid(x: np.ndarray, wts: tuple[np.ndarray, ...] = wts) -> np.ndarray:
                return exact(x, wts)[0]

            res = least_squares(resid, x0, bounds=(blo, bhi), x_scale=xs, diff_step=1e-4,
                                max_nfev=nfev, method="trf")
            _, vv_new = exact(res.x, wts)
            moved = np.max(np.abs(res.x - x0) / xs)
            x0, vv = res.x, vv_new
            if moved < 1e-3:
                break
        return res, vv

    # Fit from the best grid pairs in distinct basins (the pair nearly fixes only the ratio
    # λ1/λ2, so a common change of both kernels is a long shallow valley with local minima);
    # keep the best, and the best far one for the ambiguity test below.
    starts: list[np.ndarray] = []
    for _, i, j in scored:
        x0 = np.array([*grid[i], *grid[j]])
        if all(np.max(np.abs(np.log(x0[::2] / s0[::2]))) > 0.3
               or np.max(np.abs(x0[1::2] - s0[1::2])) > 0.1 for s0 in starts):
            starts.append(x0)
        if len(starts) >= _N_STARTS:
            break
    fits = [fit(x0, v) for x0 in starts]
    fits.sort(key=lambda fv: fv[0].cost)
    res, vfit_main = fits[0]
    rms = float(np.sqrt(2 * res.cost / m))
    other = fits[1][0] if len(fits) > 1 else None
    se, ok, reason = _uncertainty(res, m)
    # _uncertainty scales by the residual variance s²; keep s² ≥ 1 (never claim better than
    # the noise model allows) and inflate it when s > 1 (excess scatter: model error).
    s_u = float(np.sqrt(max(2.0 * res.cost / max(m - 4, 1), 1e-300)))
    se = se / s_u * max(s_u, 1.0)
    se_lin = se.copy()
    if ok:
        se = _valley_errors(res, se, [f[0].x for f in fits[1:]], fit, exact, lamf, bm,
                            vfit_main, lo, hi, max(rms, 1.0))
    edge = np.isclose(res.x, lo, rtol=0, atol=1e-3 * (hi - lo)) | np.isclose(
        res.x, hi, rtol=0, atol=1e-3 * (hi - lo))
    names = ("T1", "q1", "T2", "q2")
    if ok and np.any(edge):
        bad = ", ".join(nm for nm, e in zip(names, edge) if e)
        ok, reason = False, (f"{bad} at the edge of the search range (T_range, q_range): "
                             "the optimum may lie outside, or the data cannot tell")
    if ok and other is not None:
        dchi = 2 * (other.cost - res.cost) / max(rms, 1.0) ** 2
        far = np.abs(other.x - res.x) > 3 * se_lin + 1e-3 * (hi - lo)
        if dchi < 9.0 and np.any(far):
            alt_txt = ", ".join(f"{v:.3g}" for v in other.x)
            ok, reason = False, (f"ambiguous: a second solution ({alt_txt}) fits nearly as "
                                 f"well (chi2 difference {dchi:.2g} < 9)")
    # Quantization error of smooth images is not white (flat areas keep one level), so a
    # quantized pair leaves more scatter; the standard errors are inflated by it anyway.
    rms_max = 10.0 if v_floor > 0 else 3.0
    if ok and rms > rms_max:
        ok, reason = False, (f"poor fit (RMS residual {rms:.3g} noise units, about 1 "
                             "expected): the kernel model does not explain the pair — check "
                             "the model and pixel_angle, airlight (not modelled) and "
                             "registration")
    rel = se / np.array([res.x[0], 1.0, res.x[2], 1.0])
    if ok and (rel[0] > 0.25 or rel[2] > 0.25 or se[1] > 0.05 or se[3] > 0.05):
        ok, reason = False, ("weakly determined: standard errors "
                             + ", ".join(f"{nm} ±{s:.2g}" for nm, s in zip(names, se))
                             + " (the glow differences are near the noise)")
    return _estimate(res.x, se, residual=rms, determined=ok, reason=reason,
                     method="fourier", n_bands=bm.nb)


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
    return _estimate(res.x, se, residual=float(np.sqrt(2 * res.cost / n)), determined=ok,
                     reason=reason, method="mellin", n_bands=n)
