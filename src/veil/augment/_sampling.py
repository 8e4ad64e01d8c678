"""Parameter ranges and the synthetic depth of the augmentation presets."""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _validate
from .. import media as _media
from .._errors import VeilError

#: Horizontal field of view assumed by the transforms (radians): the pixel angle of an
#: image W pixels wide is ``fov / W`` (:func:`veil.media.default_pixel_angle`).
DEFAULT_FOV = _media.DEFAULT_FOV

#: Validation bounds of the common kinds of range.
POSITIVE = {"low": 0.0, "low_open": True}
UNIT_OPEN = {"low": 0.0, "high": 1.0, "low_open": True, "high_open": True}


# --------------------------------------------------------------------------------------------
# parameter ranges
# --------------------------------------------------------------------------------------------

def check_range(value: Any, name: str, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, high_open: bool = False) -> tuple[float, float]:
    """A float or a ``(lo, hi)`` pair as a validated ``(lo, hi)`` tuple."""
    if isinstance(value, (numbers.Real, np.generic)) and not isinstance(value, bool):
        v = _validate.check_scalar(value, name, low=low, high=high, low_open=low_open,
                                   high_open=high_open)
        return (v, v)
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise VeilError(f"{name} must be a number or a (low, high) pair, got {value!r}") from None
    lo = _validate.check_scalar(lo, f"{name}[0]", low=low, high=high, low_open=low_open,
                                high_open=high_open)
    hi = _validate.check_scalar(hi, f"{name}[1]", low=low, high=high, low_open=low_open,
                                high_open=high_open)
    if hi < lo:
        raise VeilError(f"{name}=({lo:g}, {hi:g}) has low > high; give (low, high)")
    return (lo, hi)


def sample_range(rng: np.random.Generator, bounds: tuple[float, float], *,
                 log: bool = False) -> float:
    """Draw one value from ``bounds = (lo, hi)``: uniform, or log-uniform when ``log``.

    Scale parameters (visibility, distances, optical thickness) are drawn log-uniformly —
    equal probability per factor, so ``(20, 200)`` m gives as many fogs between 20 and 63 m
    as between 63 and 200 m — and the others uniformly. A degenerate range ``lo == hi``
    returns ``lo`` but still consumes one draw, so that the random stream of a pipeline does
    not depend on which ranges happen to be fixed. A log-uniform draw needs ``lo > 0``; a range
    that starts at or below 0 (e.g. a distance ``(0, 10)``) is drawn uniformly instead.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.augment import sample_range
    >>> rng = np.random.default_rng(0)
    >>> v = sample_range(rng, (20.0, 200.0), log=True)
    >>> 20.0 <= v <= 200.0
    True
    >>> sample_range(rng, (3.0, 3.0))
    3.0
    """
    if not isinstance(rng, np.random.Generator):
        raise VeilError(f"rng must be a numpy.random.Generator, got {rng!r}")
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise VeilError(f"bounds must be a (low, high) pair, got {bounds!r}") from None
    lo = _validate.check_scalar(lo, "bounds[0]")
    hi = _validate.check_scalar(hi, "bounds[1]", low=lo)
    u = float(rng.random())
    if lo == hi:
        return float(lo)
    if log and lo > 0:
        return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
    return float(lo + u * (hi - lo))


# --------------------------------------------------------------------------------------------
# synthetic depth
# --------------------------------------------------------------------------------------------

def synthetic_depth(shape: tuple[int, ...]) -> np.ndarray:
    """The depth used when a transform gets no ``depth`` target and no ``distance=``.

    :func:`veil.data.ground_plane_depth` with its defaults: a flat ground seen by a level
    pinhole camera 1.5 m high with a 45° vertical field of view, horizon at 40 % of the
    height, sky (``inf``: pure ambient light) above it. The depth is the z-depth in metres,
    constant along each row, so that fog thickens towards the horizon as on a road.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` or ``(H, W, C)``.

    Returns
    -------
    (H, W) ndarray of float64

    Warnings
    --------
    This is the geometry of a road or a street, not of an arbitrary photograph: for indoor
    scenes, close-ups or aerial views pass a real depth map (e.g. from a monocular depth
    network) as the ``depth`` target, or a scalar ``distance=``.

    Examples
    --------
    >>> from veil.augment import synthetic_depth
    >>> d = synthetic_depth((10, 3))
    >>> bool(np.isinf(d[:4]).all()), bool(d[5, 0] > d[9, 0] > 0)
    (True, True)
    """

    if isinstance(shape, (str, bytes)) or not isinstance(shape, Sequence) or len(shape) < 2:
        raise VeilError(f"shape must be (H, W) or (H, W, C), got {shape!r}")
    h = _validate.check_int(shape[0], "shape[0]", minimum=1)
    w = _validate.check_int(shape[1], "shape[1]", minimum=1)
    return synthetic_column(h, w).repeat(w, axis=1)


@functools.lru_cache(maxsize=8)
def synthetic_column(H: int, W: int) -> np.ndarray:
    # The ground-plane depth is constant along rows: the transforms pass this (H, 1) column
    # (cached, read-only) so that the renderer skips per-pixel work.
    from ..data import ground_plane_depth

    col = np.ascontiguousarray(ground_plane_depth((H, W))[:, :1])
    col.setflags(write=False)
    return col

