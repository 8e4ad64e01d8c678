"""Radiometric and combined invariants of thesis chapter 1: k, P, B and Z (SPEC §2, Defs. 1–4).

See the package notes for the zero and constant-image conventions and
for what each family is (and is not) invariant to.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import VeilError
from .._moment_engine import (
    is_extreme_mass,
    moment_table,
    pixel_centres,
    prepare_stack,
    scale_to_unit_intensity,
)
from .._validate import check_bool, check_orders
from ._kernels import (
    as_features,
    central_ratio,
    check_shift,
    combined_ratio,
    complex_ratio,
    pack_moments,
    parse_orders,
    reject_constant,
    safe_ratio,
)

__all__ = [
    "DEFAULT_CENTRAL_ORDERS",
    "DEFAULT_CENTRAL_ORDERS_TABLE_1_5",
    "DEFAULT_COMBINED_ORDERS",
    "DEFAULT_COMPLEX_ORDERS",
    "DEFAULT_MELLIN_ORDERS",
    "central_invariant",
    "combined_invariant",
    "complex_invariant",
    "mellin_invariant",
]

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
        float64 ``(..., len(orders))``; NaN where ``M(v, s)`` vanishes (package notes).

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
    F, lead = prepare_stack(image, channel_axis)
    A = np.abs(F) if F.min() < 0 else F
    acols = A.sum(axis=-2)
    if is_extreme_mass(acols.sum(axis=-1)):
        # k is a ratio, the intensity scale cancels: compute it at a safe one
        F, _ = scale_to_unit_intensity(F, force=True)
        A = np.abs(F) if F.min() < 0 else F
        acols = A.sum(axis=-2)
    x, y, L = pixel_centres(F)
    xs, ys = x / L, y / L
    s, v = pairs[:, 0], pairs[:, 1]
    # One product for every exponent needed: x^(a−1) for a in {s, v}, and x^(2(a−1)) for the
    # Cauchy–Schwarz bounds of the zero convention.
    ex_all = np.unique(np.concatenate([s, v]))
    X = xs[None, :] ** (ex_all[:, None] - 1.0)
    Y = ys[None, :] ** (ex_all[:, None] - 1.0)
    T = moment_table(F, X, Y)  # T[n, a, b] = M(ex[a], ex[b]) / L^...
    si = np.searchsorted(ex_all, s)
    vi = np.searchsorted(ex_all, v)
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
    return as_features(safe_ratio(num, den, nb, db), lead)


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
        float64 ``(..., len(orders))``; NaN where ``μ_vs`` vanishes (package notes).

    Raises
    ------
    VeilError
        Bad image or orders (negative or non-integer), an image with no mass, or a constant
        image where a requested ratio is 0/0 (package notes: constant images).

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
    o = parse_orders(orders)
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    pk = pack_moments(F, int(o.max()))
    val = central_ratio(pk, o[:, 0], o[:, 1])
    reject_constant(F, val, lead, o, channel_axis)
    return as_features(val, lead)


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
        requested ratio is 0/0 (package notes: constant images).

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
    o = parse_orders(orders)
    n = check_shift(n)
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    pk = pack_moments(F, int(o.max()) + n)
    val = combined_ratio(pk, o, n)
    reject_constant(F, val, lead, o, channel_axis)
    return as_features(val, lead)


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
        constant image where a requested ratio is 0/0 (package notes: constant images).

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
    o = parse_orders(orders)
    n = check_shift(n)
    phase = check_bool(phase, "phase")
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    kmax = int(o.max()) + n
    pk = pack_moments(F, 2 * kmax, total=2 * kmax, bound=2 * kmax)  # c_pq needs p + q ≤ 2·kmax only
    z = complex_ratio(pk, o, n, kmax)
    reject_constant(F, z, lead, o, channel_axis)
    return as_features(np.angle(z) if phase else z, lead)
