"""from_glow and veil's glow kernel on a Mitsuba 3 render (benchmarks/references/glow).

The render (``benchmarks/render_glow.py``) is independent physics: Mitsuba's volumetric path
tracer, every scattering order, of one small lamp at T = 2 in an unbounded HG medium of
g = 0.9, 120 × 160 pixels through a pinhole. The unscattered light (exact) is added in the
lamp's pixel, as ``benchmarks/glow_validation.py`` does; the full comparison over every
rendered lamp is in docs/weather.md.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from veil import estimate, simulate

RENDER = (Path(__file__).resolve().parents[2] / "benchmarks" / "references" / "glow"
          / "glow_T2_g0.9.npz")


@pytest.fixture(scope="module")
def render():
    with np.load(RENDER) as z:
        scat = z["scattered"].astype(np.float64)
        err = z["scattered_stderr"].astype(np.float64)
        scene = json.loads(str(z["scene"]))
    return scat * scene["flux_scale"], err * scene["flux_scale"], scene


def test_render_is_what_it_says(render):
    scat, _, scene = render
    assert scat.shape == tuple(scene["shape"]) == (120, 160)
    assert np.isfinite(scat).all() and (scat >= 0).all()
    integrator = scene["integrator"]
    assert integrator["rr_depth"] >= 10 ** 6 and integrator["max_depth"] >= 10 ** 5
    assert scene["passes"] >= 4 and scene["spp"] >= 1024
    # in an unbounded conservative medium the scattered light is 1 − e^{−T} of the flux; the
    # 60° × 45° frame holds most of it at g = 0.9
    frac = scat.sum() / (1.0 - math.exp(-scene["T"]))
    assert 0.85 < frac < 1.0


def test_kernel_matches_render_ring_by_ring(render):
    scat, err, scene = render
    r0, c0 = scene["lamp_pixel"]
    pad = 200
    canvas = np.zeros((scat.shape[0] + 2 * pad, scat.shape[1] + 2 * pad))
    canvas[r0 + pad, c0 + pad] = 1.0
    model = np.asarray(simulate.glow(canvas, scene["T"], scene["g"],
                                     lights=[(r0 + pad, c0 + pad)],
                                     pixel_angle=scene["pixel_angle"],
                                     channel_axis=None))[pad:-pad, pad:-pad]
    yy, xx = np.mgrid[0:scat.shape[0], 0:scat.shape[1]]
    rr = np.hypot(yy - r0, xx - c0)
    for a, b in ((1.5, 3.0), (3.0, 6.0), (6.0, 12.0), (12.0, 20.0), (20.0, 30.0)):
        m = (rr >= a) & (rr < b)
        ratio = model[m].mean() / scat[m].mean()
        noise = np.sqrt(np.sum(err[m] ** 2)) / m.sum() / scat[m].mean()
        # measured 0.99–1.02 (render noise 1–2 %)
        assert abs(ratio - 1.0) < 0.03 + 3 * noise, (a, b, ratio, noise)


def test_from_glow_on_render(render):
    scat, _, scene = render
    r0, c0 = scene["lamp_pixel"]
    img = scat.copy()
    img[r0, c0] += math.exp(-scene["T"])
    rng = np.random.default_rng(11)
    img = 0.03 + 500.0 * img + rng.normal(0.0, 2e-3, img.shape)
    est = estimate.from_glow(img)  # defaults: the lamp found, the default pixel angle
    assert tuple(est.lights[0]) == (r0, c0)
    # measured T 1.949, q 0.907
    assert abs(est.T - scene["T"]) / scene["T"] <= 0.10
    assert abs(est.q - scene["g"]) <= 0.03
