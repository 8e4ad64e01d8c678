"""Checks of depth maps and camera intrinsics shared by the media renderers and restoration.

A private leaf: imports only NumPy, ``_validate`` and ``_errors``. The physics built on them
(the distance along the ray, the depth layers) is public in :mod:`veil.media`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

__all__ = ["check_camera", "check_depth"]


def check_camera(camera: Any) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` in pixels from a 4-sequence or a :class:`veil.data.Camera`."""
    try:
        vals = tuple(float(v) for v in camera)
    except (TypeError, ValueError):
        raise VeilError("camera must be (fx, fy, cx, cy) in pixels (or veil.data.Camera), "
                        f"got {camera!r}") from None
    if len(vals) != 4:
        raise VeilError(f"camera must be (fx, fy, cx, cy), got {len(vals)} values")
    fx = _validate.check_scalar(vals[0], "camera fx", low=0.0, low_open=True)
    fy = _validate.check_scalar(vals[1], "camera fy", low=0.0, low_open=True)
    cx = _validate.check_scalar(vals[2], "camera cx")
    cy = _validate.check_scalar(vals[3], "camera cy")
    return fx, fy, cx, cy


def check_depth(depth: Any, shape: tuple[int, int], name: str = "depth") -> np.ndarray | float:
    """z-depth in metres: a scalar or an (H, W) map; NaN / +inf mean infinitely far."""
    if isinstance(depth, (str, bytes)) or depth is None:
        raise VeilError(f"{name} must be a number or an (H, W) array of metres, got {depth!r}")
    arr = np.asarray(depth)
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be numeric (metres), got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim == 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (0, 2) or (arr.ndim == 2 and arr.shape != shape):
        raise VeilError(f"{name} must be a scalar or have the image's shape {shape}, "
                        f"got shape {arr.shape}")
    if arr.size == 0:
        raise VeilError(f"{name} is empty")
    if np.any(arr < 0):  # -inf included
        raise VeilError(f"{name} has negative values (min {np.nanmin(arr):g}); depth is a "
                        "distance in metres, >= 0 (use inf or NaN for sky)")
    if arr.ndim == 0:
        return float("inf") if np.isnan(arr) else float(arr)
    # arr is this call's own copy (astype above): NaN (sky) becomes inf in place
    np.copyto(arr, np.inf, where=np.isnan(arr))
    return arr
