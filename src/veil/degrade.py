"""Controlled degradations for testing invariant descriptors (SPEC §2–§3).

Each degradation of the thesis's chapter 1 is a plain function with explicit parameters:
contrast change ``g = η f``; translation; uniform and anisotropic scaling; stretching;
rotation by any angle; Gaussian and pillbox blur (kernels symmetric about both diagonals);
convolution with any given kernel (e.g. an APSF from :mod:`veil.apsf`); additive Gaussian noise
(with ``seed=``); and composition (:func:`compose`, :class:`Degradation`).

The zero background
-------------------
Moments are sums over the *whole* object, so a degradation must not push part of the object
out of the frame. Every geometric function and every blur therefore takes ``pad``:

* ``pad="auto"`` (the default) adds just enough zero border that nothing leaves the frame:
  it finds the bounding box of the non-zero pixels, maps it through the transform (or grows it
  by the kernel's reach), and pads only where the existing zero margin is too small. An image
  already embedded in a large enough zero canvas (see :func:`embed`) keeps its shape, which is
  what a recognition experiment wants (every query in the same frame as the database);
* ``pad=<int>`` adds exactly that many zero pixels on every side first, without checks;
* ``pad=0`` keeps the frame as given: content that leaves it is lost.

Geometric transforms act about the centre of the (padded) frame unless ``center=`` says
otherwise; auto-padding about the frame centre is symmetric, so the content's centre stays
the frame's centre.

Resampling is :func:`scipy.ndimage.affine_transform` (spline ``order=1`` by default: no
ringing, no negative values, mass and centroid preserved to the accuracy of the grid) with a
Gaussian anti-aliasing prefilter of standard deviation ``(1/r − 1)/2`` per axis when shrinking
by ``r < 1`` (the rule of :func:`skimage.transform.rescale`).

Colour
------
Functions work on gray ``(H, W)`` images. With ``channel_axis=`` a colour image is degraded
channel by channel with the *same* geometric transform and kernel (and independent noise per
channel); the channel axis is kept where it was.

Dtype: integer input is converted to float in [0, 1] and converted back at the end (clipped
and rounded, SPEC §0); a contrast gain above one saturates uint8 images, so use float images
for experiments. Float input gives float64 output.

Warnings
--------
Interpolation is itself a small low-pass filter: a rotated or scaled image is also very
slightly blurred, and moment invariants that are exactly invariant in the continuous domain
change slightly on the grid (the invariance report measures this). Noise is added to every
pixel, the zero background included; far from the centroid it dominates high-order moments.

References
----------
.. [1] The thesis, chapter 1 (IEEE Trans. Image Processing, June 2008), §1.1 (degradation
       model ``g = η (f * h)`` after a geometric transform) and §1.5 (experiments).
.. [2] P. Virtanen et al., "SciPy 1.0", Nature Methods 17 (2020) — ``scipy.ndimage``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage, signal

from ._errors import VeilError
from ._validate import (
    as_float_image,
    check_bool,
    check_choice,
    check_int,
    check_scalar,
    restore_dtype,
)

__all__ = [
    "FUNCTIONS",
    "Degradation",
    "add_noise",
    "anisotropic_scale",
    "blur",
    "compose",
    "contrast",
    "embed",
    "gaussian_blur",
    "pillbox_blur",
    "pillbox_kernel",
    "rotate",
    "scale",
    "stretch",
    "translate",
]

Pad = int | str


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _prepare(image: Any, channel_axis: int | None) -> tuple[np.ndarray, Callable[..., Any]]:
    """Validate; return a float64 ``(H, W, C)`` array and a function undoing the layout."""
    if channel_axis is None:
        arr = as_float_image(image, "image", min_ndim=2, max_ndim=2)
        work = arr[..., None]

        def finish(out: np.ndarray) -> np.ndarray:
            return restore_dtype(out[..., 0], image)
    else:
        arr = as_float_image(image, "image", min_ndim=3, max_ndim=3)
        ax = check_int(channel_axis, "channel_axis", minimum=-3, maximum=2) % 3
        if ax == 0:
            raise VeilError("channel_axis=0 would leave no room for (H, W); use -1 or 2 for "
                            "channels-last images (or 0 only with shape (C, H, W) moved last)")
        work = np.moveaxis(arr, ax, -1)

        def finish(out: np.ndarray) -> np.ndarray:
            return restore_dtype(np.moveaxis(out, -1, ax), image)
    return np.ascontiguousarray(work, dtype=np.float64), finish


def _support(work: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box ``(i0, i1, j0, j1)`` (inclusive) of the non-zero pixels, or None."""
    nz = np.any(work != 0, axis=-1)
    rows = np.flatnonzero(nz.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(nz.any(axis=0))
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def _pad_sides(work: np.ndarray, top: int, bottom: int, left: int, right: int) -> np.ndarray:
    if top == bottom == left == right == 0:
        return work
    return np.pad(work, ((top, bottom), (left, right), (0, 0)))


def _check_pad(pad: Any) -> Pad:
    if isinstance(pad, str):
        return check_choice(pad, "pad", ["auto"])
    return check_int(pad, "pad", minimum=0)


def _grow_pad(work: np.ndarray, reach: int | tuple[int, int], pad: Pad) -> np.ndarray:
    """Pad so that a kernel of half-widths ``reach`` (rows, cols) keeps all the mass."""
    if pad != "auto":
        return _pad_sides(work, pad, pad, pad, pad)  # type: ignore[arg-type]
    ry, rx = (reach, reach) if isinstance(reach, int) else reach
    box = _support(work)
    if box is None:
        return work
    h, w = work.shape[:2]
    i0, i1, j0, j1 = box
    return _pad_sides(work, max(0, ry - i0), max(0, ry - (h - 1 - i1)),
                      max(0, rx - j0), max(0, rx - (w - 1 - j1)))


def _center_xy(center: Any, h: int, w: int) -> tuple[float, float] | None:
    """Continuous (x, y) of the transform centre; None = the frame centre."""
    if center is None:
        return None
    if isinstance(center, str):
        check_choice(center, "center", ["origin"])
        return 0.0, 0.0
    try:
        cx, cy = center
    except (TypeError, ValueError):
        raise VeilError(f"center must be None, 'origin' or an (x, y) pair, got {center!r}"
                        ) from None
    return check_scalar(cx, "center x"), check_scalar(cy, "center y")


def _affine(work: np.ndarray, a: np.ndarray, *, center: Any, pad: Pad, order: int,
            shift: tuple[float, float] = (0.0, 0.0), antialias: bool = True) -> np.ndarray:
    """Map content point ``p`` (continuous x, y) to ``A (p − c) + c + shift``.

    ``a`` is the 2×2 forward matrix in (x, y) coordinates. The output frame is the (padded)
    input frame.
    """
    order = check_int(order, "order", minimum=0, maximum=5)
    h, w = work.shape[:2]
    c = _center_xy(center, h, w)
    top = bottom = left = right = 0
    if pad != "auto":
        top = bottom = left = right = int(pad)
    else:
        box = _support(work)
        if box is not None:
            i0, i1, j0, j1 = box
            # continuous corners of the support, pushed through the transform
            cxy = np.array([w / 2.0, h / 2.0]) if c is None else np.asarray(c)
            xs = np.array([j0, j1 + 1.0, j0, j1 + 1.0])
            ys = np.array([i0, i0, i1 + 1.0, i1 + 1.0])
            p = a @ (np.stack([xs, ys]) - cxy[:, None]) + cxy[:, None]
            p += np.asarray(shift, dtype=float)[:, None]
            # one pixel of zero margin for the interpolation footprint, except where the
            # content already touched the frame and does not move further out
            lo_x, hi_x = min(j0, 1.0), max(j1 + 1.0, w - 1.0)
            lo_y, hi_y = min(i0, 1.0), max(i1 + 1.0, h - 1.0)
            # (content moving out gets that pixel; content staying put needs nothing)
            def need(over: float) -> int:
                return math.ceil(over) + 1 if over > 1e-9 else 0

            need_l, need_r = need(lo_x - p[0].min()), need(p[0].max() - hi_x)
            need_t, need_b = need(lo_y - p[1].min()), need(p[1].max() - hi_y)
            if c is None:  # symmetric: the frame centre stays the content's centre
                top = bottom = max(need_t, need_b)
                left = right = max(need_l, need_r)
            else:
                top, bottom, left, right = need_t, need_b, need_l, need_r
    work = _pad_sides(work, top, bottom, left, right)
    h, w = work.shape[:2]
    if c is None:
        cx, cy = w / 2.0, h / 2.0
    else:
        cx, cy = c[0] + left, c[1] + top

    # anti-aliasing: when the transform shrinks an axis, low-pass the input first
    if antialias:
        sx = float(np.hypot(a[0, 0], a[1, 0]))  # stretch of a unit x vector
        sy = float(np.hypot(a[0, 1], a[1, 1]))
        sig = (max(0.0, (1.0 / sy - 1.0) / 2.0), max(0.0, (1.0 / sx - 1.0) / 2.0))
        if max(sig) > 0:
            work = ndimage.gaussian_filter(work, sigma=(*sig, 0.0), mode="constant")

    # forward matrix in (row, col) index order; ndimage needs output -> input
    a_rc = np.array([[a[1, 1], a[1, 0]], [a[0, 1], a[0, 0]]])
    m = np.linalg.inv(a_rc)
    c_idx = np.array([cy - 0.5, cx - 0.5])
    t_rc = np.array([shift[1], shift[0]], dtype=float)
    offset = c_idx - m @ (c_idx + t_rc)
    out = np.empty_like(work)
    for k in range(work.shape[-1]):
        ndimage.affine_transform(work[..., k], m, offset=offset, order=order,
                                 mode="grid-constant", cval=0.0, output=out[..., k], prefilter=True)
    return out


# --------------------------------------------------------------------------------------------
# radiometric
# --------------------------------------------------------------------------------------------
def contrast(image: Any, eta: float, *, channel_axis: int | None = None) -> np.ndarray:
    """Global contrast change ``g = η f`` (thesis §1.1, SPEC §2).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    eta : float
        Gain, ``0 < η ≤ 1e6``.
    channel_axis : int, optional
        Channel axis of a colour image; every channel gets the same gain.

    Returns
    -------
    ndarray
        ``η · image``, in the input's dtype family (integers clip at their maximum).

    Raises
    ------
    VeilError
        ``eta`` not in ``(0, 1e6]`` or a bad image.

    Examples
    --------
    >>> contrast(np.ones((2, 2)), 0.5)
    array([[0.5, 0.5],
           [0.5, 0.5]])
    """
    eta = check_scalar(eta, "eta", low=0.0, high=1e6, low_open=True)
    work, finish = _prepare(image, channel_axis)
    return finish(work * eta)


# --------------------------------------------------------------------------------------------
# geometric
# --------------------------------------------------------------------------------------------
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
    work, finish = _prepare(image, channel_axis)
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
        return finish(_pad_sides(work, top, hh - h - top, left, ww - w - left))
    if pad is None:
        diag = math.hypot(h, w)
        py = math.ceil((diag - h) / 2.0) + 1
        px = math.ceil((diag - w) / 2.0) + 1
        return finish(_pad_sides(work, py, py, px, px))
    p = check_int(pad, "pad", minimum=0)
    return finish(_pad_sides(work, p, p, p, p))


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
    pad = _check_pad(pad)
    order = check_int(order, "order", minimum=0, maximum=5)
    work, finish = _prepare(image, channel_axis)
    fy, fx = math.ceil(abs(dy)), math.ceil(abs(dx))
    if pad == "auto":
        box = _support(work)
        if box is None:
            return finish(work)
        h, w = work.shape[:2]
        i0, i1, j0, j1 = box
        work = _pad_sides(work, max(0, fy - i0) if dy < 0 else 0,
                          max(0, fy - (h - 1 - i1)) if dy > 0 else 0,
                          max(0, fx - j0) if dx < 0 else 0,
                          max(0, fx - (w - 1 - j1)) if dx > 0 else 0)
    else:
        work = _pad_sides(work, pad, pad, pad, pad)  # type: ignore[arg-type]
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
    pad = _check_pad(pad)
    work, finish = _prepare(image, channel_axis)
    out = _affine(work, np.diag([r, t]), center=center, pad=pad, order=order)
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
    pad = _check_pad(pad)
    work, finish = _prepare(image, channel_axis)
    ca, sa = math.cos(angle), math.sin(angle)
    out = _affine(work, np.array([[ca, sa], [-sa, ca]]), center=center, pad=pad, order=order,
                  antialias=False)
    return finish(out)


# --------------------------------------------------------------------------------------------
# blur
# --------------------------------------------------------------------------------------------
def _rng(seed: Any) -> np.random.Generator:
    """A Generator from ``seed`` (None, a Generator, or an integer >= 0)."""
    if seed is None or isinstance(seed, np.random.Generator):
        return np.random.default_rng(seed)
    return np.random.default_rng(check_int(seed, "seed", minimum=0))


def blur(image: Any, kernel: Any, *, pad: Pad = "auto",
         channel_axis: int | None = None) -> np.ndarray:
    """Convolve with a given kernel, zero outside the frame (e.g. an APSF kernel).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``; the kernel is applied to every
        channel).
    kernel : array_like
        2-D kernel with odd sides (its centre pixel is the origin); it is used as given (not
        normalized: normalize it yourself if the mass must be kept).
    pad : "auto" or int
        Zero border policy; ``"auto"`` pads by the kernel's half-width where the zero margin
        is smaller, so the whole blurred object stays in the frame.
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        ``image * kernel`` (FFT convolution, :func:`scipy.signal.fftconvolve`).

    Raises
    ------
    VeilError
        A kernel that is not 2-D with odd sides, non-finite, or a bad image / ``pad``.

    Warnings
    --------
    The invariants k, P, B are only *approximately* blur invariant (SPEC §2 honesty note); the
    blur invariants of Flusser & Suk and E1 need a centrosymmetric kernel.

    Examples
    --------
    >>> f = embed(np.ones((1, 1)), pad=2)
    >>> g = blur(f, np.full((3, 3), 1 / 9), pad=0)
    >>> round(float(g.sum()), 12)
    1.0
    """
    k = as_float_image(kernel, "kernel", min_ndim=2, max_ndim=2)
    if k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        raise VeilError(f"kernel must have odd sides so that its centre is a pixel, "
                        f"got shape {k.shape}")
    pad = _check_pad(pad)
    work, finish = _prepare(image, channel_axis)
    work = _grow_pad(work, (k.shape[0] // 2, k.shape[1] // 2), pad)
    if k.size == 1:
        return finish(work * k[0, 0])
    out = signal.fftconvolve(work, k[..., None], mode="same", axes=(0, 1))
    return finish(out)


def gaussian_blur(image: Any, sigma: float, *, truncate: float = 4.0, pad: Pad = "auto",
                  channel_axis: int | None = None) -> np.ndarray:
    """Isotropic Gaussian blur of standard deviation ``sigma`` pixels.

    The Gaussian is symmetric about both diagonals (SPEC §2), normalized to sum 1, and
    truncated at ``truncate · sigma`` (:func:`scipy.ndimage.gaussian_filter`, zero outside the
    frame).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    sigma : float
        Standard deviation in pixels, ``[0, 500]`` (0 returns the image).
    truncate : float
        Kernel half-width in units of ``sigma``, ``[1, 10]``.
    pad : "auto" or int
        Zero border policy (module docstring).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The blurred image; with enough zero border its sum equals the input's.

    Raises
    ------
    VeilError
        ``sigma`` or ``truncate`` out of range, bad image or ``pad``.

    Examples
    --------
    >>> f = embed(np.ones((3, 3)), pad=10)
    >>> g = gaussian_blur(f, 1.5)
    >>> round(float(g.sum()), 10), g.shape
    (9.0, (23, 23))
    """
    sigma = check_scalar(sigma, "sigma", low=0.0, high=500.0)
    truncate = check_scalar(truncate, "truncate", low=1.0, high=10.0)
    pad = _check_pad(pad)
    work, finish = _prepare(image, channel_axis)
    if sigma == 0:
        return finish(work)
    work = _grow_pad(work, int(truncate * sigma + 0.5) + 1, pad)
    out = ndimage.gaussian_filter(work, sigma=(sigma, sigma, 0.0), truncate=truncate,
                                  mode="constant", cval=0.0)
    return finish(out)


def pillbox_kernel(radius: float, *, oversample: int | None = None) -> np.ndarray:
    """Pixel-area integrated disk of ``radius`` pixels, normalized to sum 1.

    Each kernel pixel holds the fraction of its unit square covered by the disk centred on the
    centre pixel's centre, estimated on an ``oversample × oversample`` sub-grid (error of a
    boundary pixel about ``1 / oversample``; the kernel stays exactly symmetric about both
    diagonals because the sub-grid is).

    Parameters
    ----------
    radius : float
        Disk radius in pixels, ``(0, 200]``.
    oversample : int, optional
        Sub-samples per pixel side (default: 64 for small disks, fewer for large ones,
        at least 8).

    Returns
    -------
    ndarray
        Square kernel of odd side ``2 ⌈radius⌉ + 1``.

    Raises
    ------
    VeilError
        ``radius`` or ``oversample`` out of range.

    Examples
    --------
    >>> k = pillbox_kernel(1.0)
    >>> k.shape, bool(np.allclose(k, k.T)), round(float(k.sum()), 12)
    ((3, 3), True, 1.0)
    """
    radius = check_scalar(radius, "radius", low=0.0, high=200.0, low_open=True)
    half = max(1, math.ceil(radius))
    side = 2 * half + 1
    if oversample is None:
        oversample = max(8, min(64, 2048 // side))
    s = check_int(oversample, "oversample", minimum=1, maximum=256)
    # sub-sample centres, symmetric about 0
    u = (np.arange(side * s) + 0.5) / s - side / 2.0
    inside = (u[:, None] ** 2 + u[None, :] ** 2) <= radius**2
    k = inside.reshape(side, s, side, s).sum(axis=(1, 3)).astype(np.float64)
    if k.sum() == 0:  # a disk smaller than the sub-grid: a delta
        k[half, half] = 1.0
    return k / k.sum()


def pillbox_blur(image: Any, radius: float, *, pad: Pad = "auto",
                 channel_axis: int | None = None) -> np.ndarray:
    """Uniform-disk (defocus) blur of ``radius`` pixels (kernel: :func:`pillbox_kernel`).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``).
    radius : float
        Disk radius in pixels, ``(0, 200]``.
    pad : "auto" or int
        Zero border policy (module docstring).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The blurred image (mass kept when the zero border suffices).

    Raises
    ------
    VeilError
        ``radius`` out of range, bad image or ``pad``.

    Examples
    --------
    >>> f = embed(np.ones((3, 3)), pad=4)
    >>> round(float(pillbox_blur(f, 2.5).sum()), 10)
    9.0
    """
    return blur(image, pillbox_kernel(radius), pad=pad, channel_axis=channel_axis)


# --------------------------------------------------------------------------------------------
# noise
# --------------------------------------------------------------------------------------------
def add_noise(image: Any, sigma: float | None = None, *, snr_db: float | None = None,
              seed: int | np.random.Generator | None = None, clip: bool = False,
              where: Any = None, channel_axis: int | None = None) -> np.ndarray:
    """Add white Gaussian noise of standard deviation ``sigma`` (or at ``snr_db``).

    Parameters
    ----------
    image : array_like
        ``(H, W)`` gray image (or colour with ``channel_axis``; independent noise per channel).
    sigma : float, optional
        Noise standard deviation in image units (``[0, 1]`` scale for integer images; the
        thesis's σ = 3.18 grey levels is ``3.18 / 255 ≈ 0.0125``), ``[0, 1e6]``.
    snr_db : float, optional
        Instead of ``sigma``: signal-to-noise ratio ``10 log10(mean(f²) / σ²)`` in decibels,
        ``[-60, 200]``, with ``mean(f²)`` over every pixel of the array as given (so a large
        zero background lowers the signal power; compute before embedding if that matters).
    seed : int or numpy.random.Generator, optional
        Random seed or generator (results are reproducible for a given seed).
    clip : bool
        Clip negative results to 0 (the noise is otherwise zero-mean and unclipped).
    where : array_like of bool, optional
        ``(H, W)`` mask of the pixels that get noise (default: all). Use it to model a sensor
        that covers only the image frame, not the zero background an image is embedded in
        (the SNR's signal power is then taken over the masked pixels).
    channel_axis : int, optional
        Channel axis of a colour image.

    Returns
    -------
    ndarray
        The noisy image (integer input comes back clipped and rounded).

    Raises
    ------
    VeilError
        Neither or both of ``sigma`` / ``snr_db``, out of range, or ``snr_db`` on an all-zero
        image.

    Warnings
    --------
    The noise covers the zero background too: with moments of high order, far-away noisy
    background pixels carry large weights, which is the main reason moment invariants degrade
    under noise.

    Examples
    --------
    >>> g = add_noise(np.zeros((100, 100)), 0.1, seed=0)
    >>> round(float(g.std()), 1)
    0.1
    """
    if (sigma is None) == (snr_db is None):
        raise VeilError("give exactly one of sigma or snr_db")
    work, finish = _prepare(image, channel_axis)
    mask = None
    if where is not None:
        mask = np.asarray(where)
        if mask.dtype != bool or mask.shape != work.shape[:2]:
            raise VeilError(f"where must be a boolean mask of shape {work.shape[:2]}, got "
                            f"{mask.dtype} {mask.shape}")
        if not mask.any():
            raise VeilError("where selects no pixel; give a mask with at least one True")
    if sigma is not None:
        s = check_scalar(sigma, "sigma", low=0.0, high=1e6)
    else:
        snr = check_scalar(snr_db, "snr_db", low=-60.0, high=200.0)
        power = float(np.mean(work**2 if mask is None else work[mask] ** 2))
        if power == 0:
            raise VeilError("snr_db needs a non-zero image (its mean power is 0); "
                            "give sigma instead")
        s = math.sqrt(power / 10.0 ** (snr / 10.0))
    rng = _rng(seed)
    noise = rng.normal(0.0, s, size=work.shape) if s > 0 else np.zeros_like(work)
    if mask is not None:
        noise *= mask[..., None]
    out = work + noise
    if check_bool(clip, "clip"):
        np.maximum(out, 0.0, out=out)
    return finish(out)


# --------------------------------------------------------------------------------------------
# composition
# --------------------------------------------------------------------------------------------
#: Degradations by name, for :class:`Degradation` and the CLI.
FUNCTIONS: dict[str, Callable[..., np.ndarray]] = {
    "contrast": contrast,
    "translate": translate,
    "scale": scale,
    "anisotropic_scale": anisotropic_scale,
    "stretch": stretch,
    "rotate": rotate,
    "gaussian_blur": gaussian_blur,
    "pillbox_blur": pillbox_blur,
    "blur": blur,
    "add_noise": add_noise,
    "embed": embed,
}


@dataclass(frozen=True)
class Degradation:
    """One degradation step: a function of :data:`FUNCTIONS` by name, and its parameters.

    Parameters
    ----------
    kind : str
        A key of :data:`FUNCTIONS` (``"rotate"``, ``"gaussian_blur"``, ...).
    params : mapping
        Keyword arguments of that function (without the image).

    Examples
    --------
    >>> d = Degradation("contrast", {"eta": 2.0})
    >>> d.apply(np.ones((1, 2)))
    array([[2., 2.]])
    """

    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice(self.kind, "kind", FUNCTIONS)
        if not isinstance(self.params, Mapping):
            raise VeilError(f"params must be a mapping of keyword arguments, "
                            f"got {type(self.params).__name__}")
        sig = inspect.signature(FUNCTIONS[self.kind])
        names = [p for p in sig.parameters if p != "image"]
        for key in self.params:
            if key not in names:
                raise VeilError(f"{self.kind} has no parameter {key!r}; accepted: "
                                + ", ".join(names))

    def apply(self, image: Any, *, seed: int | np.random.Generator | None = None
              ) -> np.ndarray:
        """Apply to ``image``; ``seed`` is used by random steps without their own seed."""
        kwargs = dict(self.params)
        if "seed" in inspect.signature(FUNCTIONS[self.kind]).parameters:
            kwargs.setdefault("seed", seed)
        return FUNCTIONS[self.kind](image, **kwargs)


Step = Degradation | tuple[Callable[..., np.ndarray] | str, Mapping[str, Any]]


def compose(image: Any, steps: Sequence[Step], *,
            seed: int | np.random.Generator | None = None) -> np.ndarray:
    """Apply degradations one after another.

    Parameters
    ----------
    image : array_like
        The input image.
    steps : sequence
        Each a :class:`Degradation`, or a pair ``(function_or_name, kwargs)``.
    seed : int or numpy.random.Generator, optional
        Seeds every random step that has no ``seed`` of its own (each gets an independent
        stream drawn from this one, so the whole chain is reproducible).

    Returns
    -------
    ndarray
        The degraded image.

    Raises
    ------
    VeilError
        A malformed step, an unknown name, or an error of a step.

    Examples
    --------
    >>> f = embed(np.ones((8, 8)), pad=8)
    >>> g = compose(f, [("contrast", {"eta": 2.0}), (gaussian_blur, {"sigma": 1.0}),
    ...                 ("add_noise", {"sigma": 0.01})], seed=1)
    >>> g.shape
    (24, 24)
    """
    if isinstance(steps, (Degradation, str)) or not isinstance(steps, Sequence):
        raise VeilError("steps must be a list of Degradation objects or (function, kwargs) "
                        "pairs")
    rng = _rng(seed)
    out = image
    for i, step in enumerate(steps):
        if isinstance(step, Degradation):
            out = step.apply(out, seed=int(rng.integers(2**63)))
            continue
        try:
            fn, kwargs = step
        except (TypeError, ValueError):
            raise VeilError(f"steps[{i}] must be a Degradation or a (function, kwargs) pair, "
                            f"got {step!r}") from None
        if isinstance(fn, str):
            fn = FUNCTIONS[check_choice(fn, f"steps[{i}] name", FUNCTIONS)]
        if not callable(fn) or not isinstance(kwargs, Mapping):
            raise VeilError(f"steps[{i}] must be (callable or name, dict of kwargs)")
        kw = dict(kwargs)
        try:
            takes_seed = "seed" in inspect.signature(fn).parameters
        except (TypeError, ValueError):
            takes_seed = False
        if takes_seed:
            kw.setdefault("seed", int(rng.integers(2**63)))
        out = fn(out, **kw)
    return np.asarray(out)
