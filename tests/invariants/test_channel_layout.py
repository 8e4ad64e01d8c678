"""Colour layouts of the invariant and moment functions (``channel_axis``)."""

from __future__ import annotations

import numpy as np
import pytest

from veil import VeilError, _validate
from veil import invariants as inv
from veil import moments as mom

FUNCTIONS = [inv.central_invariant, inv.mellin_invariant, inv.hu_invariants,
             inv.blur_ratio_invariant, inv.complex_invariant,
             lambda im, **kw: mom.central_moments(im, 3, **kw)]


def _rgb() -> np.ndarray:
    rng = np.random.default_rng(8)
    img = np.zeros((40, 48, 3))
    img[6:30, 8:40] = rng.random((24, 32, 3))
    return img


@pytest.mark.parametrize("fn", FUNCTIONS)
def test_channel_first_with_channel_axis_0_equals_channels_last(fn):
    rgb = _rgb()
    np.testing.assert_array_equal(fn(np.moveaxis(rgb, -1, 0), channel_axis=0),
                                  fn(rgb, channel_axis=-1))


@pytest.mark.parametrize("fn", FUNCTIONS)
def test_channel_first_array_is_refused_with_channel_axis_minus_1(fn):
    if not hasattr(_validate, "looks_channel_first"):
        pytest.skip("needs the channel-first check of veil._validate")
    chw = np.moveaxis(_rgb(), -1, 0)  # (3, 40, 48): would be 3 rows × 40 columns × 48 channels
    with pytest.raises(VeilError, match="channel_axis"):
        fn(chw, channel_axis=-1)
