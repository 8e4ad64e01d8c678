"""Tests of veil.apsf.kernels (SPEC §4): kernels on the pixel grid."""

from __future__ import annotations

import numpy as np
import pytest

from veil import VeilError, apsf

KERNEL_CASES = [
    dict(model="calibrated", pixel_angle=0.01),
    dict(model="calibrated", pixel_angle=0.01, form="separable"),
    dict(model="ggd", pixel_angle=0.005),
    dict(model="ggd", pixel_angle=0.005, form="separable"),
    dict(model="thesis"),
    dict(model="thesis", pixel_scale=30.0, form="separable"),
    dict(model="nn", pixel_angle=0.01),
    dict(model="calibrated", pixel_angle=0.01, include_direct=True),
]


@pytest.mark.parametrize("kw", KERNEL_CASES)
def test_kernel_properties(kw):
    h = apsf.kernel(2.8, 0.85, **kw)
    assert h.dtype == np.float64 and h.ndim == 2 and h.shape[0] == h.shape[1]
    assert h.shape[0] % 2 == 1
    assert h.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(h >= 0)
    assert np.array_equal(h, h.T)                       # main diagonal
    assert np.array_equal(h, h[::-1, ::-1].T)           # anti-diagonal
    assert np.array_equal(h, h[::-1, ::-1])             # centro-symmetric
    c = h.shape[0] // 2
    assert h[c, c] == h.max()


def test_kernel_energy_truncation_separable_exact():
    # separable GGD: the kept square holds at least `energy` of the full (uncut) mass and one
    # pixel less would not.
    from scipy import special
    T, q, scale = 4.0, 0.8, 40.0
    g = apsf.thesis_params(T, q)
    A_px = g.A * scale

    def sq(R):
        return special.gammainc(1 / g.p, ((R + 0.5) / A_px) ** g.p) ** 2

    for energy in (0.9, 0.99, 0.995):
        h = apsf.kernel(T, q, model="thesis", pixel_scale=scale, form="separable",
                        energy=energy)
        R = h.shape[0] // 2

        assert sq(R) >= energy - 1e-12
        assert R == 0 or sq(R - 1) < energy


def test_kernel_energy_truncation_radial():
    from scipy import special
    T, q, scale = 4.0, 0.8, 40.0
    g = apsf.thesis_params(T, q)
    h = apsf.kernel(T, q, model="thesis", pixel_scale=scale, energy=0.99)
    R = h.shape[0] // 2
    disc = lambda r: special.gammainc(2 / g.p, (r / (g.A * scale)) ** g.p)  # noqa: E731
    assert disc(R + 0.5) >= 0.99 - 1e-9
    assert disc(R - 0.5) < 0.99


def test_kernel_pixel_area_integration_matches_fine_sampling():
    # The rendered radial kernel equals a brute-force 40×40-supersampled rendering.
    T, q, scale = 3.0, 0.85, 6.0
    h = apsf.kernel(T, q, model="thesis", pixel_scale=scale, energy=0.999)
    R = h.shape[0] // 2
    g = apsf.thesis_params(T, q)
    n = 40
    sub = (np.arange(n) + 0.5) / n - 0.5
    ax = np.arange(-R, R + 1)
    xs = (ax[:, None] + sub[None, :]).ravel() / scale
    vals = apsf.ggd(xs[None, :], g.p, g.sigma, y=xs[:, None]).reshape(2 * R + 1, n, 2 * R + 1, n)
    ref = vals.mean(axis=(1, 3))
    ref /= ref.sum()
    np.testing.assert_allclose(h, ref, rtol=0.02, atol=1e-3 * ref.max())


def test_kernel_include_direct_weight():
    T, q = 2.0, 0.9
    glow = apsf.kernel(T, q, pixel_angle=0.01)
    full = apsf.kernel(T, q, pixel_angle=0.01, include_direct=True)
    d, s = apsf.energy_weights(T, q)
    w = d / (d + s)
    c = glow.shape[0] // 2
    assert full[c, c] == pytest.approx(w + (1 - w) * glow[c, c], rel=1e-12)
    assert full[0, c] == pytest.approx((1 - w) * glow[0, c], rel=1e-12)


def test_kernel_cache_returns_independent_copies():
    a = apsf.kernel(2.0, 0.9, pixel_angle=0.02)
    a[0, 0] = 123.0
    b = apsf.kernel(2.0, 0.9, pixel_angle=0.02)
    assert b[0, 0] != 123.0


def test_kernel_too_large_raises():
    with pytest.raises(VeilError, match="max_size"):
        apsf.kernel(2.0, 0.9, pixel_angle=1e-3, max_size=101)


@pytest.mark.parametrize("kw,match", [
    (dict(q=1.0), "q"), (dict(q=0.0), "q"), (dict(q=-0.2), "q"), (dict(T=0.0), "T"),
    (dict(T=-1.0), "T"), (dict(T=float("nan")), "T"), (dict(model="foo"), "model"),
    (dict(energy=1.5), "energy"), (dict(pixel_angle=0.0), "pixel_angle"),
    (dict(form="square"), "form"),
    (dict(model="nn", T=0.8), "T"),
])
def test_kernel_bad_parameters(kw, match):
    args = dict(T=2.0, q=0.9)
    args.update(kw)
    T, q = args.pop("T"), args.pop("q")
    with pytest.raises(VeilError, match=match):
        apsf.kernel(T, q, **args)


@pytest.mark.parametrize("fn", [
    lambda: apsf.hg_phase(np.nan, 0.5), lambda: apsf.hg_phase(0.1, 1.2),
    lambda: apsf.nn_apsf([0.1, np.inf], 2.0, 0.9), lambda: apsf.ggd_apsf(0.1, -1.0, 0.9),
    lambda: apsf.calibrated_apsf(np.nan, 2.0, 0.9), lambda: apsf.scattered_fraction(0.0, 0.2),
    lambda: apsf.monte_carlo(0.0, 0.9), lambda: apsf.monte_carlo(2.0, 1.0),
    lambda: apsf.ggd_mellin(0.0, 1.0, 1.0), lambda: apsf.monte_carlo(2.0, 0.9, bins=[0.1, 0.2]),
])
def test_bad_parameters_raise(fn):
    with pytest.raises(VeilError):
        fn()
