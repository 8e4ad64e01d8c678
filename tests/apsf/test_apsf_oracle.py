"""Tests of veil.apsf.oracle (SPEC §4): the photon Monte Carlo oracle."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from veil import apsf

DATA = Path(__file__).resolve().parents[1] / "data"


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


def test_skip_single_plus_exact_single_scattering_is_the_whole_profile():
    T, q = 0.3, 0.6
    bins = np.radians([0, 2, 10, 40, 180])
    full = apsf.monte_carlo(T, q, photons=6000, seed=21, bins=bins)
    rest = apsf.monte_carlo(T, q, photons=6000, seed=22, bins=bins, skip_single=True)
    ss = apsf.bin_average(lambda t: apsf.single_scattering(t, T, q), bins)
    z = (full.radiance - rest.radiance - ss) / np.hypot(full.radiance_error,
                                                         rest.radiance_error)
    assert np.all(np.abs(z) < 4)
    assert rest.radiance_error[0] < 0.5 * full.radiance_error[0]   # the cusp: all single


def test_forward_tail_restores_the_diffuse_light():
    # Thick, nearly isotropic: paths stopped at T + 36 miss ~T/(T + 36) of the diffuse light;
    # the tail puts it back (the total tends to the diffusion value 3(1 − q)T).
    T, q = 4.0, 0.3
    kw = dict(photons=1500, seed=4, method="forward", bins=np.radians([0, 40, 180]))
    a = apsf.monte_carlo(T, q, **kw)
    b = apsf.monte_carlo(T, q, forward_tail=True, **kw)
    assert b.scattered_fraction > a.scattered_fraction * (1 + 0.5 * T / (T + 36))
    assert b.scattered_fraction == pytest.approx(3 * (1 - q) * T, rel=0.15)
