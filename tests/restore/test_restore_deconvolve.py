"""Tests of veil.restore.deconvolve, unweather and estimate_noise (SPEC §4 application 3)."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data, metrics, restoration, transform

from veil import VeilError, restore, simulate
from veil._convolution import dct_lambda
from veil.restore.deconvolution import _richardson_lucy

PA = 0.02


@pytest.fixture(scope="module")
def scene():
    return transform.resize(data.camera() / 255.0, (96, 96), anti_aliasing=True)


def _gauss_kernel(r=7, s=2.5, direct=0.2):
    g = np.exp(-0.5 * (np.arange(-r, r + 1) / s) ** 2)
    k = np.outer(g, g) / np.outer(g, g).sum() * (1 - direct)
    k[r, r] += direct
    return k


def _psnr(ref, x):
    return metrics.peak_signal_noise_ratio(ref, np.clip(x, 0, 1), data_range=1.0)


@pytest.mark.parametrize("method, margin", [("wiener", 15.0), ("tikhonov", 10.0),
                                            ("richardson_lucy", 6.0)])
def test_noiseless_deconvolution_gains_psnr(scene, method, margin):
    # Stated margins (dB) over the blurred image, noiseless float64 blur.
    k = _gauss_kernel()
    g = simulate.convolve(scene, k, precision="double")
    r = restore.deconvolve(g, k, method=method)
    assert _psnr(scene, r) > _psnr(scene, g) + margin


def test_unweather_beats_skimage_on_apsf_blur(scene):
    g = simulate.weather(scene, 2.0, 0.9, pixel_angle=PA, precision="double")
    rng = np.random.default_rng(0)
    noisy = g + rng.normal(0, 0.003, g.shape)
    k = simulate.weather_kernel(2.0, 0.9, pixel_angle=PA)
    ours = restore.unweather(noisy, 2.0, 0.9, pixel_angle=PA)
    theirs = restoration.wiener(noisy, k, balance=0.01)
    assert _psnr(scene, ours) > _psnr(scene, noisy) + 5
    assert _psnr(scene, ours) > _psnr(scene, theirs)


def test_asymmetric_kernel_uses_mirror_fft(scene):
    k = _gauss_kernel()
    k[0, 0] += 0.02
    k /= k.sum()
    g = simulate.convolve(scene, k, precision="double")
    for method in ("wiener", "tikhonov"):
        assert _psnr(scene, restore.deconvolve(g, k, method=method)) > _psnr(scene, g) + 10


def test_colour_dtype_and_input_untouched(scene):
    rgb = np.stack([scene, scene[::-1], scene[:, ::-1]], axis=-1)
    img = (simulate.convolve(rgb, _gauss_kernel()) * 255).round().astype(np.uint8)
    before = img.copy()
    out = restore.deconvolve(img, _gauss_kernel())
    assert out.dtype == np.uint8 and out.shape == img.shape
    np.testing.assert_array_equal(img, before)
    for c in range(3):
        np.testing.assert_array_equal(out[..., c], restore.deconvolve(img[..., c],
                                                                      _gauss_kernel()))


def test_richardson_lucy_stops_at_noise_level(scene):
    k = _gauss_kernel()
    rng = np.random.default_rng(1)
    g = simulate.convolve(scene, k) + rng.normal(0, 0.02, scene.shape)
    _, iters = _richardson_lucy(np.clip(g, 0, None), ("kernel", k), 200, 0.02,
                                        np.dtype(np.float64), -1)
    assert 0 < iters < 200


def test_estimate_noise_matches_truth():
    rng = np.random.default_rng(2)
    flat = transform.resize(data.camera() / 255.0, (256, 256))
    smooth = simulate.convolve(flat, _gauss_kernel(direct=0.0))
    for sigma in (0.01, 0.05):
        est = restore.estimate_noise(smooth + rng.normal(0, sigma, smooth.shape))
        assert abs(est - sigma) / sigma < 0.2
    per = restore.estimate_noise(np.stack([smooth + rng.normal(0, s, smooth.shape)
                                           for s in (0.01, 0.02, 0.04)], -1), average=False)
    assert per.shape == (3,) and np.all(np.diff(per) > 0)


def test_bad_inputs():
    k = _gauss_kernel()
    with pytest.raises(VeilError, match="method"):
        restore.deconvolve(np.ones((16, 16)), k, method="blind")
    with pytest.raises(VeilError, match="balance"):
        restore.deconvolve(np.ones((16, 16)), k, balance=-1.0)
    with pytest.raises(VeilError, match="image"):
        restore.deconvolve(np.full((16, 16), np.inf), k)
    with pytest.raises(VeilError, match="kernel"):
        restore.deconvolve(np.ones((16, 16)), np.ones((2, 2)))
    with pytest.raises(VeilError, match="iterations"):
        restore.deconvolve(np.ones((16, 16)), k, method="richardson_lucy", iterations=0)


def test_unweather_any_pixel_angle_inverts_weather():
    # Default settings on a wide frame: pixel angle 60°/4096 (a 7.6k-pixel glow kernel at
    # full resolution); the split operator needs no kernel-size limit, and unweather inverts
    # exactly what weather applied.
    rng = np.random.default_rng(4)
    f = transform.resize(data.camera() / 255.0, (48, 4096)) * 0.8 + 0.1 * rng.random((48, 4096))
    g = simulate.weather(f, 2.0, 0.9, precision="double")
    r = restore.unweather(g, 2.0, 0.9, precision="double", noise=1e-6)
    assert np.abs(r - f).mean() < 0.05 * np.abs(g - f).mean()
    r = restore.unweather(g, 2.0, 0.9, precision="double", method="tikhonov")
    assert np.abs(r - f).mean() < 0.2 * np.abs(g - f).mean()


def test_richardson_lucy_on_dct_eigenvalues_matches_the_kernel(scene):
    # unweather's split operator reaches Richardson–Lucy as DCT eigenvalues
    k = _gauss_kernel()
    g = simulate.convolve(scene, k, precision="double")
    lam = dct_lambda(k, scene.shape, np.dtype(np.float64))
    a, n_a = _richardson_lucy(g, ("kernel", k), 20, 0.0, np.dtype(np.float64), 1)
    b, n_b = _richardson_lucy(g, ("eigen", lam), 20, 0.0, np.dtype(np.float64), 1)
    assert n_a == n_b == 20
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_deconvolve_never_overwrites_the_callers_array():
    # a float image whose memory is already channel-first is used without a copy: the DCT
    # must not run in place on it (nor on a plain channels-last one)
    rng = np.random.default_rng(21)
    k = simulate.weather_kernel(2.0, 0.9, pixel_angle=0.02)
    for img in (np.moveaxis(rng.random((3, 40, 48)), 0, -1), rng.random((40, 48, 3))):
        kept = img.copy()
        out = restore.deconvolve(img, k)
        np.testing.assert_array_equal(img, kept)
        np.testing.assert_array_equal(out, restore.deconvolve(kept.copy(), k))
        unw = restore.unweather(img, 2.0, 0.9, pixel_angle=0.02)
        np.testing.assert_array_equal(img, kept)
        assert unw.shape == img.shape


def test_read_only_array_likes_are_accepted():
    # an object whose __array__ hands out a fresh read-only array each time (a PIL "F"
    # image does) must not be taken for a scratch copy the DCT may overwrite
    class ReadOnly:
        def __init__(self, a):
            self.a = a

        def __array__(self, dtype=None, copy=None):
            b = self.a.copy()
            b.setflags(write=False)
            return b

    rng = np.random.default_rng(22)
    img = rng.random((3, 40, 48))
    k = simulate.weather_kernel(2.0, 0.9, pixel_angle=0.02)
    ref = np.moveaxis(img, 0, -1)
    np.testing.assert_array_equal(restore.deconvolve(ReadOnly(img), k, channel_axis=0),
                                  np.moveaxis(restore.deconvolve(ref, k), -1, 0))
    np.testing.assert_array_equal(
        restore.unweather(ReadOnly(img), 2.0, 0.9, pixel_angle=0.02, channel_axis=0),
        np.moveaxis(restore.unweather(ref, 2.0, 0.9, pixel_angle=0.02), -1, 0))
    np.testing.assert_array_equal(
        simulate.weather(ReadOnly(img), 2.0, 0.9, pixel_angle=0.002, glow_scale=2,
                         channel_axis=0),
        np.moveaxis(simulate.weather(ref, 2.0, 0.9, pixel_angle=0.002, glow_scale=2), -1, 0))
