"""The fast Fourier model of from_pair: eigenvalues from the radial profile (Hankel
transform) against the rendered kernels' exact DCT eigenvalues."""

from __future__ import annotations

import numpy as np
import pytest

from veil import estimate, simulate
from veil.estimate import _transfer
from veil.estimate._bandmodel import frequency_cells
from veil.estimate._fourier import _eigenvalues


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


def _grid_surrogate(shape=(64, 80), pixel_angle=0.004):
    cells = frequency_cells(shape)
    tr = _transfer.RadialTransfer(cells.nu, pixel_angle, harmonics=(cells.cos4, cells.cos8),
                                  lattice=(cells.labels, shape))
    Ts = np.geomspace(0.02, 20.0, 16)
    qs = 1.0 - np.geomspace(0.98, 0.02, 14)
    return tr, cells, tr.surrogate(Ts, qs), Ts, qs


def test_grid_surrogate_interpolates_the_transfer():
    # Exact at the grid's nodes; between them within the spline's measured error
    # (docstring: ~1e-4 rms, ~3e-3 at most) where the pair's information is.
    tr, cells, sur, Ts, qs = _grid_surrogate()
    np.testing.assert_allclose(sur(Ts[5], qs[7]), tr(Ts[5], qs[7]), rtol=0, atol=1e-6)
    rng = np.random.default_rng(1)
    low = cells.nu < 0.02
    rms = []
    for _ in range(12):
        T, q = float(np.exp(rng.uniform(np.log(0.05), np.log(15.0)))), rng.uniform(0.3, 0.97)
        err = sur(T, q) - tr(T, q)
        assert np.abs(err).max() < 5e-3, (T, q)
        rms.append(np.sqrt(np.mean(err[low] ** 2)))
    assert np.median(rms) < 3e-4
    assert tr.surrogate(Ts, qs) is sur  # kept for the next pair of the size


def test_grid_surrogate_gradient_matches_finite_differences():
    _, _, sur, _, _ = _grid_surrogate()
    for T, q in [(0.05, 0.3), (2.0, 0.8), (15.0, 0.97)]:
        value, grad = sur.value_grad(T, q)
        np.testing.assert_allclose(value, sur(T, q), rtol=0, atol=1e-14)
        h = 1e-6
        d_t = (sur(T * (1 + h), q) - sur(T * (1 - h), q)) / (2 * T * h)
        d_q = (sur(T, q + h) - sur(T, q - h)) / (2 * h)
        assert np.abs(grad[0] - d_t).max() < 1e-6 * np.abs(d_t).max() + 1e-9
        assert np.abs(grad[1] - d_q).max() < 1e-6 * np.abs(d_q).max() + 1e-9


def test_cubic_basis_derivative_matches_scipy():
    from scipy.interpolate import make_interp_spline

    from veil.apsf._bspline import cubic_with_derivative

    x = np.linspace(0.0, 3.0, 9) ** 1.5
    spline = make_interp_spline(x, np.sin(x), k=3)
    knots = list(spline.t)
    for p in [0.0, 0.37, 1.9, 4.5, float(x[-1])]:
        i, values, derivs = cubic_with_derivative(knots, p)
        assert np.isclose(np.dot(values, spline.c[i:i + 4]), spline(p), atol=1e-13)
        assert np.isclose(np.dot(derivs, spline.c[i:i + 4]), spline.derivative()(p),
                          atol=1e-12)


@pytest.mark.parametrize("ratio", [False, True])
def test_band_model_jacobian_matches_finite_differences(ratio):
    from veil._convolution import dct_forward
    from veil.estimate._bandmodel import _BandModel

    shape = (64, 80)
    _, cells, sur, _, _ = _grid_surrogate(shape)
    rng = np.random.default_rng(2)
    a, b = rng.random(shape), rng.random(shape)
    g1 = dct_forward(a, -1).reshape(1, -1)
    g2 = dct_forward(b, -1).reshape(1, -1)
    bm = _BandModel(g1, g2, shape, 1e-12, None, cells, 2e-4)
    x = np.array([2.3, 0.81, 1.4, 0.9])
    (f1, d1), (f2, d2) = sur.value_grad(*x[:2]), sur.value_grad(*x[2:])
    w = bm.weights(bm.lam(f1), bm.lam(f2), np.array([1e-3, 1e-3]), (f1, f2), ratio=ratio)

    def fun(p):
        return bm.resid(None, None, w, (sur(*p[:2]), sur(*p[2:])), ratio=ratio)[0]

    jac = bm.resid_jacobian((f1, f2), (d1, d2), w, ratio=ratio)
    for k, h in enumerate((1e-6, 5e-8, 1e-6, 5e-8)):
        e = np.zeros(4)
        e[k] = h
        fd = (fun(x + e) - fun(x - e)) / (2 * h)
        assert np.abs(jac[:, k] - fd).max() < 1e-4 * np.abs(fd).max(), k


def test_band_statistics_stay_calibrated_where_eigenvalues_cross_zero():
    """At the truth, the fit's statistics are χ²-distributed (about 1 per statistic) even
    where a wide glow's eigenvalues cross zero; the plain ratio statistics are not there
    (their pole at λ = 0 made heavy-fog pairs end in wrong basins)."""
    from veil.estimate._bandmodel import _BandModel, coefficient_cells
    from veil.simulate import weather_eigenvalues

    shape = (128, 128)
    cells = coefficient_cells(shape)  # one cell per coefficient: the model is exact
    lam1 = np.asarray(weather_eigenvalues(5.6, 0.73, shape, precision="double")).ravel()
    lam2 = np.asarray(weather_eigenvalues(3.0, 0.85, shape, precision="double")).ravel()
    assert lam1.min() < -0.01  # the wide glow's transfer crosses zero
    rng = np.random.default_rng(5)
    ky, kx = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    scene = rng.normal(size=(3, lam1.size)) / (1.0 + np.hypot(ky, kx).ravel())
    v1, v2 = 1e-8, 4e-8
    g1 = lam1 * scene + rng.normal(0, np.sqrt(v1), scene.shape)
    g2 = lam2 * scene + rng.normal(0, np.sqrt(v2), scene.shape)
    bm = _BandModel(g1, g2, shape, 1e-14, None, cells)
    chi = {}
    for ratio in (False, True):
        v = np.array([v1, v2])
        for _ in range(2):
            w = bm.weights(bm.lam(lam1), bm.lam(lam2), v, (lam1, lam2), ratio=ratio)
            r, v = bm.resid(None, None, w, (lam1, lam2), ratio=ratio)
        chi[ratio] = float(np.mean(r ** 2))
    assert 0.5 < chi[False] < 1.6, chi
    assert chi[True] > 2.5 * chi[False], chi  # 3.7 against 0.99 (seed 5)
