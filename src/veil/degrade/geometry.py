"""Geometric degradations: embedding, translation, scaling, stretching, rotation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from .._errors import VeilError
from .._validate import check_bool, check_int, check_scalar
from ._frame import Pad, affine_warp, check_pad, pad_sides, prepare_frame, support_box

__all__ = ["anisotropic_scale", "embed", "rotate", "scale", "stretch", "translate"]


def embed(image: Any, pad: int | None = None, *, shape: tuple[int, int] | None = None,
          channel_axis: int | None = None) -> np.ndarray:
    """Put an image in the middle of a zero background.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    pad : int, optional
        Zero pixels added on every side.
    shape : (int, int), optional
        Size ``(H', W')`` of the canvas instead; the image is centred (an odd surplus goes to
        the bottom / right). Give ``pad`` or ``shape``, not both.
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The embedded image. With neither ``pad`` nor ``shape`` the canvas is the smallest one
        in which the image survives a rotation by any angle about the canvas centre (each side
        at least the image's diagonal, plus one pixel).

    Raises
    ------
    VeilError
        Both ``pad`` and ``shape`` given, a negative pad, or a canvas smaller than the image.

    Examples
    --------
    >>> embed(np.ones((1, 2)), pad=1)
    array([[0., 0., 0., 0.],
           [0., 1., 1., 0.],
           [0., 0., 0., 0.]])
    >>> embed(np.ones((100, 100))).shape
    (144, 144)
    """
    work, finish = prepare_frame(image, channel_axis)
    h, w = work.shape[:2]
    if pad is not None and shape is not None:
        raise VeilError("give pad or shape, not both")
    if shape is not None:
        try:
            hh, ww = (check_int(s, "shape entry", minimum=1) for s in shape)
        except TypeError:
            raise VeilError(f"shape must be a pair (H, W), got {shape!r}") from None
        if hh < h or ww < w:
            raise VeilError(f"shape={hh, ww} is smaller than the image {h, w}; "
                            "the canvas must be at least as large as the image")
        top, left = (hh - h) // 2, (ww - w) // 2
        return finish(pad_sides(work, top, hh - h - top, left, ww - w - left))
    if pad is None:
        diag = math.hypot(h, w)
        py = math.ceil((diag - h) / 2.0) + 1
        px = math.ceil((diag - w) / 2.0) + 1
        return finish(pad_sides(work, py, py, px, px))
    p = check_int(pad, "pad", minimum=0)
    return finish(pad_sides(work, p, p, p, p))


def translate(image: Any, dy: float, dx: float, *, pad: Pad = "auto", order: int = 1,
              channel_axis: int | None = None) -> np.ndarray:
    """Translate by ``(dy, dx)`` pixels (down, right).

    Integer shifts are exact (the array is moved, no resampling); fractional shifts use
    :func:`scipy.ndimage.shift`-style spline interpolation of ``order`` (linear by default,
    which preserves both the mass and the centroid shift exactly away from the borders).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    dy, dx : float
        Shift in pixels, ``|d| ≤ 1e5``; positive ``dy`` moves the content down, positive
        ``dx`` to the right.
    pad : "auto" or int
        Zero border policy (see the module docstring). ``"auto"`` pads on the side the
        content moves to, only as far as needed.
    order : int
        Spline order 0–5 for fractional shifts.
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The translated image (possibly larger than the input with ``pad="auto"``).

    Raises
    ------
    VeilError
        Non-finite or too large shift, bad ``pad`` / ``order`` or image.

    Examples
    --------
    >>> translate(np.array([[1.0, 0.0, 0.0]]), 0, 2)
    array([[0., 0., 1.]])
    >>> translate(np.array([[1.0]]), 0, 1).shape
    (1, 2)
    """
    dy = check_scalar(dy, "dy", low=-1e5, high=1e5)
    dx = check_scalar(dx, "dx", low=-1e5, high=1e5)
    pad = check_pad(pad)
    order = check_int(order, "order", minimum=0, maximum=5)
    work, finish = prepare_frame(image, channel_axis)
    fy, fx = math.ceil(abs(dy)), math.ceil(abs(dx))
    if pad == "auto":
        box = support_box(work)
        if box is None:
            return finish(work)
        h, w = work.shape[:2]
        i0, i1, j0, j1 = box
        work = pad_sides(work, max(0, fy - i0) if dy < 0 else 0,
                         max(0, fy - (h - 1 - i1)) if dy > 0 else 0,
                         max(0, fx - j0) if dx < 0 else 0,
                         max(0, fx - (w - 1 - j1)) if dx > 0 else 0)
    else:
        work = pad_sides(work, pad, pad, pad, pad)  # type: ignore[arg-type]
    if float(dy).is_integer() and float(dx).is_integer():
        iy, ix = int(dy), int(dx)
        h, w = work.shape[:2]
        out = np.zeros_like(work)
        src = work[max(0, -iy):h - max(0, iy), max(0, -ix):w - max(0, ix)]
        out[max(0, iy):max(0, iy) + src.shape[0], max(0, ix):max(0, ix) + src.shape[1]] = src
        return finish(out)
    out = ndimage.shift(work, (dy, dx, 0.0), order=order, mode="grid-constant", cval=0.0)
    return finish(out)


def anisotropic_scale(image: Any, r: float, t: float, *, center: Any = None,
                      pad: Pad = "auto", order: int = 1, preserve_mass: bool = False,
                      channel_axis: int | None = None) -> np.ndarray:
    """Anisotropic scaling ``(x, y) → (r x, t y)`` about ``center`` (SPEC §2).

    The new image is ``g(x, y) = f(x / r, y / t)`` (times ``1 / (r t)`` with
    ``preserve_mass``). Shrinking an axis low-passes it first (anti-aliasing).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    r, t : float
        Scale factors of x (columns) and y (rows), in ``[0.05, 20]``.
    center : None, "origin" or (x, y)
        Fixed point of the transform in the input's continuous coordinates (pixel ``(i, j)``
        at ``x = j + 0.5``, ``y = i + 0.5``): None = the frame centre; ``"origin"`` = the
        top-left corner, the fixed point of the Mellin invariant's scaling invariance.
    pad : "auto" or int
        Zero border policy (module docstring).
    order : int
        Spline order 0–5.
    preserve_mass : bool
        Divide by ``r t`` so that the sum of the image is unchanged (the continuous-domain
        mass of ``f(x/r, y/t)`` is ``r t`` times that of ``f``).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The scaled image.

    Raises
    ------
    VeilError
        Scale factors out of range, bad ``center`` / ``pad`` / ``order`` or image.

    Examples
    --------
    >>> f = embed(np.ones((4, 4)), pad=4)
    >>> g = anisotropic_scale(f, 2.0, 1.0, pad=0)
    >>> float(g.sum() / f.sum())
    2.0
    """
    r = check_scalar(r, "r", low=0.05, high=20.0)
    t = check_scalar(t, "t", low=0.05, high=20.0)
    pad = check_pad(pad)
    work, finish = prepare_frame(image, channel_axis)
    out = affine_warp(work, np.diag([r, t]), center=center, pad=pad, order=order)
    if check_bool(preserve_mass, "preserve_mass"):
        out /= r * t
    return finish(out)


def scale(image: Any, r: float, *, center: Any = None, pad: Pad = "auto", order: int = 1,
          preserve_mass: bool = False, channel_axis: int | None = None) -> np.ndarray:
    """Uniform scaling ``(x, y) → (r x, r y)`` about ``center`` (SPEC §2).

    Same as :func:`anisotropic_scale` with ``t = r``; see there for the parameters.

    Examples
    --------
    >>> f = embed(np.ones((4, 4)), pad=4)
    >>> float(scale(f, 1.5, pad=0).sum() / f.sum())
    2.25
    """
    return anisotropic_scale(image, r, r, center=center, pad=pad, order=order,
                             preserve_mass=preserve_mass, channel_axis=channel_axis)


def stretch(image: Any, r: float, *, center: Any = None, pad: Pad = "auto", order: int = 1,
            preserve_mass: bool = False, channel_axis: int | None = None) -> np.ndarray:
    """Stretching ``(x, y) → (r x, y / r)`` about ``center`` (area-preserving, SPEC §2).

    Same as :func:`anisotropic_scale` with ``t = 1 / r``; see there for the parameters.

    Examples
    --------
    >>> f = embed(np.ones((4, 4)), pad=4)
    >>> g = stretch(f, 2.0, pad=0)
    >>> bool(np.isclose(g.sum(), f.sum()))
    True
    """
    r = check_scalar(r, "r", low=0.05, high=20.0)
    return anisotropic_scale(image, r, 1.0 / r, center=center, pad=pad, order=order,
                             preserve_mass=preserve_mass, channel_axis=channel_axis)


def rotate(image: Any, angle: float, *, center: Any = None, pad: Pad = "auto",
           order: int = 1, channel_axis: int | None = None) -> np.ndarray:
    """Rotate by ``angle`` radians, counter-clockwise as displayed (like skimage).

    In the image's coordinates (x right, y down) a content point ``p`` moves to
    ``R (p − c) + c`` with ``R = [[cos α, sin α], [−sin α, cos α]]``. Rotation preserves
    area, so the sum of the image is kept up to interpolation error.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    angle : float
        Angle in radians (any finite value).
    center : None, "origin" or (x, y)
        Fixed point (see :func:`anisotropic_scale`); None = the frame centre.
    pad : "auto" or int
        Zero border policy (module docstring). ``"auto"`` grows the frame symmetrically as
        needed for this angle; :func:`embed` with no size gives a frame safe for every angle.
    order : int
        Spline order 0–5 (1 = bilinear; higher orders are sharper but ring at edges).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The rotated image.

    Raises
    ------
    VeilError
        Non-finite angle, bad ``center`` / ``pad`` / ``order`` or image.

    References
    ----------
    .. [1] :func:`skimage.transform.rotate` (same direction convention, degrees there).

    Examples
    --------
    >>> f = np.zeros((5, 5)); f[2, 4] = 1.0          # right of the centre
    >>> g = rotate(f, np.pi / 2, pad=0)              # moves to above the centre
    >>> [int(v) for v in np.unravel_index(np.argmax(g), g.shape)]
    [0, 2]
    """
    angle = check_scalar(angle, "angle")
    pad = check_pad(pad)
    work, finish = prepare_frame(image, channel_axis)
    ca, sa = math.cos(angle), math.sin(angle)
    out = affine_warp(work, np.array([[ca, sa], [-sa, ca]]), center=center, pad=pad, order=order,
                      antialias=False)
    return finish(out)
