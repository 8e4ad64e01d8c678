"""Comparing angular profiles: bin averages, the normalized L1 distance, half-energy angles."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_scalar
from ._common import (
    GL_W,
    GL_X,
    GLOW_CONE,
    angles,
    check_profile,
    integrate_sphere,
    profile_values,
    real_array,
)

__all__ = ["bin_average", "half_energy_angle", "profile_l1"]


def bin_average(profile: Callable[[np.ndarray], np.ndarray], edges: Any) -> np.ndarray:
    """Solid-angle average of an angular profile over each bin ``[edges[i], edges[i+1]]``.

    Gauss–Legendre (8 nodes per bin) on ``profile(θ) sin θ``; used to compare models with the
    binned oracle on equal terms.

    Parameters
    ----------
    profile : callable
        ``profile(theta) -> array``: finite real values, shaped like (or broadcastable to) its
        argument of angles in radians.
    edges : array_like
        Bin edges in radians: 1-D, at least two, strictly increasing, within [0, π].

    Returns
    -------
    ndarray
        ``len(edges) − 1`` bin averages (per steradian, like ``profile``).

    Raises
    ------
    VeilError
        ``profile`` not callable or returning non-finite / non-real values; ``edges`` not
        real, not finite, not 1-D, fewer than two, not strictly increasing or outside [0, π].

    Examples
    --------
    >>> e = np.array([0.0, 0.5, 1.0])
    >>> np.round(bin_average(lambda t: np.ones_like(t), e), 12)
    array([1., 1.])
    """
    check_profile(profile)
    e = angles(edges, "edges")
    if e.ndim != 1 or e.size < 2:
        raise VeilError(f"edges must be a 1-D array of at least 2 bin edges, got shape "
                        f"{e.shape}")
    if np.any(np.diff(e) <= 0) or e[0] < 0.0 or e[-1] > math.pi:
        raise VeilError("edges must be strictly increasing angles in radians within "
                        f"[0, pi], got {e[0]:g} .. {e[-1]:g}"
                        + (" (not increasing)" if np.any(np.diff(e) <= 0) else ""))
    lo, hi = e[:-1, None], e[1:, None]
    t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * GL_X
    num = 0.5 * (hi[:, 0] - lo[:, 0]) * ((profile_values(profile, t) * np.sin(t)) @ GL_W)
    return num / (np.cos(e[:-1]) - np.cos(e[1:]))


def profile_l1(model: Any, reference: Any, solid_angle: Any) -> float:
    """Normalized L1 distance ``Σ |m̂ − r̂| ΔΩ`` between two binned profiles (each scaled to
    unit energy over the bins given), in [0, 2]; the fidelity measure of ``docs/apsf.md``.

    Parameters
    ----------
    model, reference : array_like
        Binned profiles (1-D, finite, real), one value per bin, each with a positive energy
        ``Σ profile · solid_angle``.
    solid_angle : array_like
        Solid angle of each bin (sr): 1-D, finite, non-negative, the same length.

    Returns
    -------
    float

    Raises
    ------
    VeilError
        Non-real, non-finite, empty or not 1-D input, lengths that differ, a negative solid
        angle, or a profile whose energy over the bins is not positive (it cannot be scaled to
        unit energy).

    Examples
    --------
    >>> profile_l1([1, 1], [2, 2], [0.5, 0.5])
    0.0
    """
    m = real_array(model, "model", "binned profile values")
    r = real_array(reference, "reference", "binned profile values")
    w = real_array(solid_angle, "solid_angle", "bin solid angles (sr)")
    for name, a in (("model", m), ("reference", r), ("solid_angle", w)):
        if a.ndim != 1 or a.size == 0:
            raise VeilError(f"{name} must be a non-empty 1-D array (one value per bin), "
                            f"got shape {a.shape}")
    if not m.size == r.size == w.size:
        raise VeilError(f"model, reference and solid_angle must have the same length (one "
                        f"value per bin), got {m.size}, {r.size} and {w.size}")
    if np.any(w < 0):
        raise VeilError("solid_angle must be non-negative (sr)")
    em, er = float(np.sum(m * w)), float(np.sum(r * w))
    for name, en in (("model", em), ("reference", er)):
        if not en > 0:
            raise VeilError(f"{name} has energy sum({name} * solid_angle) = {en:g}; it must "
                            "be positive to scale the profile to unit energy")
    return float(np.sum(np.abs(m / em - r / er) * w))


def half_energy_angle(profile: Callable[[np.ndarray], np.ndarray], within: float = GLOW_CONE
                      ) -> float:
    """Angle (radians) enclosing half of a profile's energy within the cone ``within``.

    Parameters
    ----------
    profile : callable
        ``profile(theta) -> array`` of finite real values (angles in radians).
    within : float
        Cone half-angle in radians, in (0, π]; default :data:`GLOW_CONE` (40°).

    Returns
    -------
    float

    Raises
    ------
    VeilError
        ``profile`` not callable or returning non-finite values, ``within`` outside (0, π],
        or a profile with no positive energy within the cone.

    Examples
    --------
    >>> flat = half_energy_angle(lambda t: np.ones_like(t), np.radians(40))
    >>> round(float(np.degrees(flat)), 2)  # arccos((1 + cos 40°) / 2)
    27.99
    """
    check_profile(profile)
    within = check_scalar(within, "within", low=0.0, high=math.pi, low_open=True)
    edges = np.concatenate([[0.0], np.geomspace(within * 1e-6, within, 2000)])
    cum = integrate_sphere(lambda t: profile_values(profile, t), edges)
    if not cum[-1] > 0:
        raise VeilError(f"profile has energy {cum[-1]:g} within {within:g} rad; the "
                        "half-energy angle needs a positive energy")
    return float(np.interp(0.5 * cum[-1], np.concatenate([[0.0], cum]), edges))
