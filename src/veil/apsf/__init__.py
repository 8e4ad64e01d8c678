"""Atmospheric point spread functions (SPEC §4, thesis chapter 2).

The glow of a point source seen through a scattering medium of optical thickness ``T``
(``T = β d``) with Henyey–Greenstein forward-scattering parameter ``q``. The models:

- :func:`nn_apsf` — the Narasimhan–Nayar Legendre series (CVPR 2003), the reference model of the
  thesis. Measured here, it is about twice too broad against a photon simulation.
- :func:`ggd_apsf` — the thesis's generalized-Gaussian kernel with its parameter rule
  ``p = kT``, ``σ = (1 − q)/q`` (in radians, or in the thesis's unit-less grid units).
  It fits neither the simulation nor the series; it is kept to reproduce the thesis.
- :func:`single_scattering` — the exact once-scattered light, the glow of thin media.
- :func:`calibrated_apsf` — the exact single scattering plus two generalized Gaussians in
  angle for the multiply scattered light, their shares and shapes interpolated from fits to the
  photon Monte Carlo oracle (:data:`CALIBRATION_FILE`) over T in [0.02, 20], q in
  [0.02, 0.98], and extended to any ``T > 0``, ``q`` in (0, 1) (:func:`glow_shape_point`,
  :func:`glow_weights`). This is the default model of :func:`kernel`.
- :func:`monte_carlo` — the oracle itself: vectorized photon-transport simulations (backward
  from the observer, or forward from the source).

Profiles are functions of the angle ``θ`` (radians) from the source direction and describe the
*scattered* light only; the unscattered light (fraction ``exp(−T)``) is a delta at ``θ = 0`` that
:func:`kernel` adds on request (``include_direct=True``).

Units of the radiance profiles of :func:`monte_carlo` and :func:`calibrated_apsf`: radiance per
steradian relative to the unattenuated irradiance ``1 / (4π d²)`` of the source, so that the
direct light is ``exp(−T)`` and the integral of the profile over a cone is the scattered
fraction reaching the observer from that cone (:func:`scattered_fraction`).

Kernels on the pixel grid use an equidistant (f-θ) projection: a pixel ``ρ`` pixels from the
centre sees the angle ``θ = ρ · pixel_angle`` and the solid angle ``pixel_angle² sin θ / θ``.

The package's modules, by job: :mod:`~veil.apsf.models` (phase function, series, the thesis's
GGD), :mod:`~veil.apsf.calibrated` (the calibration table and the energy rules every renderer
shares), :mod:`~veil.apsf.kernels` (rendering on the pixel grid), :mod:`~veil.apsf.profiles`
(comparing profiles), :mod:`~veil.apsf.oracle` (the photon Monte Carlo).
"""

from __future__ import annotations

from ._common import (
    CALIBRATION_FILE,
    DEFAULT_PIXEL_ANGLE,
    GLOW_CONE,
    MAX_KERNEL_SIZE,
    THESIS_PIXEL_SCALE,
    GGDParams,
)
from .calibrated import (
    GlowShape,
    calibrated_apsf,
    calibrated_params,
    calibrated_range,
    calibrated_shape,
    calibration_table,
    energy_weights,
    glow_shape_point,
    glow_weights,
    scattered_fraction,
)
from .kernels import KERNEL_MODELS, kernel
from .models import (
    WEATHER,
    Weather,
    ggd,
    ggd_apsf,
    ggd_mellin,
    hg_phase,
    nn_apsf,
    nn_terms,
    single_scattering,
    thesis_params,
)
from .oracle import MonteCarloResult, monte_carlo
from .profiles import bin_average, half_energy_angle, profile_l1

#: Former private name of :data:`KERNEL_MODELS`, kept for code that imported it.
_MODELS = KERNEL_MODELS

__all__ = [
    "CALIBRATION_FILE",
    "DEFAULT_PIXEL_ANGLE",
    "GLOW_CONE",
    "KERNEL_MODELS",
    "MAX_KERNEL_SIZE",
    "THESIS_PIXEL_SCALE",
    "WEATHER",
    "GGDParams",
    "GlowShape",
    "MonteCarloResult",
    "Weather",
    "bin_average",
    "calibrated_apsf",
    "calibrated_params",
    "calibrated_range",
    "calibrated_shape",
    "calibration_table",
    "energy_weights",
    "ggd",
    "ggd_apsf",
    "ggd_mellin",
    "glow_shape_point",
    "glow_weights",
    "half_energy_angle",
    "hg_phase",
    "kernel",
    "monte_carlo",
    "nn_apsf",
    "nn_terms",
    "profile_l1",
    "scattered_fraction",
    "single_scattering",
    "thesis_params",
]
