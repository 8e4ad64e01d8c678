"""Simulation of participating media on clear images (SPEC §4 applications, §5).

- :func:`weather`, :func:`glow` — the multiple-scattering spread of the atmosphere (thesis
  ch. 2), in :mod:`veil.simulate.weathering`;
- :func:`medium` — depth-aware media with ambient light (thesis ch. 3), in
  :mod:`veil.simulate.depth_media`, on the layered glow operator of :mod:`veil.simulate.layers`;
- :func:`single_scattering` — the single-scattering baseline, in :mod:`veil.simulate.baseline`;
- :func:`convolve`, :func:`dct_eigenvalues` — the convolution engine they share.
"""

from __future__ import annotations

from .._convolution import CONVOLVE_METHODS, CONVOLVE_MODES, convolve, dct_eigenvalues
from . import layers as layers  # the layered glow operator restoration shares
from .baseline import single_scattering
from .depth_media import medium
from .weathering import glow, weather, weather_eigenvalues, weather_kernel

__all__ = [
    "CONVOLVE_METHODS",
    "CONVOLVE_MODES",
    "convolve",
    "dct_eigenvalues",
    "glow",
    "medium",
    "single_scattering",
    "weather",
    "weather_eigenvalues",
    "weather_kernel",
]
