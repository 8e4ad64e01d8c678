"""Restoration of clear images (SPEC §4 application 3, §5).

- :func:`deconvolve`, :func:`unweather` — deconvolution with a known or estimated APSF.
- :func:`medium`, :func:`dark_channel` — depth-aware restoration and the dark channel prior.
"""

from __future__ import annotations
