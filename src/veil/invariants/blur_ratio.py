"""Blur-ratio invariants (SPEC §2, E1): the ratio constructions of Defs. 2–3 applied to C.

Beyond the thesis: ``C(p,q)/C(q,p)`` and ``[C(p,q)/C(q,p)]·[C(q+n,p+n)/C(p+n,q+n)]`` keep the
exact blur invariance of Flusser & Suk's C and gain the exact contrast, translation and scaling
invariance of the ratios. See the package notes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._moment_engine import prepare_stack
from ._kernels import (
    as_features,
    blur_ratio,
    check_shift,
    flusser_table,
    pack_moments,
    parse_orders,
    reject_constant,
)

__all__ = [
    "DEFAULT_BLUR_COMBINED_ORDERS",
    "DEFAULT_BLUR_RATIO_ORDERS",
    "blur_combined_invariant",
    "blur_ratio_invariant",
]

#: E1 ratio orders: p > q (the swapped order is the reciprocal), total order 3, 5, 7.
DEFAULT_BLUR_RATIO_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (5, 0), (4, 1), (3, 2), (7, 0), (6, 1), (5, 2), (4, 3))
#: E1 combined orders (n = 1): total order 3 and 5 (the partner ratio has total order 5 and 7).
DEFAULT_BLUR_COMBINED_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (5, 0), (4, 1), (3, 2))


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
        float64 ``(..., len(orders))``; NaN where ``C(q, p)`` vanishes (package notes).

    Raises
    ------
    VeilError
        Bad image, orders with ``p + q`` even, an image with no mass, or a constant image
        (every C of odd order vanishes on it: package notes, constant images).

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
    o = parse_orders(orders, odd=True)
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    m = int(o.max())
    pk = pack_moments(F, m)
    C = flusser_table(pk, m, m)
    val = blur_ratio(pk, C, o[:, 0], o[:, 1])
    reject_constant(F, val, lead, o, channel_axis)
    return as_features(val, lead)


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
        constant image (package notes: constant images).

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
    o = parse_orders(orders, odd=True)
    n = check_shift(n)
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    m = int(o.max()) + n
    pk = pack_moments(F, m)
    C = flusser_table(pk, m, m)
    p, q = o[:, 0], o[:, 1]
    val = blur_ratio(pk, C, p, q) * blur_ratio(pk, C, q + n, p + n)
    reject_constant(F, val, lead, o, channel_axis)
    return as_features(val, lead)
