"""The calibrated APSF: single scattering (exact) plus a generalized Gaussian fitted to the
photon oracle for the multiply scattered light, and the energy rules every renderer shares.

The packaged table (:data:`CALIBRATION_FILE`, written by ``benchmarks/calibrate_apsf.py``)
holds, per node of a ``(T, q)`` grid, the share ``f`` of the glow within the 40° cone that is
multiply scattered, the two generalized Gaussians (shape ``p``, widths ``σ`` and ``σ_wide``,
the wide one with share ``w``) that carry it, and the scattered fraction within several cones.
The glow is (θ ≤ 40°, each part scaled to unit energy within the cone)

``L(θ) = S · [(1 − f) ĝ_ss(θ) + f ((1 − w) ĝ(θ; p, σ) + w ĝ(θ; p, σ_wide))]``,

``ĝ_ss`` the exact once-scattered radiance (:func:`~veil.apsf.models.single_scattering`),
``ĝ(θ; p, σ) ∝ exp(−(θ/A)^p)`` and ``S`` the scattered fraction within the cone.

This module is the one home of the rules every renderer (NumPy, ``veil.augment``,
``veil.torch``) takes the calibrated kernel's shape and energy from: :func:`calibrated_range`,
:func:`glow_shape_point` (where the shape is taken: ``(T, q)`` clamped to the grid) and
:func:`glow_weights` (the energies, for any ``T ≥ 0``).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy import special

from .._errors import VeilError
from .._validate import check_scalar
from . import _single
from ._bspline import TensorSpline
from ._common import (
    CALIBRATION_FILE,
    GLOW_CONE,
    GGDParams,
    angles,
    check_q,
    check_T,
    ggd_scale,
    real_array,
)

__all__ = [
    "GlowShape",
    "calibrated_apsf",
    "calibrated_params",
    "calibrated_range",
    "calibrated_shape",
    "calibration_table",
    "energy_weights",
    "glow_parts",
    "glow_profile",
    "glow_shape_point",
    "glow_weights",
    "scattered_fraction",
]

# The calibration's splines in the order of its coefficient table (see _load_calibration);
# log S of each cone follows.
_SHAPE_SPLINES = ("log_p", "log_sigma", "log_ratio", "logit_f", "logit_w")

# Logit bound of the shares f and w in the table's splines (|logit| ≤ 12: within 6e-6 of 0 or
# 1, where the glow's shape no longer depends on them).
_LOGIT_MAX = 12.0


@dataclass(frozen=True)
class GlowShape:
    """Shape of the calibrated glow at one ``(T, q)`` (see :func:`calibrated_apsf`).

    Attributes
    ----------
    f : float
        Share of the glow's energy within 40° that is multiply scattered; the rest, ``1 − f``,
        is the exact single scattering.
    w : float
        Share of the multiply scattered light carried by the wide generalized Gaussian.
    p, sigma, sigma_wide : float
        Shape of both generalized Gaussians and their standard deviations (radians),
        ``sigma ≤ sigma_wide``.
    """

    f: float
    w: float
    p: float
    sigma: float
    sigma_wide: float

    @property
    def narrow(self) -> GGDParams:
        """The narrow generalized Gaussian ``(p, sigma)``."""
        return GGDParams(self.p, self.sigma)

    @property
    def wide(self) -> GGDParams:
        """The wide generalized Gaussian ``(p, sigma_wide)``."""
        return GGDParams(self.p, self.sigma_wide)


def _logit(v: Any) -> np.ndarray:
    x = np.clip(np.asarray(v, dtype=float), 1e-300, 1.0 - 1e-16)
    return np.clip(np.log(x) - np.log1p(-x), -_LOGIT_MAX, _LOGIT_MAX)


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

    cones = np.radians(np.asarray(data["cone_deg"], dtype=float))
    frac = np.log(np.asarray(data["fraction"], dtype=float))      # (nT, nq, ncone)
    # The splines in the order of _SHAPE_SPLINES, then log S of each cone.
    tables = [np.log(data["p"]), np.log(data["sigma"]),
              np.log(np.asarray(data["sigma_wide"]) / np.asarray(data["sigma"])),
              _logit(data["f"]), _logit(data["w"])] + [frac[:, :, i] for i in range(cones.size)]
    splines = [RectBivariateSpline(np.log(Tg), qg, np.asarray(v, dtype=float), kx=kx, ky=ky,
                                   s=0) for v in tables]
    # Interpolating (s = 0) splines on one grid share their knots: one coefficient table,
    # evaluated at a point for all of them at once.
    tx, ty, _ = splines[0].tck
    n_x, n_y = tx.size - kx - 1, ty.size - ky - 1
    coefficients = np.stack([sp.tck[2].reshape(n_x, n_y) for sp in splines], axis=-1)
    spline = TensorSpline(tx, ty, kx, ky, coefficients)
    return {"data": data, "T": Tg, "q": qg, "cones": cones, "splines": spline}


def _table() -> dict[str, Any]:
    return _load_calibration(str(CALIBRATION_FILE))


def calibration_table() -> dict[str, Any]:
    """The packaged calibration table: a copy of the JSON content of :data:`CALIBRATION_FILE`.

    Grid ``T``, ``q``; per node the multiply scattered share ``f``, the generalized Gaussians
    ``p``, ``sigma``, ``sigma_wide`` (radians) and ``w``, the scattered fraction per cone
    (``cone_deg``, ``fraction``), the fit quality (``l1``, ``noise_floor``), photons, seeds
    and estimator; the veil version and date.
    """
    return json.loads(json.dumps(_table()["data"]))


@functools.lru_cache(maxsize=1)
def calibrated_range() -> tuple[tuple[float, float], tuple[float, float]]:
    """``((T_min, T_max), (q_min, q_max))`` of the packaged calibration grid.

    The one home of the range every renderer (NumPy, ``veil.augment``, ``veil.torch``)
    clamps the kernel's shape to (:func:`glow_shape_point`); energies extend beyond it
    (:func:`glow_weights`).

    Examples
    --------
    >>> (t_lo, t_hi), (q_lo, q_hi) = calibrated_range()
    >>> bool(0 < t_lo < 0.1 and t_hi >= 20 and q_lo < 0.05 and q_hi >= 0.98)
    True
    """
    cal = _table()
    Tg, qg = cal["T"], cal["q"]
    return (float(Tg[0]), float(Tg[-1])), (float(qg[0]), float(qg[-1]))


def glow_shape_point(T: float, q: float) -> tuple[float, float]:
    """The ``(T, q)`` at which the glow kernel's *shape* is taken: clamped to the grid.

    Thinner media than the grid's first ``T`` take its shape (single scattering, within a
    few per cent of the ``T → 0`` limit there), thicker ones and ``q`` beyond the grid the
    nearest calibrated shape; their energy follows :func:`glow_weights`.

    Examples
    --------
    >>> (t_lo, t_hi), (q_lo, q_hi) = calibrated_range()
    >>> glow_shape_point(50.0, 0.995) == (t_hi, q_hi)
    True
    """
    return _shape_point(check_scalar(T, "T", low=0.0), check_q(q))


def _shape_point(T: float, q: float) -> tuple[float, float]:
    """:func:`glow_shape_point` without argument checks."""
    (lo, hi), (qlo, qhi) = calibrated_range()
    return min(max(T, lo), hi), min(max(q, qlo), qhi)


def _table_values(log_T: float, q: float) -> tuple[float, ...]:
    """Every spline of the calibration table at ``(log T, q)`` (clamped to the grid)."""
    return _table_values_many([(log_T, q)])[0]


# The table's splines at the points ``(log T, q)`` evaluated so far (the shape and the energy
# of one (T, q) share them); at most _CACHE_SIZE, then started again.
_TABLE_VALUES: dict[tuple[float, float], tuple[float, ...]] = {}
_CACHE_SIZE = 4096


def _table_values_many(points: Sequence[tuple[float, float]]) -> list[tuple[float, ...]]:
    """:func:`_table_values` at each point, the missing ones evaluated together."""
    return _cached(_TABLE_VALUES, points, lambda missing: [
        tuple(row) for row in _table()["splines"].many(*zip(*missing)).tolist()])


def _cached(cache: dict[Any, Any], keys: Sequence[Any],
            compute: Callable[[list[Any]], Iterable[Any]]) -> list[Any]:
    """``cache[k]`` for every ``k`` of ``keys``, the missing ones from one ``compute(list)``
    (the cache holds at most _CACHE_SIZE: started again when full; safe across threads)."""
    found: dict[Any, Any] = {}
    missing: list[Any] = []
    for key in dict.fromkeys(keys):
        value = cache.get(key)
        if value is None:
            missing.append(key)
        else:
            found[key] = value
    if missing:
        new = dict(zip(missing, compute(missing)))
        if len(cache) + len(new) > _CACHE_SIZE:
            cache.clear()
        cache.update(new)
        found.update(new)
    return [found[key] for key in keys]


@functools.lru_cache(maxsize=4096)
def _shape(T: float, q: float) -> GlowShape:
    """The glow's shape at the shape point of ``(T, q)`` (no argument checks)."""
    Ts, qs = _shape_point(T, q)
    return _shape_of(_table_values(math.log(Ts), qs))


def _shape_of(values: Sequence[float]) -> GlowShape:
    """The glow's shape from the table's splines at its point."""
    at = dict(zip(_SHAPE_SPLINES, values))

    def share(name: str) -> float:
        return 1.0 / (1.0 + math.exp(-min(max(at[name], -_LOGIT_MAX), _LOGIT_MAX)))

    sigma = math.exp(at["log_sigma"])
    return GlowShape(f=share("logit_f"), w=share("logit_w"), p=math.exp(at["log_p"]),
                     sigma=sigma, sigma_wide=sigma * math.exp(max(at["log_ratio"], 0.0)))


def calibrated_shape(T: float, q: float) -> GlowShape:
    """Shape of the calibrated glow at ``(T, q)``: shares and generalized Gaussians.

    Bicubic splines over ``(log T, q)`` of ``logit f``, ``logit w``, ``log p``, ``log σ`` and
    ``log(σ_wide/σ)`` between the smoothed Monte Carlo fits of the table, taken at
    :func:`glow_shape_point` (outside the grid, the nearest grid shape).

    Raises
    ------
    VeilError
        ``T ≤ 0`` or ``q`` outside (0, 1).

    Examples
    --------
    >>> thin, thick = calibrated_shape(0.05, 0.9), calibrated_shape(20.0, 0.9)
    >>> bool(thin.f < 0.2 < 0.9 < thick.f), bool(thin.sigma <= thin.sigma_wide)
    (True, True)
    """
    T = check_T(T)
    q = check_q(q)
    return _shape(T, q)


def calibrated_params(T: float, q: float) -> GGDParams:
    """Shape ``(p, σ in radians)`` of the calibrated glow's narrow generalized Gaussian.

    ``calibrated_shape(T, q).narrow``: one of the two generalized Gaussians that carry the
    multiply scattered light (:func:`calibrated_shape` has both and their shares).

    Raises
    ------
    VeilError
        ``T ≤ 0`` or ``q`` outside (0, 1).

    Examples
    --------
    >>> g = calibrated_params(3.0, 0.85)
    >>> bool(0 < g.p < 3 and 0 < g.sigma)
    True
    """
    return calibrated_shape(T, q).narrow


@functools.lru_cache(maxsize=4096)
def _cone_fractions(T: float, q: float) -> tuple[float, ...]:
    """Scattered fraction within each table cone, for any ``T > 0``: the off-grid rule.

    ``q`` is clamped to the grid; below the smallest T single scattering, ``S ∝ 1 − e^{−T}``,
    from the grid's first value; above the largest T log-linear in T with the grid's last
    slope, never growing.
    """
    (lo, hi), (qlo, qhi) = calibrated_range()
    qc = min(max(q, qlo), qhi)

    def at(t: float) -> np.ndarray:
        return np.exp(np.array(_table_values(math.log(t), qc)[len(_SHAPE_SPLINES):]))

    if T < lo:
        return tuple(at(lo) * (-math.expm1(-T) / -math.expm1(-lo)))
    if T > hi:
        s_hi, s_in = at(hi), at(0.8 * hi)
        slope = np.minimum(0.0, np.log(np.maximum(s_hi, 1e-300) / np.maximum(s_in, 1e-300))
                           / (0.2 * hi))
        return tuple(s_hi * np.exp(slope * (T - hi)))
    return tuple(at(T))


def scattered_fraction(T: float, q: float, *, within: float = GLOW_CONE) -> float:
    """Scattered energy reaching the observer, relative to the unattenuated direct light.

    The light scattered into the observer from directions within ``within`` radians of the
    source direction, in units of the clear-air irradiance ``1/(4π d²)`` — the number to put
    beside the unscattered ``exp(−T)`` (SPEC §4). Interpolated (bicubic in ``(log T, q)`` of
    the logarithm and monotone in the cone angle) from the Monte Carlo calibration; off the
    grid, the rule of :func:`glow_weights`.

    Parameters
    ----------
    T, q : float
        Optical thickness (> 0) and forward-scattering parameter in (0, 1).
    within : float
        Cone half-angle in radians, in (0, π]; default :data:`GLOW_CONE` (40°), the extent of
        the calibrated glow kernel. ``math.pi`` gives all the scattered light.

    Raises
    ------
    VeilError
        ``T ≤ 0``, ``q`` outside (0, 1) or ``within`` outside (0, π].

    Warnings
    --------
    In an infinite non-absorbing medium the total scattered light grows like ``3(1 − q)T``
    (diffusion) and most of it arrives from far off the source direction; only the light
    within the imaged cone belongs in a kernel. Beyond the grid's largest ``T`` the fraction
    is held from growing (see :func:`glow_weights`).

    Examples
    --------
    >>> bool(0 < scattered_fraction(2.0, 0.9) < scattered_fraction(2.0, 0.9, within=np.pi))
    True
    """
    T = check_T(T)
    q = check_q(q)
    within = check_scalar(within, "within", low=0.0, high=math.pi, low_open=True)
    return _fraction_within(float(T), float(q), float(within))


@functools.lru_cache(maxsize=64)
def _table_cone(within: float) -> int:
    """Index of the table cone ``within`` is (to 1e-12), or -1."""
    cones = _table()["cones"]
    k = int(np.searchsorted(cones, within))
    return k if k < cones.size and math.isclose(cones[k], within, rel_tol=1e-12) else -1


def _fraction_within(T: float, q: float, within: float) -> float:
    from scipy.interpolate import PchipInterpolator

    vals = _cone_fractions(T, q)
    # Energy within a cone grows from 0 at θ = 0: the running maximum of the table's values,
    # interpolated monotonically between its cones.
    k = _table_cone(within)
    if k >= 0:
        return float(max(0.0, *vals[:k + 1]))       # a table cone: its value exactly
    xs = np.concatenate([[0.0], _table()["cones"]])
    ys = np.maximum.accumulate(np.concatenate([[0.0], vals]))
    return float(PchipInterpolator(xs, ys)(within))


def _single_profile(theta: np.ndarray, T: float, q: float) -> np.ndarray:
    """Single scattering at a shape point at unit energy within the cone, interpolated
    (smooth θ·L_ss in log θ) from the packaged table (:mod:`veil.apsf._single`), θ ≤ 40°."""
    log_t, tl = _single.shape_at(T, q)
    th = np.maximum(np.abs(theta), 1e-300)
    return np.interp(np.log(th), log_t, tl) / th


def glow_parts(T: float, q: float) -> tuple[GlowShape, Any]:
    """The calibrated glow's shape and its single scattering at :func:`glow_shape_point`.

    ``(shape, single)``: ``single(θ)`` is the exact single scattering scaled to unit energy
    within the 40° cone (zero beyond); the parts a renderer needs to build the kernel of
    :func:`calibrated_apsf` from (as :func:`veil.apsf.kernel` does).

    Examples
    --------
    >>> shape, single = glow_parts(2.0, 0.9)
    >>> bool(0 < shape.f < 1), bool(single(0.01) > single(0.1) > 0), float(single(1.0))
    (True, True, 0.0)
    """
    T = check_T(T)
    q = check_q(q)
    Ts, qs = _shape_point(T, q)

    def single(theta: Any) -> np.ndarray:
        th = np.abs(np.asarray(theta, dtype=float))
        return np.where(th <= GLOW_CONE, _single_profile(th, Ts, qs), 0.0)

    return _shape(T, q), single


def glow_profile(T: float, q: float) -> Any:
    """``profile(θ)`` of the calibrated glow's shape at :func:`glow_shape_point`: unit energy
    within the 40° cone, zero beyond (``calibrated_apsf / scattered_fraction``).

    Examples
    --------
    >>> prof = glow_profile(2.0, 0.9)
    >>> bool(prof(0.01) > prof(0.3) > 0)
    True
    """
    return _glow_profile(check_T(T), check_q(q))


def glow_profiles(T: Any, q: Any, theta: Any) -> np.ndarray:
    """``glow_profile(T[k], q[k])(theta)`` for every ``k``, one row each (shape
    ``(len(T),) + theta.shape``): the batched form for callers that evaluate many ``(T, q)``
    at the same angles (the two-image estimator's transfer). Each row is the profile
    evaluated alone, to the last bit.

    Examples
    --------
    >>> rows = glow_profiles([0.5, 2.0], [0.9, 0.8], [0.01, 0.3])
    >>> rows.shape, bool(np.all(rows[1] == glow_profile(2.0, 0.8)([0.01, 0.3])))
    ((2, 2), True)
    """
    Ts = real_array(T, "T", "optical thicknesses").ravel()
    qs = real_array(q, "q", "forward-scattering parameters").ravel()
    if Ts.size != qs.size:
        raise VeilError(f"T and q must have the same number of values, got {Ts.size} and "
                        f"{qs.size}")
    points = [_shape_point(check_T(t), check_q(v)) for t, v in zip(Ts.tolist(), qs.tolist())]
    return _profile_values(_glow_terms(points), angles(theta))


@functools.lru_cache(maxsize=256)
def _glow_profile(T: float, q: float) -> Any:
    terms = _glow_terms([_shape_point(T, q)])

    def profile(theta: Any) -> np.ndarray:
        return _profile_values(terms, np.asarray(theta, dtype=float))[0]

    return profile


class _GlowTerms(NamedTuple):
    """The calibrated glow's profile at one shape point:
    ``single · L_ss(θ) + narrow · exp(−(θ/A)^p) + wide · exp(−(θ/A_wide)^p)``, ``L_ss``
    interpolated from ``theta_l / θ``."""

    single: float               # 1 − f
    theta_l: np.ndarray         # θ · L_ss at TAB_THETA, unit energy within the cone
    narrow: float               # f (1 − w) over the narrow Gaussian's energy within the cone
    wide: float                 # f w over the wide one's
    p: float
    scale: float                # A of the narrow Gaussian
    scale_wide: float


# The terms of the shape points evaluated so far.
_TERMS: dict[tuple[float, float], _GlowTerms] = {}


def _glow_terms(points: Sequence[tuple[float, float]]) -> list[_GlowTerms]:
    """The profile's terms at each shape point (no argument checks), the missing ones
    evaluated together."""
    return _cached(_TERMS, points, _new_terms)


def _new_terms(points: list[tuple[float, float]]) -> list[_GlowTerms]:
    """:func:`_glow_terms` of shape points, the array work over all of them at once (each
    row as alone)."""
    shapes = [_shape_of(row) for row in _table_values_many([(math.log(T), q)
                                                            for T, q in points])]
    scales = [(ggd_scale(g.p, g.sigma), ggd_scale(g.p, g.sigma_wide)) for g in shapes]
    energies = _cone_integrals([g.p for g in shapes], scales, GLOW_CONE).tolist()
    return [_GlowTerms(single=1.0 - g.f, theta_l=theta_l, narrow=g.f * (1.0 - g.w) / e,
                       wide=g.f * g.w / e_wide, p=g.p, scale=a, scale_wide=a_wide)
            for theta_l, g, (a, a_wide), (e, e_wide)
            in zip(_single.shapes_at(points), shapes, scales, energies)]


# Rows _profile_values evaluates together (their temporaries stay in cache), and the fewest
# for which it finds the single scattering's panels once for all rows rather than with
# np.interp row by row (the same values either way).
_CHUNK_ROWS = 8
_GATHER_ROWS = 4


def _profile_values(terms: list[_GlowTerms], theta: np.ndarray) -> np.ndarray:
    """The profile of every ``terms`` at ``theta``, one row each (every operation
    elementwise or row by row: a row does not depend on the others)."""
    th = np.abs(theta).ravel()
    safe = np.maximum(th, 1e-300)
    log_th = np.log(safe)
    nodes = _single.LOG_TAB_THETA
    panels = None
    if len(terms) >= _GATHER_ROWS:
        # np.interp's rule: panel slope times offset plus the panel's left value, the end
        # values outside.
        x = np.clip(log_th, nodes[0], nodes[-1])
        panel = np.searchsorted(nodes, x, side="right") - 1
        panels = (panel, x - nodes[panel])
    inside = th <= GLOW_CONE
    outside = None if inside.all() else ~inside
    out = np.empty((len(terms), th.size))
    for start in range(0, len(terms), _CHUNK_ROWS):
        chunk = terms[start:start + _CHUNK_ROWS]
        rows = out[start:start + len(chunk)]
        if panels is None:
            for row, t in zip(rows, chunk):
                row[:] = np.interp(log_th, nodes, t.theta_l)
        else:
            values = np.array([t.theta_l for t in chunk])
            slopes = np.zeros_like(values)
            slopes[:, :-1] = np.diff(values, axis=1) / np.diff(nodes)
            np.multiply(slopes[:, panels[0]], panels[1], out=rows)
            rows += values[:, panels[0]]
        rows /= safe
        single, narrow, wide, p, scale, scale_wide = np.array(
            [(t.single, t.narrow, t.wide, t.p, t.scale, t.scale_wide) for t in chunk]
        ).T[:, :, None]
        rows *= single
        for weight, a in ((narrow, scale), (wide, scale_wide)):
            part = th / a
            part **= p
            np.negative(part, out=part)
            np.exp(part, out=part)
            part *= weight
            rows += part
        if outside is not None:
            rows[:, outside] = 0.0
    return out.reshape((len(terms), *theta.shape))


def calibrated_apsf(theta: Any, T: float, q: float) -> np.ndarray:
    """Calibrated APSF: exact single scattering plus two generalized Gaussians (SPEC §4).

    ``L(θ) = S [(1 − f) ĝ_ss(θ) + f ((1 − w) ĝ(θ; p, σ) + w ĝ(θ; p, σ_wide))]`` for θ ≤ 40°
    and 0 beyond, each part scaled to unit energy within the cone: ``ĝ_ss`` the exact
    once-scattered radiance (:func:`single_scattering`); ``ĝ(θ; p, σ) ∝ exp(−(θ/A)^p)`` the
    multiply scattered light, share ``f``, shapes from :func:`calibrated_shape`; and
    ``S = scattered_fraction(T, q)``: radiance per steradian relative to the clear-air
    irradiance, comparable with :attr:`MonteCarloResult.radiance`.

    Parameters
    ----------
    theta : array_like
        Angle(s) from the source direction, radians.
    T, q : float
        ``T > 0``, ``q`` in (0, 1). The shape is calibrated for T in [0.02, 20] and q in
        [0.02, 0.98] and taken at the nearest point of that box outside it
        (:func:`glow_shape_point`); the energy follows :func:`glow_weights`.

    Returns
    -------
    ndarray

    Raises
    ------
    VeilError
        ``T ≤ 0``, ``q`` outside (0, 1), or a non-finite or non-real angle.

    Warnings
    --------
    Validated within 40° only; the normalized L1 distances to the oracle over the grid and at
    hold-out points are in ``docs/apsf.md``.

    Examples
    --------
    >>> L = calibrated_apsf([0.01, 0.3], 2.0, 0.9)
    >>> bool(L[0] > L[1] > 0)
    True
    """
    th = angles(theta)
    T = check_T(T)
    q = check_q(q)
    return scattered_fraction(T, q) * _glow_profile(float(T), float(q))(th)


# Terms of the series of _cone_integrals: k, 2k + 2, log (2k + 1)! and the sign.
_SERIES_K = np.arange(7)
_SERIES_ORDER = 2.0 * _SERIES_K + 2.0
_SERIES_LOG_FACTORIAL = special.gammaln(_SERIES_ORDER)
_SERIES_SIGN = np.where(_SERIES_K % 2 == 0, 1.0, -1.0)


def _cone_integrals(p: Sequence[float], scales: Sequence[tuple[float, float]],
                    cone: float) -> np.ndarray:
    """∫_{θ<cone} exp(−(θ/A)^p) 2π sin θ dθ in closed form: ``(n, 2)``, for the two ``A``
    of ``scales[k]`` with ``p[k]`` (each row as alone).

    With ``sin θ = Σ_k (−1)^k θ^{2k+1} / (2k+1)!`` each term is an incomplete gamma
    integral, ``∫_0^c θ^{2k+1} e^{−(θ/A)^p} dθ = A^{2k+2} Γ(s) P(s, (c/A)^p) / p`` with
    ``s = (2k+2)/p``; seven terms reach double precision for cones up to 40° (the eighth is
    at most ``2 c^{14}/16! ≈ 6e-16`` of the first there) and well beyond.
    """
    s = _SERIES_ORDER / np.array(p)[:, None, None]                       # (n, 1, 7)
    log_scale = np.array([[[math.log(a)] for a in pair] for pair in scales])  # (n, 2, 1)
    log_p = np.array([math.log(v) for v in p])[:, None, None]
    log_terms = _SERIES_ORDER * log_scale + special.gammaln(s) - log_p - _SERIES_LOG_FACTORIAL
    x = np.array([[[(cone / a) ** v] for a in pair] for v, pair in zip(p, scales)])
    terms = _SERIES_SIGN * np.exp(log_terms) * special.gammainc(s, x)
    return 2.0 * math.pi * terms.sum(axis=-1)


# --------------------------------------------------------------------------- energy rules

def energy_weights(T: float, q: float) -> tuple[float, float]:
    """``(direct, scattered) = (exp(−T), scattered_fraction(T, q))`` (SPEC §4).

    Both relative to the clear-air irradiance; the image-formation kernel is
    ``direct · δ + scattered · h_glow``. The same numbers as :func:`glow_weights` for
    ``T > 0``.

    Examples
    --------
    >>> d, s = energy_weights(2.0, 0.9)
    >>> round(d, 6)
    0.135335
    """
    T = check_T(T)
    q = check_q(q)
    return float(math.exp(-T)), _fraction_within(float(T), float(q), GLOW_CONE)


def glow_weights(T: float, q: float) -> tuple[float, float]:
    """``(direct, scattered)`` energy of the image-formation kernel for any ``T ≥ 0``.

    The one rule every renderer uses: the calibrated table inside its grid; ``q`` clamped
    to the grid; below the smallest T the scattered fraction follows single scattering,
    ``S ∝ 1 − exp(−T)``, from the grid's first value; above the largest it is extrapolated
    log-linearly in T with the grid's last slope (never growing); ``T = 0`` gives ``(1, 0)``.

    Examples
    --------
    >>> glow_weights(0.0, 0.9)
    (1.0, 0.0)
    >>> glow_weights(2.0, 0.9) == energy_weights(2.0, 0.9)
    True
    """
    T = check_scalar(T, "T", low=0.0)
    q = check_q(q)
    if T == 0.0:
        return 1.0, 0.0
    return energy_weights(T, q)
