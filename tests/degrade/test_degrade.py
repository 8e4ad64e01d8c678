"""Each degradation does what it says (SPEC §2–§3): exact where it can be, cross-checked."""

from __future__ import annotations

import math

import numpy as np
import pytest
import skimage.transform
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage, signal

from veil import VeilError, degrade


def blob(h: int = 40, w: int = 48, *, cx: float | None = None, cy: float | None = None,
         s: float = 4.0) -> np.ndarray:
    """A smooth, asymmetric object well inside a zero background."""
    y, x = np.mgrid[0:h, 0:w] + 0.5
    cx = w / 2 if cx is None else cx
    cy = h / 2 if cy is None else cy
    g = np.exp(-(((x - cx) / s) ** 2 + ((y - cy) / (0.7 * s)) ** 2) / 2)
    g += 0.5 * np.exp(-(((x - cx - 1.5 * s) / s) ** 2 + ((y - cy + s) / s) ** 2) / 2)
    g[g < 1e-6] = 0.0
    return g


def centroid(a: np.ndarray) -> np.ndarray:
    y, x = np.indices(a.shape) + 0.5
    return np.array([(a * y).sum(), (a * x).sum()]) / a.sum()


def central(a: np.ndarray, p: int, q: int) -> float:
    y, x = np.indices(a.shape) + 0.5
    cy, cx = centroid(a)
    return float(((x - cx) ** p * (y - cy) ** q * a).sum())


@pytest.fixture(scope="module")
def photo() -> np.ndarray:
    import skimage.data

    return skimage.data.camera()[::8, ::8] / 255.0


# --- contrast ---------------------------------------------------------------------------------
def test_contrast_is_a_gain(photo):
    np.testing.assert_array_equal(degrade.contrast(photo, 2.5), 2.5 * photo)


@pytest.mark.parametrize("eta", [0, -1, np.inf, np.nan])
def test_contrast_rejects_bad_gain(eta):
    with pytest.raises(VeilError, match="eta"):
        degrade.contrast(np.ones((3, 3)), eta)


def test_uint8_keeps_dtype_and_saturates():
    img = np.full((4, 4), 200, np.uint8)
    out = degrade.contrast(img, 2.0)
    assert out.dtype == np.uint8 and out.max() == 255


# --- embed ------------------------------------------------------------------------------------
def test_embed_pad_and_shape(photo):
    e = degrade.embed(photo, pad=3)
    assert e.shape == (photo.shape[0] + 6, photo.shape[1] + 6)
    np.testing.assert_array_equal(e[3:-3, 3:-3], photo)
    assert e.sum() == pytest.approx(photo.sum())
    c = degrade.embed(photo, shape=(100, 90))
    assert c.shape == (100, 90) and c.sum() == pytest.approx(photo.sum())
    with pytest.raises(VeilError, match="smaller"):
        degrade.embed(photo, shape=(10, 10))
    with pytest.raises(VeilError, match="not both"):
        degrade.embed(photo, 2, shape=(100, 100))


@pytest.mark.parametrize("angle", [0.3, 0.785, 2.0, -1.1])
def test_default_embed_survives_any_rotation(photo, angle):
    e = degrade.embed(photo)
    r = degrade.rotate(e, angle, pad=0)
    assert r.shape == e.shape
    # nothing reached the border: no mass lost to the frame
    assert np.all(r[[0, -1], :] == 0) and np.all(r[:, [0, -1]] == 0)
    # bilinear resampling of the sharp frame edge costs a few 1e-3 of the mass, no more
    assert r.sum() / e.sum() == pytest.approx(1.0, abs=5e-3)


# --- translation ------------------------------------------------------------------------------
def test_integer_translation_is_exact(photo):
    e = degrade.embed(photo, pad=10)
    t = degrade.translate(e, 3, -7)
    assert t.shape == e.shape  # the zero margin was enough: no padding
    np.testing.assert_array_equal(t[13:13 + photo.shape[0], 3:3 + photo.shape[1]], photo)


def test_translation_auto_pads_on_the_side_it_moves_to(photo):
    t = degrade.translate(photo, 5, -2)
    assert t.shape == (photo.shape[0] + 5, photo.shape[1] + 2)
    assert t.sum() == pytest.approx(photo.sum())


@settings(max_examples=25, deadline=None)
@given(st.floats(-6, 6), st.floats(-6, 6))
def test_translation_shifts_the_centroid_exactly(dy, dx):
    f = blob(64, 64, s=3.0)
    g = degrade.translate(f, dy, dx, pad=0)
    np.testing.assert_allclose(centroid(g) - centroid(f), [dy, dx], atol=1e-9)
    assert g.sum() == pytest.approx(f.sum(), rel=1e-12)


def test_pad_zero_loses_what_leaves_the_frame():
    f = np.ones((4, 4))
    assert degrade.translate(f, 0, 2, pad=0).sum() == 8.0


# --- rotation ---------------------------------------------------------------------------------
def test_rotation_matches_skimage(photo):
    e = degrade.embed(photo)
    ours = degrade.rotate(e, 0.7, pad=0)
    ref = skimage.transform.rotate(e, np.degrees(0.7), order=1, mode="constant")
    np.testing.assert_allclose(ours, ref, atol=1e-10)


def test_quarter_turn_is_rot90():
    f = blob(32, 32)
    np.testing.assert_allclose(degrade.rotate(f, math.pi / 2, pad=0), np.rot90(f), atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(st.floats(-math.pi, math.pi))
def test_rotation_preserves_mass_and_second_moment_trace(angle):
    f = blob(48, 48)
    g = degrade.rotate(f, angle)
    assert g.sum() == pytest.approx(f.sum(), rel=2e-3)
    # μ20 + μ02 is rotation invariant (per unit mass)
    tr_f = (central(f, 2, 0) + central(f, 0, 2)) / f.sum()
    tr_g = (central(g, 2, 0) + central(g, 0, 2)) / g.sum()
    assert tr_g == pytest.approx(tr_f, rel=0.03)


def test_rotation_auto_pad_keeps_everything(photo):
    g = degrade.rotate(photo, 0.6)
    assert g.shape[0] > photo.shape[0]
    assert g.sum() / photo.sum() == pytest.approx(1.0, abs=5e-3)
    assert np.all(g[[0, -1], :] == 0) and np.all(g[:, [0, -1]] == 0)


# --- scaling ----------------------------------------------------------------------------------
@pytest.mark.parametrize("r", [0.6, 0.8, 1.25, 1.6])
def test_scaling_multiplies_mass_and_moments(r):
    f = blob(64, 64, s=5.0)
    g = degrade.scale(f, r)
    assert g.sum() / f.sum() == pytest.approx(r**2, rel=0.02)
    # centre of the frame is the fixed point, so the centroid scales about it
    c0 = np.array(f.shape) / 2
    np.testing.assert_allclose(centroid(g) - np.array(g.shape) / 2,
                               r * (centroid(f) - c0), atol=0.05 * r)
    # μ_pq → r^(p+q+2) μ_pq (SPEC §2); anti-aliasing adds a little variance when shrinking
    assert central(g, 2, 0) / central(f, 2, 0) == pytest.approx(r**4, rel=0.08)
    m = degrade.scale(f, r, preserve_mass=True)
    assert m.sum() == pytest.approx(f.sum(), rel=0.02)


def test_scaling_about_the_origin_scales_the_centroid():
    f = blob(40, 40, cx=12, cy=10, s=3.0)
    g = degrade.scale(f, 1.5, center="origin")
    np.testing.assert_allclose(centroid(g), 1.5 * centroid(f), rtol=5e-3)
    assert g.shape[0] >= f.shape[0]


@pytest.mark.parametrize(("r", "t"), [(1.5, 1.0), (0.7, 1.3)])
def test_anisotropic_scaling_moments(r, t):
    f = blob(64, 64, s=5.0)
    g = degrade.anisotropic_scale(f, r, t)
    assert g.sum() / f.sum() == pytest.approx(r * t, rel=0.02)
    # μ_pq → r^(p+1) t^(q+1) μ_pq
    assert central(g, 2, 0) / central(f, 2, 0) == pytest.approx(r**3 * t, rel=0.1)
    assert central(g, 0, 2) / central(f, 0, 2) == pytest.approx(r * t**3, rel=0.1)


def test_stretch_preserves_area():
    f = blob(64, 64, s=5.0)
    g = degrade.stretch(f, 1.4)
    assert g.sum() == pytest.approx(f.sum(), rel=0.01)
    assert central(g, 2, 0) / central(f, 2, 0) == pytest.approx(1.4**2, rel=0.05)


def test_scale_validation():
    with pytest.raises(VeilError, match="r="):
        degrade.scale(np.ones((4, 4)), 0.0)
    with pytest.raises(VeilError, match="center"):
        degrade.scale(np.ones((4, 4)), 2.0, center="middle")
    with pytest.raises(VeilError, match="pad"):
        degrade.rotate(np.ones((4, 4)), 1.0, pad="big")
    with pytest.raises(VeilError, match="order"):
        degrade.rotate(np.ones((4, 4)), 1.0, order=7)


# --- blur -------------------------------------------------------------------------------------
def test_gaussian_blur_variance_and_mass():
    f = np.zeros((41, 41))
    f[20, 20] = 1.0
    g = degrade.gaussian_blur(f, 2.0)
    assert g.sum() == pytest.approx(1.0, abs=1e-12)
    assert central(g, 2, 0) == pytest.approx(4.0, rel=1e-3)
    np.testing.assert_allclose(g, ndimage.gaussian_filter(f, 2.0, mode="constant"),
                               atol=1e-15)


def test_gaussian_blur_auto_pads(photo):
    g = degrade.gaussian_blur(photo, 2.0)
    assert g.shape[0] == photo.shape[0] + 2 * 9  # the kernel's reach 4σ, plus one
    assert g.sum() == pytest.approx(photo.sum(), rel=1e-12)


@pytest.mark.parametrize("radius", [0.7, 1.0, 2.5, 6.0])
def test_pillbox_kernel(radius):
    k = degrade.pillbox_kernel(radius)
    assert k.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(k, k.T, atol=1e-15)           # h(x, y) = h(y, x)
    np.testing.assert_allclose(k, k[::-1, ::-1], atol=1e-15)  # h(x, y) = h(−x, −y)
    np.testing.assert_allclose(k, k[::-1], atol=1e-15)
    if radius >= 2.5:  # a uniform disk has E[x²] = R²/4 (pixel effects shrink with R)
        x = np.indices(k.shape)[1] - k.shape[0] // 2
        assert (k * x**2).sum() == pytest.approx(radius**2 / 4, rel=0.05)


def test_pillbox_area_is_integrated():
    k = degrade.pillbox_kernel(3.0, oversample=200)
    raw = k * np.pi * 9  # un-normalize: the covered area per pixel
    assert raw[3, 3] == pytest.approx(1.0, rel=1e-3)
    assert 0 < raw[3, 0] < 1  # partially covered edge pixel


def test_pillbox_blur_mass(photo):
    g = degrade.pillbox_blur(photo, 3.0)
    assert g.sum() == pytest.approx(photo.sum(), rel=1e-10)


def test_kernel_blur_matches_full_convolution():
    rng = np.random.default_rng(0)
    f = rng.random((12, 10))
    k = rng.random((5, 3))
    g = degrade.blur(f, k)
    np.testing.assert_allclose(g, signal.convolve2d(f, k, mode="full"), atol=1e-12)
    with pytest.raises(VeilError, match="odd"):
        degrade.blur(f, np.ones((2, 2)))


# --- noise ------------------------------------------------------------------------------------
def test_noise_is_seeded_and_has_the_right_sigma():
    f = np.zeros((200, 200))
    a = degrade.add_noise(f, 0.05, seed=3)
    b = degrade.add_noise(f, 0.05, seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.std() == pytest.approx(0.05, rel=0.03)
    assert not np.array_equal(a, degrade.add_noise(f, 0.05, seed=4))


def test_noise_snr():
    f = np.full((300, 300), 0.5)
    g = degrade.add_noise(f, snr_db=20.0, seed=1)
    snr = 10 * np.log10(np.mean(f**2) / np.var(g - f))
    assert snr == pytest.approx(20.0, abs=0.2)
    with pytest.raises(VeilError, match="exactly one"):
        degrade.add_noise(f)
    with pytest.raises(VeilError, match="exactly one"):
        degrade.add_noise(f, 0.1, snr_db=3)
    with pytest.raises(VeilError, match="non-zero"):
        degrade.add_noise(np.zeros((3, 3)), snr_db=10)
    assert degrade.add_noise(f, 1.0, seed=0, clip=True).min() >= 0


# --- colour, composition, validation ---------------------------------------------------------
def test_colour_is_per_channel(photo):
    rgb = np.stack([photo, 0.5 * photo, photo**2], axis=-1)
    out = degrade.rotate(rgb, 0.4, channel_axis=-1)
    for c in range(3):
        np.testing.assert_allclose(out[..., c], degrade.rotate(rgb[..., c], 0.4, pad=(
            (out.shape[0] - photo.shape[0]) // 2)), atol=1e-12)
    chw = np.moveaxis(rgb, -1, 0)  # channels first: same result, same layout
    np.testing.assert_array_equal(degrade.rotate(chw, 0.4, channel_axis=0),
                                  np.moveaxis(out, -1, 0))
    with pytest.raises(VeilError, match="dimensions"):
        degrade.contrast(rgb, 2.0)


def test_compose_equals_sequence_and_is_reproducible(photo):
    steps = [("contrast", {"eta": 2.0}), (degrade.gaussian_blur, {"sigma": 1.0}),
             degrade.Degradation("rotate", {"angle": 0.2}), ("add_noise", {"sigma": 0.01})]
    a = degrade.compose(photo, steps, seed=5)
    b = degrade.compose(photo, steps, seed=5)
    np.testing.assert_array_equal(a, b)
    manual = degrade.rotate(degrade.gaussian_blur(degrade.contrast(photo, 2.0), 1.0), 0.2)
    assert a.shape == manual.shape
    assert (a - manual).std() == pytest.approx(0.01, rel=0.1)


def test_degradation_spec_validation():
    with pytest.raises(VeilError, match="kind"):
        degrade.Degradation("melt")
    with pytest.raises(VeilError, match="no parameter"):
        degrade.Degradation("rotate", {"degrees": 3})
    with pytest.raises(VeilError, match="steps"):
        degrade.compose(np.ones((3, 3)), [("rotate",)])
    with pytest.raises(VeilError, match="steps"):
        degrade.compose(np.ones((3, 3)), degrade.Degradation("contrast", {"eta": 2}))


@pytest.mark.parametrize("bad", [np.full((3, 3), np.nan), np.ones((0, 3)), "image", None])
def test_bad_images_are_rejected(bad):
    with pytest.raises(VeilError):
        degrade.rotate(bad, 0.1)


def test_channel_first_array_is_refused_with_the_default_axis(photo):
    from veil import _validate

    if not hasattr(_validate, "looks_channel_first"):
        pytest.skip("needs the channel-first check of veil._validate")
    chw = np.stack([photo, 0.5 * photo, photo**2])  # (3, H, W)
    with pytest.raises(VeilError, match="channel_axis"):
        degrade.contrast(chw, 2.0, channel_axis=-1)
    assert degrade.contrast(chw, 2.0, channel_axis=0).shape == chw.shape
