"""Estimation of medium parameters from images (SPEC §4 application 2).

- :func:`from_pair`, :class:`PairEstimate` — both images' weather (T, q) from two registered
  images of one scene (:mod:`veil.estimate.pair`).
- :func:`from_glow`, :class:`GlowEstimate` — (T, q) from the glow around point lights in one
  night image (:mod:`veil.estimate.glow`).
"""

from __future__ import annotations

from .glow import GlowEstimate, find_lights, from_glow
from .pair import MELLIN_PAIR_ORDERS, PAIR_METHODS, PairEstimate, from_pair

__all__ = ["MELLIN_PAIR_ORDERS", "PAIR_METHODS", "GlowEstimate", "PairEstimate", "find_lights",
           "from_glow", "from_pair"]
