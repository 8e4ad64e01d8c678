"""Tests for veil.restore.sea_thru (Akkaynak & Treibitz 2019, simplified)."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data, transform

from veil import VeilError, restore

# The underwater case of benchmarks/restoration_report.py (R, G, B; 1/m and B∞).
WATER_BD = np.array([0.33, 0.20, 0.29])
WATER_BB = np.array([0.25, 0.18, 0.22])
WATER_B = np.array([0.10, 0.35, 0.40])


@pytest.fixture(scope="module")
def water_scene():
    # Akkaynak–Treibitz water over a scene whose depth grows upwards (rows), 1 to 12 m.
    clear = transform.resize(data.astronaut() / 255.0, (96, 96), anti_aliasing=True)
    depth = np.linspace(12.0, 1.0, 96)[:, None] * np.ones((1, 96))
    td = np.exp(-WATER_BD * depth[..., None])
    tb = np.exp(-WATER_BB * depth[..., None])
    return clear, clear * td + WATER_B * (1.0 - tb), depth


def _mse(a, b):
    return float(np.mean((a - b) ** 2))


@pytest.mark.parametrize("white_balance", [False, True])
def test_removes_water(water_scene, white_balance):
    clear, water, depth = water_scene
    out = restore.sea_thru(water, depth, white_balance=white_balance)
    assert out.shape == water.shape and out.dtype == water.dtype
    assert _mse(out, clear) < 0.3 * _mse(water, clear)


def test_estimates_near_truth(water_scene):
    _, water, depth = water_scene
    res = restore.sea_thru(water, depth, return_estimates=True)
    assert isinstance(res, restore.MediumRestoration) and res.method == "sea_thru"
    assert res.transmission.shape == water.shape
    assert np.allclose(res.ambient, WATER_B, atol=0.05)
    assert np.allclose(res.medium.ambient, WATER_B, atol=0.05)
    assert np.allclose(res.medium.beta_backscatter, WATER_BB, atol=0.06)
    # β^D from the depth statistics of the scene: looser (the scene changes with depth)
    assert np.allclose(res.medium.beta, WATER_BD, atol=0.08)
    assert res.dark is not None and res.dark.dtype == bool and res.dark.any()


def test_uint8_and_sky(water_scene):
    clear, water, depth = water_scene
    u8 = np.round(water * 255).astype(np.uint8)
    out = restore.sea_thru(u8, depth)
    assert out.dtype == np.uint8 and out.shape == u8.shape
    assert _mse(out / 255.0, clear) < 0.5 * _mse(water, clear)
    sky = depth.copy()
    sky[:5] = np.inf
    sky[5, :3] = np.nan
    res = restore.sea_thru(water, sky, return_estimates=True)
    assert np.array_equal(res.image[:5], water[:5]) and np.isfinite(res.image).all()
    assert np.all(res.transmission[:5] == 0.0)
    # channels first
    cf = restore.sea_thru(np.moveaxis(water, -1, 0), depth, channel_axis=0)
    assert np.allclose(np.moveaxis(cf, 0, -1), restore.sea_thru(water, depth))


def test_bad_input(water_scene):
    _, water, depth = water_scene
    bad = [((water.mean(axis=-1), depth), {}), ((water, depth[:50]), {}),
           ((water, -depth), {}), ((water, 3.0), {}), ((water, np.full_like(depth, np.inf)), {}),
           ((water, None), {})]
    for kw in ({"bins": 1}, {"bins": 2.5}, {"bins": 0}, {"fraction": 0.0},
               {"fraction": 1.5}, {"fraction": np.nan}, {"white_balance": "yes"}):
        bad.append(((water, depth), kw))
    for args, kw in bad:
        with pytest.raises(VeilError):
            restore.sea_thru(*args, **kw)
