"""Tests of veil.simulate.convolve, weather and glow (SPEC §4 application 1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from veil import VeilError, simulate


def _sym(k: np.ndarray) -> np.ndarray:
    k = k + k[::-1] + k[:, ::-1] + k[::-1, ::-1]
    return k / k.sum()


@pytest.mark.parametrize("mode", simulate.CONVOLVE_MODES)
@pytest.mark.parametrize("ksize", [(3, 3), (9, 13), (31, 31), (25, 5)])
def test_direct_fft_agree_all_modes(mode, ksize):
    rng = np.random.default_rng(1)
    img = rng.random((23, 37, 3))
    k = rng.random(ksize)  # asymmetric: the flip matters
    ref = ndimage.convolve(img, k[:, :, None], mode=simulate._ND_MODE[mode])
    d = simulate.convolve(img, k, method="direct", mode=mode)
    f = simulate.convolve(img, k, method="fft", mode=mode, precision="double")
    f32 = simulate.convolve(img, k, method="fft", mode=mode)
    np.testing.assert_allclose(d, ref, atol=1e-12)
    np.testing.assert_allclose(f, ref, atol=1e-11)
    np.testing.assert_allclose(f32, ref, atol=1e-5 * np.abs(k).sum())


@settings(max_examples=25, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), rh=st.integers(0, 25), rw=st.integers(0, 25),
       seed=st.integers(0, 2**31 - 1))
def test_dct_matches_direct_and_conserves_mean(h, w, rh, rw, seed):
    # Exact property: reflect borders + symmetric kernel summing to 1 keep the mean, for any
    # kernel size (also larger than the image: repeated reflection).
    rng = np.random.default_rng(seed)
    img = rng.random((h, w))
    k = _sym(rng.random((2 * rh + 1, 2 * rw + 1)))
    d = simulate.convolve(img, k, method="direct")
    c = simulate.convolve(img, k, method="dct", precision="double")
    np.testing.assert_allclose(c, d, atol=1e-12)
    assert abs(c.mean() - img.mean()) < 1e-12
    assert abs(d.mean() - img.mean()) < 1e-12


def test_auto_choice_and_agreement():
    rng = np.random.default_rng(2)
    img = rng.random((64, 80))
    small = _sym(rng.random((3, 3)))
    big = _sym(rng.random((41, 41)))
    assert simulate._choose_method(img.shape, small, "reflect") == "direct"
    assert simulate._choose_method((512, 512), big, "reflect") == "dct"
    assert simulate._choose_method((512, 512), big, "wrap") == "fft"
    for k in (small, big):
        np.testing.assert_allclose(simulate.convolve(img, k),
                                   simulate.convolve(img, k, method="direct"), atol=1e-5)


def test_separable_detected_and_used():
    g = np.exp(-0.5 * (np.arange(-6, 7) / 2.0) ** 2)
    k = np.outer(g, g) / np.outer(g, g).sum()
    assert simulate._separable(k) is not None
    assert simulate._separable(_sym(np.random.default_rng(0).random((5, 5)))) is None
    img = np.random.default_rng(3).random((30, 31))
    np.testing.assert_allclose(simulate.convolve(img, k, method="direct"),
                               ndimage.convolve(img, k, mode="reflect"), atol=1e-12)


def test_constant_mode_loses_light_reflect_keeps_it():
    img = np.ones((20, 20))
    k = _sym(np.ones((7, 7)))
    assert simulate.convolve(img, k, mode="constant").mean() < 0.99
    np.testing.assert_allclose(simulate.convolve(img, k), 1.0, atol=1e-6)


def test_channel_axis_and_integer_input():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (3, 16, 18), dtype=np.uint8)
    k = _sym(rng.random((5, 5)))
    first = simulate.convolve(img, k, channel_axis=0)
    last = simulate.convolve(np.moveaxis(img, 0, -1), k)
    assert first.shape == img.shape and first.dtype == np.float64
    np.testing.assert_allclose(np.moveaxis(first, 0, -1), last, atol=1e-12)
    assert last.max() <= 1.0


@pytest.mark.parametrize("bad_kernel", [np.ones((4, 3)), np.zeros((3, 3)),
                                        np.full((3, 3), np.nan), np.ones(3)])
def test_bad_kernel(bad_kernel):
    with pytest.raises(VeilError, match="kernel"):
        simulate.convolve(np.ones((8, 8)), bad_kernel)


def test_bad_arguments():
    img = np.ones((8, 8))
    k = np.ones((3, 3)) / 9
    with pytest.raises(VeilError, match="method"):
        simulate.convolve(img, k, method="spline")
    with pytest.raises(VeilError, match="mode"):
        simulate.convolve(img, k, mode="periodic")
    with pytest.raises(VeilError, match="symmetric"):
        simulate.convolve(img, np.arange(9.0).reshape(3, 3), method="dct")
    with pytest.raises(VeilError, match="image"):
        simulate.convolve(np.full((4, 4), np.inf), k)
    with pytest.raises(VeilError, match="image"):
        simulate.convolve(np.ones((2, 2, 2, 2)), k)
