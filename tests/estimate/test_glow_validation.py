"""from_glow on glow veil did not render: the photon oracle's profile on a pixel grid.

The full validation (Monte Carlo and a Mitsuba render) is benchmarks/glow_validation.py; this
is one small case of it: a light six pixels below the top of the frame, whose glow the frame
cuts off (as a camera does), seen through (T, q) = (2, 0.9).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PchipInterpolator

from veil import apsf, estimate
from veil.media import default_pixel_angle

SHAPE = (64, 80)
LIGHT = (6, 40)
T_TRUE, Q_TRUE = 2.0, 0.9


def _oracle_night() -> np.ndarray:
    edges = np.radians([0, 0.25, 0.5, 1, 1.5, 2, 3, 4, 5, 6.5, 8, 10, 12.5, 15, 18, 22, 26,
                        30, 35, 40, 90, 180])
    mc = apsf.monte_carlo(T_TRUE, Q_TRUE, photons=30000, seed=3, bins=edges, method="forward",
                          forward_tail=True, skip_single=True)
    # Multiple scattering spread in its bins by a monotone interpolation of its cumulative
    # energy; the single scattering exact.
    cum = np.concatenate([[0.0], np.cumsum(mc.radiance * mc.solid_angle)])
    dcum = PchipInterpolator(edges, cum).derivative()
    th = np.geomspace(1e-6, edges[-3], 400)
    weighted = th * (apsf.single_scattering(th, T_TRUE, Q_TRUE)
                     + np.maximum(dcum(th), 0.0) / (2 * np.pi * np.sin(th)))
    pa = default_pixel_angle(SHAPE[1])
    rows, cols = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(float)
    core = np.hypot(rows - LIGHT[0], cols - LIGHT[1]) <= 3.5
    glow = np.zeros(SHAPE)
    for where, n_sub in ((~core, 8), (core, 64)):    # the 1/θ cusp needs fine sampling
        sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
        dy = rows[where][:, None, None] + sub[:, None] - LIGHT[0]
        dx = cols[where][:, None, None] + sub[None, :] - LIGHT[1]
        theta = np.clip(pa * np.hypot(dy, dx), th[0], th[-1])
        glow[where] = (np.interp(np.log(theta), np.log(th), weighted) / theta
                       * np.sinc(theta / np.pi)).mean(axis=(1, 2)) * pa**2
    flux = 500.0
    img = 0.03 + flux * glow
    img[LIGHT] += flux * math.exp(-T_TRUE)
    return img + np.random.default_rng(0).normal(0.0, 2e-3, SHAPE)


def test_recovers_monte_carlo_glow_cut_by_the_frame():
    est = estimate.from_glow(_oracle_night())
    assert est.lights.tolist() == [list(LIGHT)]
    # `determined` is not asserted: at this signal-to-noise ratio the oracle's own noise in
    # the profile lifts the RMS residual above from_glow's "poor fit" threshold. The glow
    # mirrored at the frame (borders="reflect") fails all three bounds (docs/weather.md).
    assert abs(est.T / T_TRUE - 1) <= 0.05, est
    assert abs(est.q - Q_TRUE) <= 0.01, est
    assert est.residual < 8.0, est
