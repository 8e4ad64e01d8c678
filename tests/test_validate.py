"""Input validation helpers (SPEC §0): every bad input is a VeilError naming the argument."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from veil import VeilError
from veil._validate import (
    as_float_image,
    channels_last,
    check_channels_last,
    check_choice,
    check_int,
    check_orders,
    check_scalar,
    from_float,
    looks_channel_first,
    restore_dtype,
)


def test_veilerror_is_valueerror():
    assert issubclass(VeilError, ValueError)


@pytest.mark.parametrize(
    ("dtype", "scale"), [(np.uint8, 255), (np.uint16, 65535), (np.int32, 2**31 - 1)]
)
def test_integer_images_scaled_to_unit_range(dtype, scale):
    img = np.array([[0, scale]], dtype=dtype)
    out = as_float_image(img)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [[0.0, 1.0]])


def test_bool_and_float_pass():
    np.testing.assert_array_equal(as_float_image(np.array([[True, False]])), [[1.0, 0.0]])
    f = np.array([[0.25, 2.0]], np.float32)
    assert as_float_image(f, dtype=np.float32) is f  # no copy when not needed


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.array([[np.nan, 1.0]]), "non-finite"),
        (np.array([[np.inf, 1.0]]), "non-finite"),
        (np.zeros((0, 3)), "empty"),
        (np.zeros(5), "dimensions"),
        (np.array([["a", "b"]]), "numeric"),
        ("image.png", "numeric"),
        (None, "numeric"),
        (np.array([[-1, 2]], np.int16), "negative"),
        (np.array([[1 + 1j]]), "numeric"),
    ],
)
def test_bad_images_rejected(bad, match):
    with pytest.raises(VeilError, match=match):
        as_float_image(bad, "img")


def test_constant_rejected_on_request():
    with pytest.raises(VeilError, match="constant"):
        as_float_image(np.ones((3, 3)), allow_constant=False)


def test_max_ndim():
    with pytest.raises(VeilError, match="2 to 3"):
        as_float_image(np.zeros((2, 2, 2, 2)), max_ndim=3)


@given(st.lists(st.integers(0, 255), min_size=1, max_size=50))
def test_uint8_round_trip(values):
    img = np.array([values], np.uint8)
    np.testing.assert_array_equal(restore_dtype(as_float_image(img), img), img)


def test_from_float_clips_and_rounds():
    out = from_float(np.array([-0.2, 0.5, 1.7]), np.uint8)
    np.testing.assert_array_equal(out, [0, 128, 255])
    assert from_float(np.array([0.5]), np.float32).dtype == np.float32


def test_check_scalar_ranges():
    assert check_scalar(0.5, "q", low=0, high=1, low_open=True, high_open=True) == 0.5
    for bad in (0.0, 1.0, float("nan"), float("inf"), "x", True, None):
        with pytest.raises(VeilError, match="q"):
            check_scalar(bad, "q", low=0, high=1, low_open=True, high_open=True)
    assert check_scalar(np.float32(2), "T", low=0) == 2.0


def test_check_int():
    assert check_int(3.0, "n") == 3
    assert check_int(np.int64(4), "n", minimum=0) == 4
    for bad in (2.5, "3", True):
        with pytest.raises(VeilError, match="integer"):
            check_int(bad, "n")
    with pytest.raises(VeilError, match="too small"):
        check_int(-1, "n", minimum=0)
    with pytest.raises(VeilError, match="too large"):
        check_int(10, "n", maximum=5)


def test_check_choice():
    assert check_choice("fft", "method", ["fft", "direct"]) == "fft"
    with pytest.raises(VeilError, match="'fft', 'direct'"):
        check_choice("gpu", "method", ["fft", "direct"])


def test_check_orders():
    assert check_orders((3, 2)) == [(3, 2)]
    assert check_orders([(3, 2), [1, 0]]) == [(3, 2), (1, 0)]
    assert check_orders(np.array([[1, 2]])) == [(1, 2)]
    for bad in ([], [(1, 2, 3)], [(-1, 2)], [(1.5, 2)], 5):
        with pytest.raises(VeilError):
            check_orders(bad)
    assert check_orders([(1.5, 2)], integer=False) == [(1.5, 2.0)]


def test_channels_last():
    a = np.zeros((3, 4, 5))
    assert channels_last(a, 0).shape == (4, 5, 3)
    assert channels_last(a, None) is a
    with pytest.raises(VeilError, match="channel_axis"):
        channels_last(a, 3)


@pytest.mark.parametrize("shape", [(3, 64, 80), (1, 16, 16), (4, 32, 40), (2, 100, 100)])
def test_channel_first_refused_naming_channel_axis(shape):
    arr = np.zeros(shape)
    assert looks_channel_first(shape)
    with pytest.raises(VeilError, match="channel_axis=0"):
        check_channels_last(arr)
    with pytest.raises(VeilError, match="channel_axis"):
        channels_last(arr, -1)
    assert channels_last(arr, 0).shape == (*shape[1:], shape[0])   # said explicitly: fine
    assert channels_last(arr, 2).shape == shape                     # "really channels last"


@pytest.mark.parametrize("shape", [(64, 80, 3), (3, 64, 4), (3, 20, 64), (5, 64, 64),
                                   (2, 15, 100), (8, 9), (3, 64, 64, 3), (4, 32, 3)])
def test_channels_last_shapes_accepted(shape):
    assert not looks_channel_first(shape)
    check_channels_last(np.zeros(shape))


def test_public_api_refuses_channel_first():
    from veil import simulate

    with pytest.raises(VeilError, match="channel_axis"):
        simulate.weather(np.zeros((3, 48, 64)), 1.0, 0.9, pixel_angle=0.05)
    out = simulate.weather(np.zeros((3, 48, 64)), 1.0, 0.9, pixel_angle=0.05, channel_axis=0)
    assert out.shape == (3, 48, 64)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int32, bool, np.float32,
                                   np.float64])
def test_as_float_image_axes_one_pass_matches_transpose(dtype):
    # the channel-first copy made during the conversion holds the same values
    rng = np.random.default_rng(0)
    raw = (rng.random((5, 7, 3)) * (1.5 if dtype is bool else 200)).astype(dtype)
    plain = as_float_image(raw, dtype=np.float32)
    moved = as_float_image(raw, dtype=np.float32, axes=(2, 0, 1))
    assert moved.flags.c_contiguous and moved.shape == (3, 5, 7)
    np.testing.assert_array_equal(moved, plain.transpose(2, 0, 1))
    with pytest.raises(VeilError, match="permutation"):
        as_float_image(raw, axes=(0, 1))


def test_check_image_channel_first_copy():
    from veil._convolution import check_image

    rng = np.random.default_rng(1)
    img = (rng.random((6, 8, 3)) * 255).astype(np.uint8)
    for axis, arr in ((-1, img), (0, np.moveaxis(img, -1, 0)), (2, img)):
        fast = check_image(arr, axis, dtype=np.float32, channel_first_copy=True)
        ref = check_image(arr, axis, dtype=np.float32)
        np.testing.assert_array_equal(fast, ref)
        assert np.moveaxis(fast, -1, 0).flags.c_contiguous
    # the same refusals as the plain path
    with pytest.raises(VeilError, match="channel-first"):
        check_image(np.zeros((3, 40, 50)), -1, channel_first_copy=True)
    with pytest.raises(VeilError, match="channel_axis"):
        check_image(np.zeros((6, 8, 3)), None, channel_first_copy=True)
    gray = rng.random((6, 8))
    np.testing.assert_array_equal(check_image(gray, -1, channel_first_copy=True), gray)
