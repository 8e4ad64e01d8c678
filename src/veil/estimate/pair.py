"""Two-image estimation of the weather (SPEC §4 application 2): :func:`from_pair`."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from .. import _validate
from .._convolution import check_image
from .._errors import VeilError
from .._noise import noise_floor, quantization_variance
from ..apsf import DEFAULT_PIXEL_ANGLE, GLOW_CONE, calibration_table
from ..media import default_pixel_angle
from ..moments import mellin_transform
from ..restore import estimate_noise
from ..simulate import weather_eigenvalues, weather_kernel
from ._bandmodel import Cells, coefficient_cells, frequency_cells
from ._fitting import PARAMETER_SCALE, FitResult, uncertainty
from ._fourier import fit_fourier, kernel_transfer
from ._transfer import RadialTransfer

#: Glow radii (pixels) up to which the Fourier fit renders the 2-D kernels.
_RENDER_BELOW = 64.0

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
    a = check_image(g1, channel_axis, "g1")
    b = check_image(g2, channel_axis, "g2")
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
    return lambda T, q: weather_kernel(T, q, model=model, pixel_angle=pixel_angle,
                                       pixel_scale=pixel_scale, form=form,
                                       include_direct=True, max_size=max_size)


@functools.lru_cache(maxsize=2)
def _radial_model(shape: tuple[int, int], pixel_angle: float) -> tuple[RadialTransfer, Cells]:
    # Kept for the next pair of the same size (a video, a batch): the transfer's tables
    # and its spline over the starting box (RadialTransfer.surrogate) are a fixed cost of
    # every new size.
    cells = frequency_cells(shape)
    return RadialTransfer(cells.nu, pixel_angle, harmonics=(cells.cos4, cells.cos8),
                          lattice=(cells.labels, shape)), cells


def _fourier_model(model: Any, pixel_angle: float | None, pixel_scale: float | None,
                   form: str, max_size: int | None, shape: tuple[int, int]
                   ) -> tuple[Callable[[float, float], np.ndarray], Cells]:
    """The kernels' eigenvalues for the Fourier fit, and the cells they are given on.

    The default calibrated radial kernel: from its radial profile (a Hankel transform per
    (T, q), :class:`~veil.estimate._transfer.RadialTransfer`) on cells of equal radial
    frequency. Other models, callables and kernels of at most :data:`_RENDER_BELOW` pixels'
    radius (cheap to render, and coarse enough on the pixel grid for the lattice to matter):
    every coefficient's eigenvalue of the rendered 2-D kernel.
    """
    if isinstance(model, str) and model == "calibrated" and form == "radial":
        if pixel_scale is not None:
            pa = 1.0 / _validate.check_scalar(pixel_scale, "pixel_scale", low=0.0,
                                              low_open=True)
        elif pixel_angle is not None:
            pa = _validate.check_scalar(pixel_angle, "pixel_angle", low=0.0, low_open=True)
        else:
            pa = DEFAULT_PIXEL_ANGLE  # not reached from from_pair (the default is filled in)
        if max_size is not None:
            _validate.check_int(max_size, "max_size", minimum=1)
        if GLOW_CONE / pa > _RENDER_BELOW:
            return _radial_model((int(shape[0]), int(shape[1])), float(pa))
    kfn = _kernel_fn(model, pixel_angle, pixel_scale, form, max_size)
    return kernel_transfer(kfn, shape), coefficient_cells(shape)


def _solve(residual_fn: Callable[[np.ndarray], np.ndarray], starts: list[np.ndarray],
           lo: np.ndarray, hi: np.ndarray) -> Any:
    from scipy.optimize import least_squares

    best = None
    for x0 in starts:
        x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
        res = least_squares(residual_fn, x0, bounds=(lo, hi), x_scale=PARAMETER_SCALE,
                            diff_step=1e-4, max_nfev=80, method="trf")
        if best is None or res.cost < best.cost:
            best = res
    return best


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
    progress: Callable[[int], None] | None = None,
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
    few starts. With the default calibrated radial kernel the eigenvalues come from the
    glow's radial profile (no 2-D renders while searching), the starts converge on a cubic
    spline of them over ``(ln T, −ln(1 − q))`` (analytic Jacobian, no kernel evaluations)
    and the best is polished against the exact operator of :func:`veil.simulate.weather`
    (:func:`veil.simulate.weather_eigenvalues`); the transfer and its spline are kept for
    the next pair of the same size. ``docs/weather.md`` has the accuracy, coverage and
    timings.

    Warning: the pair nearly fixes only ``λ1/λ2``, and along the flat valley of a common
    change of both kernels the objective can have a shallow local minimum; a few benchmark
    pairs (3 of 64 at 256²) end in one several standard errors from the truth and are still
    reported as determined.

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
    come from the Jacobian, ``cov = s² (JᵀJ)⁻¹``, widened along the valley by profile fits
    that hold T1 (±15 %, nearer where that point is beyond 5 σ) and q1 (±3 % of ``1 − q1``,
    nearer the same way) and refit the rest (measured with default settings at 40 dB on 64
    square pairs each, T in [1.2, 6]: the truth within 2 SE for 97 % of the parameters at
    256² and at 1024²; 98 % of the pairs determined). A wide glow's eigenvalues cross zero
    (heavy fog); the band statistics weigh each cell's ratio by ``λ² / (λ² + τ²)`` so they
    keep no pole there, and other starts' basins are polished too where the best one fits
    worse than the noise allows.

    Parameters
    ----------
    g1, g2 : (H, W) or (H, W, C) array_like
        The registered pair, same shape, non-negative intensities (at least 16×16). Their
        means are equalized first (an exposure difference cancels).
    model : str or callable
        Kernel model of :func:`veil.apsf.kernel`, or a function ``(T, q) -> kernel`` (odd,
        symmetric, summing to one).
    method : {"fourier", "mellin"}
    pixel_angle : float, optional
        Radians per pixel; ``None`` (and no ``pixel_scale``):
        :func:`veil.media.default_pixel_angle` of the image width (a 60° lens), as
        :func:`veil.simulate.weather` uses.
    pixel_scale, form, max_size
        Passed to :func:`veil.apsf.kernel`. The default calibrated radial kernel is not
        rendered (its eigenvalues come from its radial profile), so ``max_size`` only
        applies to the other models.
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
    progress : callable, optional
        ``progress(n)`` is called after each kernel evaluation with the number done so far
        (tens per fit with the default model, hundreds for rendered kernels; e.g. to drive a
        progress bar).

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
    if pixel_angle is None and pixel_scale is None and not callable(model) and model != "thesis":
        pixel_angle = default_pixel_angle(a.shape[1])  # a 60° lens, as simulate.weather
    kfn = _kernel_fn(model, pixel_angle, pixel_scale, form, max_size)
    lo = np.array([t_lo, q_lo, t_lo, q_lo])
    hi = np.array([t_hi, q_hi, t_hi, q_hi])
    if noise is None:
        floor = max(noise_floor(g1), noise_floor(g2))
        sig1 = max(float(estimate_noise(a, channel_axis=-1)), floor)
        sig2 = max(float(estimate_noise(b, channel_axis=-1)), floor)
    else:
        sig1 = _validate.check_scalar(noise[0], "noise[0]", low=0.0)
        sig2 = _validate.check_scalar(noise[1], "noise[1]", low=0.0)
    if method == "fourier":
        vq = max(quantization_variance(g1, a), quantization_variance(g2, b0))
        fixed = None if noise is None or fit_noise else (sig1**2, (sig2 * gain) ** 2)
        transfer, cells = _fourier_model(model, pixel_angle, pixel_scale, form, max_size,
                                         a.shape[:2])
        fast = isinstance(transfer, RadialTransfer)
        shape = (int(a.shape[0]), int(a.shape[1]))

        def reference(T: float, q: float) -> np.ndarray:
            # The operator simulate.weather applies (split kernels included), exactly.
            return weather_eigenvalues(T, q, shape, model=model, pixel_angle=pixel_angle,
                                       pixel_scale=pixel_scale, form=form,
                                       max_size=max_size, precision="double")

        # Hundreds of small matrix-vector products: BLAS threads only contend for them.
        with threadpool_limits(limits=1, user_api="blas") if fast else \
                contextlib.nullcontext():
            fitted = fit_fourier(a, b, transfer, cells, lo, hi, sig1, sig2 * gain,
                                 v_floor=0.5 * vq, noise=fixed, progress=progress,
                                 model_error=getattr(transfer, "accuracy", 0.0),
                                 reference=reference if fast else None)
    else:
        fitted = _fit_mellin(a, b, kfn, lo, hi, sig1, sig2)
    return _pair_estimate(fitted, method)


def _pair_estimate(fitted: FitResult, method: str) -> PairEstimate:
    t1, q1, t2, q2 = (float(v) for v in fitted.x)
    s1, sq1, s2, sq2 = (float(v) for v in fitted.se)
    return PairEstimate(T1=t1, q1=q1, T2=t2, q2=q2, T1_se=s1, q1_se=sq1, T2_se=s2,
                        q2_se=sq2, residual=float(fitted.residual), determined=fitted.determined,
                        reason=fitted.reason, method=method, n_bands=fitted.n_bands)


def _kernel_mellin(k: np.ndarray, orders: np.ndarray) -> np.ndarray:
    c0, c1 = k.shape[0] // 2, k.shape[1] // 2
    quad = k[c0:, c1:]
    y = np.arange(quad.shape[0]) + 0.5
    x = np.arange(quad.shape[1]) + 0.5
    return np.array([(y[:, None] ** (v - 1) * x[None, :] ** (s - 1) * quad).sum()
                     for s, v in orders])


def _fit_mellin(a: np.ndarray, b: np.ndarray, kfn: Callable[[float, float], np.ndarray],
                lo: np.ndarray, hi: np.ndarray, sig1: float, sig2: float) -> FitResult:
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

    tm, qm = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])  # middle of the search box
    starts = [np.array(s) for s in ((tm * 1.3, qm, tm * 0.6, qm), (tm * 0.6, qm, tm * 1.3, qm))]
    res = _solve(resid, starts, lo, hi)
    se, ok, reason = uncertainty(res, n)
    return FitResult(np.asarray(res.x, dtype=np.float64), se, float(np.sqrt(2 * res.cost / n)),
                     ok, reason, n)
