"""Invariant descriptors of thesis chapter 1 and their baselines (SPEC §2).

Families (each a plain function of an image or a batch ``(..., H, W)``, returning one value per
requested order, shape ``(..., len(orders))``; all moments are computed once per call, in a
single Vandermonde product up to the highest order needed):

==========================  ======================================  ==========================
function                    definition                              exactly invariant to
==========================  ======================================  ==========================
``mellin_invariant``        k = M(s,v)/M(v,s), Def. 1, eq. (1.4)    contrast; scaling about
                                                                    the image origin only
``central_invariant``       P = μ_sv/μ_vs, Def. 2, eq. (1.11)       contrast, translation,
                                                                    uniform scaling
``combined_invariant``      B = P(s,v)·P(v+n,s+n), Def. 3 (1.23)    + anisotropic scaling,
                                                                    stretching
``complex_invariant``       Z = (c_pq/c_qp)(c_{q+n,p+n}/            contrast, translation,
                            c_{p+n,q+n}), Def. 4, eq. (1.29)        rotation, uniform scaling
``hu_invariants``           Hu's seven (1962)                       translation, rotation,
                                                                    uniform scaling
``blur_invariants``         Flusser–Suk C(p,q) (1998)               centrosymmetric blur,
                                                                    translation (+ contrast
                                                                    when divided by μ00)
``blur_ratio_invariant``    C(p,q)/C(q,p) (SPEC §2 E1)              blur, contrast, translation,
                                                                    uniform scaling
``blur_combined_invariant`` [C(p,q)/C(q,p)]·[C(q+n,p+n)/            blur, contrast, translation,
                            C(p+n,q+n)] (E1)                        uniform and anisotropic
                                                                    scaling, stretching
==========================  ======================================  ==========================

.. warning::
   **k, P and B are only approximately invariant to blur** (SPEC §2, honesty note). The thesis
   derives their blur invariance from ``M(f * h) = M(f) M(h)``, which holds for the *Mellin*
   convolution, not for the ordinary 2-D convolution that models blur. For ordinary convolution
   with a normalized kernel the central moments obey ``μ^g_pq = Σ_a Σ_b C(p,a) C(q,b)
   μ^f_{p−a,q−b} μ^h_{ab}``; to first order for an isotropic kernel of variance σ²,
   ``μ^g_sv ≈ μ_sv + σ²[C(s,2) μ_{s−2,v} + C(v,2) μ_{s,v−2}]``. The error grows with the
   kernel width relative to the object and with the order. Only the Flusser–Suk family
   (C and the E1 ratios) is exactly blur invariant. **k is not translation invariant**: it is
   taken about the image origin (top-left corner), so it changes when the object moves or the
   image is padded; it suits registered images only.

Zero denominators
-----------------
A moment is treated as exactly zero when ``|value| ≤ ZERO_TOL · bound``, with ``bound`` a
rigorous upper bound of its modulus computed from the same data (Cauchy–Schwarz from the
marginals of ``|f|``: ``|μ_ab| ≤ (Σ u^{2a}|f| · Σ w^{2b}|f|)^{1/2}``; for complex moments
``|c_pq| ≤ 2^{max(d/2−1, 0)} (Σ|u|^d|f| + Σ|w|^d|f|)``, ``d = p + q``). Such moments are
rounding noise (e.g. odd moments of a symmetric object). A ratio whose **denominator** is zero in
this sense returns **NaN** ("undefined for this image", e.g. ``P(3, 0)`` of an object symmetric
about a vertical axis; ``0/0`` too); a zero **numerator** over a non-zero denominator returns an
exact 0. No warnings are emitted; callers test ``np.isnan``. The rule is invariant to contrast,
translation and scaling, so it never breaks an exact invariance.

Constant images
---------------
A constant image (every pixel the same value) is symmetric about both axes through its centre,
so its central moments of odd order (``μ_pq`` with ``p`` or ``q`` odd) vanish, and so do its
Flusser–Suk ``C(p, q)``: the ratio invariants are ``0/0`` there, which says nothing about the
image and usually means a blank frame or a bug upstream. ``central_invariant``,
``combined_invariant``, ``complex_invariant``, ``blur_ratio_invariant`` and
``blur_combined_invariant`` therefore raise :class:`~veil.VeilError` ("constant image: its
central moments of odd order vanish, so the ratio invariants are undefined") instead of
returning NaN when an image is constant and a requested value is undefined on it; for a batch
the message names the index of the first such image. Orders that stay defined on a constant
image (``P(s, v)`` with ``s`` and ``v`` both even) return their value, and every other image
keeps the NaN convention above. The test runs only on images whose result holds a NaN, so
valid input pays nothing for it. ``mellin_invariant`` is defined on a constant image (k is taken
about the origin, not the centroid) but raises on an all-zero one (every ``M(s, v)`` vanishes);
``hu_invariants`` and ``blur_invariants`` stay finite on it; ``all_invariants`` keeps NaN (its
table holds orders undefined for every image, e.g. ``P(1, 0)``).

Coordinates are those of :mod:`veil.moments` (SPEC §0: ``x = j + 0.5``, ``y = i + 0.5``, centred
and divided by ``L = max(H, W)``); the ratios do not depend on ``L`` (the factors cancel).

References
----------
.. [1] S. Metari and F. Deschênes, "New classes of radiometric and combined radiometric-geometric
   invariant descriptors", IEEE Trans. Image Processing 17(6), 2008; chapter 1 of S. Metari,
   Ph.D. thesis, Université de Sherbrooke.
.. [2] M.-K. Hu, "Visual pattern recognition by moment invariants", IRE Trans. Information
   Theory 8(2), 1962.
.. [3] J. Flusser and T. Suk, "Degraded image analysis: an invariant approach", IEEE Trans.
   PAMI 20(6), 1998.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import comb

from ._errors import VeilError
from ._validate import check_bool, check_choice, check_int, check_orders
from .moments import (
    _central_pass,
    _complex_from_central,
    _grid,
    _powers,
    _prepare,
    _table,
    _to_pixel_units,
)

__all__ = [
    "DEFAULT_BLUR_COMBINED_ORDERS",
    "DEFAULT_BLUR_ORDERS",
    "DEFAULT_BLUR_RATIO_ORDERS",
    "DEFAULT_CENTRAL_ORDERS",
    "DEFAULT_CENTRAL_ORDERS_TABLE_1_5",
    "DEFAULT_COMBINED_ORDERS",
    "DEFAULT_COMPLEX_ORDERS",
    "DEFAULT_MELLIN_ORDERS",
    "ZERO_TOL",
    "all_invariants",
    "blur_combined_invariant",
    "blur_invariants",
    "blur_ratio_invariant",
    "central_invariant",
    "combined_invariant",
    "complex_invariant",
    "hu_invariants",
    "mellin_invariant",
]

Orders = Sequence[tuple[int, int]]

#: k(s, v) orders of the thesis's Table 1.1 (SPEC §3).
DEFAULT_MELLIN_ORDERS: tuple[tuple[int, int], ...] = (
    (13, 3), (4, 9), (5, 1), (12, 3), (6, 7), (9, 5), (4, 6), (3, 4), (2, 12))
#: P(s, v) orders of the thesis's Table 1.4 (SPEC §3).
DEFAULT_CENTRAL_ORDERS: tuple[tuple[int, int], ...] = (
    (6, 3), (4, 3), (11, 1), (3, 2), (4, 5), (13, 3), (2, 9), (12, 13))
#: P(s, v) orders of the thesis's Table 1.5 (the second set of SPEC §3).
DEFAULT_CENTRAL_ORDERS_TABLE_1_5: tuple[tuple[int, int], ...] = (
    (2, 6), (9, 2), (3, 12), (9, 5), (4, 9), (13, 3), (2, 9), (12, 13))
#: B(s, v) orders (n = 1). The thesis's B table did not survive the OCR; these are low, distinct
#: orders (total ≤ 9 with n = 1) because B multiplies two ratios and its noise grows with order.
DEFAULT_COMBINED_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 2), (4, 3), (6, 3), (2, 5), (5, 4), (4, 1), (3, 6))
#: Z(p, q) orders (n = 1). p ≠ q (Z(p, p) = 1 carries nothing); angular frequencies
#: p − q = 1..4 at low radial order, where complex moments are robust to noise.
DEFAULT_COMPLEX_ORDERS: tuple[tuple[int, int], ...] = (
    (2, 1), (3, 2), (2, 0), (3, 1), (3, 0), (4, 1), (4, 0), (5, 1))
#: Flusser–Suk C(p, q) orders: all of total order 3 and 5 (p + q odd; lower odd orders vanish
#: in central coordinates), the usual choice in the blur-invariant literature.
DEFAULT_BLUR_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (1, 2), (0, 3), (5, 0), (4, 1), (3, 2), (2, 3), (1, 4), (0, 5))
#: E1 ratio orders: p > q (the swapped order is the reciprocal), total order 3, 5, 7.
DEFAULT_BLUR_RATIO_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (5, 0), (4, 1), (3, 2), (7, 0), (6, 1), (5, 2), (4, 3))
#: E1 combined orders (n = 1): total order 3 and 5 (the partner ratio has total order 5 and 7).
DEFAULT_BLUR_COMBINED_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (5, 0), (4, 1), (3, 2))

#: Relative threshold below which a moment counts as zero (see the module notes).
ZERO_TOL = 1e-10


# --------------------------------------------------------------------------------------------
# one pass of moments, shared by every family
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Pack:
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

    @functools.cached_property
    def _mu_bounds(self) -> np.ndarray:
        # all Cauchy–Schwarz bounds at once: the families index them a dozen times per call
        return np.sqrt(self.ex[:, 0::2, None] * self.ey[:, None, 0::2])

    def mu_bound(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return self._mu_bounds[:, p, q]

    def c_bound(self, d: np.ndarray) -> np.ndarray:
        return 2.0 ** np.maximum(d / 2 - 1, 0) * (self.ex[:, d] + self.ey[:, d])


def _pack(F: np.ndarray, order: int, total: int | None = None, bound: int | None = None
          ) -> _Pack:
    """One central pass up to ``order`` (only ``p + q ≤ total`` when given) and the bounds.

    ``bound`` is the highest power in ``ex``/``ey`` that the caller indexes (default
    ``2·order``, what ``mu_bound`` needs at ``p, q ≤ order``); up to ``order`` the powers of
    the pass are reused.
    """
    c = _central_pass(F, order, total)
    bound = 2 * order if bound is None else bound
    if bound <= order:
        PX, PY = np.abs(c.X[:, :bound + 1]), np.abs(c.Y[:, :bound + 1])
    else:
        PX, PY = _powers(np.abs(c.u), bound), _powers(np.abs(c.w), bound)
    # einsum, not `@`: no BLAS call (a small multi-threaded GEMV costs more than it computes)
    ex = np.einsum("naw,nw->na", PX, c.acols)
    ey = np.einsum("nah,nh->na", PY, c.arows)
    return _Pack(c.mu, c.L, c.m00, ex, ey, 0.5 / c.L - c.u[:, 0], 0.5 / c.L - c.w[:, 0],
                 c.acols, c.arows)


def _ratio(num: np.ndarray, den: np.ndarray, num_bound: np.ndarray,
           den_bound: np.ndarray) -> np.ndarray:
    """``num / den`` with the zero convention of the module notes (no warnings)."""
    zero_den = ~(np.abs(den) > ZERO_TOL * den_bound)
    num = np.where(np.abs(num) > ZERO_TOL * num_bound, num, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / np.where(zero_den, 1, den)
    return np.where(zero_den, np.nan, out)


def _orders(orders: Any, name: str = "orders", *, odd: bool = False) -> np.ndarray:
    pairs = check_orders(orders, name)
    arr = np.array(pairs, dtype=int).reshape(-1, 2)
    if odd:
        even = arr[(arr.sum(axis=1) % 2) == 0]
        if even.size:
            raise VeilError(f"{name} must have p + q odd for the blur-invariant family "
                            f"(Flusser–Suk C(p, q) vanishes for p + q even), got "
                            f"{tuple(map(int, even[0]))}")
    return arr


def _reject_constant(F: np.ndarray, values: np.ndarray, lead: tuple[int, ...],
                     orders: np.ndarray, channel_axis: int | None = None) -> None:
    """Raise if an image whose result holds NaN is constant (module notes: constant images).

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


def _n(n: Any) -> int:
    return check_int(n, "n", minimum=1, maximum=64)


def _out(values: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    return values.reshape((*lead, values.shape[-1]))


# --------------------------------------------------------------------------------------------
# family kernels on a pack (so all_invariants can share one pass)
# --------------------------------------------------------------------------------------------

def _central_ratio(pk: _Pack, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    return _ratio(pk.mu[:, s, v], pk.mu[:, v, s], pk.mu_bound(s, v), pk.mu_bound(v, s))


def _combined(pk: _Pack, o: np.ndarray, n: int) -> np.ndarray:
    s, v = o[:, 0], o[:, 1]
    return _central_ratio(pk, s, v) * _central_ratio(pk, v + n, s + n)


def _complex(pk: _Pack, o: np.ndarray, n: int, kmax: int) -> np.ndarray:
    c = _complex_from_central(pk.mu, kmax)
    p, q = o[:, 0], o[:, 1]
    r1 = _ratio(c[:, p, q], c[:, q, p], pk.c_bound(p + q), pk.c_bound(p + q))
    d2 = p + q + 2 * n
    r2 = _ratio(c[:, q + n, p + n], c[:, p + n, q + n], pk.c_bound(d2), pk.c_bound(d2))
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


def _flusser(pk: _Pack, pmax: int, qmax: int) -> np.ndarray:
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


def _blur_ratio(pk: _Pack, C: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    # C(p,q) carries the degrees of μ_pq, so μ's bound sets its rounding-noise scale.
    return _ratio(C[:, p, q], C[:, q, p], pk.mu_bound(p, q), pk.mu_bound(q, p))


def _hu(mu_px: np.ndarray) -> np.ndarray:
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


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------

def mellin_invariant(image: Any, orders: Any = DEFAULT_MELLIN_ORDERS, *,
                     channel_axis: int | None = None) -> np.ndarray:
    """Mellin radiometric invariant ``k(s, v) = M(s, v) / M(v, s)`` (thesis Def. 1, eq. 1.4).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch; integer images are scaled to [0, 1].
    orders : sequence of (s, v)
        Real orders of the Mellin transform (SPEC §1); default :data:`DEFAULT_MELLIN_ORDERS`.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``; NaN where ``M(v, s)`` vanishes (module notes).

    Raises
    ------
    VeilError
        Bad image or orders, or an all-zero image (every ``M(s, v)`` is 0; for a batch the
        message names its index).

    Warnings
    --------
    Exactly invariant to contrast only (and, in the continuous domain, to uniform scaling
    *about the image origin*). **Not translation invariant** — M is taken about the top-left
    corner, so moving the object or padding the image changes k; use it on registered images.
    Its invariance to blur is **approximate** (the thesis's proof uses the Mellin convolution,
    not the ordinary one; SPEC §2 honesty note). Discretisation: pixel centres ``x = j + 0.5``.

    References
    ----------
    .. [1] Metari & Deschênes, IEEE TIP 17(6), 2008, Definition 1.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import mellin_invariant
    >>> img = np.random.default_rng(0).random((32, 32))
    >>> k = mellin_invariant(img, [(3, 2), (2, 3)])
    >>> bool(np.isclose(k[0] * k[1], 1.0))              # k(v, s) = 1 / k(s, v)
    True
    >>> bool(np.allclose(mellin_invariant(3 * img, [(3, 2)]), k[0]))   # contrast
    True
    """
    pairs = np.array(check_orders(orders, "orders", integer=False), dtype=float).reshape(-1, 2)
    F, lead = _prepare(image, channel_axis)
    x, y, L = _grid(F)
    xs, ys = x / L, y / L
    s, v = pairs[:, 0], pairs[:, 1]
    # One product for every exponent needed: x^(a−1) for a in {s, v}, and x^(2(a−1)) for the
    # Cauchy–Schwarz bounds of the zero convention.
    ex_all = np.unique(np.concatenate([s, v]))
    X = xs[None, :] ** (ex_all[:, None] - 1.0)
    Y = ys[None, :] ** (ex_all[:, None] - 1.0)
    T = _table(F, X, Y)  # T[n, a, b] = M(ex[a], ex[b]) / L^...
    si = np.searchsorted(ex_all, s)
    vi = np.searchsorted(ex_all, v)
    A = np.abs(F) if F.min() < 0 else F
    acols = A.sum(axis=-2)
    empty = acols.sum(axis=-1) == 0
    if empty.any():
        # every M(s, v) of an all-zero image is 0: each k is 0/0
        idx = int(np.flatnonzero(empty)[0])
        where = "image" if not lead else (
            f"image at batch index {tuple(int(i) for i in np.unravel_index(idx, lead))}")
        raise VeilError(f"{where} has no mass (every value is 0): every Mellin transform "
                        "M(s, v) vanishes, so k(s, v) = M(s, v)/M(v, s) is undefined; give "
                        "an image with non-zero values")
    bx = acols @ (X ** 2).T  # Σ x^{2(a−1)} |f|
    by = (A.sum(axis=-1)) @ (Y ** 2).T
    num, den = T[:, si, vi], T[:, vi, si]
    nb = np.sqrt(bx[:, si] * by[:, vi])
    db = np.sqrt(bx[:, vi] * by[:, si])
    return _out(_ratio(num, den, nb, db), lead)


def central_invariant(image: Any, orders: Any = DEFAULT_CENTRAL_ORDERS, *,
                      channel_axis: int | None = None) -> np.ndarray:
    """Central-moment radiometric invariant ``P(s, v) = μ_sv / μ_vs`` (thesis Def. 2, eq. 1.11).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (s, v)
        Natural orders; default :data:`DEFAULT_CENTRAL_ORDERS` (thesis Table 1.4).
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``; NaN where ``μ_vs`` vanishes (module notes).

    Raises
    ------
    VeilError
        Bad image or orders (negative or non-integer), an image with no mass, or a constant
        image where a requested ratio is 0/0 (module notes: constant images).

    Warnings
    --------
    Exactly invariant to contrast, translation and uniform scaling; only **approximately**
    invariant to blur: ``μ^g_sv ≈ μ_sv + σ²[C(s,2) μ_{s−2,v} + C(v,2) μ_{s,v−2}]`` for an
    isotropic kernel of variance σ² (SPEC §2), so the error grows with σ/size and with order.

    References
    ----------
    .. [1] Metari & Deschênes, IEEE TIP 17(6), 2008, Definition 2.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import central_invariant
    >>> img = np.zeros((40, 40)); img[5:15, 8:14] = np.random.default_rng(0).random((10, 6))
    >>> p = central_invariant(img, [(3, 2)])
    >>> moved = np.roll(img, (17, 9), axis=(0, 1))                   # stays inside the zeros
    >>> bool(np.allclose(central_invariant(2.5 * moved, [(3, 2)]), p))
    True
    """
    o = _orders(orders)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    pk = _pack(F, int(o.max()))
    val = _central_ratio(pk, o[:, 0], o[:, 1])
    _reject_constant(F, val, lead, o, channel_axis)
    return _out(val, lead)


def combined_invariant(image: Any, orders: Any = DEFAULT_COMBINED_ORDERS, *, n: int = 1,
                       channel_axis: int | None = None) -> np.ndarray:
    """Combined invariant ``B(s, v) = P(s, v) · P(v+n, s+n)`` (thesis Def. 3, eq. 1.23).

    ``B = (μ_sv / μ_vs)(μ_{v+n,s+n} / μ_{s+n,v+n})``: under ``(x, y) → (r x, t y)`` each
    ``μ_pq`` gains ``r^{p+1} t^{q+1}`` and the factors cancel (thesis eqs. 1.24–1.25).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (s, v)
        Natural orders; default :data:`DEFAULT_COMBINED_ORDERS`.
    n : int, optional
        Order shift ``n ≥ 1`` (thesis: a non-zero natural number).
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``; NaN where a denominator vanishes.

    Raises
    ------
    VeilError
        Bad image, orders or ``n``, an image with no mass, or a constant image where a
        requested ratio is 0/0 (module notes: constant images).

    Warnings
    --------
    Exactly invariant to contrast, translation, uniform and anisotropic scaling and stretching
    of the continuous image (and of a point-sampled one, e.g. zero-insertion upsampling by odd
    factors); pixel replication (``np.kron``) adds a box blur, so it is exact only up to that
    blur. Blur invariance is **approximate**, as for P.

    References
    ----------
    .. [1] Metari & Deschênes, IEEE TIP 17(6), 2008, Definition 3.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import combined_invariant
    >>> img = np.random.default_rng(1).random((12, 10))
    >>> big = np.zeros((36, 50)); big[1::3, 2::5] = img   # (x, y) → (5x, 3y), point-sampled
    >>> bool(np.allclose(combined_invariant(big, [(3, 2)]), combined_invariant(img, [(3, 2)])))
    True
    """
    o = _orders(orders)
    n = _n(n)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    pk = _pack(F, int(o.max()) + n)
    val = _combined(pk, o, n)
    _reject_constant(F, val, lead, o, channel_axis)
    return _out(val, lead)


def complex_invariant(image: Any, orders: Any = DEFAULT_COMPLEX_ORDERS, *, n: int = 1,
                      phase: bool = False, channel_axis: int | None = None) -> np.ndarray:
    """Complex-moment invariant ``Z(p, q) = (c_pq/c_qp)(c_{q+n,p+n}/c_{p+n,q+n})`` (Def. 4, 1.29).

    Rotation by α multiplies ``c_pq`` by ``e^{−i(p−q)α}`` (thesis eq. 1.30), scaling and contrast
    by real factors; all cancel (eqs. 1.31–1.33). For a real image ``c_qp = conj(c_pq)`` so
    ``|Z| = 1`` and ``Z = exp(2i(arg c_pq − arg c_{p+n,q+n}))``: the information is the phase.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (p, q)
        Natural orders; default :data:`DEFAULT_COMPLEX_ORDERS`.
    n : int, optional
        Order shift ``n ≥ 1``.
    phase : bool, optional
        Return ``angle(Z)`` in radians, in ``(−π, π]`` (a real feature; compare circularly).
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        complex128 ``(..., len(orders))`` (or float64 phases); NaN where ``c_pq`` or
        ``c_{p+n,q+n}`` vanishes (e.g. orders with p − q ≠ 0 on a rotationally symmetric image).

    Raises
    ------
    VeilError
        Bad image, orders, ``n`` or ``phase`` (not a bool), an image with no mass, or a
        constant image where a requested ratio is 0/0 (module notes: constant images).

    Warnings
    --------
    Exactly invariant to contrast, translation, rotation and uniform scaling; blur changes it
    (approximately invariant, like P). Complex moments come from central moments by a binomial
    expansion whose rounding grows like ``2^((p+q)/2)`` (see
    :func:`veil.moments.complex_moments`).

    References
    ----------
    .. [1] Metari & Deschênes, IEEE TIP 17(6), 2008, Definition 4.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import complex_invariant
    >>> img = np.random.default_rng(2).random((20, 20))
    >>> z = complex_invariant(img, [(2, 1)])
    >>> bool(np.isclose(abs(z[0]), 1.0))
    True
    >>> bool(np.allclose(complex_invariant(np.rot90(img), [(2, 1)]), z))   # rotation
    True
    """
    o = _orders(orders)
    n = _n(n)
    phase = check_bool(phase, "phase")
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    kmax = int(o.max()) + n
    pk = _pack(F, 2 * kmax, total=2 * kmax, bound=2 * kmax)  # c_pq needs p + q ≤ 2·kmax only
    z = _complex(pk, o, n, kmax)
    _reject_constant(F, z, lead, o, channel_axis)
    return _out(np.angle(z) if phase else z, lead)


def hu_invariants(image: Any, *, channel_axis: int | None = None) -> np.ndarray:
    """Hu's seven moment invariants (Hu 1962, eqs. for φ1–φ7) in pixel units.

    From the normalized central moments ``η_pq = μ_pq / μ00^{1 + (p+q)/2}`` with ``p`` the power
    of x (the column), the convention of OpenCV's ``cv2.HuMoments``. scikit-image's
    ``moments_hu`` indexes ``[row, column]``, i.e. it works on the transposed image: its φ7 (the
    only one that changes sign under reflection) has the opposite sign.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., 7)``.

    Raises
    ------
    VeilError
        Bad image or an image with no mass.

    Warnings
    --------
    Invariant to translation, rotation and uniform scaling (in the continuous domain; exactly
    for 90° rotations of a pixel grid), **not** to contrast (``φ_k`` scales with a power of the
    contrast factor) nor to blur.

    References
    ----------
    .. [1] M.-K. Hu, IRE Trans. Information Theory 8(2), 1962.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import hu_invariants
    >>> img = np.random.default_rng(3).random((16, 24))
    >>> bool(np.allclose(hu_invariants(np.rot90(img)), hu_invariants(img)))
    True
    """
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    pk = _pack(F, 3)
    return _out(_hu(_to_pixel_units(pk.mu, pk.L)), lead)


_NORMALIZE = {"contrast", "scale", "none"}


def blur_invariants(image: Any, orders: Any = DEFAULT_BLUR_ORDERS, *,
                    normalize: bool | str = True, channel_axis: int | None = None) -> np.ndarray:
    """Flusser–Suk blur invariants ``C(p, q)`` for centrosymmetric kernels (PAMI 1998).

    For ``p + q`` odd, ``C(p,q) = μ_pq − (1/μ00) Σ_{n=0..p} Σ_{m=0..q, 0<n+m<p+q} C(p,n) C(q,m)
    C(p−n, q−m) μ_nm`` (binomials, then the invariant, recursively); ``C(p, q) = 0`` for
    ``p + q`` even (returned as exact zeros). SPEC §2. Values below ``ZERO_TOL`` times their
    Cauchy–Schwarz bound (rounding noise, e.g. odd orders of a symmetric object) are returned as
    exact zeros too.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (p, q)
        Natural orders; default :data:`DEFAULT_BLUR_ORDERS` (total orders 3 and 5).
    normalize : bool or {"contrast", "scale", "none"}, optional
        ``True`` or ``"contrast"`` (default): ``C(p, q) / μ00`` — invariant to blur with any
        normalized centrosymmetric kernel, translation **and contrast** (``C`` is linear in the
        image). ``"scale"``: ``C(p, q) / μ00^{(p+q+2)/2}``, Flusser & Suk's normalization for
        blur + uniform scaling of the continuous image at fixed contrast (it scales as
        ``η^{−(p+q)/2}`` under contrast ``η``). ``False`` / ``"none"``: raw ``C`` (scales like
        ``μ_pq``). All in pixel units.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``. Pixel-unit values grow like ``size^(p+q)`` and may
        overflow to inf at extreme orders; the E1 ratios avoid this.

    Raises
    ------
    VeilError
        Bad image, orders or ``normalize``, or an image with no mass.

    Warnings
    --------
    Exact only for kernels symmetric about their centre and with the *whole* blurred object
    inside the frame (full convolution, zero background); border cropping breaks it. Not
    invariant to rotation (use magnitudes of complex-moment versions for that).

    References
    ----------
    .. [1] J. Flusser and T. Suk, IEEE Trans. PAMI 20(6), 1998.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import fftconvolve
    >>> from veil.invariants import blur_invariants
    >>> img = np.random.default_rng(4).random((16, 16))
    >>> h = np.outer([1, 4, 6, 4, 1], [1, 2, 1]) / 64.0        # centrosymmetric, sums to 1
    >>> blurred = fftconvolve(img, h, mode="full")
    >>> bool(np.allclose(blur_invariants(blurred), blur_invariants(img)))
    True
    """
    o = _orders(orders)
    if isinstance(normalize, bool):
        mode = "contrast" if normalize else "none"
    else:
        mode = check_choice(normalize, "normalize", sorted(_NORMALIZE))
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    pmax, qmax = int(o[:, 0].max()), int(o[:, 1].max())
    pk = _pack(F, max(pmax, qmax))
    Cn = _flusser(pk, pmax, qmax)
    p, q = o[:, 0], o[:, 1]
    # values at rounding-noise level become exact zeros (module notes: zero convention)
    Cn = np.where(np.abs(Cn[:, p, q]) > ZERO_TOL * pk.mu_bound(p, q), Cn[:, p, q], 0.0)
    d = p + q
    with np.errstate(over="ignore", invalid="ignore"):
        val = Cn * np.power(pk.L, d // 2) * np.power(pk.L, d - d // 2)
    m00 = pk.m00[:, None]
    with np.errstate(over="ignore", invalid="ignore"):
        if mode == "contrast":
            val = val / m00
        elif mode == "scale":
            val = val / np.abs(m00) ** ((p + q + 2) / 2.0)
    return _out(val, lead)


def blur_ratio_invariant(image: Any, orders: Any = DEFAULT_BLUR_RATIO_ORDERS, *,
                         channel_axis: int | None = None) -> np.ndarray:
    """E1 blur-ratio invariant ``C(p, q) / C(q, p)`` for ``p + q`` odd (SPEC §2, E1).

    Each term of ``C(p, q)`` has x-degree p and y-degree q, so ``C(p, q) → η r^{p+1} t^{q+1}
    C(p, q)`` under contrast η and anisotropic scaling (r, t); the ratio keeps Flusser's exact
    blur invariance and gains P's exact contrast, translation and uniform-scaling invariance.
    Under anisotropic scaling it picks up ``(r/t)^{p−q}``; :func:`blur_combined_invariant`
    cancels that factor.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (p, q)
        Natural orders with ``p + q`` odd; default :data:`DEFAULT_BLUR_RATIO_ORDERS`.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``; NaN where ``C(q, p)`` vanishes (module notes).

    Raises
    ------
    VeilError
        Bad image, orders with ``p + q`` even, an image with no mass, or a constant image
        (every C of odd order vanishes on it: module notes, constant images).

    Warnings
    --------
    Not invariant to rotation or anisotropic scaling. Exact blur invariance needs the whole
    blurred object in frame.
    Beyond the thesis (E1): its merit against k, P, B is measured, not claimed.

    References
    ----------
    .. [1] Flusser & Suk, IEEE PAMI 20(6), 1998 (C); Metari & Deschênes, IEEE TIP 17(6),
       2008 (the ratio construction, Defs. 2–3).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import blur_ratio_invariant
    >>> img = np.random.default_rng(5).random((10, 10))
    >>> r = blur_ratio_invariant(img, [(2, 1)])
    >>> bigger = np.kron(img, np.ones((3, 3)))     # pixel replication: scaling ⊛ box blur
    >>> bool(np.allclose(blur_ratio_invariant(4 * bigger, [(2, 1)]), r))
    True
    """
    o = _orders(orders, odd=True)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    m = int(o.max())
    pk = _pack(F, m)
    C = _flusser(pk, m, m)
    val = _blur_ratio(pk, C, o[:, 0], o[:, 1])
    _reject_constant(F, val, lead, o, channel_axis)
    return _out(val, lead)


def blur_combined_invariant(image: Any, orders: Any = DEFAULT_BLUR_COMBINED_ORDERS, *,
                            n: int = 1, channel_axis: int | None = None) -> np.ndarray:
    """E1 combined blur invariant ``[C(p,q)/C(q,p)] · [C(q+n,p+n)/C(p+n,q+n)]`` (SPEC §2, E1).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    orders : sequence of (p, q)
        Natural orders with ``p + q`` odd; default :data:`DEFAULT_BLUR_COMBINED_ORDERS`.
    n : int, optional
        Order shift ``n ≥ 1``.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    ndarray
        float64 ``(..., len(orders))``; NaN where a denominator vanishes.

    Raises
    ------
    VeilError
        Bad image, orders with ``p + q`` even, bad ``n``, an image with no mass, or a
        constant image (module notes: constant images).

    Warnings
    --------
    Invariant to everything :func:`blur_ratio_invariant` is, and also to anisotropic scaling
    and stretching (the ``(r/t)^{p−q}`` factors of the two ratios cancel). Pixel replication
    (``np.kron``) is scaling followed by a box blur, so it is exact here. It multiplies two
    noisy ratios, so it is noisier.

    References
    ----------
    .. [1] Flusser & Suk, IEEE PAMI 20(6), 1998; Metari & Deschênes, IEEE TIP 17(6), 2008,
       Def. 3 (the combination).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import blur_combined_invariant
    >>> img = np.random.default_rng(6).random((10, 10))
    >>> b = blur_combined_invariant(img, [(2, 1)])
    >>> bool(np.allclose(blur_combined_invariant(np.kron(img, np.ones((3, 2))), [(2, 1)]), b))
    True
    """
    o = _orders(orders, odd=True)
    n = _n(n)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    m = int(o.max()) + n
    pk = _pack(F, m)
    C = _flusser(pk, m, m)
    p, q = o[:, 0], o[:, 1]
    val = _blur_ratio(pk, C, p, q) * _blur_ratio(pk, C, q + n, p + n)
    _reject_constant(F, val, lead, o, channel_axis)
    return _out(val, lead)


def all_invariants(image: Any, max_order: int = 16, *, n: int = 1,
                   channel_axis: int | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every family at every order ``s, v ≤ max_order``, from one moment pass.

    One central pass up to ``2·(max_order + n)`` serves the whole table (the raw moments of k
    are shifted from the central ones); this is what ``benchmarks/bench_moments.py`` times.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    max_order : int, optional
        Highest order s, v (``1 ≤ max_order ≤ 60``).
    n : int, optional
        Order shift for B, Z and the E1 combined invariant.
    channel_axis : int, optional
        Colour-channel axis, placed just before the feature axis.

    Returns
    -------
    dict
        family name → ``(orders (F, 2) int array, values (..., F))`` for ``"mellin"``
        (s, v in 1..max_order), ``"central"``, ``"combined"``, ``"complex"`` (complex values),
        ``"hu"`` (orders empty), ``"blur"`` (C/μ00, p + q odd), ``"blur_ratio"``,
        ``"blur_combined"``. Conventions as in the single-family functions.

    Raises
    ------
    VeilError
        Bad image, ``max_order`` or ``n``, or an image with no mass.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.invariants import all_invariants, central_invariant
    >>> img = np.random.default_rng(7).random((24, 24))
    >>> table = all_invariants(img, max_order=4)
    >>> orders, values = table["central"]
    >>> bool(np.allclose(values, central_invariant(img, orders), equal_nan=True))
    True
    """
    N_ = check_int(max_order, "max_order", minimum=1, maximum=60)
    n = _n(n)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    every, odd, mel, binom, expo = _table_constants(N_)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    kmax = N_ + n
    # Z needs complex moments up to total order 2·kmax (35 powers of y per pixel at
    # max_order 16), but only μ_ab with a + b ≤ 2·kmax; the other families need p, q ≤ kmax,
    # inside that triangle; no bound of order above 2·kmax is ever indexed.
    pk = _pack(F, 2 * kmax, total=2 * kmax, bound=2 * kmax)

    # k: M(s, v) = m_{s−1, v−1} for integer orders ≥ 1. The raw moments come from the central
    # ones by the binomial shift to the origin, m = Sx μ Syᵀ with Sx[p, a] = C(p, a) x_c^{p−a}:
    # the stable direction (all shifted coordinates x = x_c + X ≥ 0 stay ≤ 1 after dividing by
    # L; the unstable one, central from raw, is scikit-image's center=None), and it saves a
    # second pass over the pixels.
    Sx = binom * pk.xc[:, None, None] ** expo
    Sy = binom * pk.yc[:, None, None] ** expo
    G = Sx @ pk.mu[:, :N_, :N_] @ np.swapaxes(Sy, -1, -2)
    x, y, L = _grid(F)
    X2, Y2 = _powers((x / L) ** 2, N_ - 1), _powers((y / L) ** 2, N_ - 1)
    bx = np.einsum("nw,aw->na", pk.acols, X2)
    by = np.einsum("nh,ah->na", pk.arows, Y2)
    s1, v1 = mel[:, 0] - 1, mel[:, 1] - 1
    k = _ratio(G[:, s1, v1], G[:, v1, s1], np.sqrt(bx[:, s1] * by[:, v1]),
               np.sqrt(bx[:, v1] * by[:, s1]))
    out["mellin"] = (mel, k)
    out["central"] = (every, _central_ratio(pk, every[:, 0], every[:, 1]))
    out["combined"] = (every, _combined(pk, every, n))
    out["complex"] = (every, _complex(pk, every, n, kmax))
    out["hu"] = (np.zeros((0, 2), dtype=int), _hu(_to_pixel_units(pk.mu[:, :4, :4], pk.L)))
    C = _flusser(pk, kmax, kmax)
    Cpx = _to_pixel_units(C[:, :N_ + 1, :N_ + 1], pk.L) / pk.m00[:, None, None]
    p, q = odd[:, 0], odd[:, 1]
    keep = np.abs(C[:, p, q]) > ZERO_TOL * pk.mu_bound(p, q)
    out["blur"] = (odd, np.where(keep, Cpx[:, p, q], 0.0))
    out["blur_ratio"] = (odd, _blur_ratio(pk, C, p, q))
    out["blur_combined"] = (odd, _blur_ratio(pk, C, p, q) * _blur_ratio(pk, C, q + n, p + n))
    # the order arrays are cached: hand out copies
    return {name: (o.copy(), _out(v, lead)) for name, (o, v) in out.items()}


@functools.lru_cache(maxsize=16)
def _table_constants(N_: int) -> tuple[np.ndarray, ...]:
    """Orders of :func:`all_invariants` and the binomial shift of k, for ``max_order = N_``."""
    rng = np.arange(N_ + 1)
    S, V = np.meshgrid(rng, rng, indexing="ij")
    every = np.stack([S.ravel(), V.ravel()], axis=1)
    odd = every[every.sum(axis=1) % 2 == 1]
    mel = every[(every[:, 0] >= 1) & (every[:, 1] >= 1)]
    a = np.arange(N_)
    binom = comb(a[:, None], a[None, :])
    expo = np.clip(a[:, None] - a[None, :], 0, None)
    return every, odd, mel, binom, expo
