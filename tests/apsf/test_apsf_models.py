"""Tests of veil.apsf.models (SPEC §4): phase function, Narasimhan–Nayar series, GGD."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from veil import VeilError, apsf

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


def test_weather_table():
    assert set(apsf.WEATHER) == {"air", "aerosol", "haze", "mist", "fog", "rain"}
    for w in apsf.WEATHER.values():
        lo, hi = w.q_range
        assert lo <= w.q <= hi and w.visibility_range_m[0] < w.visibility_range_m[1]
    assert apsf.WEATHER["fog"].q_range == (0.85, 0.9)
    with pytest.raises(TypeError):
        apsf.WEATHER["fog"] = None  # type: ignore[index]


# ------------------------------------------------------------------ single scattering

@pytest.mark.parametrize("T,q", [(0.05, 0.5), (1.0, 0.9), (3.0, 0.98)])
def test_single_scattering_matches_the_integral_along_the_ray(T, q):
    # T² ∫ e^{-s-r} P(γ) / r² ds along the view ray (source at distance T on the axis)
    for th in (1e-3, 0.05, 0.4, 2.0):
        def f(s, th=th):
            r2 = T * T + s * s - 2 * T * s * math.cos(th)
            r = math.sqrt(r2)
            mu = -(s - T * math.cos(th)) / r
            return math.exp(-s - r) * float(apsf.hg_phase(math.acos(mu), q)) / r2
        ref = T * T * integrate.quad(f, 0, 80, points=[T * math.cos(th)], limit=500,
                                     epsrel=1e-10)[0]
        assert apsf.single_scattering(th, T, q) == pytest.approx(ref, rel=1e-4)


def test_single_scattering_thin_isotropic_total():
    T = 1e-4
    tot = integrate.quad(lambda t: 2 * np.pi * np.sin(t) * apsf.single_scattering(t, T, 1e-4),
                         0, np.pi, points=[1e-3, 0.1], limit=200)[0]
    assert tot == pytest.approx(math.pi ** 2 * T / 4, rel=2e-3)


def test_single_scattering_cusp_and_errors():
    th = np.array([1e-5, 1e-4])
    v = apsf.single_scattering(th, 0.5, 0.9)
    assert v[0] / v[1] == pytest.approx(10.0, rel=0.01)        # ~1/θ at the centre
    with pytest.raises(VeilError):
        apsf.single_scattering(0.1, 0.0, 0.9)
    with pytest.raises(VeilError):
        apsf.single_scattering(np.nan, 1.0, 0.9)
