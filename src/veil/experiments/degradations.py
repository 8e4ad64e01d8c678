"""Degradation types of the invariance report and their registry (:func:`register_degradation`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import degrade
from .._errors import VeilError
from .._validate import check_bool, check_choice, check_scalar
from ..matching import FAMILIES

__all__ = ["DEGRADATIONS", "DegradationType", "DegradeFn", "frame_mask", "register_degradation"]

DegradeFn = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]


@dataclass(frozen=True)
class DegradationType:
    """A named degradation family for the invariance report.

    Parameters
    ----------
    name : str
        Key in :data:`DEGRADATIONS`.
    apply : callable
        ``apply(image, strength, rng) -> image``; ``rng`` is a NumPy Generator for any random
        choice (direction of a shift, sign of an angle, noise).
    strengths : tuple of float
        The default strengths, mildest first.
    description : str
        One line for the report, naming the unit of the strength.
    exact_for : tuple of str
        Families that are exactly invariant in the continuous domain (for the report's
        "expected" column; an empty tuple when none is).
    """

    name: str
    apply: DegradeFn
    strengths: tuple[float, ...]
    description: str = ""
    exact_for: tuple[str, ...] = field(default_factory=tuple)


#: The registered degradation types (name → :class:`DegradationType`), in report order.
DEGRADATIONS: dict[str, DegradationType] = {}


def register_degradation(name: str, apply: DegradeFn, strengths: Sequence[float], *,
                         description: str = "", exact_for: Sequence[str] = (),
                         overwrite: bool = False) -> DegradationType:
    """Add a degradation type to :data:`DEGRADATIONS` (for :func:`invariance_report`).

    Parameters
    ----------
    name : str
        New name (letters, digits, ``_``, ``-``, ``×``, spaces).
    apply : callable
        ``apply(image, strength, rng) -> image`` of any shape (the report describes it with
        every family); it must not rely on global random state.
    strengths : sequence of float
        Default strengths, mildest first (at least one).
    description : str
        One line for the report (say the unit).
    exact_for : sequence of str
        Families exactly invariant to it (see :data:`veil.matching.FAMILIES`).
    overwrite : bool
        Replace an existing entry of that name.

    Returns
    -------
    DegradationType

    Raises
    ------
    VeilError
        An existing name without ``overwrite``, a non-callable, empty strengths, unknown
        families.

    Examples
    --------
    >>> t = register_degradation("double", lambda im, s, rng: im * s, (2.0,),
    ...                          exact_for=("central",), overwrite=True)
    >>> t.strengths
    (2.0,)
    >>> del DEGRADATIONS["double"]
    """
    if not isinstance(name, str) or not name.strip():
        raise VeilError(f"name must be a non-empty string, got {name!r}")
    if name in DEGRADATIONS and not check_bool(overwrite, "overwrite"):
        raise VeilError(f"degradation {name!r} is already registered; pass overwrite=True")
    if not callable(apply):
        raise VeilError("apply must be callable as apply(image, strength, rng)")
    st = tuple(check_scalar(s, "strengths entry") for s in strengths)
    if not st:
        raise VeilError("strengths is empty; give at least one strength")
    ex = tuple(check_choice(f, "exact_for entry", FAMILIES) for f in exact_for)
    entry = DegradationType(name, apply, st, description, ex)
    DEGRADATIONS[name] = entry
    return entry


def _random_sign(rng: np.random.Generator) -> int:
    return 1 if rng.random() < 0.5 else -1


def _contrast(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.contrast(im, s ** _random_sign(rng))


def _translation(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    phi = rng.uniform(0, 2 * math.pi)
    return degrade.translate(im, round(s * math.sin(phi)), round(s * math.cos(phi)))


def _scaling(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.scale(im, s ** _random_sign(rng))


def _anisotropic(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    r = s ** _random_sign(rng)
    return degrade.anisotropic_scale(im, *((r, 1.0) if rng.random() < 0.5 else (1.0, r)))


def _stretching(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.stretch(im, s ** _random_sign(rng))


def _rotation(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.rotate(im, s * _random_sign(rng))


def _gaussian(im: np.ndarray, s: float, _rng: np.random.Generator) -> np.ndarray:
    return degrade.gaussian_blur(im, s)


def _pillbox(im: np.ndarray, s: float, _rng: np.random.Generator) -> np.ndarray:
    return degrade.pillbox_blur(im, s)


def frame_mask(im: np.ndarray) -> np.ndarray:
    """Mask of the image's frame inside the zero canvas: the bounding box of its support."""
    mask = np.zeros(im.shape, dtype=bool)
    nz = im != 0
    rows, cols = np.flatnonzero(nz.any(axis=1)), np.flatnonzero(nz.any(axis=0))
    if rows.size:
        mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = True
    return mask


def _noise(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.add_noise(im, s, seed=rng, where=frame_mask(im))


def _noise_canvas(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.add_noise(im, s, seed=rng)


# levels 1, 2, 3 of the combination: every component at that level's strength
_COMBO_TRANSLATION = (4.0, 8.0, 12.0)
_COMBO_SCALING = (1.1, 1.2, 1.3)
_COMBO_NOISE = (0.0025, 0.005, 0.01)


def _combination(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    """Pose (shift, scale), then optics (contrast, blur), then sensor noise on the frame."""
    level = min(3, max(1, round(s)))
    phi = rng.uniform(0, 2 * math.pi)
    d = _COMBO_TRANSLATION[level - 1]
    dy, dx = round(d * math.sin(phi)), round(d * math.cos(phi))
    r = _COMBO_SCALING[level - 1] ** _random_sign(rng)
    eta = math.exp(rng.uniform(math.log(0.5), math.log(2.0)))
    sigma = float(level)
    # the frame travels with the image through the same geometric steps and blur
    both = np.stack([im, frame_mask(im).astype(float)], axis=-1)
    both = degrade.translate(both, dy, dx, channel_axis=-1)
    both = degrade.scale(both, r, channel_axis=-1)
    both = degrade.gaussian_blur(both, sigma, channel_axis=-1)
    out = degrade.contrast(both[..., 0], eta)
    return degrade.add_noise(out, _COMBO_NOISE[level - 1], seed=rng,
                             where=both[..., 1] > 1e-3)


# Hu's invariants are normalized for scale at fixed contrast (η_pq = μ_pq / μ00^((p+q)/2+1)
# scales as η^(−(p+q)/2)); Flusser's C is divided by μ00 (contrast, not scale, invariant).
register_degradation("contrast", _contrast, (1.5, 3.0, 10.0),
                     description="g = η f with η = s or 1/s (random)",
                     exact_for=("mellin", "central", "combined", "complex", "blur",
                                "blur_ratio", "blur_combined"))
register_degradation("translation", _translation, (4.0, 12.0, 24.0),
                     description="integer shift of s pixels in a random direction",
                     exact_for=("central", "combined", "complex", "hu", "blur",
                                "blur_ratio", "blur_combined"))
register_degradation("scaling", _scaling, (1.1, 1.25, 1.5),
                     description="uniform scaling by s or 1/s about the frame centre",
                     exact_for=("central", "combined", "complex", "hu", "blur_ratio",
                                "blur_combined"))
register_degradation("anisotropic_scaling", _anisotropic, (1.1, 1.25, 1.5),
                     description="one axis (random) scaled by s or 1/s",
                     exact_for=("combined", "blur_combined"))
register_degradation("stretching", _stretching, (1.1, 1.25, 1.5),
                     description="(x, y) -> (r x, y / r) with r = s or 1/s",
                     exact_for=("combined", "blur_combined"))
register_degradation("rotation", _rotation, (math.pi / 18, math.pi / 6, math.pi / 3),
                     description="rotation by ±s radians (10°, 30°, 60°) about the centre",
                     exact_for=("complex", "hu"))
register_degradation("gaussian_blur", _gaussian, (1.0, 3.0, 8.0),
                     description="Gaussian blur of standard deviation s pixels",
                     exact_for=("blur", "blur_ratio", "blur_combined"))
register_degradation("pillbox_blur", _pillbox, (2.0, 5.0, 10.0),
                     description="uniform-disk (defocus) blur of radius s pixels",
                     exact_for=("blur", "blur_ratio", "blur_combined"))
register_degradation("noise", _noise, (0.005, 0.0125, 0.025),
                     description="additive white Gaussian noise of σ = s (image in [0, 1]; "
                                 "the thesis's 3.18 grey levels is 0.0125) on the image's "
                                 "frame, not on the zero background")
register_degradation("noise_canvas", _noise_canvas, (0.005, 0.0125, 0.025),
                     description="the same noise on the whole canvas, zero background "
                                 "included (what an unsegmented image gives)")
register_degradation("combination", _combination, (1.0, 2.0, 3.0),
                     description="level s = 1, 2, 3: shift of (4, 8, 12) px × scaling by "
                                 "(1.1, 1.2, 1.3)^±1 × contrast η ∈ [1/2, 2] (log-uniform) × "
                                 "Gaussian blur σ = s px × noise σ = (0.0025, 0.005, 0.01) on "
                                 "the (moved, blurred) frame")
