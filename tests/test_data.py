"""Tests for veil.data: the motorcycle with metric depth, synthetic depth maps, images."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data as skdata

from veil import VeilError, data


def test_motorcycle_depth_from_disparity():
    image, depth = data.motorcycle()
    _, _, disp = skdata.stereo_motorcycle()
    assert image.shape == (500, 741, 3) and image.dtype == np.uint8
    valid = np.isfinite(disp)
    # invalid disparities become infinitely far, valid ones Z = f B / (d + doffs)
    assert np.array_equal(np.isinf(depth), ~valid)
    i, j = np.argwhere(valid)[1234]
    assert depth[i, j] == pytest.approx(994.978 * 0.193001 / (disp[i, j] + 31.086))
    finite = depth[valid]
    assert 2.0 < finite.min() < 2.2 and 4.9 < finite.max() < 5.1


def test_motorcycle_fill_and_float():
    image, depth = data.motorcycle(as_float=True, fill_invalid=True)
    assert image.dtype == np.float64 and 0.0 <= image.min() and image.max() <= 1.0
    assert np.isfinite(depth).all()
    _, raw = data.motorcycle()
    ok = np.isfinite(raw)
    assert np.array_equal(depth[ok], raw[ok])
    assert depth.min() >= raw[ok].min() and depth.max() <= raw[ok].max()


def test_camera_intrinsics():
    cam = data.camera_intrinsics("motorcycle")
    assert tuple(cam) == (994.978, 994.978, 311.193, 254.877)
    with pytest.raises(VeilError):
        data.camera_intrinsics("bicycle")


def test_ramp_depth():
    d = data.ramp_depth((5, 3, 3), 2.0, 10.0)
    assert d.shape == (5, 3)
    np.testing.assert_allclose(d[:, 0], np.linspace(2, 10, 5))
    d1 = data.ramp_depth((5, 3), 1.0, 3.0, axis=1)
    np.testing.assert_allclose(d1[0], [1, 2, 3])
    with pytest.raises(VeilError):
        data.ramp_depth((5, 3), 0.0, 3.0)
    with pytest.raises(VeilError):
        data.ramp_depth((5, 3), 1.0, 3.0, axis=2)
    with pytest.raises(VeilError):
        data.ramp_depth((5,), 1.0, 3.0)


def test_ground_plane_depth_geometry():
    h = 200
    d = data.ground_plane_depth((h, 10), horizon=0.25, camera_height=2.0,
                                vertical_fov=np.deg2rad(60))
    f = (h / 2) / np.tan(np.deg2rad(30))
    assert np.isinf(d[:50]).all()
    v = (np.arange(50, h) + 0.5) - 50
    np.testing.assert_allclose(d[50:, 0], 2.0 * f / v)
    assert np.all(np.diff(d[50:, 0]) < 0)  # nearer towards the bottom
    clipped = data.ground_plane_depth((h, 10), max_depth=100.0)
    assert clipped.max() == 100.0
    with pytest.raises(VeilError):
        data.ground_plane_depth((h, 10), horizon=1.0)
    with pytest.raises(VeilError):
        data.ground_plane_depth((h, 10), camera_height=0.0)


def test_images_load_without_download():
    imgs = data.images()
    assert set(imgs) == set(data.IMAGE_NAMES)
    assert len(imgs) == 21
    assert imgs["astronaut"].shape == (512, 512, 3)
    assert imgs["camera"].ndim == 2
    with pytest.raises(VeilError, match="camera"):
        data.images(["lena"])
