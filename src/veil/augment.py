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
    _extra_args: tuple[str, ...] = ("layers",)
    _uses_depth = True

    def _veil_init(self, *, p: float, seed: int | None, layers: int = 4,
                   distance: Any = None, **ranges: Any) -> None:
        # albumentations' BasicTransform does not validate p without an InitSchema
        self.p = _validate.check_scalar(p, "p", low=0, high=1)
        self._veil_seed = None if seed is None else _validate.check_int(seed, "seed", minimum=0)
        self.layers = _validate.check_int(layers, "layers", minimum=1, maximum=64)
        self.distance = None if distance is None else _check_range(
            distance, "distance", low=0, low_open=True)
        for name, (value, kw) in ranges.items():
            setattr(self, name, _check_range(value, name, **kw))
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
        return {"depth": self._depth_for(tuple(shape), data.get("depth"),
                                         params.get("distance"))}

    # -- rendering ----------------------------------------------------------------------------
    def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:
        arr = np.asarray(img)
        x = _validate.as_float_image(arr, "image", min_ndim=2, max_ndim=3,
                                     dtype=np.float32)
        depth = params.get("depth")
        if depth is None:  # apply() called directly, without get_params_dependent_on_data
            depth = self._depth_for(arr.shape, None, params.get("distance"))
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


def _simulate_medium(image: np.ndarray, medium: Any, depth: Any, layers: int) -> np.ndarray:
    from . import simulate

    return simulate.medium(image, medium, depth, layers=layers)


class _Atmosphere(_VeilMixin):
    """Shared by the weather presets: a veil.media.atmosphere drawn per call."""

    _weather = "fog"
    _ranges = (("visibility", True), ("q", False), ("wavelength_exponent", False),
               ("ambient", False), ("illumination", False))
    _extra_args = ("layers", "distance")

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
                                illumination=params["illumination"],
                                wavelengths=wavelengths)

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        rgb, alpha = _split_alpha(image)
        out = _simulate_medium(rgb, self._medium(params, _channels_of(rgb)), depth, self.layers)
        return out if alpha is None else np.concatenate([out, alpha], axis=-1)


def _atmosphere_init(self: Any, visibility: Any, q: Any, wavelength_exponent: Any, ambient: Any,
                     illumination: Any, layers: int, distance: Any, p: float,
                     seed: int | None) -> None:
    self._veil_init(p=p, seed=seed, layers=layers, distance=distance,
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
        Depth layers of :func:`veil.simulate.medium` (accuracy / speed; default 4 for
        augmentation, see ``docs/augment.md`` for the measured error).
    distance : float or (float, float), optional
        A constant scene distance (m), drawn per call, used instead of the synthetic depth
        when no ``depth`` target is given.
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
                 p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, p, seed)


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
                 p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, p, seed)


class _Mist(_Atmosphere):
    """Mist: visibility 0.5–1 km, q 0.8–0.85, nearly grey (γ 0–0.5).

    As :class:`Fog` with ``veil.media.atmosphere("mist", ...)``.
    """

    _weather = "mist"

    def __init__(self, visibility: Any = (500.0, 1000.0), q: Any = (0.8, 0.85),
                 wavelength_exponent: Any = (0.0, 0.5), ambient: Any = (0.7, 0.9),
                 illumination: Any = (0.6, 0.8), *, layers: int = 4, distance: Any = None,
                 p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, p, seed)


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
                 p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        _atmosphere_init(self, visibility, q, wavelength_exponent, ambient, illumination,
                         layers, distance, p, seed)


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
    _extra_args = ("jerlov", "layers", "distance")

    def __init__(self, jerlov: Any = ("I", "II", "III", "1C", "3C"), distance: Any = (1.0, 10.0),
                 scene_depth: Any = (0.0, 10.0), backscatter: Any = 1.0, *,
                 layers: int = 4, p: float = 0.5, seed: int | None = None) -> None:
        from . import media

        super().__init__(p=p)
        types = (jerlov,) if isinstance(jerlov, str) else tuple(jerlov)
        if not types:
            raise VeilError("jerlov is empty; give a Jerlov type such as 'II' or a list")
        for t in types:
            _validate.check_choice(t, "jerlov", list(media.JERLOV_KD))
        self.jerlov = types
        if distance is None:
            raise VeilError("distance must be a number or a (low, high) pair of metres for "
                            "Underwater (the synthetic road depth does not apply under water)")
        self._veil_init(p=p, seed=seed, layers=layers, distance=distance,
                        scene_depth=(scene_depth, {"low": 0.0}),
                        backscatter=(backscatter, {"low": 0.0, "low_open": True,
                                                   "high": 100.0}))

    def get_params(self) -> dict[str, Any]:
        params = super().get_params()
        params["jerlov"] = self.jerlov[int(self.random_generator.integers(len(self.jerlov)))]
        return params

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from . import media

        rgb, alpha = _split_alpha(image)
        if _channels_of(rgb) != 3:
            raise VeilError("Underwater needs an RGB image (the Jerlov coefficients are per "
                            f"colour channel), got shape {image.shape}")
        medium = media.water(params["jerlov"], scene_depth=params["scene_depth"],
                             backscatter=params["backscatter"])
        out = _simulate_medium(rgb, medium, depth, self.layers)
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
    _extra_args = ()
    _uses_depth = False

    def __init__(self, density: Any = (0.5, 3.0), q: Any = (0.85, 0.95),
                 ambient: Any = (0.6, 0.9), *, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, density=(density, {"low": 0.0, "high": 50.0,
                                                           "low_open": True}),
                        q=(q, _UNIT_OPEN), ambient=(ambient, {"low": 0.0}))

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from . import media

        rgb, alpha = _split_alpha(image)
        c = _channels_of(rgb)
        m = media.misty_glass(params["density"], q=params["q"], ambient=params["ambient"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          ambient=(params["ambient"],) * c, illumination=(1.0,) * c,
                          thickness=(params["density"],) * c)
        out = _simulate_medium(rgb, m, None, 1)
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
    _extra_args = ()
    _uses_depth = False

    def __init__(self, blur: Any = (0.3, 2.0), q: Any = (0.85, 0.95), glare: Any = (0.0, 0.05),
                 *, p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, blur=(blur, {"low": 0.0, "high": 50.0,
                                                     "low_open": True}),
                        q=(q, _UNIT_OPEN), glare=(glare, {"low": 0.0, "high": 1.0,
                                                          "high_open": True}))

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from . import media

        rgb, alpha = _split_alpha(image)
        c = _channels_of(rgb)
        m = media.lens(params["blur"], q=params["q"], glare=params["glare"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          illumination=(1.0,) * c, thickness=(params["blur"],) * c)
        out = _simulate_medium(rgb, m, None, 1)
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
    p, seed
        As for :class:`Fog`.

    Warnings
    --------
    Glow is computed from the pixels above the threshold as they are; clipped (saturated)
    lamps carry less energy than the real sources, so the halo is fainter than it would be
    from a high-dynamic-range image.
    """

    _ranges = (("T", True), ("q", False), ("threshold", False))
    _extra_args = ()
    _uses_depth = False

    def __init__(self, T: Any = (1.2, 4.0), q: Any = (0.8, 0.95),
                 threshold: Any = (0.8, 0.95), *, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, T=(T, {"low": 0.0, "low_open": True, "high": 50.0}),
                        q=(q, _UNIT_OPEN), threshold=(threshold, _UNIT_OPEN))

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from . import simulate

        rgb, alpha = _split_alpha(image)
        out = simulate.glow(rgb, params["T"], params["q"], threshold=params["threshold"])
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
        cls = types.new_class(name, (mixin, base), exec_body=lambda d, ns=ns: d.update(ns))
        _BUILT[name] = cls
        globals()[name] = cls


def __getattr__(name: str) -> Any:
    if name in TRANSFORMS:
        if not _BUILT:
            _build()
        return _BUILT[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
