"""The Fourier (DCT band) estimator of :func:`veil.estimate.from_pair` (private).

In the DCT basis (reflect borders, symmetric kernels) ``G_i = λ_i F`` exactly, so the scene
cancels in the band statistics of the pair; the fit is weighted by the statistics' noise
covariance (:class:`._bandmodel._BandModel`) and started from a grid of kernel pairs.
"""

from __future__ import annotations

import inspect
import math
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from .._convolution import check_kernel, dct_eigenvalues, dct_forward, is_symmetric
from ._bandmodel import Cells, _BandModel
from ._fitting import PARAMETER_SCALE, FitResult, uncertainty

#: Fits from this many grid starts in distinct basins (see :func:`fit_fourier`).
_STARTS = 3
#: Termination tolerances of each least-squares round (ftol, xtol, gtol): the standard errors
#: are ~1e-3 relative, so 1e-5 loses nothing and saves a quarter of the kernel evaluations.
_TOL = 1e-5
#: The same for the fits from the starting grid when a final polish follows.
_START_TOL = 1e-3
#: Most corrections of the transfer against the exact operator (see fit_fourier).
_POLISH_PASSES = 2
#: Largest spacing of the starting grid: a factor in T, a step in q.
_GRID_T_STEP = 1.6
_GRID_Q_STEP = 0.1
#: The surrogate's grid (:meth:`RadialTransfer.surrogate`): the starting grid's T, and a
#: factor in 1 − q (the glow's width near q = 1 is about proportional to 1 − q). Ranking
#: the starts on this grid instead of the linear one lost basins (measured: 84 % of the
#: parameters within 2 SE against 88–91 %, 64 pairs at 256²).
_SURROGATE_Q_STEP = 1.35
#: Kernels the fit keeps: a trial point's two and its finite differences' four, for the
#: current and the previous point (a step that is rejected returns to it).
_MEMO_KERNELS = 12
#: The valley's profile fits in q hold q1 at these fractions of ``1 − q1`` from the solution,
#: in T T1 at these relative steps (each only where the one before is beyond 5 σ;
#: :func:`_valley_errors`); refits from a better profile point, at most this many.
_Q_PROBES = (0.03, 0.01, 0.003)
_T_PROBES = (0.15, 0.03, 0.01)
_VALLEY_WALKS = 2
#: Factors of T1 (and T2) at which the valley is probed when the fit explains the pair
#: markedly worse than the noise (see fit_fourier).
_VALLEY_REACH = (0.5, 0.7, 1.5, 2.2, 3.2)


def _nonzero(lam: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Eigenvalues kept at least ``eps`` from zero, their sign kept.

    A wide glow's transfer crosses zero (the kernel of heavy, broad scattering, e.g.
    T = 5.6, q = 0.73 at 1 mrad/px, has eigenvalues down to −0.04): the band statistics are
    exact for either sign, but clamping to a positive floor made those cells' ratios
    ``λ1/λ2`` huge and left a fit that could not explain a noiseless pair of its own model
    (RMS residual 4.7e3 noise units at the truth; measured).
    """
    lam = np.asarray(lam, dtype=np.float64)
    if lam.size and lam.min() >= eps:  # the common case, one reduction
        return lam
    small = np.abs(lam) < eps
    if not small.any():
        return lam
    return np.where(small, np.where(lam < 0, -eps, eps), lam)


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
    k = check_kernel(kernel)
    rh, rw = k.shape[0] // 2, k.shape[1] // 2
    h, w = shape
    if not is_symmetric(k) or 4 * (rh + rw) > h + w:
        return dct_eigenvalues(k, shape)  # validates, or folds a kernel as wide as the image
    quad = k[rh:, rw:]
    return (_cos_matrix(h, rh) @ quad) @ _cos_matrix(w, rw).T


def _surrogate_fit(sur: Any, bm: _BandModel, x0: np.ndarray, v0: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray, rounds: int = 2, nfev: int = 60,
                   tol: float = _TOL, ratio: bool = False) -> tuple[Any, np.ndarray]:
    """``fit_fourier``'s weighted fit (iteratively reweighted, ``rounds`` at most) on the
    grid surrogate, with the Jacobian from the spline's derivatives: no kernels, one
    evaluation per step. ``ratio``: in the ratio statistics (see :meth:`_BandModel.resid`).
    """
    from scipy.optimize import least_squares

    memo: dict[tuple[float, ...], tuple[np.ndarray, ...]] = {}

    def at(x: np.ndarray) -> tuple[np.ndarray, ...]:
        key = tuple(float(t) for t in x)
        if key not in memo:
            memo.clear()
            f1, g1 = sur.value_grad(x[0], x[1])
            f2, g2 = sur.value_grad(x[2], x[3])
            memo[key] = (_nonzero(f1), g1, _nonzero(f2), g2)
        return memo[key]

    x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
    vv, res = v0, None
    for _ in range(rounds):
        f1, _, f2, _ = at(x0)
        wts = bm.weights(bm.lam(f1), bm.lam(f2), vv, (f1, f2), ratio=ratio)

        def fun(x: np.ndarray, wts: tuple[np.ndarray, ...] = wts) -> np.ndarray:
            f1, _, f2, _ = at(x)
            return bm.resid(None, None, wts, (f1, f2), ratio=ratio)[0]

        def jac(x: np.ndarray, wts: tuple[np.ndarray, ...] = wts) -> np.ndarray:
            f1, g1, f2, g2 = at(x)
            return bm.resid_jacobian((f1, f2), (g1, g2), wts, ratio=ratio)

        res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=PARAMETER_SCALE,
                            max_nfev=nfev, method="trf", ftol=tol, xtol=tol, gtol=tol)
        f1, _, f2, _ = at(res.x)
        vv_new = bm.resid(None, None, wts, (f1, f2), ratio=ratio)[1]
        moved = np.max(np.abs(res.x - x0) / PARAMETER_SCALE)
        x0, vv = res.x, vv_new
        if moved < 1e-3:
            break
    return res, vv


def _profile_point(fit: Any, x: np.ndarray, k: int, held: float, j: int, partner: float,
                   width: float, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A profile fit from ``x``: parameter ``k`` held at ``held`` (within ±``width``), the
    valley's partner ``j`` started at ``partner``, the other three refitted."""
    blo, bhi = lo.copy(), hi.copy()
    blo[k], bhi[k] = held - width, held + width
    x0 = x.copy()
    x0[k], x0[j] = held, float(np.clip(partner, lo[j], hi[j]))
    return fit(x0, v, rounds=1, nfev=20, bounds=(blo, bhi))[0].x


def _valley_errors(res: Any, se: np.ndarray, others: list[np.ndarray], fit: Any,
                   exact: Any, weights_at: Any, v: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Standard errors that also cover the shallow valley of the fit, and a better point
    of it when one is found.

    The pair nearly fixes only ``λ1/λ2``, so a common change of both kernels is a curved,
    flat-bottomed valley where the linearized ``(JᵀJ)⁻¹`` is far too small (measured: truths
    at Δχ² ≈ 5 lay 6 linear SE away; for q near 0.9, 30 linear SE). Profile fits hold T1 at
    ±15 % (±3 %, ±1 % where the farther point lies beyond 5 σ), and q1 at ±3 % of ``1 − q1``
    (the scatter of q over noise draws at 40 dB; ±1 %, ±0.3 % the same way), and refit the
    other three (they follow the curved valley). The nearer points matter where the wall
    is steeper than a quadratic: at 1024² the ±15 % points alone left the errors 1.9–2.2×
    smaller than the scatter over noise draws (one pair, 8 draws; 1.1–1.3× with them).
    Every profile point, and every other start's solution within Δχ² < 25, at Δχ² = D (all
    under the weights at the best fit) and offset d, bounds the error from below by
    ``|d| / sqrt(max(D, 1))`` (a quadratic through both points; a lower bound too where the
    wall rises faster, as it does in q). The profile point that fits better than the
    solution by more than one unit of χ² (the fit stopped short in the valley, where the
    residual is far from linear in q) is
    returned as the second value, for a refit from there.
    """
    wts = weights_at(res.x, v)
    c0 = float(np.sum(exact(res.x, wts)[0] ** 2))

    def dchi(x: np.ndarray) -> float:
        return (float(np.sum(exact(x, wts)[0] ** 2)) - c0) / (s * s)

    def profile(k: int, held: float, j: int, partner: float, width: float
                ) -> tuple[np.ndarray, float]:
        x = _profile_point(fit, res.x, k, held, j, partner, width, v, lo, hi)
        return x, dchi(x)

    probes = []
    for sign in (1.0, -1.0):
        for step in _T_PROBES:
            f = (1.0 + step) ** sign
            t1 = float(np.clip(res.x[0] * f, lo[0], hi[0]))
            if abs(t1 - res.x[0]) < 1e-3:
                break
            probes.append(profile(0, t1, 2, res.x[2] * f, 1e-6))  # the valley moves both T
            if probes[-1][1] < 25.0:
                break
    for sign in (1.0, -1.0):
        for frac in _Q_PROBES:
            # the wall in q is steep (the residual far from linear): where the first
            # profile point lies beyond 5 σ, a nearer one says more
            q1 = float(np.clip(res.x[1] + sign * frac * (1.0 - res.x[1]), lo[1], hi[1]))
            if abs(q1 - res.x[1]) < 1e-5:
                break
            # the valley moves both q by about the same fraction of 1 − q
            probes.append(profile(1, q1, 3, res.x[3] + sign * frac * (1.0 - res.x[3]), 1e-7))
            if probes[-1][1] < 25.0:
                break
    out = se.copy()
    for x in others:
        dc = dchi(x)
        if dc < 25.0:  # beyond 5 σ another basin says nothing about the valley
            out = np.maximum(out, np.abs(np.asarray(x) - res.x) / np.sqrt(max(dc, 1.0)))
    better, best = None, -1.0
    for x, dc in probes:
        if not np.isfinite(dc):
            continue
        # a profile point is near, on a wall at least as steep as the quadratic
        out = np.maximum(out, np.abs(x - res.x) / np.sqrt(max(dc, 1.0)))
        if dc < best:
            better, best = np.asarray(x, dtype=np.float64), dc
    return out, better


def kernel_transfer(kfn: Callable[[float, float], np.ndarray], shape: tuple[int, int]
                    ) -> Callable[[float, float], np.ndarray]:
    """Every coefficient's eigenvalue of a rendered kernel (for :func:`coefficient_cells`)."""
    return lambda T, q: _eigenvalues(kfn(T, q), shape).ravel()


def fit_fourier(a: np.ndarray, b: np.ndarray, transfer: Callable[[float, float], np.ndarray],
                cells: Cells, lo: np.ndarray, hi: np.ndarray, sig1: float, sig2: float, *,
                v_floor: float = 0.0, noise: tuple[float, float] | None = None,
                progress: Callable[[int], None] | None = None,
                model_error: float = 0.0,
                reference: Callable[[float, float], np.ndarray] | None = None) -> FitResult:
    """The weighted band fit of :func:`veil.estimate.from_pair` (``method="fourier"``).

    ``a``, ``b``: the pair (b's mean already equalized to a's); ``transfer(T, q)``: the
    image-formation kernel's eigenvalue in every cell of ``cells``; ``lo``, ``hi``: bounds
    of ``(T1, q1, T2, q2)``; ``sig1``, ``sig2``: starting noise σ; ``v_floor``: smallest
    noise variance (quantization); ``noise``: fixed noise variances, or None to fit them;
    ``progress(n)``: called with the number of kernels evaluated so far;
    ``model_error``: absolute accuracy of the eigenvalues ``transfer`` gives (enters the
    weights, so the standard errors cover it); ``reference(T, q)``: the exact eigenvalue of
    every coefficient (``(H, W)``), evaluated once per image at the solution to correct
    ``transfer`` there before a final fit. A ``transfer`` with ``many(points)`` (one row per
    ``(T, q)``) gets the kernels of least_squares' finite differences and of the starting
    grid in one call each; with ``surrogate(Ts, qs)`` (and ``reference``) the starts run on
    that spline of it (:class:`~veil.estimate._transfer.GridSurrogate`).
    """
    nc = 1 if a.ndim == 2 else a.shape[-1]
    g1 = dct_forward(a.astype(np.float64), -1).reshape(nc, -1)
    g2 = dct_forward(b.astype(np.float64), -1).reshape(nc, -1)
    shape = a.shape[:2]
    scale_v = float(max(np.var(a), np.var(b)))
    floor = max(v_floor, 1e-14 * scale_v)
    bm = _BandModel(g1, g2, shape, floor, noise, cells, model_error)
    evaluated = [0]

    # Per-cell corrections of the transfer for image 1 and image 2 (zero until the polish).
    delta = [np.zeros(cells.count.size), np.zeros(cells.count.size)]

    def tick() -> None:
        # one kernel evaluated: the count for progress=
        evaluated[0] += 1
        if progress is not None:
            progress(evaluated[0])

    # What `fit` evaluates: the transfer, or for the valley's profile fits its spline
    # (`transfer.surrogate`, no kernels evaluated); the kept kernels are cleared on a switch.
    source: list[Any] = [transfer]

    def eigen(t: float, q: float, which: int = 0) -> np.ndarray:
        if source[0] is transfer:
            tick()
        return _nonzero(source[0](t, q) + delta[which])

    def grid_eigen(points: list[tuple[float, float]]) -> np.ndarray:
        # the starting grid's kernels, in one call where the transfer batches them
        many = getattr(transfer, "many", None)
        if many is None:
            return np.array([eigen(t, q) for t, q in points])
        out = many(points)
        for _ in points:
            tick()
        return _nonzero(out + delta[0])

    m = 2 * bm.nb

    def excess(chi2: float) -> bool:
        # χ² more than 5 σ above its expectation: the pair is explained worse than noise
        return chi2 > m + 5.0 * math.sqrt(2.0 * m)

    fmemo: OrderedDict[tuple[float, float, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def memo_key(t: float, q: float, which: int) -> tuple[float, float, int]:
        # the images share kernels until the polish corrects each
        return float(t), float(q), which if delta[which].any() else -1

    def keep(key: tuple[float, float, int], full: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hit = fmemo[key] = (full, _nonzero(bm.lam(full)))
        while len(fmemo) > _MEMO_KERNELS:
            fmemo.popitem(last=False)
        return hit

    def lamf(t: float, q: float, which: int) -> tuple[np.ndarray, np.ndarray]:
        # (every cell's eigenvalue, band means) of image `which`'s kernel; a few kept
        # (finite differences).
        key = memo_key(t, q, which)
        hit = fmemo.get(key)
        if hit is None:
            hit = keep(key, eigen(t, q, which))
        return hit

    def weights_at(x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        # the band model's weights at the kernel pair x with noise variances v
        f1, b1 = lamf(x[0], x[1], 0)
        f2, b2 = lamf(x[2], x[3], 1)
        return bm.weights(b1, b2, v, (f1, f2))

    def batched(fun: Callable[[np.ndarray], Any], points: Any) -> list[Any]:
        # least_squares' finite differences (its `workers` map): the kernels of all the
        # displaced points in one batch, then the residuals as usual (the same numbers).
        xs = list(points)
        many = getattr(source[0], "many", None)
        need: dict[tuple[float, float, int], tuple[float, float, int]] = {}
        for x in xs:
            for which, (t, q) in ((0, x[:2]), (1, x[2:])):
                key = memo_key(t, q, which)
                if key not in fmemo:
                    need.setdefault(key, (float(t), float(q), which))
        if many is not None and len(need) > 1:
            rows = many([(t, q) for t, q, _ in need.values()])
            for (key, (_, _, which)), row in zip(need.items(), rows):
                if source[0] is transfer:
                    tick()
                keep(key, _nonzero(row + delta[which]))
        return [fun(x) for x in xs]

    def exact(x: np.ndarray, wts: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
        f1, b1 = lamf(x[0], x[1], 0)
        f2, b2 = lamf(x[2], x[3], 1)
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
        return FitResult.undetermined(
            "the two images are equally degraded (their difference is at the noise level, "
            f"chi2 per band statistic {chi_one:.3g}): identical conditions determine neither "
            "(T, q)", bm.nb)

    # The starting grid keeps its spacing (a factor _GRID_T_STEP in T, _GRID_Q_STEP in q)
    # however wide the search box: a coarser grid misses the basin of the optimum in the
    # long shallow valley of the pair's ratio (seen over the calibrated range T 0.02-20).
    n_t = int(np.clip(math.ceil(math.log(hi[0] / lo[0]) / math.log(_GRID_T_STEP)) + 1, 8, 16))
    n_q = int(np.clip(math.ceil((hi[1] - lo[1]) / _GRID_Q_STEP) + 1, 5, 11))
    grid_t = np.geomspace(lo[0], hi[0], n_t)
    grid = [(t, q) for t in grid_t for q in np.linspace(lo[1], hi[1], n_q)]
    # The surrogate's starts end a few standard errors from the exact fit: only with the
    # polish (an exact fit from the best) below.
    make_surrogate = getattr(transfer, "surrogate", None)
    surrogate = None
    if make_surrogate is not None and reference is not None:
        n_u = int(np.clip(math.ceil(math.log((1 - lo[1]) / (1 - hi[1]))
                                    / math.log(_SURROGATE_Q_STEP)) + 1, 5, 14))
        surrogate = make_surrogate(grid_t, 1.0 - np.geomspace(1.0 - lo[1], 1.0 - hi[1], n_u))
    # Rank the grid pairs by the profile chi² Σ (λj G1 − λi G2)² / (λj² v1 + λi² v2) over
    # the scoring cells (every low-frequency one, a stride of the rest): exact per
    # coefficient from the cells' sums, and cheap (band means of λ are too coarse at low
    # frequency for ranking).
    if surrogate is None:
        lams = grid_eigen(grid)[:, bm.score_cells]
    else:
        lams = _nonzero(surrogate.subset(bm.score_cells).many(grid))
    # float32: the ranking only orders the grid pairs (their chi² differ by far more than
    # its rounding), at half the cost of ~50k pairs × ~400 cells.
    lams = lams.astype(np.float32)
    l_sq = lams * lams
    sq_p11, lam_p12 = l_sq * bm.score_p11.astype(np.float32), lams * bm.score_p12.astype(
        np.float32)
    sq_v1, p22 = l_sq * np.float32(v[0]), bm.score_p22.astype(np.float32)
    chi = np.empty((len(grid), len(grid)))
    for i, li in enumerate(lams):
        # every j at once: Σ_cells (λj² P11 − 2 λj λi P12 + λi² P22) / (λj² v1 + λi² v2)
        li2 = li * li
        num = sq_p11 - (2.0 * li) * lam_p12 + li2 * p22
        chi[i] = (num / (sq_v1 + li2 * np.float32(v[1]))).sum(axis=1)
    first, second = np.nonzero(~np.eye(len(grid), dtype=bool))
    ranked = np.lexsort((second, first, chi[first, second]))  # by chi², then i, then j

    from scipy.optimize import least_squares

    xs = PARAMETER_SCALE
    # SciPy >= 1.16 hands the finite differences' points to one map call
    workers = {"workers": batched} if "workers" in inspect.signature(
        least_squares).parameters else {}

    def fit(x0: np.ndarray, v0: np.ndarray, rounds: int = 2, nfev: int = 40,
            bounds: tuple[np.ndarray, np.ndarray] | None = None,
            tol: float = _TOL) -> tuple[Any, np.ndarray]:
        blo, bhi = (lo, hi) if bounds is None else bounds
        x0 = np.clip(x0, blo + 1e-6 * (bhi - blo), bhi - 1e-6 * (bhi - blo))
        vv = v0
        res: Any = None
        for _ in range(rounds):
            wts = weights_at(x0, vv)

            def resid(x: np.ndarray, wts: tuple[np.ndarray, ...] = wts) -> np.ndarray:
                return exact(x, wts)[0]

            res = least_squares(resid, x0, bounds=(blo, bhi), x_scale=xs, diff_step=1e-4,
                                max_nfev=nfev, method="trf", ftol=tol, xtol=tol, gtol=tol,
                                **workers)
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
    for i, j in zip(first[ranked], second[ranked]):
        x0 = np.array([*grid[i], *grid[j]])
        # Distinct in both T: starts that differ only in q (or one T) fall into one basin.
        if all(np.min(np.abs(np.log(x0[::2] / s0[::2]))) > 0.3 for s0 in starts):
            starts.append(x0)
        if len(starts) >= _STARTS:
            break
    if surrogate is not None:
        # The starts converge on the surrogate (no kernels; the Jacobian from its
        # derivatives); the best goes on to the exact fit (the polish), the others stay
        # where the surrogate put them (the ambiguity test evaluates them on the corrected
        # transfer, the valley's errors on the corrected spline).
        # The starts in the tamed statistics, and where the best of them explains the pair
        # worse than noise would (χ² more than 5 σ above its expectation), again in the
        # plain ratio ones: on the spline each finds basins the other misses (measured at
        # 1024²: 77 % and 84 % of 64 pairs determined, different ones); the polish below
        # sorts them out on the exact operator.
        fits = [_surrogate_fit(surrogate, bm, x0, v, lo, hi) for x0 in starts]
        if excess(min(2.0 * f.cost for f, _ in fits)):
            fits += [_surrogate_fit(surrogate, bm, x0, v, lo, hi, ratio=True)
                     for x0 in starts]
        fits.sort(key=lambda fv: fv[0].cost)
    else:
        # With the polish below the starts only need to find their basins (loose tolerance).
        fits = [fit(x0, v, tol=_START_TOL if reference is not None else _TOL)
                for x0 in starts]
        fits.sort(key=lambda fv: fv[0].cost)
    res, vfit_main = fits[0]
    other = fits[1][0] if len(fits) > 1 else None
    other_cost = None if other is None else float(other.cost)
    def polish(res: Any, v: np.ndarray) -> tuple[Any, np.ndarray]:
        # The transfer's small, smooth error (~1e-4, coherent over the low bands) would
        # bias the solution along the valley by several standard errors. Correct each
        # image's transfer by its difference from the exact operator at the solution (one
        # evaluation each), then refit from there. A second pass when the first moved the
        # solution (the correction is local).
        assert reference is not None
        for _ in range(_POLISH_PASSES):
            start = res.x.copy()
            for which, (t, q) in enumerate((res.x[:2], res.x[2:])):
                tick()
                ref = np.bincount(cells.labels, weights=np.asarray(
                    reference(t, q), dtype=np.float64).ravel(), minlength=cells.count.size)
                delta[which] = ref / np.maximum(cells.count, 1) - transfer(t, q)
            fmemo.clear()
            res, v = fit(res.x, v)
            if np.max(np.abs(res.x - start) / xs) < 0.01:
                break
        return res, v

    def chi_here(x: np.ndarray, v: np.ndarray) -> float:
        # χ² at x under its own weights (the transfer as corrected now)
        return float(np.sum(exact(x, weights_at(x, v))[0] ** 2))

    def other_basin(start: Any, v: np.ndarray, c_main: float, scale: float
                    ) -> tuple[Any, np.ndarray, float] | None:
        # `start` polished; kept (returned with its χ²) where it fits better than c_main by
        # more than `scale` at its own corrected operator, else the corrections restored
        saved = [d.copy() for d in delta]
        new, v_new = polish(start, v)
        c_new = chi_here(new.x, v_new)
        if c_new < c_main - scale:
            return new, v_new, c_new
        delta[:] = saved
        fmemo.clear()
        return None

    # Quantization error of smooth images is not white (flat areas keep one level), so a
    # quantized pair leaves more scatter; the standard errors are inflated by it anyway.
    rms_max = 10.0 if v_floor > 0 else 3.0
    if reference is not None:
        res, vfit_main = polish(res, vfit_main)
        # Other starts' solutions are polished too where they fit better on the corrected
        # operator, or where this one fits poorly (the spline ranked the basins), and the
        # best at its own corrected operator is kept: pairs in heavy fog left the truth in
        # another basin (measured at 1024²).
        c_main = chi_here(res.x, vfit_main)
        wts_main = weights_at(res.x, vfit_main)
        scale = max(float(np.sqrt(2 * res.cost / m)), 1.0) ** 2
        poor = scale > rms_max ** 2
        tried: list[np.ndarray] = [res.x]
        for cand, v_cand in fits[1:]:
            if any(np.max(np.abs(cand.x - x) / xs) < 0.05 for x in tried):
                continue  # the same basin
            if not poor and float(np.sum(exact(cand.x, wts_main)[0] ** 2)) >= c_main - scale:
                continue
            tried.append(cand.x)
            kept = other_basin(cand, v_cand, c_main, scale)
            if kept is not None:
                other, (res, vfit_main, c_main) = res, kept
                scale = max(float(np.sqrt(2 * res.cost / m)), 1.0) ** 2
                wts_main = weights_at(res.x, vfit_main)
                if scale <= rms_max ** 2:
                    break
        if excess(c_main) and scale <= rms_max ** 2:
            # The fit explains the pair markedly worse than noise would (χ² more than 5 σ
            # above its expectation) but not poorly enough to be flagged: the solution may
            # lie far along the curved valley, where a common change of both T keeps the
            # ratio (a 128² pair at T = 4.8 / 5.6 ended at T = 1.4 / 2.4, χ² 480 against
            # 230 at the truth, measured). Profile points with T1 (and T2 alike) scaled by
            # these factors, the rest refitted, and a polished refit from the best one.
            best_x, best_c = None, c_main - scale
            for f in _VALLEY_REACH:
                t1 = float(np.clip(res.x[0] * f, lo[0], hi[0]))
                if abs(math.log(t1 / res.x[0])) < 0.1:
                    continue
                x = _profile_point(fit, res.x, 0, t1, 2, res.x[2] * f, 1e-6, vfit_main, lo,
                                   hi)
                c = float(np.sum(exact(x, wts_main)[0] ** 2))
                if c < best_c:
                    best_x, best_c = x, c
            if best_x is not None:
                start = fit(best_x, vfit_main, rounds=1, nfev=20)[0]
                kept = other_basin(start, vfit_main, c_main, scale)
                if kept is not None:
                    other, (res, vfit_main, c_main) = res, kept
    for walk in range(_VALLEY_WALKS + 1):
        rms = float(np.sqrt(2 * res.cost / m))
        se, ok, reason = uncertainty(res, m)
        # uncertainty() scales by the residual variance s²; keep s² ≥ 1 (never claim better
        # than the noise model allows) and inflate it when s > 1 (excess scatter: model
        # error).
        s_u = float(np.sqrt(max(2.0 * res.cost / max(m - 4, 1), 1e-300)))
        se = se / s_u * max(s_u, 1.0)
        se_lin = se.copy()
        better = None
        if ok:
            if surrogate is not None:
                # The valley's profile fits on the surrogate, corrected to the exact
                # operator at the solution (as the transfer is by the polish): no kernels
                # evaluated. They keep finite differences: with the analytic Jacobian they
                # stalled at the kinks of the clamped noise intercepts and left the errors
                # unwidened (measured).
                offset = [lamf(t, q, k)[0] - surrogate(t, q)
                          for k, (t, q) in enumerate((res.x[:2], res.x[2:]))]
                saved = [d.copy() for d in delta]
                delta[:] = offset
                source[0] = surrogate
                fmemo.clear()
            se, better = _valley_errors(res, se, [f[0].x for f in fits[1:]], fit, exact,
                                        weights_at, vfit_main, lo, hi, max(rms, 1.0))
            if surrogate is not None:
                source[0] = transfer
                delta[:] = saved
                fmemo.clear()
        if better is None or walk == _VALLEY_WALKS or rms > rms_max:
            break
        # The fit stopped short in the valley (the residual is far from linear in q there,
        # and the steps shrink): refit from the better profile point, and keep the refit
        # only where the exact operator agrees that it fits better (the profile ran on the
        # spline).
        wts = weights_at(res.x, vfit_main)
        c_now = float(np.sum(exact(res.x, wts)[0] ** 2))
        new, v_new = fit(better, vfit_main, rounds=1, nfev=20)
        if float(np.sum(exact(new.x, wts)[0] ** 2)) > c_now - max(rms, 1.0) ** 2:
            break
        res, vfit_main = new, v_new
    if reference is not None and other is not None:
        # the other basin's cost under the weights at the solution, on the scale of res.cost
        wts_main = weights_at(res.x, vfit_main)
        other_cost = 0.5 * float(np.sum(exact(other.x, wts_main)[0] ** 2))
        res_cost = 0.5 * float(np.sum(exact(res.x, wts_main)[0] ** 2))
        other_cost += float(res.cost) - res_cost
    edge = np.isclose(res.x, lo, rtol=0, atol=1e-3 * (hi - lo)) | np.isclose(
        res.x, hi, rtol=0, atol=1e-3 * (hi - lo))
    names = ("T1", "q1", "T2", "q2")
    if ok and np.any(edge):
        bad = ", ".join(nm for nm, e in zip(names, edge) if e)
        ok, reason = False, (f"{bad} at the edge of the search range (T_range, q_range): "
                             "the optimum may lie outside, or the data cannot tell")
    if ok and other is not None and other_cost is not None:
        dchi = 2 * (other_cost - res.cost) / max(rms, 1.0) ** 2
        far = np.abs(other.x - res.x) > 3 * se_lin + 1e-3 * (hi - lo)
        if dchi < 9.0 and np.any(far):
            alt_txt = ", ".join(f"{v:.3g}" for v in other.x)
            ok, reason = False, (f"ambiguous: a second solution ({alt_txt}) fits nearly as "
                                 f"well (chi2 difference {dchi:.2g} < 9)")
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
    return FitResult(np.asarray(res.x, dtype=np.float64), se, rms, ok, reason, bm.nb)
