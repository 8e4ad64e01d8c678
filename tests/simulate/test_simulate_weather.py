"""Tests of veil.simulate.convolve, weather and glow (SPEC §4 application 1)."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from veil import VeilError, _convolution, media, simulate


def _sym(k: np.ndarray) -> np.ndarray:
    k = k + k[::-1] + k[:, ::-1] + k[::-1, ::-1]
    return k / k.sum()


@pytest.mark.parametrize("mode", simulate.CONVOLVE_MODES)
@pytest.mark.parametrize("ksize", [(3, 3), (9, 13), (31, 31), (25, 5)])
def test_direct_fft_agree_all_modes(mode, ksize):
    rng = np.random.default_rng(1)
    img = rng.random((23, 37, 3))
    k = rng.random(ksize)  # asymmetric: the flip matters
    ref = ndimage.convolve(img, k[:, :, None], mode=_convolution._ND_MODE[mode])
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
    assert _convolution._choose_method(img.shape, small, "reflect") == "direct"
    assert _convolution._choose_method((512, 512), big, "reflect") == "dct"
    assert _convolution._choose_method((512, 512), big, "wrap") == "fft"
    for k in (small, big):
        np.testing.assert_allclose(simulate.convolve(img, k),
                                   simulate.convolve(img, k, method="direct"), atol=1e-5)


def test_separable_detected_and_used():
    g = np.exp(-0.5 * (np.arange(-6, 7) / 2.0) ** 2)
    k = np.outer(g, g) / np.outer(g, g).sum()
    assert _convolution.separable_factors(k) is not None
    assert _convolution.separable_factors(_sym(np.random.default_rng(0).random((5, 5)))) is None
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


# --------------------------------------------------------------------------- weather, glow
PA = 0.02  # radians per pixel: kernels of ~70 px keep the tests fast


def _scene(shape=(48, 56)):
    from skimage import data, transform

    return transform.resize(data.camera() / 255.0, shape, anti_aliasing=True)


def test_weather_is_convolution_with_the_apsf_kernel():
    img = np.zeros((101, 101))
    img[50, 50] = 1.0
    out = simulate.weather(img, 2.0, 0.9, pixel_angle=PA, precision="double")
    k = simulate.weather_kernel(2.0, 0.9, pixel_angle=PA)
    r = k.shape[0] // 2
    assert 2 * r + 1 < 101
    np.testing.assert_allclose(out[50 - r:51 + r, 50 - r:51 + r], k, atol=1e-12)
    # the unscattered light stays a sharp peak with at least the direct weight
    from veil import apsf

    direct, scat = apsf.energy_weights(2.0, 0.9)
    assert out[50, 50] >= direct / (direct + scat)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_weather_keeps_dtype_and_mean(dtype):
    f = _scene()
    img = (f * np.iinfo(dtype).max).round().astype(dtype) if np.dtype(dtype).kind == "u" \
        else f.astype(dtype)
    out = simulate.weather(img, 3.0, 0.85, pixel_angle=PA)
    assert out.dtype == img.dtype and out.shape == img.shape
    scale = np.iinfo(dtype).max if np.dtype(dtype).kind == "u" else 1.0
    # energy conservation with reflect borders (integer outputs: rounding only)
    tol = 1e-9 if dtype == np.float64 else (1e-6 if dtype == np.float32 else 1.0 / scale)
    assert abs(out.astype(float).mean() - img.astype(float).mean()) / scale < tol
    assert np.abs(out.astype(float) - img.astype(float)).max() / scale > 0.01  # it did blur


def test_weather_never_overwrites_the_callers_array():
    # A float image whose memory already is channel-first (a view, e.g. an earlier
    # weather() output) is converted without a copy: the transform must not run in place.
    from veil.simulate import weathering

    rng = np.random.default_rng(12)
    img = np.moveaxis(rng.random((3, 64, 80)).astype(np.float32), 0, -1)
    kept = img.copy()
    kind, _ = weathering._weather_operator(2.0, 0.9, img.shape, np.float32,
                                           model="calibrated", pixel_angle=0.002,
                                           pixel_scale=None, form="radial", energy=0.995,
                                           max_size=None, method="auto", glow_scale=2)
    assert kind == "eigen"
    out = simulate.weather(img, 2.0, 0.9, pixel_angle=0.002, glow_scale=2)
    np.testing.assert_array_equal(img, kept)
    np.testing.assert_array_equal(
        out, simulate.weather(np.ascontiguousarray(img), 2.0, 0.9, pixel_angle=0.002,
                              glow_scale=2))


def test_weather_colour_is_per_channel():
    rng = np.random.default_rng(5)
    img = rng.random((30, 34, 3))
    out = simulate.weather(img, 2.0, 0.9, pixel_angle=PA)
    for c in range(3):
        np.testing.assert_allclose(out[..., c], simulate.weather(img[..., c], 2.0, 0.9,
                                                                 pixel_angle=PA), atol=1e-12)


def test_weather_more_thickness_means_less_contrast():
    f = _scene()
    stds = [simulate.weather(f, t, 0.85, pixel_angle=PA).std() for t in (1.0, 2.0, 4.0, 8.0)]
    assert all(a > b for a, b in itertools.pairwise(stds))


def test_weather_bad_parameters():
    f = _scene()
    with pytest.raises(VeilError, match="T"):
        simulate.weather(f, -1.0, 0.9)
    with pytest.raises(VeilError, match="q"):
        simulate.weather(f, 2.0, 1.5)
    simulate.weather(f, 2.0, 0.3, pixel_angle=PA)   # any q in (0, 1): no error
    with pytest.raises(VeilError, match="image"):
        simulate.weather(np.full((8, 8), np.nan), 2.0, 0.9, pixel_angle=PA)


def test_glow_spreads_only_light_from_lights():
    img = np.full((96, 96), 0.05)
    img[10:20, 10:80] = 0.5  # a bright wall that is not a light
    img[60, 48] = 1.0
    out = simulate.glow(img, 2.0, 0.9, lights=[(60, 48)], pixel_angle=PA, precision="double")
    r = simulate.weather_kernel(2.0, 0.9, pixel_angle=PA).shape[0] // 2
    diff = out - img
    far = np.ones_like(img, bool)
    far[60 - r:61 + r, 48 - r:49 + r] = False
    assert np.abs(diff[far]).max() < 1e-12  # nothing else moved (transform round-off only)
    assert diff[60, 52] > 0 and diff[60, 48] < 0  # light spread out of its pixel
    assert abs(out.sum() - img.sum()) < 1e-9  # gain=1 conserves the light's energy


def test_glow_threshold_gain_and_mask():
    img = np.full((64, 64), 0.1)
    img[32, 32] = 1.0
    img[10, 50] = 0.99
    auto = simulate.glow(img, 2.0, 0.9, threshold=0.95, pixel_angle=PA, precision="double")
    mask = np.zeros((64, 64), bool)
    mask[32, 32] = mask[10, 50] = True
    given = simulate.glow(img, 2.0, 0.9, lights=mask, pixel_angle=PA, precision="double")
    np.testing.assert_allclose(auto, given, atol=1e-12)
    bright = simulate.glow(img, 2.0, 0.9, lights=[(32, 32)], gain=3.0, pixel_angle=PA,
                           precision="double")
    assert abs(bright.sum() - (img.sum() + 2.0)) < 1e-9  # gain adds (gain - 1) * light
    pts = simulate.glow(img, 2.0, 0.9, lights=[(32, 32, 4.0)], pixel_angle=PA,
                        precision="double")
    assert abs(pts.sum() - (img.sum() - 1.0 + 4.0)) < 1e-9
    black = np.zeros((16, 16), np.uint8)
    np.testing.assert_array_equal(simulate.glow(black, 2.0, 0.9, pixel_angle=PA), black)


def test_glow_bad_lights():
    img = np.zeros((16, 16))
    with pytest.raises(VeilError, match="inside"):
        simulate.glow(img, 2.0, 0.9, lights=[(20, 3)], pixel_angle=PA)
    with pytest.raises(VeilError, match="mask"):
        simulate.glow(img, 2.0, 0.9, lights=np.zeros((4, 4), bool), pixel_angle=PA)
    with pytest.raises(VeilError, match="lights"):
        simulate.glow(img, 2.0, 0.9, lights=np.zeros((3, 5)), pixel_angle=PA)
    with pytest.raises(VeilError, match="threshold"):
        simulate.glow(img, 2.0, 0.9, threshold=0.0, pixel_angle=PA)


# --- the split kernel: near part at full resolution, far tail on the coarse grid ---------


def test_split_weather_matches_full_resolution_kernel():
    # 256x320 > 2^15 pixels: the auto rule splits the glow (coarse factor 2)
    img = np.random.default_rng(7).random((256, 320, 3))
    for T, q in ((1.0, 0.8), (4.0, 0.9)):
        split = simulate.weather(img, T, q, precision="double")
        full = simulate.weather(img, T, q, precision="double", glow_scale=1)
        err = np.abs(split - full)
        assert err.max() < 5e-4 and err.mean() < 1e-4
        assert abs(split.mean() - img.mean()) < 1e-9  # energy conserved (reflect borders)


def test_split_kernel_parts_conserve_energy():
    from veil import apsf

    pa, s = 0.002, 4
    coarse = apsf.kernel(2.0, 0.875, pixel_angle=pa * s)
    core = apsf.kernel(2.0, 0.875, pixel_angle=pa, energy=1.0, cone=8 * s * pa)
    near, far = _convolution.split_kernel(core, coarse, s, 4 * s, 8 * s)
    assert near.shape == (16 * s + 1,) * 2
    assert np.isclose(near.sum() + far.sum(), coarse.sum(), rtol=0, atol=1e-12)
    lam = _convolution.split_eigenvalues(near, far, s, (64, 96))
    assert np.isclose(lam[0, 0], 1.0, atol=1e-12)


def test_default_pixel_angle_is_a_60_degree_lens():
    img = np.random.default_rng(8).random((40, 60))
    assert np.array_equal(simulate.weather(img, 2.0, 0.9),
                          simulate.weather(img, 2.0, 0.9, pixel_angle=np.radians(60) / 60))
    assert np.isclose(media.default_pixel_angle(1920), np.radians(60) / 1920)
    with pytest.raises(VeilError, match="width"):
        media.default_pixel_angle(0)


def test_no_kernel_size_error_up_to_8k():
    # The plan for an 8K frame (no image needed): the coarse factor keeps every kernel
    # within apsf's limit, the near part is small.
    from veil import _grid, apsf
    from veil.simulate import weathering

    for h, w in ((4320, 7680), (2160, 3840), (1080, 1920), (40, 4000)):
        pa = media.default_pixel_angle(w)
        s = _grid.kernel_scale((h, w), apsf.GLOW_CONE / pa, apsf.MAX_KERNEL_SIZE)
        parts = weathering._split_kernels(2.0, 0.875, "calibrated", 1 / pa, "radial", 0.995,
                                          s, None)
        assert parts is not None
        near, far, _ = parts
        assert near.shape[0] <= 16 * s + 1 and far.shape[0] <= apsf.MAX_KERNEL_SIZE
        assert np.isclose(near.sum() + far.sum(), 1.0, atol=1e-12)
    # a long strip runs end to end (its coarse factor comes from the kernel, not the area)
    strip = np.random.default_rng(9).random((40, 4000))
    out = simulate.weather(strip, 2.0, 0.875)
    assert out.shape == strip.shape and abs(out.mean() - strip.mean()) < 1e-6


def test_large_kernel_warns():
    img = np.random.default_rng(10).random((24, 24))
    with pytest.warns(UserWarning, match="pixel angle"):
        simulate.weather(img, 2.0, 0.9, pixel_angle=0.002)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate.weather(img, 2.0, 0.9)  # the default never warns


def test_weather_eigenvalues_are_the_operator_of_weather():
    from scipy import fft as sfft

    img = np.random.default_rng(13).random((256, 320))  # split (coarse factor 2)
    lam = simulate.weather_eigenvalues(2.0, 0.875, img.shape, precision="double")
    out = simulate.weather(img, 2.0, 0.875, precision="double")
    spec = sfft.dctn(img, type=2, norm="ortho") * lam
    np.testing.assert_allclose(sfft.idctn(spec, type=2, norm="ortho"), out, atol=1e-12)
    small = simulate.weather_eigenvalues(2.0, 0.9, (40, 50), pixel_angle=0.02)
    k = simulate.weather_kernel(2.0, 0.9, pixel_angle=0.02)
    np.testing.assert_allclose(small, simulate.dct_eigenvalues(k, (40, 50)), atol=1e-6)
    with pytest.raises(VeilError, match="shape"):
        simulate.weather_eigenvalues(2.0, 0.9, (40,))
