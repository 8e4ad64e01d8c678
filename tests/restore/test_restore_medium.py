"""Tests for veil.restore.medium, veil.restore.dark_channel and the guided filter."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from veil import VeilError, data, media, restore, simulate
from veil._guided import _solve_symmetric3, guided_filter

PA = 0.02
FOG = media.Medium(beta=(0.08, 0.08, 0.08), q=0.875, ambient=(0.7, 0.75, 0.8),
                   illumination=(0.8, 0.8, 0.8), pixel_angle=PA)


def _psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((np.asarray(a, float) - b) ** 2))


def _guided_brute(I, p, r, eps):
    """He et al. eqs. (7)-(8) with explicit windows (clipped at the borders)."""
    h, w = p.shape
    a = np.zeros_like(p)
    b = np.zeros_like(p)
    for i in range(h):
        for j in range(w):
            # 'nearest' borders of the box filter = windows with edge-replicated pixels
            ii = np.clip(np.arange(i - r, i + r + 1), 0, h - 1)
            jj = np.clip(np.arange(j - r, j + r + 1), 0, w - 1)
            wi, wp = I[np.ix_(ii, jj)], p[np.ix_(ii, jj)]
            cov = (wi * wp).mean() - wi.mean() * wp.mean()
            a[i, j] = cov / (wi.var() + eps)
            b[i, j] = wp.mean() - a[i, j] * wi.mean()
    size = 2 * r + 1
    return (ndimage.uniform_filter(a, size, mode="nearest") * I
            + ndimage.uniform_filter(b, size, mode="nearest"))


def test_guided_filter_matches_brute_force():
    rng = np.random.default_rng(0)
    I = rng.random((14, 17))
    p = rng.random((14, 17))
    np.testing.assert_allclose(guided_filter(I, p, 2, 1e-2), _guided_brute(I, p, 2, 1e-2),
                               atol=1e-12)


def test_guided_filter_properties():
    rng = np.random.default_rng(1)
    I = rng.random((30, 30, 3))
    # a constant input stays constant; the guide itself passes (ε → 0) nearly unchanged
    np.testing.assert_allclose(guided_filter(I, np.full((30, 30), 0.3), 4, 1e-3), 0.3,
                               atol=1e-10)
    g = I[..., 0]
    assert np.abs(guided_filter(g, g, 3, 1e-8) - g).max() < 1e-4
    # edge preserving: a step guided by itself stays a step
    step = np.zeros((20, 20))
    step[:, 10:] = 1.0
    out = guided_filter(step, step, 4, 1e-4)
    assert out[:, :9].max() < 0.02 and out[:, 11:].min() > 0.98
    # subsampled (fast guided filter) stays close on smooth data
    smooth = ndimage.gaussian_filter(rng.random((64, 64)), 6)
    full = guided_filter(smooth, smooth, 8, 1e-3)
    fast = guided_filter(smooth, smooth, 8, 1e-3, subsample=2)
    assert np.abs(full - fast).max() < 0.02


@given(seed=st.integers(0, 2**16))
@settings(max_examples=10, deadline=None)
def test_solve_symmetric3_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(50, 3, 3))
    m = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(3)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(_solve_symmetric3(m, v), np.linalg.solve(m, v[..., None])[..., 0],
                               rtol=1e-8, atol=1e-10)


def _dark_prior_scene(shape=(60, 80), seed=2):
    # every 3x3 patch has a zero in some channel: the dark channel prior holds exactly
    rng = np.random.default_rng(seed)
    img = rng.random((*shape, 3)) * 0.8 + 0.1
    img[::3, ::3, 0] = 0.0
    img[1::3, 1::3, 1] = 0.0
    img[2::3, 2::3, 2] = 0.0
    return img


def test_dark_channel_inverts_constant_haze_exactly():
    clear = _dark_prior_scene()
    A = np.array([0.85, 0.9, 0.95])
    t = 0.4
    hazy = clear * t + A * (1 - t)
    out = restore.dark_channel(hazy, patch=5, omega=1.0, ambient=A, refine=False)
    np.testing.assert_allclose(out, clear, atol=1e-9)
    res = restore.dark_channel(hazy, patch=5, omega=1.0, refine=False, return_estimates=True)
    assert isinstance(res, restore.MediumRestoration) and res.method == "dark_channel"
    np.testing.assert_allclose(res.transmission, t, atol=0.06)
    assert res.dark.shape == clear.shape[:2]
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.image = None


def test_dark_channel_airlight_and_dtype():
    clear = _dark_prior_scene()
    clear[:10, :10] = (0.9, 0.92, 0.97)  # the most opaque region
    hazy = np.clip((clear * 0.7 + 0.27) * 255, 0, 255).astype(np.uint8)
    res = restore.dark_channel(hazy, return_estimates=True)
    assert res.image.dtype == np.uint8
    np.testing.assert_allclose(res.ambient, (0.9 * 0.7 + 0.27, 0.92 * 0.7 + 0.27,
                                             0.97 * 0.7 + 0.27), atol=2 / 255)
    with pytest.raises(VeilError):
        restore.dark_channel(hazy, omega=0.0)
    with pytest.raises(VeilError):
        restore.dark_channel(hazy, patch=0)


def test_restore_with_true_medium_and_depth_recovers_simulation():
    # noiseless: the inverse of the same forward model; stated bound 50 dB (measured: 57 dB
    # with 0 Richardson iterations, 97 dB with the default 1, 127 dB with 2)
    image, depth = data.motorcycle(as_float=True, fill_invalid=True)
    img = image[200:296, 300:428]
    z = depth[200:296, 300:428]
    fog = media.atmosphere("fog", visibility=10.0, pixel_angle=0.004)
    hazy = simulate.medium(img, fog, z)
    res = restore.medium(hazy, fog, z)
    assert res.method == "depth"
    assert _psnr(res.image, img) > 50.0
    assert _psnr(hazy, img) < 20.0
    np.testing.assert_allclose(res.ambient, fog.ambient)
    np.testing.assert_allclose(res.transmission, np.exp(-z[..., None] * np.array(fog.beta)))
    # without the glow inverse, the veil removal alone is much worse
    plain = restore.medium(hazy, fog, z, deconvolve=False)
    assert _psnr(plain.image, img) < _psnr(res.image, img) - 10.0


def test_restore_water_with_backscatter_and_sky():
    rng = np.random.default_rng(4)
    img = ndimage.gaussian_filter(rng.random((48, 48, 3)), (1, 1, 0))
    z = data.ramp_depth((48, 48), 1.0, 6.0)
    z[:6] = np.inf
    m = media.water("3C", backscatter=1.5, pixel_angle=PA)
    hazy = simulate.medium(img, m, z)
    res = restore.medium(hazy, m, z)
    ok = np.isfinite(z)
    assert _psnr(res.image[ok], img[ok]) > 45.0
    # the sky is returned as observed (nothing to restore there)
    np.testing.assert_allclose(res.image[~ok], hazy[~ok])


@pytest.fixture(scope="module")
def motorcycle_quarter():
    img, z = data.motorcycle(as_float=True, fill_invalid=True)
    return img[::4, ::4].copy(), z[::4, ::4].copy()


@pytest.mark.parametrize("V", [30.0, 7.5])
def test_multiple_scattering_auto_finds_single_scattering_fog(motorcycle_quarter, V):
    # Koschmieder's fog on real depth: the data carry no glow and no withheld veil, the fit
    # says so (κ = 0) and the restoration is then the exact single-scattering inverse.
    img, z = motorcycle_quarter
    sky = np.array([0.85, 0.88, 0.92])
    t = np.exp(-3.912 / V * z)[..., None]
    hazy = img * t + sky * (1 - t)
    fog = media.atmosphere("fog", visibility=V, ambient=tuple(sky), pixel_angle=0.008)
    auto = restore.medium(hazy, fog, z)
    assert auto.multiple_scattering == 0.0
    assert _psnr(auto.image, img) > 60.0
    model = restore.medium(hazy, fog, z, multiple_scattering=1.0)
    assert model.multiple_scattering == 1.0
    assert _psnr(model.image, img) < 25.0
    # κ = 0 is the closed form (I − L (1 − t)) / t, t floored at t0
    single = restore.medium(hazy, fog, z, multiple_scattering=0.0)
    t_used = single.transmission
    np.testing.assert_allclose(t_used, np.broadcast_to(t, t_used.shape), atol=1e-5)
    np.testing.assert_allclose(
        single.image, np.clip((hazy - sky * (1 - t_used)) / np.maximum(t_used, 0.05), 0, 1),
        atol=1e-12)


def test_multiple_scattering_auto_keeps_veils_model_and_bears_noise(motorcycle_quarter):
    img, z = motorcycle_quarter
    fog = media.atmosphere("fog", visibility=15.0, pixel_angle=0.008)
    hazy = simulate.medium(img, fog, z)
    auto = restore.medium(hazy, fog, z)
    assert auto.multiple_scattering == 1.0 and _psnr(auto.image, img) > 50.0
    noisy = np.clip(hazy + np.random.default_rng(0).normal(0, 0.01, hazy.shape), 0, 1)
    assert restore.medium(noisy, fog, z).multiple_scattering == 1.0
    # single-scattering fog with the same noise still reads as single scattering
    t = np.exp(-fog.beta[1] * z)[..., None]
    amb = np.asarray(fog.ambient)
    koschmieder = img * t + amb * (1 - t)
    koschmieder += np.random.default_rng(1).normal(0, 0.01, koschmieder.shape)
    assert restore.medium(np.clip(koschmieder, 0, 1), fog, z).multiple_scattering < 0.2


def test_multiple_scattering_auto_akkaynak_treibitz_water(motorcycle_quarter):
    img, z = motorcycle_quarter
    bd, bb, b_inf = np.array([0.33, 0.2, 0.29]), np.array([0.25, 0.18, 0.22]), \
        np.array([0.1, 0.35, 0.4])
    hazy = img * np.exp(-bd * z[..., None]) + b_inf * (1 - np.exp(-bb * z[..., None]))
    water = media.Medium(beta=tuple(bd), beta_backscatter=tuple(bb), q=0.9,
                         ambient=tuple(b_inf), pixel_angle=0.008, kind="water")
    res = restore.medium(hazy, water, z)
    assert res.multiple_scattering == 0.0 and _psnr(res.image, img) > 60.0


def test_opaque_pixels_fade_to_the_scene_mean_not_to_black():
    # single-scattering fog, κ = 0: where t < t0 the inverse is f t / t0 + (1 − t / t0) μ
    rng = np.random.default_rng(8)
    img = ndimage.gaussian_filter(rng.random((60, 80, 3)), (1, 1, 0))
    z = data.ramp_depth((60, 80), 2.0, 80.0)
    fog = media.atmosphere("fog", visibility=20.0, pixel_angle=PA)
    t = np.exp(-fog.beta[0] * z)[..., None]
    hazy = img * t + 0.8 * (1 - t)
    res = restore.medium(hazy, fog, z, multiple_scattering=0.0)
    full, low = t[..., 0] >= 0.05, t[..., 0] < 0.05
    assert low.mean() > 0.3
    np.testing.assert_allclose(res.image[full], img[full], atol=1e-9)
    mu = img[full].mean(axis=0)
    expected = img * t / 0.05 + (1 - t / 0.05) * mu
    np.testing.assert_allclose(res.image[low], expected[low], atol=1e-9)
    # the far field is grey-ish scene colour, not black
    deep = t[..., 0] < 0.005
    assert np.all(np.abs(res.image[deep].mean(axis=0) - mu) < 0.03)
    # μ is kept within the range the result is clipped to: a restored mean below zero (a
    # too bright ambient) adds nothing, one above the range adds at most the range's top
    from veil.restore.medium_restoration import _fill_opaque

    tt = np.concatenate([np.full((4, 8, 1), 0.5), np.full((4, 8, 1), 0.01)])
    no_sky = np.zeros((8, 8), bool)
    for level, mu in ((-0.9, 0.0), (3.0, 1.0)):
        ff = np.full((8, 8, 1), level)
        _fill_opaque(ff, tt, 0.05, no_sky, np.full((8, 8, 1), 0.5))
        np.testing.assert_allclose(ff[4:], level + (1 - 0.01 / 0.05) * mu)
        np.testing.assert_allclose(ff[:4], level)


def test_multiple_scattering_small_images_and_no_depth_keep_the_model():
    rng = np.random.default_rng(3)
    img = rng.random((40, 40, 3))
    z = data.ramp_depth((40, 40), 2.0, 20.0)
    hazy = simulate.medium(img, FOG, z)
    assert restore.medium(hazy, FOG, z).multiple_scattering == 1.0  # too few pixels
    assert restore.medium(hazy, FOG).multiple_scattering == 1.0     # the prior's path
    assert restore.medium(hazy, FOG, z, deconvolve=False).multiple_scattering == 0.0
    half = restore.medium(hazy, FOG, z, multiple_scattering=0.5)
    assert half.multiple_scattering == 0.5
    # a subnormal weight is a weight of (almost) zero, not an overflow
    tiny = restore.medium(hazy, FOG, z, multiple_scattering=5e-324)
    assert np.all(np.isfinite(tiny.image))
    np.testing.assert_allclose(tiny.image, restore.medium(hazy, FOG, z,
                                                          multiple_scattering=0.0).image,
                               atol=1e-9)
    assert restore.medium(hazy).multiple_scattering == 0.0  # blind: single scattering
    for bad in (-0.1, 2.5, np.nan, "fit"):
        with pytest.raises(VeilError, match="multiple_scattering"):
            restore.medium(hazy, FOG, z, multiple_scattering=bad)


def test_restore_misty_glass_constant_thickness():
    rng = np.random.default_rng(5)
    img = rng.random((40, 40, 3))
    glass = media.misty_glass(1.0, pixel_angle=PA)
    res = restore.medium(simulate.medium(img, glass), glass)
    assert res.method == "constant" and _psnr(res.image, img) > 50.0


def test_restore_without_depth_beats_the_input_on_fog():
    image, depth = data.motorcycle(as_float=True, fill_invalid=True)
    img = image[::4, ::4]
    z = depth[::4, ::4]
    fog = media.atmosphere("fog", visibility=15.0, pixel_angle=0.004)
    hazy = simulate.medium(img, fog, z)
    res = restore.medium(hazy, fog)
    assert res.method == "dark_channel" and res.dark is not None
    assert res.distance.shape == z.shape
    dcp = restore.dark_channel(hazy)
    assert _psnr(res.image, img) > _psnr(dcp, img)


def test_restore_errors():
    img = np.random.default_rng(6).random((20, 20, 3))
    with pytest.raises(VeilError, match="needs a medium"):
        restore.medium(img, None, 5.0)
    with pytest.raises(VeilError, match="shape"):
        restore.medium(img, FOG, np.ones((10, 20)))
    with pytest.raises(VeilError, match="negative"):
        restore.medium(img, FOG, -np.ones((20, 20)))
    with pytest.raises(VeilError, match="lens"):
        restore.medium(img, media.lens(1.0))
    with pytest.raises(VeilError):
        restore.medium(img, FOG, 5.0, t0=0.0)
    with pytest.raises(VeilError):
        restore.medium(img, FOG, 5.0, ambient="guess")
    with pytest.raises(VeilError, match="'fog'"):
        restore.medium(img, "smog", 5.0)


def test_cli_simulate_and_restore_medium(tmp_path):
    import imageio.v3 as iio

    from veil.cli import main

    rng = np.random.default_rng(7)
    img = (ndimage.gaussian_filter(rng.random((40, 48, 3)), (1, 1, 0)) * 255).astype(np.uint8)
    src, fog, out = tmp_path / "in.png", tmp_path / "fog.png", tmp_path / "out.png"
    iio.imwrite(src, img)
    depth = data.ramp_depth((40, 48), 2.0, 8.0)
    np.save(tmp_path / "d.npy", depth)
    common = ["--medium", "fog", "--visibility", "10", "--depth", str(tmp_path / "d.npy"),
              "--pixel-angle", "0.02"]
    assert main(["simulate", "medium", str(src), str(fog), *common]) == 0
    foggy = iio.imread(fog)
    expected = simulate.medium(img, media.preset("fog", visibility=10.0).replace(
        pixel_angle=0.02), depth)
    assert np.abs(foggy.astype(int) - expected.astype(int)).max() <= 1
    assert main(["simulate", "medium", str(src), str(fog), *common]) != 0  # no --overwrite
    assert main(["restore", str(fog), str(out), *common]) == 0
    restored = iio.imread(out).astype(float) / 255
    assert _psnr(restored, img / 255.0) > _psnr(foggy / 255.0, img / 255.0) + 5
    assert main(["restore", str(fog), str(out), *common, "--multiple-scattering", "0",
                 "--overwrite"]) == 0
    single = iio.imread(out).astype(float) / 255
    assert _psnr(single, img / 255.0) < _psnr(restored, img / 255.0) - 3
    assert main(["restore", str(fog), str(out), *common, "--multiple-scattering", "lots",
                 "--overwrite"]) != 0
    assert main(["restore", str(fog), str(out), "--dark-channel", "--overwrite"]) == 0
    assert main(["simulate", "medium", str(src), str(tmp_path / "x.png"), "--medium",
                 "smog", "--depth", "3"]) != 0
