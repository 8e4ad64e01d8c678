"""Shared constants, validation and quadrature of :mod:`veil.apsf` (a private leaf module)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import special

from .._errors import VeilError
from .._validate import check_finite, check_scalar

#: Angle one pixel subtends (radians per pixel) when none is given: 1 mrad, a typical camera
#: (a 60° horizontal field of view over about 1050 pixels).
DEFAULT_PIXEL_ANGLE: float = 1.0e-3

#: Largest kernel side :func:`kernel` renders (pixels). 2049² float64 is 34 MB; the 40° glow
#: cone at the default pixel angle needs at most 1397 pixels.
MAX_KERNEL_SIZE: int = 2049

#: Half-angle of the cone over which the angular models are calibrated, validated and rendered
#: (40°). The calibrated generalized Gaussian is not validated beyond it.
GLOW_CONE: float = math.radians(40.0)

#: Pixels per unit of the thesis's reference grid (x from −6 to 6 over 101 samples).
THESIS_PIXEL_SCALE: float = 100.0 / 12.0

#: The packaged calibration table of the ``"calibrated"`` model.
CALIBRATION_FILE: Path = Path(__file__).parents[1] / "_resources" / "apsf_calibration.json"

# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class GGDParams:
    """Shape ``p`` and standard deviation ``sigma`` of a generalized Gaussian (SPEC §4).

    ``sigma`` is the standard deviation of each 1-D factor of the separable form; the radial
    form uses the same scale ``A``. Units are those of the coordinate (radians for angles).

    Examples
    --------
    >>> g = GGDParams(p=2.0, sigma=1.0)
    >>> round(g.A, 6)  # a Gaussian: A = sqrt(2) sigma
    1.414214
    """

    p: float
    sigma: float

    def __post_init__(self) -> None:
        check_scalar(self.p, "p", low=0.0, low_open=True)
        check_scalar(self.sigma, "sigma", low=0.0, low_open=True)

    @property
    def A(self) -> float:
        """Scale ``A = sqrt(σ² Γ(1/p) / Γ(3/p))`` (computed in logs, stable for small p)."""
        return ggd_scale(float(self.p), self.sigma)


def ggd_scale(p: float, sigma: float) -> float:
    """:attr:`GGDParams.A` of ``(p, sigma)`` without argument checks."""
    return float(sigma * math.exp(0.5 * (special.gammaln(1 / p) - special.gammaln(3 / p))))


# --------------------------------------------------------------------------- validation

def check_T(T: Any, name: str = "T") -> float:
    """Optical thickness ``T > 0``."""
    return check_scalar(T, name, low=0.0, low_open=True)


def check_q(q: Any, name: str = "q") -> float:
    """Henyey–Greenstein parameter ``q`` in (0, 1)."""
    return check_scalar(q, name, low=0.0, high=1.0, low_open=True, high_open=True)


def real_array(value: Any, name: str, what: str) -> np.ndarray:
    """``value`` as a finite float64 array; ``what`` says what the numbers are."""
    # Check the dtype before converting: np.asarray(..., float) would turn '2' into 2.0, drop
    # the imaginary part of complex input (a ComplexWarning) and unpack object arrays.
    if isinstance(value, (str, bytes)) or value is None:
        raise VeilError(f"{name} must be a real number or array of {what}, "
                        f"got {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):       # ragged sequences
        raise VeilError(f"{name} must be a real number or array of {what}, "
                        f"got {value!r}") from None
    if arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be a real number or array of {what} (bool, integer "
                        f"or float), got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    check_finite(arr, name)
    return arr


def angles(theta: Any, name: str = "theta") -> np.ndarray:
    """Angles in radians as a finite float64 array."""
    return real_array(theta, name, "angles in radians")


def profile_values(profile: Any, t: np.ndarray) -> np.ndarray:
    """``profile(t)`` checked: a callable returning finite reals broadcastable to ``t``."""
    vals = np.asarray(profile(t))
    if vals.dtype.kind not in "biuf":
        raise VeilError(f"profile must return real values, got dtype {vals.dtype}")
    try:
        vals = np.broadcast_to(vals.astype(np.float64, copy=False), t.shape)
    except ValueError:
        raise VeilError(f"profile must return an array shaped like its argument {t.shape}, "
                        f"got shape {vals.shape}") from None
    if not np.all(np.isfinite(vals)):
        raise VeilError("profile returned non-finite values (NaN or Inf); it must be finite "
                        "on the angles asked for")
    return vals


def check_profile(profile: Any) -> None:
    """``profile`` must be a callable of the angle."""
    if not callable(profile):
        raise VeilError(f"profile must be a callable profile(theta) -> array, "
                        f"got {profile!r}")


# --------------------------------------------------------------------------- quadrature

def hg_mu(mu: np.ndarray, q: float) -> np.ndarray:
    """Henyey–Greenstein phase function of the cosine ``mu`` (no argument checks)."""
    return (1.0 - q * q) / (4.0 * np.pi * (1.0 + q * q - 2.0 * q * mu) ** 1.5)

GL_X, GL_W = np.polynomial.legendre.leggauss(8)


def integrate_sphere(fun: Callable[[np.ndarray], np.ndarray], edges: np.ndarray) -> np.ndarray:
    """Cumulative ∫ fun(θ) 2π sin θ dθ over the panels ``edges`` (Gauss–Legendre, 8 nodes)."""
    lo, hi = edges[:-1, None], edges[1:, None]
    t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * GL_X
    vals = fun(t) * 2.0 * np.pi * np.sin(t)
    return np.cumsum(0.5 * (hi[:, 0] - lo[:, 0]) * (vals @ GL_W))


def check_nn_T(T: Any) -> float:
    """``T > 1``, the domain of the Narasimhan–Nayar series."""
    T = check_T(T)
    if T <= 1.0:
        raise VeilError(f"T={T:g}: the Narasimhan–Nayar series needs T > 1; its terms decay "
                        "like T^-m (g_(m+1)/g_m → 1/T), so it diverges for T < 1 and is "
                        "degenerate at T = 1. Use model='calibrated' or monte_carlo() instead")
    return T
