"""Tests for veil.restore.haze_lines (Berman, Treibitz & Avidan 2016, 2020)."""

from __future__ import annotations

import numpy as np
import pytest

from veil import VeilError, restore
from veil.restore import priors


def test_removes_haze(hazy_scene):
    clear, hazy, _ = hazy_scene
    out = restore.haze_lines(hazy)
    assert out.shape == hazy.shape and out.dtype == hazy.dtype
    assert np.mean((out - clear) ** 2) < 0.5 * np.mean((hazy - clear) ** 2)


def test_estimates(hazy_scene):
    _, hazy, t_true = hazy_scene
    res = restore.haze_lines(hazy, return_estimates=True)
    assert isinstance(res, restore.MediumRestoration) and res.method == "haze_lines"
    assert res.transmission.shape == hazy.shape
    assert 0.1 <= res.transmission.min() and res.transmission.max() <= 1.0
    assert res.dark is not None and res.dark.shape == hazy.shape[:2]
    assert np.all(np.abs(res.ambient - 0.85) < 0.15)
    corr = np.corrcoef(res.transmission[..., 0].ravel(), t_true.ravel())[0, 1]
    assert corr > 0.7
    # the regularization improves on the raw haze-line estimate
    raw = np.corrcoef(res.dark.ravel(), t_true.ravel())[0, 1]
    assert corr > raw


def test_known_ambient_uint8_channel_axis(hazy_scene):
    _, hazy, _ = hazy_scene
    u8 = np.round(hazy * 255).astype(np.uint8)
    out = restore.haze_lines(u8, ambient=(217, 217, 217))
    assert out.dtype == np.uint8 and out.shape == u8.shape
    first = restore.haze_lines(np.moveaxis(hazy, -1, 0), ambient=0.85, channel_axis=0)
    np.testing.assert_allclose(np.moveaxis(first, 0, -1), restore.haze_lines(hazy, ambient=0.85))


def test_no_regularization_is_the_bounded_estimate(hazy_scene):
    _, hazy, _ = hazy_scene
    res = restore.haze_lines(hazy, ambient=0.85, lam=0.0, return_estimates=True)
    np.testing.assert_allclose(res.transmission[..., 0], np.clip(res.dark, 0.1, 1.0))


def test_coarse_to_fine_close_to_exact(hazy_scene, monkeypatch):
    _, hazy, _ = hazy_scene
    exact = restore.haze_lines(hazy, ambient=0.85, return_estimates=True).transmission
    monkeypatch.setattr(priors, "HAZE_LINES_DIRECT_PIXELS", 48 * 48)
    approx = restore.haze_lines(hazy, ambient=0.85, return_estimates=True).transmission
    assert np.mean(np.abs(approx - exact)) < 0.05


def test_gray_refused(hazy_scene):
    _, hazy, _ = hazy_scene
    with pytest.raises(VeilError, match="RGB"):
        restore.haze_lines(hazy.mean(axis=-1))
    with pytest.raises(VeilError, match="RGB"):
        restore.haze_lines(np.concatenate([hazy, hazy[..., :1]], axis=-1))


def test_bad_parameters(hazy_scene):
    _, hazy, _ = hazy_scene
    for kw in ({"n_lines": 0}, {"n_lines": 2.5}, {"t_min": 0.0}, {"t_min": 1.5},
               {"lam": -0.1}, {"lam": float("nan")}, {"patch": 0}, {"fraction": 0.0},
               {"ambient": (0.8, 0.8)}, {"return_estimates": "yes"}):
        with pytest.raises(VeilError):
            restore.haze_lines(hazy, **kw)
