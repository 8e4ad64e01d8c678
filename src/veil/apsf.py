"""Atmospheric point spread functions (SPEC §4, thesis chapter 2).

The glow of a point source seen through a scattering medium of optical thickness ``T``
(``T = β d``) with Henyey–Greenstein forward-scattering parameter ``q``. Four models:

- :func:`nn_apsf` — the Narasimhan–Nayar Legendre series (CVPR 2003), the reference model of the
  thesis. Measured here, it is about twice too broad against a photon simulation.
- :func:`ggd_apsf` — the thesis's generalized-Gaussian kernel with its parameter rule
  ``p = kT``, ``σ = (1 − q)/q`` (in radians, or in the thesis's unit-less grid units).
  It fits neither the simulation nor the series; it is kept to reproduce the thesis.
- :func:`calibrated_apsf` — a generalized Gaussian in angle whose ``(p, σ)`` are interpolated
  from fits to the photon Monte Carlo oracle (``data/apsf_calibration.json``). This is the
  default model of :func:`kernel`.
- :func:`monte_carlo` — the oracle itself: a vectorized backward photon-transport simulation.

Profiles are functions of the angle ``θ`` (radians) from the source direction and describe the
*scattered* light only; the unscattered light (fraction ``exp(−T)``) is a delta at ``θ = 0`` that
:func:`kernel` adds on request (``include_direct=True``).

Units of the radiance profiles of :func:`monte_carlo` and :func:`calibrated_apsf`: radiance per
steradian relative to the unattenuated irradiance ``1 / (4π d²)`` of the source, so that the
direct light is ``exp(−T)`` and the integral of the profile over a cone is the scattered
fraction reaching the observer from that cone (:func:`scattered_fraction`).

Kernels on the pixel grid use an equidistant (f-θ) projection: a pixel ``ρ`` pixels from the
centre sees the angle ``θ = ρ · pixel_angle`` and the solid angle ``pixel_angle² sin θ / θ``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy import special

from ._errors import VeilError
from ._validate import check_bool, check_choice, check_finite, check_int, check_scalar

__all__ = [
    "CALIBRATION_FILE",
    "DEFAULT_PIXEL_ANGLE",
    "GLOW_CONE",
    "MAX_KERNEL_SIZE",
    "THESIS_PIXEL_SCALE",
    "WEATHER",
    "GGDParams",
    "MonteCarloResult",
    "Weather",
    "bin_average",
    "calibrated_apsf",
    "calibrated_params",
    "calibrated_range",
    "calibration_table",
    "energy_weights",
    "ggd",
    "ggd_apsf",
    "ggd_mellin",
    "glow_shape_point",
    "glow_weights",
    "half_energy_angle",
    "hg_phase",
    "kernel",
    "monte_carlo",
    "nn_apsf",
    "nn_terms",
    "profile_l1",
    "scattered_fraction",
    "thesis_params",
]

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
CALIBRATION_FILE: Path = Path(__file__).with_name("_resources") / "apsf_calibration.json"

_MODELS = ("calibrated", "ggd", "thesis", "nn")
_FORMS = ("radial", "separable")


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
        p = float(self.p)
        return float(self.sigma * math.exp(0.5 * (special.gammaln(1 / p) - special.gammaln(3 / p))))


@dataclass(frozen=True)
class Weather:
    """A weather class: Narasimhan–Nayar q range and typical visibility (SPEC §4, §5.1).

    ``visibility_range_m`` is the meteorological range (Koschmieder, ε = 0.02) in metres;
    ``q`` is the typical forward-scattering parameter, the middle of ``q_range``.
    """

    name: str
    q_range: tuple[float, float]
    q: float
    visibility_range_m: tuple[float, float]
    description: str = ""


WEATHER: Mapping[str, Weather] = MappingProxyType({
    "air": Weather("air", (0.0, 0.2), 0.1, (10_000.0, 300_000.0),
                   "clean air, Rayleigh scattering (β ≈ 0.012 km⁻¹ at 550 nm)"),
    "aerosol": Weather("aerosol", (0.2, 0.7), 0.45, (5_000.0, 50_000.0),
                       "small particles, light haze"),
    "haze": Weather("haze", (0.7, 0.8), 0.75, (1_000.0, 10_000.0), "haze, V 1–10 km"),
    "mist": Weather("mist", (0.8, 0.85), 0.825, (500.0, 1_000.0), "mist, V 0.5–1 km"),
    "fog": Weather("fog", (0.85, 0.9), 0.875, (30.0, 500.0), "fog, V below 0.5–1 km"),
    "rain": Weather("rain", (0.9, 1.0), 0.95, (500.0, 10_000.0),
                    "rain, large drops (strongly forward scattering)"),
})
"""Weather classes, name → :class:`Weather` (q ranges from Narasimhan & Nayar, SPEC §4)."""


# --------------------------------------------------------------------------- validation

def _check_T(T: Any, name: str = "T") -> float:
    return check_scalar(T, name, low=0.0, low_open=True)


def _check_q(q: Any, name: str = "q") -> float:
    return check_scalar(q, name, low=0.0, high=1.0, low_open=True, high_open=True)


def _real(value: Any, name: str, what: str) -> np.ndarray:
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


def _angles(theta: Any, name: str = "theta") -> np.ndarray:
    return _real(theta, name, "angles in radians")


def _profile_values(profile: Any, t: np.ndarray) -> np.ndarray:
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


def _check_profile(profile: Any) -> None:
    if not callable(profile):
        raise VeilError(f"profile must be a callable profile(theta) -> array, "
                        f"got {profile!r}")


# --------------------------------------------------------------------------- phase function

def hg_phase(theta: Any, q: float) -> np.ndarray:
    """Henyey–Greenstein phase function, normalized over the sphere.

    ``P(θ) = (1 − q²) / (4π (1 + q² − 2q cos θ)^{3/2})`` so that ``∫ P dΩ = 1`` (SPEC §4).

    Parameters
    ----------
    theta : array_like
        Scattering angle(s) in radians.
    q : float
        Forward-scattering parameter (mean cosine), in (0, 1).

    Returns
    -------
    ndarray
        Phase function per steradian, shape of ``theta``.

    Raises
    ------
    VeilError
        ``q`` outside (0, 1), or a non-finite or non-real (complex, object, string) angle.

    References
    ----------
    Henyey, L. G. & Greenstein, J. L. (1941). Diffuse radiation in the galaxy. ApJ 93, 70–83.

    Examples
    --------
    >>> from scipy.integrate import quad
    >>> val, _ = quad(lambda t: 2 * np.pi * np.sin(t) * hg_phase(t, 0.8), 0, np.pi, points=[0.05])
    >>> round(val, 6)
    1.0
    """
    q = _check_q(q)
    th = _angles(theta)
    return _hg_mu(np.cos(th), q)


def _hg_mu(mu: np.ndarray, q: float) -> np.ndarray:
    return (1.0 - q * q) / (4.0 * np.pi * (1.0 + q * q - 2.0 * q * mu) ** 1.5)


# --------------------------------------------------------------------------- Narasimhan–Nayar

def _nn_coefficients(T: float, q: float, tol: float, max_terms: int) -> np.ndarray:
    """Legendre coefficients c_m = g_m + g_{m+1} with an adaptive, bounded tail."""
    # g_m = exp(-β_m T - (m+1) log T); β_m = (2m+1)/m (1 - q^{m-1}); g_0 = 0.
    # Tail bound: |L_m| ≤ 1 and β_m ≥ 2 (1 − q^{M−1}) for m ≥ M, so
    # Σ_{m≥M} (g_m + g_{m+1}) ≤ 2 e^{−2(1−q^{M−1})T} T^{−(M+1)} / (1 − 1/T).
    m = np.arange(1, max_terms + 2, dtype=np.float64)
    beta = (2.0 * m + 1.0) / m * -np.expm1((m - 1.0) * math.log(q))
    log_g = -beta * T - (m + 1.0) * math.log(T)
    g = np.concatenate([[0.0], np.exp(log_g)])        # g[0] = g_0 = 0, g[m] = g_m
    c = g[:-1] + g[1:]                                # c[m] for m = 0..max_terms
    total = float(np.sum(c))                          # the series at μ = 1 (L_m(1) = 1)
    M = np.arange(1, max_terms + 1, dtype=np.float64)
    bound = (2.0 * np.exp(2.0 * np.expm1((M - 1.0) * math.log(q)) * T - (M + 1.0) * math.log(T))
             / (1.0 - 1.0 / T))
    ok = np.nonzero(bound <= tol * abs(total))[0]
    if ok.size == 0:
        raise VeilError(f"the Narasimhan–Nayar series does not reach tol={tol:g} within "
                        f"{max_terms} terms at T={T:g}; it converges like T^-m, use a larger T "
                        "or a larger max_terms")
    n_terms = int(M[ok[0]])                           # terms m = 0..n_terms-1
    return c[:n_terms]


def nn_terms(T: float, q: float, *, tol: float = 1e-12, max_terms: int = 20_000) -> int:
    """Number of Legendre terms :func:`nn_apsf` sums for a relative tolerance ``tol``.

    The tail beyond the returned count is bounded by ``tol`` times the series at θ = 0.

    Examples
    --------
    >>> nn_terms(2.0, 0.9, tol=1e-14) < nn_terms(1.2, 0.9, tol=1e-14)
    True
    """
    T = _nn_check_T(T)
    q = _check_q(q)
    return int(_nn_coefficients(T, q, float(tol), int(max_terms)).size)


def _nn_check_T(T: Any) -> float:
    T = _check_T(T)
    if T <= 1.0:
        raise VeilError(f"T={T:g}: the Narasimhan–Nayar series needs T > 1; its terms decay "
                        "like T^-m (g_(m+1)/g_m → 1/T), so it diverges for T < 1 and is "
                        "degenerate at T = 1. Use model='calibrated' or monte_carlo() instead")
    return T


def nn_apsf(theta: Any, T: float, q: float, terms: int | None = None, *,
            tol: float = 1e-12) -> np.ndarray:
    """Narasimhan–Nayar APSF: the Legendre series of the multiply scattered light.

    ``I(T, μ) = Σ_{m≥0} (g_m(T) + g_{m+1}(T)) L_m(μ)``, ``μ = cos θ``,
    ``g_m = exp(−β_m T − (m + 1) log T)``, ``β_m = ((2m + 1)/m)(1 − q^{m−1})``, ``g_0 = 0``,
    with ``I0 = 1`` (SPEC §4).

    Parameters
    ----------
    theta : array_like
        Angle(s) from the source direction, radians.
    T : float
        Optical thickness, > 1 (see Raises).
    q : float
        Forward-scattering parameter in (0, 1).
    terms : int, optional
        Number of Legendre terms (m = 0 .. terms−1). Default: chosen adaptively so that the
        bounded tail is below ``tol`` times the value at θ = 0 (about 160 terms at T = 1.2,
        40 at T = 2, 20 at T = 4 for 1e-14).
    tol : float
        Relative tolerance of the adaptive count.

    Returns
    -------
    ndarray
        The series (arbitrary units, ``I0 = 1``), shape of ``theta``.

    Raises
    ------
    VeilError
        ``T ≤ 1`` (the series diverges for T < 1 and is degenerate at 1), ``q`` outside
        (0, 1), a non-finite or non-real angle, or ``terms < 1``.

    Warnings
    --------
    Measured against the photon simulation (:func:`monte_carlo`, ``docs/apsf.md``) the series is
    far too broad within 40°: its half-energy angle is 25–27.5° at every (T, q) of the grid (a
    nearly flat profile) against 3–27° (median 15°) for the simulation; L1 median 0.61. Use it
    to reproduce the thesis, not as physics.

    References
    ----------
    Narasimhan, S. G. & Nayar, S. K. (2003). Shedding light on the weather. CVPR, eq. 6–8.

    Examples
    --------
    >>> I = nn_apsf([0.0, 0.5], 2.0, 0.9)
    >>> bool(I[0] > I[1] > 0)
    True
    """
    T = _nn_check_T(T)
    q = _check_q(q)
    th = _angles(theta)
    if terms is None:
        c = _nn_coefficients(T, q, float(tol), 20_000)
    else:
        n = check_int(terms, "terms", minimum=1, maximum=100_000)
        c = _nn_coefficients(T, q, math.inf, n)[:n]
        if c.size < n:  # pragma: no cover - _nn_coefficients returns at least one term
            c = np.pad(c, (0, n - c.size))
    return np.polynomial.legendre.legval(np.cos(th), c)


# --------------------------------------------------------------------------- GGD

def thesis_params(T: float, q: float, *, k: float = 0.5) -> GGDParams:
    """The thesis's parameter rule: ``p = k T``, ``σ = (1 − q)/q`` (SPEC §4).

    Warnings
    --------
    The rule fits neither the photon simulation nor the Narasimhan–Nayar series (normalized
    L1 distance to the simulation 0.12–1.5 within 40°, median 0.31, over the calibration grid;
    ``docs/apsf.md``). Kept to reproduce the thesis.

    Examples
    --------
    >>> thesis_params(2.0, 0.8)
    GGDParams(p=1.0, sigma=0.25)
    """
    T = _check_T(T)
    q = _check_q(q)
    k = check_scalar(k, "k", low=0.0, low_open=True)
    return GGDParams(p=k * T, sigma=(1.0 - q) / q)


def ggd(x: Any, p: float, sigma: float, *, y: Any = None, form: str = "radial") -> np.ndarray:
    """Generalized-Gaussian density on the plane, normalized to integrate to 1.

    Separable: ``h(x, y) = exp(−(|x|^p + |y|^p)/A^p) / (2 Γ(1 + 1/p) A)²`` (each factor a 1-D
    generalized Gaussian of standard deviation ``σ``). Radial:
    ``h(r) = exp(−(r/A)^p) p / (2π A² Γ(2/p))`` with ``r = sqrt(x² + y²)``. Both use
    ``A = sqrt(σ² Γ(1/p)/Γ(3/p))``.

    Parameters
    ----------
    x : array_like
        Coordinate (radial form without ``y``: the radius).
    p, sigma : float
        Shape (> 0) and standard deviation (> 0).
    y : array_like, optional
        Second coordinate, broadcast with ``x``; required by the separable form.
    form : {"radial", "separable"}

    Returns
    -------
    ndarray

    Raises
    ------
    VeilError
        Non-positive ``p`` or ``sigma``, non-finite or non-real coordinates, separable
        without ``y``.

    Examples
    --------
    >>> from scipy.integrate import quad
    >>> h1 = lambda t: np.exp(-(abs(t) / GGDParams(0.7, 1.0).A) ** 0.7)
    >>> var = quad(lambda t: t * t * h1(t), -np.inf, np.inf)[0] / quad(h1, -np.inf, np.inf)[0]
    >>> round(var, 6)
    1.0
    """
    prm = GGDParams(float(check_scalar(p, "p", low=0.0, low_open=True)),
                    float(check_scalar(sigma, "sigma", low=0.0, low_open=True)))
    form = check_choice(form, "form", _FORMS)
    xa = _angles(x, "x")
    P, A = prm.p, prm.A
    if form == "separable":
        if y is None:
            raise VeilError("form='separable' needs both x and y coordinates")
        ya = _angles(y, "y")
        norm = (2.0 * special.gamma(1.0 + 1.0 / P) * A) ** 2
        return np.exp(-(np.abs(xa / A) ** P + np.abs(ya / A) ** P)) / norm
    r = np.abs(xa) if y is None else np.hypot(xa, _angles(y, "y"))
    log_norm = math.log(2.0 * math.pi * A * A / P) + special.gammaln(2.0 / P)
    return np.exp(-((r / A) ** P) - log_norm)


def ggd_mellin(s: Any, p: float, sigma: float) -> np.ndarray:
    """Closed-form Mellin transform ``∫₀^∞ x^{s−1} exp(−(x/A)^p) dx = A^s Γ(s/p) / p``.

    The unnormalized 1-D generalized Gaussian over the positive half-line (SPEC §4); the
    separable 2-D kernel's transform over the positive quadrant is the product of two.

    Parameters
    ----------
    s : array_like
        Real orders, > 0.
    p, sigma : float

    Raises
    ------
    VeilError
        ``s ≤ 0`` (the integral diverges), a non-real ``s``, non-positive ``p`` or ``sigma``.

    Examples
    --------
    >>> from scipy.integrate import quad
    >>> A = GGDParams(0.5, 0.2).A
    >>> num = quad(lambda x: x ** 1.5 * np.exp(-(x / A) ** 0.5), 0, np.inf)[0]
    >>> bool(np.isclose(ggd_mellin(2.5, 0.5, 0.2), num, rtol=1e-6))
    True
    """
    prm = GGDParams(float(check_scalar(p, "p", low=0.0, low_open=True)),
                    float(check_scalar(sigma, "sigma", low=0.0, low_open=True)))
    sa = _real(s, "s", "real Mellin orders")
    if np.any(sa <= 0):
        raise VeilError("s must be > 0: the Mellin transform of the generalized Gaussian "
                        "diverges at x = 0 for s <= 0")
    return np.exp(sa * math.log(prm.A) + special.gammaln(sa / prm.p)) / prm.p


def ggd_apsf(theta: Any, T: float, q: float, *, k: float = 0.5, form: str = "radial",
             y: Any = None) -> np.ndarray:
    """The thesis's GGD APSF: :func:`ggd` with ``p = kT``, ``σ = (1 − q)/q`` (SPEC §4).

    ``theta`` (and ``y`` for the separable form) are in the units of σ: radians when the rule
    is read in angle, grid units for the thesis's own unit-less grid (see :func:`kernel`,
    ``model="thesis"``). Normalized to integrate to 1 over the plane.

    Warnings
    --------
    Neither the parameter rule nor the units come with a physical derivation; against the photon
    simulation the rule is off by L1 0.12–1.5 within 40° (``docs/apsf.md``).

    References
    ----------
    The thesis, chapter 2 (ICCV 2007); SPEC §4.

    Examples
    --------
    >>> h = ggd_apsf([0.0, 0.1], 2.0, 0.9)
    >>> bool(h[0] > h[1])
    True
    """
    prm = thesis_params(T, q, k=k)
    return ggd(theta, prm.p, prm.sigma, y=y, form=form)


# --------------------------------------------------------------------------- calibration

@functools.lru_cache(maxsize=4)
def _load_calibration(path: str) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise VeilError(f"cannot read the APSF calibration table {path}: {exc}") from None
    from scipy.interpolate import RectBivariateSpline

    Tg = np.asarray(data["T"], dtype=float)
    qg = np.asarray(data["q"], dtype=float)
    kx, ky = min(3, Tg.size - 1), min(3, qg.size - 1)

    def spline(values: Any) -> RectBivariateSpline:
        return RectBivariateSpline(np.log(Tg), qg, np.log(np.asarray(values, dtype=float)),
                                   kx=kx, ky=ky, s=0)

    cones = np.radians(np.asarray(data["cone_deg"], dtype=float))
    frac = np.asarray(data["fraction"], dtype=float)       # (nT, nq, ncone)
    return {
        "data": data, "T": Tg, "q": qg, "p": spline(data["p"]), "sigma": spline(data["sigma"]),
        "cones": cones, "fraction": [spline(frac[:, :, i]) for i in range(cones.size)],
    }


def calibration_table() -> dict[str, Any]:
    """The packaged calibration table (a copy of the JSON content of
    ``data/apsf_calibration.json``: grid, fitted ``p`` and ``σ`` in radians, fit quality,
    scattered fractions per cone, photons, seed, veil version, date)."""
    return json.loads(json.dumps(_load_calibration(str(CALIBRATION_FILE))["data"]))


def _calib_check(T: float, q: float) -> dict[str, Any]:
    cal = _load_calibration(str(CALIBRATION_FILE))
    Tg, qg = cal["T"], cal["q"]
    if not (Tg[0] - 1e-12 <= T <= Tg[-1] + 1e-12):
        raise VeilError(f"T={T:g} is outside the calibrated range [{Tg[0]:g}, {Tg[-1]:g}] of "
                        "the calibrated APSF; use model='ggd' or 'nn', or monte_carlo()")
    if not (qg[0] - 1e-12 <= q <= qg[-1] + 1e-12):
        raise VeilError(f"q={q:g} is outside the calibrated range [{qg[0]:g}, {qg[-1]:g}] of "
                        "the calibrated APSF; use model='ggd' or 'nn', or monte_carlo()")
    return cal


def calibrated_params(T: float, q: float) -> GGDParams:
    """GGD parameters (p, σ in radians) of the calibrated model at ``(T, q)``.

    Bicubic spline interpolation of ``log p`` and ``log σ`` over ``(log T, q)`` between the
    Monte Carlo fits of ``data/apsf_calibration.json``.

    Raises
    ------
    VeilError
        ``(T, q)`` outside the calibrated grid (no extrapolation).

    Examples
    --------
    >>> g = calibrated_params(3.0, 0.85)
    >>> bool(0 < g.p < 2 and 0 < g.sigma < 1)
    True
    """
    T = _check_T(T)
    q = _check_q(q)
    cal = _calib_check(T, q)
    lt = math.log(T)
    return GGDParams(p=float(np.exp(cal["p"](lt, q)[0, 0])),
                     sigma=float(np.exp(cal["sigma"](lt, q)[0, 0])))


def scattered_fraction(T: float, q: float, *, within: float = GLOW_CONE) -> float:
    """Scattered energy reaching the observer, relative to the unattenuated direct light.

    The light scattered into the observer from directions within ``within`` radians of the
    source direction, in units of the clear-air irradiance ``1/(4π d²)`` — the number to put
    beside the unscattered ``exp(−T)`` (SPEC §4). Interpolated (bicubic in ``(log T, q)`` and
    monotone in the cone angle) from the Monte Carlo calibration.

    Parameters
    ----------
    T, q : float
        Optical thickness and forward-scattering parameter (inside the calibrated grid).
    within : float
        Cone half-angle in radians, in (0, π]; default :data:`GLOW_CONE` (40°), the extent of
        the calibrated glow kernel. ``math.pi`` gives all the scattered light.

    Raises
    ------
    VeilError
        Out-of-range ``T``, ``q`` or ``within``.

    Warnings
    --------
    In an infinite non-absorbing medium the total scattered light grows like ``3(1 − q)T``
    (diffusion) and most of it arrives from far off the source direction; only the light
    within the imaged cone belongs in a kernel.

    Examples
    --------
    >>> bool(scattered_fraction(2.0, 0.9) > 0)
    True
    """
    T = _check_T(T)
    q = _check_q(q)
    within = check_scalar(within, "within", low=0.0, high=math.pi, low_open=True)
    cal = _calib_check(T, q)
    lt = math.log(T)
    cones = cal["cones"]
    vals = np.array([float(np.exp(s(lt, q)[0, 0])) for s in cal["fraction"]])
    from scipy.interpolate import PchipInterpolator

    # Energy within a cone grows from 0 at θ = 0; interpolate monotonically.
    xs = np.concatenate([[0.0], cones])
    ys = np.maximum.accumulate(np.concatenate([[0.0], vals]))
    return float(PchipInterpolator(xs, ys)(within))


def calibrated_apsf(theta: Any, T: float, q: float) -> np.ndarray:
    """Calibrated APSF: a generalized Gaussian in angle fitted to the photon simulation.

    ``L(θ) = S · exp(−(θ/A)^p) / ∫_{θ<40°} exp(−(θ/A)^p) dΩ`` for θ ≤ 40° and 0 beyond, with
    ``(p, σ)`` from :func:`calibrated_params` and ``S = scattered_fraction(T, q)``: radiance
    per steradian relative to the clear-air irradiance, comparable with
    :attr:`MonteCarloResult.radiance`.

    Parameters
    ----------
    theta : array_like
        Angle(s) from the source direction, radians.
    T, q : float
        Inside the calibrated grid (see :func:`calibration_table`).

    Returns
    -------
    ndarray

    Raises
    ------
    VeilError
        Outside the calibrated grid, or a non-finite or non-real angle.

    Warnings
    --------
    Validated within 40° only (normalized L1 distances in ``docs/apsf.md``). One generalized
    Gaussian cannot follow both the ``1/θ`` cusp and the broad multiple-scattering pedestal of
    strongly forward-scattering media: over the calibration grid at q ≥ 0.9 the normalized L1
    to the oracle is 0.017–0.070 (median 0.045; up to 0.060 even for the best GGD fitted to
    each run, and 10× the photons do not change it), at q ≤ 0.85 it is 0.014–0.047 (median
    0.021). The cusp at θ = 0 is finite here while the true glow grows like 1/θ.

    Examples
    --------
    >>> L = calibrated_apsf([0.01, 0.3], 2.0, 0.9)
    >>> bool(L[0] > L[1] > 0)
    True
    """
    th = _angles(theta)
    prm = calibrated_params(T, q)
    S = scattered_fraction(T, q)
    norm = _cone_integral(prm.p, prm.A, GLOW_CONE)
    out = S * np.exp(-((np.abs(th) / prm.A) ** prm.p)) / norm
    return np.where(np.abs(th) <= GLOW_CONE, out, 0.0)


def _cone_integral(p: float, A: float, cone: float, n: int = 4000) -> float:
    """∫_{θ<cone} exp(−(θ/A)^p) 2π sin θ dθ by Gauss–Legendre in log-spaced panels."""
    edges = np.concatenate([[0.0], np.geomspace(cone * 1e-7, cone, 200)])
    return _integrate_sphere(lambda t: np.exp(-((t / A) ** p)), edges)[-1]


_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def _integrate_sphere(fun: Callable[[np.ndarray], np.ndarray], edges: np.ndarray) -> np.ndarray:
    """Cumulative ∫ fun(θ) 2π sin θ dθ over the panels ``edges`` (Gauss–Legendre, 8 nodes)."""
    lo, hi = edges[:-1, None], edges[1:, None]
    t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _GL_X
    vals = fun(t) * 2.0 * np.pi * np.sin(t)
    return np.cumsum(0.5 * (hi[:, 0] - lo[:, 0]) * (vals @ _GL_W))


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
    _check_profile(profile)
    e = _angles(edges, "edges")
    if e.ndim != 1 or e.size < 2:
        raise VeilError(f"edges must be a 1-D array of at least 2 bin edges, got shape "
                        f"{e.shape}")
    if np.any(np.diff(e) <= 0) or e[0] < 0.0 or e[-1] > math.pi:
        raise VeilError("edges must be strictly increasing angles in radians within "
                        f"[0, pi], got {e[0]:g} .. {e[-1]:g}"
                        + (" (not increasing)" if np.any(np.diff(e) <= 0) else ""))
    lo, hi = e[:-1, None], e[1:, None]
    t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _GL_X
    num = 0.5 * (hi[:, 0] - lo[:, 0]) * ((_profile_values(profile, t) * np.sin(t)) @ _GL_W)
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
    m = _real(model, "model", "binned profile values")
    r = _real(reference, "reference", "binned profile values")
    w = _real(solid_angle, "solid_angle", "bin solid angles (sr)")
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
    _check_profile(profile)
    within = check_scalar(within, "within", low=0.0, high=math.pi, low_open=True)
    edges = np.concatenate([[0.0], np.geomspace(within * 1e-6, within, 2000)])
    cum = _integrate_sphere(lambda t: _profile_values(profile, t), edges)
    if not cum[-1] > 0:
        raise VeilError(f"profile has energy {cum[-1]:g} within {within:g} rad; the "
                        "half-energy angle needs a positive energy")
    return float(np.interp(0.5 * cum[-1], np.concatenate([[0.0], cum]), edges))


# --------------------------------------------------------------------------- kernels

def energy_weights(T: float, q: float) -> tuple[float, float]:
    """``(direct, scattered) = (exp(−T), scattered_fraction(T, q))`` (SPEC §4).

    Both relative to the clear-air irradiance; the image-formation kernel is
    ``direct · δ + scattered · h_glow``.

    Examples
    --------
    >>> d, s = energy_weights(2.0, 0.9)
    >>> round(d, 6)
    0.135335
    """
    T = _check_T(T)
    return float(math.exp(-T)), scattered_fraction(T, q)


@functools.lru_cache(maxsize=1)
def calibrated_range() -> tuple[tuple[float, float], tuple[float, float]]:
    """``((T_min, T_max), (q_min, q_max))`` of the packaged calibration grid.

    The one home of the range every renderer (NumPy, ``veil.augment``, ``veil.torch``)
    clamps to; see :func:`glow_weights` and :func:`glow_shape_point`.

    Examples
    --------
    >>> (t_lo, t_hi), (q_lo, q_hi) = calibrated_range()
    >>> bool(0 < t_lo < t_hi and 0 < q_lo < q_hi < 1)
    True
    """
    cal = _load_calibration(str(CALIBRATION_FILE))
    Tg, qg = cal["T"], cal["q"]
    return (float(Tg[0]), float(Tg[-1])), (float(qg[0]), float(qg[-1]))


def glow_shape_point(T: float, q: float) -> tuple[float, float]:
    """The ``(T, q)`` at which the glow kernel's *shape* is taken: clamped to the grid.

    Media whose optical thickness leaves the calibrated grid (thin fog near the camera,
    very thick far away) use the nearest calibrated shape; their energy follows
    :func:`glow_weights`.

    Examples
    --------
    >>> glow_shape_point(0.2, 0.5) == (calibrated_range()[0][0], calibrated_range()[1][0])
    True
    """
    T = check_scalar(T, "T", low=0.0)
    q = _check_q(q)
    (lo, hi), (qlo, qhi) = calibrated_range()
    return min(max(T, lo), hi), min(max(q, qlo), qhi)


@functools.lru_cache(maxsize=4096)
def _glow_weights_cached(T: float, q: float) -> tuple[float, float]:
    if T <= 0.0:
        return 1.0, 0.0
    (lo, hi), (qlo, qhi) = calibrated_range()
    qc = min(max(q, qlo), qhi)
    direct = math.exp(-T)
    if T < lo:
        # single scattering: S ∝ 1 − exp(−T), anchored at the grid's first value
        s_lo = energy_weights(lo, qc)[1]
        return direct, s_lo * (1.0 - direct) / (1.0 - math.exp(-lo))
    if T > hi:
        # log-linear with the grid's last slope, never growing
        s_hi = energy_weights(hi, qc)[1]
        s_in = energy_weights(0.8 * hi, qc)[1]
        slope = min(0.0, math.log(max(s_hi, 1e-300) / max(s_in, 1e-300)) / (0.2 * hi))
        return direct, s_hi * math.exp(slope * (T - hi))
    return direct, energy_weights(T, qc)[1]


def glow_weights(T: float, q: float) -> tuple[float, float]:
    """``(direct, scattered)`` energy of the image-formation kernel for any ``T ≥ 0``.

    :func:`energy_weights` inside the calibrated grid, extended beyond it — the one rule
    every renderer uses: ``q`` is clamped to the grid; below the smallest T the scattered
    fraction follows single scattering, ``S ∝ 1 − exp(−T)``, from the grid's first value;
    above the largest it is extrapolated log-linearly in T with the grid's last slope
    (never growing); ``T = 0`` gives ``(1, 0)``.

    Examples
    --------
    >>> glow_weights(0.0, 0.9)
    (1.0, 0.0)
    >>> glow_weights(2.0, 0.9) == energy_weights(2.0, 0.9)
    True
    """
    T = check_scalar(T, "T", low=0.0)
    q = _check_q(q)
    return _glow_weights_cached(float(T), float(q))


def kernel(T: float, q: float, *, model: str = "calibrated",
           pixel_angle: float = DEFAULT_PIXEL_ANGLE, pixel_scale: float | None = None,
           form: str = "radial", energy: float = 0.995, include_direct: bool = False,
           max_size: int = MAX_KERNEL_SIZE, k: float = 0.5, cone: float = GLOW_CONE
           ) -> np.ndarray:
    """Render an APSF model as a 2-D convolution kernel on the pixel grid (SPEC §4).

    The kernel is integrated over each pixel's area (exactly for the separable GGD through the
    regularized incomplete gamma function; by supersampling near the cusp for radial
    profiles), truncated at the smallest odd square that holds ``energy`` of the model's
    energy, normalized to sum 1 and symmetrized exactly about both diagonals.

    Parameters
    ----------
    T, q : float
        Optical thickness (> 0; > 1 for ``"nn"``) and forward-scattering parameter in (0, 1).
    model : {"calibrated", "ggd", "thesis", "nn"}
        ``"calibrated"``: the GGD fitted to the photon simulation (angle). ``"ggd"``: the thesis
        rule ``p = kT``, ``σ = (1 − q)/q`` read in radians. ``"thesis"``: the same rule on the
        thesis's unit-less grid (``pixel_scale`` pixels per unit, default
        :data:`THESIS_PIXEL_SCALE`, the thesis's 101-sample grid over [−6, 6]). ``"nn"``: the
        Narasimhan–Nayar series (angle, radial only).
    pixel_angle : float
        Radians per pixel (equidistant projection); default :data:`DEFAULT_PIXEL_ANGLE`.
    pixel_scale : float, optional
        Pixels per unit of the model's coordinate (per radian for angle models, per grid unit
        for ``"thesis"``); when given it replaces ``pixel_angle`` (``pixel_angle = 1/scale``).
    form : {"radial", "separable"}
        Radial profile or the thesis's separable product (GGD models only).
    energy : float
        Fraction of the model's energy the truncated kernel keeps, in (0, 1].
    include_direct : bool
        False: the glow (scattered light) only. True: the energy-conserving image-formation
        kernel ``w δ + (1 − w) h_glow`` with ``w = exp(−T)/(exp(−T) + scattered_fraction)``,
        the delta added to the centre pixel (needs the calibration range).
    max_size : int
        Largest accepted side; default :data:`MAX_KERNEL_SIZE`.
    k : float
        Conversion constant of the thesis rule (``"ggd"``, ``"thesis"``).
    cone : float
        Angular models are limited to this half-angle (radians, default 40°, where they are
        calibrated and validated) — with a 1/θ-like cusp and heavy tails the glow has no
        natural end.

    Returns
    -------
    ndarray
        Odd-sized square float64 kernel summing to 1 (a fresh copy; results are cached).

    Raises
    ------
    VeilError
        Bad parameters, ``T ≤ 1`` for ``"nn"``, (T, q) outside the calibration for
        ``"calibrated"`` or ``include_direct``, or a kernel side above ``max_size``.

    Warnings
    --------
    Physical glow is wide: at the default 1 mrad per pixel the calibrated 40° glow needs kernels
    of 1230–1400 pixels over the calibrated grid; convolve with an FFT. The ``"ggd"``,
    ``"thesis"`` and ``"nn"`` models are kept for comparison and are not physically accurate
    (``docs/apsf.md``).

    Examples
    --------
    >>> h = kernel(2.0, 0.9, pixel_angle=0.01)
    >>> h.shape[0] % 2 == 1, round(float(h.sum()), 12), bool(np.array_equal(h, h.T))
    (True, 1.0, True)
    """
    T = _check_T(T)
    q = _check_q(q)
    model = check_choice(model, "model", _MODELS)
    form = check_choice(form, "form", _FORMS)
    energy = check_scalar(energy, "energy", low=0.0, high=1.0, low_open=True)
    max_size = check_int(max_size, "max_size", minimum=1)
    include_direct = check_bool(include_direct, "include_direct")
    k = check_scalar(k, "k", low=0.0, low_open=True)
    cone = check_scalar(cone, "cone", low=0.0, high=math.pi / 2, low_open=True)
    if pixel_scale is not None:
        scale = check_scalar(pixel_scale, "pixel_scale", low=0.0, low_open=True)
    elif model == "thesis":
        scale = THESIS_PIXEL_SCALE
    else:
        scale = 1.0 / check_scalar(pixel_angle, "pixel_angle", low=0.0, low_open=True)
    if model == "nn":
        _nn_check_T(T)
        if form != "radial":
            raise VeilError("model='nn' is a radial profile; use form='radial'")
    out = _kernel_cached(T, q, model, float(scale), form, float(energy), bool(include_direct),
                         int(max_size), float(k), float(cone))
    return out.copy()


@functools.lru_cache(maxsize=64)
def _kernel_cached(T: float, q: float, model: str, scale: float, form: str, energy: float,
                   include_direct: bool, max_size: int, k: float, cone: float) -> np.ndarray:
    pa = 1.0 / scale                               # model units per pixel
    if model in ("calibrated", "ggd", "thesis"):
        prm = calibrated_params(T, q) if model == "calibrated" else thesis_params(T, q, k=k)
        limit = math.inf if model == "thesis" else cone / pa      # in pixels
        if form == "separable":
            h = _separable_kernel(prm.p, prm.A / pa, energy, limit, max_size)
        else:
            A_px = prm.A / pa
            p = prm.p
            solid = model != "thesis"
            h = _radial_kernel(lambda r: np.exp(-((r / A_px) ** p)), energy, limit, max_size,
                               sin_factor=pa if solid else 0.0, ggd=(p, A_px))
    else:
        c = _nn_coefficients(T, q, 1e-12, 20_000)
        # The series is smooth in θ: tabulate it once (steps of ≤ 0.1 px) and interpolate,
        # instead of summing tens of Legendre terms at every sample.
        r_tab = np.linspace(0.0, cone / pa, max(2, int(10 * cone / pa)) + 1)
        v_tab = np.polynomial.legendre.legval(np.cos(r_tab * pa), c)
        h = _radial_kernel(lambda r: np.interp(r, r_tab, v_tab), energy, cone / pa, max_size,
                           sin_factor=pa)
    if include_direct:
        direct, scat = energy_weights(T, q)
        w = direct / (direct + scat)
        h = (1.0 - w) * h
        c0 = h.shape[0] // 2
        h[c0, c0] += w
        h = _symmetrize(h)
    h.setflags(write=False)
    return h


def _symmetrize(h: np.ndarray) -> np.ndarray:
    # (h + hᵀ)/2 is exactly symmetric; adding its 180° rotation then makes it exactly
    # anti-diagonal- and centro-symmetric as well (IEEE addition is commutative).
    h = 0.5 * (h + h.T)
    h = 0.5 * (h + h[::-1, ::-1])
    return h / h.sum()


def _size_check(R: int, max_size: int, what: str) -> None:
    size = 2 * R + 1
    if size > max_size:
        raise VeilError(f"the {what} kernel would be {size}×{size} pixels, more than "
                        f"max_size={max_size}; use a larger pixel_angle (or smaller "
                        "pixel_scale), a lower energy, a smaller cone, or raise max_size")


def _separable_kernel(p: float, A_px: float, energy: float, limit: float, max_size: int
                      ) -> np.ndarray:
    """Exact pixel integrals of the separable GGD through the incomplete gamma function."""
    def cdf0(x: Any) -> np.ndarray:   # P(|X| < x) for x ≥ 0
        return special.gammainc(1.0 / p, (np.asarray(x) / A_px) ** p)

    tot1 = float(cdf0(limit)) if math.isfinite(limit) else 1.0
    # Square energy (F(R+.5) − F(−R−.5))² ≥ energy · tot1².
    target = math.sqrt(energy) * tot1
    if target >= 1.0:
        half = limit
    else:
        half = A_px * float(special.gammaincinv(1.0 / p, target)) ** (1.0 / p)
    half = min(half, limit)
    R = max(0, math.ceil(half - 0.5 - 1e-9))
    _size_check(R, max_size, "separable")
    e = np.minimum(np.arange(R + 1) + 0.5, limit)
    c = cdf0(e)
    f_pos = np.diff(np.concatenate([[0.0], c]))
    f_pos[0] = c[0]                      # centre pixel: both halves (|x| < 0.5)
    f = np.concatenate([f_pos[:0:-1] / 2.0, [f_pos[0]], f_pos[1:] / 2.0])
    f = 0.5 * (f + f[::-1])
    return _symmetrize(np.outer(f, f))


def _radial_kernel(fun: Callable[[np.ndarray], np.ndarray], energy: float, limit: float,
                   max_size: int, *, sin_factor: float = 0.0,
                   ggd: tuple[float, float] | None = None) -> np.ndarray:
    """Pixel-integrated kernel of a radial profile ``fun(ρ)`` (ρ in pixels) up to ``limit``.

    ``sin_factor`` (radians per pixel) multiplies by ``sin θ / θ`` — the solid angle of an
    equidistant projection. The enclosed energy comes from a 1-D quadrature (exact gammainc
    for a plain GGD without cone).
    """
    def prof(r: np.ndarray) -> np.ndarray:
        v = fun(r)
        if sin_factor:
            v = v * np.sinc(r * sin_factor / np.pi)
        if math.isfinite(limit):
            v = np.where(r <= limit, v, 0.0)
        return v

    if ggd is not None and not math.isfinite(limit):
        p, A = ggd
        rho = A * float(special.gammaincinv(2.0 / p, energy)) ** (1.0 / p) if energy < 1 else \
            math.inf
    else:
        top = limit if math.isfinite(limit) else 1e6
        edges = np.concatenate([[0.0], np.geomspace(top * 1e-7, top, 1500)])
        lo, hi = edges[:-1, None], edges[1:, None]
        t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _GL_X
        cum = np.cumsum(0.5 * (hi[:, 0] - lo[:, 0]) * ((prof(t) * 2 * np.pi * t) @ _GL_W))
        rho = float(np.interp(energy * cum[-1], np.concatenate([[0.0], cum]), edges))
    if not math.isfinite(rho):
        raise VeilError("energy=1 with an unbounded profile has no finite kernel; "
                        "use energy < 1")
    R = max(0, math.ceil(min(rho, limit) - 0.5 - 1e-9))
    _size_check(R, max_size, "radial")
    # Quadrant (i, j ≥ 0) by pixel-centre sampling, then supersample the pixels near the cusp.
    ax = np.arange(R + 1, dtype=np.float64)
    quad = prof(np.sqrt(ax[:, None] ** 2 + ax[None, :] ** 2))
    ns = min(R + 1, 6)                               # supersampled zone, pixels
    n_sub = 16
    sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    cx = ax[:ns, None] + sub[None, :]                # (ns, n_sub)
    X = cx[:, None, :, None]
    Y = cx[None, :, None, :]
    quad[:ns, :ns] = prof(np.sqrt(X ** 2 + Y ** 2)).mean(axis=(2, 3))
    # Centre pixel: a finer grid (the cusp), by symmetry one quarter of it.
    n_c = 64
    s = (np.arange(n_c) + 0.5) / (2 * n_c)
    quad[0, 0] = prof(np.sqrt(s[:, None] ** 2 + s[None, :] ** 2)).mean()
    full = np.empty((2 * R + 1, 2 * R + 1))
    full[R:, R:] = quad
    full[R:, :R] = quad[:, :0:-1]
    full[:R, :] = full[:R:-1, :] if R else full[:0, :]
    if not np.any(full > 0):
        full[R, R] = 1.0
    return _symmetrize(full)


# --------------------------------------------------------------------------- Monte Carlo

def _default_bins() -> np.ndarray:
    deg = [0, 0.25, 0.5, 1, 1.5, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11.5, 13, 14.5, 16, 18, 20, 22.5,
           25, 27.5, 30, 32.5, 35, 37.5, 40, 50, 60, 75, 90, 120, 150, 180]
    return np.radians(np.asarray(deg, dtype=float))


@dataclass(frozen=True)
class MonteCarloResult:
    """Result of :func:`monte_carlo`.

    Radiances are per steradian relative to the clear-air irradiance ``1/(4π d²)``: the
    unscattered light is ``exp(−T)`` and ``Σ radiance · solid_angle`` is the scattered fraction.

    Attributes
    ----------
    T, q, photons, seed :
        The inputs.
    edges : ndarray
        Bin edges in radians (angle from the source direction).
    radiance, radiance_error : ndarray
        Bin-averaged scattered radiance and its standard error (1 σ).
    solid_angle : ndarray
        Solid angle of each bin (sr).
    scattered_fraction, scattered_fraction_error : float
        Scattered light over all bins (the whole sphere by default) and its error.
    unscattered_fraction, unscattered_error : float
        Fraction of rays whose first free path exceeds T (must equal ``exp(−T)``).
    max_orders, orders_mean : int, float
        Cap on scattering orders, mean number of simulated collisions per photon.
    """

    T: float
    q: float
    photons: int
    seed: int | None
    edges: np.ndarray = field(repr=False)
    radiance: np.ndarray = field(repr=False)
    radiance_error: np.ndarray = field(repr=False)
    solid_angle: np.ndarray = field(repr=False)
    scattered_fraction: float
    scattered_fraction_error: float
    unscattered_fraction: float
    unscattered_error: float
    max_orders: int
    orders_mean: float

    @property
    def theta(self) -> np.ndarray:
        """Bin centres, radians."""
        return 0.5 * (self.edges[:-1] + self.edges[1:])

    def within(self, angle: float = GLOW_CONE) -> np.ndarray:
        """Boolean mask of the bins inside the cone ``angle`` (radians)."""
        return self.edges[1:] <= angle * (1 + 1e-12)

    def fraction_within(self, angle: float = GLOW_CONE) -> tuple[float, float]:
        """Scattered fraction (and its error) from bins inside the cone ``angle``."""
        m = self.within(angle)
        e = self.radiance * self.solid_angle
        err = self.radiance_error * self.solid_angle
        return float(e[m].sum()), float(np.sqrt(np.sum(err[m] ** 2)))

    def half_energy_angle(self, within: float = GLOW_CONE) -> float:
        """Angle (radians) enclosing half of the scattered energy within ``within``."""
        m = self.within(within)
        cum = np.concatenate([[0.0], np.cumsum((self.radiance * self.solid_angle)[m])])
        return float(np.interp(0.5 * cum[-1], cum, self.edges[: m.sum() + 1]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dictionary (lists of floats)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


# Softening length (mean free paths) of the source for orders >= 2: without it the estimator's
# variance diverges logarithmically (rays grazing the point source); the bias it introduces is
# of the order of the light scattered within 0.01 mean free paths of the source.
_SOFT = 0.01


def _ray_nee(x: np.ndarray, y: np.ndarray, z: np.ndarray, dx: np.ndarray, dy: np.ndarray,
             dz: np.ndarray, T: float, q: float, rng: np.random.Generator, soft: float = 0.0
             ) -> np.ndarray:
    """Expected once-more-scattered light from the source along a ray (one sample).

    Estimates ``∫₀^∞ e^{−s} P(cos γ) e^{−r} / (4π r²) ds`` along the ray ``x + s d`` (source at
    ``(0, 0, T)``, r the distance to it, γ the scattering angle) by sampling the angle φ seen
    from the source (equiangular sampling: cancels ``1/r²``) mixed with a sampling that follows
    the Henyey–Greenstein peak in γ (cancels the forward peak). ``soft`` replaces ``1/r²`` by
    ``1/(r² + soft²)``, which bounds the estimate for rays grazing the source.
    """
    rx, ry, rz = x, y, z - T
    s0 = -(rx * dx + ry * dy + rz * dz)               # foot of the perpendicular
    # b² = |r × d|²: the cross product keeps b accurate for rays aimed almost at the source,
    # where r² − s0² would cancel to 0 (and 1/b blow up).
    cx, cy, cz = ry * dz - rz * dy, rz * dx - rx * dz, rx * dy - ry * dx
    b2 = cx * cx + cy * cy + cz * cz
    # Equiangular variable φ for the (softened) kernel 1/(b² + (s − s0)² + soft²):
    # s − s0 = b_eff tan φ and ds / (r² + soft²) = dφ / b_eff.
    b_eff = np.sqrt(np.maximum(b2 + soft * soft, 1e-300))
    smax = 40.0                                        # e^{-40}: the rest is negligible
    pa = np.arctan2(-s0, b_eff)
    pb = np.arctan2(smax - s0, b_eff)
    ga, gb = pa + np.pi / 2, pb + np.pi / 2            # ≈ the scattering angle γ along the ray
    a = (1.0 - q) / math.sqrt(q)                       # HG ≈ (a² + γ²)^{-3/2} near γ = 0
    Ga, Gb = ga / np.sqrt(a * a + ga * ga), gb / np.sqrt(a * a + gb * gb)
    n = x.size
    u = rng.random(n)
    pick = rng.random(n) < 0.5
    uu = Ga + (Gb - Ga) * u
    g_peak = a * uu / np.sqrt(np.maximum(1.0 - uu * uu, 1e-300))
    ph = np.clip(np.where(pick, pa + (pb - pa) * u, g_peak - np.pi / 2), pa, pb)
    gam = ph + np.pi / 2
    dens = 0.5 / (pb - pa) + 0.5 * a * a / (a * a + gam * gam) ** 1.5 / np.maximum(Gb - Ga,
                                                                                     1e-300)
    ds = b_eff * np.tan(ph)                            # s − s0
    s = s0 + ds
    r = np.sqrt(b2 + ds * ds)
    mu = np.where(r > 0, -ds / np.maximum(r, 1e-300), 1.0)   # cos γ
    return np.exp(-s - r) * _hg_mu(mu, q) / (4.0 * np.pi * b_eff * dens)


def _hg_scatter(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, q: float,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New directions scattered by Henyey–Greenstein about (dx, dy, dz)."""
    n = dx.size
    t = (1.0 - q * q) / (1.0 - q + 2.0 * q * rng.random(n))
    mu = np.clip((1.0 + q * q - t * t) / (2.0 * q), -1.0, 1.0)
    phi = 2.0 * np.pi * rng.random(n)
    st = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    cp, sp = np.cos(phi), np.sin(phi)
    den = np.sqrt(np.maximum(1.0 - dz * dz, 1e-300))
    a = st / den
    nx = a * (dx * dz * cp - dy * sp) + dx * mu
    ny = a * (dy * dz * cp + dx * sp) + dy * mu
    nz = -st * cp * den + dz * mu
    polar = den < 1e-6
    if np.any(polar):
        sg = np.sign(dz[polar])
        nx[polar], ny[polar], nz[polar] = st[polar] * cp[polar], st[polar] * sp[polar], \
            sg * mu[polar]
    # Renormalize: rounding in the rotation would otherwise accumulate over many orders.
    inv = 1.0 / np.sqrt(nx * nx + ny * ny + nz * nz)
    return nx * inv, ny * inv, nz * inv


def _len_in_ball(px: np.ndarray, py: np.ndarray, pz: np.ndarray, dx: np.ndarray,
                 dy: np.ndarray, dz: np.ndarray, s: np.ndarray, R: float) -> np.ndarray:
    """Length of the segments ``p + t d``, ``t ∈ [0, s]``, inside the ball ``|x| < R``."""
    b = px * dx + py * dy + pz * dz
    c = px * px + py * py + pz * pz - R * R
    disc = b * b - c
    ok = disc > 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    return np.where(ok, np.clip(-b + sq, 0, s) - np.clip(-b - sq, 0, s), 0.0)


def _forward_shell(T: float, q: float, n_total: int, rng: np.random.Generator,
                   edges: np.ndarray, kill: float, max_orders: int, chunk: int
                   ) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Forward photons from the source; track-length tally in the shell r = T(1 ± 0.05).

    By spherical symmetry the radiance on the sphere r = T is the radiance at the observer;
    the tally is binned by the angle between the photon direction and the outward radius
    where the track crosses r = T (the angle from the source direction seen there).
    """
    R1, R2 = 0.95 * T, 1.05 * T
    vol = 4.0 / 3.0 * math.pi * (R2 ** 3 - R1 ** 3)
    nb = edges.size - 1
    s1 = np.zeros(nb)
    s2 = np.zeros(nb)
    unscat = 0
    steps = 0
    for start in range(0, n_total, chunk):
        n = min(chunk, n_total - start)
        mu = 2.0 * rng.random(n) - 1.0
        ph = 2.0 * math.pi * rng.random(n)
        st = np.sqrt(1.0 - mu * mu)
        dx, dy, dz = st * np.cos(ph), st * np.sin(ph), mu
        x, y, z = np.zeros(n), np.zeros(n), np.zeros(n)
        idx = np.arange(n)
        tally = np.zeros(n * nb)
        for order in range(max_orders + 1):
            s = rng.exponential(size=idx.size)
            if order == 0:
                unscat += int(np.count_nonzero(s > T))
            else:                                    # scattered light only
                L = (_len_in_ball(x, y, z, dx, dy, dz, s, R2)
                     - _len_in_ball(x, y, z, dx, dy, dz, s, R1))
                hit = np.nonzero(L > 0)[0]
                if hit.size:
                    hx, hy, hz = x[hit], y[hit], z[hit]
                    ex, ey, ez = dx[hit], dy[hit], dz[hit]
                    bq = hx * ex + hy * ey + hz * ez
                    disc = np.maximum(bq * bq - (hx * hx + hy * hy + hz * hz) + T * T, 0.0)
                    tm = np.clip(-bq + np.sqrt(disc), 0.0, s[hit])
                    mx, my, mz = hx + tm * ex, hy + tm * ey, hz + tm * ez
                    rn = np.maximum(np.sqrt(mx * mx + my * my + mz * mz), 1e-300)
                    th = np.arccos(np.clip((mx * ex + my * ey + mz * ez) / rn, -1.0, 1.0))
                    b = np.clip(np.searchsorted(edges, th, side="right") - 1, 0, nb - 1)
                    np.add.at(tally, idx[hit] * nb + b, L[hit])
            x, y, z = x + s * dx, y + s * dy, z + s * dz
            steps += idx.size
            dx, dy, dz = _hg_scatter(dx, dy, dz, q, rng)
            keep = (x * x + y * y + z * z) < kill * kill
            if not keep.all():
                idx = idx[keep]
                x, y, z, dx, dy, dz = x[keep], y[keep], z[keep], dx[keep], dy[keep], dz[keep]
            if idx.size == 0:
                break
        t2 = tally.reshape(n, nb)
        s1 += t2.sum(axis=0)
        s2 += (t2 * t2).sum(axis=0)
    omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    norm = 4.0 * math.pi * T * T / (vol * omega)          # per photon
    mean = s1 / n_total
    var = np.maximum(s2 / n_total - mean * mean, 0.0)
    return mean * norm, np.sqrt(var / (n_total - 1)) * norm, unscat, steps / n_total


def monte_carlo(T: float, q: float, photons: int = 200_000, seed: int | None = 0, *,
                bins: Any = None, max_orders: int = 2000, kill_distance: float | None = None,
                chunk: int = 65_536, method: str = "backward") -> MonteCarloResult:
    """Photon Monte Carlo oracle of the APSF geometry (SPEC §4).

    An isotropic point source in an infinite homogeneous medium (extinction 1 per unit length,
    albedo 1, Henyey–Greenstein phase ``q``); the observer at optical distance ``T``. Paths are
    traced *backwards* from the observer (reciprocity): each photon starts in a view direction
    at angle θ from the source direction (stratified over the bins, uniform in θ within a bin
    and weighted by ``sin θ`` so the bin average is over solid angle), collides at exponential
    free paths, and scatters by HG. At every segment the light the source sends to the ray by
    one more scattering is estimated with one equiangular / HG-peak sample along the whole ray
    (a ray next-event estimator, bounded where a point estimator has a ``1/r²`` singularity);
    the first segment gives the single scattering.

    The medium is infinite and non-absorbing, so a path never ends by itself: when it is farther
    than ``kill_distance`` from the source (default ``T + 4 max(3, 1/(1 − q))``, four transport
    mean free paths) or reaches ``max_orders`` collisions, its expected remaining contribution
    is added from the diffusion Green's function, ``3(1 − q)/(16π² r)`` at the point displaced
    by one transport mean free path along its direction, and the path stops. For orders ≥ 2 the
    source is softened over 0.01 mean free paths (``1/r² → 1/(r² + 0.01²)``) to bound the
    variance of rays grazing it.

    Parameters
    ----------
    T : float
        Optical distance source–observer, > 0.
    q : float
        HG parameter in (0, 1).
    photons : int
        Number of backward paths (≥ 1000).
    seed : int or None
        Seed of :func:`numpy.random.default_rng`; results are reproducible for a given seed,
        photon count and ``chunk``.
    bins : array_like, optional
        Increasing bin edges in radians from 0 to at most π. Default: 0–40° in 0.25°–2.5°
        steps and 40°–180° in 7 wide bins. 80 % of the photons go to the bins within 40°, in
        proportion to their width in θ; the rest equally to the outer bins.
    max_orders : int
        Cap on collisions per path.
    kill_distance : float, optional
        Distance from the source beyond which the diffusion tail replaces the path.
    chunk : int
        Photons simulated at once (memory ~ 100 bytes × chunk).
    method : {"backward", "forward"}
        ``"backward"`` (default): the estimator above. ``"forward"``: photons leave the source
        and a track-length tally in the shell ``r = T(1 ± 0.05)`` estimates the radiance at
        distance T (spherical symmetry), binned by the angle between photon direction and
        radius; no next-event estimation and no diffusion tail (paths stop at
        ``kill_distance``, default ``T + 36``). An independent check (reciprocity) with much
        smaller error bars; its shell averages the field over ±5 % in distance.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    VeilError
        Bad parameters or bins.

    Warnings
    --------
    The diffusion tail is an approximation; it matters most for small q and large T
    (``docs/apsf.md`` compares two kill distances at T = 8, q = 0.7). The estimator's variance
    has a heavy tail — paths that pass close to the source with their direction lined up with it
    carry large weights, increasingly so as q → 1 — so at equal photon counts the error bars at
    q ≥ 0.9 and large T are several times those at q = 0.7, and rare outliers occur.

    References
    ----------
    Veach, E. (1997). Robust Monte Carlo methods for light transport simulation (next-event
    estimation, reciprocity). Kulla, C. & Fajardo, M. (2012). Importance sampling techniques
    for path tracing in participating media (equiangular sampling). EGSR.

    Examples
    --------
    >>> r = monte_carlo(2.0, 0.9, photons=4000, seed=1)
    >>> bool(abs(r.unscattered_fraction - np.exp(-2.0)) < 4 * r.unscattered_error)
    True
    """
    T = _check_T(T)
    q = _check_q(q)
    photons = check_int(photons, "photons", minimum=1000)
    max_orders = check_int(max_orders, "max_orders", minimum=1)
    chunk = check_int(chunk, "chunk", minimum=1024)
    if seed is not None:
        seed = check_int(seed, "seed", minimum=0)
    edges = _default_bins() if bins is None else _angles(bins, "bins")
    if edges.ndim != 1 or edges.size < 2 or edges[0] != 0.0 or edges[-1] > math.pi + 1e-12 \
            or np.any(np.diff(edges) <= 0):
        raise VeilError("bins must be increasing edges in radians starting at 0 and ending at "
                        "most at pi, with at least one bin")
    method = check_choice(method, "method", ("backward", "forward"))
    lstar = 1.0 / (1.0 - q)
    if kill_distance is not None:
        kill = check_scalar(kill_distance, "kill_distance", low=1.05 * T, low_open=True)
    elif method == "forward":
        kill = T + 36.0
    else:
        kill = T + 4.0 * max(3.0, lstar)
    nb = edges.size - 1
    if method == "forward":
        rng = np.random.default_rng(seed)
        rad, err, unscat_n, mean_steps = _forward_shell(T, q, photons, rng, edges, kill,
                                                        max_orders, chunk)
        omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        p_un = unscat_n / photons
        return MonteCarloResult(
            T=T, q=q, photons=photons, seed=seed, edges=edges, radiance=rad,
            radiance_error=err, solid_angle=omega,
            scattered_fraction=float(np.sum(rad * omega)),
            scattered_fraction_error=float(np.sqrt(np.sum((err * omega) ** 2))),
            unscattered_fraction=float(p_un),
            unscattered_error=float(math.sqrt(max(p_un * (1 - p_un), 1.0 / photons) / photons)),
            max_orders=max_orders, orders_mean=float(mean_steps))
    inner = edges[1:] <= GLOW_CONE * (1 + 1e-12)
    # Within the cone photons go in proportion to the bin width in θ: the energy of a bin of
    # a glow with a 1/θ cusp is about proportional to it (the L1 measure weighs bins by energy).
    width = np.diff(edges)
    if inner.all() or (~inner).all():
        share = width / width.sum()
    else:
        share = np.where(inner, 0.8 * width / width[inner].sum(), 0.2 / (~inner).sum())
    counts = np.maximum(2, np.floor(share * photons).astype(np.int64))
    bin_of = np.repeat(np.arange(nb), counts)
    rng = np.random.default_rng(seed)
    est = np.empty(bin_of.size)
    unscat = 0
    steps = 0
    tail_c = 3.0 * (1.0 - q) / (16.0 * np.pi ** 2)
    for start in range(0, bin_of.size, chunk):
        bsel = bin_of[start:start + chunk]
        n = bsel.size
        lo, hi = edges[bsel], edges[bsel + 1]
        th = lo + (hi - lo) * rng.random(n)
        wt = np.sin(th) * (hi - lo) / (np.cos(lo) - np.cos(hi))
        vx, vz = np.sin(th), np.cos(th)
        zero = np.zeros(n)
        acc = _ray_nee(zero, zero, zero, vx, zero, vz, T, q, rng)   # single scattering
        s1 = rng.exponential(size=n)
        unscat += int(np.count_nonzero(s1 > T))
        x, y, z = s1 * vx, zero.copy(), s1 * vz
        dx, dy, dz = vx.copy(), zero.copy(), vz.copy()
        idx = np.arange(n)
        for order in range(2, max_orders + 2):
            # Next-event ray in a direction ω drawn from the mixture ½ HG(about d) +
            # ½ HG(about the source direction ŝ) (multiple importance sampling): the light from
            # the source is concentrated in rays aimed at it, which HG about d alone finds
            # only rarely for strongly forward q.
            sx, sy, sz = -x, -y, T - z
            sn = np.sqrt(sx * sx + sy * sy + sz * sz)
            sx, sy, sz = sx / sn, sy / sn, sz / sn
            to_src = rng.random(idx.size) < 0.5
            ax_, ay_, az_ = (np.where(to_src, sx, dx), np.where(to_src, sy, dy),
                             np.where(to_src, sz, dz))
            wx, wy, wz = _hg_scatter(ax_, ay_, az_, q, rng)
            p_d = _hg_mu(np.clip(wx * dx + wy * dy + wz * dz, -1.0, 1.0), q)
            p_s = _hg_mu(np.clip(wx * sx + wy * sy + wz * sz, -1.0, 1.0), q)
            c = _ray_nee(x, y, z, wx, wy, wz, T, q, rng, soft=_SOFT) * (p_d / (0.5 * (p_d + p_s)))
            dx, dy, dz = _hg_scatter(dx, dy, dz, q, rng)
            step = rng.exponential(size=idx.size)
            x += step * dx
            y += step * dy
            z += step * dz
            steps += idx.size
            r = np.sqrt(x * x + y * y + (z - T) ** 2)
            stop = r > kill
            if order == max_orders + 1:
                stop[:] = True
            if np.any(stop):
                ex = x[stop] + lstar * dx[stop]
                ey = y[stop] + lstar * dy[stop]
                ez = z[stop] - T + lstar * dz[stop]
                c[stop] += tail_c / np.sqrt(ex * ex + ey * ey + ez * ez)
            acc[idx] += c
            keep = ~stop
            if not keep.all():
                idx = idx[keep]
                x, y, z, dx, dy, dz = x[keep], y[keep], z[keep], dx[keep], dy[keep], dz[keep]
            if idx.size == 0:
                break
        est[start:start + n] = acc * wt * (4.0 * np.pi * T * T)
    rad = np.bincount(bin_of, est, nb) / counts
    second = np.bincount(bin_of, est * est, nb) / counts
    err = np.sqrt(np.maximum(second - rad * rad, 0.0) / (counts - 1))
    omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    n_tot = bin_of.size
    p_un = unscat / n_tot
    return MonteCarloResult(
        T=T, q=q, photons=int(n_tot), seed=seed, edges=edges, radiance=rad,
        radiance_error=err, solid_angle=omega,
        scattered_fraction=float(np.sum(rad * omega)),
        scattered_fraction_error=float(np.sqrt(np.sum((err * omega) ** 2))),
        unscattered_fraction=float(p_un),
        unscattered_error=float(math.sqrt(max(p_un * (1 - p_un), 1.0 / n_tot) / n_tot)),
        max_orders=max_orders, orders_mean=float(steps / n_tot + 1))
