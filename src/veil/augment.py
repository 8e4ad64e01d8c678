"""Physically based augmentations for training pipelines (albumentations conventions).

Each transform draws the parameters of a participating medium per call from ranges, renders
the medium with :mod:`veil.simulate` (multiple-scattering spread + ambient light, SPEC §4–§5)
and returns the dictionary of targets, in the calling convention of albumentations::

    >>> import numpy as np
    >>> import veil.augment
    >>> fog = veil.augment.Fog(visibility=(20, 200), p=1.0, seed=0)
    >>> image = np.full((48, 64, 3), 90, np.uint8)
    >>> mask = np.zeros((48, 64), np.uint8)
    >>> out = fog(image=image, mask=mask, bboxes=[(0.1, 0.2, 0.5, 0.6)])
    >>> out["image"].dtype, out["image"].shape, out["mask"] is mask
    (dtype('uint8'), (48, 64, 3), True)

Masks, bounding boxes, keypoints and any other target are returned unchanged: a medium changes
radiance, not geometry. The presets and their physics:

========================  ======================================================================
:class:`Fog`              dense fog, visibility 20–200 m, q 0.85–0.9 (Narasimhan & Nayar), grey
                          ambient, wavelength exponent 0 (fog is grey)
:class:`Haze`             haze, visibility 1–10 km, q 0.7–0.8, wavelength exponent 0.5–1.5
                          (Ångström: blue is scattered more), bluish-grey sky
:class:`Mist`             mist, visibility 0.5–1 km, q 0.8–0.85
:class:`RainVeil`         the veil of rain (not streaks): visibility 0.3–3 km, q 0.9–0.97
                          (large drops scatter strongly forward), grey ambient
:class:`NightGlow`        night: no ambient light, glow (multiple-scattering halo) around the
                          bright pixels (light sources), T 1.2–4, q 0.8–0.95
:class:`Underwater`       Jerlov water types (``jerlov=``), per-channel attenuation (red lost
                          first), veiling light of the water's colour, path 1–15 m
:class:`MistyGlass`       a misted window: a thin scattering layer at a fixed distance — constant
                          optical thickness over the image, strong forward scattering, a veil
                          from the ambient light
:class:`LensBlur`         an aberrant lens: the APSF kernel family as a lens PSF, no airlight
========================  ======================================================================

Depth
-----
The spread and the attenuation grow with distance, so the transforms read a per-pixel depth
map in metres from the ``depth`` target (``fog(image=..., depth=...)``; ``inf`` = sky). Without
one, a synthetic depth is used: :func:`synthetic_depth`, a flat ground plane seen by a level
camera (:func:`veil.data.ground_plane_depth`: 1.5 m high, 45° vertical field of view, horizon
at 40 % of the height) with sky above the horizon — the geometry of a road or street scene.
For other scenes, pass a depth map (e.g. from a monocular depth network) or a scalar distance
via ``distance=``.

Seeding and albumentations
--------------------------
A transform owns a :class:`numpy.random.Generator` (``random_generator``) and a
:class:`random.Random` (``py_random``, used for the ``p`` decision), exactly as an
albumentations transform does. ``seed=`` seeds both, so a transform used on its own
reproduces its sequence. Inside ``albumentations.Compose(..., seed=S)`` the Compose re-seeds
every child with ``S`` (albumentations' own rule: the pipeline seed wins); with
``Compose(seed=None)`` a veil transform keeps its own ``seed=`` (albumentations would give it
fresh entropy). Global ``np.random.seed`` / ``random.seed`` have no effect either way.

When albumentations is importable, the classes are subclasses of
``albumentations.ImageOnlyTransform`` (so ``Compose``, ``OneOf``, serialization of ``repr``
and ``ReplayCompose`` treat them as native transforms); the subclass is built the first time a
transform class is accessed, so ``import veil.augment`` does not import albumentations (nor
torch). Without albumentations they are plain classes with the same calling convention.

To move the depth map with geometric transforms (flips, crops) in a Compose, declare it as a
mask target: ``A.Compose([...], additional_targets={"depth": "mask"})``.
"""

from __future__ import annotations

import math
import numbers
import random
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

__all__ = [
    "TRANSFORMS",
    "Fog",
    "Haze",
    "LensBlur",
    "Mist",
    "MistyGlass",
    "NightGlow",
    "RainVeil",
    "Underwater",
    "sample_range",
    "synthetic_depth",
]

#: Names of the transform classes (built lazily, see the module docstring).
TRANSFORMS = ("Fog", "Haze", "Mist", "RainVeil", "NightGlow", "Underwater", "MistyGlass",
              "LensBlur")


# --------------------------------------------------------------------------------------------
# parameter ranges
# --------------------------------------------------------------------------------------------

def _check_range(value: Any, name: str, *, low: float | None = None, high: float | None = None,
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
    not depend on which ranges happen to be fixed.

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
    lo, hi = bounds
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
    from .data import ground_plane_depth

    return ground_plane_depth(tuple(shape[:2]))


# --------------------------------------------------------------------------------------------
# the transform logic (shared by the albumentations and the plain base classes)
# --------------------------------------------------------------------------------------------

class _VeilMixin:
    """Parameter sampling, depth handling and rendering; the base supplies the protocol."""

    #: name -> (attribute holding the (lo, hi) range, draw log-uniformly)
    _ranges: tuple[tuple[str, bool], ...] = ()
    _uses_depth = True

    def _veil_init(self, *, p: float, seed: int | None, layers: int,
                   distance: float | None) -> None:
        self._veil_seed = None if seed is None else _validate.check_int(seed, "seed", minimum=0)
        self.layers = _validate.check_int(layers, "layers", minimum=1, maximum=64)
        self.distance = None if distance is None else _validate.check_scalar(
            distance, "distance", low=0, low_open=True)
        if self._veil_seed is not None:
            self.set_random_seed(self._veil_seed)

    # -- seeding: a veil transform's own seed survives Compose(seed=None) -------------------
    def set_random_seed(self, seed: int | None) -> None:
        if seed is None and getattr(self, "_veil_seed", None) is not None:
            seed = self._veil_seed
        self.seed = seed
        self.random_generator = np.random.default_rng(seed)
        self.py_random = random.Random(seed)

    # -- parameters ---------------------------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        rng = self.random_generator
        return {name: sample_range(rng, getattr(self, name), log=log)
                for name, log in self._ranges}

    def _depth_for(self, shape: tuple[int, ...], depth: Any) -> np.ndarray | float:
        if not self._uses_depth:
            return 1.0
        if depth is None:
            if self.distance is not None:
                return self.distance
            return synthetic_depth(shape)
        arr = np.asarray(depth, dtype=np.float64)
        if arr.ndim == 3 and arr.shape[-1] == 1:
            arr = arr[..., 0]
        if arr.ndim == 0:
            d = float(arr)
            if not d > 0:
                raise VeilError(f"depth={d!r} must be > 0 metres")
            return d
        if arr.shape != tuple(shape[:2]):
            raise VeilError(f"depth has shape {arr.shape}; it must match the image's "
                            f"(H, W) = {tuple(shape[:2])} (metres, inf for sky)")
        if np.isnan(arr).any() or (arr < 0).any():
            raise VeilError("depth must be >= 0 metres (inf for sky); it has NaN or negative "
                            "values")
        return arr

    def get_params_dependent_on_data(self, params: dict[str, Any],
                                     data: Mapping[str, Any]) -> dict[str, Any]:
        image = data.get("image")
        if image is None and data.get("images") is not None:
            image = data["images"][0]
        shape = params.get("shape", None if image is None else np.shape(image))
        return {"depth": self._depth_for(tuple(shape), data.get("depth"))}

    # -- rendering ----------------------------------------------------------------------------
    def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:
        arr = np.asarray(img)
        x = _validate.as_float_image(arr, "image", min_ndim=2, max_ndim=3,
                                     dtype=np.float32)
        depth = params.get("depth")
        if depth is None:
            depth = self._depth_for(arr.shape, None)
        out = self._render(x, depth, params)
        out = np.clip(out, 0.0, None if arr.dtype.kind == "f" else 1.0)
        return _validate.from_float(out, arr.dtype)

    def apply_to_images(self, images: np.ndarray, *args: Any, **params: Any) -> np.ndarray:
        return np.stack([self.apply(im, **params) for im in images])

    def _render(self, image: np.ndarray, depth: np.ndarray | float,
                params: dict[str, Any]) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- albumentations introspection (repr, serialization) ----------------------------------
    def get_transform_init_args_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self._ranges) + ("layers", "distance")

    def get_transform_init_args(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.get_transform_init_args_names()}


class _PlainTransform:
    """The albumentations calling protocol, for when albumentations is not installed."""

    def __init__(self, p: float = 0.5) -> None:
        self.p = _validate.check_scalar(p, "p", low=0, high=1)
        self.params: dict[str, Any] = {}
        self.set_random_seed(None)

    def set_random_seed(self, seed: int | None) -> None:  # replaced by _VeilMixin's
        self.seed = seed
        self.random_generator = np.random.default_rng(seed)
        self.py_random = random.Random(seed)

    def set_random_state(self, random_generator: np.random.Generator,
                         py_random: random.Random) -> None:
        self.random_generator = random_generator
        self.py_random = py_random

    def should_apply(self, force_apply: bool = False) -> bool:
        if self.p <= 0.0:
            return False
        if self.p >= 1.0 or force_apply:
            return True
        return self.py_random.random() < self.p

    def __call__(self, *args: Any, force_apply: bool = False, **data: Any) -> dict[str, Any]:
        if args:
            raise VeilError("pass targets by name, e.g. transform(image=image)")
        self.params = {}
        if not self.should_apply(force_apply):
            return data
        key = "image" if "image" in data else ("images" if "images" in data else None)
        if key is None:
            raise VeilError("no image: call the transform with image=... (or images=...)")
        params = self.get_params()
        params["shape"] = np.shape(data[key] if key == "image" else data[key][0])
        params.update(self.get_params_dependent_on_data(params, data))
        self.params = params
        out = dict(data)
        if key == "image":
            out["image"] = self.apply(data["image"], **params)
        else:
            out["images"] = self.apply_to_images(data["images"], **params)
        return out

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in
                         {"p": self.p, **self.get_transform_init_args()}.items())
        return f"{type(self).__name__}({args})"
