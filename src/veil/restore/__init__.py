"""Restoration of clear images (SPEC §4 application 3, §5).

- :func:`deconvolve`, :func:`unweather`, :func:`estimate_noise` — deconvolution with a known
  or estimated APSF (:mod:`veil.restore.deconvolution`).
- :func:`medium`, :class:`MediumRestoration` — depth-aware restoration through a
  participating medium (:mod:`veil.restore.medium_restoration`).
- :func:`estimate_medium`, :class:`MediumEstimate` — blind estimation of the medium
  (:mod:`veil.restore.blind`).
- :func:`dark_channel`, :func:`color_attenuation`, :func:`haze_lines` — the dark channel,
  color attenuation and haze-lines priors (:mod:`veil.restore.priors`).
- :func:`sea_thru` — the Sea-thru underwater baseline (Akkaynak & Treibitz 2019), with a
  depth map (:mod:`veil.restore.priors`).
"""

from __future__ import annotations

from .blind import MediumEstimate, estimate_medium
from .deconvolution import DECONVOLVE_METHODS, deconvolve, estimate_noise, unweather
from .medium_restoration import MediumRestoration, medium
from .priors import color_attenuation, dark_channel, haze_lines, sea_thru

__all__ = [
    "DECONVOLVE_METHODS",
    "MediumEstimate",
    "MediumRestoration",
    "color_attenuation",
    "dark_channel",
    "deconvolve",
    "estimate_medium",
    "estimate_noise",
    "haze_lines",
    "medium",
    "sea_thru",
    "unweather",
]
