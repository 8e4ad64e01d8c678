"""Tests for veil.restore.estimate_medium and the blind path of veil.restore.medium."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from veil import VeilError, data, media, restore, simulate

SKY = np.array([0.85, 0.88, 0.92])


def _psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((np.clip(np.asarray(a, float), 0, 1) - b) ** 2))


@pytest.fixture(scope="module")
def moto():
    image, depth = data.motorcycle(as_float=True, fill_invalid=True)
    return image[::6, ::6].copy(), depth[::6, ::6].copy()


def _koschmieder(img, z, visibility):
    t = np.exp(-3.912 / visibility * z)[..., None]
    return img * t + SKY * (1 - t), t[..., 0]


def test_estimate_medium_on_koschmieder_fog(moto):
    img, z = moto
    hazy, t = _koschmieder(img, z, 10.0)
    est = restore.estimate_medium(hazy)
    assert isinstance(est, restore.MediumEstimate)
    np.testing.assert_allclose(est.medium.ambient, SKY, rtol=0.05)
    assert np.corrcoef(est.transmission.ravel(), t.ravel())[0, 1] > 0.4
    assert np.mean(np.abs(est.transmission - t)) < 0.15
    assert est.transmission.shape == z.shape and est.transmission_std.shape == z.shape
    assert np.all(est.transmission_std > 0) and np.all(est.ambient_std >= 0)
    np.testing.assert_allclose(est.depth, -np.log(est.transmission))
    assert est.visibility is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.depth = None
    # with depth: Koschmieder's β, the visibility and a metric depth from haze
    metric = restore.estimate_medium(hazy, z)
    assert 5.0 < metric.visibility < 20.0
    rel = np.median(np.abs(metric.depth - z) / z)
    assert rel < 0.35
    np.testing.assert_allclose(metric.depth * metric.medium.beta[0], est.depth)


def test_estimate_medium_gray_and_uint8(moto):
    img, z = moto
    hazy, _ = _koschmieder(img, z, 10.0)
    est = restore.estimate_medium((hazy * 255).astype(np.uint8))
    np.testing.assert_allclose(est.medium.ambient, SKY, rtol=0.05)
    gray = restore.estimate_medium(hazy.mean(-1))
    assert gray.transmission.shape == z.shape and len(gray.medium.ambient) == 1


def _cases(img, z):
    yield "classical fog", _koschmieder(img, z, 15.0)[0]
    fog = media.atmosphere("fog", visibility=15.0, pixel_angle=0.012)
    yield "veil model", simulate.medium(img, fog, z)
    bd, bb, b_inf = np.array([0.33, 0.2, 0.29]), np.array([0.25, 0.18, 0.22]), np.array(
        [0.1, 0.35, 0.4])
    zz = z[..., None]
    yield "underwater", img * np.exp(-2 * bd * zz) + b_inf * (1 - np.exp(-2 * bb * zz))


def test_blind_restore_never_far_below_the_input(moto):
    img, z = moto
    for name, hazy in _cases(img, z):
        res = restore.medium(hazy)
        assert res.method == "blind", name
        # plain PSNR may drop where the medium also darkens the scene (veil's ι); the
        # gain-free comparison: the result is never much worse than the degraded input
        assert _psnr(res.image, img) > _psnr(hazy, img) - 3.0, name
    hazy = next(_cases(img, z))[1]
    assert _psnr(restore.medium(hazy).image, img) > _psnr(hazy, img) + 5.0


def test_blind_restore_holds_off_on_coloured_water(moto):
    img, z = moto
    hazy = list(_cases(img, z))[2][1]
    res = restore.medium(hazy)
    # a strongly coloured horizon radiance: the grey prior is not trusted, input returned
    np.testing.assert_allclose(res.image, hazy, atol=1e-9)


def test_blind_restore_noise_is_bounded():
    rng = np.random.default_rng(3)
    clear = ndimage.gaussian_filter(rng.random((64, 64, 3)), (2, 2, 0))
    t = np.linspace(0.02, 0.9, 64)[None, :, None]
    hazy = clear * t + 0.85 * (1 - t) + rng.normal(0, 0.01, clear.shape)
    res = restore.medium(np.clip(hazy, 0, 1))
    gain = np.std(res.image - ndimage.gaussian_filter(res.image, (2, 2, 0)))
    assert np.isfinite(res.image).all() and gain < 0.2


def test_estimate_medium_bad_input():
    img = np.random.default_rng(0).random((20, 20, 3))
    with pytest.raises(VeilError, match="patch"):
        restore.estimate_medium(img, patch=0)
    with pytest.raises(VeilError, match="patch"):
        restore.estimate_medium(img, patch="big")
    with pytest.raises(VeilError, match="omega"):
        restore.estimate_medium(img, omega=0.0)
    with pytest.raises(VeilError, match="fraction"):
        restore.estimate_medium(img, fraction=2.0)
    with pytest.raises(VeilError, match="shape"):
        restore.estimate_medium(img, np.ones((5, 5)))
    with pytest.raises(VeilError, match="negative"):
        restore.estimate_medium(img, -np.ones((20, 20)))
    with pytest.raises(VeilError):
        restore.estimate_medium(np.ones((2, 2, 2, 2)))
