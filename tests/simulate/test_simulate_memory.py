"""Working memory of the simulation functions: measured peaks and the guard."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from veil import VeilError, _memory, media, simulate


def _peak(fn) -> int:
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_medium_peak_within_3_2_float64_images():
    # 600x800: coarse factor 4, as at 1080p (8) the coarse grid's share is small
    h, w = 600, 800
    img = np.random.default_rng(0).random((h, w, 3))
    depth = np.linspace(2.0, 80.0, h * w).reshape(h, w)
    depth[:20, :50] = np.inf  # sky too
    fog = media.preset("fog", visibility=40.0)
    simulate.medium(img, fog, depth)  # kernels and eigenvalues cached
    # measured 2.92x (the layer maps and the final pass in bands of rows)
    assert _peak(lambda: simulate.medium(img, fog, depth)) <= 3.2 * img.nbytes


def test_weather_peak_within_two_float64_images():
    img = np.random.default_rng(1).random((300, 400, 3))
    simulate.weather(img, 2.0, 0.875)
    assert _peak(lambda: simulate.weather(img, 2.0, 0.875)) <= 2.0 * img.nbytes


def test_memory_limit_refuses_before_allocating(monkeypatch):
    img = np.zeros((64, 64, 3))
    monkeypatch.setenv(_memory.ENV, "50K")
    with pytest.raises(VeilError, match="VEIL_MEMORY_LIMIT"):
        simulate.medium(img, "fog", 10.0)
    with pytest.raises(VeilError, match="working memory"):
        simulate.weather(img, 2.0, 0.9)
    monkeypatch.setenv(_memory.ENV, "off")
    assert simulate.medium(img, "fog", 10.0).shape == img.shape
    monkeypatch.setenv(_memory.ENV, "lots")
    with pytest.raises(VeilError, match="not a size"):
        simulate.weather(img, 2.0, 0.9)


def test_memory_limit_parsing(monkeypatch):
    monkeypatch.setenv(_memory.ENV, "1.5G")
    assert _memory.memory_limit()[0] == int(1.5 * 2 ** 30)
    monkeypatch.setenv(_memory.ENV, "2048")
    assert _memory.memory_limit()[0] == 2048
    monkeypatch.delenv(_memory.ENV)
    limit, source = _memory.memory_limit()
    assert limit is None or (limit > 0 and "available" in source)
