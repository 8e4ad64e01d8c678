"""The calibrated glow's fast paths: SciPy's spline values to the last bit, the profile against
its defining formula, and batches (``glow_profiles``, ``shapes_at``) equal to points alone."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import special
from scipy.interpolate import NdBSpline, RectBivariateSpline, make_interp_spline

from veil import VeilError, apsf
from veil.apsf import _bspline, _single, calibrated

RNG = np.random.default_rng(11)
POINTS = [(float(T), float(q)) for T, q in zip(
    np.exp(RNG.uniform(math.log(0.01), math.log(40.0), 24)), RNG.uniform(0.01, 0.995, 24))]
THETA = np.concatenate([[0.0, 1e-9], np.geomspace(1e-8, 0.8, 400), RNG.uniform(0, 0.7, 50)])


def _clear() -> None:
    calibrated._TERMS.clear()
    calibrated._TABLE_VALUES.clear()
    calibrated._glow_profile.cache_clear()
    _single.shape_at.cache_clear()


def test_calibration_splines_are_scipys_to_the_last_bit() -> None:
    with open(apsf.CALIBRATION_FILE, encoding="utf-8") as fh:
        data = json.load(fh)
    log_t, qg = np.log(data["T"]), np.asarray(data["q"])
    fitted = RectBivariateSpline(log_t, qg, np.log(data["sigma"]), kx=3, ky=3, s=0)
    row = calibrated._SHAPE_SPLINES.index("log_sigma")
    spline = calibrated._table()["splines"]
    xs = np.concatenate([log_t, RNG.uniform(log_t[0] - 0.5, log_t[-1] + 0.5, 200)])
    ys = np.concatenate([qg[np.arange(xs.size) % qg.size][:log_t.size],
                         RNG.uniform(qg[0] - 0.1, qg[-1] + 0.1, 200)])
    ours = spline.many(xs.tolist(), ys.tolist())[:, row]
    theirs = [fitted(min(max(x, log_t[0]), log_t[-1]), min(max(y, qg[0]), qg[-1]))[0, 0]
              for x, y in zip(xs, ys)]
    assert np.array_equal(ours, theirs)


def test_single_scattering_spline_is_ndbsplines_to_the_last_bit() -> None:
    with np.load(_single.SINGLE_FILE) as data:
        log_t, log_c = data["log_T"], data["log_1mq"]
        values = data["log_shape"].astype(np.float64)
    first = make_interp_spline(log_t, values, k=3, axis=0)
    second = make_interp_spline(log_c, first.c, k=3, axis=1)
    reference = NdBSpline((first.t, second.t), np.moveaxis(second.c, 0, 1), 3)
    spline = _single._load(str(_single.SINGLE_FILE))[0]
    xs = RNG.uniform(log_t[0], log_t[-1], 50)
    ys = RNG.uniform(log_c[0], log_c[-1], 50)
    ours = spline.many(xs.tolist(), ys.tolist())
    assert np.array_equal(ours, reference(np.column_stack([xs, ys])))


def test_basis_sums_to_one_and_clamps() -> None:
    knots = (0.0, 0.0, 0.0, 0.0, 0.5, 1.5, 3.0, 3.0, 3.0, 3.0)
    for x in np.linspace(-1.0, 4.0, 101):
        first, values = _bspline.basis(knots, 3, float(x))
        assert 0 <= first <= len(knots) - 8
        assert math.isclose(sum(values), 1.0, rel_tol=1e-14)
    assert _bspline.basis(knots, 3, -1.0) == _bspline.basis(knots, 3, 0.0)
    assert _bspline.basis(knots, 3, 4.0) == _bspline.basis(knots, 3, 3.0)
    # other degrees take the general recurrence
    first, values = _bspline.basis((0.0, 0.0, 1.0, 2.0, 2.0), 1, 1.5)
    assert (first, values) == (1, [0.5, 0.5])


def _cone_integral(p: float, A: float, cone: float) -> float:
    k = np.arange(7)
    s = (2.0 * k + 2.0) / p
    log_terms = ((2.0 * k + 2.0) * math.log(A) + special.gammaln(s) - math.log(p)
                 - special.gammaln(2.0 * k + 2.0))
    terms = np.where(k % 2 == 0, 1.0, -1.0) * np.exp(log_terms) * special.gammainc(
        s, (cone / A) ** p)
    return float(2.0 * math.pi * terms.sum())


@pytest.mark.parametrize("T, q", [*POINTS[:6], (0.001, 0.5), (60.0, 0.999)])
def test_profile_is_its_formula(T: float, q: float) -> None:
    g, single = calibrated.glow_parts(T, q)
    A1, A2 = g.narrow.A, g.wide.A
    c1 = g.f * (1.0 - g.w) / _cone_integral(g.p, A1, apsf.GLOW_CONE)
    c2 = g.f * g.w / _cone_integral(g.p, A2, apsf.GLOW_CONE)
    th = np.abs(THETA)
    want = np.where(th <= apsf.GLOW_CONE, (1.0 - g.f) * single(th)
                    + c1 * np.exp(-((th / A1) ** g.p)) + c2 * np.exp(-((th / A2) ** g.p)), 0.0)
    # the same operations as the formula: the same bits
    assert np.array_equal(calibrated.glow_profile(T, q)(THETA), want)


@pytest.mark.parametrize("n", [1, 3, 4, 9, 24])
def test_batches_equal_points_alone(n: int) -> None:
    alone = []
    for T, q in POINTS[:n]:
        _clear()
        alone.append(calibrated.glow_profile(T, q)(THETA))
    _clear()
    Ts, qs = zip(*POINTS[:n])
    rows = calibrated.glow_profiles(Ts, qs, THETA)
    assert rows.shape == (n, THETA.size)
    assert np.array_equal(rows, np.array(alone))
    # cached terms give the same rows
    assert np.array_equal(calibrated.glow_profiles(Ts, qs, THETA), rows)
    assert np.array_equal(calibrated.glow_profiles(Ts, qs, THETA[::-1]), rows[:, ::-1])


def test_profile_keeps_the_angles_shape() -> None:
    prof = calibrated.glow_profile(2.0, 0.9)
    assert prof(0.01).shape == ()
    grid = THETA[:60].reshape(6, 10)
    assert np.array_equal(prof(grid), prof(grid.ravel()).reshape(6, 10))
    assert calibrated.glow_profiles([2.0], [0.9], grid).shape == (1, 6, 10)
    assert np.array_equal(prof(-grid), prof(grid))


def test_single_shapes_in_a_batch_equal_points_alone() -> None:
    points = [apsf.glow_shape_point(T, q) for T, q in POINTS[:8]]
    alone = []
    for p in points:
        _single.shape_at.cache_clear()
        alone.append(_single.shape_at(*p)[1])
    assert np.array_equal(_single.shapes_at(points), np.array(alone))
    log_theta, theta_l = _single.shape_at(*points[0])
    assert not log_theta.flags.writeable and not theta_l.flags.writeable


@pytest.mark.parametrize("T, q, theta, match", [
    ([1.0, 0.0], [0.9, 0.9], [0.1], "T=0"),
    ([1.0], [1.0], [0.1], "q=1"),
    ([1.0, 2.0], [0.9], [0.1], "same number"),
    ([1.0], [0.9], [np.nan], "theta"),
    (["a"], [0.9], [0.1], "T must be a real"),
])
def test_glow_profiles_checks_its_arguments(T: object, q: object, theta: object,
                                            match: str) -> None:
    with pytest.raises(VeilError, match=match):
        calibrated.glow_profiles(T, q, theta)
