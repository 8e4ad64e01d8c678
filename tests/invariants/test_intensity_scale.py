"""Invariants and moments at extreme intensity scales (1e-300 .. 1e300).

Every ratio invariant is exactly unchanged by a contrast change, so it must come out the same
(to the conditioning of the image, ~1e-11 here) however large or small the intensities are.
Quantities that do depend on the intensity (raw moments, Hu, unnormalized C) must scale by the
known power of it, and under/overflow only where the true value leaves the float64 range.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from veil import invariants as inv
from veil import moments as mom
from veil.invariants._kernels import HU_INTENSITY_DEGREE

SETTINGS = settings(max_examples=20, deadline=None)


def _image(seed: int = 0) -> np.ndarray:
    img = np.zeros((28, 32))
    img[4:21, 6:27] = 0.1 + 0.9 * np.random.default_rng(seed).random((17, 21))
    return img


G = _image()
RATIO_FAMILIES = [
    ("mellin", inv.mellin_invariant),
    ("central", inv.central_invariant),
    ("combined", inv.combined_invariant),
    ("complex", inv.complex_invariant),
    ("blur (C/μ00)", inv.blur_invariants),
    ("blur_ratio", inv.blur_ratio_invariant),
    ("blur_combined", inv.blur_combined_invariant),
]
REFERENCE = {name: fn(G) for name, fn in RATIO_FAMILIES}
# P and B of this image are well conditioned but not perfectly: a contrast change of 3 (not a
# power of two, so every pixel is rounded) already moves them by ~1e-12.
RTOL = 1e-10

scales = st.builds(lambda k, m: m * 10.0 ** k, st.integers(-300, 299),
                   st.floats(1.0, 9.99))


@pytest.mark.parametrize(("name", "fn"), RATIO_FAMILIES, ids=[n for n, _ in RATIO_FAMILIES])
@SETTINGS
@given(c=scales)
def test_ratio_invariants_do_not_depend_on_the_intensity_scale(name, fn, c):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / underflow / invalid along the way
        got = fn(G * c)
    np.testing.assert_allclose(got, REFERENCE[name], rtol=RTOL, atol=0, err_msg=name)


@pytest.mark.parametrize("c", [1e-300, 1e-200, 1e200, 1e300])
def test_all_invariants_at_extreme_scales(c):
    ref = inv.all_invariants(G, max_order=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Hu's values may leave the range (checked below)
        got = inv.all_invariants(G * c, max_order=5)
    for family, (orders, values) in got.items():
        np.testing.assert_array_equal(orders, ref[family][0])
        if family == "hu":
            _check_power_law(values, ref[family][1], c, HU_INTENSITY_DEGREE)
        else:
            np.testing.assert_allclose(values, ref[family][1], rtol=RTOL, equal_nan=True,
                                       err_msg=family)


def _check_power_law(got, ref, c, degree, rtol=1e-10):
    """``got == ref · c^degree`` where that is a normal float64; 0 / ±inf where it is not."""
    got, ref = np.broadcast_arrays(np.asarray(got), np.asarray(ref))
    degree = np.broadcast_to(degree, ref.shape)
    for g, r, d in zip(got.ravel(), ref.ravel(), degree.ravel()):
        if r == 0:
            assert g == 0
            continue
        log10 = math.log10(abs(r)) + d * math.log10(c)
        if -300 < log10 < 300:
            assert math.isfinite(g) and g != 0, (g, r, d, c)
            assert math.isclose(math.log10(abs(g)), log10, abs_tol=1e-9), (g, r, d, c)
            assert np.sign(g) == np.sign(r)
        elif log10 > 310:
            assert math.isinf(g) and np.sign(g) == np.sign(r)
        elif log10 < -330:
            assert g == 0


@SETTINGS
@given(c=scales)
def test_hu_follows_its_intensity_power_law(c):
    ref = inv.hu_invariants(G)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        got = inv.hu_invariants(G * c)
    _check_power_law(got, ref, c, HU_INTENSITY_DEGREE)


@pytest.mark.parametrize("c", [1e-300, 1e200])
def test_hu_at_the_scales_that_failed(c):
    # 1e200 used to give all zeros, 1e-300 NaN: φ1 (degree −1) is representable at both
    h = inv.hu_invariants(G * c)
    assert not np.isnan(h).any()
    assert math.isclose(h[0], inv.hu_invariants(G)[0] / c, rel_tol=1e-12)


@SETTINGS
@given(c=scales)
def test_unnormalized_blur_invariants_scale_with_their_degree(c):
    o = inv.DEFAULT_BLUR_ORDERS
    d = np.array([p + q for p, q in o])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        raw = inv.blur_invariants(G * c, normalize="none")
        scaled = inv.blur_invariants(G * c, normalize="scale")
    _check_power_law(raw, inv.blur_invariants(G, normalize="none"), c, 1)
    _check_power_law(scaled, inv.blur_invariants(G, normalize="scale"), c, -d / 2)


def test_central_invariant_at_1e300():
    p = inv.central_invariant(G * 1e300)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p, REFERENCE["central"], rtol=RTOL)


@pytest.mark.parametrize("fn", [mom.geometric_moments, mom.central_moments,
                                mom.complex_moments])
@pytest.mark.parametrize("normalized", [False, True])
@SETTINGS
@given(c=scales)
def test_moments_scale_linearly_with_the_intensity(fn, normalized, c):
    ref = fn(G, 4, normalized=normalized)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        got = fn(G * c, 4, normalized=normalized)
    if np.iscomplexobj(ref):
        _check_power_law(got.real, ref.real, c, 1)
        _check_power_law(got.imag, ref.imag, c, 1)
    else:
        _check_power_law(got, ref, c, 1)


@SETTINGS
@given(c=scales)
def test_mellin_transform_scales_linearly(c):
    s, v = [2.5, 3.0, 1.0], [1.0, 2.0, 4.5]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        got = mom.mellin_transform(G * c, s, v)
        got_n = mom.mellin_transform(G * c, s, v, normalized=True)
    _check_power_law(got, mom.mellin_transform(G, s, v), c, 1)
    _check_power_law(got_n, mom.mellin_transform(G, s, v, normalized=True), c, 1)


@pytest.mark.parametrize("k", [-1000, -700, -200, 0, 100, 700, 1000])
def test_power_of_two_scales_are_exact(k):
    # scaling by 2^k is exact in binary floating point, and so is veil's own rescaling: the
    # moments come out exactly 2^k times those of G, the invariants exactly equal
    Gk = np.ldexp(G, k)
    for order in (3, 6):
        np.testing.assert_array_equal(mom.central_moments(Gk, order, normalized=True),
                                      np.ldexp(mom.central_moments(G, order, normalized=True),
                                               k))
    for name, fn in RATIO_FAMILIES:
        np.testing.assert_array_equal(fn(Gk), REFERENCE[name], err_msg=name)


def test_ordinary_intensities_are_untouched():
    # the scale-safe path never runs for ordinary images: results as before, bit for bit
    from veil._moment_engine import central_pass, scale_to_unit_intensity

    for img in (G, G * 255.0, G * 1e-6, (G * 1e4)[None].repeat(2, axis=0)):
        F = np.ascontiguousarray(np.asarray(img, float).reshape((-1, *img.shape[-2:])))
        F2, e = scale_to_unit_intensity(F)
        assert F2 is F and not e.any()
        assert not central_pass(F, 4).exponent.any()


def test_batch_of_very_different_scales():
    batch = np.stack([G * 1e-300, G, G * 1e300])
    got = inv.central_invariant(batch)
    for row in got:
        np.testing.assert_allclose(row, REFERENCE["central"], rtol=RTOL)
    mu = mom.central_moments(batch, 2)
    for row, c in zip(mu, (1e-300, 1.0, 1e300)):
        np.testing.assert_allclose(row[2, 0], mom.central_moments(G, 2)[2, 0] * c,
                                   rtol=1e-12)


def test_sums_that_overflow_are_rescaled():
    # every pixel finite, but their sum is not: 1e308 over many pixels
    img = np.zeros((40, 40))
    img[5:30, 5:35] = 1e308 * (0.5 + 0.5 * np.random.default_rng(1).random((25, 30)))
    ref = inv.central_invariant(img / 1e308 * 3.0)
    np.testing.assert_allclose(inv.central_invariant(img), ref, rtol=1e-9)
    assert np.isinf(mom.central_moments(img, 2)[0, 0])  # the true mass is out of range


@pytest.mark.parametrize("c", [1e-300, 1e-150, 1e150, 1e300])
def test_signed_images_at_extreme_scales(c):
    # rows that nearly cancel: the total |f|, not the row sums, sets the scale
    rng = np.random.default_rng(3)
    img = np.zeros((30, 30))
    img[5:25, 5:25] = rng.standard_normal((20, 20))
    img[5:25, 5:25] -= img[5:25, 5:25].mean(axis=1, keepdims=True)
    img[10, 12] += 3.0  # some mass
    for name, fn in [("central", inv.central_invariant), ("mellin", inv.mellin_invariant),
                     ("blur_ratio", inv.blur_ratio_invariant)]:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got = fn(img * c)
        np.testing.assert_allclose(got, fn(img), rtol=1e-8, err_msg=name)
    ref = mom.central_moments(img, 3, normalized=True)
    got = mom.central_moments(img * c, 3, normalized=True) / c
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
