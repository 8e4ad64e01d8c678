"""Every invariant family at every order from one moment pass (:func:`all_invariants`)."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from scipy.special import comb

from .._moment_engine import (
    pixel_centres,
    prepare_stack,
    rescale_intensity,
    to_pixel_units,
    vandermonde,
)
from .._validate import check_int
from ._kernels import (
    HU_INTENSITY_DEGREE,
    ZERO_TOL,
    as_features,
    blur_ratio,
    central_ratio,
    check_shift,
    combined_ratio,
    complex_ratio,
    flusser_table,
    hu_from_central,
    pack_moments,
    safe_ratio,
)

__all__ = ["all_invariants"]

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
    n = check_shift(n)
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    every, odd, mel, binom, expo = _table_constants(N_)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    kmax = N_ + n
    # Z needs complex moments up to total order 2·kmax (35 powers of y per pixel at
    # max_order 16), but only μ_ab with a + b ≤ 2·kmax; the other families need p, q ≤ kmax,
    # inside that triangle; no bound of order above 2·kmax is ever indexed.
    pk = pack_moments(F, 2 * kmax, total=2 * kmax, bound=2 * kmax)

    # k: M(s, v) = m_{s−1, v−1} for integer orders ≥ 1. The raw moments come from the central
    # ones by the binomial shift to the origin, m = Sx μ Syᵀ with Sx[p, a] = C(p, a) x_c^{p−a}:
    # the stable direction (all shifted coordinates x = x_c + X ≥ 0 stay ≤ 1 after dividing by
    # L; the unstable one, central from raw, is scikit-image's center=None), and it saves a
    # second pass over the pixels.
    Sx = binom * pk.xc[:, None, None] ** expo
    Sy = binom * pk.yc[:, None, None] ** expo
    G = Sx @ pk.mu[:, :N_, :N_] @ np.swapaxes(Sy, -1, -2)
    x, y, L = pixel_centres(F)
    X2, Y2 = vandermonde((x / L) ** 2, N_ - 1), vandermonde((y / L) ** 2, N_ - 1)
    bx = np.einsum("nw,aw->na", pk.acols, X2)
    by = np.einsum("nh,ah->na", pk.arows, Y2)
    s1, v1 = mel[:, 0] - 1, mel[:, 1] - 1
    k = safe_ratio(G[:, s1, v1], G[:, v1, s1], np.sqrt(bx[:, s1] * by[:, v1]),
                   np.sqrt(bx[:, v1] * by[:, s1]))
    out["mellin"] = (mel, k)
    out["central"] = (every, central_ratio(pk, every[:, 0], every[:, 1]))
    out["combined"] = (every, combined_ratio(pk, every, n))
    out["complex"] = (every, complex_ratio(pk, every, n, kmax))
    hu = rescale_intensity(hu_from_central(to_pixel_units(pk.mu[:, :4, :4], pk.L)),
                           pk.exponent, HU_INTENSITY_DEGREE)
    out["hu"] = (np.zeros((0, 2), dtype=int), hu)
    C = flusser_table(pk, kmax, kmax)
    Cpx = to_pixel_units(C[:, :N_ + 1, :N_ + 1], pk.L) / pk.m00[:, None, None]
    p, q = odd[:, 0], odd[:, 1]
    keep = np.abs(C[:, p, q]) > ZERO_TOL * pk.mu_bound(p, q)
    out["blur"] = (odd, np.where(keep, Cpx[:, p, q], 0.0))
    out["blur_ratio"] = (odd, blur_ratio(pk, C, p, q))
    out["blur_combined"] = (odd, blur_ratio(pk, C, p, q) * blur_ratio(pk, C, q + n, p + n))
    # the order arrays are cached: hand out copies
    return {name: (o.copy(), as_features(v, lead)) for name, (o, v) in out.items()}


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
