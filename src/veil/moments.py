"""Image moments and the 2-D Mellin transform (SPEC §1), one pass over the pixels.

Every quantity here is a sum ``Σ_i Σ_j a(x_j) b(y_i) f(i, j)`` that factors into a function of
the column and a function of the row, so a whole table of them is two matrix products
``Y · F · Xᵀ`` with Vandermonde matrices ``X[a, j] = u_j**a`` and ``Y[b, i] = w_i**b``. A batch
``(..., H, W)`` is the same product with a batched ``matmul``.

Conventions (SPEC §0)
---------------------
* pixel ``(row i, column j)`` sits at ``x = j + 0.5``, ``y = i + 0.5`` (origin at the top-left
  corner of the image, y downward);
* ``m[..., p, q]``: ``p`` is the power of ``x`` (the column), ``q`` the power of ``y`` (the row);
* before powers are taken the coordinates are centred (at the centroid for central and complex
  moments) and divided by ``L = max(H, W)`` in float64, so every base is in ``[-1, 1]``: order 16
  is accurate to ~1e-13 relative and order 40 on a 4096 × 4096 image neither overflows nor
  underflows. Results are rescaled by ``L**(p+q)`` back to pixel units unless
  ``normalized=True``.

**Overflow of pixel-unit results.** ``L**(p+q)`` leaves the float64 range for large images and
orders (``4096**80 ≈ 1e289``; ``8192**80`` overflows): such entries come back as ``±inf``
(silently, by design: the normalized values are always finite). Use ``normalized=True`` for
high orders; every ratio invariant of :mod:`veil.invariants` works in normalized units because
the factor ``L**(...)`` cancels exactly.

Relation to scikit-image
------------------------
``skimage.measure.moments_central(image, order)`` returns ``M[r, c]`` with ``r`` the power of
the *row* coordinate (y) and ``c`` of the column (x): it is the **transpose** of ours,
``central_moments(image)[p, q] == skimage.measure.moments_central(image)[q, p]``. Central moments
do not depend on the ``+0.5`` offset; raw moments do (scikit-image uses ``x = j``). With
``center=None`` scikit-image computes raw moments in pixel units and converts them with the
binomial formula, which loses most digits at order ≳ 10; veil centres first.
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
from ._validate import as_float_image, channels_last, check_finite, check_int, check_scalar

__all__ = [
    "central_moments",
    "complex_moments",
    "geometric_moments",
    "mellin_transform",
]

# Highest order accepted; far beyond any use, it only stops absurd memory requests.
MAX_ORDER = 256
# Mass below this fraction of Σ|f| counts as "no mass": the centroid is undefined.
_MASS_TOL = 1e-12


# --------------------------------------------------------------------------------------------
# internals shared with veil.invariants
# --------------------------------------------------------------------------------------------

def _prepare(image: Any, channel_axis: int | None, name: str = "image", *,
             defer_finite: bool = False) -> tuple[np.ndarray, tuple[int, ...]]:
    """Validate and return ``(F, lead)``: F is float64 ``(N, H, W)``, ``lead`` the leading shape.

    With ``channel_axis`` the channel axis is moved just before the two image axes, so it
    ends up just before the two moment axes of the result (contract of SPEC §6).

    ``defer_finite=True`` (callers that go through :func:`_central_pass` only) skips the
    separate NaN/Inf scan of a floating-point input: the central pass sums every row anyway,
    and a row sum is finite only if every value in it is, so it re-checks there (one pass over
    an 8 MB image less). Every other check is that of ``as_float_image``.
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


def _powers(base: np.ndarray, order: int) -> np.ndarray:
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


# BLAS threads. On a busy machine every BLAS call that wakes a second thread can wait a whole
# scheduler slice for it: measured on the shared 2-core machine (1-min load 4–6), the order-16
# invariant table of a 1024² image took a median 15–30 ms with OpenBLAS's default 2 threads
# against 3.7 ms on one, i.e. the waiting, not the arithmetic, decided the time (scikit-image's
# own products wait the same way). Products of at most _BLAS_THREADED_WORK multiply-adds per
# image (~2–3 ms on one core) therefore run on one BLAS thread; larger ones keep the user's
# setting, where threads pay for their start-up. The small products after the pixel pass are
# also cut below OpenBLAS's own one-thread size (M·N·K ≤ 65536 · GEMM_MULTITHREAD_THRESHOLD,
# default 4), which keeps them single-threaded even when the limit does not apply.
_BLAS_THREADED_WORK = 2 ** 26
_BLAS_ONE_THREAD = 65536 * 4
_BLAS_LOCK = threading.Lock()
_blas_limit: dict[str, Any] = {"depth": 0, "saved": ()}


@functools.lru_cache(maxsize=1)
def _blas_pools() -> tuple[Any, ...]:
    """threadpoolctl's controllers of the loaded BLAS libraries (looked up once: ~5 ms)."""
    from threadpoolctl import ThreadpoolController

    return tuple(ThreadpoolController().select(user_api="blas").lib_controllers)


@contextlib.contextmanager
def _small_blas(work: float) -> Iterator[None]:
    """One BLAS thread inside the block when ``work`` (multiply-adds per image) is small.

    Re-entrant and thread-safe among veil calls: the first caller in sets the limit, the last
    one out restores the previous setting. The limit is process-wide, so other threads' BLAS
    calls made meanwhile also run on one thread (slower, never wrong). The library
    controllers are called directly (~2 µs; ``threadpool_limits`` takes ~20 µs per use).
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


def _reduce(G: np.ndarray, X: np.ndarray, total: int | None, out: np.ndarray) -> None:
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


def _table(F: np.ndarray, X: np.ndarray, Y: np.ndarray, total: int | None = None
           ) -> np.ndarray:
    """``m[n, p, q] = Σ_ij X[n?, p, j] Y[n?, q, i] F[n, i, j]`` as two matrix products.

    ``X`` is ``(P, W)`` (shared by the batch) or ``(N, P, W)``; ``Y`` likewise. Per image,
    ``(Y @ F) @ Xᵀ``: the wide product keeps the skinny Vandermonde matrix on the left and
    streams the row-major image once, which BLAS does several times more steadily than
    ``F @ Xᵀ`` on a loaded machine (measured medians 2.5 ms vs 11 ms for 1024² and 35
    powers); one GEMM per image also avoids ``np.matmul``'s slow stacked path. With
    ``total``, only ``p + q ≤ total`` is sure to be computed; entries skipped are NaN.
    """
    N = F.shape[0]
    M = np.empty((N, Y.shape[-2], X.shape[-2]))
    if total is not None:
        M.fill(np.nan)
    G = np.empty((Y.shape[-2], F.shape[-1]))
    with _small_blas(float(Y.shape[-2]) * F.shape[-2] * F.shape[-1]):
        for n in range(N):
            Xn = X if X.ndim == 2 else X[n]
            Yn = Y if Y.ndim == 2 else Y[n]
            np.dot(Yn, F[n], out=G)
            _reduce(G, Xn, total, M[n])  # (Q, P): rows are powers of y
    return np.swapaxes(M, -1, -2)


def _grid(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Pixel-centre coordinates ``x = j + 0.5``, ``y = i + 0.5`` and ``L = max(H, W)``."""
    _, H, W = F.shape
    return np.arange(W) + 0.5, np.arange(H) + 0.5, float(max(H, W))


@dataclass(frozen=True)
class _Central:
    """Result of :func:`_central_pass` (all per image of the batch ``(N, ...)``)."""

    mu: np.ndarray     # (N, K, K) normalized central μ[n, p, q] (maybe NaN past `total`)
    L: float
    m00: np.ndarray    # (N,)
    u: np.ndarray      # (N, W) centred x / L
    w: np.ndarray      # (N, H) centred y / L
    X: np.ndarray      # (N, K, W) powers of u
    Y: np.ndarray      # (N, K, H) powers of w
    acols: np.ndarray  # (N, W) Σ_i |f_ij|
    arows: np.ndarray  # (N, H) Σ_j |f_ij|


def _central_pass(F: np.ndarray, order: int, total: int | None = None, name: str = "image"
                  ) -> _Central:
    """Normalized central moments ``μ[n, p, q]``, ``p, q ≤ order``, in one pass per image.

    The y-centroid needs only the row sums; the pixel product ``G = Y · F`` (powers of the
    centred y) then yields the column sums as its row 0 (``w⁰ = 1``), hence the x-centroid and
    the powers of the centred x for the small second product ``G · Xᵀ``: two passes over the
    pixels in all (row sums, the product), three when the image has negative values (|f|).
    With ``total`` only ``p + q ≤ total`` is sure to be computed (entries skipped are NaN): the
    complex moments need total orders up to ``2·order`` but never both powers high.
    """
    W = F.shape[-1]
    x, y, L = _grid(F)
    rows = np.einsum("nij->ni", F)  # row sums; einsum's loop is ~1.5× faster than sum here
    if not np.all(np.isfinite(rows)):  # NaN/Inf anywhere make their row sum non-finite
        check_finite(F, name)
    if F.min() < 0:
        A = np.abs(F)
        arows, acols = A.sum(axis=-1), A.sum(axis=-2)
    else:
        arows = acols = None
    m00 = rows.sum(axis=-1)
    absmass = (rows if arows is None else arows).sum(axis=-1)
    bad = ~(np.abs(m00) > _MASS_TOL * absmass) | (absmass == 0)
    if np.any(bad):
        idx = int(np.flatnonzero(bad)[0])
        raise VeilError(f"{name} has no mass (sum of intensities m00 = {m00[idx]!r} in image "
                        f"{idx} of the batch): the centroid and central moments are undefined; "
                        "give an image with a non-zero total intensity")
    # einsum, not `@`: a batch of row sums times y would be a multi-threaded GEMV in BLAS
    yc = np.einsum("nh,h->n", rows, y) / m00
    w = (y[None, :] - yc[:, None]) / L
    Y = _powers(w, order)
    N, K = F.shape[0], order + 1
    M = np.empty((N, K, K))  # M[n, q, p] = μ_pq
    if total is not None:
        M.fill(np.nan)
    X = np.empty((N, K, W))
    cols = np.empty((N, W))
    u = np.empty((N, W))
    G = np.empty((K, W))
    with _small_blas(float(K) * F.shape[-2] * W):
        for n in range(N):
            np.dot(Y[n], F[n], out=G)  # the one large product: (K, H) @ (H, W)
            cols[n] = G[0]
            xc = np.dot(G[0], x) / m00[n]
            u[n] = (x - xc) / L
            X[n] = _powers(u[n], order)
            _reduce(G, X[n], total, M[n])
    mu = np.swapaxes(M, -1, -2)
    if acols is None:
        arows, acols = rows, cols
    _zero_first_order(mu)
    return _Central(mu, L, m00, u, w, X, Y, acols, arows)


def _central_normalized(F: np.ndarray, order: int, name: str = "image",
                        total: int | None = None
                        ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Normalized central moments ``(N, order+1, order+1)``, ``L`` and ``u``, ``w``."""
    c = _central_pass(F, order, total, name)
    return c.mu, c.L, c.u, c.w


def _zero_first_order(mu: np.ndarray) -> None:
    """μ10 = μ01 = 0 by definition of the centroid; store exact zeros, not rounding noise."""
    if mu.shape[-1] > 1:
        mu[..., 1, 0] = 0.0
        mu[..., 0, 1] = 0.0


def _to_pixel_units(m: np.ndarray, L: float) -> np.ndarray:
    """Multiply ``m[..., p, q]`` by ``L**(p+q)`` (in two steps, so fewer spurious overflows)."""
    K = m.shape[-1]
    d = np.add.outer(np.arange(m.shape[-2]), np.arange(K))
    half = d // 2
    with np.errstate(over="ignore", invalid="ignore"):
        return m * np.power(L, half) * np.power(L, d - half)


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


def _complex_from_central(mu: np.ndarray, order: int) -> np.ndarray:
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


def _check_order(order: Any) -> int:
    return check_int(order, "order", minimum=0, maximum=MAX_ORDER)


def _check_normalized(normalized: Any) -> bool:
    # a truthy string such as "no" must not silently pick normalized units
    if not isinstance(normalized, (bool, np.bool_)):
        raise VeilError(f"normalized must be True or False, got {normalized!r}")
    return bool(normalized)


def _finish(m: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    return m.reshape((*lead, *m.shape[-2:]))


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------

def geometric_moments(image: Any, order: int = 3, *, channel_axis: int | None = None,
                      normalized: bool = False) -> np.ndarray:
    """Geometric (raw) moments ``m_pq = Σ_i Σ_j x^p y^q f(i, j)`` for ``p, q ≤ order``.

    SPEC §1 (thesis eq. 1.14 in the discrete form), with ``x = j + 0.5``, ``y = i + 0.5``.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch. Integer images are scaled to [0, 1].
    order : int, optional
        Highest power of each coordinate (``0 ≤ order ≤ 256``).
    channel_axis : int, optional
        Axis of colour channels; it is moved just before the two moment axes.
    normalized : bool, optional
        If true, moments in the coordinates ``x / L``, ``y / L`` with ``L = max(H, W)``
        (always finite); otherwise pixel units (may overflow to ``inf`` at very high orders).

    Returns
    -------
    ndarray
        float64 ``(..., order+1, order+1)``, ``m[..., p, q]`` with p the power of x (column).

    Raises
    ------
    VeilError
        Bad image (not numeric, fewer than 2 axes, empty, NaN/Inf) or a bad ``order``.

    Notes
    -----
    Raw moments depend on the ``+0.5`` pixel-centre convention: scikit-image's
    ``moments(image)[q, p]`` uses ``x = j`` and is transposed relative to this array.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.moments import geometric_moments
    >>> img = np.zeros((4, 5)); img[1, 3] = 2.0
    >>> m = geometric_moments(img, order=1)
    >>> m[[0, 1, 0], [0, 0, 1]]   # mass, Σ x f = 2·3.5, Σ y f = 2·1.5
    array([2., 7., 3.])
    """
    order = _check_order(order)
    normalized = _check_normalized(normalized)
    F, lead = _prepare(image, channel_axis)
    x, y, L = _grid(F)
    m = _table(F, _powers(x / L, order), _powers(y / L, order))
    if not normalized:
        m = _to_pixel_units(m, L)
    return _finish(m, lead)


def central_moments(image: Any, order: int = 3, *, channel_axis: int | None = None,
                    normalized: bool = False) -> np.ndarray:
    """Central moments ``μ_pq = Σ Σ (x − x_c)^p (y − y_c)^q f`` for ``p, q ≤ order``.

    SPEC §1 (thesis eq. 1.12). The centroid ``(x_c, y_c) = (m10/m00, m01/m00)`` is computed
    first; the coordinates are then centred and divided by ``L`` *before* the powers, which is
    what makes high orders accurate (see the module notes).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch. Integer images are scaled to [0, 1].
    order : int, optional
        Highest power of each coordinate (``0 ≤ order ≤ 256``).
    channel_axis : int, optional
        Axis of colour channels; it is moved just before the two moment axes.
    normalized : bool, optional
        Moments in coordinates divided by ``L = max(H, W)`` instead of pixel units.

    Returns
    -------
    ndarray
        float64 ``(..., order+1, order+1)``, ``μ[..., p, q]``, p the power of x (column).
        ``central_moments(img)[p, q] == skimage.measure.moments_central(img)[q, p]``.

    Raises
    ------
    VeilError
        Bad image or order, or an image with no mass (``m00 = 0``: no centroid).

    References
    ----------
    .. [1] M.-K. Hu, "Visual pattern recognition by moment invariants", IRE Trans. Inf.
       Theory 8(2), 1962.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.moments import central_moments
    >>> img = np.zeros((5, 5)); img[2, 1] = img[2, 3] = 1.0
    >>> mu = central_moments(img, order=2)
    >>> mu[[2, 0, 1], [0, 2, 0]].round(12)   # the two pixels are ±1 px from the centroid in x
    array([2., 0., 0.])
    """
    order = _check_order(order)
    normalized = _check_normalized(normalized)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    mu, L, _, _ = _central_normalized(F, order)
    if not normalized:
        mu = _to_pixel_units(mu, L)
    return _finish(mu, lead)


def complex_moments(image: Any, order: int = 3, *, channel_axis: int | None = None,
                    normalized: bool = False) -> np.ndarray:
    """Central complex moments ``c_pq = Σ Σ (X + iY)^p (X − iY)^q f`` for ``p, q ≤ order``.

    SPEC §1 (thesis eqs. 1.27–1.28), with ``X = x − x_c``, ``Y = y − y_c``; in polar form
    ``c_pq = Σ r^(p+q) e^{i(p−q)θ} f`` and ``c_qp = conj(c_pq)`` for a real image.

    ``z^p z̄^q`` does not factor into a function of x times one of y, so the moments are
    obtained from the central moments ``μ_ab`` of total order ``a + b = p + q`` (computed in
    the same one-pass product, up to ``2·order``) by the exact binomial expansion. Its rounding
    error is bounded by about ``2^((p+q)/2)·eps`` relative to ``Σ r^(p+q)|f|`` (~1e-11 at
    ``p + q = 32``); measured against 50-digit mpmath at ``p, q ≤ 16`` it is < 5e-15.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    order : int, optional
        Highest power ``p`` and ``q`` (``0 ≤ order ≤ 128``).
    channel_axis : int, optional
        Axis of colour channels; it is moved just before the two moment axes.
    normalized : bool, optional
        Moments in coordinates divided by ``L = max(H, W)`` instead of pixel units.

    Returns
    -------
    ndarray
        complex128 ``(..., order+1, order+1)``, ``c[..., p, q]``.

    Raises
    ------
    VeilError
        Bad image or order, or an image with no mass (no centroid).

    References
    ----------
    .. [1] Y. S. Abu-Mostafa and D. Psaltis, "Recognitive aspects of moment invariants",
       IEEE PAMI 6(6), 1984.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.moments import complex_moments
    >>> img = np.zeros((5, 5)); img[2, 1] = img[2, 3] = 1.0
    >>> c = complex_moments(img, order=2)
    >>> c[[2, 1], [0, 1]].round(12)   # z = ±1: Σ z² f = 2, Σ |z|² f = 2
    array([2.+0.j, 2.+0.j])
    """
    order = check_int(order, "order", minimum=0, maximum=MAX_ORDER // 2)
    normalized = _check_normalized(normalized)
    F, lead = _prepare(image, channel_axis, defer_finite=True)
    # c_pq needs μ_ab with a + b = p + q ≤ 2·order only: half of the (2·order+1)² table
    mu, L, _, _ = _central_normalized(F, 2 * order, total=2 * order)
    c = _complex_from_central(mu, order)
    if not normalized:
        c = _to_pixel_units(c, L)
    return _finish(c, lead)


def mellin_transform(image: Any, s: Any, v: Any, *, channel_axis: int | None = None,
                     normalized: bool = False) -> np.ndarray:
    """2-D Mellin transform ``M(s, v) = Σ Σ x^(s−1) y^(v−1) f`` for real orders.

    SPEC §1 (thesis eq. 1.1, discretised at pixel centres ``x = j + 0.5 > 0``, so negative
    exponents are allowed). For integers ``s, v ≥ 1``, ``M(s, v) = m_{s−1, v−1}``.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` image or ``(..., H, W)`` batch.
    s, v : float or array_like
        Real orders, broadcastable against each other (complex orders are not supported).
    channel_axis : int, optional
        Axis of colour channels; it is moved just before the order axes.
    normalized : bool, optional
        Transform in coordinates ``x / L``, ``y / L`` (``L = max(H, W)``), i.e.
        ``M / L^(s+v−2)``, instead of pixel units.

    Returns
    -------
    ndarray
        float64 ``(..., *np.broadcast(s, v).shape)``.

    Raises
    ------
    VeilError
        Bad image, or orders that are not finite real numbers.

    Warnings
    --------
    The Mellin transform is taken about the image origin (its top-left corner): it changes
    when the object moves or the image is padded.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.moments import mellin_transform
    >>> img = np.zeros((4, 4)); img[0, 1] = 1.0     # one pixel at x = 1.5, y = 0.5
    >>> float(mellin_transform(img, 3, 2))          # 1.5² · 0.5
    1.125
    """
    normalized = _check_normalized(normalized)
    F, lead = _prepare(image, channel_axis)
    sv = []
    for name, val in (("s", s), ("v", v)):
        a = np.asarray(val)
        if a.dtype.kind not in "biuf" or a.size == 0:
            raise VeilError(f"{name} must be a real number or a non-empty array of real "
                            f"numbers, got {val!r}")
        if a.ndim == 0:
            check_scalar(a, name)
        elif not np.all(np.isfinite(a)):
            raise VeilError(f"{name} contains non-finite orders; accepted: finite real numbers")
        sv.append(a.astype(float))
    s_arr, v_arr = np.broadcast_arrays(*sv)
    shape = s_arr.shape
    su, si = np.unique(s_arr.ravel(), return_inverse=True)
    vu, vi = np.unique(v_arr.ravel(), return_inverse=True)
    x, y, L = _grid(F)
    X = (x[None, :] / L) ** (su[:, None] - 1.0)
    Y = (y[None, :] / L) ** (vu[:, None] - 1.0)
    T = _table(F, X, Y)  # (N, len(su), len(vu))
    out = T[:, si, vi]
    if not normalized:
        with np.errstate(over="ignore", invalid="ignore"):
            out = out * L ** (s_arr.ravel() + v_arr.ravel() - 2.0)
    return out.reshape((*lead, *shape))
