"""Bundled images with depth, and synthetic depth maps (SPEC §5.1).

Everything here loads from scikit-image's bundled data, without a download:

- :func:`motorcycle` — the Middlebury 2014 "Motorcycle" left view with a **metric** depth
  map derived from its ground-truth disparity; :data:`MOTORCYCLE_CAMERA` its intrinsics.
- :func:`ground_plane_depth`, :func:`ramp_depth` — synthetic depth maps for images that have
  none (a flat ground seen from a camera at a height; a linear ramp).
- :func:`images` — the bundled scikit-image images, by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._errors import VeilError
from ._validate import check_choice, check_int, check_scalar

__all__ = [
    "IMAGE_NAMES",
    "MOTORCYCLE_CAMERA",
    "Camera",
    "camera_intrinsics",
    "ground_plane_depth",
    "images",
    "motorcycle",
    "ramp_depth",
]


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics in pixels (OpenCV convention: pixel centres at integer u, v).

    ``fx``, ``fy`` focal lengths, ``cx``, ``cy`` principal point (u = column, v = row).
    Iterating gives ``(fx, fy, cx, cy)``, the form :func:`veil.simulate.medium` accepts.
    """

    fx: float
    fy: float
    cx: float
    cy: float

    def __iter__(self):  # tuple-like unpacking: fx, fy, cx, cy = camera
        return iter((self.fx, self.fy, self.cx, self.cy))


# Middlebury 2014 Motorcycle, down-sampled by 4 as in skimage.data.stereo_motorcycle
# (values from that function's docstring, which quotes the dataset's calib.txt / 4).
_MOTO_F = 994.978  # px
_MOTO_B = 0.193001  # m
_MOTO_DOFFS = 31.086  # px, x-difference of the two principal points
MOTORCYCLE_CAMERA = Camera(fx=_MOTO_F, fy=_MOTO_F, cx=311.193, cy=254.877)


def camera_intrinsics(name: str = "motorcycle") -> Camera:
    """Intrinsics of a bundled image with depth.

    Parameters
    ----------
    name : {"motorcycle"}
        The bundled image.

    Returns
    -------
    Camera
        ``fx, fy, cx, cy`` in pixels.

    Raises
    ------
    VeilError
        Unknown name.

    Examples
    --------
    >>> from veil.data import camera_intrinsics
    >>> tuple(camera_intrinsics("motorcycle"))
    (994.978, 994.978, 311.193, 254.877)
    """
    check_choice(name, "name", ["motorcycle"])
    return MOTORCYCLE_CAMERA


def motorcycle(*, as_float: bool = False, fill_invalid: bool = False
               ) -> tuple[np.ndarray, np.ndarray]:
    """The Middlebury 2014 Motorcycle image and its metric depth map (metres).

    Depth from disparity, ``Z = f·B / (d + doffs)`` with f = 994.978 px, B = 0.193001 m,
    doffs = 31.086 px (SPEC §5.1) — 2.1 m to 5.0 m over the valid pixels.

    Parameters
    ----------
    as_float : bool, default False
        Return the image as float64 in [0, 1] instead of uint8.
    fill_invalid : bool, default False
        About 7 % of the pixels have no ground-truth disparity (``+inf`` in scikit-image's
        array: occlusions and unmatched regions, not sky). By default their depth is
        ``+inf``, which :func:`veil.simulate.medium` treats as infinitely far (the ambient
        colour shows there). ``True`` fills each with the depth of its nearest valid pixel
        (a Euclidean distance transform), which is closer to the real scene.

    Returns
    -------
    image : (500, 741, 3) ndarray
        The left view, uint8 (or float64 with ``as_float``).
    depth : (500, 741) ndarray of float64
        z-depth in metres (distance along the optical axis, not along the ray; pass
        :data:`MOTORCYCLE_CAMERA` as ``camera`` to get the ray length).

    References
    ----------
    D. Scharstein et al., "High-resolution stereo datasets with subpixel-accurate ground
    truth", GCPR 2014.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.data import motorcycle
    >>> image, depth = motorcycle()
    >>> image.shape, depth.shape
    ((500, 741, 3), (500, 741))
    >>> finite = depth[np.isfinite(depth)]
    >>> round(float(finite.min()), 2), round(float(finite.max()), 2)
    (2.11, 5.01)
    """
    from scipy import ndimage
    from skimage import data as skdata

    for flag, value in (("as_float", as_float), ("fill_invalid", fill_invalid)):
        if not isinstance(value, (bool, np.bool_)):
            raise VeilError(f"{flag} must be True or False, got {value!r}")
    left, _right, disp = skdata.stereo_motorcycle()
    disp = np.asarray(disp, dtype=np.float64)
    valid = np.isfinite(disp)  # scikit-image marks missing ground truth with +inf (or NaN)
    depth = np.full(disp.shape, np.inf)
    depth[valid] = _MOTO_F * _MOTO_B / (disp[valid] + _MOTO_DOFFS)
    if fill_invalid:
        _, (ii, jj) = ndimage.distance_transform_edt(~valid, return_indices=True)
        depth = depth[ii, jj]
    image = left.astype(np.float64) / 255.0 if as_float else left
    return image, depth


def _shape2(shape: Any) -> tuple[int, int]:
    try:
        dims = tuple(shape)
    except TypeError:
        raise VeilError(f"shape must be (H, W) or (H, W, C), got {shape!r}") from None
    if len(dims) not in (2, 3):
        raise VeilError(f"shape must be (H, W) or (H, W, C), got {shape!r}")
    return (check_int(dims[0], "shape[0]", minimum=1), check_int(dims[1], "shape[1]", minimum=1))


def ramp_depth(shape: Any, near: float, far: float, *, axis: int = 0) -> np.ndarray:
    """A depth map that grows linearly from ``near`` to ``far`` (metres).

    Parameters
    ----------
    shape : (H, W) or (H, W, C)
        Image shape (a channel axis is ignored).
    near, far : float
        Depth at the first and last row (``axis=0``; bottom-up scenes use ``near`` at the
        bottom: pass them swapped) or column (``axis=1``), metres, ``0 < near``, ``far > 0``.
    axis : {0, 1}
        0: the depth varies with the row; 1: with the column.

    Returns
    -------
    (H, W) ndarray of float64

    Examples
    --------
    >>> from veil.data import ramp_depth
    >>> ramp_depth((3, 2), 1.0, 3.0)
    array([[1., 1.],
           [2., 2.],
           [3., 3.]])
    """
    h, w = _shape2(shape)
    near = check_scalar(near, "near", low=0.0, low_open=True)
    far = check_scalar(far, "far", low=0.0, low_open=True)
    if axis not in (0, 1):
        raise VeilError(f"axis={axis!r} is not accepted; choose 0 (rows) or 1 (columns)")
    n = h if axis == 0 else w
    line = np.linspace(near, far, n)
    return np.broadcast_to(line[:, None] if axis == 0 else line[None, :], (h, w)).copy()


def ground_plane_depth(shape: Any, *, horizon: float = 0.4, camera_height: float = 1.5,
                       vertical_fov: float = math.pi / 4,
                       max_depth: float = np.inf) -> np.ndarray:
    """Depth of a flat ground seen by a level pinhole camera; sky above the horizon.

    A row at ``v`` pixels below the horizon row looks down by ``atan(v / f)``, with
    ``f = (H / 2) / tan(vertical_fov / 2)``; the ground point it sees is at z-depth
    ``Z = camera_height · f / v``. Rows at or above the horizon see the sky: ``+inf`` (or
    ``max_depth``).

    Parameters
    ----------
    shape : (H, W) or (H, W, C)
    horizon : float, default 0.4
        Horizon row as a fraction of the height, in [0, 1) (0 = top row).
    camera_height : float, default 1.5
        Camera height above the ground, metres (> 0).
    vertical_fov : float, default 45° (in radians)
        Vertical field of view, in (0, π).
    max_depth : float, default inf
        Clip the depth (metres, > 0); ``inf`` leaves the sky infinitely far.

    Returns
    -------
    (H, W) ndarray of float64
        z-depth in metres, constant along each row.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.data import ground_plane_depth
    >>> d = ground_plane_depth((100, 4), horizon=0.5)
    >>> bool(np.isinf(d[:50]).all()), bool(np.all(np.diff(d[51:, 0]) < 0))
    (True, True)
    """
    h, w = _shape2(shape)
    horizon = check_scalar(horizon, "horizon", low=0.0, high=1.0, high_open=True)
    camera_height = check_scalar(camera_height, "camera_height", low=0.0, low_open=True)
    vertical_fov = check_scalar(vertical_fov, "vertical_fov", low=0.0, high=np.pi,
                                low_open=True, high_open=True)
    if not (isinstance(max_depth, (int, float, np.floating)) and max_depth > 0):
        raise VeilError(f"max_depth must be a positive number (inf allowed), got {max_depth!r}")
    f = (h / 2.0) / np.tan(vertical_fov / 2.0)
    v = (np.arange(h) + 0.5) - horizon * h  # rows below the horizon, pixel centres
    with np.errstate(divide="ignore"):
        z = np.where(v > 0, camera_height * f / np.where(v > 0, v, 1.0), np.inf)
    z = np.minimum(z, float(max_depth))
    return np.broadcast_to(z[:, None], (h, w)).copy()


IMAGE_NAMES: tuple[str, ...] = (
    "camera", "moon", "coins", "astronaut", "coffee", "chelsea", "rocket", "page", "text",
    "clock", "brick", "grass", "gravel", "cell", "hubble_deep_field", "immunohistochemistry",
    "cat", "colorwheel", "microaneurysms", "checkerboard", "shepp_logan_phantom",
)


def images(names: Any = None) -> dict[str, np.ndarray]:
    """Bundled scikit-image images that load without a download, by name.

    Parameters
    ----------
    names : sequence of str, optional
        A subset of :data:`IMAGE_NAMES` (all by default).

    Returns
    -------
    dict
        name → the array scikit-image returns (uint8 gray or RGB; ``shepp_logan_phantom``
        is float64).

    Raises
    ------
    VeilError
        An unknown name.

    Examples
    --------
    >>> from veil.data import images
    >>> images(["camera", "coffee"])["coffee"].shape
    (400, 600, 3)
    """
    from skimage import data as skdata

    if names is None:
        names = IMAGE_NAMES
    elif isinstance(names, str):
        names = [names]
    elif not isinstance(names, (list, tuple)):
        raise VeilError(f"names must be a name or a list of names from {IMAGE_NAMES}, "
                        f"got {names!r}")
    out = {}
    for n in names:
        check_choice(n, "names entry", IMAGE_NAMES)
        out[n] = np.asarray(getattr(skdata, n)())
    return out
