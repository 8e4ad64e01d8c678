"""Estimation of medium parameters from images (SPEC §4 application 2).

- :func:`from_pair`, :class:`PairEstimate` — both images' weather (T, q) from two registered
  images of one scene (:mod:`veil.estimate.pair`).
"""

from __future__ import annotations

from .pair import MELLIN_PAIR_ORDERS, PAIR_METHODS, PairEstimate, from_pair

__all__ = ["MELLIN_PAIR_ORDERS", "PAIR_METHODS", "PairEstimate", "from_pair"]
