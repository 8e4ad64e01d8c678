"""The fast Fourier model of from_pair: eigenvalues from the radial profile (Hankel
transform) against the rendered kernels' exact DCT eigenvalues."""

from __future__ import annotations

import numpy as np
import pytest

from veil import estimate, simulate
from veil.estimate import _transfer
from veil.estimate._fourier import _eigenvalues, frequency_cells


@pytest.mark.parametrize("pixel_angle", [0.004, 0.0025])
def test_radial_transfer_matches_rendered_kernels(pixel_angle):
    shape = (128, 160)
    cells = frequency_cells(shape)
    tr = _transfer.RadialTransfer(cells.nu, pixel_angle, harmonics=(cells.cos4, cells.cos8),
                                  lattice=(cells.labels, shape))
    for T, q in [(0.05, 0.6), (0.4, 0.95), (1.3, 0.72), (3.0, 0.85), (6.5, 0.94),
                 (15.0, 0.4)]:
        exact = _eigenvalues(simulate.weather_kernel(T, q, pixel_angle=pixel_angle), shape)
        err = tr(T, q)[cells.labels] - exact.ravel()
        # Thin media and narrow glows (q = 0.95) included: the renderer's pixel averages
        # near the cusp are modelled exactly; the rest is the continuous transform.
        assert np.abs(err).max() < 2e-3, (T, q)
        assert np.sqrt(np.mean(err**2)) < 3e-4, (T, q)
        low = cells.nu[cells.labels] < 0.02  # where the pair's information is
        assert np.sqrt(np.mean(err[low] ** 2)) < 1.5 * tr.accuracy, (T, q)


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


def test_bessel_recurrence_matches_scipy():
    from scipy import special

    x = np.linspace(0.0, 60.0, 20001)
    j4, j8 = _transfer._bessel_4_8(x)
    assert np.abs(j4 - special.jv(4, x)).max() < 1e-13
    assert np.abs(j8 - special.jv(8, x)).max() < 1e-13


def test_many_equals_one_at_a_time():
    # Batches (the start grid, the finite differences) give every kernel as alone: the
    # float32 products row by row, only the float64 ones may round differently.
    shape = (64, 80)
    cells = frequency_cells(shape)
    tr = _transfer.RadialTransfer(cells.nu, 0.004, harmonics=(cells.cos4, cells.cos8),
                                  lattice=(cells.labels, shape))
    points = [(0.3, 0.9), (2.0, 0.8), (2.0002, 0.8), (2.0, 0.8001), (12.0, 0.5)]
    batch = tr.many(points)
    alone = np.array([tr(T, q) for T, q in points])
    np.testing.assert_allclose(batch, alone, rtol=0, atol=1e-15)
    kept = tr.memoized(points[::-1])
    np.testing.assert_allclose(kept, alone[::-1], rtol=0, atol=1e-6)
