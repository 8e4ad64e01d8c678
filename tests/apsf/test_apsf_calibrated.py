"""Tests of veil.apsf.calibrated (SPEC §4): the calibration table, the model and the energy rules.

No calibration runs here: the table and the hold-out profiles were written by
``benchmarks/calibrate_apsf.py``; these tests check their properties and the model built on them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from veil import VeilError, apsf

DATA = Path(__file__).resolve().parents[1] / "data"
TAB = apsf.calibration_table()
(T_LO, T_HI), (Q_LO, Q_HI) = apsf.calibrated_range()


def far_out(T: float, q: float) -> bool:
    return T >= 10 or q <= 0.4


# ------------------------------------------------------------------ the stored table

def test_table_covers_the_physical_box_and_records_its_provenance():
    assert T_LO <= 0.05 and T_HI >= 20.0 and Q_LO <= 0.05 and Q_HI >= 0.98
    for key in ("T", "q", "f", "w", "p", "sigma", "sigma_wide", "cone_deg", "fraction", "l1",
                "noise_floor", "photons", "seeds", "method", "veil_version", "date", "fit",
                "oracle"):
        assert key in TAB, key
    nT, nq = len(TAB["T"]), len(TAB["q"])
    assert np.all(np.diff(TAB["T"]) > 0) and np.all(np.diff(TAB["q"]) > 0)
    for key in ("f", "w", "p", "sigma", "sigma_wide", "l1", "noise_floor", "photons", "seeds",
                "method"):
        assert len(TAB[key]) == nT and all(len(row) == nq for row in TAB[key]), key
    assert np.asarray(TAB["fraction"]).shape == (nT, nq, len(TAB["cone_deg"]))
    assert np.all(np.asarray(TAB["photons"]) >= 4000)
    f = np.asarray(TAB["f"])
    assert np.all((f >= 0) & (f <= 1)) and np.all((np.asarray(TAB["w"]) >= 0)
                                                  & (np.asarray(TAB["w"]) <= 1))
    assert np.all(np.asarray(TAB["sigma"]) <= np.asarray(TAB["sigma_wide"]) * (1 + 1e-12))
    # multiple scattering: a few per cent of the glow at the thinnest node, nearly all at T=20
    assert f[0].max() < 0.1 and f[-1].min() > 0.95


def test_table_fit_quality_at_every_node():
    l1 = np.asarray(TAB["l1"])
    T, q = np.meshgrid(TAB["T"], TAB["q"], indexing="ij")
    limit = np.where((T >= 10) | (q <= 0.4), 0.05, 0.04)
    assert np.all(l1 <= limit), np.argwhere(l1 > limit)
    assert np.all(np.asarray(TAB["noise_floor"]) < 0.04)   # below the target it checks


def test_fractions_grow_with_the_cone():
    frac = np.asarray(TAB["fraction"])
    assert np.all(frac > 0)
    assert np.all(np.diff(frac, axis=-1) >= -1e-9)


def test_interpolation_reproduces_the_nodes():
    for i, j in ((1, 1), (5, 4), (len(TAB["T"]) - 1, len(TAB["q"]) - 1)):
        T, q = TAB["T"][i], TAB["q"][j]
        g = apsf.calibrated_shape(T, q)
        assert g.p == pytest.approx(TAB["p"][i][j], rel=1e-9)
        assert g.sigma == pytest.approx(TAB["sigma"][i][j], rel=1e-9)
        assert g.sigma_wide == pytest.approx(TAB["sigma_wide"][i][j], rel=1e-9)
        assert apsf.calibrated_params(T, q) == g.narrow
        for key in ("f", "w"):
            v = TAB[key][i][j]
            if 1e-5 < v < 1 - 1e-5:
                assert getattr(g, key) == pytest.approx(v, rel=1e-7)
        k = TAB["cone_deg"].index(40)
        assert apsf.scattered_fraction(T, q) == pytest.approx(TAB["fraction"][i][j][k],
                                                              rel=1e-9)


# ------------------------------------------------------------------ the model

def test_calibrated_apsf_integrates_to_scattered_fraction():
    for T, q in ((2.0, 0.85), (0.1, 0.95), (15.0, 0.3)):
        val, _ = integrate.quad(
            lambda t, T=T, q=q: 2 * np.pi * np.sin(t) * apsf.calibrated_apsf(t, T, q),
            0, apsf.GLOW_CONE, points=[1e-5, 1e-4, 1e-3, 1e-2, 0.1], limit=500)
        assert val == pytest.approx(apsf.scattered_fraction(T, q), rel=2e-3)
    assert apsf.scattered_fraction(2.0, 0.85, within=math.pi) > apsf.scattered_fraction(2.0, 0.85)


def test_thin_limit_is_single_scattering():
    # As T → 0 the glow is the exact once-scattered light, shape and energy.
    T, q = 1e-3, 0.9
    cum = integrate.quad(lambda t: 2 * np.pi * np.sin(t) * apsf.single_scattering(t, T, q),
                         0, apsf.GLOW_CONE, points=[1e-4, 1e-3, 1e-2, 0.1], limit=500)[0]
    assert apsf.scattered_fraction(T, q) == pytest.approx(cum, rel=0.05)
    th = np.radians([0.1, 1.0, 5.0, 20.0])
    ratio = apsf.calibrated_apsf(th, T, q) / apsf.single_scattering(th, T, q)
    np.testing.assert_allclose(ratio / ratio.mean(), 1.0, atol=0.1)


@pytest.mark.parametrize("name", ["holdout"])
def test_held_out_monte_carlo_profiles(name):
    ref = json.loads((DATA / f"apsf_{name}.json").read_text())
    assert len(ref["points"]) >= 8
    for pt in ref["points"]:
        T, q = pt["T"], pt["q"]
        edges = np.radians(pt["edges_deg"])
        omega = 2 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        model = apsf.bin_average(lambda t, T=T, q=q: apsf.calibrated_apsf(t, T, q), edges)
        l1 = apsf.profile_l1(model, pt["radiance"], omega)
        assert l1 <= (0.05 if far_out(T, q) else 0.04), (T, q, l1)
        assert l1 == pytest.approx(pt["l1_calibrated"], abs=2e-3)
        # the energy within 40° agrees with the run's within its error and 3 %
        S = apsf.scattered_fraction(T, q)
        assert abs(S - pt["fraction_40"]) <= 4 * pt["fraction_40_error"] + 0.03 * S, (T, q)


def _shape_and_energy(T: float, q: float) -> np.ndarray:
    half = apsf.half_energy_angle(lambda th: apsf.calibrated_apsf(th, T, q))
    g = apsf.calibrated_shape(T, q)
    return np.array([math.log(apsf.scattered_fraction(T, q)), g.f, g.w, math.log(half)])


def _no_jump(fun, x: float, scale: float) -> None:
    """No step at x: the change over ±1e-4·scale is what the slope over ±1e-2·scale predicts."""
    near = fun(x + 1e-4 * scale) - fun(x - 1e-4 * scale)
    wide = fun(x + 1e-2 * scale) - fun(x - 1e-2 * scale)
    assert np.all(np.abs(near) <= 0.05 * np.abs(wide) + 1e-7), (x, near, wide)


@pytest.mark.parametrize("q", [0.3, 0.93])
def test_smooth_in_T_across_cells(q):
    # Energy, multiply scattered share and width of the glow are continuous with a continuous
    # slope at every interior node in T (a cell boundary of the bicubic spline).
    for T in TAB["T"][1 + (q > 0.5):-1:2]:      # half the interior nodes each, all in total
        _no_jump(lambda t: _shape_and_energy(math.exp(t), q), math.log(T), 1.0)


@pytest.mark.parametrize("T", [0.09, 3.3])
def test_smooth_in_q_across_cells(T):
    for q in TAB["q"][1 + (T > 1):-1:2]:
        _no_jump(lambda x: _shape_and_energy(T, x), q, 0.5)


def test_kernel_energy_continuous_across_a_node():
    # Kernels just below and above a grid node differ by as little as the inputs do.
    i = 6
    Tn = TAB["T"][i]
    a = apsf.kernel(Tn * (1 - 1e-6), 0.9, pixel_angle=0.02, include_direct=True)
    b = apsf.kernel(Tn * (1 + 1e-6), 0.9, pixel_angle=0.02, include_direct=True)
    assert a.shape == b.shape
    assert np.abs(a - b).max() < 1e-4 * a.max()


# ------------------------------------------------------------------ the box and beyond

BOX = [(t, q) for t in (1e-4, 0.02, 0.5, 3.0, 20.0, 25.0, 200.0)
       for q in (1e-3, 0.02, 0.45, 0.9, 0.98, 0.995)]


@pytest.mark.parametrize("T,q", BOX)
def test_default_model_never_raises_inside_the_physical_range(T, q):
    h = apsf.kernel(T, q, pixel_angle=0.03, include_direct=True)
    assert h.sum() == pytest.approx(1.0, abs=1e-12) and np.all(h >= 0)
    d, s = apsf.energy_weights(T, q)
    assert d == pytest.approx(math.exp(-T)) and s > 0
    assert apsf.glow_weights(T, q) == (d, s)
    assert np.all(np.isfinite(apsf.calibrated_apsf([0.0, 0.01, 0.5], T, q)))


@pytest.mark.parametrize("T,q", [(0.0, 0.5), (-1.0, 0.5), (1.0, 0.0), (1.0, 1.0), (1.0, -0.1),
                                 (1.0, 1.5), (float("nan"), 0.5), (1.0, float("nan"))])
def test_veil_error_only_outside_T_positive_q_in_0_1(T, q):
    for fn in (apsf.kernel, apsf.energy_weights, apsf.calibrated_params, apsf.calibrated_shape,
               apsf.scattered_fraction):
        with pytest.raises(VeilError):
            fn(T, q)


def test_beyond_the_grid_shape_is_clamped_and_energy_follows_the_rule():
    assert apsf.glow_shape_point(60.0, 0.999) == (T_HI, Q_HI)
    assert apsf.calibrated_shape(60.0, 0.999) == apsf.calibrated_shape(T_HI, Q_HI)
    s_hi = apsf.scattered_fraction(T_HI, 0.5)
    s_in = apsf.scattered_fraction(0.8 * T_HI, 0.5)
    slope = min(0.0, math.log(s_hi / s_in) / (0.2 * T_HI))
    assert apsf.scattered_fraction(30.0, 0.5) == pytest.approx(s_hi * math.exp(slope * 10.0))
    lo = apsf.scattered_fraction(T_LO, 0.5)
    assert apsf.scattered_fraction(T_LO / 10, 0.5) == pytest.approx(
        lo * -math.expm1(-T_LO / 10) / -math.expm1(-T_LO))


def test_T_to_zero_gives_the_identity_kernel():
    for T in (1e-3, 1e-6, 1e-9):
        h = apsf.kernel(T, 0.9, pixel_angle=0.02, include_direct=True)
        c = h.shape[0] // 2
        assert h[c, c] >= 1.0 - 10 * T
    assert apsf.glow_weights(0.0, 0.9) == (1.0, 0.0)


def test_energy_bookkeeping():
    # The kernel sums to 1: the direct share w = e^{-T}/(e^{-T} + S) at the centre, the rest
    # spread as the glow; thin media keep almost everything direct.
    for T, q in ((0.05, 0.9), (2.0, 0.9), (12.0, 0.5)):
        d, s = apsf.energy_weights(T, q)
        w = d / (d + s)
        glow = apsf.kernel(T, q, pixel_angle=0.02)
        full = apsf.kernel(T, q, pixel_angle=0.02, include_direct=True)
        c = full.shape[0] // 2
        assert full.sum() == pytest.approx(1.0, abs=1e-12)
        assert full[c, c] == pytest.approx(w + (1 - w) * glow[c, c], rel=1e-9)
    # thin media: scattered light is the single-scattering value, far below the direct light
    d, s = apsf.energy_weights(0.02, 0.5)
    assert d + s < 1.0 and s < 0.05
