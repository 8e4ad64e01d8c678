"""The moment engine shared by :mod:`veil.moments` and :mod:`veil.invariants` (SPEC §1).

Every moment is a sum ``Σ_i Σ_j a(x_j) b(y_i) f(i, j)`` that factors into a function of the
column and a function of the row, so a whole table of them is two matrix products
``Y · F · Xᵀ`` with Vandermonde matrices ``X[a, j] = u_j**a`` and ``Y[b, i] = w_i**b``.
Coordinates are pixel centres (``x = j + 0.5``, ``y = i + 0.5``), centred where the moments are
central, and divided by ``L = max(H, W)`` before powers are taken (SPEC §0);
:func:`to_pixel_units` rescales a table back.

Intensity scale. Every ratio invariant is unchanged when the image is multiplied by a
constant, but the sums behind it are not: at ``f·1e300`` they overflow, at ``f·1e-300`` their
terms become subnormal and lose digits. An image whose total intensity is far from 1 is
therefore divided by a power of two near its largest magnitude before the pass (an exact
operation in binary floating point, so the moments are scaled exactly, digit for digit); the
pass reports the exponent, and quantities that do depend on the intensity are multiplied back
(:func:`to_pixel_units`, :func:`rescale_intensity`). Images of ordinary intensity are not
touched at all.

This module imports only NumPy, SciPy, threadpoolctl and :mod:`veil._validate`, so both public
modules can build on it without reaching into each other's private names. Timings and the
reasoning behind the BLAS thread limit are in ``docs/performance.md``.
"""

from __future__ import annotations

import contextlib
import functools
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import comb

from ._errors import VeilError
from ._validate import as_float_image, channels_last, check_finite

__all__ = [
    "MASS_TOL",
    "CentralPass",
    "central_pass",
    "complex_from_central",
    "intensity_exponents",
    "is_extreme_mass",
    "moment_table",
    "pixel_centres",
    "prepare_stack",
    "rescale_intensity",
    "scale_to_unit_intensity",
    "to_pixel_units",
    "vandermonde",
]

# Mass below this fraction of Σ|f| counts as "no mass": the centroid is undefined.
MASS_TOL = 1e-12
# Total intensities Σ|f| inside [2^-64, 2^64] are used as given; outside, the image is scaled
# first (see the module notes). The margin leaves room for products of moments (μ00^(5/2) in
# Hu's invariants, μ·μ in Flusser's recursion) and for the smallest coordinate powers.
_SAFE_MASS = (2.0 ** -64, 2.0 ** 64)
# A pixel's magnitude above this may overflow the sums of an image (2^32 pixels of it do not).
_SAFE_PIXEL = 2.0 ** 32


def prepare_stack(image: Any, channel_axis: int | None, name: str = "image", *,
                  defer_finite: bool = False) -> tuple[np.ndarray, tuple[int, ...]]:
    """Validate and return ``(F, lead)``: F is float64 ``(N, H, W)``, ``lead`` the leading shape.

    With ``channel_axis`` the channel axis is moved just before the two image axes, so it
    ends up just before the two moment axes of the result (contract of SPEC §6).

    ``defer_finite=True`` (callers that go through :func:`central_pass` only) skips the
    separate NaN/Inf scan of a floating-point input: the central pass sums every row anyway,
    and a row sum is finite only if every value in it is, so it re-checks there (one pass over
    the image less). Every other check is that of ``as_float_image``.
    """
    if (defer_finite and type(image) is np.ndarray and image.dtype.kind == "f"
            and image.ndim >= 2 and image.size > 0):
        arr = image.astype(np.float64, copy=False)
    else:
        arr = as_float_image(image, name, min_ndim=2)
    if channel_axis is not None:
        if arr.ndim < 3:
            raise VeilError(f"channel_axis={channel_axis} needs {name} with at least 3 "
                            f"dimensions, got shape {arr.shape}")
        arr = np.moveaxis(channels_last(arr, channel_axis, name), -1, -3)
    lead = arr.shape[:-2]
    H, W = arr.shape[-2:]
    return np.ascontiguousarray(arr.reshape((-1, H, W))), lead


def intensity_exponents(F: np.ndarray) -> np.ndarray:
    """Even exponents ``e[n]`` with ``max|F[n]| · 2^-e[n]`` in ``[1/4, 1)`` (0 for a zero image).

    Even, so that half-integer powers of the scale (``μ00^{(p+q)/2}``) stay powers of two.
    """
    amax = np.maximum(F.max(axis=(-2, -1)), -F.min(axis=(-2, -1)))
    _, e = np.frexp(amax)
    e = e.astype(np.int64)
    return e + (e % 2)


def is_extreme_mass(mass: np.ndarray) -> bool:
    """Whether any total intensity ``Σ|f|`` (one per image) is too far from 1 to be summed
    as given (non-finite, above 2^64 or below 2^-64 but not zero): scale the image first."""
    mass = np.asarray(mass)
    return bool(np.any(~np.isfinite(mass) | (mass > _SAFE_MASS[1])
                       | ((mass < _SAFE_MASS[0]) & (mass > 0))))


def scale_to_unit_intensity(F: np.ndarray, *, force: bool = False
                            ) -> tuple[np.ndarray, np.ndarray]:
    """``(F', e)`` with ``F = F' · 2^e`` per image; ``F`` itself (and ``e = 0``) when its
    intensity is ordinary, i.e. no pixel magnitude far from 1 (``force`` scales anyway)."""
    zero = np.zeros(F.shape[0], dtype=np.int64)
    if F.size == 0:
        return F, zero
    if not force:
        amax = np.maximum(F.max(axis=(-2, -1)), -F.min(axis=(-2, -1)))
        if np.all((amax <= _SAFE_PIXEL) & ((amax >= _SAFE_MASS[0]) | (amax == 0))):
            return F, zero
    e = intensity_exponents(F)
    return np.ldexp(F, -e[:, None, None]), e


def rescale_intensity(m: np.ndarray, exponent: np.ndarray, power: Any = 1) -> np.ndarray:
    """``m · 2^(power · e)`` with ``e = exponent`` per image (leading axis), exactly.

    ``power`` (a scalar or an array broadcasting against ``m``'s trailing axes) is the degree
    of ``m`` in the intensity; products ``power · e`` must be integers. Overflow gives ±inf
    and underflow 0 only where the true value is out of the float64 range.
    """
    if not np.any(exponent):
        return m
    e = np.asarray(exponent).reshape((-1,) + (1,) * (m.ndim - 1))
    shift = (np.asarray(power) * e).astype(np.int64)
    with np.errstate(over="ignore", under="ignore"):
        if np.iscomplexobj(m):
            return np.ldexp(m.real, shift) + 1j * np.ldexp(m.imag, shift)
        return np.ldexp(m, shift)


def vandermonde(base: np.ndarray, order: int) -> np.ndarray:
    """Vandermonde matrix ``V[..., a, k] = base[..., k] ** a`` for ``a = 0..order``.

    Built by repeated multiplication (one rounding per power, relative error ≤ a·eps), one
    contiguous row at a time (``np.cumprod`` along a non-last axis is several times slower).
    """
    out = np.empty((*base.shape[:-1], order + 1, base.shape[-1]))
    out[..., 0, :] = 1.0
    if order >= 1:
        out[..., 1, :] = base
    for a in range(2, order + 1):
        np.multiply(out[..., a - 1, :], base, out=out[..., a, :])
    return out


# BLAS threads. Waking a second BLAS thread can cost a whole scheduler slice when the cores are
# busy, far more than the arithmetic of a small product (docs/performance.md). Products of at
# most _BLAS_THREADED_WORK multiply-adds per image (a few ms on one core) therefore run on one
# BLAS thread; larger ones keep the user's setting, where threads pay for their start-up. The
# small products after the pixel pass are cut below OpenBLAS's own one-thread size
# (M·N·K ≤ 65536 · GEMM_MULTITHREAD_THRESHOLD, default 4), which keeps them single-threaded
# even when the limit does not apply.
_BLAS_THREADED_WORK = 2 ** 26
_BLAS_ONE_THREAD = 65536 * 4
_BLAS_LOCK = threading.Lock()
_blas_limit: dict[str, Any] = {"depth": 0, "saved": ()}


@functools.lru_cache(maxsize=1)
def _blas_pools() -> tuple[Any, ...]:
    """threadpoolctl's controllers of the loaded BLAS libraries (looked up once)."""
    from threadpoolctl import ThreadpoolController

    return tuple(ThreadpoolController().select(user_api="blas").lib_controllers)


@contextlib.contextmanager
def _one_blas_thread_if_small(work: float) -> Iterator[None]:
    """One BLAS thread inside the block when ``work`` (multiply-adds per image) is small.

    Re-entrant and thread-safe among veil calls: the first caller in sets the limit, the last
    one out restores the previous setting. The limit is process-wide, so other threads' BLAS
    calls made meanwhile also run on one thread (slower, never wrong). The library
    controllers are called directly (``threadpool_limits`` costs ten times more per use).
    """
    if work > _BLAS_THREADED_WORK:
        yield
        return
    with _BLAS_LOCK:
        if _blas_limit["depth"] == 0:
            pools = _blas_pools()
            _blas_limit["saved"] = tuple(lc.get_num_threads() for lc in pools)
            for lc, nt in zip(pools, _blas_limit["saved"]):
                if nt is not None and nt > 1:
                    lc.set_num_threads(1)
        _blas_limit["depth"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _blas_limit["depth"] -= 1
            if _blas_limit["depth"] == 0:
                for lc, nt in zip(_blas_pools(), _blas_limit["saved"]):
                    if nt is not None and nt > 1:
                        lc.set_num_threads(nt)


def _reduce_columns(G: np.ndarray, X: np.ndarray, total: int | None, out: np.ndarray) -> None:
    """``out[q, p] = Σ_j G[q, j] X[p, j]`` (2-D, one image), for ``p + q ≤ total`` only.

    Row blocks of ``G`` small enough for single-threaded BLAS (``_BLAS_ONE_THREAD``); with
    ``total`` each block stops at the highest ``p`` it needs (the triangle ``p + q ≤ total``,
    half the work); entries outside it are left as they are in ``out``.
    """
    Q, P, W = G.shape[0], X.shape[0], G.shape[1]
    rows = _BLAS_ONE_THREAD // max(P * W, 1)
    if rows < 2:  # large images: a block would be one row; one product is cheaper then
        rows = Q
    for q0 in range(0, Q, rows):
        q1 = min(Q, q0 + rows)
        p1 = P if total is None else min(P, total - q0 + 1)
        if p1 <= 0:
            break
        if p1 == P:
            np.dot(G[q0:q1], X.T, out=out[q0:q1])
        else:
            out[q0:q1, :p1] = G[q0:q1] @ X[:p1].T


def moment_table(F: np.ndarray, X: np.ndarray, Y: np.ndarray, total: int | None = None
                 ) -> np.ndarray:
    """``m[n, p, q] = Σ_ij X[n?, p, j] Y[n?, q, i] F[n, i, j]`` as two matrix products.

    ``X`` is ``(P, W)`` (shared by the batch) or ``(N, P, W)``; ``Y`` likewise. Per image,
    ``(Y @ F) @ Xᵀ``: the wide product keeps the skinny Vandermonde matrix on the left and
    streams the row-major image once, which BLAS does more steadily than ``F @ Xᵀ``
    (docs/performance.md); one GEMM per image also avoids ``np.matmul``'s slow stacked path.
    With ``total``, only ``p + q ≤ total`` is sure to be computed; entries skipped are NaN.
    """
    N = F.shape[0]
    M = np.empty((N, Y.shape[-2], X.shape[-2]))
    if total is not None:
        M.fill(np.nan)
    G = np.empty((Y.shape[-2], F.shape[-1]))
    with _one_blas_thread_if_small(float(Y.shape[-2]) * F.shape[-2] * F.shape[-1]):
        for n in range(N):
            Xn = X if X.ndim == 2 else X[n]
            Yn = Y if Y.ndim == 2 else Y[n]
            np.dot(Yn, F[n], out=G)
            _reduce_columns(G, Xn, total, M[n])  # (Q, P): rows are powers of y
    return np.swapaxes(M, -1, -2)


def pixel_centres(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Pixel-centre coordinates ``x = j + 0.5``, ``y = i + 0.5`` and ``L = max(H, W)``."""
    _, H, W = F.shape
    return np.arange(W) + 0.5, np.arange(H) + 0.5, float(max(H, W))


@dataclass(frozen=True)
class CentralPass:
    """Result of :func:`central_pass` (all per image of the batch ``(N, ...)``)."""

    mu: np.ndarray     # (N, K, K) normalized central μ[n, p, q] (maybe NaN past `total`)
    L: float
    m00: np.ndarray    # (N,)
    u: np.ndarray      # (N, W) centred x / L
    w: np.ndarray      # (N, H) centred y / L
    X: np.ndarray      # (N, K, W) powers of u
    Y: np.ndarray      # (N, K, H) powers of w
    acols: np.ndarray  # (N, W) Σ_i |f_ij|
    arows: np.ndarray  # (N, H) Σ_j |f_ij|
    exponent: np.ndarray  # (N,) int: the pass saw f · 2^-exponent (module notes)


def central_pass(F: np.ndarray, order: int, total: int | None = None, name: str = "image"
                 ) -> CentralPass:
    """Normalized central moments ``μ[n, p, q]``, ``p, q ≤ order``, in one pass per image.

    The y-centroid needs only the row sums; the pixel product ``G = Y · F`` (powers of the
    centred y) then yields the column sums as its row 0 (``w⁰ = 1``), hence the x-centroid and
    the powers of the centred x for the small second product ``G · Xᵀ``: two passes over the
    pixels in all (row sums, the product), three when the image has negative values (|f|).
    With ``total`` only ``p + q ≤ total`` is sure to be computed (entries skipped are NaN): the
    complex moments need total orders up to ``2·order`` but never both powers high.

    An image of extreme intensity is scaled by a power of two first (module notes): every
    result then holds for ``f · 2^-exponent``.
    """
    W = F.shape[-1]
    x, y, L = pixel_centres(F)
    rows = np.einsum("nij->ni", F)  # row sums; einsum's loop is faster than sum here
    finite = bool(np.all(np.isfinite(rows)))
    if not finite:  # NaN/Inf anywhere make their row sum non-finite
        check_finite(F, name)
    signed = bool(F.min() < 0)
    arows, acols = _absolute_sums(F) if signed else (None, None)
    absmass = (rows if arows is None else arows).sum(axis=-1)
    # the total intensity decides whether the image must be scaled first (module notes)
    exponent = np.zeros(F.shape[0], dtype=np.int64)
    if not finite or is_extreme_mass(absmass):
        F, exponent = scale_to_unit_intensity(F, force=True)
        rows = np.einsum("nij->ni", F)
        arows, acols = _absolute_sums(F) if signed else (None, None)
        absmass = (rows if arows is None else arows).sum(axis=-1)
    m00 = rows.sum(axis=-1)
    bad = ~(np.abs(m00) > MASS_TOL * absmass) | (absmass == 0)
    if np.any(bad):
        idx = int(np.flatnonzero(bad)[0])
        raise VeilError(f"{name} has no mass (sum of intensities m00 = {m00[idx]!r} in image "
                        f"{idx} of the batch): the centroid and central moments are undefined; "
                        "give an image with a non-zero total intensity")
    # einsum, not `@`: a batch of row sums times y would be a multi-threaded GEMV in BLAS
    yc = np.einsum("nh,h->n", rows, y) / m00
    w = (y[None, :] - yc[:, None]) / L
    Y = vandermonde(w, order)
    N, K = F.shape[0], order + 1
    M = np.empty((N, K, K))  # M[n, q, p] = μ_pq
    if total is not None:
        M.fill(np.nan)
    X = np.empty((N, K, W))
    cols = np.empty((N, W))
    u = np.empty((N, W))
    G = np.empty((K, W))
    with _one_blas_thread_if_small(float(K) * F.shape[-2] * W):
        for n in range(N):
            np.dot(Y[n], F[n], out=G)  # the one large product: (K, H) @ (H, W)
            cols[n] = G[0]
            xc = np.dot(G[0], x) / m00[n]
            u[n] = (x - xc) / L
            X[n] = vandermonde(u[n], order)
            _reduce_columns(G, X[n], total, M[n])
    mu = np.swapaxes(M, -1, -2)
    if acols is None or arows is None:  # no negative values: |f| = f
        arows, acols = rows, cols
    _zero_first_order(mu)
    return CentralPass(mu, L, m00, u, w, X, Y, acols, arows, exponent)


def _absolute_sums(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column sums of ``|F|`` (for images with negative values)."""
    A = np.abs(F)
    return A.sum(axis=-1), A.sum(axis=-2)


def _zero_first_order(mu: np.ndarray) -> None:
    """μ10 = μ01 = 0 by definition of the centroid; store exact zeros, not rounding noise."""
    if mu.shape[-1] > 1:
        mu[..., 1, 0] = 0.0
        mu[..., 0, 1] = 0.0


def to_pixel_units(m: np.ndarray, L: float, exponent: np.ndarray | None = None
                   ) -> np.ndarray:
    """Multiply ``m[..., p, q]`` by ``L**(p+q)`` (in two steps, so fewer spurious overflows).

    With ``exponent`` (per image of the leading axis, from :func:`central_pass`) also by
    ``2^exponent``: mantissas and exponents are combined separately, so the product is as
    exact as the two steps and overflows (to ±inf) only where the true value does.
    """
    K = m.shape[-1]
    d = np.add.outer(np.arange(m.shape[-2]), np.arange(K))
    half = d // 2
    with np.errstate(over="ignore", invalid="ignore"):
        Lh, Lr = np.power(L, half), np.power(L, d - half)
        if exponent is None or not np.any(exponent):
            return m * Lh * Lr
    if np.iscomplexobj(m):
        return (to_pixel_units(m.real, L, exponent)
                + 1j * to_pixel_units(m.imag, L, exponent))
    e = np.asarray(exponent).reshape((-1,) + (1,) * (m.ndim - 1))
    mm, me = np.frexp(m)
    hm, he = np.frexp(Lh)
    rm, re_ = np.frexp(Lr)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        return np.ldexp(mm * hm * rm, me + he + re_ + e)


@functools.lru_cache(maxsize=64)
def _complex_plan(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gather index, coefficients and scatter index of the binomial expansion, all orders.

    ``(X + iY)^p (X − iY)^q = Σ_k Σ_l C(p,k) C(q,l) i^{p−k} (−i)^{q−l} X^{k+l} Y^{d−k−l}``,
    ``d = p + q``: ``c_{p, d−p} = Σ_a T[d, a, p] μ_{a, d−a}``. ``src[d, a]`` is the flat index
    of ``μ_{a, d−a}`` in a ``(2·order+1)²`` table (0, i.e. μ00, where ``a > d``; its
    coefficient is 0); ``T`` is split into real and imaginary parts (each coefficient is real
    or imaginary, ``i^k``); ``dst = (p + q, p)`` picks each ``c_pq`` from the result.
    """
    D = 2 * order + 1
    T = np.zeros((D, D, order + 1), dtype=complex)
    src = np.zeros((D, D), dtype=np.intp)
    for d in range(D):
        a = np.arange(d + 1)
        src[d, : d + 1] = a * D + (d - a)
        for p in range(max(0, d - order), min(order, d) + 1):
            q = d - p
            P = comb(p, np.arange(p + 1), exact=False) * (1j ** (p - np.arange(p + 1)))
            Q = comb(q, np.arange(q + 1), exact=False) * ((-1j) ** (q - np.arange(q + 1)))
            T[d, : d + 1, p] = np.convolve(P, Q)
    Tri = np.ascontiguousarray(np.concatenate([T.real, T.imag], axis=-1))  # (D, D, 2(o+1))
    pq = np.arange(order + 1)
    dst = (pq[:, None] + pq[None, :], pq[:, None])  # c[p, q] = R[p + q, p]
    return src, Tri, dst[0], np.broadcast_to(dst[1], (order + 1, order + 1)).copy()


def complex_from_central(mu: np.ndarray, order: int) -> np.ndarray:
    """Complex moments ``c[..., p, q]`` (p, q ≤ order) from central ``μ`` up to ``2·order``.

    One gather and one small real product for every total order at once (the coefficients
    ``i^k C(p,k) C(q,l)`` are real or imaginary, so real and imaginary parts are separate
    real sums of the same terms as the textbook loop).
    """
    D = 2 * order + 1
    src, Tri, dd, pp = _complex_plan(order)
    lead = mu.shape[:-2]
    flat = np.ascontiguousarray(mu[..., :D, :D]).reshape((-1, D * D))
    diag = flat[:, src]                                  # (N, D, D): μ_{a, d−a}
    R = np.einsum("nda,dar->ndr", diag, Tri)             # (N, D, 2(order+1)); no BLAS
    K = order + 1
    out = R[:, dd, pp] + 1j * R[:, dd, pp + K]
    return out.reshape((*lead, K, K))
