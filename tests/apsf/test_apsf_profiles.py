"""Tests of veil.apsf.profiles: bin averages and the normalized L1 distance."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from veil import apsf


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
