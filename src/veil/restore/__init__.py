"""Restoration of clear images (SPEC §4 application 3, §5).

- :func:`deconvolve`, :func:`unweather`, :func:`estimate_noise` — deconvolution with a known
  or estimated APSF (:mod:`veil.restore.deconvolution`).
- :func:`medium`, :class:`MediumRestoration` — depth-aware restoration through a
  participating medium (:mod:`veil.restore.medium_restoration`).
- :func:`dark_channel` — the dark channel prior (:mod:`veil.restore.priors`).
"""

from __future__ import annotations

from .deconvolution import DECONVOLVE_METHODS, deconvolve, estimate_noise, unweather
from .medium_restoration import MediumRestoration, medium
from .priors import dark_channel

__all__ = [
    "DECONVOLVE_METHODS",
    "MediumRestoration",
    "dark_channel",
    "deconvolve",
    "estimate_noise",
    "medium",
    "unweather",
]
