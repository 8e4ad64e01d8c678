"""veil — vision through participating media.

Multiple-scattering models of fog, haze, mist, rain, night glow, water, misty glass and
aberrant lenses: simulation, parameter estimation, restoration, and recognition of degraded
images with invariant descriptors.

Submodules are imported lazily, so ``import veil`` stays cheap::

    >>> import veil
    >>> veil.__version__
    '0.1.0'
"""

from __future__ import annotations

import importlib
from typing import Any

from ._errors import VeilError

__version__ = "0.1.0"

_SUBMODULES = {
    "apsf",
    "augment",
    "batch",
    "cli",
    "data",
    "degrade",
    "estimate",
    "experiments",
    "invariants",
    "io",
    "matching",
    "media",
    "moments",
    "plot",
    "report",
    "restore",
    "simulate",
    "torch",
}

__all__ = ["VeilError", "__version__", *sorted(_SUBMODULES)]


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"veil.{name}")
    raise AttributeError(f"module 'veil' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
