"""Shared kernels of the invariant families: one moment pass, zero-safe ratios, Flusser's C.

Every family of :mod:`veil.invariants` evaluates a few ratios of moments taken from one central
pass (:func:`pack_moments`); :func:`veil.invariants.all_invariants` shares a single pass among
all of them. Conventions (zero denominators, constant images) are described in the package
notes of :mod:`veil.invariants`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import comb

from .._errors import VeilError
from .._moment_engine import central_pass, complex_from_central, vandermonde
from .._validate import check_int, check_orders

#: Relative threshold below which a moment counts as zero (see the package notes).
ZERO_TOL = 1e-10

# --------------------------------------------------------------------------------------------
# one pass of moments, shared by every family
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MomentPack:
    """Normalized central moments up to ``order`` and the data for their zero thresholds."""

    mu: np.ndarray   # (N, K, K) μ[n, p, q] in coordinates / L
    L: float
    m00: np.ndarray  # (N,)
    ex: np.ndarray   # (N, 2K-1) Σ_j |u_j|^a Σ_i |f_ij|
    ey: np.ndarray   # (N, 2K-1) Σ_i |w_i|^b Σ_j |f_ij|
    xc: np.ndarray   # (N,) centroid x_c / L
    yc: np.ndarray   # (N,) centroid y_c / L
    acols: np.ndarray  # (N, W) Σ_i |f_ij|
    arows: np.ndarray  # (N, H) Σ_j |f_ij|
    exponent: np.ndarray  # (N,) the moments are those of f · 2^-exponent (extreme intensities)

    @functools.cached_property
    def _mu_bounds(self) -> np.ndarray:
        # all Cauchy–Schwarz bounds at once: the families index them a dozen times per call
        return np.sqrt(self.ex[:, 0::2, None] * self.ey[:, None, 0::2])

    def mu_bound(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return self._mu_bounds[:, p, q]

    def c_bound(self, d: np.ndarray) -> np.ndarray:
        return 2.0 ** np.maximum(d / 2 - 1, 0) * (self.ex[:, d] + self.ey[:, d])


def pack_moments(F: np.ndarray, order: int, total: int | None = None,
                 bound: int | None = None) -> MomentPack:
    """One central pass up to ``order`` (only ``p + q ≤ total`` when given) and the bounds.

    ``bound`` is the highest power in ``ex``/``ey`` that the caller indexes (default
    ``2·order``, what ``mu_bound`` needs at ``p, q ≤ order``); up to ``order`` the powers of
    the pass are reused.
    """
    c = central_pass(F, order, total)
    bound = 2 * order if bound is None else bound
    if bound <= order:
        PX, PY = np.abs(c.X[:, :bound + 1]), np.abs(c.Y[:, :bound + 1])
    else:
        PX, PY = vandermonde(np.abs(c.u), bound), vandermonde(np.abs(c.w), bound)
    # einsum, not `@`: no BLAS call (a small multi-threaded GEMV costs more than it computes)
    ex = np.einsum("naw,nw->na", PX, c.acols)
    ey = np.einsum("nah,nh->na", PY, c.arows)
    return MomentPack(c.mu, c.L, c.m00, ex, ey, 0.5 / c.L - c.u[:, 0], 0.5 / c.L - c.w[:, 0],
                      c.acols, c.arows, c.exponent)


def safe_ratio(num: np.ndarray, den: np.ndarray, num_bound: np.ndarray,
               den_bound: np.ndarray) -> np.ndarray:
    """``num / den`` with the zero convention of the package notes (no warnings)."""
    zero_den = ~(np.abs(den) > ZERO_TOL * den_bound)
    num = np.where(np.abs(num) > ZERO_TOL * num_bound, num, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / np.where(zero_den, 1, den)
    return np.where(zero_den, np.nan, out)


def parse_orders(orders: Any, name: str = "orders", *, odd: bool = False) -> np.ndarray:
    pairs = check_orders(orders, name)
    arr = np.array(pairs, dtype=int).reshape(-1, 2)
    if odd:
        even = arr[(arr.sum(axis=1) % 2) == 0]
        if even.size:
            raise VeilError(f"{name} must have p + q odd for the blur-invariant family "
                            f"(Flusser–Suk C(p, q) vanishes for p + q even), got "
                            f"{tuple(map(int, even[0]))}")
    return arr


def reject_constant(F: np.ndarray, values: np.ndarray, lead: tuple[int, ...],
                    orders: np.ndarray, channel_axis: int | None = None) -> None:
    """Raise if an image whose result holds NaN is constant (package notes: constant images).

    Only images with an undefined value are looked at (a cheap scan of the result), so valid
    input pays nothing more; the min/max pass runs on those images alone.
    """
    undefined = np.isnan(values).any(axis=-1)
    if not undefined.any():
        return
    for idx in np.flatnonzero(undefined):
        img = F[idx]
        lo = img.min()
        if lo != img.max():
            continue
        where = "image" if not lead else (
            f"image at batch index {tuple(int(i) for i in np.unravel_index(idx, lead))}"
            + ("" if channel_axis is None else " (channel index last)"))
        bad = [tuple(int(x) for x in o) for o in orders[np.isnan(values[idx])][:3]]
        raise VeilError(f"{where} is a constant image (every value {float(lo):g}): its central "
                        "moments of odd order vanish, so the ratio invariants are undefined "
                        f"(0/0 at orders {', '.join(map(str, bad))}"
                        f"{', ...' if np.isnan(values[idx]).sum() > 3 else ''}); "
                        "give an image with some variation")


def check_shift(n: Any) -> int:
    return check_int(n, "n", minimum=1, maximum=64)


def as_features(values: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    return values.reshape((*lead, values.shape[-1]))


# --------------------------------------------------------------------------------------------
# family kernels on a pack (so all_invariants can share one pass)
# --------------------------------------------------------------------------------------------

def central_ratio(pk: MomentPack, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    return safe_ratio(pk.mu[:, s, v], pk.mu[:, v, s], pk.mu_bound(s, v), pk.mu_bound(v, s))


def combined_ratio(pk: MomentPack, o: np.ndarray, n: int) -> np.ndarray:
    s, v = o[:, 0], o[:, 1]
    return central_ratio(pk, s, v) * central_ratio(pk, v + n, s + n)


def complex_ratio(pk: MomentPack, o: np.ndarray, n: int, kmax: int) -> np.ndarray:
    c = complex_from_central(pk.mu, kmax)
    p, q = o[:, 0], o[:, 1]
    r1 = safe_ratio(c[:, p, q], c[:, q, p], pk.c_bound(p + q), pk.c_bound(p + q))
    d2 = p + q + 2 * n
    r2 = safe_ratio(c[:, q + n, p + n], c[:, p + n, q + n], pk.c_bound(d2), pk.c_bound(d2))
    return r1 * r2


@functools.lru_cache(maxsize=1024)
def _flusser_weights(p: int, q: int) -> np.ndarray:
    """``C(p,n) C(q,m)`` for ``0 < n+m < p+q``, n+m even (other terms vanish), else 0."""
    n = np.arange(p + 1)[:, None]
    m = np.arange(q + 1)[None, :]
    keep = (n + m > 0) & (n + m < p + q) & ((n + m) % 2 == 0)
    return np.where(keep, comb(p, n) * comb(q, m), 0.0)


@functools.lru_cache(maxsize=64)
def _flusser_plan(pmax: int, qmax: int, K: int) -> tuple[Any, ...]:
    """Index arrays of the recursion for a ``(K, K)`` moment table, one level per odd d ≥ 3.

    Flat indices: targets ``(p, q)`` and sources ``C(p−n, q−m)`` into the ``(pmax+1, qmax+1)``
    result; ``μ_pq`` (``t_all``) and ``μ_nm`` (``nm_all``) into the table. For every target of
    total order d its terms ``w · C(p−n, q−m) · μ_nm`` are listed contiguously; ``levels``
    holds, per d, ``(targets, starts, sources, term slice, target slice)``, the slices into
    ``nm_all``, ``w_all`` and ``t_all``.
    """
    Q1 = qmax + 1
    levels, t_all, nm_all, w_all = [], [], [], []
    nt = nterm = 0
    for d in range(3, pmax + qmax + 1, 2):
        tf, starts, sf = [], [], []
        count = 0
        for p in range(max(0, d - qmax), min(pmax, d) + 1):
            q = d - p
            wts = _flusser_weights(p, q)
            n, m = np.nonzero(wts)
            tf.append(p * Q1 + q)
            t_all.append(p * K + q)
            starts.append(count)
            count += len(n)
            sf.append((p - n) * Q1 + (q - m))
            nm_all.append(n * K + m)
            w_all.append(wts[n, m])
        levels.append((np.array(tf), np.array(starts), np.concatenate(sf),
                       slice(nterm, nterm + count), slice(nt, nt + len(tf))))
        nt += len(tf)
        nterm += count
    if not levels:
        return (), np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros(0)
    return (tuple(levels), np.array(t_all), np.concatenate(nm_all), np.concatenate(w_all))


def flusser_table(pk: MomentPack, pmax: int, qmax: int) -> np.ndarray:
    """All normalized C(p, q), p ≤ pmax, q ≤ qmax, by Flusser & Suk's recursion (SPEC §2).

    ``C(p,q) = μ_pq − (1/μ00) Σ_n Σ_m C(p,n) C(q,m) C(p−n, q−m) μ_nm`` (0 < n+m < p+q) for p+q
    odd, 0 for p+q even. All targets of one total order depend only on lower orders, so each
    order is one vectorized gather-multiply-reduce over the batch and the targets; the factors
    ``C(p,n) C(q,m) μ_nm`` of every order are gathered once before the recursion.
    """
    N, K = pk.mu.shape[0], pk.mu.shape[-1]
    Cf = np.zeros((N, (pmax + 1) * (qmax + 1)))
    levels, t_all, nm_all, w_all = _flusser_plan(pmax, qmax, K)
    # total order 1: C(1,0) = μ10 = 0 and C(0,1) = μ01 = 0 (no terms)
    if levels:
        muf = pk.mu.reshape(N, K * K)
        WM = w_all * muf[:, nm_all]
        base = muf[:, t_all]
        m00 = pk.m00[:, None]
        for tf, starts, sf, terms, targets in levels:
            acc = np.add.reduceat(Cf[:, sf] * WM[:, terms], starts, axis=1)
            Cf[:, tf] = base[:, targets] - acc / m00
    return Cf.reshape(N, pmax + 1, qmax + 1)


def blur_ratio(pk: MomentPack, C: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    # C(p,q) carries the degrees of μ_pq, so μ's bound sets its rounding-noise scale.
    return safe_ratio(C[:, p, q], C[:, q, p], pk.mu_bound(p, q), pk.mu_bound(q, p))


#: Degree of each of Hu's seven invariants in the intensity: φ_k(η f) = η^degree φ_k(f)
#: (η_pq scales as η^{−(p+q)/2}; φ1 is of degree 1 in η_2, φ5 of degree 4 in η_3, ...).
HU_INTENSITY_DEGREE = np.array([-1, -2, -3, -3, -6, -4, -6])


def hu_from_central(mu_px: np.ndarray) -> np.ndarray:
    """Hu's seven invariants [2]_ from pixel-unit central moments ``μ[..., p, q]`` (p: x)."""
    m00 = mu_px[:, 0, 0]

    def eta(p: int, q: int) -> np.ndarray:
        return mu_px[:, p, q] / m00 ** (1 + (p + q) / 2)

    n20, n02, n11 = eta(2, 0), eta(0, 2), eta(1, 1)
    n30, n03, n21, n12 = eta(3, 0), eta(0, 3), eta(2, 1), eta(1, 2)
    a, b = n30 + n12, n21 + n03
    h1 = n20 + n02
    h2 = (n20 - n02) ** 2 + 4 * n11 ** 2
    h3 = (n30 - 3 * n12) ** 2 + (3 * n21 - n03) ** 2
    h4 = a ** 2 + b ** 2
    h5 = (n30 - 3 * n12) * a * (a ** 2 - 3 * b ** 2) + (3 * n21 - n03) * b * (3 * a ** 2 - b ** 2)
    h6 = (n20 - n02) * (a ** 2 - b ** 2) + 4 * n11 * a * b
    h7 = (3 * n21 - n03) * a * (a ** 2 - 3 * b ** 2) - (n30 - 3 * n12) * b * (3 * a ** 2 - b ** 2)
    return np.stack([h1, h2, h3, h4, h5, h6, h7], axis=-1)
