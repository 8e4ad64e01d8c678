"""Simulation of participating media on clear images (SPEC §4 applications, §5).

- :func:`weather`, :func:`glow` — the multiple-scattering spread of the atmosphere (thesis ch. 2).
- :func:`medium`, :func:`single_scattering` — depth-aware media with ambient light (thesis ch. 3)
  and the single-scattering baseline.
"""

from __future__ import annotations
