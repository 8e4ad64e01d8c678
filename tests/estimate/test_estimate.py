"""Tests of veil.estimate.from_pair (SPEC §4 application 2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from skimage import data, transform

from veil import VeilError, estimate, simulate

PA = 0.02


@pytest.fixture(scope="module")
def scene():
    return transform.resize(data.camera() / 255.0, (96, 96), anti_aliasing=True)


def _toy(T, q):
    # A symmetric family unrelated to veil.apsf: delta (weight e^-T) + Gaussian glow.
    x = np.arange(-12, 13)
    g = np.exp(-0.5 * (x / (10 * (1 - q))) ** 2)
    k = np.outer(g, g) / np.outer(g, g).sum() * (1 - np.exp(-T))
    k[12, 12] += np.exp(-T)
    return k


def test_recovers_toy_family_exactly(scene):
    g1 = simulate.convolve(scene, _toy(2.0, 0.8), precision="double")
    g2 = simulate.convolve(scene, _toy(0.7, 0.6), precision="double")
    est = estimate.from_pair(g1, g2, model=_toy)
    assert est.determined, est.reason
    np.testing.assert_allclose([est.T1, est.q1, est.T2, est.q2], [2.0, 0.8, 0.7, 0.6],
                               rtol=1e-3)


def test_recovers_calibrated_apsf_with_noise(scene):
    rng = np.random.default_rng(3)
    truth = (3.0, 0.85, 1.5, 0.9)
    g1 = simulate.weather(scene, *truth[:2], pixel_angle=PA, precision="double")
    g2 = simulate.weather(scene, *truth[2:], pixel_angle=PA, precision="double")
    s1, s2 = g1.std() / 100, g2.std() / 100  # 40 dB
    g1 = np.clip(g1 + rng.normal(0, s1, g1.shape), 0, None)
    g2 = np.clip(g2 + rng.normal(0, s2, g2.shape), 0, None)
    # with the noise estimated from the images (texture reads as noise: looser)
    rough = estimate.from_pair(g1, g2, pixel_angle=PA)
    assert rough.determined, rough.reason
    np.testing.assert_allclose([rough.T1, rough.T2], truth[::2], rtol=0.1)
    np.testing.assert_allclose([rough.q1, rough.q2], truth[1::2], atol=0.02)
    est = estimate.from_pair(g1, g2, pixel_angle=PA, noise=(s1, s2))
    assert est.determined, est.reason
    assert abs(est.T1 - 3.0) / 3.0 < 0.05 and abs(est.T2 - 1.5) / 1.5 < 0.05
    assert abs(est.q1 - 0.85) < 0.02 and abs(est.q2 - 0.9) < 0.02
    # the standard errors are honest to within a few sigma
    for val, se, t in zip((est.T1, est.q1, est.T2, est.q2),
                          (est.T1_se, est.q1_se, est.T2_se, est.q2_se), truth):
        assert 0 < se < np.inf and abs(val - t) < 6 * se + 1e-3
    assert 0.5 < est.residual < 2.0


@pytest.fixture(scope="module")
def scene128():
    return transform.resize(data.camera() / 255.0, (128, 128), anti_aliasing=True)


@pytest.mark.parametrize("kind", ["uint8", "40dB"])
def test_regression_uint8_and_40db_noise_estimated(scene128, kind):
    # Two cases that failed at 128 px before the band-statistics fit (noise variances as
    # intercepts): 40 dB biased T by ~10 %, uint8 ran T1 to the range edge (1.27 for 2.0).
    # Now (rendered kernels at this pixel angle): uint8 T 1.998 / 3.99, q 0.848 / 0.849;
    # 40 dB T 2.047 / 4.043.
    rng = np.random.default_rng(0)
    g1 = simulate.weather(scene128, 2.0, 0.85, pixel_angle=PA, precision="double")
    g2 = simulate.weather(scene128, 4.0, 0.85, pixel_angle=PA, precision="double")
    if kind == "uint8":
        g1 = np.round(np.clip(g1, 0, 1) * 255).astype(np.uint8)
        g2 = np.round(np.clip(g2, 0, 1) * 255).astype(np.uint8)
    else:
        g1 = g1 + rng.normal(0, g1.std() / 100, g1.shape)
        g2 = g2 + rng.normal(0, g2.std() / 100, g2.shape)
    est = estimate.from_pair(g1, g2, pixel_angle=PA)
    assert est.determined, est.reason
    np.testing.assert_allclose([est.T1, est.T2], [2.0, 4.0], rtol=0.05)
    np.testing.assert_allclose([est.q1, est.q2], [0.85, 0.85], atol=0.01)
    # the standard errors cover the truth within 5 sigma (quantization is not white noise)
    for val, se, t in zip((est.T1, est.q1, est.T2, est.q2),
                          (est.T1_se, est.q1_se, est.T2_se, est.q2_se), (2.0, 0.85, 4.0, 0.85)):
        assert 0 < se < np.inf and abs(val - t) < 5 * se + 1e-3


def test_q_standard_errors_cover_noise_draws_default_settings():
    # Near q = 0.9 the residual is far from linear in q and the fit used to stop short in
    # the valley, with q's linear SE ~30x too small: truth 8-10 SE away in two of these
    # four noise draws (chelsea 128 px, default settings). The q profile fits widen it and
    # the refit from a better profile point moves the estimate towards the truth.
    f = transform.resize(data.chelsea() / 255.0, (128, 128), anti_aliasing=True)
    truth = np.array([4.8, 0.885, 5.6, 0.904])
    c1 = simulate.weather(f, 4.8, 0.885, precision="double")
    c2 = simulate.weather(f, 5.6, 0.904, precision="double")
    for seed in range(4):
        rng = np.random.default_rng(seed)
        g1 = np.clip(c1 + rng.normal(0, c1.std() / 100, c1.shape), 0, None)
        g2 = np.clip(c2 + rng.normal(0, c2.std() / 100, c2.shape), 0, None)
        est = estimate.from_pair(g1, g2)
        assert est.determined, est.reason
        value = np.array([est.T1, est.q1, est.T2, est.q2])
        se = np.array([est.T1_se, est.q1_se, est.T2_se, est.q2_se])
        assert np.all(np.abs(value - truth) < 3.5 * se), (seed, (value - truth) / se)


def test_wide_glow_with_negative_eigenvalues_is_fitted():
    # Heavy, broad scattering (T = 5.6, q = 0.73) has a transfer that crosses zero (DCT
    # eigenvalues down to -0.037 here). The fit used to clamp eigenvalues to a positive
    # floor, and could not explain the pair even searched around the truth (RMS residual
    # 816 noise units there); the band statistics hold for either sign.
    assert simulate.weather_eigenvalues(5.6, 0.73, (128, 128)).min() < -0.03
    f = transform.resize(data.astronaut() / 255.0, (128, 128), anti_aliasing=True)
    truth = np.array([3.8, 0.82, 5.6, 0.73])
    rng = np.random.default_rng(2)
    g1 = simulate.weather(f, 3.8, 0.82, precision="double")
    g2 = simulate.weather(f, 5.6, 0.73, precision="double")
    g1 = np.clip(g1 + rng.normal(0, g1.std() / 100, g1.shape), 0, None)
    g2 = np.clip(g2 + rng.normal(0, g2.std() / 100, g2.shape), 0, None)
    est = estimate.from_pair(g1, g2, T_range=(3.0, 7.0), q_range=(0.65, 0.9))
    assert est.determined, est.reason
    assert est.residual < 2.0
    value = np.array([est.T1, est.q1, est.T2, est.q2])
    np.testing.assert_allclose(value[::2], truth[::2], rtol=0.05)
    np.testing.assert_allclose(value[1::2], truth[1::2], atol=0.02)


def test_identical_conditions_are_undetermined(scene):
    rng = np.random.default_rng(4)
    g = simulate.weather(scene, 2.0, 0.9, pixel_angle=PA)
    a = g + rng.normal(0, 0.002, g.shape)
    b = g + rng.normal(0, 0.002, g.shape)
    est = estimate.from_pair(a, b, pixel_angle=PA)
    assert not est.determined and "identical" in est.reason
    assert np.isnan(est.T1) and est.T1_se == np.inf


def test_frozen_and_as_dict(scene):
    g1 = simulate.convolve(scene, _toy(2.0, 0.8))
    g2 = simulate.convolve(scene, _toy(0.7, 0.6))
    est = estimate.from_pair(g1, g2, model=_toy)
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.T1 = 0.0
    d = est.as_dict()
    assert set(d) >= {"T1", "q1", "T2", "q2", "T1_se", "determined", "reason"}


def test_mellin_variant_runs_and_is_labelled(scene):
    g1 = simulate.weather(scene, 3.0, 0.85, pixel_angle=PA)
    g2 = simulate.weather(scene, 1.5, 0.9, pixel_angle=PA)
    est = estimate.from_pair(g1, g2, pixel_angle=PA, method="mellin")
    assert est.method == "mellin" and est.n_bands == len(estimate.MELLIN_PAIR_ORDERS)
    assert np.isfinite(est.T1)


def test_bad_pairs(scene):
    g = simulate.convolve(scene, _toy(1.0, 0.7))
    with pytest.raises(VeilError, match="same shape"):
        estimate.from_pair(g, g[:-1], model=_toy)
    with pytest.raises(VeilError, match="registered"):
        estimate.from_pair(g, np.roll(g, (5, 3), axis=(0, 1)), model=_toy)
    with pytest.raises(VeilError, match="registered"):
        estimate.from_pair(g, np.random.default_rng(0).random(g.shape), model=_toy)
    bad = g.copy()
    bad[3, 3] = np.nan
    with pytest.raises(VeilError, match="non-finite"):
        estimate.from_pair(g, bad, model=_toy)
    with pytest.raises(VeilError, match="constant"):
        estimate.from_pair(g, np.ones_like(g), model=_toy)
    with pytest.raises(VeilError, match="method"):
        estimate.from_pair(g, g, model=_toy, method="cepstrum")
    with pytest.raises(VeilError, match="16x16"):
        estimate.from_pair(g[:8, :8], g[:8, :8], model=_toy)
