"""Bands, cells and the band model of the pair's DCT statistics (private leaf).

The statistics :func:`veil.estimate.from_pair`'s Fourier fit (:mod:`._fourier`) is weighted
by: radial frequency bands, cells of (nearly) one eigenvalue, and the second-moment model
of the band statistics with its covariances and Jacobian.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

__all__ = ["Cells", "coefficient_cells", "frequency_cells"]

#: Eigenvalue scale below which a cell's ratio statistic is tamed (:meth:`_BandModel._scaled`).
_TAU = 0.02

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
