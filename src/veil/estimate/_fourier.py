"""The Fourier (DCT band) estimator of :func:`veil.estimate.from_pair` (private).

In the DCT basis (reflect borders, symmetric kernels) ``G_i = λ_i F`` exactly, so the scene
cancels in the band statistics of the pair; the fit is weighted by the statistics' noise
covariance (:class:`_BandModel`) and started from a grid of kernel pairs.
"""

from __future__ import annotations

import inspect
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._convolution import check_kernel, dct_eigenvalues, dct_forward, is_symmetric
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
#: The valley's profile fits in q hold q1 at these fractions of ``1 − q1`` from the solution
#: (the second only where the first is beyond 5 σ; :func:`_valley_errors`); refits from a
#: better profile point, at most this many.
_Q_PROBES = (0.03, 0.01)
_VALLEY_WALKS = 2
#: Factors of T1 (and T2) at which the valley is probed when the fit explains the pair
#: markedly worse than the noise (see fit_fourier).
_VALLEY_REACH = (0.5, 0.7, 1.5, 2.2, 3.2)
#: Eigenvalue scale below which a cell's ratio statistic is tamed (:meth:`_BandModel._scaled`).
_TAU = 0.02

_BAND_CACHE: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, int]] = {}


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


@dataclass(frozen=True)
class Cells:
    """Groups of DCT coefficients that share one kernel eigenvalue in the fit.

    Attributes
    ----------
    labels : (H·W,) ndarray
        Cell of every coefficient (raveled).
    band : (n,) ndarray
        Band label of every cell (0: the DC coefficient, dropped by the fit).
    count : (n,) ndarray
        Coefficients per cell.
    nu : (n,) ndarray
        Mean radial frequency ``hypot(k / 2H, l / 2W)`` of every cell, cycles per pixel.
    cos4, cos8 : (n,) ndarray
        Mean ``cos 4ψ``, ``cos 8ψ`` of the frequency angle ``ψ = atan2(k / 2H, l / 2W)``.
    """

    labels: np.ndarray
    band: np.ndarray
    count: np.ndarray
    nu: np.ndarray
    cos4: np.ndarray
    cos8: np.ndarray


def coefficient_cells(shape: tuple[int, int]) -> Cells:
    """One cell per coefficient: the fit uses every coefficient's own eigenvalue."""
    labels, _, _ = _bands(shape)
    h, w = shape
    fy, fx = np.arange(h)[:, None] / (2 * h), np.arange(w)[None, :] / (2 * w)
    psi = np.arctan2(fy, fx).ravel()
    return Cells(np.arange(h * w), labels, np.ones(h * w), np.hypot(fy, fx).ravel(),
                 np.cos(4 * psi), np.cos(8 * psi))


_CELL_CACHE: OrderedDict[tuple[int, int], Cells] = OrderedDict()

#: Radial frequencies below this many DCT indices keep one cell per distinct frequency.
_EXACT_INDICES = 32
#: Relative width of a cell above that (nested inside the bands).
_CELL_WIDTH = 1e-3


def frequency_cells(shape: tuple[int, int]) -> Cells:
    """Cells of (nearly) equal radial frequency, for a kernel whose eigenvalues depend on it.

    Every distinct ``hypot(k/H, l/W)`` below :data:`_EXACT_INDICES` indices is a cell (where
    the eigenvalues change fastest); above, cells are 0.1 % of the frequency wide, nested in
    the fit's bands: a few thousand cells for any image size.
    """
    hit = _CELL_CACHE.get(shape)
    if hit is not None:
        return hit
    h, w = shape
    band_labels, _, _ = _bands(shape)
    k = np.arange(h, dtype=np.int64)[:, None]
    m = np.arange(w, dtype=np.int64)[None, :]
    exact_key = (k * k * w * w + m * m * h * h).ravel()  # (H W ρ)², an integer
    rho = np.sqrt(exact_key.astype(np.float64)) / (h * w)
    low = rho < _EXACT_INDICES / max(h, w)
    key = exact_key.copy()
    offset = int(exact_key[low].max()) + 1 if np.any(low) else 0
    sub = np.floor(np.log(np.maximum(rho, 1e-300) * max(h, w)) / np.log1p(_CELL_WIDTH))
    key[~low] = offset + band_labels[~low] * 10_000_000 + sub[~low].astype(np.int64)
    _, labels = np.unique(key, return_inverse=True)
    labels = labels.ravel()
    count = np.bincount(labels).astype(np.float64)
    band = np.zeros(count.size, dtype=np.intp)
    band[labels] = band_labels
    nu = np.bincount(labels, weights=rho / 2.0) / count
    psi = np.arctan2(np.arange(h)[:, None] / h, np.arange(w)[None, :] / w).ravel()
    cos4 = np.bincount(labels, weights=np.cos(4 * psi)) / count
    cos8 = np.bincount(labels, weights=np.cos(8 * psi)) / count
    out = Cells(labels, band, count, nu, cos4, cos8)
    _CELL_CACHE[shape] = out
    while len(_CELL_CACHE) > 4:
        _CELL_CACHE.popitem(last=False)
    return out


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
    With every cell's own eigenvalues (the fit), each cell's ratio statistic is weighed by
    ``λ² / (λ² + τ²)`` (:meth:`_scaled`): the ratio's pole where a wide glow's eigenvalue
    crosses zero is gone, and the covariances follow the weights. The noise variances are
    intercepts, solved in closed form for every trial kernel pair (variable projection), so
    they need no separate estimate; the weights are refreshed between rounds (iteratively
    reweighted least squares). Eigenvalues are given per
    :class:`Cells` (one per coefficient, or one per radial frequency).
    """

    def __init__(self, g1: np.ndarray, g2: np.ndarray, shape: tuple[int, int],
                 v_floor: float, noise: tuple[float, float] | None, cells: Cells,
                 model_error: float = 0.0) -> None:
        self.model_error = model_error
        self.labels, counts, self.nb = _bands(shape)
        nc = g1.shape[0]
        self.counts = counts  # coefficients per band per channel (for eigenvalue means)
        self.n = counts * nc
        lab = self.labels

        def band(x: np.ndarray) -> np.ndarray:
            return np.bincount(lab, weights=x, minlength=self.nb + 1)[1:] / self.n

        p11, p22 = (g1 * g1).sum(axis=0), (g2 * g2).sum(axis=0)
        self.m11, self.m22 = band(p11), band(p22)
        p12 = (g1 * g2).sum(axis=0)
        self.m12 = band(p12)
        self.cell_band = cells.band
        self.cell_count = cells.count
        self.cell_p12 = np.bincount(cells.labels, weights=p12, minlength=cells.count.size)
        self.cell_p11 = np.bincount(cells.labels, weights=p11, minlength=cells.count.size)
        self.cell_p22 = np.bincount(cells.labels, weights=p22, minlength=cells.count.size)
        self.cell_n = cells.count * nc  # samples (coefficients × channels) per cell
        self.v_floor = v_floor
        # Per-cell sums of G1², G2², G1 G2 over their coefficients and channels (every
        # coefficient of a cell shares its eigenvalue): the starting grid's ranking statistic
        # is exact on them. Every low-frequency cell (below 16 DCT indices, where the glows
        # differ most) and a stride of the rest, about 400 cells: ranking ~30k grid pairs
        # costs a tenth of a second.
        cell_nu = cells.nu
        low = np.flatnonzero((cell_nu < 8.0 / max(shape)) & (cells.band > 0))
        rest = np.flatnonzero(cell_nu >= 8.0 / max(shape))
        self.score_cells = np.concatenate([low, rest[:: max(1, -(-rest.size // 300))]])
        n_cells = cells.count.size
        self.score_p11 = np.bincount(cells.labels, weights=p11,
                                     minlength=n_cells)[self.score_cells]
        self.score_p22 = np.bincount(cells.labels, weights=p22,
                                     minlength=n_cells)[self.score_cells]
        self.score_p12 = self.cell_p12[self.score_cells]
        self.score_n = cells.count[self.score_cells] * nc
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

    def _cell_sum(self, x: np.ndarray) -> np.ndarray:
        # band sums of per-cell values
        return np.bincount(self.cell_band, weights=x, minlength=self.nb + 1)[1:]

    def _coefficient_mean(self, x: np.ndarray) -> np.ndarray:
        # band means over coefficients of a per-cell function of the eigenvalues
        return self._cell_sum(self.cell_count * x) / self.counts

    def lam(self, full: np.ndarray) -> np.ndarray:
        """Band means of per-cell eigenvalues."""
        return self._coefficient_mean(full)

    def weights(self, l1: np.ndarray, l2: np.ndarray, v: np.ndarray,
                full: tuple[np.ndarray, np.ndarray] | None = None,
                ratio: bool = False) -> tuple[np.ndarray, ...]:
        v1, v2 = max(v[0], self.v_floor), max(v[1], self.v_floor)
        if full is not None and ratio:
            c11, c22, c12 = self._ratio_covariance(l1, l2, v1, v2, full)
        elif full is None:
            rho = l1 / l2
            s = np.maximum(self.m12 / (l1 * l2), 0.0)
            c11 = (l1 * l1 * s + v1) * (v1 + rho * rho * v2) + v1 * v1
            c22 = (l2 * l2 * s + v2) * (v2 + v1 / (rho * rho)) + v2 * v2
            c12 = v1 * v2 - l1 * l2 * s * (v1 / rho + rho * v2)
        else:
            # Per cell with its own λ1, λ2: the band's covariance keeps the spread of the
            # ratio inside the band (it is far from rank one at low frequency).
            # Per-sample covariances: means over the band's coefficients (every channel of a
            # coefficient shares its eigenvalue). The exact statistics are the λ²-weighted
            # ones of ``_scaled`` (no ratio of eigenvalues: a wide glow's cross zero); per
            # sample of a cell,
            # u1 = λ2² (G1² − ρ G1 G2) / ⟨λ2²⟩ and u2 = λ1² (G2² − G1 G2 / ρ) / ⟨λ1²⟩,
            # ⟨·⟩ the band's mean over its coefficients. Their covariances are the ratio
            # statistics' (class docstring) times λ2⁴, λ1⁴ and λ1² λ2², written without ρ.
            # The scene power enters per band (F² ≈ m12 / (λ1 λ2) of the band), not per
            # coefficient: weights built from each coefficient's own G² follow the noise of
            # the statistics they weight, which biased T and q low at 30 dB (measured); it is
            # the band's least-squares F² from G1 G2 = λ1 λ2 F², finite for any sign of λ.
            mean = self._coefficient_mean
            k1, k2 = full[0], full[1]
            s1, s2 = k1 * k1, k2 * k2
            s12 = s1 * s2
            tau2 = _TAU * _TAU
            e1, e2 = 1.0 / (s1 + tau2), 1.0 / (s2 + tau2)
            power = self._cell_sum(k1 * k2 * self.cell_p12) / np.maximum(
                self._cell_sum(self.cell_n * s12), 1e-300)
            sk = np.concatenate([[0.0], np.maximum(power, 0.0)])[self.cell_band]
            m1 = np.maximum(mean(s1 * e1), 1e-300)  # ⟨w1⟩, ⟨w2⟩
            m2 = np.maximum(mean(s2 * e2), 1e-300)
            mix = s2 * v1 + s1 * v2
            c11 = mean((s2 * (s1 * sk + v1) * mix + s2 * s2 * (v1 * v1)) * (e2 * e2)) / (m2 * m2)
            c22 = mean((s1 * (s2 * sk + v2) * mix + s1 * s1 * (v2 * v2)) * (e1 * e1)) / (m1 * m1)
            c12 = mean(s12 * (v1 * v2 - sk * mix) * (e1 * e2)) / (m1 * m2)
            c11 = np.maximum(c11, 1e-12 * v1 * v1)
            c22 = np.maximum(c22, 1e-12 * v2 * v2)
            if self.model_error > 0:
                # Eigenvalues known to ±ε only, alike over a band (unit errors δ1, δ2 of
                # image 1's and 2's): each statistic errs systematically, the ratio's error
                # weighed as the statistic is, δd1 = ε s (⟨λ1² λ2 e2⟩ δ2 − ⟨λ1 λ2² e2⟩ δ1)
                # / ⟨w2⟩, δd2 = ε s (⟨λ1 λ2² e1⟩ δ1 − ⟨λ1² λ2 e1⟩ δ2) / ⟨w1⟩ (e_i =
                # 1 / (λ_i² + τ²)); it does not average down over the band's n samples
                # (per-sample variance n δd²).
                s_b = np.maximum(power, 0.0)
                x112, x122 = k1 * k1 * k2, k1 * k2 * k2
                A, B = mean(x122 * e2) * s_b, mean(x112 * e2) * s_b
                A1, B1 = mean(x112 * e1) * s_b, mean(x122 * e1) * s_b
                eps2 = self.n * self.model_error ** 2
                c11 = c11 + eps2 * (A * A + B * B) / (m2 * m2)
                c22 = c22 + eps2 * (A1 * A1 + B1 * B1) / (m1 * m1)
                c12 = c12 - eps2 * (A * B1 + B * A1) / (m1 * m2)
        det = np.maximum(c11 * c22 - c12 * c12, 1e-12 * c11 * c22)
        # W = n C^-1, as (a, b, c) of [[a, b], [b, c]]
        return self.n * c22 / det, -self.n * c12 / det, self.n * c11 / det

    def _ratio_covariance(self, l1: np.ndarray, l2: np.ndarray, v1: float, v2: float,
                          full: tuple[np.ndarray, np.ndarray]
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-sample covariances of the ratio statistics ``m11 − ρ m12``, ``m22 − m12 / ρ``
        (class docstring) with every cell's own ratio: the starts' statistic (see
        :meth:`resid`). The scene power enters per band (F² ≈ m12 / (λ1 λ2) of the band),
        not per coefficient: weights built from each coefficient's own G² follow the noise
        of the statistics they weight, which biased T and q low at 30 dB (measured)."""
        rk = full[0] / full[1]
        mean = self._coefficient_mean
        sk = np.concatenate([[0.0], np.maximum(self.m12 / (l1 * l2), 0.0)])[self.cell_band]
        k1, k2 = full[0], full[1]
        c11 = mean((k1 * k1 * sk + v1) * (v1 + rk * rk * v2)) + v1 * v1
        c22 = mean((k2 * k2 * sk + v2) * (v2 + v1 / (rk * rk))) + v2 * v2
        c12 = v1 * v2 - mean(k1 * k2 * sk * (v1 / rk + rk * v2))
        c11 = np.maximum(c11, v1 * v1)
        c22 = np.maximum(c22, v2 * v2)
        if self.model_error > 0:
            # Eigenvalues known to ±ε only: the ratio ρ = λ1/λ2 errs by
            # δρ = ρ ε sqrt(1/λ1² + 1/λ2²) in every coefficient of a band alike, a
            # systematic error of d1 (−m12 δρ) and d2 (m12 δρ / ρ²) that does not average
            # down over the band's n samples (per-sample variance n δd²).
            rho = l1 / l2
            drho2 = (self.model_error * rho) ** 2 * (1.0 / (l1 * l1) + 1.0 / (l2 * l2))
            sys2 = self.n * self.m12 * self.m12 * drho2
            c11 = c11 + sys2
            c22 = c22 + sys2 / rho**4
            c12 = c12 - sys2 / (rho * rho)
        return c11, c22, c12

    def resid(self, l1: np.ndarray | None, l2: np.ndarray | None, w: tuple[np.ndarray, ...],
              full: tuple[np.ndarray, np.ndarray] | None = None, ratio: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted residuals and noise intercepts. ``full``: every cell's own eigenvalues
        (exact, whatever the width of the bands), in the ratio-free statistics of
        :meth:`_scaled`, or with ``ratio`` in the ratio statistics (the surrogate's starts:
        where eigenvalues are tiny, heavy fog, the spline's absolute error of ~1e-4 makes
        the ratio-free ones look good far from the truth, measured; the ratio statistics'
        poles there push the starts away instead). Without ``full``: band means, ratio
        statistics (quick)."""
        if full is None:
            assert l1 is not None and l2 is not None
            rho = l1 / l2
            d1 = self.m11 - rho * self.m12
            d2 = self.m22 - self.m12 / rho
        elif ratio:
            rk = full[0] / full[1]
            d1 = self.m11 - self._cell_sum(rk * self.cell_p12) / self.n
            d2 = self.m22 - self._cell_sum(self.cell_p12 / rk) / self.n
        else:
            d1, d2 = self._scaled(full)
        return self._project(d1, d2, w)

    def _cell_weights(self, full: tuple[np.ndarray, np.ndarray]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per cell ``(α2, β2, α1, β1)`` = ``(λ2², λ1 λ2) / (λ2² + τ²)`` and
        ``(λ1², λ1 λ2) / (λ1² + τ²)``, τ = :data:`_TAU` (see :meth:`_scaled`)."""
        k1, k2 = full
        tau2 = _TAU * _TAU
        e1, e2 = 1.0 / (k1 * k1 + tau2), 1.0 / (k2 * k2 + tau2)
        x = k1 * k2
        return k2 * k2 * e2, x * e2, k1 * k1 * e1, x * e1

    def _scaled(self, full: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The band statistics with every cell's ratio tamed where its eigenvalue is small.

        ``d1 = Σ w2 (P11 − ρ P12) / Σ n w2`` and ``d2 = Σ w1 (P22 − P12 / ρ) / Σ n w1`` over
        a band's cells (``P`` the cells' sums of ``G1²``, ``G2²``, ``G1 G2``, ``n`` their
        samples, ``ρ = λ1 / λ2``), with ``w_i = λ_i² / (λ_i² + τ²)``: any weights that
        depend on the eigenvalues alone keep the expectations ``(v1, v2)`` and the scene
        cancelling, and these remove the ratio's pole (``w2 ρ = λ1 λ2 / (λ2² + τ²)``). A
        wide glow's eigenvalues cross zero (heavy fog): with the plain ratio
        (``w = 1``) those cells dominated the statistic (χ² per statistic 190–910 at the
        truth of 1024² heavy-fog pairs, exact eigenvalues; 0.8–0.9 with the weights) and
        fits ended in wrong basins. Where ``|λ| ≫ τ`` (most cells) the weights are 1 and
        the statistics the ratio ones; fully λ²-weighted ones (τ → ∞) weighed the lowest
        bands' brightest cells most, which the band's single scene power in the
        covariance does not describe (χ² 240 per statistic 2 % from the truth, measured).
        """
        a2, b2, a1, b1 = self._cell_weights(full)
        x12 = self.cell_p12
        d1 = self._cell_sum(a2 * self.cell_p11 - b2 * x12) / np.maximum(
            self._cell_sum(self.cell_n * a2), 1e-300)
        d2 = self._cell_sum(a1 * self.cell_p22 - b1 * x12) / np.maximum(
            self._cell_sum(self.cell_n * a1), 1e-300)
        return d1, d2

    def _project(self, d1: np.ndarray, d2: np.ndarray, w: tuple[np.ndarray, ...],
                 linear: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        # The weighted residuals of (d1, d2) after the noise intercepts; `linear`: of a
        # change of d, with the intercepts' change kept where this mask is true (where
        # they are not clamped at the floor; none when they are fixed).
        a, b, c = w
        if self.fixed is not None:
            v = np.zeros(2) if linear is not None else self.fixed
        else:  # weighted least-squares intercepts, (Σ W) v = Σ W d
            v = self._intercepts(d1, d2, w)
            v = v * linear if linear is not None else np.maximum(v, self.v_floor)
        e1, e2 = d1 - v[0], d2 - v[1]
        ra = np.sqrt(a)
        out = np.concatenate([ra * e1 + (b / ra) * e2,
                              np.sqrt(np.maximum(c - b * b / a, 0.0)) * e2])
        return out, v

    @staticmethod
    def _intercepts(d1: np.ndarray, d2: np.ndarray, w: tuple[np.ndarray, ...]) -> np.ndarray:
        a, b, c = w
        sa, sb, sc = a.sum(), b.sum(), c.sum()
        r1, r2 = (a * d1 + b * d2).sum(), (b * d1 + c * d2).sum()
        det = sa * sc - sb * sb
        return np.array([(sc * r1 - sb * r2) / det, (sa * r2 - sb * r1) / det])

    def resid_jacobian(self, full: tuple[np.ndarray, np.ndarray],
                       grads: tuple[np.ndarray, np.ndarray],
                       w: tuple[np.ndarray, ...], ratio: bool = False) -> np.ndarray:
        """``∂ resid / ∂ (T1, q1, T2, q2)`` (exact-cell form), from the eigenvalues'
        derivatives ``grads`` ((2, cells) per image): the residuals are linear in the
        statistics ``d`` of :meth:`_scaled` (with ``ratio``, of the ratio statistics)."""
        if ratio:
            return self._ratio_jacobian(full, grads, w)
        k1, k2 = full
        d1, d2 = self._scaled(full)
        a2, _, a1, _ = self._cell_weights(full)
        tau2 = _TAU * _TAU
        e1, e2 = 1.0 / (k1 * k1 + tau2), 1.0 / (k2 * k2 + tau2)
        n = self.cell_n
        den1 = np.maximum(self._cell_sum(n * a2), 1e-300)
        den2 = np.maximum(self._cell_sum(n * a1), 1e-300)
        # an intercept clamped at the floor does not move (the residuals' kink)
        free = self._intercepts(d1, d2, w) > self.v_floor
        p11, p22, p12 = self.cell_p11, self.cell_p22, self.cell_p12
        # derivatives of the cells' weights (see _cell_weights) by their own eigenvalue
        da2 = 2.0 * k2 * tau2 * e2 * e2          # ∂α2/∂λ2
        db2_2 = k1 * (tau2 - k2 * k2) * e2 * e2  # ∂β2/∂λ2
        db2_1 = k2 * e2                          # ∂β2/∂λ1
        da1 = 2.0 * k1 * tau2 * e1 * e1
        db1_1 = k2 * (tau2 - k1 * k1) * e1 * e1
        db1_2 = k1 * e1
        cols = []
        for which, dk in ((0, grads[0][0]), (0, grads[0][1]), (1, grads[1][0]),
                          (1, grads[1][1])):
            if which == 0:  # λ1 moves
                dd1 = -self._cell_sum(db2_1 * dk * p12) / den1
                dd2 = (self._cell_sum(dk * (da1 * p22 - db1_1 * p12))
                       - d2 * self._cell_sum(n * da1 * dk)) / den2
            else:  # λ2 moves
                dd1 = (self._cell_sum(dk * (da2 * p11 - db2_2 * p12))
                       - d1 * self._cell_sum(n * da2 * dk)) / den1
                dd2 = -self._cell_sum(db1_2 * dk * p12) / den2
            cols.append(self._project(dd1, dd2, w, linear=free)[0])
        return np.stack(cols, axis=1)


    def _ratio_jacobian(self, full: tuple[np.ndarray, np.ndarray],
                        grads: tuple[np.ndarray, np.ndarray],
                        w: tuple[np.ndarray, ...]) -> np.ndarray:
        # the ratio statistics depend on the cells' ratios λ1/λ2 only
        rk = full[0] / full[1]
        d1 = self.m11 - self._cell_sum(rk * self.cell_p12) / self.n
        d2 = self.m22 - self._cell_sum(self.cell_p12 / rk) / self.n
        # an intercept clamped at the floor does not move (the residuals' kink)
        free = self._intercepts(d1, d2, w) > self.v_floor
        cols = []
        for drk in (grads[0][0] / full[1], grads[0][1] / full[1],
                    -rk * grads[1][0] / full[1], -rk * grads[1][1] / full[1]):
            dd1 = -self._cell_sum(drk * self.cell_p12) / self.n
            dd2 = self._cell_sum(drk * self.cell_p12 / (rk * rk)) / self.n
            cols.append(self._project(dd1, dd2, w, linear=free)[0])
        return np.stack(cols, axis=1)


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


def _valley_errors(res: Any, se: np.ndarray, others: list[np.ndarray], fit: Any,
                   exact: Any, weights_at: Any, v: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Standard errors that also cover the shallow valley of the fit, and a better point
    of it when one is found.

    The pair nearly fixes only ``λ1/λ2``, so a common change of both kernels is a curved,
    flat-bottomed valley where the linearized ``(JᵀJ)⁻¹`` is far too small (measured: truths
    at Δχ² ≈ 5 lay 6 linear SE away; for q near 0.9, 30 linear SE). Profile fits hold T1 at
    ±15 %, and q1 at ±3 % of ``1 − q1`` (the scatter of q over noise draws at 40 dB; ±1 %
    where that point lies beyond 5 σ), and refit the other three (they follow the curved
    valley). Every profile point, and every other start's solution within Δχ² < 25, at
    Δχ² = D (all under the weights at the best fit) and offset d, bounds the error from
    below by ``|d| / sqrt(max(D, 1))`` (a quadratic through both points; a lower bound too
    where the wall rises faster, as it does in q). The profile point that fits better than
    the solution by more than one unit of χ² (the fit stopped short in the valley, where the
    residual is far from linear in q) is
    returned as the second value, for a refit from there.
    """
    wts = weights_at(res.x, v)
    c0 = float(np.sum(exact(res.x, wts)[0] ** 2))

    def dchi(x: np.ndarray) -> float:
        return (float(np.sum(exact(x, wts)[0] ** 2)) - c0) / (s * s)

    def profile(k: int, held: float, j: int, partner: float, width: float
                ) -> tuple[np.ndarray, float]:
        # parameter k held at `held` (within ±width), the valley's partner j started at
        # `partner`, the other three refitted
        blo, bhi = lo.copy(), hi.copy()
        blo[k], bhi[k] = held - width, held + width
        x0 = res.x.copy()
        x0[k], x0[j] = held, float(np.clip(partner, lo[j], hi[j]))
        x = fit(x0, v, rounds=1, nfev=20, bounds=(blo, bhi))[0].x
        return x, dchi(x)

    probes = []
    for f in (1.15, 1 / 1.15):
        t1 = float(np.clip(res.x[0] * f, lo[0], hi[0]))
        if abs(t1 - res.x[0]) >= 1e-3:
            probes.append(profile(0, t1, 2, res.x[2] * f, 1e-6))  # the valley moves both T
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
        if min(2.0 * f.cost for f, _ in fits) > m + 5.0 * math.sqrt(2.0 * m):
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
            saved = [d.copy() for d in delta]
            new, v_new = polish(cand, v_cand)
            c_new = chi_here(new.x, v_new)
            if c_new < c_main - scale:
                other, res, vfit_main, c_main = res, new, v_new, c_new
                scale = max(float(np.sqrt(2 * res.cost / m)), 1.0) ** 2
                wts_main = weights_at(res.x, vfit_main)
                if scale <= rms_max ** 2:
                    break
                continue
            delta[:] = saved
            fmemo.clear()
        if c_main > m + 5.0 * math.sqrt(2.0 * m) and scale <= rms_max ** 2:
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
                blo, bhi = lo.copy(), hi.copy()
                blo[0], bhi[0] = t1 - 1e-6, t1 + 1e-6
                x0 = res.x.copy()
                x0[0], x0[2] = t1, float(np.clip(res.x[2] * f, lo[2], hi[2]))
                x = fit(x0, vfit_main, rounds=1, nfev=20, bounds=(blo, bhi))[0].x
                c = float(np.sum(exact(x, wts_main)[0] ** 2))
                if c < best_c:
                    best_x, best_c = x, c
            if best_x is not None:
                saved = [d.copy() for d in delta]
                start = fit(best_x, vfit_main, rounds=1, nfev=20)[0]
                new, v_new = polish(start, vfit_main)
                c_new = chi_here(new.x, v_new)
                if c_new < c_main - scale:
                    other, res, vfit_main, c_main = res, new, v_new, c_new
                else:
                    delta[:] = saved
                    fmemo.clear()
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
