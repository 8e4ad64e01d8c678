"""The fast Fourier model of from_pair: eigenvalues from the radial profile (Hankel
transform) against the rendered kernels' exact DCT eigenvalues, and its (T, q) tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from veil import apsf, estimate, simulate
from veil.estimate import _transfer
from veil.estimate._fourier import _eigenvalues, frequency_cells

pytestmark = pytest.mark.skipif(
    not _transfer.profile_is_ggd(),
    reason="the calibrated glow is not one generalized Gaussian: from_pair renders kernels")


@pytest.mark.parametrize("pixel_angle", [0.004, 0.0025])
def test_radial_transfer_matches_rendered_kernels(pixel_angle):
    shape = (128, 160)
    cells = frequency_cells(shape)
    tr = _transfer.RadialTransfer(cells.nu, pixel_angle, harmonics=(cells.cos4, cells.cos8))
    for T, q in [(1.3, 0.72), (3.0, 0.85), (6.5, 0.94)]:
        exact = _eigenvalues(simulate.weather_kernel(T, q, pixel_angle=pixel_angle), shape)
        err = tr(T, q)[cells.labels] - exact.ravel()
        assert np.abs(err).max() < 1e-3
        assert np.sqrt(np.mean(err**2)) < tr.accuracy
        low = cells.nu[cells.labels] < 0.02
        assert np.sqrt(np.mean(err[low] ** 2)) < tr.accuracy


def test_tables_follow_the_calibration():
    rng = np.random.default_rng(2)
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    scat = _transfer.NodeTable(_transfer._log_scattered, _transfer._SCATTERED_STEPS)
    shape = _transfer.NodeTable(_transfer._log_shape, _transfer._SHAPE_STEPS)
    for _ in range(40):
        T = math.exp(rng.uniform(math.log(t_lo), math.log(t_hi)))
        q = rng.uniform(q_lo, q_hi)
        assert abs(math.exp(scat(T, q)[0]) / apsf.energy_weights(T, q)[1] - 1) < 2e-3
        prm = apsf.calibrated_params(T, q)
        np.testing.assert_allclose(np.exp(shape(T, q)), [prm.p, prm.A], rtol=5e-3)


def test_default_settings_pair_is_fast_and_accurate():
    # 128² with the camera-aware default pixel angle (60° over the width): no 2-D kernel
    # renders, a few hundred transform evaluations.
    from skimage import data, transform

    f = transform.resize(data.astronaut()[..., 1] / 255.0, (128, 128), anti_aliasing=True)
    rng = np.random.default_rng(0)
    truth = (3.2, 0.83, 1.8, 0.9)
    g1 = simulate.weather(f, *truth[:2], precision="double")
    g2 = simulate.weather(f, *truth[2:], precision="double")
    g1 = g1 + rng.normal(0, g1.std() / 100, g1.shape)
    g2 = g2 + rng.normal(0, g2.std() / 100, g2.shape)
    calls = []
    est = estimate.from_pair(np.clip(g1, 0, None), np.clip(g2, 0, None),
                             progress=calls.append)
    assert est.determined, est.reason
    assert calls and calls == list(range(1, len(calls) + 1))
    assert abs(est.T1 / truth[0] - 1) < 0.02 and abs(est.T2 / truth[2] - 1) < 0.02
    assert abs(est.q1 - truth[1]) < 0.01 and abs(est.q2 - truth[3]) < 0.01
