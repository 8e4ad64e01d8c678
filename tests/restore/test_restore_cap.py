"""Tests for veil.restore.color_attenuation (Zhu, Mai & Shao 2015)."""

from __future__ import annotations

import numpy as np
import pytest

from veil import VeilError, restore


def test_removes_haze(hazy_scene):
    clear, hazy, _ = hazy_scene
    out = restore.color_attenuation(hazy)
    assert out.shape == hazy.shape and out.dtype == hazy.dtype
    assert np.mean((out - clear) ** 2) < 0.5 * np.mean((hazy - clear) ** 2)


def test_estimates(hazy_scene):
    _, hazy, t_true = hazy_scene
    res = restore.color_attenuation(hazy, return_estimates=True)
    assert isinstance(res, restore.MediumRestoration) and res.method == "color_attenuation"
    assert res.transmission.shape == hazy.shape
    assert 0.1 <= res.transmission.min() and res.transmission.max() <= 0.9
    assert res.dark is not None and res.dark.shape == hazy.shape[:2]
    # the relative depth grows where the haze does (top rows are deeper)
    assert res.dark[:20].mean() > res.dark[-20:].mean()
    # the ambient found is bright and nearly grey, like the true 0.85
    assert np.all(np.abs(res.ambient - 0.85) < 0.15)
    # transmission ordered like the truth
    corr = np.corrcoef(res.transmission[..., 0].ravel(), t_true.ravel())[0, 1]
    assert corr > 0.7


def test_known_ambient_uint8_and_gray(hazy_scene):
    _, hazy, _ = hazy_scene
    u8 = np.round(hazy * 255).astype(np.uint8)
    out = restore.color_attenuation(u8, ambient=(217, 217, 217))
    assert out.dtype == np.uint8 and out.shape == u8.shape
    gray = restore.color_attenuation(hazy.mean(axis=-1))
    assert gray.shape == hazy.shape[:2] and np.isfinite(gray).all()


def test_bad_parameters(hazy_scene):
    _, hazy, _ = hazy_scene
    for kw in ({"beta": 0.0}, {"t_range": (0.0, 0.9)}, {"t_range": (0.5, 0.2)},
               {"t_range": 0.5}, {"patch": 0}, {"fraction": 0.0}):
        with pytest.raises(VeilError):
            restore.color_attenuation(hazy, **kw)
