"""The augmentation presets: parameter draws, depth targets and the calling protocol.

The classes here hold the logic; :mod:`veil.augment` combines each with its base class
(albumentations' ``ImageOnlyTransform`` when importable, else :class:`_PlainTransform`).
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import _validate
from .._errors import VeilError
from ._renderer import _fast_medium, _to_float32, fast_glow
from ._sampling import (
    DEFAULT_FOV,
    POSITIVE,
    UNIT_OPEN,
    check_range,
    sample_range,
    synthetic_column,
)

#: Names of the transform classes.
TRANSFORMS = ("Fog", "Haze", "Mist", "RainVeil", "NightGlow", "Underwater", "MistyGlass",
              "LensBlur")

# --------------------------------------------------------------------------------------------
# the transform logic (shared by the albumentations and the plain base classes)
# --------------------------------------------------------------------------------------------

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


def _as_array(value: Any, key: str) -> np.ndarray:
    """Nested lists and other array-likes as an array, as every veil function takes them."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise VeilError(f"{key} must be an array of numbers (H, W) or (H, W, C); got a "
                        f"{type(value).__name__} that is not a regular array") from None
    if key == "image":
        _validate.as_float_image(arr, key, min_ndim=2, max_ndim=3)
    else:
        _validate.as_float_image(arr, key, min_ndim=3, max_ndim=4)
    return arr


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
                   distance: Any = None, fast: bool = True, fov: float = DEFAULT_FOV,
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
        self.distance = None if distance is None else check_range(
            distance, "distance", low=0, low_open=True)
        for name, (value, kw) in ranges.items():
            setattr(self, name, check_range(value, name, **kw))
        if self._veil_seed is not None:
            self.set_random_seed(self._veil_seed)

    def _pixel_angle(self, width: int) -> float:
        # The image spans the horizontal field of view whatever its resolution, so the glow
        # covers the same fraction of a 32-pixel thumbnail as of a 1080p frame.
        from .. import media

        return min(media.default_pixel_angle(max(int(width), 1), self.fov), 0.5)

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
            return synthetic_column(int(shape[0]), int(shape[1]))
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

    # -- calling: the depth target is read when the parameters are applied ----------------
    def __call__(self, *args: Any, force_apply: bool = False, **data: Any) -> Any:
        for key in ("image", "images"):
            if key in data and data[key] is not None and not isinstance(data[key], np.ndarray):
                data[key] = _as_array(data[key], key)
        return super().__call__(*args, force_apply=force_apply, **data)  # type: ignore[misc]

    def apply_with_params(self, params: dict[str, Any], *args: Any, **data: Any) -> Any:
        # The parameters (self.params, ReplayCompose's replay) hold the drawn scalars only;
        # the depth comes from the call's "depth" target (or the distance / synthetic road)
        # each time, so a replay is JSON-serializable and applies to its own depth map.
        image = data.get("image")
        if image is None and data.get("images") is not None:
            image = data["images"][0]
        if image is None:
            raise VeilError("no image: call the transform with image=... (or images=...)")
        depth = self._depth_for(np.shape(image), data.get("depth"), params.get("distance"))
        return super().apply_with_params(  # type: ignore[misc]
            {**params, "depth": depth}, *args, **data)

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
        del args  # albumentations' signature; the parameters come by name
        return np.stack([self.apply(im, **params) for im in images])

    def _render(self, image: np.ndarray, depth: Any,
                params: dict[str, Any]) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- albumentations introspection (repr, serialization) ----------------------------------
    def get_transform_init_args_names(self) -> tuple[str, ...]:
        return (*(name for name, _ in self._ranges), *self._extra_args)

    def get_transform_init_args(self) -> dict[str, Any]:
        # the constructor's seed is serialized too (albumentations drops "seed" by default),
        # so A.from_dict(A.to_dict(t)) reproduces t's sequence
        args = {k: getattr(self, k) for k in self.get_transform_init_args_names()}
        args["seed"] = self._veil_seed
        return args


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
        self.params = params
        return self.apply_with_params(params, **data)

    def apply_with_params(self, params: dict[str, Any], **data: Any) -> dict[str, Any]:
        out = dict(data)
        if data.get("image") is not None:
            out["image"] = self.apply(data["image"], **params)
        if data.get("images") is not None:
            out["images"] = self.apply_to_images(data["images"], **params)
        return out

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in
                         {"p": self.p, **self.get_transform_init_args()}.items())
        return f"{type(self).__name__}({args})"


# --------------------------------------------------------------------------------------------
# the presets
# --------------------------------------------------------------------------------------------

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
    from .. import simulate

    if fast and medium.thickness is None and medium.magnification == 1.0:
        return _fast_medium(image, medium, depth, layers, "auto", trusted=True)
    if np.ndim(depth) == 2 and np.shape(depth)[1] == 1 and image.shape[1] > 1:
        depth = np.broadcast_to(depth, image.shape[:2])   # the synthetic road's column
    return simulate.medium(image, medium, depth, layers=layers)


class _Atmosphere(_VeilMixin):
    """Shared by the weather presets: a veil.media.atmosphere drawn per call."""

    _weather = "fog"
    _ranges = (("visibility", True), ("q", False), ("wavelength_exponent", False),
               ("ambient", False), ("illumination", False))
    _extra_args = ("layers", "distance", "fast", "fov")

    def _medium(self, params: Mapping[str, Any], channels: int) -> Any:
        from .. import media

        colour = np.asarray(media.AMBIENT[self._weather], dtype=np.float64)
        # `ambient` is the airlight as it shows in the image; the medium's own light is lit
        # as the scene is (media.veil_radiance: ι L∞), so its horizon radiance is ambient / ι
        level = params["ambient"] / params["illumination"]
        if channels == 1:
            wavelengths: Sequence[float] = (550e-9,)
            ambient = (level,)
        else:
            wavelengths = media.RGB_WAVELENGTHS
            # the sampled level is the brightest channel of the class's sky colour
            ambient = tuple(colour / colour.max() * level)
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
                    visibility=(visibility, POSITIVE), q=(q, UNIT_OPEN),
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
        Brightness of the airlight as it shows in the image (the brightest channel of the
        weather's sky colour, :data:`veil.media.AMBIENT`), image units: the medium's
        horizon radiance is ``ambient / illumination`` (:func:`veil.media.veil_radiance`).
    illumination : float or (float, float)
        Factor on the scene radiance: the scene is lit through the fog (SPEC §5; 0.74–0.83
        in the Mitsuba references for haze and fog over a ground; lower in absorbing media:
        smog 0.31, water 0.18–0.58).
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
                 fast: bool = True, fov: float = DEFAULT_FOV, p: float = 0.5,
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
                 fast: bool = True, fov: float = DEFAULT_FOV, p: float = 0.5,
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
                 fast: bool = True, fov: float = DEFAULT_FOV, p: float = 0.5,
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
                 fast: bool = True, fov: float = DEFAULT_FOV, p: float = 0.5,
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
                 layers: int = 4, fast: bool = True, fov: float = DEFAULT_FOV,
                 p: float = 0.5, seed: int | None = None) -> None:
        from .. import media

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
        from .. import media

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
                 ambient: Any = (0.6, 0.9), *, fov: float = DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fov=fov, density=(density, {"low": 0.0, "high": 50.0,
                                                           "low_open": True}),
                        q=(q, UNIT_OPEN), ambient=(ambient, {"low": 0.0}))

    def _medium(self, params: Mapping[str, Any], c: int) -> Any:
        from .. import media

        m = media.misty_glass(params["density"], q=params["q"], ambient=params["ambient"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          ambient=(params["ambient"],) * c, illumination=(1.0,) * c,
                          thickness=(params["density"],) * c)
        return m

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        del depth  # constant optical thickness: depth plays no role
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
                 *, fov: float = DEFAULT_FOV, p: float = 0.5,
                 seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fov=fov, blur=(blur, {"low": 0.0, "high": 50.0,
                                                     "low_open": True}),
                        q=(q, UNIT_OPEN), glare=(glare, {"low": 0.0, "high": 1.0,
                                                          "high_open": True}))

    def _medium(self, params: Mapping[str, Any], c: int) -> Any:
        from .. import media

        m = media.lens(params["blur"], q=params["q"], glare=params["glare"])
        if c != 3:
            m = m.replace(beta=(0.0,) * c, beta_backscatter=(0.0,) * c,
                          illumination=(1.0,) * c, thickness=(params["blur"],) * c)
        return m

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        del depth  # constant optical thickness: depth plays no role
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
                 fov: float = DEFAULT_FOV, p: float = 0.5, seed: int | None = None) -> None:
        super().__init__(p=p)
        self._veil_init(p=p, seed=seed, fast=fast, fov=fov,
                        T=(T, {"low": 0.0, "low_open": True, "high": 50.0}),
                        q=(q, UNIT_OPEN), threshold=(threshold, UNIT_OPEN))

    def _render(self, image: np.ndarray, depth: Any, params: dict[str, Any]) -> np.ndarray:
        from .. import simulate

        del depth  # the lights are taken at one distance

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
# the logic on the plain protocol (no albumentations import), e.g. the samplers of veil.torch;
# module-level classes, so that instances pickle (DataLoader workers with spawn)
# --------------------------------------------------------------------------------------------

class _PlainFog(_Fog, _PlainTransform):
    __doc__ = _Fog.__doc__


class _PlainHaze(_Haze, _PlainTransform):
    __doc__ = _Haze.__doc__


class _PlainMist(_Mist, _PlainTransform):
    __doc__ = _Mist.__doc__


class _PlainRainVeil(_RainVeil, _PlainTransform):
    __doc__ = _RainVeil.__doc__


class _PlainNightGlow(_NightGlow, _PlainTransform):
    __doc__ = _NightGlow.__doc__


class _PlainUnderwater(_Underwater, _PlainTransform):
    __doc__ = _Underwater.__doc__


class _PlainMistyGlass(_MistyGlass, _PlainTransform):
    __doc__ = _MistyGlass.__doc__


class _PlainLensBlur(_LensBlur, _PlainTransform):
    __doc__ = _LensBlur.__doc__


#: The transforms on the plain protocol, by name.
PLAIN: dict[str, type] = {name: globals()[f"_Plain{name}"] for name in TRANSFORMS}

