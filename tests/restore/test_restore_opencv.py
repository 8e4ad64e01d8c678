"""The OpenCV fast paths (box means, minimum filter) agree with the SciPy ones."""

from __future__ import annotations

import numpy as np
import pytest

from veil import _dark, _guided, _opencv, restore

cv2 = pytest.importorskip("cv2")

RNG = np.random.default_rng(5)


def _both(monkeypatch: pytest.MonkeyPatch, fn, *args, **kwargs):
    monkeypatch.delenv("VEIL_NO_OPENCV", raising=False)
    assert _opencv.opencv() is cv2
    fast = fn(*args, **kwargs)
    monkeypatch.setenv("VEIL_NO_OPENCV", "1")
    assert _opencv.opencv() is None
    slow = fn(*args, **kwargs)
    monkeypatch.delenv("VEIL_NO_OPENCV")
    return fast, slow


@pytest.mark.parametrize("shape", [(37, 53), (40, 31, 3), (20, 24, 6)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_box_mean_matches_scipy(monkeypatch, shape, dtype):
    x = RNG.random(shape).astype(dtype)
    fast, slow = _both(monkeypatch, _opencv.box_mean, x, 4)
    assert fast.shape == slow.shape and fast.dtype == slow.dtype
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-6 if dtype == np.float32 else 1e-13)


@pytest.mark.parametrize("size", [1, 4, 15])
def test_minimum_filter_is_identical(monkeypatch, size):
    x = RNG.random((45, 38))
    fast, slow = _both(monkeypatch, _opencv.minimum_filter, x, size)
    np.testing.assert_array_equal(fast, slow)
    img = RNG.random((45, 38, 3))
    fast, slow = _both(monkeypatch, _dark.dark_channel, img, size)
    np.testing.assert_array_equal(fast, slow)


@pytest.mark.parametrize("subsample", [1, 2])
def test_guided_filter_matches_within_1e12(monkeypatch, subsample):
    guide = RNG.random((64, 80, 3))
    src = RNG.random((64, 80))
    fast, slow = _both(monkeypatch, _guided.guided_filter, guide, src, 8, 1e-3,
                       subsample=subsample)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
    fast, slow = _both(monkeypatch, _guided.guided_filter, guide.mean(axis=-1), src, 8, 1e-3)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)


def test_dark_channel_prior_matches(monkeypatch):
    hazy = RNG.random((60, 70, 3)) * 0.5 + 0.4
    fast, slow = _both(monkeypatch, restore.dark_channel, hazy, radius=10)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-10)
