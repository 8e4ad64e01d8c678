"""Participating media: atmosphere, water, misty glass and an aberrant lens (SPEC §5, §5.1).

A :class:`Medium` is a small frozen parameter set, per colour channel (R, G, B order):

- ``beta`` — extinction of the direct signal, m⁻¹ (``T_c = beta_c · distance``);
- ``beta_backscatter`` — extinction governing the veiling light, m⁻¹ (equal to ``beta`` for
  the atmosphere; distinct under water, Akkaynak & Treibitz 2018);
- ``q`` — Henyey–Greenstein forward-scattering parameter of the glow kernel;
- ``ambient`` — colour of the ambient light (airlight / water veiling light), image units;
- ``illumination`` — factor by which the scene itself is lit *through* the medium,
  relative to clear air (1 in every preset);
- ``model``, ``pixel_angle`` — which :func:`veil.apsf.kernel` builds the glow, and the angle
  one pixel subtends (radians).

The image-formation model that uses these fields is in :func:`veil.simulate.medium`.
Constructors (:func:`atmosphere`, :func:`water`, :func:`misty_glass`, :func:`lens`) fill them
from physical parameters; :data:`PRESETS` and :func:`preset` give named defaults.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ._errors import VeilError
from ._validate import check_bool, check_choice, check_scalar

__all__ = [
    "AMBIENT",
    "DEFAULT_FOV",
    "ILLUMINATION",
    "JERLOV_KD",
    "KINDS",
    "PRESETS",
    "RGB_WAVELENGTHS",
    "WATER_Q",
    "WEATHER_DEFAULTS",
    "Medium",
    "as_medium",
    "atmosphere",
    "default_pixel_angle",
    "layer_nodes",
    "lens",
    "misty_glass",
    "preset",
    "ray_length",
    "veil_radiance",
    "water",
]

#: Representative wavelengths of the R, G, B channels (m), as in SPEC §5.1's Jerlov table.
RGB_WAVELENGTHS: tuple[float, float, float] = (600e-9, 525e-9, 475e-9)

KINDS = ("atmosphere", "water", "misty_glass", "lens", "custom")

#: Horizontal field of view (radians) assumed when no pixel angle is given: 60°, a typical
#: normal-to-wide camera lens.
DEFAULT_FOV: float = math.radians(60.0)

#: Jerlov (1976, Table XXVII) diffuse attenuation K_d in m⁻¹, **reordered to R, G, B**
#: (600 / 525 / 475 nm); SPEC §5.1 lists them B / G / R.
JERLOV_KD: Mapping[str, tuple[float, float, float]] = MappingProxyType({
    "I": (0.235, 0.043, 0.018),
    "IA": (0.240, 0.048, 0.025),
    "IB": (0.245, 0.054, 0.033),
    "II": (0.260, 0.076, 0.062),
    "III": (0.295, 0.116, 0.116),
    "1C": (0.30, 0.13, 0.17),
    "3C": (0.33, 0.20, 0.29),
    "5C": (0.40, 0.31, 0.43),
    "7C": (0.48, 0.49, 0.71),
    "9C": (0.60, 0.78, 1.23),
})

#: HG q for water: the mean cosine of Petzold's measured ocean phase functions, ≈ 0.92.
WATER_Q = 0.92


@dataclass(frozen=True)
class _WeatherDefaults:
    visibility: float  # m
    wavelength_exponent: float
    q: float


#: Defaults per weather class: visibility V (m), wavelength exponent γ, HG q.
#: V within the classes of SPEC §5.1 (fog < 1 km, mist 0.5–1 km, haze 1–10 km; clear air is
#: Rayleigh, β ≈ 0.012 km⁻¹ at 550 nm → V ≈ 326 km); γ from SPEC §5.1 (4 for air, 0.5–2 for
#: haze / aerosol, ≈ 0 for fog and rain); q at the middle of SPEC §4's range per class.
WEATHER_DEFAULTS: Mapping[str, _WeatherDefaults] = MappingProxyType({
    "clear": _WeatherDefaults(3.912 / 1.2e-5, 4.0, 0.1),
    "air": _WeatherDefaults(3.912 / 1.2e-5, 4.0, 0.1),
    "aerosol": _WeatherDefaults(10_000.0, 1.3, 0.45),
    "haze": _WeatherDefaults(3_000.0, 1.3, 0.75),
    "mist": _WeatherDefaults(750.0, 0.5, 0.825),
    "fog": _WeatherDefaults(200.0, 0.0, 0.875),
    "rain": _WeatherDefaults(2_000.0, 0.0, 0.95),
})

#: Default ambient (horizon sky) colours, RGB in [0, 1]. These are typical, not measured
#: values: pass the horizon colour of your scene when you know it.
AMBIENT: Mapping[str, tuple[float, float, float]] = MappingProxyType({
    "clear": (0.55, 0.70, 0.90),
    "air": (0.55, 0.70, 0.90),
    "aerosol": (0.70, 0.76, 0.85),
    "haze": (0.75, 0.80, 0.86),
    "mist": (0.80, 0.82, 0.85),
    "fog": (0.80, 0.80, 0.80),
    "rain": (0.60, 0.62, 0.65),
})

#: Default illumination factor per weather: 1 for every preset. The illumination is
#: *relative* (SPEC §5): the scene's own radiance as the camera would see it in clear air is
#: the reference, so depth 0 returns the input exactly and a thin medium brightens the image
#: towards its veil. The physical light loss of a scene lit through the medium (0.74–0.83 of
#: the clear-air radiance for haze and fog over a ground in the Mitsuba references) stays
#: available as the ``illumination`` parameter.
ILLUMINATION: Mapping[str, float] = MappingProxyType({
    "clear": 1.0, "air": 1.0, "aerosol": 1.0, "haze": 1.0, "mist": 1.0, "fog": 1.0,
    "rain": 1.0,
})


def _channels(value: Any, name: str, *, low: float = 0.0, low_open: bool = False,
              high: float | None = None) -> tuple[float, ...]:
    """A per-channel tuple of finite floats within range (a scalar is repeated ×3)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        value = (value,) * 3
    try:
        vals = tuple(np.asarray(value, dtype=np.float64).reshape(-1).tolist())
    except (TypeError, ValueError):
        raise VeilError(f"{name} must be a number or a sequence of numbers (one per "
                        f"channel), got {value!r}") from None
    if np.asarray(value).ndim > 1 or not vals:
        raise VeilError(f"{name} must be a number or a 1-D sequence, got {value!r}")
    for k, v in enumerate(vals):
        check_scalar(v, f"{name}[{k}]", low=low, low_open=low_open, high=high)
    return vals


@dataclass(frozen=True)
class Medium:
    """A participating medium, per colour channel (R, G, B order for colour images).

    Parameters
    ----------
    beta : tuple of float
        Extinction coefficient of the direct signal per channel, m⁻¹ (≥ 0): the direct light
        from distance ``ℓ`` is transmitted by ``exp(-beta_c ℓ)`` and the glow kernel has
        optical thickness ``T_c = beta_c ℓ``.
    beta_backscatter : tuple of float, optional
        Extinction that governs the veiling light, ``L_c (1 - exp(-beta_backscatter_c ℓ))``
        (Akkaynak & Treibitz 2018). Defaults to ``beta`` (the classical model).
    q : float, default 0.875
        Henyey–Greenstein forward-scattering parameter in (0, 1) of the glow kernel.
    ambient : tuple of float or None, default (0.8, 0.8, 0.8)
        Horizon radiance L∞ of the medium alone (the airlight / veiling-light colour of an
        infinitely deep view) in image units (≥ 0). ``None`` is allowed only for
        ``kind="lens"``: the veiling glare then takes the image's mean colour.
    illumination : tuple of float, default (1, 1, 1)
        ι in (0, 2]: the light that reaches the scene through the medium, relative to clear
        air. 1 (every preset) leaves the scene as bright as the input; below 1 the scene is
        lit through the medium (SPEC §5; 0.57–0.83 in the Mitsuba references over a
        ground). The medium around the scene is lit by the same light, so a volumetric
        medium's own light — the veil and the sky seen through it — is ``ι · ambient``
        (:func:`veil_radiance`); thin layers and lenses keep ``ambient``.
    model : str, default "calibrated"
        Kernel model passed to :func:`veil.apsf.kernel`.
    pixel_angle : float or None
        Angle subtended by one pixel, radians (> 0); ``None``: :func:`default_pixel_angle`
        of the image width (a 60° lens).
    magnification : float, default 1
        Apparent magnification in [1, 2] (a flat underwater port: ≈ 1.33).
    thickness : tuple of float or None
        A constant optical thickness per channel (misty glass, lens): the medium is a thin
        layer, so depth plays no role. ``None``: ``T = beta · distance``.
    distance : float or None
        Distance (m) used by :func:`veil.simulate.medium` when no depth is given.
    glare : float, default 0
        Veiling-glare fraction in [0, 1) of a lens (``kind="lens"`` only).
    glow_limit : float, default inf
        Optional cap on the weight of the multiple-scattered object light (the glow), as a
        multiple of the direct transmission: ``S_eff = min(S, glow_limit · e^{−T})``. The
        default leaves the weights of :func:`surface_weights` as they are: they already
        stay below the light a surface can send through the medium. (Before 0.2 the
        default was 1.4, set from Mitsuba "object" renders that turned out to be biased
        low: Mitsuba samples a textured area emitter only where its uv lie in [0, 1]².)
    albedo : tuple of float, default (1, 1, 1)
        Single-scattering albedo per channel in (0, 1]: the share of the extinction ``beta``
        that scatters (the rest is absorbed). It lowers the object's scattered light (the
        glow) and lengthens the reach of the surface's shadow (:func:`surface_weights`);
        the direct transmission stays ``exp(−beta ℓ)`` and the veil's colour stays
        ``ambient`` (the horizon radiance, which already holds the absorption).
    kind : str, default "custom"
        One of :data:`KINDS`; ``"lens"`` switches to the energy-conserving lens model.
    name : str, default "custom"
        A label.

    Raises
    ------
    VeilError
        Any field out of range, or channel counts that differ.

    Examples
    --------
    >>> from veil.media import Medium
    >>> m = Medium(beta=(0.1, 0.1, 0.1), q=0.9, ambient=(0.7, 0.7, 0.7))
    >>> m.channels, m.beta_backscatter
    (3, (0.1, 0.1, 0.1))
    >>> [round(t, 4) for t in m.transmission(10.0)]
    [0.3679, 0.3679, 0.3679]
    """

    beta: tuple[float, ...]
    beta_backscatter: tuple[float, ...] | None = None
    q: float = 0.875
    ambient: tuple[float, ...] | None = (0.8, 0.8, 0.8)
    illumination: tuple[float, ...] = (1.0, 1.0, 1.0)
    model: str = "calibrated"
    pixel_angle: float | None = None
    magnification: float = 1.0
    thickness: tuple[float, ...] | None = None
    distance: float | None = None
    glare: float = 0.0
    glow_limit: float = math.inf
    albedo: tuple[float, ...] = (1.0, 1.0, 1.0)
    kind: str = "custom"
    name: str = "custom"

    def __post_init__(self) -> None:
        s = object.__setattr__
        beta = _channels(self.beta, "beta")
        s(self, "beta", beta)
        bb = beta if self.beta_backscatter is None else _channels(self.beta_backscatter,
                                                                   "beta_backscatter")
        s(self, "beta_backscatter", bb)
        s(self, "q", check_scalar(self.q, "q", low=0.0, high=1.0, low_open=True,
                                  high_open=True))
        check_choice(self.kind, "kind", KINDS)
        if self.ambient is None:
            if self.kind != "lens":
                raise VeilError("ambient=None is accepted only for kind='lens' (glare from "
                                "the image mean); give an ambient colour")
        else:
            s(self, "ambient", _channels(self.ambient, "ambient"))
        s(self, "illumination", _channels(self.illumination, "illumination", low=0.0,
                                          low_open=True, high=2.0))
        from .apsf import KERNEL_MODELS  # lazy: the kernel models live with the APSF

        check_choice(self.model, "model", KERNEL_MODELS)
        if self.pixel_angle is not None:
            s(self, "pixel_angle", check_scalar(self.pixel_angle, "pixel_angle", low=0.0,
                                                low_open=True, high=0.5))
        s(self, "magnification", check_scalar(self.magnification, "magnification",
                                              low=1.0, high=2.0))
        if self.thickness is not None:
            s(self, "thickness", _channels(self.thickness, "thickness", high=50.0))
        if self.distance is not None:
            s(self, "distance", check_scalar(self.distance, "distance", low=0.0))
        s(self, "glare", check_scalar(self.glare, "glare", low=0.0, high=1.0, high_open=True))
        if not (isinstance(self.glow_limit, (int, float, np.floating)) and self.glow_limit >= 0
                and not math.isnan(self.glow_limit)):
            raise VeilError(f"glow_limit must be a number >= 0 (inf allowed), got "
                            f"{self.glow_limit!r}")
        s(self, "glow_limit", float(self.glow_limit))
        albedo = _channels(self.albedo, "albedo", low=0.0, low_open=True, high=1.0)
        if len(albedo) != len(beta) and len(set(albedo)) == 1:
            albedo = albedo[:1] * len(beta)  # one value for every channel
        s(self, "albedo", albedo)
        lengths = {len(beta), len(bb), len(self.illumination), len(albedo)}
        if self.ambient is not None:
            lengths.add(len(self.ambient))
        if self.thickness is not None:
            lengths.add(len(self.thickness))
        if len(lengths) != 1:
            raise VeilError("beta, beta_backscatter, ambient, illumination, albedo and thickness "
                            f"must have the same number of channels, got lengths {lengths}")

    @property
    def channels(self) -> int:
        """Number of colour channels the medium describes."""
        return len(self.beta)

    def optical_thickness(self, distance: float) -> tuple[float, ...]:
        """``T_c = beta_c · distance`` (or the constant ``thickness``), per channel."""
        if self.thickness is not None:
            return self.thickness
        d = check_scalar(distance, "distance", low=0.0)
        return tuple(b * d for b in self.beta)

    def transmission(self, distance: float) -> tuple[float, ...]:
        """Direct transmission ``exp(-T_c)`` per channel at ``distance`` metres."""
        return tuple(math.exp(-t) for t in self.optical_thickness(distance))

    def per_channel(self, n: int) -> dict[str, np.ndarray | None]:
        """The per-channel fields broadcast to an image of ``n`` channels (gray: the mean).

        Returns a dict of float arrays of length ``n`` (or None where the field is None):
        ``beta``, ``beta_b`` (backscatter), ``ambient``, ``illum``, ``albedo``, ``thickness``
        and ``veil``: the radiance of the medium's own light around the scene,
        :func:`veil_radiance` (``ambient × illumination`` for a volumetric medium, the
        ``ambient`` of a thin layer or a lens).

        Raises
        ------
        VeilError
            The medium has several channels, neither 1 nor ``n``.
        """
        def per(vals: Any, name: str) -> np.ndarray | None:
            if vals is None:
                return None
            a = np.asarray(vals, dtype=np.float64).reshape(-1)
            if a.size == n:
                return a
            if a.size == 1:
                return np.repeat(a, n)
            if n == 1:
                return np.array([a.mean()])
            raise VeilError(f"medium.{name} has {a.size} channels but the image has {n}; use "
                            f"a medium with {n} channels (or 1)")
        amb, ill = per(self.ambient, "ambient"), per(self.illumination, "illumination")
        volumetric = self.thickness is None and self.kind != "lens"
        return {"beta": per(self.beta, "beta"),
                "beta_b": per(self.beta_backscatter, "beta_backscatter"),
                "ambient": amb, "illum": ill,
                "albedo": per(self.albedo, "albedo"),
                "thickness": per(self.thickness, "thickness"),
                "veil": veil_radiance(amb, ill) if volumetric and amb is not None else amb}

    def replace(self, **changes: Any) -> Medium:
        """A copy with some fields changed (validated again)."""
        try:
            return dataclasses.replace(self, **changes)
        except TypeError as exc:
            raise VeilError(f"unknown Medium field in {sorted(changes)}; fields are "
                            f"{[f.name for f in dataclasses.fields(self)]}") from exc


def veil_radiance(ambient: Any, illumination: Any) -> Any:
    """The radiance of a volumetric medium's own light around the scene: ``ambient × ι``.

    ``ambient`` is the horizon radiance L∞ of the medium alone (no scene); ``illumination``
    ι the light that reaches the scene through the medium, relative to clear air. The
    medium in front of and above the scene is lit by the same light field as the scene
    itself, so its own light — the veil before the surfaces and the sky seen through it —
    is ``ι L∞``: where a dark ground absorbs a share of the light of a medium that is thin
    in transport terms (``(1 − q) β`` times its extent), both the scene (ι < 1) and the
    medium near it are darker than the medium alone. In a two-stream picture of a layer
    over a ground the downwelling flux at the ground is ι of the sky's, and the horizon
    near the ground is of that order. Every renderer (NumPy, augment, torch) and the
    informed restoration take the veil's radiance from here; thin layers (misty glass) and
    lenses keep ``ambient`` (they are not what lights the scene).

    Measured on the Mitsuba references (docs/fidelity.md, fit (b): L = L∞ given, ι
    fitted): the open sky above a textured ground at 9–13° elevation renders at
    0.47–0.56 of L∞ with the scene lit at ι ≈ 0.7, which this rule reproduces (ρ 7.7 →
    3.3); in front of the ground in haze and fog the render's veil lies between L∞ and
    ι L∞ (ρ 1.1–1.5 → 1.2–2.0). Weak: the field is taken as uniform — it recovers
    towards L∞ with height above the ground, which the rule ignores.

    Parameters
    ----------
    ambient : float, array_like or torch.Tensor
        Horizon radiance L∞ (≥ 0), per channel.
    illumination : float, array_like or torch.Tensor
        ι in (0, 2], broadcasting with ``ambient``.

    Returns
    -------
    float, ndarray or torch.Tensor
        ``ambient × illumination`` (tensors are not checked: the differentiable renderer
        validates its parameters itself).

    Raises
    ------
    VeilError
        Non-finite or negative ambient, illumination outside (0, 2], shapes that do not
        broadcast.

    Examples
    --------
    >>> veil_radiance(0.9, 0.5)
    0.45
    >>> veil_radiance((0.8, 0.85, 0.9), 0.5).tolist()
    [0.4, 0.425, 0.45]
    """
    if type(ambient).__module__.startswith("torch") or type(
            illumination).__module__.startswith("torch"):
        return ambient * illumination
    scalar = all(isinstance(v, (int, float, np.integer, np.floating))
                 and not isinstance(v, bool) for v in (ambient, illumination))
    try:
        a = np.asarray(ambient, dtype=np.float64)
        i = np.asarray(illumination, dtype=np.float64)
        out = a * i
    except (TypeError, ValueError) as exc:
        raise VeilError(f"ambient and illumination must be numbers or arrays that broadcast, "
                        f"got {ambient!r} and {illumination!r} ({exc})") from None
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise VeilError(f"ambient must be finite and >= 0, got {ambient!r}")
    if not np.all(np.isfinite(i)) or np.any(i <= 0) or np.any(i > 2):
        raise VeilError(f"illumination must lie in (0, 2], got {illumination!r}")
    return float(out) if scalar else out


def _koschmieder(visibility: float, epsilon: float) -> float:
    # V = ln(1/ε) / β  (SPEC §5.1): ε = 0.02 → 3.912 / V; ε = 0.05 → ≈ 3.0 / V.
    return math.log(1.0 / epsilon) / visibility


def atmosphere(weather: str = "fog", visibility: float | None = None,
               wavelength_exponent: float | None = None, ambient: Any = None, *,
               epsilon: float = 0.02, wavelengths: Sequence[float] = RGB_WAVELENGTHS,
               q: float | None = None, illumination: Any = None, model: str = "calibrated",
               pixel_angle: float | None = None) -> Medium:
    """The atmosphere in a weather class: Koschmieder extinction, Ångström colour (SPEC §5.1).

    ``beta_c = ln(1/ε) / V · (λ_c / 550 nm)^(-γ)``: the visibility V fixes the extinction at
    550 nm, the wavelength exponent γ its colour (Rayleigh air γ = 4 scatters blue most;
    fog droplets γ ≈ 0 are grey).

    Parameters
    ----------
    weather : str, default "fog"
        One of ``clear``, ``air``, ``aerosol``, ``haze``, ``mist``, ``fog``, ``rain``; sets the
        defaults of :data:`WEATHER_DEFAULTS`, :data:`AMBIENT` and :data:`ILLUMINATION`.
    visibility : float, optional
        Meteorological range V in metres (> 0). Classes: fog < 0.5–1 km, mist 0.5–1 km, haze
        1–10 km, clear air ≈ 300 km. Scenes a few metres deep (the motorcycle, 2–5 m) need
        V of the order of 10 m to look foggy.
    wavelength_exponent : float, optional
        γ in [0, 4]: 4 pure air, 0.5–2 haze / aerosol, ≈ 0 fog, cloud, rain.
    ambient : float or sequence, optional
        Horizon / sky colour, image units (≥ 0); default :data:`AMBIENT` [weather].
    epsilon : float, default 0.02
        Contrast threshold in (0, 1) of the visibility definition (0.05: the runway / Foggy
        Cityscapes convention).
    wavelengths : sequence of float
        Channel wavelengths in metres (default R, G, B = 600, 525, 475 nm).
    q : float, optional
        HG forward-scattering parameter in (0, 1); default per weather (SPEC §4).
    illumination : float or sequence, optional
        Relative scene illumination in (0, 2]; default :data:`ILLUMINATION` [weather] = 1
        (depth 0 returns the image). Give the physical light loss of a scene lit through the
        medium here when it is known (0.74–0.83 in the Mitsuba references for haze and fog
        over a ground, docs/fidelity.md).
    model, pixel_angle
        Glow-kernel model and pixel angle (see :class:`Medium`).

    Returns
    -------
    Medium

    Raises
    ------
    VeilError
        Unknown weather (the known ones are listed) or an out-of-range value.

    Notes
    -----
    Weak points: one γ per weather class ignores the size distribution of real aerosols;
    the default ambient colours and illumination factors are typical values, not measured
    for your scene; q is a single Henyey–Greenstein parameter for the whole spectrum.

    References
    ----------
    H. Koschmieder, "Theorie der horizontalen Sichtweite", 1924. A. Ångström, 1929.
    S. G. Narasimhan, S. K. Nayar, "Vision and the atmosphere", IJCV 48(3), 2002.

    Examples
    --------
    >>> from veil.media import atmosphere
    >>> fog = atmosphere("fog", visibility=100.0)
    >>> [round(b, 5) for b in fog.beta]
    [0.03912, 0.03912, 0.03912]
    >>> haze = atmosphere("haze", visibility=5000.0)
    >>> haze.beta[2] > haze.beta[1] > haze.beta[0]   # blue scattered most
    True
    """
    weather = check_choice(weather, "weather", list(WEATHER_DEFAULTS))
    d = WEATHER_DEFAULTS[weather]
    v = d.visibility if visibility is None else check_scalar(
        visibility, "visibility", low=0.0, low_open=True)
    gamma = d.wavelength_exponent if wavelength_exponent is None else check_scalar(
        wavelength_exponent, "wavelength_exponent", low=0.0, high=4.0)
    eps = check_scalar(epsilon, "epsilon", low=0.0, high=1.0, low_open=True, high_open=True)
    lam = _channels(wavelengths, "wavelengths", low=100e-9, high=2e-6)
    beta550 = _koschmieder(v, eps)
    beta = tuple(beta550 * (wl / 550e-9) ** (-gamma) for wl in lam)
    n = len(beta)
    amb = AMBIENT[weather] if ambient is None else ambient
    if n != 3 and ambient is None:
        amb = (float(np.mean(AMBIENT[weather])),) * n
    ill = (ILLUMINATION[weather],) * n if illumination is None else illumination
    return Medium(beta=beta, q=d.q if q is None else q, ambient=amb, illumination=ill,
                  model=model, pixel_angle=pixel_angle, kind="atmosphere", name=weather)


def water(jerlov: str = "II", depth_of_view: float | None = None, *, flat_port: bool = False,
          ambient: Any = None, backscatter: Any = None, scene_depth: float = 0.0,
          q: float = WATER_Q, model: str = "calibrated",
          pixel_angle: float | None = None) -> Medium:
    """Water of a Jerlov type: per-channel attenuation, veiling light, flat port (SPEC §5.1).

    The direct signal is attenuated with the Jerlov diffuse attenuation coefficients
    :data:`JERLOV_KD` (m⁻¹, R / G / B): in open ocean (I–III) red is lost first; in turbid
    coastal water (7C, 9C) blue is.

    Parameters
    ----------
    jerlov : str, default "II"
        Water type: open ocean ``I``, ``IA``, ``IB``, ``II``, ``III``; coastal ``1C``,
        ``3C``, ``5C``, ``7C``, ``9C`` (only odd coastal types exist).
    depth_of_view : float, optional
        Camera-to-scene distance in metres (≥ 0) used when no depth map is given.
    flat_port : bool, default False
        A flat port magnifies by n_water / n_air ≈ 1.333 (objects look about 4/3 larger and
        25 % closer); :func:`veil.simulate.medium` zooms the image by that factor.
    ambient : float or sequence, optional
        Veiling-light colour B∞ (≥ 0) of the water lit by the light at the surface. Default:
        the single-scattering veiling light ``B∞_c ∝ b_c / c_c`` with a wavelength-flat
        scattering coefficient b, i.e. ``0.6 · min(K) / K_c`` (a blue-green for ocean, a
        green-brown for coastal water). At ``scene_depth`` the water around the scene is
        lit by the same downwelling light as the scene, so the veil in the image is
        ``exp(-K_c · scene_depth) · B∞`` (:func:`veil_radiance`).
    backscatter : float or sequence, optional
        The backscatter coefficient β^B of Akkaynak & Treibitz: ``None`` gives β^B = β^D
        (classical model); a scalar multiplies β^D; a sequence gives β^B per channel (m⁻¹).
    scene_depth : float, default 0
        Depth of the scene below the surface, metres (≥ 0): the scene is lit by downwelling
        light attenuated by ``exp(-K_c · scene_depth)`` — the definition of K_d — which
        becomes the illumination factor.
    q : float, default 0.92
        HG parameter (:data:`WATER_Q`).
    model, pixel_angle
        Glow-kernel model and pixel angle.

    Returns
    -------
    Medium

    Raises
    ------
    VeilError
        Unknown Jerlov type (the known ones are listed) or an out-of-range value.

    Notes
    -----
    Weak points: K_d is the diffuse attenuation of downwelling irradiance, an approximation
    of the beam attenuation the direct signal suffers (beam c ≥ K_d, Akkaynak & Treibitz 2018
    show the coefficients differ and depend on range and reflectance); the glow kernel assumes
    albedo 1 (water absorbs strongly in red); the veiling-light colour is a single-scattering
    estimate. Use measured coefficients when you have them.

    References
    ----------
    N. G. Jerlov, *Marine Optics*, Elsevier, 1976, Table XXVII.
    D. Akkaynak, T. Treibitz, "A revised underwater image formation model", CVPR 2018.

    Examples
    --------
    >>> from veil.media import water
    >>> m = water("II")
    >>> m.beta          # R, G, B: red lost first in open ocean
    (0.26, 0.076, 0.062)
    >>> water("II", flat_port=True).magnification
    1.333
    """
    jerlov = check_choice(jerlov, "jerlov", list(JERLOV_KD))
    kd = JERLOV_KD[jerlov]
    sd = check_scalar(scene_depth, "scene_depth", low=0.0)
    if backscatter is None:
        bb: tuple[float, ...] = kd
    elif isinstance(backscatter, (int, float, np.integer, np.floating)):
        f = check_scalar(backscatter, "backscatter", low=0.0, low_open=True, high=100.0)
        bb = tuple(f * k for k in kd)
    else:
        bb = _channels(backscatter, "backscatter")
    light = tuple(math.exp(-k * sd) for k in kd)
    if ambient is None:
        kmin = min(kd)
        # the water's light at the scene's depth is dimmed as the scene is: Medium applies
        # the illumination to it (veil_radiance), so B∞ here is the undimmed one
        ambient = tuple(0.6 * kmin / k for k in kd)
    dist = None if depth_of_view is None else check_scalar(depth_of_view, "depth_of_view",
                                                            low=0.0)
    return Medium(beta=kd, beta_backscatter=bb, q=q, ambient=ambient, illumination=light,
                  model=model, pixel_angle=pixel_angle,
                  magnification=1.333 if check_bool(flat_port, "flat_port") else 1.0,
                  distance=dist, kind="water",
                  name=f"water_{jerlov}")


def misty_glass(density: float = 1.0, *, q: float = 0.9, ambient: Any = (0.8, 0.8, 0.8),
                model: str = "calibrated", pixel_angle: float | None = None) -> Medium:
    """A misty (fogged) pane in front of the camera: constant optical thickness (SPEC §5).

    Droplets condensed on glass form a thin scattering layer at a fixed distance, so the
    optical thickness is the same over the whole image and for all colours (droplets are
    much larger than the wavelength); scattering is strongly forward; the veil comes from
    the ambient light falling on the pane.

    Parameters
    ----------
    density : float, default 1
        Optical thickness T of the droplet layer, in [0, 50] (0 clear glass; ≈ 1 a light
        mist, ≥ 3 an opaque one). Droplet number × cross-section per unit area.
    q : float, default 0.9
        HG parameter, strongly forward for large droplets.
    ambient : float or sequence
        Colour of the light diffused by the pane.
    model, pixel_angle
        Glow-kernel model and pixel angle.

    Returns
    -------
    Medium

    Notes
    -----
    Weak point: real condensation is patchy (T varies over the pane) and droplets refract as
    lenslets; one T and one HG lobe is a first-order model.

    Examples
    --------
    >>> from veil.media import misty_glass
    >>> misty_glass(2.0).thickness
    (2.0, 2.0, 2.0)
    """
    t = check_scalar(density, "density", low=0.0, high=50.0)
    return Medium(beta=(0.0, 0.0, 0.0), q=q, ambient=ambient, thickness=(t, t, t),
                  model=model, pixel_angle=pixel_angle, kind="misty_glass",
                  name="misty_glass")


def lens(blur: float = 1.0, *, q: float = 0.9, glare: float = 0.0, ambient: Any = None,
         model: str = "calibrated", pixel_angle: float | None = None) -> Medium:
    """An aberrant lens: the APSF kernel family used as a lens PSF (SPEC §5).

    No light is lost: the image is ``(1 − glare) · (f * k) + glare · L`` with ``k`` the
    energy-conserving kernel ``w δ + (1 − w) h`` of :func:`veil.apsf.kernel`
    (``include_direct=True``) at optical thickness ``blur``.

    Parameters
    ----------
    blur : float, default 1
        Spread, as an optical thickness in (0, 50]: larger spreads more energy into the wide
        halo (defocus / aberration / scratched or greasy optics).
    q : float, default 0.9
        HG parameter: the halo's width (closer to 1 = narrower).
    glare : float, default 0
        Veiling-glare fraction in [0, 1): stray light spread uniformly over the frame.
    ambient : float or sequence, optional
        Colour of the veiling glare; ``None`` takes the image's mean colour (stray light is
        the scene's own light).
    model, pixel_angle
        Kernel model and pixel angle.

    Returns
    -------
    Medium

    Notes
    -----
    Weak point: a lens PSF is rarely shaped like a scattering APSF (defocus is a disc,
    coma is asymmetric); this is the thesis's use of one kernel family for all four media.

    Examples
    --------
    >>> from veil.media import lens
    >>> lens(0.5, glare=0.02).kind
    'lens'
    """
    b = check_scalar(blur, "blur", low=0.0, high=50.0, low_open=True)
    return Medium(beta=(0.0, 0.0, 0.0), q=q, ambient=ambient, thickness=(b, b, b),
                  glare=glare, model=model, pixel_angle=pixel_angle, kind="lens",
                  name="lens")


def _registry() -> dict[str, tuple[Any, dict[str, Any]]]:
    reg: dict[str, tuple[Any, dict[str, Any]]] = {}
    for w in WEATHER_DEFAULTS:
        reg[w] = (atmosphere, {"weather": w})
    reg["dense_fog"] = (atmosphere, {"weather": "fog", "visibility": 50.0})
    reg["underwater"] = (water, {"jerlov": "II"})
    for j in JERLOV_KD:
        reg[f"underwater_{j}"] = (water, {"jerlov": j})
    reg["underwater_coastal"] = (water, {"jerlov": "5C"})
    reg["misty_glass"] = (misty_glass, {})
    reg["lens"] = (lens, {})
    return reg


_REGISTRY = _registry()

#: Named media with their default parameters (read-only).
PRESETS: Mapping[str, Medium] = MappingProxyType(
    {name: fn(**kw) for name, (fn, kw) in _REGISTRY.items()})


def preset(name: str, **overrides: Any) -> Medium:
    """A named medium, with constructor arguments overridden.

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`: the weather classes (``fog``, ``haze``, ``mist``, ``rain``,
        ``clear``, ``air``, ``aerosol``, ``dense_fog``), ``underwater`` (Jerlov II),
        ``underwater_<type>`` for each Jerlov type, ``underwater_coastal`` (5C),
        ``misty_glass``, ``lens``.
    **overrides
        Arguments of the preset's constructor (:func:`atmosphere`, :func:`water`,
        :func:`misty_glass`, :func:`lens`), e.g. ``visibility=30`` for fog.

    Returns
    -------
    Medium

    Raises
    ------
    VeilError
        Unknown name (the known ones are listed) or an argument the constructor lacks.

    Examples
    --------
    >>> from veil.media import preset
    >>> round(preset("fog", visibility=30).beta[0], 4)
    0.1304
    >>> preset("underwater_9C").beta[2] > preset("underwater_9C").beta[0]  # blue lost first
    True
    """
    check_choice(name, "medium", list(_REGISTRY))
    fn, kw = _REGISTRY[name]
    args = {**kw, **overrides}
    try:
        return fn(**args)
    except TypeError as exc:
        raise VeilError(f"preset {name!r} ({fn.__name__}) does not accept "
                        f"{sorted(overrides)}: {exc}") from None


def as_medium(medium: Any) -> Medium:
    """A :class:`Medium` given itself or a preset name (:data:`PRESETS`).

    Raises
    ------
    VeilError
        Neither a Medium nor a known preset name.

    Examples
    --------
    >>> as_medium("fog").kind
    'atmosphere'
    """
    if isinstance(medium, str):
        return preset(medium)
    if not isinstance(medium, Medium):
        raise VeilError("medium must be a veil.media.Medium or a preset name "
                        f"(one of {sorted(PRESETS)}), got {type(medium).__name__}")
    return medium


def ray_length(depth: Any, shape: tuple[int, int], camera: Any = None, *,
               magnification: float = 1.0) -> np.ndarray | float:
    """Distance along each pixel's ray (metres) from the z-depth (SPEC §5.1).

    ``ℓ = z · sqrt(1 + ((u − c_x)/f_x)² + ((v − c_y)/f_y)²)`` with ``u`` the column and ``v``
    the row (the OpenCV convention of calibration files); a flat port's apparent
    ``magnification`` m makes the focal length m·f. Without a camera ``ℓ = z``.

    Parameters
    ----------
    depth : float or (H, W) array_like
        z-depth in metres (≥ 0; NaN / +inf: infinitely far, kept as +inf).
    shape : (int, int)
        The image's ``(H, W)``.
    camera : (fx, fy, cx, cy) or veil.data.Camera, optional
        Intrinsics in pixels.
    magnification : float, default 1
        Apparent magnification of a flat port (≥ 1).

    Returns
    -------
    float or (H, W) ndarray
        A float only for a scalar depth without a camera.

    Raises
    ------
    VeilError
        Negative or misshapen depth, bad camera.

    Examples
    --------
    >>> import numpy as np
    >>> ell = ray_length(10.0, (3, 3), camera=(1.0, 1.0, 1.0, 1.0))
    >>> float(ell[1, 1]), round(float(ell[0, 0]), 4)
    (10.0, 17.3205)
    """
    from ._depth import check_camera, check_depth

    z = check_depth(depth, shape)
    if camera is None:
        return z
    m = check_scalar(magnification, "magnification", low=1.0)
    fx, fy, cx, cy = check_camera(camera)
    h, w = shape
    u = (np.arange(w) - cx) / (fx * m)
    v = (np.arange(h) - cy) / (fy * m)
    factor = np.sqrt(1.0 + v[:, None] ** 2 + u[None, :] ** 2)
    with np.errstate(invalid="ignore"):
        return np.asarray(z) * factor


def layer_nodes(ell: Any, layers: int) -> np.ndarray:
    """Distances (m) of the depth layers of the layered glow: uniform in ℓ.

    ``layers`` nodes from the nearest to the farthest finite distance (one node: the median
    distance; all distances equal: that distance). Each pixel's glow is interpolated linearly
    between its two neighbouring nodes. Every renderer (:func:`veil.simulate.medium`,
    ``veil.restore``, ``veil.augment``, ``veil.torch``) takes its layers from here.

    Parameters
    ----------
    ell : float or array_like
        Distances along the rays (m); non-finite values (sky) are ignored.
    layers : int
        Number of layers (≥ 1).

    Returns
    -------
    ndarray of float64
        Increasing distances; empty when no distance is finite.

    Examples
    --------
    >>> layer_nodes([[2.0, 4.0], [6.0, float("inf")]], 3).tolist()
    [2.0, 4.0, 6.0]
    """
    from ._validate import check_int

    layers = check_int(layers, "layers", minimum=1)
    arr = np.asarray(ell, dtype=np.float64)
    finite = arr[np.isfinite(arr)]
    if finite.size == 0:
        return np.zeros(0)
    lo, hi = float(finite.min()), float(finite.max())
    if layers == 1 or hi - lo <= 1e-9 * max(hi, 1.0):
        return np.array([float(np.median(finite)) if layers == 1 else lo])
    return np.linspace(lo, hi, layers)


def default_pixel_angle(width: int, fov: float = DEFAULT_FOV) -> float:
    """The angle one pixel subtends when none is given: ``fov / width`` (radians per pixel).

    Every renderer and restorer uses it for ``pixel_angle=None``, so the glow covers the same
    part of the frame whatever the image's resolution (a 60° lens: 0.00055 rad at 1920
    pixels, 0.0164 rad at 64).

    Parameters
    ----------
    width : int
        Image width in pixels (≥ 1).
    fov : float, default :data:`DEFAULT_FOV` (60°)
        Horizontal field of view in radians, in (0, π).

    Returns
    -------
    float

    Examples
    --------
    >>> round(default_pixel_angle(1920), 6)
    0.000545
    """
    from ._validate import check_int

    width = check_int(width, "width", minimum=1)
    fov = check_scalar(fov, "fov", low=0.0, high=math.pi, low_open=True, high_open=True)
    return fov / width
