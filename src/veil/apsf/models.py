"""APSF models in closed form or as series (SPEC §4).

- :func:`hg_phase` — the Henyey–Greenstein phase function.
- :func:`nn_apsf` — the Narasimhan–Nayar Legendre series (CVPR 2003), the thesis's reference
  model; measured here, it is about twice too broad against the photon simulation.
- :func:`ggd`, :func:`ggd_mellin`, :func:`ggd_apsf`, :func:`thesis_params` — the thesis's
  generalized-Gaussian kernel with its parameter rule ``p = kT``, ``σ = (1 − q)/q``.
- :data:`WEATHER` — the Narasimhan–Nayar weather classes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy import special

from .._errors import VeilError
from .._validate import check_choice, check_int, check_scalar
from ._common import (
    GGDParams,
    angles,
    check_nn_T,
    check_q,
    check_T,
    hg_mu,
    real_array,
)

#: The two 2-D forms of the generalized Gaussian.
FORMS = ("radial", "separable")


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
    q = check_q(q)
    th = angles(theta)
    return hg_mu(np.cos(th), q)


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
    T = check_nn_T(T)
    q = check_q(q)
    return int(_nn_coefficients(T, q, float(tol), int(max_terms)).size)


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
    T = check_nn_T(T)
    q = check_q(q)
    th = angles(theta)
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
    T = check_T(T)
    q = check_q(q)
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
    form = check_choice(form, "form", FORMS)
    xa = angles(x, "x")
    P, A = prm.p, prm.A
    if form == "separable":
        if y is None:
            raise VeilError("form='separable' needs both x and y coordinates")
        ya = angles(y, "y")
        norm = (2.0 * special.gamma(1.0 + 1.0 / P) * A) ** 2
        return np.exp(-(np.abs(xa / A) ** P + np.abs(ya / A) ** P)) / norm
    r = np.abs(xa) if y is None else np.hypot(xa, angles(y, "y"))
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
    sa = real_array(s, "s", "real Mellin orders")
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


# --------------------------------------------------------------------------- single scattering

# Panels in w = (γ − θ)/(π − θ) for the single-scattering integral: geometric towards γ = θ,
# where the Henyey–Greenstein peak sits for θ < 1 − q.
_SS_W = np.concatenate([[0.0], np.geomspace(1e-8, 1.0, 48)])
_SS_X, _SS_GW = np.polynomial.legendre.leggauss(12)


def _single_scattering(theta: np.ndarray, T: float, q: float) -> np.ndarray:
    """``sin θ · L_ss(θ) / T`` (bounded, smooth) for θ in (0, π), by Gauss–Legendre."""
    th = np.clip(theta, 1e-12, math.pi - 1e-9)[..., None, None]
    lo, hi = _SS_W[:-1, None], _SS_W[1:, None]
    w = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _SS_X                 # (panels, nodes)
    span = math.pi - th
    gam = th + span * w
    # s + r = T (cos θ + sin θ tan(γ/2)) along the ray (s to the scattering point, r from it
    # to the source): the attenuation of the once-scattered path.
    att = np.exp(-T * (np.cos(th) + np.sin(th) * np.tan(0.5 * gam)))
    vals = att * hg_mu(np.cos(gam), q)
    return span[..., 0, 0] * np.sum(0.5 * (hi - lo) * (vals @ _SS_GW)[..., None], axis=(-2, -1))


def single_scattering(theta: Any, T: float, q: float) -> np.ndarray:
    """Exact once-scattered radiance of the APSF geometry (SPEC §4), the thin-medium limit.

    ``L_ss(θ) = (T / sin θ) ∫_θ^π exp(−T (cos θ + sin θ tan(γ/2))) P(γ) dγ``: the light of an
    isotropic point source at optical distance ``T`` scattered once into the view direction at
    angle ``θ`` from the source (``γ`` the scattering angle, ``P`` the Henyey–Greenstein phase
    function), per steradian relative to the clear-air irradiance ``1/(4π d²)`` — the units of
    :attr:`MonteCarloResult.radiance`. As ``T → 0`` it is all the scattered light (multiple
    scattering is of order ``T² log(1/T)``): over the sphere it then integrates to
    ``2π T ∫ γ P(γ) dγ`` (``π² T / 4`` for isotropic scattering). Near θ = 0 it grows like
    ``1/θ`` (the cusp of the glow).

    Parameters
    ----------
    theta : array_like
        Angle(s) from the source direction, radians, in (0, π]; 0 is read as 1e-12.
    T : float
        Optical thickness, > 0.
    q : float
        Henyey–Greenstein parameter in (0, 1).

    Returns
    -------
    ndarray
        Shape of ``theta``.

    Raises
    ------
    VeilError
        ``T ≤ 0``, ``q`` outside (0, 1), a non-finite or non-real angle.

    Examples
    --------
    >>> from scipy.integrate import quad
    >>> T = 1e-3
    >>> tot = quad(lambda t: 2 * np.pi * np.sin(t) * single_scattering(t, T, 1e-4), 0, np.pi,
    ...            points=[1e-3, 0.1])[0]
    >>> round(tot / (np.pi ** 2 * T / 4), 2)   # nearly isotropic: π² T / 4
    1.0
    """
    T = check_T(T)
    q = check_q(q)
    th = np.abs(angles(theta))
    flat = th.reshape(-1)
    out = np.empty(flat.shape)
    for start in range(0, flat.size, 4096):
        part = flat[start:start + 4096]
        out[start:start + 4096] = T * _single_scattering(part, T, q) / np.sin(
            np.clip(part, 1e-12, math.pi - 1e-9))
    return out.reshape(th.shape)
