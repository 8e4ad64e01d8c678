"""Tests of veil.estimate.from_glow: (T, q) from the glow around point lights."""

from __future__ import annotations

import numpy as np
import pytest

from veil import VeilError, estimate, simulate


def _night(shape=(96, 128), lights=((30, 40), (60, 95)), level=0.03, flux=200.0):
    # A dark uniform scene with point lamps (HDR float: a lamp is far brighter than the
    # scene, its glow spreads over thousands of pixels).
    img = np.full(shape, level)
    for r, c in lights:
        img[r, c] = flux
    return img


@pytest.mark.parametrize("truth", [(1.6, 0.78), (3.5, 0.9)])
def test_recovers_simulated_glow_with_noise_and_found_lights(truth):
    rng = np.random.default_rng(1)
    img = _night()
    g = simulate.glow(img, *truth, precision="double")
    g = g + rng.normal(0, 2e-3, g.shape)
    est = estimate.from_glow(g, borders="reflect")  # simulate.glow mirrors at the borders
    assert {tuple(p) for p in est.lights} == {(30, 40), (60, 95)}
    assert est.determined, est.reason
    assert abs(est.T / truth[0] - 1) <= 0.10
    assert abs(est.q - truth[1]) <= 0.03
    for val, se, t in ((est.T, est.T_se, truth[0]), (est.q, est.q_se, truth[1])):
        assert 0 < se < np.inf and abs(val - t) < 4 * se + 1e-3


def test_given_lights_colour_and_as_dict():
    img = np.repeat(_night(lights=((40, 60),))[..., None], 3, axis=-1)
    g = simulate.glow(img, 2.2, 0.85, lights=[(40, 60)], precision="double")
    est = estimate.from_glow(g, lights=[(40, 60)], noise=1e-4, borders="reflect")
    assert abs(est.T - 2.2) < 0.05 and abs(est.q - 0.85) < 0.005
    d = est.as_dict()
    assert d["lights"] == [[40, 60]] and set(d) >= {"T", "q", "T_se", "q_se", "determined"}


def test_errors():
    with pytest.raises(VeilError, match="no light"):
        estimate.from_glow(np.zeros((32, 32)))
    with pytest.raises(VeilError, match="lights"):
        estimate.from_glow(_night(), lights=[(500, 3)])
    with pytest.raises(VeilError, match="lights"):
        estimate.from_glow(_night(), lights=np.ones((2, 3)))
    with pytest.raises(VeilError, match="threshold"):
        estimate.from_glow(_night(), threshold=0.0)


def test_shot_noise_is_modelled_not_read_as_misfit():
    # Poisson–Gaussian noise (σ² = σ0² + k·glow): weighted by the background's σ alone the
    # noisy core dominates the fit and the errors are too small (truth within 2 SE in 5 and
    # 2 of 12 seeds for T and q, RMSE 0.024 in T); with the per-pixel noise model 12 and 11
    # of 12, RMSE 0.008.
    from veil.estimate.glow import _signal_noise

    truth = (2.0, 0.88)
    g = simulate.glow(_night(lights=((48, 64),), flux=400.0), *truth, precision="double")
    glow_only = g - 0.03
    inside_T = inside_q = 0
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        noisy = g + rng.normal(0.0, 1.0, g.shape) * np.sqrt(2e-3 ** 2 + 4e-3 * glow_only)
        est = estimate.from_glow(noisy, borders="reflect")
        assert est.determined, est.reason
        assert 0.7 < est.residual < 1.3
        assert abs(est.T / truth[0] - 1) <= 0.03 and abs(est.q - truth[1]) <= 0.01
        inside_T += abs(est.T - truth[0]) < 2 * est.T_se
        inside_q += abs(est.q - truth[1]) < 2 * est.q_se
    assert inside_T >= 5 and inside_q >= 5
    # Gaussian noise alone: no per-pixel model (the constant σ stands)
    white = np.random.default_rng(9).normal(0.0, 2e-3, g.size)
    assert _signal_noise(white, glow_only.ravel(), np.ones(g.shape, bool), 2e-3) is None
