"""Weather degradations for :func:`veil.experiments.invariance_report` (SPEC §4 app. 4).

:func:`register` adds, through :func:`veil.experiments.register_degradation`, one
degradation per :data:`veil.apsf.WEATHER` preset inside the calibrated range of the APSF
(strength = optical thickness T, q = the preset's typical q), and the same weather after a
random shift and scaling with sensor noise. Presets outside the calibrated q range (air,
aerosol) are skipped and listed in the return value, because the energy-conserving kernel
needs the calibrated scattered fraction.

The blur is :func:`veil.degrade.blur` with the kernel of :func:`veil.simulate.weather_kernel`
(zero canvas grown by the kernel radius), so the object's total light is kept, as the
invariance of the moment descriptors requires.

Examples
--------
>>> from veil import _weather_degradations as wd
>>> added, skipped = wd.register(pixel_angle=0.05)
>>> "weather_fog" in added, "air" in skipped
(True, True)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["DEFAULT_PIXEL_ANGLE", "STRENGTHS", "register"]

#: Radians per pixel of the report's weather kernels: 0.02 rad makes the 40° glow cone about
#: 35 pixels in radius, comparable with the report's 128-pixel images (a scene seen with a
#: wide lens); the default 1 mrad would need kernels ten times wider than the images.
DEFAULT_PIXEL_ANGLE = 0.02

#: Default strengths (optical thickness T), mildest first.
STRENGTHS = (1.0, 2.0, 4.0)

# Flusser–Suk blur invariants and E1 are exact for a centrosymmetric kernel with the mass
# kept; the APSF kernel is (SPEC §4).
_EXACT = ("blur", "blur_ratio", "blur_combined")


def _weather_fn(q: float, pixel_angle: float) -> Any:
    def apply(im: np.ndarray, s: float, _rng: np.random.Generator) -> np.ndarray:
        from . import degrade
        from .simulate import weather_kernel

        return degrade.blur(im, weather_kernel(s, q, pixel_angle=pixel_angle))

    return apply


def _weather_geometry_fn(q: float, pixel_angle: float, noise: float) -> Any:
    def apply(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
        from . import degrade
        from .simulate import weather_kernel

        phi = rng.uniform(0, 2 * math.pi)
        moved = degrade.translate(im, round(8 * math.sin(phi)), round(8 * math.cos(phi)))
        moved = degrade.scale(moved, 1.2 if rng.random() < 0.5 else 1 / 1.2)
        out = degrade.blur(moved, weather_kernel(s, q, pixel_angle=pixel_angle))
        frame = out > 1e-3 * float(out.max()) if out.max() > 0 else out > 0
        return degrade.add_noise(out, noise, seed=rng, where=frame)

    return apply


def register(*, pixel_angle: float = DEFAULT_PIXEL_ANGLE,
             strengths: tuple[float, ...] = STRENGTHS, noise: float = 0.005,
             overwrite: bool = True) -> tuple[list[str], list[str]]:
    """Register the weather degradations; return ``(added names, skipped presets)``.

    Names: ``weather_<preset>`` (the APSF blur alone) and ``weather_<preset>+geometry+noise``
    (shift of 8 px in a random direction, scaling by 1.2^±1, the APSF blur, then white noise
    of σ = ``noise`` on the blurred object's support).

    Parameters
    ----------
    pixel_angle : float
        Radians per pixel of the kernels.
    strengths : tuple of float
        Optical thicknesses T (within the calibrated range of :mod:`veil.apsf`).
    noise : float
        Noise σ of the combined degradations (image units).
    overwrite : bool
        Replace entries registered before (calling twice is harmless).

    Returns
    -------
    (list of str, list of str)
    """
    from .apsf import WEATHER, calibration_table
    from .experiments import register_degradation

    cal = calibration_table()
    q_lo, q_hi = min(cal["q"]), max(cal["q"])
    added, skipped = [], []
    for name, w in WEATHER.items():
        if not (q_lo <= w.q <= q_hi):
            skipped.append(name)
            continue
        register_degradation(
            f"weather_{name}", _weather_fn(w.q, pixel_angle), strengths,
            description=f"{name} APSF (q = {w.q:g}, {pixel_angle:g} rad/px), T = s",
            exact_for=_EXACT, overwrite=overwrite)
        register_degradation(
            f"weather_{name}+geometry+noise", _weather_geometry_fn(w.q, pixel_angle, noise),
            strengths,
            description=f"shift 8 px, scale 1.2^±1, {name} APSF T = s, noise σ = {noise:g}",
            overwrite=overwrite)
        added += [f"weather_{name}", f"weather_{name}+geometry+noise"]
    return added, skipped
