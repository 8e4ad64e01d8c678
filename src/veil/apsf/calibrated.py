"""The calibrated APSF: generalized-Gaussian fits to the photon oracle, and the energy rules.

The packaged table (:data:`CALIBRATION_FILE`, written by ``benchmarks/calibrate_apsf.py``)
holds, per node of a ``(T, q)`` grid, the fitted ``(p, σ)`` and the scattered fraction within
several cones. This module is the one home of the rules every renderer (NumPy,
``veil.augment``, ``veil.torch``) takes the calibrated kernel's shape and energy from:
:func:`calibrated_range`, :func:`glow_shape_point`, :func:`glow_weights`, :func:`energy_weights`.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_scalar
from ._common import (
    CALIBRATION_FILE,
    GLOW_CONE,
    GGDParams,
    angles,
    check_q,
    check_T,
    integrate_sphere,
)

__all__ = [
    "calibrated_apsf",
    "calibrated_params",
    "calibrated_range",
    "calibration_table",
    "energy_weights",
    "glow_shape_point",
    "glow_weights",
    "scattered_fraction",
]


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
    T = check_T(T)
    q = check_q(q)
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
    T = check_T(T)
    q = check_q(q)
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
    th = angles(theta)
    prm = calibrated_params(T, q)
    S = scattered_fraction(T, q)
    norm = _cone_integral(prm.p, prm.A, GLOW_CONE)
    out = S * np.exp(-((np.abs(th) / prm.A) ** prm.p)) / norm
    return np.where(np.abs(th) <= GLOW_CONE, out, 0.0)


def _cone_integral(p: float, A: float, cone: float) -> float:
    """∫_{θ<cone} exp(−(θ/A)^p) 2π sin θ dθ by Gauss–Legendre in log-spaced panels."""
    edges = np.concatenate([[0.0], np.geomspace(cone * 1e-7, cone, 200)])
    return integrate_sphere(lambda t: np.exp(-((t / A) ** p)), edges)[-1]


GL_X, GL_W = np.polynomial.legendre.leggauss(8)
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
    T = check_T(T)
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
    q = check_q(q)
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
    q = check_q(q)
    return _glow_weights_cached(float(T), float(q))
