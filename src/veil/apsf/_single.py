"""The single-scattering shape of the calibrated glow, tabulated over ``(T, q)`` (private).

The calibrated glow's thin-medium part is the exact once-scattered radiance
(:func:`veil.apsf.models.single_scattering`), a one-dimensional integral per angle that costs
tens of milliseconds per ``(T, q)`` at the angles a kernel needs. Its *shape* (scaled to unit
energy within the 40° cone) is very smooth in ``(log T, log(1 − q))`` and in ``log θ``, so it
is tabulated once (:data:`SINGLE_FILE`, written by ``benchmarks/calibrate_apsf.py single``)
and interpolated: bicubic splines over the parameters, a cubic spline in ``log θ``. Every
renderer and the two-image estimator take the shape from here, so they agree exactly.

Accuracy against the exact integral, both at unit energy within the cone: L1 at most 5.6e-5
at 40 random points of the calibrated box (``tests/apsf/test_single_table.py`` bounds it by
2e-4 at 12 others).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from .._errors import VeilError
from ._bspline import TensorSpline
from ._common import GL_W, GL_X, GLOW_CONE
from .models import single_scattering

#: The packaged table.
SINGLE_FILE: Path = Path(__file__).parents[1] / "_resources" / "apsf_single_scattering.npz"
#: Nodes of the table: 25 in ``log T`` and in ``log(1 − q)`` over the calibrated box, 97
#: angles geometric over [1e-7, 1] of the cone (measured: L1 ≈ 5e-5 between nodes; 13 nodes
#: per axis gave 5e-4, cubic in ``log θ`` with 97 angles 4e-6).
N_PARAM = 25
N_THETA = 97

# Angles at which a renderer takes the shape: Gauss–Legendre nodes on log-spaced panels up to
# the cone (the cusp ~1/θ needs the small angles); also the quadrature of the unit energy.
TAB_EDGES = np.concatenate([[0.0], np.geomspace(GLOW_CONE * 1e-7, GLOW_CONE, 80)])
TAB_THETA = (0.5 * (TAB_EDGES[1:, None] + TAB_EDGES[:-1, None])
             + 0.5 * (TAB_EDGES[1:, None] - TAB_EDGES[:-1, None]) * GL_X)
_HALF_WIDTHS = 0.5 * (TAB_EDGES[1:] - TAB_EDGES[:-1])
_TAB_THETA_FLAT = TAB_THETA.ravel()
_SIN_TAB_THETA = np.sin(TAB_THETA)
#: ``log θ`` at :data:`TAB_THETA` (flattened; read-only).
LOG_TAB_THETA = np.log(_TAB_THETA_FLAT)
LOG_TAB_THETA.flags.writeable = False


def table_theta() -> np.ndarray:
    """The table's angles (radians)."""
    return np.geomspace(GLOW_CONE * 1e-7, GLOW_CONE, N_THETA)


def cone_energy(values: np.ndarray) -> float:
    """``∫_{θ<40°} L dΩ`` of a profile given at :data:`TAB_THETA` (its Gauss–Legendre rule)."""
    return float(np.sum(_HALF_WIDTHS * ((values.reshape(TAB_THETA.shape) * 2.0 * np.pi
                                         * _SIN_TAB_THETA) @ GL_W)))


def exact_log_shape(T: float, q: float, theta: np.ndarray | None = None) -> np.ndarray:
    """``log(θ · L_ss(θ) / E)`` at the table's angles, from the exact integral; ``E`` its
    energy within the cone (the function the table holds)."""
    th = table_theta() if theta is None else theta
    energy = cone_energy(single_scattering(TAB_THETA.ravel(), T, q))
    return np.log(th * single_scattering(th, T, q) / energy)


def build_table(t_range: tuple[float, float], q_range: tuple[float, float]
                ) -> dict[str, np.ndarray]:
    """The table's arrays over a ``(T, q)`` box (what ``calibrate_apsf.py single`` writes)."""
    log_t = np.linspace(math.log(t_range[0]), math.log(t_range[1]), N_PARAM)
    # increasing in log(1 − q): from the most forward-scattering q to the least
    log_c = np.linspace(math.log(1.0 - q_range[1]), math.log(1.0 - q_range[0]), N_PARAM)
    values = np.array([[exact_log_shape(math.exp(x), 1.0 - math.exp(y)) for y in log_c]
                       for x in log_t])
    return {"log_T": log_t, "log_1mq": log_c, "theta": table_theta(),
            "log_shape": values.astype(np.float32)}


@functools.lru_cache(maxsize=2)
def _load(path: str) -> tuple[TensorSpline, np.ndarray, tuple[float, float, float, float]]:
    from scipy.interpolate import CubicSpline, make_interp_spline

    try:
        with np.load(path, allow_pickle=False) as data:
            log_t, log_c = np.asarray(data["log_T"]), np.asarray(data["log_1mq"])
            theta = np.asarray(data["theta"])
            values = np.asarray(data["log_shape"], dtype=np.float64)
    except (OSError, KeyError, ValueError) as exc:
        raise VeilError(f"cannot read the single-scattering table {path}: {exc}") from None
    # The tensor-product interpolating cubic spline (not-a-knot) of the vector of log values.
    first = make_interp_spline(log_t, values, k=3, axis=0)
    second = make_interp_spline(log_c, first.c, k=3, axis=1)
    # A BSpline keeps its interpolation axis first in .c: back to (T, q, θ) order.
    coefficients = np.moveaxis(second.c, 0, 1)
    box = (float(log_t[0]), float(log_t[-1]), float(min(log_c)), float(max(log_c)))
    spline = TensorSpline(first.t, second.t, 3, 3, coefficients, pairwise_basis=True)
    # The cubic spline in log θ from the table's angles to TAB_THETA is linear in the values:
    # one (n_tab, N_THETA) matrix instead of a spline per (T, q).
    to_tab = CubicSpline(np.log(theta), np.eye(theta.size))(np.log(TAB_THETA.ravel()))
    return spline, to_tab, box


@functools.lru_cache(maxsize=1024)
def shape_at(T: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """``(log θ, θ · L)`` of the single-scattering shape at a shape point, at
    :data:`TAB_THETA`, scaled to unit energy within the cone by that quadrature (read-only
    arrays, shared by every caller).

    ``(T, q)`` must lie in the calibrated box (:func:`veil.apsf.glow_shape_point`).
    """
    row = shapes_at([(T, q)])[0]
    row.flags.writeable = False
    return LOG_TAB_THETA, row


def shapes_at(points: list[tuple[float, float]]) -> np.ndarray:
    """``θ · L`` of :func:`shape_at` at every shape point, one row each (each row as
    :func:`shape_at` gives it)."""
    spline, to_tab, (x_lo, x_hi, y_lo, y_hi) = _load(str(SINGLE_FILE))
    xs, ys = [], []
    tol = 1e-9
    for T, q in points:
        x, y = math.log(T), math.log1p(-q)
        if not (x_lo - tol <= x <= x_hi + tol and y_lo - tol <= y <= y_hi + tol):
            raise VeilError(f"(T, q) = ({T:g}, {q:g}) lies outside the single-scattering "
                            "table")
        xs.append(x)
        ys.append(y)
    # The map to TAB_THETA extrapolates (the angles below the table's) with large weights of
    # both signs: a vector at a time, as a row alone, so batches round as single points.
    out = np.empty((len(points), TAB_THETA.size))
    for row, log_values in zip(out, spline.many(xs, ys)):
        np.exp(to_tab @ np.array(log_values), out=row)
        row /= cone_energy(row / _TAB_THETA_FLAT)
    return out
