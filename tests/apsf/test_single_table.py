"""The packaged single-scattering shape table against the exact integral it tabulates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from veil import VeilError, apsf
from veil.apsf import _single, calibrated
from veil.apsf.models import single_scattering


def _exact_shape(theta: np.ndarray, T: float, q: float) -> np.ndarray:
    ref = single_scattering(_single.TAB_THETA.ravel(), T, q)
    return single_scattering(theta, T, q) / _single.cone_energy(ref)


def test_table_covers_the_calibrated_box() -> None:
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    with np.load(_single.SINGLE_FILE) as data:
        assert data["log_shape"].shape == (_single.N_PARAM, _single.N_PARAM, _single.N_THETA)
        assert math.isclose(float(data["log_T"][0]), math.log(t_lo), rel_tol=1e-9)
        assert math.isclose(float(data["log_T"][-1]), math.log(t_hi), rel_tol=1e-9)
        assert math.isclose(float(data["log_1mq"][0]), math.log(1 - q_hi), rel_tol=1e-9)
        assert math.isclose(float(data["log_1mq"][-1]), math.log(1 - q_lo), rel_tol=1e-9)


@pytest.mark.parametrize("i, j", [(0, 0), (24, 24), (7, 19), (13, 3)])
def test_table_nodes_are_the_exact_integral(i: int, j: int) -> None:
    # The file is what build_table writes: recompute a few nodes.
    with np.load(_single.SINGLE_FILE) as data:
        T, q = math.exp(data["log_T"][i]), 1.0 - math.exp(data["log_1mq"][j])
        stored = data["log_shape"][i, j].astype(np.float64)
    np.testing.assert_allclose(stored, _single.exact_log_shape(T, q), atol=2e-6)


def test_interpolated_shape_between_nodes() -> None:
    rng = np.random.default_rng(5)
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    worst = 0.0
    for _ in range(12):
        T = math.exp(rng.uniform(math.log(t_lo), math.log(t_hi)))
        q = 1.0 - math.exp(rng.uniform(math.log(1 - q_hi), math.log(1 - q_lo)))
        log_theta, theta_l = _single.shape_at(T, q)
        theta = np.exp(log_theta)
        assert math.isclose(_single.cone_energy(theta_l / theta), 1.0, rel_tol=1e-12)
        l1 = _single.cone_energy(np.abs(theta_l / theta - _exact_shape(theta, T, q)))
        worst = max(worst, l1)
    assert worst < 2e-4


def test_outside_the_table_is_refused() -> None:
    with pytest.raises(VeilError, match="outside the single-scattering table"):
        _single.shape_at(50.0, 0.5)


def test_glow_profile_single_part_follows_the_exact_integral() -> None:
    # The renderer's single-scattering part (unit energy within the cone) at a shape point.
    T, q = 0.3, 0.9
    _, single = calibrated.glow_parts(T, q)
    theta = np.geomspace(1e-4, apsf.GLOW_CONE * 0.99, 50)
    np.testing.assert_allclose(single(theta), _exact_shape(theta, T, q), rtol=2e-3)
