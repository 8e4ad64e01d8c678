"""Image files: native dtypes, atomic writes, no silent overwrite, clear errors."""

import os

import numpy as np
import pytest

from veil import VeilError
from veil.io import read_image, to_gray, write_image


@pytest.mark.parametrize(
    ("suffix", "dtype", "shape"),
    [
        (".png", np.uint8, (8, 9)),
        (".png", np.uint8, (8, 9, 3)),
        (".png", np.uint16, (8, 9)),
        (".tif", np.uint16, (8, 9, 3)),
        (".tif", np.float32, (8, 9)),
        (".npy", np.float64, (8, 9, 3)),
        (".bmp", np.uint8, (8, 9, 3)),
    ],
)
def test_round_trip_lossless(tmp_path, suffix, dtype, shape):
    rng = np.random.default_rng(0)
    if np.dtype(dtype).kind == "f":
        img = rng.random(shape).astype(dtype)
    else:
        img = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    path = tmp_path / f"a{suffix}"
    write_image(path, img)
    back = read_image(path)
    assert back.dtype == img.dtype
    np.testing.assert_array_equal(back, img)


def test_no_overwrite_without_flag(tmp_path):
    path = tmp_path / "a.png"
    write_image(path, np.zeros((4, 4), np.uint8))
    with pytest.raises(VeilError, match="already exists"):
        write_image(path, np.ones((4, 4), np.uint8))
    np.testing.assert_array_equal(read_image(path), 0)
    write_image(path, np.ones((4, 4), np.uint8), overwrite=True)
    np.testing.assert_array_equal(read_image(path), 1)


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(VeilError, match="8-bit"):
        write_image(tmp_path / "a.png", np.zeros((4, 4), np.float64))
    assert os.listdir(tmp_path) == []


def test_rejects_nonfinite_and_unknown_suffix(tmp_path):
    with pytest.raises(VeilError, match="non-finite"):
        write_image(tmp_path / "a.npy", np.full((2, 2), np.nan))
    with pytest.raises(VeilError, match="suffix"):
        write_image(tmp_path / "a.xyz", np.zeros((2, 2), np.uint8))


def test_read_errors(tmp_path):
    with pytest.raises(VeilError, match="no such file"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(VeilError, match="folder"):
        read_image(tmp_path)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(VeilError, match="not a readable image"):
        read_image(bad)
    big = tmp_path / "big.png"
    write_image(big, np.zeros((20, 20), np.uint8))
    with pytest.raises(VeilError, match="max_pixels"):
        read_image(big, max_pixels=100)


def test_gray_conversion():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 1] = 255
    np.testing.assert_allclose(to_gray(rgb), 0.7154)
    rgba = np.concatenate([rgb, np.zeros((2, 2, 1), np.uint8)], axis=-1)
    np.testing.assert_allclose(to_gray(rgba), 0.7154)
    with pytest.raises(VeilError, match="channels"):
        to_gray(np.zeros((2, 2, 5)))


def test_read_as_gray(tmp_path):
    path = tmp_path / "c.png"
    write_image(path, np.full((3, 3, 3), 255, np.uint8))
    np.testing.assert_allclose(read_image(path, as_gray=True), 1.0)
