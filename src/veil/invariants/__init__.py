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

Intensity scale
---------------
The contrast-invariant families (k, P, B, Z, C/μ00 and the E1 ratios) give the same values for
``f`` and ``η f`` at any ``η`` from 1e-300 to 1e300: an image whose total intensity is far from 1
is divided by a power of two first (exact in floating point, so ordinary images are computed as
before, bit for bit). Hu's invariants and the unnormalized ``C`` depend on the intensity
(``φ_k(η f) = η^{d_k} φ_k(f)`` with ``d = (−1, −2, −3, −3, −6, −4, −6)``): they are computed at
the safe scale and multiplied back exactly, so they under/overflow (to 0 or ±inf) only where
the true value lies outside the float64 range.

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

from ._kernels import ZERO_TOL
from .blur_ratio import (
    DEFAULT_BLUR_COMBINED_ORDERS,
    DEFAULT_BLUR_RATIO_ORDERS,
    blur_combined_invariant,
    blur_ratio_invariant,
)
from .classical import DEFAULT_BLUR_ORDERS, blur_invariants, hu_invariants
from .radiometric import (
    DEFAULT_CENTRAL_ORDERS,
    DEFAULT_CENTRAL_ORDERS_TABLE_1_5,
    DEFAULT_COMBINED_ORDERS,
    DEFAULT_COMPLEX_ORDERS,
    DEFAULT_MELLIN_ORDERS,
    central_invariant,
    combined_invariant,
    complex_invariant,
    mellin_invariant,
)
from .table import all_invariants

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
