"""Tests of veil.apsf (SPEC §4): phase function, series, GGD, kernels, Monte Carlo oracle."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from veil import VeilError, apsf

DATA = Path(__file__).with_name("data")


# ------------------------------------------------------------------ HG phase

@pytest.mark.parametrize("q", [0.05, 0.5, 0.8, 0.95])
def test_hg_integrates_to_one(q):
    val, _ = integrate.quad(lambda t: 2 * np.pi * np.sin(t) * apsf.hg_phase(t, q), 0, np.pi,
                            points=[1e-3, 1e-2, 0.1], limit=200)
    assert val == pytest.approx(1.0, rel=1e-8)


def test_hg_mean_cosine_is_q():
    q = 0.7
    g, _ = integrate.quad(lambda t: 2 * np.pi * np.sin(t) * np.cos(t) * apsf.hg_phase(t, q),
                          0, np.pi, points=[0.05, 0.3], limit=200)
    assert g == pytest.approx(q, rel=1e-7)


# ------------------------------------------------------------------ Narasimhan–Nayar

def _nn_direct(theta, T, q, M):
    """Direct high-term sum with the SPEC formula, term by term (no shared code)."""
    from scipy.special import eval_legendre
    mu = np.cos(theta)

    def g(m):
        if m == 0:
            return 0.0
        beta = (2 * m + 1) / m * (1 - q ** (m - 1))
        return math.exp(-beta * T - (m + 1) * math.log(T))

    return sum((g(m) + g(m + 1)) * eval_legendre(m, mu) for m in range(M))


@pytest.mark.parametrize("T,q", [(1.2, 0.9), (2.0, 0.8), (4.0, 0.95), (6.0, 0.7)])
def test_nn_series_matches_direct_high_term_sum(T, q):
    th = np.linspace(0, np.pi, 7)
    ref = np.array([_nn_direct(t, T, q, 600) for t in th])
    got = apsf.nn_apsf(th, T, q, tol=1e-13)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * abs(ref).max())


def test_nn_adaptive_terms_reach_tolerance_and_grow_as_T_falls():
    counts = [apsf.nn_terms(T, 0.9, tol=1e-14) for T in (1.2, 2.0, 4.0)]
    assert counts[0] > counts[1] > counts[2]
    # SPEC: about 160, 40 and 20 terms
    assert 100 < counts[0] < 250 and 25 < counts[1] < 60 and 12 < counts[2] < 35
    for T in (1.2, 2.0, 4.0):
        n = apsf.nn_terms(T, 0.9, tol=1e-14)
        a = apsf.nn_apsf([0.0, 0.7], T, 0.9, terms=n)
        b = apsf.nn_apsf([0.0, 0.7], T, 0.9, terms=4 * n)
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-14 * abs(b).max())


def test_nn_q_to_one_closed_form():
    # q → 1: β_m → 0, the series becomes a Legendre generating function:
    # I = (1 + 1/T) / sqrt(T² − 2μT + 1) − 1/T.
    T = 2.5
    th = np.linspace(0, np.pi, 9)
    mu = np.cos(th)
    closed = (1 + 1 / T) / np.sqrt(T * T - 2 * mu * T + 1) - 1 / T
    got = apsf.nn_apsf(th, T, 1 - 1e-10)
    np.testing.assert_allclose(got, closed, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("T", [1.0, 0.5, -1.0])
def test_nn_refuses_T_le_1(T):
    with pytest.raises(VeilError, match="T"):
        apsf.nn_apsf(0.1, T, 0.9)


# ------------------------------------------------------------------ GGD

@given(p=st.floats(0.3, 4.0), sigma=st.floats(0.05, 3.0))
@settings(max_examples=15, deadline=None)
def test_ggd_1d_variance_is_sigma2(p, sigma):
    A = apsf.GGDParams(p, sigma).A
    f = lambda x: apsf.ggd(x, p, sigma, y=0.0, form="separable")  # noqa: E731
    # marginal of the separable form: divide by the y-factor at 0
    fy0 = 1.0 / (2 * math.gamma(1 + 1 / p) * A)
    pts = [0.0, A, 10 * A]
    m0 = 2 * integrate.quad(lambda x: f(x) / fy0, 0, np.inf, points=None, limit=200)[0]
    m2 = 2 * integrate.quad(lambda x: x * x * f(x) / fy0, 0, np.inf, limit=200)[0]
    del pts
    assert m0 == pytest.approx(1.0, rel=1e-6)
    assert m2 == pytest.approx(sigma ** 2, rel=1e-5)


@pytest.mark.parametrize("s,p,sigma", [(1.0, 0.5, 0.3), (2.5, 1.0, 1.0), (0.7, 2.0, 0.1),
                                       (3.0, 0.3, 0.05)])
def test_ggd_mellin_closed_form(s, p, sigma):
    A = apsf.GGDParams(p, sigma).A
    num, _ = integrate.quad(lambda x: x ** (s - 1) * math.exp(-((x / A) ** p)), 0, np.inf,
                            limit=400, points=None)
    assert apsf.ggd_mellin(s, p, sigma) == pytest.approx(num, rel=1e-6)
    assert apsf.ggd_mellin(s, p, sigma) == pytest.approx(A ** s * math.gamma(s / p) / p,
                                                         rel=1e-12)


def test_ggd_radial_normalized():
    p, sigma = 0.6, 0.2
    val, _ = integrate.quad(lambda r: 2 * np.pi * r * apsf.ggd(r, p, sigma), 0, np.inf,
                            limit=400)
    assert val == pytest.approx(1.0, rel=1e-6)


def test_thesis_rule():
    g = apsf.thesis_params(3.0, 0.8, k=0.5)
    assert g.p == pytest.approx(1.5) and g.sigma == pytest.approx(0.25)


# ------------------------------------------------------------------ kernels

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
    (dict(form="square"), "form"), (dict(T=20.0), "calibrated range"),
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
    lambda: apsf.calibrated_apsf(np.nan, 2.0, 0.9), lambda: apsf.scattered_fraction(2.0, 0.2),
    lambda: apsf.monte_carlo(0.0, 0.9), lambda: apsf.monte_carlo(2.0, 1.0),
    lambda: apsf.ggd_mellin(0.0, 1.0, 1.0), lambda: apsf.monte_carlo(2.0, 0.9, bins=[0.1, 0.2]),
])
def test_bad_parameters_raise(fn):
    with pytest.raises(VeilError):
        fn()


def test_weather_table():
    assert set(apsf.WEATHER) == {"air", "aerosol", "haze", "mist", "fog", "rain"}
    for w in apsf.WEATHER.values():
        lo, hi = w.q_range
        assert lo <= w.q <= hi and w.visibility_range_m[0] < w.visibility_range_m[1]
    assert apsf.WEATHER["fog"].q_range == (0.85, 0.9)
    with pytest.raises(TypeError):
        apsf.WEATHER["fog"] = None  # type: ignore[index]


# ------------------------------------------------------------------ calibration

def test_calibration_table_and_interpolation_at_nodes():
    tab = apsf.calibration_table()
    for key in ("T", "q", "p", "sigma", "photons", "seed", "veil_version", "date"):
        assert key in tab
    i, j = 1, 1
    g = apsf.calibrated_params(tab["T"][i], tab["q"][j])
    assert g.p == pytest.approx(tab["p"][i][j], rel=1e-9)
    assert g.sigma == pytest.approx(tab["sigma"][i][j], rel=1e-9)


def test_calibrated_apsf_integrates_to_scattered_fraction():
    T, q = 2.0, 0.85
    val, _ = integrate.quad(lambda t: 2 * np.pi * np.sin(t) * apsf.calibrated_apsf(t, T, q),
                            0, apsf.GLOW_CONE, points=[1e-4, 1e-3, 1e-2, 0.1], limit=400)
    assert val == pytest.approx(apsf.scattered_fraction(T, q), rel=1e-4)
    assert apsf.scattered_fraction(T, q, within=math.pi) > apsf.scattered_fraction(T, q)



def test_bin_average_accurate_at_the_cusp():
    # The worst calibrated shape (T = 1, q = 0.95: p ≈ 0.28, A ≈ 7e-5 rad, far inside the first
    # 0.25° bin): the 8-node bin averages the fits use match adaptive quadrature.
    p, A = 0.28, 7e-5
    f = lambda t: np.exp(-((t / A) ** p))  # noqa: E731
    e = np.radians([0, 0.25, 0.5, 1, 2, 5, 10, 20, 40])
    got = apsf.bin_average(f, e)
    ref = [integrate.quad(lambda t: f(t) * np.sin(t), a, b, limit=400, epsabs=0,
                          epsrel=1e-11)[0] / (np.cos(a) - np.cos(b))
           for a, b in itertools.pairwise(e)]
    np.testing.assert_allclose(got, ref, rtol=1e-3)


@given(st.lists(st.tuples(st.floats(1e-3, 1e3), st.floats(1e-3, 1e3), st.floats(1e-3, 10.0)),
                min_size=2, max_size=12),
       st.floats(1e-3, 1e3))
@settings(max_examples=40, deadline=None)
def test_profile_l1_is_a_distance_between_energy_shares(rows, scale):
    m, r, w = (np.array(c) for c in zip(*rows))
    d = apsf.profile_l1(m, r, w)
    # the L1 between the normalized bin energies m·ΔΩ and r·ΔΩ: scale-free, symmetric, in [0, 2]
    assert 0.0 <= d <= 2.0 + 1e-12
    assert d == pytest.approx(apsf.profile_l1(scale * m, r, w), abs=1e-12)
    assert d == pytest.approx(apsf.profile_l1(r, m, w), abs=1e-12)
    assert apsf.profile_l1(m, scale * m, w) == pytest.approx(0.0, abs=1e-12)
    em, er = m * w / np.sum(m * w), r * w / np.sum(r * w)
    assert d == pytest.approx(float(np.abs(em - er).sum()), abs=1e-12)


# ------------------------------------------------------------------ Monte Carlo oracle

@pytest.mark.parametrize("T,q", [(0.5, 0.8), (2.0, 0.9), (4.0, 0.7)])
def test_oracle_unscattered_fraction(T, q):
    r = apsf.monte_carlo(T, q, photons=6000, seed=7)
    assert abs(r.unscattered_fraction - math.exp(-T)) < 4 * r.unscattered_error
    assert np.all(r.radiance > 0) and np.all(np.isfinite(r.radiance_error))


def test_oracle_reproducible_by_seed():
    a = apsf.monte_carlo(2.0, 0.85, photons=3000, seed=11)
    b = apsf.monte_carlo(2.0, 0.85, photons=3000, seed=11)
    c = apsf.monte_carlo(2.0, 0.85, photons=3000, seed=12)
    np.testing.assert_array_equal(a.radiance, b.radiance)
    assert not np.array_equal(a.radiance, c.radiance)


def test_oracle_single_scattering_limit():
    # Thin, nearly isotropic medium: the once-scattered fluence at distance T is
    # ∫ dV / (16π² r_s² r_o²) = π/(16 T) (∫ d³x / (|x|²|x − a|²) = π³/|a|), i.e. a scattered
    # fraction 4πT² · π/(16T) = π² T / 4; multiple scattering adds O(T²).
    T = 0.05
    r = apsf.monte_carlo(T, 0.02, photons=8000, seed=3,
                         bins=np.radians([0, 5, 20, 60, 120, 180]))
    assert r.scattered_fraction == pytest.approx(math.pi ** 2 * T / 4, rel=0.1)


def test_oracle_agrees_with_stored_reference():
    ref = json.loads((DATA / "mc_reference.json").read_text())
    r = apsf.monte_carlo(ref["T"], ref["q"], photons=20_000, seed=5, bins=ref["edges"])
    sig = np.hypot(r.radiance_error, np.asarray(ref["radiance_error"]))
    z = (r.radiance - np.asarray(ref["radiance"])) / sig
    assert np.mean(np.abs(z) < 3) >= 0.85
    assert np.mean(z ** 2) < 3.0
    sf_sig = math.hypot(r.scattered_fraction_error, ref["scattered_fraction_error"])
    assert abs(r.scattered_fraction - ref["scattered_fraction"]) < 4 * sf_sig


def test_forward_estimator_agrees_with_backward_reference_within_40_degrees():
    # Reciprocity: photons from the source tallied in a shell (method="forward") against the
    # stored backward (observer-side) run, bin by bin within the 40° cone the kernels use.
    ref = json.loads((DATA / "mc_reference.json").read_text())
    r = apsf.monte_carlo(ref["T"], ref["q"], photons=20_000, seed=9, bins=ref["edges"],
                         method="forward")
    m = r.within()
    sig = np.hypot(r.radiance_error, np.asarray(ref["radiance_error"]))[m]
    z = (r.radiance[m] - np.asarray(ref["radiance"])[m]) / sig
    assert np.all(np.abs(z) < 4)
    assert abs(r.unscattered_fraction - math.exp(-ref["T"])) < 4 * r.unscattered_error
