"""Simulation of participating media on clear images (SPEC §4 applications, §5).

- :func:`weather`, :func:`glow` — the multiple-scattering spread of the atmosphere (thesis
  ch. 2), in :mod:`veil.simulate.weathering`;
- :func:`medium` — depth-aware media with ambient light (thesis ch. 3), in
  :mod:`veil.simulate.depth_media`, on the layered glow operator of :mod:`veil.simulate.layers`;
- :func:`single_scattering` — the single-scattering baseline, in :mod:`veil.simulate.baseline`;
- :func:`convolve`, :func:`dct_eigenvalues` — the convolution engine they share.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _convolution, _dark, _depth, _grid
from .. import media as _media
from .._convolution import CONVOLVE_METHODS, CONVOLVE_MODES, convolve, dct_eigenvalues
from . import layers
from .baseline import single_scattering
from .depth_media import medium
from .weathering import glow, weather, weather_kernel

__all__ = [
    "CONVOLVE_METHODS",
    "CONVOLVE_MODES",
    "convolve",
    "dct_eigenvalues",
    "glow",
    "medium",
    "single_scattering",
    "weather",
    "weather_kernel",
]

# Names other modules still import from here; their homes are the leaf modules and
# veil.media. Remove once no module imports them from veil.simulate.
_Glow = layers.LayeredGlow
_glow_eigen = layers.glow_eigenvalues
_airlight = _dark.airlight
_as_channels = _convolution.as_channels
_as_medium = _media.as_medium
_channel_values = _convolution.channel_values
_check_depth = _depth.check_depth
_check_image = _convolution.check_image
_check_kernel = _convolution.check_kernel
_check_scale = _grid.check_glow_scale
_convolve = _convolution.convolve_array
_dark_channel = _dark.dark_channel
_dct_forward = _convolution.dct_forward
_dct_inverse = _convolution.dct_inverse
_dct_lambda = _convolution.dct_lambda
_downsample = _grid.downsample
_from_channels = _convolution.from_channels
_is_symmetric = _convolution.is_symmetric
_layer_nodes = _media.layer_nodes
_output = _convolution.finish_output
_upsample = _grid.upsample


def _medium_channels(med: _media.Medium, n: int) -> dict[str, np.ndarray | None]:
    return med.per_channel(n)


def _ray_length(z: Any, shape: tuple[int, int], camera: Any,
                magnification: float = 1.0) -> np.ndarray | float:
    return _media.ray_length(z, shape, camera, magnification=magnification)


def _energy_weights(T: float, q: float) -> tuple[float, float]:
    from .. import apsf

    return apsf.glow_weights(T, q)
