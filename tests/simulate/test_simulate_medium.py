"""Tests for veil.simulate.medium and veil.simulate.single_scattering (SPEC §5, §5.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from veil import VeilError, apsf, data, media, simulate

PA = 0.02  # radians per pixel: small kernels, so the tests stay fast
FOG = media.Medium(beta=(0.08, 0.08, 0.08), q=0.875, ambient=(0.7, 0.75, 0.8),
                   illumination=(0.8, 0.8, 0.8), pixel_angle=PA)


def _rng_image(shape, seed=0):
    return np.random.default_rng(seed).random(shape)


@given(seed=st.integers(0, 2**16), zmax=st.floats(0.0, 1e4))
@settings(max_examples=10, deadline=None)
def test_zero_extinction_returns_the_input(seed, zmax):
    img = _rng_image((20, 24, 3), seed)
    depth = np.random.default_rng(seed + 1).random((20, 24)) * zmax
    clear = media.Medium(beta=(0.0, 0.0, 0.0), q=0.9, pixel_angle=PA)
    np.testing.assert_allclose(simulate.medium(img, clear, depth), img, atol=1e-12)


def test_zero_extinction_uint8_roundtrip():
    img = (np.random.default_rng(3).random((16, 16, 3)) * 255).astype(np.uint8)
    out = simulate.medium(img, media.Medium(beta=0.0, pixel_angle=PA), 5.0)
    assert out.dtype == np.uint8 and np.array_equal(out, img)


@pytest.mark.parametrize("bad", [np.inf, np.nan])
def test_infinite_depth_gives_the_veil_radiance(bad):
    # the sky through the medium: the horizon radiance, lit as the scene is (ι L∞)
    img = _rng_image((18, 22, 3))
    sky = np.multiply(FOG.ambient, FOG.illumination)
    np.testing.assert_allclose(media.veil_radiance(np.array(FOG.ambient),
                                                   np.array(FOG.illumination)), sky)
    out = simulate.medium(img, FOG, np.full((18, 22), bad))
    np.testing.assert_allclose(out, np.broadcast_to(sky, img.shape), atol=1e-12)
    np.testing.assert_allclose(simulate.medium(img, FOG, np.inf),
                               np.broadcast_to(sky, img.shape), atol=1e-12)
    lit = FOG.replace(illumination=(1.0, 1.0, 1.0))  # every preset: the ambient itself
    np.testing.assert_allclose(simulate.medium(img, lit, np.inf),
                               np.broadcast_to(FOG.ambient, img.shape), atol=1e-12)


@given(seed=st.integers(0, 2**16))
@settings(max_examples=5, deadline=None)
def test_a_scene_as_bright_as_the_ambient_is_invisible(seed):
    # f = L everywhere (the scene as bright as the horizon, both lit at ι): the direct, veil
    # and glow terms cancel exactly, for any depth map, and the image is ι L.
    rng = np.random.default_rng(seed)
    depth = rng.random((24, 20)) * 40.0
    depth[rng.random((24, 20)) < 0.1] = np.inf
    f = np.broadcast_to(np.asarray(FOG.ambient), (24, 20, 3))
    out = simulate.medium(f, FOG, depth, layers=4)
    lit = np.multiply(FOG.ambient, FOG.illumination)
    np.testing.assert_allclose(out, np.broadcast_to(lit, f.shape), atol=1e-5)


def test_far_field_tends_to_the_ambient_and_near_field_to_the_scene():
    img = _rng_image((24, 24, 3), 5)
    near = simulate.medium(img, FOG, 1e-3)
    np.testing.assert_allclose(near, 0.8 * img, atol=1e-3)  # only the illumination
    far = simulate.medium(img, FOG, 400.0)  # T = 32: the veil's radiance ι L∞
    assert np.abs(far - np.multiply(FOG.ambient, FOG.illumination)).max() < 0.05


def test_open_ocean_water_loses_red_first():
    white = np.ones((24, 24, 3))
    m = media.water("II", pixel_angle=PA, ambient=(0.0, 0.0, 0.0))
    r, g, b = simulate.medium(white, m, 8.0).mean(axis=(0, 1))
    assert r < g < b
    # and the detail (direct signal) is attenuated in the same order
    tex = _rng_image((24, 24, 3), 2)
    out = simulate.medium(tex, m, 8.0) - simulate.medium(np.full_like(tex, tex.mean()), m, 8.0)
    sd = out.std(axis=(0, 1))
    assert sd[0] < sd[1] < sd[2]
    coastal = media.water("9C", pixel_angle=PA, ambient=(0.0, 0.0, 0.0))
    r, g, b = simulate.medium(white, coastal, 3.0).mean(axis=(0, 1))
    assert b < g < r


def _reference(img, z, med):
    """Per-pixel reference: every distinct distance spreads with its own kernel, and every
    pixel has its own surface weights (exact T and incidence, veil._surface), the glow
    normalized to the receiving pixel's weight as in simulate.medium."""
    from veil import _surface

    ill, amb, beta = (np.asarray(v) for v in (med.illumination, med.ambient, med.beta))
    amb = media.veil_radiance(amb, ill)
    h, w = z.shape
    mu = _surface.incidence_cosine(z, (1 / med.pixel_angle,) * 2, ((w - 1) / 2, (h - 1) / 2))
    T = z * beta[0]  # grey medium: one kernel per distance
    so = np.empty_like(z)
    sd = np.empty_like(z)
    for i in np.ndindex(z.shape):
        o, d = _surface.surface_weights(np.array(T[i]), med.q, float(mu[i]))
        so[i], sd[i] = o, d
    num = np.zeros_like(img)
    den = np.zeros_like(z)
    for v in np.unique(z):
        Tk, qk = apsf.glow_shape_point(float(beta[0] * v), med.q)
        k = apsf.kernel(Tk, qk, pixel_angle=med.pixel_angle)
        m = (z == v)
        num += simulate.convolve(np.where(m[..., None], so[..., None] * ill * img, 0.0), k,
                                 method="fft", precision="double")
        den += simulate.convolve(np.where(m, sd, 0.0), k, method="fft", precision="double")
    glow = sd[..., None] * (num / den[..., None] - amb)
    t = np.exp(-z[..., None] * beta)
    return ill * t * img + amb * (1 - t) + glow


def test_layers_against_per_pixel_reference():
    # 40x40, a ramp of 20 distances (5 to 40 m) with a near object (5 m) in front.
    img = _rng_image((40, 40, 3), 7)
    z = np.repeat(np.linspace(5.0, 40.0, 20), 2)[:, None] * np.ones((1, 40))
    z[8:20, 10:26] = 5.0
    ref = _reference(img, z, FOG)
    err = {n: np.abs(simulate.medium(img, FOG, z, layers=n) - ref) for n in (2, 4, 8, 16)}
    maxerr = {n: float(e.max()) for n, e in err.items()}
    assert maxerr[2] > maxerr[4] > maxerr[8] > maxerr[16]
    # measured (images in [0, 1]; the numbers move with the APSF calibration): max / mean
    # error 0.088 / 0.037 (2 layers), 0.025 / 0.0048 (4), 0.0053 / 0.0009 (8),
    # 0.0011 / 0.0002 (16); docs/media.md has the current table
    assert maxerr[8] < 0.02 and float(err[8].mean()) < 0.003
    assert maxerr[16] < 0.01 and float(err[16].mean()) < float(err[8].mean())
    # a single depth: one layer is the exact reference
    z1 = np.full((40, 40), 12.0)
    np.testing.assert_allclose(simulate.medium(img, FOG, z1, layers=1), _reference(img, z1, FOG),
                               atol=2e-5)


def test_glow_scale_changes_little():
    img = _rng_image((64, 64, 3), 8)
    z = data.ramp_depth((64, 64), 5.0, 30.0)
    fine = simulate.medium(img, FOG, z, glow_scale=1)
    coarse = simulate.medium(img, FOG, z, glow_scale=4)
    assert np.abs(fine - coarse).mean() < 0.01


def test_camera_ray_length():
    img = np.zeros((9, 11))
    cam = (5.0, 5.0, 5.0, 4.0)
    out = simulate.single_scattering(img, 10.0, 0.1, ambient=1.0, camera=cam, guided=False)
    # at the principal point ℓ = z; at (0, 0): ℓ = z sqrt(1 + (5/5)^2 + (4/5)^2)
    assert out[4, 5] == pytest.approx(1 - np.exp(-1.0))
    assert out[0, 0] == pytest.approx(1 - np.exp(-np.sqrt(1 + 1 + 0.64)))


def test_flat_port_magnifies_about_the_centre():
    img = _rng_image((33, 33, 3), 4)
    m = media.Medium(beta=0.0, magnification=1.333, pixel_angle=PA)
    out = simulate.medium(img, m, 2.0)
    np.testing.assert_allclose(out[16, 16], img[16, 16])
    coords = np.meshgrid(16 + (np.arange(33) - 16) / 1.333, 16 + (np.arange(33) - 16) / 1.333,
                         indexing="ij")
    ref = ndimage.map_coordinates(img[..., 0], coords, order=1, mode="nearest")
    np.testing.assert_allclose(out[..., 0], ref, atol=1e-12)


def test_misty_glass_and_lens():
    img = _rng_image((32, 32, 3), 9)
    glass = media.misty_glass(1.5, pixel_angle=PA, ambient=(0.6, 0.6, 0.6))
    a = simulate.medium(img, glass)
    b = simulate.medium(img, glass, np.full((32, 32), 3.0))  # depth plays no role
    np.testing.assert_allclose(a, b)
    assert np.abs(a - img).mean() > 0.05
    lens = media.lens(1.5, pixel_angle=PA)
    out = simulate.medium(img, lens)
    # energy conserving (reflect borders): the mean stays, the detail softens
    np.testing.assert_allclose(out.mean(axis=(0, 1)), img.mean(axis=(0, 1)), atol=1e-5)
    assert out.std() < img.std()
    glare = simulate.medium(img, media.lens(1.5, glare=0.1, pixel_angle=PA))
    np.testing.assert_allclose(glare.mean(axis=(0, 1)), img.mean(axis=(0, 1)), atol=1e-5)


def test_gray_images_and_presets_by_name():
    gray = _rng_image((20, 20))
    out = simulate.medium(gray, FOG, 10.0)
    assert out.shape == gray.shape
    out = simulate.medium(_rng_image((40, 40, 3)), "underwater", 3.0)
    assert out.shape == (40, 40, 3)


def test_bad_input_raises():
    img = _rng_image((16, 16, 3))
    with pytest.raises(VeilError, match="shape"):
        simulate.medium(img, FOG, np.ones((15, 16)))
    with pytest.raises(VeilError, match="negative"):
        simulate.medium(img, FOG, -np.ones((16, 16)))
    with pytest.raises(VeilError, match="negative"):
        simulate.medium(img, FOG, -1.0)
    with pytest.raises(VeilError, match="'fog'"):
        simulate.medium(img, "smog", 1.0)
    with pytest.raises(VeilError, match="depth is required"):
        simulate.medium(img, FOG)
    with pytest.raises(VeilError):
        simulate.medium(img, FOG, 1.0, layers=0)
    with pytest.raises(VeilError):
        simulate.medium(img, FOG, 1.0, camera=(1.0, 2.0))
    with pytest.raises(VeilError, match="channels"):
        simulate.medium(_rng_image((16, 16, 4)), FOG, 1.0)
    with pytest.raises(VeilError):
        simulate.medium(img, 42, 1.0)


def test_single_scattering_formula_and_sky():
    rng = np.random.default_rng(11)
    img = rng.random((30, 40, 3))
    z = rng.random((30, 40)) * 100.0
    z[:5] = np.inf
    out = simulate.single_scattering(img, z, 0.02, ambient=(0.9, 0.9, 0.95), guided=False)
    t = np.exp(-0.02 * z)[..., None]
    np.testing.assert_allclose(out, img * t + np.array([0.9, 0.9, 0.95]) * (1 - t))
    guided = simulate.single_scattering(img, z, 0.02, ambient=0.9)
    assert np.abs(guided - out).mean() < 0.1
    # L estimated from the clear image's dark channel (brightest 0.1 %)
    img2 = np.full((30, 40, 3), 0.2)
    img2[:8, :8] = (0.9, 0.85, 0.8)
    est = simulate.single_scattering(img2, np.full((30, 40), np.inf), 0.01, patch=3)
    np.testing.assert_allclose(est, np.broadcast_to((0.9, 0.85, 0.8), img2.shape))
    with pytest.raises(VeilError):
        simulate.single_scattering(img, z, -0.1)
    with pytest.raises(VeilError):
        simulate.single_scattering(img, z[:-1], 0.01)


def test_medium_default_pixel_angle_is_fov_over_width():
    img = np.random.default_rng(11).random((30, 48, 3))
    depth = np.linspace(5.0, 60.0, 30 * 48).reshape(30, 48)
    fog = media.preset("fog", visibility=60.0)
    explicit = fog.replace(pixel_angle=media.default_pixel_angle(48))
    np.testing.assert_array_equal(simulate.medium(img, fog, depth, layers=3),
                                  simulate.medium(img, explicit, depth, layers=3))


@pytest.mark.parametrize("name", sorted(n for n, m in media.PRESETS.items()
                                        if m.thickness is None and m.magnification == 1.0))
def test_depth_zero_returns_the_input_and_infinite_depth_the_ambient(name):
    img = np.random.default_rng(12).random((20, 24, 3))
    med = media.PRESETS[name]
    np.testing.assert_array_equal(simulate.medium(img, med, 0.0), img)
    far = simulate.medium(img, med, 1e7)  # beta * depth -> infinity
    np.testing.assert_allclose(far, np.broadcast_to(med.ambient, img.shape), atol=1e-9)
