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

import functools
import math
import numbers
import random
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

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
    "fast_glow",
    "fast_medium",
    "sample_range",
    "synthetic_depth",
]

#: Horizontal field of view assumed by the transforms (radians): the pixel angle of an
#: image W pixels wide is ``fov / W`` (1080p: 0.55 mrad; a 64-pixel crop: 16 mrad).
_DEFAULT_FOV = math.radians(60.0)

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
    return _synthetic_column(h, w).repeat(w, axis=1)


@functools.lru_cache(maxsize=8)
def _synthetic_column(H: int, W: int) -> np.ndarray:
    # The ground-plane depth is constant along rows: the transforms pass this (H, 1) column
    # (cached, read-only) so that the renderer skips per-pixel work.
    from .data import ground_plane_depth

    col = np.ascontiguousarray(ground_plane_depth((H, W))[:, :1])
    col.setflags(write=False)
    return col


# --------------------------------------------------------------------------------------------
# the transform logic (shared by the albumentations and the plain base classes)
# --------------------------------------------------------------------------------------------

def _to_float32(arr: np.ndarray) -> np.ndarray:
    """An image as float32 in [0, 1] (SPEC §0), in one pass for uint8."""
    if arr.dtype == np.uint8 and arr.ndim in (2, 3) and arr.size:
        return np.multiply(arr, np.float32(1.0 / 255.0), dtype=np.float32)
    return _validate.as_float_image(arr, "image", min_ndim=2, max_ndim=3, dtype=np.float32)


def _from_float32(out: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Back to the input's dtype family: integers clipped and rounded, floats kept >= 0."""
    dtype = np.dtype(dtype)
    if dtype.kind in "iu":
        top = float(np.iinfo(dtype).max)
        buf = np.multiply(out, np.float32(top), dtype=np.float32)
        np.rint(buf, out=buf)
        np.clip(buf, 0.0, top, out=buf)
        return buf.astype(dtype)
    if dtype.kind == "b":
        return out >= 0.5
    return np.maximum(out, 0.0).astype(dtype, copy=False)


class _VeilMixin:
    """Parameter sampling, depth handling and rendering; the base supplies the protocol."""

    #: name -> (attribute holding the (lo, hi) range, draw log-uniformly)
    _ranges: tuple[tuple[str, bool], ...] = ()
    _extra_args: tuple[str, ...] = ("layers",)
    _uses_depth = True

    def __init__(self, p: float = 0.5) -> None:
        # validate before the base class does (albumentations raises a pydantic ValueError)
        super().__init__(p=_validate.check_scalar(p, "p", low=0, high=1))  # type: ignore[call-arg]

    def _veil_init(self, *, p: float, seed: int | None, layers: int = 4,
                   distance: Any = None, fast: bool = True, fov: float = _DEFAULT_FOV,
                   **ranges: Any) -> None:
        # albumentations' BasicTransform does not validate p without an InitSchema
        self.p = _validate.check_scalar(p, "p", low=0, high=1)
        self._veil_seed = None if seed is None else _validate.check_int(seed, "seed", minimum=0)
        self.layers = _validate.check_int(layers, "layers", minimum=1, maximum=64)
        if not isinstance(fast, bool):
            raise VeilError(f"fast must be True or False, got {fast!r}")
        self.fast = fast
        self.fov = _validate.check_scalar(fov, "fov", low=0.0, high=math.pi, low_open=True,
                                          high_open=True)
        self.distance = None if distance is None else _check_range(
            distance, "distance", low=0, low_open=True)
        for name, (value, kw) in ranges.items():
            setattr(self, name, _check_range(value, name, **kw))
        if self._veil_seed is not None:
            self.set_random_seed(self._veil_seed)

    def _pixel_angle(self, width: int) -> float:
        # The image spans the horizontal field of view whatever its resolution, so the glow
        # covers the same fraction of a 32-pixel thumbnail as of a 1080p frame.
        return min(self.fov / max(int(width), 1), 0.5)

    def _angled(self, medium: Any, width: int) -> Any:
        return medium.replace(pixel_angle=self._pixel_angle(width))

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
        params = {name: sample_range(rng, getattr(self, name), log=log)
                  for name, log in self._ranges}
        if self._uses_depth and self.distance is not None:
            params["distance"] = sample_range(rng, self.distance, log=True)
        return params

    def _depth_for(self, shape: tuple[int, ...], depth: Any,
                   distance: float | None = None) -> np.ndarray | float | None:
        if not self._uses_depth:
            return None
        if depth is None:
            if distance is not None:
                return distance
            return _synthetic_column(int(shape[0]), int(shape[1]))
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
        shape = params.get("shape")
        if shape is None:
            if image is None:
                raise VeilError("no image: call the transform with image=... (or images=...)")
            shape = np.shape(image)
        return {"depth": self._depth_for(tuple(shape), data.get("depth"),
                                         params.get("distance"))}

    # -- rendering ----------------------------------------------------------------------------
    def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:
        arr = np.asarray(img)
        x = _to_float32(arr)
        depth = params.get("depth")
        if depth is None and self._uses_depth:  # apply() called without the data step
            depth = self._depth_for(arr.shape, None, params.get("distance"))
        out = self._render(x, depth, params)
        return _from_float32(np.asarray(out, dtype=np.float32), arr.dtype)

    def apply_to_images(self, images: np.ndarray, *args: Any, **params: Any) -> np.ndarray:
        return np.stack([self.apply(im, **params) for im in images])

    def _render(self, image: np.ndarray, depth: Any,
                params: dict[str, Any]) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- albumentations introspection (repr, serialization) ----------------------------------
    def get_transform_init_args_names(self) -> tuple[str, ...]:
        return (*(name for name, _ in self._ranges), *self._extra_args)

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

    # supplied by _VeilMixin, which comes first in the MRO of every transform
    def get_params(self) -> dict[str, Any]:  # pragma: no cover
        raise NotImplementedError

    def get_params_dependent_on_data(self, params: dict[str, Any],
                                     data: Mapping[str, Any]) -> dict[str, Any]:  # pragma: no cover
        raise NotImplementedError

    def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def apply_to_images(self, images: np.ndarray, **params: Any) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def get_transform_init_args(self) -> dict[str, Any]:  # pragma: no cover
        raise NotImplementedError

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


# --------------------------------------------------------------------------------------------
# the presets
# --------------------------------------------------------------------------------------------

_POSITIVE = {"low": 0.0, "low_open": True}
_UNIT_OPEN = {"low": 0.0, "high": 1.0, "low_open": True, "high_open": True}
_UNIT = {"low": 0.0, "high": 1.0}


def _split_alpha(image: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    if image.ndim == 2 or image.shape[-1] in (1, 3):
        return image, None
    if image.shape[-1] == 4:  # RGBA: the medium acts on colour, alpha is geometry
        return image[..., :3], image[..., 3:]
    raise VeilError(f"image has {image.shape[-1]} channels; accepted: gray (H, W), "
                    "(H, W, 1), RGB (H, W, 3) or RGBA (H, W, 4)")


def _channels_of(image: np.ndarray) -> int:
    return 1 if image.ndim == 2 else image.shape[-1]


def _simulate_medium(image: np.ndarray, medium: Any, depth: Any, layers: int,
                     fast: bool = False) -> np.ndarray:
    from . import simulate

    if fast and medium.thickness is None and medium.magnification == 1.0:
        return _fast_medium(image, medium, depth, layers, "auto", trusted=True)
    if np.ndim(depth) == 2 and np.shape(depth)[1] == 1 and image.shape[1] > 1:
        depth = np.broadcast_to(depth, image.shape[:2])   # the synthetic road's column
    return simulate.medium(image, medium, depth, layers=layers)


# --------------------------------------------------------------------------------------------
# the fast renderer for augmentation
# --------------------------------------------------------------------------------------------

#: Resolution of the kernel-shape bins of :func:`fast_medium`: optical thickness in steps of
#: this factor (log-spaced), q in steps of ``_Q_STEP``.
_T_STEP = 0.1
_Q_STEP = 0.01
_EIG_CACHE: dict[tuple, np.ndarray] = {}
_EIG_CACHE_SIZE = 96


def _calibrated_range() -> tuple[float, float, float, float]:
    from . import apsf

    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    return t_lo, t_hi, q_lo, q_hi


_RANGE: tuple[float, float, float, float] | None = None


def _scattered(T: float, q: float) -> float:
    """Scattered fraction off the grid: the rule of :func:`veil.apsf.glow_weights`."""
    from . import apsf

    return apsf.glow_weights(T, q)[1]


def _eig_bin(ti: int, qi: int, pixel_angle: float, shape: tuple[int, int]) -> np.ndarray:
    from . import simulate

    assert _RANGE is not None
    lo, hi, qlo, qhi = _RANGE
    key = (ti, qi, pixel_angle, shape)
    hit = _EIG_CACHE.pop(key, None)
    if hit is None:
        Tb = min(max(math.exp(ti * _T_STEP), lo), hi)
        qb = min(max(qi * _Q_STEP, qlo), qhi)
        k = simulate.weather_kernel(Tb, qb, pixel_angle=pixel_angle, include_direct=False)
        hit = simulate.dct_eigenvalues(k, shape).astype(np.float32)
        hit.setflags(write=False)
    _EIG_CACHE[key] = hit  # most recently used last
    while len(_EIG_CACHE) > _EIG_CACHE_SIZE:
        _EIG_CACHE.pop(next(iter(_EIG_CACHE)))
    return hit


def _glow_eig(T: float, q: float, pixel_angle: float, shape: tuple[int, int]) -> np.ndarray:
    """DCT eigenvalues of the glow kernel at (T, q), interpolated between cached bins.

    The kernel's shape is taken at the (T, q) clamped to the calibrated grid (the rule of
    :func:`veil.simulate.medium`); its eigenvalues are interpolated bilinearly between the
    neighbouring bins (log T in steps of ``_T_STEP``, q in steps of ``_Q_STEP``), whose
    kernels are built once and cached.
    """
    global _RANGE
    if _RANGE is None:
        _RANGE = _calibrated_range()
    lo, hi, qlo, qhi = _RANGE
    x = math.log(min(max(T, lo), hi)) / _T_STEP
    y = min(max(q, qlo), qhi) / _Q_STEP
    t0, q0 = math.floor(x), math.floor(y)
    a, b = x - t0, y - q0
    out = np.zeros(shape, np.float32)
    for ti, wt in ((t0, 1.0 - a), (t0 + 1, a)):
        for qi, wq in ((q0, 1.0 - b), (q0 + 1, b)):
            w = wt * wq
            if w > 1e-7:
                out += np.float32(w) * _eig_bin(ti, qi, pixel_angle, shape)
    return out


def _check_column(z: np.ndarray) -> np.ndarray:
    if z.dtype.kind not in "biuf":
        raise VeilError(f"depth must be numeric (metres), got dtype {z.dtype}")
    z = z.astype(np.float64)
    if np.any(z < 0):
        raise VeilError("depth has negative values; depth is a distance in metres, >= 0 "
                        "(use inf or NaN for sky)")
    return np.where(np.isnan(z), np.inf, z)


def _block_sum_cols(x: np.ndarray, s: int) -> np.ndarray:
    H, W = x.shape[:2]
    cv2 = _cv2()
    if cv2 is not None and W % s == 0 and x.ndim == 3 and x.shape[-1] <= 4 and s > 1:
        # INTER_AREA with an integer factor along x only: the mean of s columns
        return cv2.resize(x, (W // s, H), interpolation=cv2.INTER_AREA).reshape(
            H, W // s, -1) * np.float32(s)
    wp = -(-W // s) * s
    if wp != W:
        x = np.concatenate([x, np.zeros((H, wp - W, *x.shape[2:]), x.dtype)], axis=1)
    return x.reshape(H, wp // s, s, *x.shape[2:]).sum(axis=2)


def _block_sum_rows(x: np.ndarray, s: int) -> np.ndarray:
    H = x.shape[0]
    hp = -(-H // s) * s
    if hp != H:
        x = np.concatenate([x, np.zeros((hp - H, *x.shape[1:]), x.dtype)], axis=0)
    return x.reshape(hp // s, s, *x.shape[1:]).sum(axis=1)


def _cv2() -> Any:
    """OpenCV when importable (it comes with albumentations), else None."""
    try:
        import cv2
    except ImportError:
        return None
    return cv2


def _block_mean(x: np.ndarray, s: int, inv: np.ndarray) -> np.ndarray:
    """Mean over s×s blocks of an (H, W, C) array (partial edge blocks: present pixels)."""
    H, W = x.shape[:2]
    if H % s == 0 and W % s == 0 and x.shape[-1] <= 4:
        cv2 = _cv2()
        if cv2 is not None:   # INTER_AREA with an integer factor is the exact block mean
            return cv2.resize(x, (W // s, H // s), interpolation=cv2.INTER_AREA).reshape(
                H // s, W // s, -1)
    return _block_sum_rows(_block_sum_cols(x, s), s) * inv


def _counts(n: int, s: int) -> np.ndarray:
    c = np.full(-(-n // s), float(s), np.float32)
    c[-1] = n - (c.size - 1) * s
    return c


def _upsample(x: np.ndarray, shape: tuple[int, int], s: int) -> np.ndarray:
    """Linear interpolation from the coarse centres ``(k + 0.5) s`` (clamped at the edges)."""
    H, W = shape
    hc, wc = x.shape[:2]
    if s == 1:
        return x
    if hc * s == H and wc * s == W:
        cv2 = _cv2()
        if cv2 is not None and x.shape[-1] <= 4:
            # OpenCV's INTER_LINEAR uses the same half-pixel alignment and edge clamping
            return cv2.resize(x, (W, H), interpolation=cv2.INTER_LINEAR).reshape(H, W, -1)

    def mat(n: int, nc: int) -> np.ndarray:
        pos = np.clip((np.arange(n) + 0.5) / s - 0.5, 0.0, nc - 1.0)
        lo = np.minimum(np.floor(pos).astype(int), max(nc - 2, 0))
        frac = (pos - lo).astype(np.float32)
        m = np.zeros((n, nc), np.float32)
        m[np.arange(n), lo] += 1.0 - frac
        if nc > 1:
            m[np.arange(n), lo + 1] += frac
        else:
            m[:, 0] = 1.0
        return m

    y = (mat(H, hc) @ x.reshape(hc, -1)).reshape(H, wc, -1)
    return np.tensordot(y, mat(W, wc), axes=([1], [1])).transpose(0, 2, 1)


def _coarse_glow(x: np.ndarray, T: float, q: float, pixel_angle: float,
                 scale: int) -> np.ndarray:
    """``h_glow * x`` (unit-energy glow kernel) on the coarse grid, back at full size."""
    from scipy import fft as sfft

    H, W = x.shape[:2]
    hc, wc = -(-H // scale), -(-W // scale)
    inv = 1.0 / (_counts(H, scale)[:, None, None] * _counts(W, scale)[None, :, None])
    m = _block_mean(x, scale, inv)
    spec = sfft.dctn(m, type=2, axes=(0, 1), norm="ortho", workers=-1)
    spec *= _glow_eig(T, q, float(pixel_angle * scale), (hc, wc))[..., None]
    out = sfft.idctn(spec, type=2, axes=(0, 1), norm="ortho", workers=-1, overwrite_x=True)
    return _upsample(out.astype(np.float32, copy=False), (H, W), scale)


def fast_glow(image: Any, T: float, q: float, *, threshold: float = 0.95,
              glow_scale: int | str = "auto", pixel_angle: float | None = None) -> np.ndarray:
    """:func:`veil.simulate.glow` with the glow on a coarse grid (for augmentation).

    ``out = f (1 − M) + w L + (1 − w) h_glow * L`` — the lights ``L`` (pixels whose BT.709
    luminance reaches ``threshold`` times the maximum, mask ``M``) spread by the
    energy-conserving kernel ``w δ + (1 − w) h_glow``, ``w = e^{−T} / (e^{−T} + S)``. The
    sharp direct part is exact at full size; the wide glow part is computed on a grid
    ``glow_scale`` times coarser (block means, the kernel at the coarse pixel angle, binned
    shape as in :func:`fast_medium`) and interpolated back. The reference computes the glow
    at full resolution; the difference is measured in ``docs/augment.md``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
    T, q : float
        Optical thickness and HG parameter (inside the calibration of :mod:`veil.apsf`).
    threshold : float
        In (0, 1].
    glow_scale : int or "auto"
        As in :func:`veil.simulate.medium`.
    pixel_angle : float, optional
        Radians per pixel (default :data:`veil.apsf.DEFAULT_PIXEL_ANGLE`).

    Returns
    -------
    ndarray of float32

    Raises
    ------
    VeilError
        Bad image or parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.augment import fast_glow
    >>> img = np.full((40, 40), 0.1); img[20, 20] = 1.0
    >>> out = fast_glow(img, 2.0, 0.9, threshold=0.5)
    >>> bool(out[20, 24] > 0.1), bool(abs(float(out.sum()) - img.sum()) < 1e-3)
    (True, True)
    """
    from . import apsf, simulate

    arr = _to_float32(np.asarray(image))
    T = _validate.check_scalar(T, "T", low=0.0, low_open=True)
    q = _validate.check_scalar(q, "q", low=0.0, high=1.0, low_open=True, high_open=True)
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0,
                                       low_open=True)
    f = arr[..., None] if arr.ndim == 2 else arr
    H, W, C = f.shape
    scale = simulate._check_scale(glow_scale, (H, W))
    lum = f[..., :3] @ np.array([0.2125, 0.7154, 0.0721], np.float32) if C >= 3 else \
        f.mean(axis=-1)
    peak = float(lum.max())
    mask = (lum >= threshold * peak) if peak > 0 else np.zeros((H, W), bool)
    light = f * mask[..., None]
    direct, S = apsf.energy_weights(T, q)
    w = direct / (direct + S)
    out = np.where(mask[..., None], np.float32(w) * f, f)
    pa = apsf.DEFAULT_PIXEL_ANGLE if pixel_angle is None else _validate.check_scalar(
        pixel_angle, "pixel_angle", low=0.0, high=0.5, low_open=True)
    out += np.float32(1.0 - w) * _coarse_glow(light, T, q, pa, scale)
    np.maximum(out, 0.0, out=out)
    return out[..., 0] if arr.ndim == 2 else out


def fast_medium(image: Any, medium: Any, depth: Any = None, *, layers: int = 4,
                glow_scale: int | str = "auto") -> np.ndarray:
    """:func:`veil.simulate.medium` for depth media, in float32 with binned kernel shapes.

    The same image formation (SPEC §5: direct term, veil, layered glow of the contrast with
    the ambient on a coarse grid, layers uniform in distance with linear weights, sky =
    ambient), computed for throughput in a training pipeline:

    - float32 throughout (the reference works in float64);
    - depth maps constant along rows (the synthetic ground plane) are handled per row;
    - the glow kernels are built on a grid of ``(T, q)`` — ``T`` in 10 % steps (log-spaced),
      ``q`` in steps of 0.01 — and their DCT eigenvalues cached and interpolated bilinearly,
      so random parameters re-use a few dozen kernels instead of building new ones every
      call; the scattered *energies* S are exact;
    - the coarse glow is interpolated back with OpenCV when available.

    The measured difference from :func:`veil.simulate.medium` is in ``docs/augment.md`` (and
    bounded in ``tests/test_augment.py``).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Clear image (channels last); float in [0, 1] or an integer type.
    medium : veil.media.Medium
        A depth medium (no constant ``thickness``, magnification 1).
    depth : float, (H, W) or (H, 1) array_like
        z-depth in metres (``inf`` / NaN: sky); an ``(H, 1)`` column is a depth constant
        along rows (the synthetic road); ``None``: ``medium.distance``.
    layers : int
        Depth layers of the glow (default 4).
    glow_scale : int or "auto"
        As in :func:`veil.simulate.medium`.

    Returns
    -------
    ndarray of float32
        ``(H, W)`` or ``(H, W, C)``, clipped at 0 below (not rounded: the transforms convert).

    Raises
    ------
    VeilError
        As :func:`veil.simulate.medium`, or a medium with constant thickness / magnification.

    Examples
    --------
    >>> import numpy as np
    >>> from veil import media, simulate
    >>> from veil.augment import fast_medium
    >>> img = np.random.default_rng(1).random((64, 96, 3))
    >>> d = np.linspace(5.0, 80.0, 64)[:, None].repeat(96, axis=1)
    >>> fog = media.atmosphere("fog", visibility=50.0, pixel_angle=0.02)
    >>> a, b = fast_medium(img, fog, d), simulate.medium(img, fog, d, layers=4)
    >>> bool(np.abs(a - b).max() < 0.01)
    True
    """
    return _fast_medium(image, medium, depth, layers, glow_scale, trusted=False)


def _fast_medium(image: Any, medium: Any, depth: Any, layers: int, glow_scale: int | str, *,
                 trusted: bool) -> np.ndarray:
    # trusted: called by a transform with an already validated float32 image; the result
    # is clipped there when converting back
    from scipy import fft as sfft

    from . import apsf, simulate
    from . import media as _media

    if not isinstance(medium, _media.Medium):
        raise VeilError(f"medium must be a veil.media.Medium, got {type(medium).__name__}")
    if medium.thickness is not None or medium.magnification != 1.0:
        raise VeilError("fast_medium renders depth media without magnification; use "
                        "veil.simulate.medium for misty glass, lenses and flat ports")
    if medium.model != "calibrated":
        raise VeilError("fast_medium renders the 'calibrated' kernel model only")
    layers = _validate.check_int(layers, "layers", minimum=1)
    raw = np.asarray(image)
    if raw.dtype == np.float32 and trusted:
        arr = raw   # from a transform: already validated and converted
    else:
        arr = _to_float32(raw)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    H, W, C = f.shape
    prm = simulate._medium_channels(medium, C)
    beta = prm["beta"].astype(np.float32)
    beta_b = prm["beta_b"].astype(np.float32)
    amb = prm["ambient"].astype(np.float32)
    ill = prm["illum"].astype(np.float32)
    if depth is None:
        if medium.distance is None:
            raise VeilError("depth is required (metres: a scalar or an (H, W) map)")
        depth = medium.distance
    z = np.asarray(depth)
    if z.ndim == 2 and z.shape == (H, 1) and H > 1 and W > 1:
        z = _check_column(z)                            # a depth constant along rows
    else:
        z = np.asarray(simulate._check_depth(depth, (H, W)), dtype=np.float64)
    scale = simulate._check_scale(glow_scale, (H, W))
    if z.ndim == 2 and z.shape[1] == 1:
        ell = z
    elif z.ndim == 2 and bool((z[:, 1:] == z[:, :1]).all()):
        ell = np.ascontiguousarray(z[:, :1])           # constant along rows: (H, 1)
    else:
        ell = z.reshape((H, W) if z.ndim else (1, 1))
    sky = ~np.isfinite(ell)
    ell0 = np.where(sky, 0.0, ell).astype(np.float32)[..., None]
    grey = bool(np.all(beta == beta[0]) and np.all(beta_b == beta_b[0])
                and np.all(ill == ill[0]))
    if grey and ell.shape[1] > 1:
        # one exp for all channels, broadcast: (H, W, 1)
        t = np.exp(-ell0 * beta[0])
        t_b = t if beta_b[0] == beta[0] else np.exp(-ell0 * beta_b[0])
        gain = t * ill[0]
    else:
        t = np.exp(-ell0 * beta)
        t_b = t if np.array_equal(beta_b, beta) else np.exp(-ell0 * beta_b)
        gain = t * ill
    veil_ = amb * (1.0 - t_b)
    if sky.any():   # infinitely far: only the ambient light
        gain = np.where(sky[..., None], np.float32(0.0), gain)
        veil_ = np.where(sky[..., None], amb, veil_)
    out = np.multiply(f, gain, dtype=np.float32)
    out += veil_
    if np.any(beta > 0) and not sky.all():
        fin = ell[np.isfinite(ell)]
        lo, hi = float(fin.min()), float(fin.max())
        if layers == 1 or hi - lo <= 1e-9 * max(hi, 1.0):
            nodes = np.array([float(np.median(fin)) if layers == 1 else lo])
        else:
            nodes = np.linspace(lo, hi, layers)
        K = nodes.size
        if K == 1:
            wts = [np.where(sky, 0.0, 1.0).astype(np.float32)]
        else:
            pos = np.interp(np.where(sky, nodes[0], ell), nodes, np.arange(K))
            wts = [np.where(sky, 0.0, np.clip(1.0 - np.abs(pos - k), 0.0, 1.0)
                            ).astype(np.float32) for k in range(K)]
        hc, wc = -(-H // scale), -(-W // scale)
        rows_n, cols_n = _counts(H, scale), _counts(W, scale)
        inv = 1.0 / (rows_n[:, None, None] * cols_n[None, :, None])
        row_const = ell.shape[1] == 1
        # block means of W_k (ι f − L) = ι M(W_k f) − L M(W_k)
        stack = np.empty((K, hc, wc, C), np.float32)
        if row_const:
            cols = _block_sum_cols(f, scale)               # (H, wc, C), one pass over f
            for k in range(K):
                wk = wts[k][..., None]                      # (H, 1, 1)
                mf = _block_sum_rows(wk * cols, scale) * inv
                mw = _block_sum_rows(wk, scale) / rows_n[:, None, None]   # (hc, 1, 1)
                stack[k] = ill * mf - amb * mw
        else:
            for k in range(K):
                wk = wts[k]
                mf = _block_mean(np.multiply(f, wk[..., None], dtype=np.float32), scale, inv)
                mw = _block_mean(wk[..., None], scale, inv)
                stack[k] = ill * mf - amb * mw
        pa = apsf.DEFAULT_PIXEL_ANGLE if medium.pixel_angle is None else medium.pixel_angle
        q = float(medium.q)
        limit = float(getattr(medium, "glow_limit", math.inf))
        spec = sfft.dctn(stack, type=2, axes=(1, 2), norm="ortho", workers=-1,
                         overwrite_x=True)
        acc = np.zeros((hc, wc, C), np.float32)
        done: dict[float, np.ndarray] = {}
        for c in range(C):
            b = float(beta[c])
            if b not in done:   # grey media: every channel has the same kernels
                eig = np.zeros((K, hc, wc), np.float32)
                for k in range(K):
                    T = float(nodes[k]) * b
                    if T > 1e-9:
                        # the glow weight capped at glow_limit · e^{-T} (Medium.glow_limit)
                        S = min(_scattered(T, q), limit * math.exp(-T))
                        eig[k] = S * _glow_eig(T, q, float(pa * scale), (hc, wc))
                done[b] = eig
            acc[..., c] = np.einsum("kij,kij->ij", spec[..., c], done[b])
        glow = sfft.idctn(acc, type=2, axes=(0, 1), norm="ortho", workers=-1, overwrite_x=True)
        out += _upsample(glow.astype(np.float32, copy=False), (H, W), scale)
    if not trusted:   # transforms clip when they convert back
        np.maximum(out, 0.0, out=out)
    return out[..., 0] if gray else out


class _Atmosphere(_VeilMixin):
    """Shared by the weather presets: a veil.media.atmosphere drawn per call."""

    _weather = "fog"
    _ranges = (("visibility", True), ("q", False), ("wavelength_exponent", False),
               ("ambient", False), ("illumination", False))
    _extra_args = ("layers", "distance", "fast", "fov")

    def _medium(self, params: Mapping[str, Any], channels: int) -> Any:
        from . import media

        colour = np.asarray(media.AMBIENT[self._weather], dtype=np.float64)
        if channels == 1:
            wavelengths: Sequence[float] = (550e-9,)
            ambient = (params["ambient"],)
        else:
            wavelengths = media.RGB_WAVELENGTHS
            # the sampled level is the brightest channel of the class's sky colour
            ambient = tuple(colour / colour.max() * params["ambient"])
        return media.atmosphere(self._weather, visibility=params["visibility"],
                                wavelength_exponent=params["wavelength_exponent"],
                                ambient=ambient, q=params["q"],
                                illumination=(params["illumination"],) * channels,
                                wavelengths=wavelengths)

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        rgb, alpha = _split_alpha(image)
        medium = self._angled(self._medium(params, _channels_of(rgb)), rgb.shape[1])
        out = _simulate_medium(rgb, medium, depth, self.layers, fast=self.fast)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


def _atmosphere_init(self: Any, visibility: Any, q: Any, wavelength_exponent: Any, ambient: Any,
                     illumination: Any, layers: int, distance: Any, fast: bool, fov: float,
                     p: float, seed: int | None) -> None:
    self._veil_init(p=p, seed=seed, layers=layers, distance=distance, fast=fast, fov=fov,
                    visibility=(visibility, _POSITIVE), q=(q, _UNIT_OPEN),
                    wavelength_exponent=(wavelength_exponent, {"low": 0.0, "high": 4.0}),
                    ambient=(ambient, {"low": 0.0}),
                    illumination=(illumination, {"low": 0.0, "high": 2.0, "low_open": True}))


class _Fog(_Atmosphere):
    """Dense fog: multiple-scattering spread growing with depth, plus grey airlight.

    Each call draws a visibility ``V`` (log-uniformly, metres), builds
    ``veil.media.atmosphere("fog", visibility=V, ...)`` (Koschmieder ``β = 3.912 / V``) and
    renders :func:`veil.simulate.medium` on the image with its depth (the ``depth`` target,
    else ``distance=``, else :func:`synthetic_depth`).

    Parameters
    ----------
    visibility : float or (float, float)
        Meteorological range in metres (fog: below 1 km; 20–200 m is dense fog on a road).
    q : float or (float, float)
        Henyey–Greenstein forward-scattering parameter (fog 0.85–0.9, Narasimhan & Nayar).
    wavelength_exponent : float or (float, float)
        Ångström exponent γ (fog droplets are grey: 0).
    ambient : float or (float, float)
        Brightness of the airlight (the brightest channel of the weather's sky colour,
        :data:`veil.media.AMBIENT`), image units.
    illumination : float or (float, float)
        Factor on the scene radiance: the scene is lit through the fog (0.5–0.8 measured,
        SPEC §5).
    layers : int
        Depth layers of the glow (accuracy / speed; default 4 for augmentation, against 8
        in :func:`veil.simulate.medium`; see ``docs/augment.md`` for the measured error).
    distance : float or (float, float), optional
        A constant scene distance (m), drawn per call, used instead of the synthetic depth
        when no ``depth`` target is given.
    fast : bool
        ``True`` (default): :func:`fast_medium` (float32, binned kernel shapes, the
        throughput of ``docs/augment.md``); ``False``: :func:`veil.simulate.medium` itself.
    fov : float
        Horizontal field of view in radians (default 60°): the glow kernel's pixel angle is
        ``fov / width``, so the glow covers the same fraction of the frame at any resolution.
    p : float
        Probability of applying the transform.
    seed : int, optional
        Seed of the transform's own generators (see the module docstring for Compose).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.augment import Fog
    >>> img = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    >>> a = Fog(p=1.0, seed=3)(image=img)["image"]
    >>> b = Fog(p=1.0, seed=3)(image=img)["image"]
    >>> bool((a == b).all())
    True
    """

    _weather = "fog"

    def __init__(self, visibility: Any = (20.0, 200.0), q: Any = (0.85, 0.9),
                 wavelength_exponent: Any = 0.0, ambient: Any = (0.7, 0.9),
                 illumination: Any = (0.5, 0.8), *, layers: int = 4, distance: Any = None,
                 fast: bool = True, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, fast, fov, p, seed)


class _Haze(_Atmosphere):
    """Haze: aerosol extinction with a blue bias (Ångström exponent), visibility 1–10 km.

    As :class:`Fog` with ``veil.media.atmosphere("haze", ...)``; defaults: visibility
    1–10 km, q 0.7–0.8, wavelength exponent 0.5–1.5 (blue is scattered more than red),
    bluish-grey sky, illumination 0.7–0.9. With the synthetic road depth, haze shows near the
    horizon only — as it does outdoors.
    """

    _weather = "haze"

    def __init__(self, visibility: Any = (1000.0, 10000.0), q: Any = (0.7, 0.8),
                 wavelength_exponent: Any = (0.5, 1.5), ambient: Any = (0.75, 0.95),
                 illumination: Any = (0.7, 0.9), *, layers: int = 4, distance: Any = None,
                 fast: bool = True, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, fast, fov, p, seed)


class _Mist(_Atmosphere):
    """Mist: visibility 0.5–1 km, q 0.8–0.85, nearly grey (γ 0–0.5).

    As :class:`Fog` with ``veil.media.atmosphere("mist", ...)``.
    """

    _weather = "mist"

    def __init__(self, visibility: Any = (500.0, 1000.0), q: Any = (0.8, 0.85),
                 wavelength_exponent: Any = (0.0, 0.5), ambient: Any = (0.7, 0.9),
                 illumination: Any = (0.6, 0.8), *, layers: int = 4, distance: Any = None,
                 fast: bool = True, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, fast, fov, p, seed)


class _RainVeil(_Atmosphere):
    """The veil of rain (extinction and glow by drops, not streaks).

    As :class:`Fog` with ``veil.media.atmosphere("rain", ...)``: visibility 0.3–3 km (heavy
    to moderate rain), q 0.9–0.97 (drops much larger than the wavelength scatter strongly
    forward: a narrow glow), grey (γ = 0), a darker sky (0.5–0.75), illumination 0.5–0.8.

    Warnings
    --------
    Rain streaks, splashes and wet-road reflections are not modelled; combine with a streak
    augmentation (e.g. albumentations ``RandomRain``) for those.
    """

    _weather = "rain"

    def __init__(self, visibility: Any = (300.0, 3000.0), q: Any = (0.9, 0.97),
                 wavelength_exponent: Any = 0.0, ambient: Any = (0.5, 0.75),
                 illumination: Any = (0.5, 0.8), *, layers: int = 4, distance: Any = None,
                 fast: bool = True, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, fast, fov, p, seed)


class _Underwater(_VeilMixin):
    """Underwater: Jerlov water types, red (open ocean) or blue (coastal) lost first.

    Each call picks a Jerlov type from ``jerlov`` (uniformly when several are given) and
    renders ``veil.media.water(type, ...)`` — per-channel attenuation with the Jerlov K_d of
    SPEC §5.1, veiling light of the water's colour, the glow of forward scattering
    (q ≈ 0.92, Petzold) — with :func:`veil.simulate.medium` at the scene distance: the
    ``depth`` target, else ``distance`` (default 1–10 m, drawn log-uniformly per call).

    Parameters
    ----------
    jerlov : str or sequence of str
        Water type(s): ``I``, ``IA``, ``IB``, ``II``, ``III`` (open ocean), ``1C``, ``3C``,
        ``5C``, ``7C``, ``9C`` (coastal).
    distance : float or (float, float)
        Camera-to-scene distance (m) when no ``depth`` target is given.
    scene_depth : float or (float, float)
        Depth below the surface (m): the scene is lit by downwelling light attenuated by
        ``exp(-K_d · scene_depth)``.
    backscatter : float or (float, float)
        Ratio β^B / β^D of Akkaynak & Treibitz's revised model (1: the classical model).
    layers, p, seed
        As for :class:`Fog`.

    Warnings
    --------
    K_d (diffuse attenuation) stands in for the beam attenuation of the direct signal — see
    :func:`veil.media.water` for the weak points; the synthetic road depth is *not* used
    under water (a constant distance is).
    """

    _ranges = (("scene_depth", False), ("backscatter", False))
    _extra_args = ("jerlov", "layers", "distance", "fast", "fov")

    def __init__(self, jerlov: Any = ("I", "II", "III", "1C", "3C"), distance: Any = (1.0, 10.0),
                 scene_depth: Any = (0.0, 10.0), backscatter: Any = 1.0, *,
                 layers: int = 4, fast: bool = True, fov: float = _DEFAULT_FOV,
                 p: float = 0.5, seed: int | None = None) -> None:
        from . import media

        super().__init__(p=p)
        if not isinstance(jerlov, (str, Sequence)):
            raise VeilError(f"jerlov must be a Jerlov type or a list of them, got {jerlov!r}")
        types = (jerlov,) if isinstance(jerlov, str) else tuple(jerlov)
        if not types:
            raise VeilError("jerlov is empty; give a Jerlov type such as 'II' or a list")
        for t in types:
            _validate.check_choice(t, "jerlov", list(media.JERLOV_KD))
        self.jerlov = types
        if distance is None:
            raise VeilError("distance must be a number or a (low, high) pair of metres for "
                            "Underwater (the synthetic road depth does not apply under water)")
        self._veil_init(p=p, seed=seed, layers=layers, distance=distance, fast=fast, fov=fov,
                        scene_depth=(scene_depth, {"low": 0.0}),
                        backscatter=(backscatter, {"low": 0.0, "low_open": True,
                                                   "high": 100.0}))

    def get_params(self) -> dict[str, Any]:
        params = super().get_params()
        params["jerlov"] = self.jerlov[int(self.random_generator.integers(len(self.jerlov)))]
        return params

    def _medium(self, params: Mapping[str, Any], channels: int) -> Any:
        from . import media

        if channels != 3:
            raise VeilError("Underwater needs an RGB image (the Jerlov coefficients are per "
                            f"colour channel), got {channels} channel(s)")
        return media.water(params["jerlov"], scene_depth=params["scene_depth"],
                           backscatter=params["backscatter"])

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        rgb, alpha = _split_alpha(image)
        medium = self._angled(self._medium(params, _channels_of(rgb)), rgb.shape[1])
        out = _simulate_medium(rgb, medium, depth, self.layers, fast=self.fast)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


class _MistyGlass(_VeilMixin):
    """A misted window or visor: constant optical thickness, strong forward scattering.

    ``veil.media.misty_glass(density=T, q=q, ambient=a)``: the droplet layer sits at a fixed
    distance, so the spread and the veil are the same over the whole image (depth plays no
    role and is ignored).

    Parameters
    ----------
    density : float or (float, float)
        Optical thickness of the droplet layer (≈ 1 a light mist, ≥ 3 opaque), drawn
        log-uniformly.
    q : float or (float, float)
        HG parameter (large droplets: strongly forward, 0.85–0.95).
    ambient : float or (float, float)
        Grey level of the light diffused by the pane.
    p, seed
        As for :class:`Fog`.
    """

    _ranges = (("density", True), ("q", False), ("ambient", False))
    _extra_args = ("fov",)
    _uses_depth = False

    def __init__(self, density: Any = (0.5, 3.0), q: Any = (0.85, 0.95),
                 ambient: Any = (0.6, 0.9), *, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fov=fov, density=(density, {"low": 0.0, "high": 50.0,
                                                           "low_open": True}),
                        q=(q, _UNIT_OPEN), ambient=(ambient, {"low": 0.0}))

    def _medium(self, params: Mapping[str, Any], c: int) -> Any:
        from . import media

        m = media.misty_glass(params["density"], q=params["q"], ambient=params["ambient"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          ambient=(params["ambient"],) * c, illumination=(1.0,) * c,
                          thickness=(params["density"],) * c)
        return m

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        rgb, alpha = _split_alpha(image)
        medium = self._angled(self._medium(params, _channels_of(rgb)), rgb.shape[1])
        out = _simulate_medium(rgb, medium, None, 1)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


class _LensBlur(_VeilMixin):
    """An aberrant, scratched or greasy lens: the APSF kernel family as a lens PSF.

    ``veil.media.lens(blur=T, q=q, glare=g)``: energy-conserving spread (no light lost),
    plus a veiling-glare fraction ``g`` of the image's mean colour. Depth plays no role.

    Parameters
    ----------
    blur : float or (float, float)
        Spread as an optical thickness (larger: more energy in the wide halo), drawn
        log-uniformly.
    q : float or (float, float)
        HG parameter: the halo's width (closer to 1 = narrower).
    glare : float or (float, float)
        Veiling-glare fraction in [0, 1).
    p, seed
        As for :class:`Fog`.

    Warnings
    --------
    A real lens PSF is rarely shaped like a scattering APSF (defocus is a disc, coma is
    asymmetric); use a dedicated blur augmentation for those.
    """

    _ranges = (("blur", True), ("q", False), ("glare", False))
    _extra_args = ("fov",)
    _uses_depth = False

    def __init__(self, blur: Any = (0.3, 2.0), q: Any = (0.85, 0.95), glare: Any = (0.0, 0.05),
                 *, fov: float = _DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fov=fov, blur=(blur, {"low": 0.0, "high": 50.0,
                                                     "low_open": True}),
                        q=(q, _UNIT_OPEN), glare=(glare, {"low": 0.0, "high": 1.0,
                                                          "high_open": True}))

    def _medium(self, params: Mapping[str, Any], c: int) -> Any:
        from . import media

        m = media.lens(params["blur"], q=params["q"], glare=params["glare"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          illumination=(1.0,) * c, thickness=(params["blur"],) * c)
        return m

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        rgb, alpha = _split_alpha(image)
        medium = self._angled(self._medium(params, _channels_of(rgb)), rgb.shape[1])
        out = _simulate_medium(rgb, medium, None, 1)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


class _NightGlow(_VeilMixin):
    """Night glow: the multiple-scattering halo around light sources, no ambient light.

    The thesis's night-vision setting (SPEC §4 application 1): the bright pixels (above a
    threshold) are the light sources; :func:`veil.simulate.glow` spreads their light with the
    APSF of optical thickness ``T`` and forward scattering ``q`` and adds it to the image.
    Depth plays no role (the lights are taken at one distance).

    Parameters
    ----------
    T : float or (float, float)
        Optical thickness between the lights and the camera, drawn log-uniformly.
    q : float or (float, float)
        HG parameter (haze 0.7–0.8 … fog 0.85–0.9 … rain 0.9+).
    threshold : float or (float, float)
        Relative brightness above which a pixel counts as a light source, in (0, 1).
    fast : bool
        ``True``: :func:`fast_glow` (the glow on a coarse grid, binned kernel shapes);
        ``False``: :func:`veil.simulate.glow` at full resolution (slow for large kernels).
    p, seed
        As for :class:`Fog`.

    Warnings
    --------
    Glow is computed from the pixels above the threshold as they are; clipped (saturated)
    lamps carry less energy than the real sources, so the halo is fainter than it would be
    from a high-dynamic-range image.
    """

    _ranges = (("T", True), ("q", False), ("threshold", False))
    _extra_args = ("fast", "fov")
    _uses_depth = False

    def __init__(self, T: Any = (1.2, 4.0), q: Any = (0.8, 0.95),
                 threshold: Any = (0.8, 0.95), *, fast: bool = True,
                 fov: float = _DEFAULT_FOV, p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fast=fast, fov=fov,
                        T=(T, {"low": 0.0, "low_open": True, "high": 50.0}),
                        q=(q, _UNIT_OPEN), threshold=(threshold, _UNIT_OPEN))

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from . import simulate

        rgb, alpha = _split_alpha(image)
        pa = self._pixel_angle(rgb.shape[1])
        if self.fast:
            out = fast_glow(rgb, params["T"], params["q"], threshold=params["threshold"],
                            pixel_angle=pa)
        else:
            out = simulate.glow(rgb, params["T"], params["q"], threshold=params["threshold"],
                                pixel_angle=pa)
        out = np.asarray(out, dtype=np.float32)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


# --------------------------------------------------------------------------------------------
# lazy construction of the public classes
# --------------------------------------------------------------------------------------------

_BUILT: dict[str, type] = {}

if TYPE_CHECKING:  # the static view; at run time __getattr__ builds the real classes
    Fog = _Fog
    Haze = _Haze
    Mist = _Mist
    RainVeil = _RainVeil
    NightGlow = _NightGlow
    Underwater = _Underwater
    MistyGlass = _MistyGlass
    LensBlur = _LensBlur


def _base_class() -> type:
    try:
        from albumentations.core.transforms_interface import ImageOnlyTransform
    except ImportError:
        return _PlainTransform
    return ImageOnlyTransform


def _build() -> None:
    import types

    base = _base_class()
    for name in TRANSFORMS:
        mixin = globals()[f"_{name}"]
        ns = {"__module__": __name__, "__qualname__": name, "__doc__": mixin.__doc__}

        def body(d: dict[str, Any], ns: dict[str, Any] = ns) -> None:
            d.update(ns)

        cls = types.new_class(name, (mixin, base), exec_body=body)
        _BUILT[name] = cls
        globals()[name] = cls


_PLAIN: dict[str, type] = {}


def _plain_class(name: str) -> type:
    """The transform logic on the plain base (no albumentations import), e.g. for veil.torch."""
    if name not in _PLAIN:
        import types

        mixin = globals()[f"_{name}"]
        _PLAIN[name] = types.new_class(f"_Plain{name}", (mixin, _PlainTransform))
    return _PLAIN[name]


def __getattr__(name: str) -> Any:
    if name in TRANSFORMS:
        if not _BUILT:
            _build()
        return _BUILT[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
