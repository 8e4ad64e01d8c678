"""Shared machinery of the degradations: layout, the zero background, affine resampling.

See the package notes of :mod:`veil.degrade` ("The zero background", "Colour").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import ndimage

from .._errors import VeilError
from .._validate import (
    as_float_image,
    channels_last,
    check_choice,
    check_int,
    check_scalar,
    restore_dtype,
)

#: A zero-border policy: ``"auto"`` or a number of pixels.
Pad = int | str


def prepare_frame(image: Any, channel_axis: int | None) -> tuple[np.ndarray, Callable[..., Any]]:
    """Validate; return a float64 ``(H, W, C)`` array and a function undoing the layout.

    With ``channel_axis`` a 3-D image is taken with its channels on that axis (``0`` for
    ``(C, H, W)``); the default ``-1`` refuses an array that looks channel-first
    (:func:`veil._validate.channels_last`).
    """
    if channel_axis is None:
        arr = as_float_image(image, "image", min_ndim=2, max_ndim=2)
        work = arr[..., None]

        def finish(out: np.ndarray) -> np.ndarray:
            return restore_dtype(out[..., 0], image)
    else:
        arr = as_float_image(image, "image", min_ndim=3, max_ndim=3)
        ax = check_int(channel_axis, "channel_axis", minimum=-3, maximum=2) % 3
        work = channels_last(arr, channel_axis)

        def finish(out: np.ndarray) -> np.ndarray:
            return restore_dtype(np.moveaxis(out, -1, ax), image)
    return np.ascontiguousarray(work, dtype=np.float64), finish


def support_box(work: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box ``(i0, i1, j0, j1)`` (inclusive) of the non-zero pixels, or None."""
    nz = np.any(work != 0, axis=-1)
    rows = np.flatnonzero(nz.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(nz.any(axis=0))
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def pad_sides(work: np.ndarray, top: int, bottom: int, left: int, right: int) -> np.ndarray:
    if top == bottom == left == right == 0:
        return work
    return np.pad(work, ((top, bottom), (left, right), (0, 0)))


def check_pad(pad: Any) -> Pad:
    if isinstance(pad, str):
        return check_choice(pad, "pad", ["auto"])
    return check_int(pad, "pad", minimum=0)


def grow_pad(work: np.ndarray, reach: int | tuple[int, int], pad: Pad) -> np.ndarray:
    """Pad so that a kernel of half-widths ``reach`` (rows, cols) keeps all the mass."""
    if pad != "auto":
        return pad_sides(work, pad, pad, pad, pad)  # type: ignore[arg-type]
    ry, rx = (reach, reach) if isinstance(reach, int) else reach
    box = support_box(work)
    if box is None:
        return work
    h, w = work.shape[:2]
    i0, i1, j0, j1 = box
    return pad_sides(work, max(0, ry - i0), max(0, ry - (h - 1 - i1)),
                     max(0, rx - j0), max(0, rx - (w - 1 - j1)))


def center_xy(center: Any) -> tuple[float, float] | None:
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


def affine_warp(work: np.ndarray, a: np.ndarray, *, center: Any, pad: Pad, order: int,
                shift: tuple[float, float] = (0.0, 0.0), antialias: bool = True) -> np.ndarray:
    """Map content point ``p`` (continuous x, y) to ``A (p − c) + c + shift``.

    ``a`` is the 2×2 forward matrix in (x, y) coordinates. The output frame is the (padded)
    input frame.
    """
    order = check_int(order, "order", minimum=0, maximum=5)
    h, w = work.shape[:2]
    c = center_xy(center)
    top = bottom = left = right = 0
    if pad != "auto":
        top = bottom = left = right = int(pad)
    else:
        box = support_box(work)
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
    work = pad_sides(work, top, bottom, left, right)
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


def rng_from_seed(seed: Any) -> np.random.Generator:
    """A Generator from ``seed`` (None, a Generator, or an integer >= 0)."""
    if seed is None or isinstance(seed, np.random.Generator):
        return np.random.default_rng(seed)
    return np.random.default_rng(check_int(seed, "seed", minimum=0))
