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

**Extreme intensities.** An image whose total intensity lies outside ``[2^-64, 2^64]`` is
divided by a power of two near its largest magnitude before the pass, and the moments are
multiplied back exactly (mantissas and exponents apart): ``central_moments(f · 1e300)`` is
``1e300 · central_moments(f)`` wherever that is a float64, not ``inf`` or NaN from overflowing
sums, and ``f · 1e-300`` does not lose digits to subnormal terms. Ordinary images take the
unscaled path and give exactly the same results as before.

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

from typing import Any

import numpy as np

from ._errors import VeilError
from ._moment_engine import (
    central_pass,
    complex_from_central,
    moment_table,
    pixel_centres,
    prepare_stack,
    rescale_intensity,
    scale_to_unit_intensity,
    to_pixel_units,
    vandermonde,
)
from ._validate import check_int, check_scalar

__all__ = [
    "central_moments",
    "complex_moments",
    "geometric_moments",
    "mellin_transform",
]

# Highest order accepted; far beyond any use, it only stops absurd memory requests.
MAX_ORDER = 256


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
    F, lead = prepare_stack(image, channel_axis)
    F, exponent = scale_to_unit_intensity(F)
    x, y, L = pixel_centres(F)
    m = moment_table(F, vandermonde(x / L, order), vandermonde(y / L, order))
    m = rescale_intensity(m, exponent) if normalized else to_pixel_units(m, L, exponent)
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
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    c = central_pass(F, order)
    if normalized:
        return _finish(rescale_intensity(c.mu, c.exponent), lead)
    return _finish(to_pixel_units(c.mu, c.L, c.exponent), lead)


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
    F, lead = prepare_stack(image, channel_axis, defer_finite=True)
    # c_pq needs μ_ab with a + b = p + q ≤ 2·order only: half of the (2·order+1)² table
    central = central_pass(F, 2 * order, total=2 * order)
    c = complex_from_central(central.mu, order)
    if normalized:
        return _finish(rescale_intensity(c, central.exponent), lead)
    return _finish(to_pixel_units(c, central.L, central.exponent), lead)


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
    F, lead = prepare_stack(image, channel_axis)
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
    F, exponent = scale_to_unit_intensity(F)
    x, y, L = pixel_centres(F)
    X = (x[None, :] / L) ** (su[:, None] - 1.0)
    Y = (y[None, :] / L) ** (vu[:, None] - 1.0)
    T = moment_table(F, X, Y)  # (N, len(su), len(vu))
    out = T[:, si, vi]
    if not normalized:
        with np.errstate(over="ignore", invalid="ignore"):
            pixel = L ** (s_arr.ravel() + v_arr.ravel() - 2.0)
            if np.any(exponent):  # mantissa times pixel factor, then both exponents
                mant, ex = np.frexp(out)
                out = np.ldexp(mant * pixel, ex + exponent[:, None])
            else:
                out = out * pixel
    else:
        out = rescale_intensity(out, exponent)
    return out.reshape((*lead, *shape))
