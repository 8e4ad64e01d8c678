"""Tests of veil.apsf.calibrated (SPEC §4): the calibration table and the energy rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from veil import apsf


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
