"""Classical baselines: Hu's seven moment invariants and Flusser & Suk's blur invariants C.

See the package notes (SPEC §2, "Baselines the thesis compares
against").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import VeilError
from .._moment_engine import prepare_stack, rescale_intensity, to_pixel_units
from .._validate import check_choice
from ._kernels import (
    HU_INTENSITY_DEGREE,
    ZERO_TOL,
    as_features,
    flusser_table,
    hu_from_central,
    pack_moments,
    parse_orders,
)

__all__ = ["DEFAULT_BLUR_ORDERS", "blur_invariants", "hu_invariants"]

#: Flusser–Suk C(p, q) orders: all of total order 3 and 5 (p + q odd; lower odd orders vanish
#: in central coordinates), the usual choice in the blur-invariant literature.
DEFAULT_BLUR_ORDERS: tuple[tuple[int, int], ...] = (
    (3, 0), (2, 1), (1, 2), (0, 3), (5, 0), (4, 1), (3, 2), (2, 3), (1, 4), (0, 5))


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
        Bad image, an image with no mass or a negative total.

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
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    pk = pack_moments(F, 3)
    mu = to_pixel_units(pk.mu, pk.L)
    if np.any(mu[:, 0, 0] < 0):
        # η_pq = μ_pq / μ00^{1 + (p+q)/2} has no real value for a negative total at odd p + q
        raise VeilError("hu_invariants needs a non-negative total intensity (the image sums "
                        "to a negative value); Hu's normalization μ00^(1+(p+q)/2) is not "
                        "real for it — pass intensities, e.g. shift or take the magnitude")
    hu = hu_from_central(mu)
    return as_features(rescale_intensity(hu, pk.exponent, HU_INTENSITY_DEGREE), lead)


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
    o = parse_orders(orders)
    if isinstance(normalize, bool):
        mode = "contrast" if normalize else "none"
    else:
        mode = check_choice(normalize, "normalize", sorted(_NORMALIZE))
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    pmax, qmax = int(o[:, 0].max()), int(o[:, 1].max())
    pk = pack_moments(F, max(pmax, qmax))
    Cn = flusser_table(pk, pmax, qmax)
    p, q = o[:, 0], o[:, 1]
    # values at rounding-noise level become exact zeros (package notes: zero convention)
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
    # back to the image's own intensity (C is linear in f; "scale" has degree −(p+q)/2 in it)
    degree = {"contrast": 0, "none": 1, "scale": -d / 2}[mode]  # e is even: -e·d/2 integer
    return as_features(rescale_intensity(val, pk.exponent, degree), lead)
