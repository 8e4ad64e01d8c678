"""Physically based augmentations for training pipelines (albumentations conventions).

Each transform draws the parameters of a participating medium per call from ranges, renders
the medium with :mod:`veil.simulate` (multiple-scattering spread + ambient light, SPEC §4–§5)
and returns the dictionary of targets, in the calling convention of albumentations::

    >>> import numpy as np
    >>> import veil.augment
    >>> fog = veil.augment.Fog(visibility=(20, 200), p=1.0, seed=0)
    >>> image = np.full((48, 64, 3), 90, np.uint8)
    >>> mask = np.zeros((48, 64), np.uint8)
    >>> out = fog(image=image, mask=mask, bboxes=[(0.1, 0.2, 0.5, 0.6)])
    >>> out["image"].dtype, out["image"].shape, out["mask"] is mask
    (dtype('uint8'), (48, 64, 3), True)

Masks, bounding boxes, keypoints and any other target are returned unchanged: a medium changes
radiance, not geometry. The presets and their physics:

========================  ======================================================================
:class:`Fog`              dense fog, visibility 20–200 m, q 0.85–0.9 (Narasimhan & Nayar), grey
                          ambient, wavelength exponent 0 (fog is grey)
:class:`Haze`             haze, visibility 1–10 km, q 0.7–0.8, wavelength exponent 0.5–1.5
                          (Ångström: blue is scattered more), bluish-grey sky
:class:`Mist`             mist, visibility 0.5–1 km, q 0.8–0.85
:class:`RainVeil`         the veil of rain (not streaks): visibility 0.3–3 km, q 0.9–0.97
                          (large drops scatter strongly forward), grey ambient
:class:`NightGlow`        night: no ambient light, glow (multiple-scattering halo) around the
                          bright pixels (light sources), T 1.2–4, q 0.8–0.95
:class:`Underwater`       Jerlov water types (``jerlov=``), per-channel attenuation (red lost
                          first), veiling light of the water's colour, path 1–15 m
:class:`MistyGlass`       a misted window: a thin scattering layer at a fixed distance — constant
                          optical thickness over the image, strong forward scattering, a veil
                          from the ambient light
:class:`LensBlur`         an aberrant lens: the APSF kernel family as a lens PSF, no airlight
========================  ======================================================================

Depth
-----
The spread and the attenuation grow with distance, so the transforms read a per-pixel depth
map in metres from the ``depth`` target (``fog(image=..., depth=...)``; ``inf`` = sky). Without
one, a synthetic depth is used: :func:`synthetic_depth`, a flat ground plane seen by a level
camera (:func:`veil.data.ground_plane_depth`: 1.5 m high, 45° vertical field of view, horizon
at 40 % of the height) with sky above the horizon — the geometry of a road or street scene.
For other scenes, pass a depth map (e.g. from a monocular depth network) or a scalar distance
via ``distance=``.

Seeding and albumentations
--------------------------
A transform owns a :class:`numpy.random.Generator` (``random_generator``) and a
:class:`random.Random` (``py_random``, used for the ``p`` decision), exactly as an
albumentations transform does. ``seed=`` seeds both, so a transform used on its own
reproduces its sequence. Inside ``albumentations.Compose(..., seed=S)`` the Compose re-seeds
every child with ``S`` (albumentations' own rule: the pipeline seed wins); with
``Compose(seed=None)`` a veil transform keeps its own ``seed=`` (albumentations would give it
fresh entropy). Global ``np.random.seed`` / ``random.seed`` have no effect either way.

When albumentations is installed, the classes are subclasses of
``albumentations.ImageOnlyTransform`` (so ``Compose``, ``OneOf``, ``ReplayCompose`` and
serialization treat them as native transforms): ``import veil.augment`` imports albumentations
and registers them, so that ``A.load("pipeline.json")`` finds ``veil.augment.Fog`` in a fresh
process. ``to_dict`` keeps the constructor's ``seed``; a replay (``ReplayCompose``) records the
drawn scalars, and the depth map is read from the ``depth`` target when the replay is applied.
Without albumentations they are plain classes with the same calling convention (an
albumentations that is installed but fails to import gives a ``RuntimeWarning``, not a silent
fallback). torch is never imported.

In a ``torch.utils.data.DataLoader`` with several workers, give every worker its own stream
(the albumentations idiom)::

    def worker_init_fn(worker_id):
        seed = torch.initial_seed() % 2**32   # distinct per worker and per epoch
        pipeline.set_random_seed(seed)        # an A.Compose; or transform.set_random_seed

otherwise forked workers start from copies of one generator and repeat each other's draws.

To move the depth map with geometric transforms (flips, crops) in a Compose, declare it as a
mask target: ``A.Compose([...], additional_targets={"depth": "mask"})``.
"""

from __future__ import annotations

import importlib.util
import types
import warnings
from typing import TYPE_CHECKING, Any

from . import _transforms
from ._renderer import fast_glow, fast_medium
from ._sampling import sample_range, synthetic_depth
from ._transforms import TRANSFORMS

__all__ = [
    "TRANSFORMS",
    "Fog",
    "Haze",
    "LensBlur",
    "Mist",
    "MistyGlass",
    "NightGlow",
    "RainVeil",
    "Underwater",
    "fast_glow",
    "fast_medium",
    "sample_range",
    "synthetic_depth",
]


# --------------------------------------------------------------------------------------------
# the public classes: the preset logic on albumentations' base class (or the plain protocol),
# built on import so that albumentations' registry knows them (A.load / A.from_dict)
# --------------------------------------------------------------------------------------------

def _base_class() -> type:
    if importlib.util.find_spec("albumentations") is None:
        return _transforms._PlainTransform
    try:
        from albumentations.core.transforms_interface import ImageOnlyTransform
    except Exception as exc:  # installed but broken (e.g. a mismatched dependency)
        warnings.warn(f"albumentations is installed but does not import ({exc!r}); the "
                      "veil.augment transforms fall back to the plain protocol (no Compose "
                      "integration)", RuntimeWarning, stacklevel=3)
        return _transforms._PlainTransform
    return ImageOnlyTransform


def _build(base: type) -> dict[str, type]:
    built = {}
    for name in TRANSFORMS:
        mixin = getattr(_transforms, f"_{name}")
        ns = {"__module__": __name__, "__qualname__": name, "__doc__": mixin.__doc__}

        def body(d: dict[str, Any], ns: dict[str, Any] = ns) -> None:
            d.update(ns)

        built[name] = types.new_class(name, (mixin, base), exec_body=body)
    return built


if TYPE_CHECKING:  # the static view of the classes built below
    from ._transforms import _Fog as Fog
    from ._transforms import _Haze as Haze
    from ._transforms import _LensBlur as LensBlur
    from ._transforms import _Mist as Mist
    from ._transforms import _MistyGlass as MistyGlass
    from ._transforms import _NightGlow as NightGlow
    from ._transforms import _RainVeil as RainVeil
    from ._transforms import _Underwater as Underwater
else:
    globals().update(_build(_base_class()))
