"""Property-based fuzz of the public API: arbitrary arrays and parameters.

Every call either raises :class:`veil.VeilError` (a ``ValueError`` with a message) or
returns a finite result of the documented shape (and dtype where the function keeps it).
Any other exception, a NaN / Inf in the result or a wrong shape is a bug. Examples are few
(``max_examples``) and images tiny, so the whole file runs in well under 30 s; the
counts are in docs/reliability.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from veil import VeilError

FUZZ = settings(max_examples=12, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

DTYPES = [np.bool_, np.uint8, np.uint16, np.int16, np.int64, np.float16, np.float32,
          np.float64]

#: Floats a user might pass: ordinary values, edges, non-finite, huge and tiny.
ODD_FLOATS = st.one_of(
    st.floats(-2.0, 12.0, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1.0, 1e-300, 1e300, -1e300, float("nan"), float("inf"),
                     float("-inf")]),
)


def _elements(dtype: Any) -> st.SearchStrategy[Any]:
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        width = 16 if dtype.itemsize == 2 else 32 if dtype.itemsize == 4 else 64
        return st.floats(width=width, allow_nan=True, allow_infinity=True,
                         allow_subnormal=False)
    return hnp.from_dtype(dtype)


@st.composite
def images(draw: Any, *, min_side: int = 1, channels: bool = True) -> np.ndarray:
    """Small images of any dtype, gray or with 1-4 channels, with any values."""
    dtype = draw(st.sampled_from(DTYPES))
    shape: tuple[int, ...] = (draw(st.integers(min_side, 20)), draw(st.integers(min_side, 20)))
    if channels and draw(st.booleans()):
        shape = (*shape, draw(st.integers(1, 4)))
    fill = draw(st.sampled_from(["any", "smooth", "constant"]))
    if fill == "any":
        return draw(hnp.arrays(dtype, shape, elements=_elements(dtype)))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    base = rng.random(shape) if fill == "smooth" else np.full(shape, 0.5)
    if np.dtype(dtype).kind in "iu":
        return (base * min(np.iinfo(dtype).max, 1000)).astype(dtype)
    return base.astype(dtype)


#: Inputs that are not images at all.
NOT_IMAGES = [None, "image.png", b"bytes", 3.0, [], [[]], [1, 2, 3], np.zeros((0, 5)),
              np.zeros((2, 2, 2, 2)), np.zeros(7), np.array([["a", "b"], ["c", "d"]]),
              np.zeros((4, 4), complex), {"a": 1}]


def _check(call: Callable[[], Any], *, shape: tuple[int, ...] | None = None,
           dtype: Any = None) -> Any:
    """Run ``call``: a VeilError is fine; a result must be finite (and shaped)."""
    try:
        out = call()
    except VeilError as exc:
        assert str(exc), "VeilError without a message"
        return None
    arr = np.asarray(out)
    if arr.dtype.kind in "fc":
        assert np.all(np.isfinite(arr)), f"non-finite result {arr!r}"
    if shape is not None:
        assert arr.shape == shape, f"shape {arr.shape}, expected {shape}"
    if dtype is not None:
        assert arr.dtype == np.dtype(dtype), f"dtype {arr.dtype}, expected {dtype}"
    return out


PA = 0.05   # coarse pixels: small kernels, quick examples


@FUZZ
@given(image=images(), T=ODD_FLOATS, q=ODD_FLOATS)
def test_simulate_weather(image: np.ndarray, T: float, q: float) -> None:
    from veil import simulate

    _check(lambda: simulate.weather(image, T, q, pixel_angle=PA), shape=image.shape,
           dtype=image.dtype)


@FUZZ
@given(image=images(), T=ODD_FLOATS, q=ODD_FLOATS, threshold=ODD_FLOATS, gain=ODD_FLOATS)
def test_simulate_glow(image: np.ndarray, T: float, q: float, threshold: float,
                       gain: float) -> None:
    from veil import simulate

    _check(lambda: simulate.glow(image, T, q, threshold=threshold, gain=gain, pixel_angle=PA),
           shape=image.shape, dtype=image.dtype)


@FUZZ
@given(image=images(min_side=2), visibility=ODD_FLOATS, depth=ODD_FLOATS)
def test_simulate_medium(image: np.ndarray, visibility: float, depth: float) -> None:
    from veil import media, simulate

    try:
        med = media.preset("fog", visibility=visibility).replace(pixel_angle=PA)
    except VeilError:
        return
    _check(lambda: simulate.medium(image, med, depth, layers=2), shape=image.shape,
           dtype=image.dtype)


@FUZZ
@given(image=images(), T=ODD_FLOATS, q=ODD_FLOATS,
       method=st.sampled_from(["wiener", "tikhonov", "richardson_lucy", "bogus"]))
def test_restore_unweather(image: np.ndarray, T: float, q: float, method: str) -> None:
    from veil import restore

    _check(lambda: restore.unweather(image, T, q, pixel_angle=PA, method=method,
                                     iterations=3), shape=image.shape, dtype=image.dtype)


@FUZZ
@given(image=images(channels=False))
def test_invariants(image: np.ndarray) -> None:
    from veil import invariants

    if image.dtype.kind == "f":
        image = np.abs(image)     # negative mass: see test_invariants_of_negative_images
    _check(lambda: invariants.hu_invariants(image), shape=(7,))
    _check(lambda: invariants.central_invariant(image))
    _check(lambda: invariants.blur_invariants(image))


@FUZZ
@given(image=images(channels=False), order=st.one_of(st.integers(-2, 6), st.just(2.5)))
def test_moments(image: np.ndarray, order: Any) -> None:
    from veil import moments

    _check(lambda: moments.central_moments(image, order))
    _check(lambda: moments.geometric_moments(image, order))


@FUZZ
@given(image=images(), eta=ODD_FLOATS, sigma=ODD_FLOATS)
def test_degrade(image: np.ndarray, eta: float, sigma: float) -> None:
    from veil import degrade

    _check(lambda: degrade.contrast(image, eta, channel_axis=-1 if image.ndim == 3 else None))
    if image.ndim == 2:
        _check(lambda: degrade.gaussian_blur(image, min(abs(sigma), 3.0)
                                             if np.isfinite(sigma) else sigma))


@FUZZ
@given(image=images())
def test_io_to_gray(image: np.ndarray) -> None:
    from veil import io

    _check(lambda: io.to_gray(image), shape=image.shape[:2])


@FUZZ
@given(image=images(channels=False))
def test_matching_describe(image: np.ndarray) -> None:
    from veil import matching

    _check(lambda: matching.describe(image))


def test_invariants_of_negative_images() -> None:
    # found by test_invariants: a negative total made Hu's normalization NaN
    from veil import invariants

    _check(lambda: invariants.hu_invariants(np.array([[-1.0, 0.0], [0.0, -2.0]])))
    with pytest.raises(VeilError, match="negative total"):
        invariants.hu_invariants(np.array([[-1.0, 0.0], [0.0, -2.0]]))


def test_ragged_lists() -> None:
    from veil import invariants, io

    for fn in (io.to_gray, invariants.hu_invariants):
        with pytest.raises(VeilError, match="rectangular"):
            fn([[1, 2], [3]])


@pytest.mark.parametrize("module", ["simulate", "restore"])
def test_ragged_list_simulate_restore(module: str) -> None:
    from veil import restore, simulate

    fn = simulate.weather if module == "simulate" else restore.unweather
    with pytest.raises(VeilError):
        fn([[1, 2], [3]], 1.0, 0.9, pixel_angle=PA)


@pytest.mark.parametrize("bad", NOT_IMAGES, ids=[type(b).__name__ for b in NOT_IMAGES])
def test_non_images_raise_veil_error(bad: Any) -> None:
    from veil import invariants, io, restore, simulate

    for fn in (lambda: simulate.weather(bad, 1.0, 0.9, pixel_angle=PA),
               lambda: restore.unweather(bad, 1.0, 0.9, pixel_angle=PA),
               lambda: invariants.hu_invariants(bad),
               lambda: io.to_gray(bad)):
        with pytest.raises(VeilError):
            fn()


@FUZZ
@given(image=images(min_side=1))
def test_io_write_read_round_trip(image: np.ndarray, tmp_path_factory: Any) -> None:
    from veil import io

    folder = tmp_path_factory.mktemp("fuzz")
    for suffix in (".png", ".tif", ".jpg"):
        path = folder / f"a{suffix}"
        written = _check(lambda p=path: io.write_image(p, image, convert=True))
        if written is None:
            continue
        back = io.read_image(written)
        assert back.shape[:2] == image.shape[:2]
        if suffix == ".tif" and image.dtype in (np.uint8, np.uint16):
            np.testing.assert_array_equal(back, image.reshape(back.shape))
