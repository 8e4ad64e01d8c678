"""Tests of veil.moments: brute force, peers (scikit-image, OpenCV), exact references."""

from __future__ import annotations

import warnings
from fractions import Fraction

import cv2
import mpmath
import numpy as np
import pytest
import skimage.measure as skm
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import convolve2d
from scipy.special import comb

from veil import VeilError
from veil.moments import central_moments, complex_moments, geometric_moments, mellin_transform

SETTINGS = settings(max_examples=25, deadline=None)


def _image(seed: int, h: int, w: int, sparse: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.random((h, w))
    if sparse:
        img *= rng.random((h, w)) < 0.4
        img[rng.integers(h), rng.integers(w)] = 1.0  # never massless
    return img


def _coords(shape):
    i, j = np.indices(shape, dtype=float)
    return j + 0.5, i + 0.5


def _brute_central(img, order):
    x, y = _coords(img.shape)
    m00 = img.sum()
    X, Y = x - (x * img).sum() / m00, y - (y * img).sum() / m00
    return np.array([[(X ** p * Y ** q * img).sum() for q in range(order + 1)]
                     for p in range(order + 1)])


images = st.builds(_image, st.integers(0, 2**32 - 1), st.integers(1, 12), st.integers(1, 12),
                   st.booleans())


# ---------------------------------------------------------------- brute force and conventions

@SETTINGS
@given(images, st.integers(0, 5))
def test_geometric_matches_brute_force(img, order):
    x, y = _coords(img.shape)
    ref = np.array([[(x ** p * y ** q * img).sum() for q in range(order + 1)]
                    for p in range(order + 1)])
    np.testing.assert_allclose(geometric_moments(img, order), ref, rtol=1e-12, atol=1e-12)
    L = max(img.shape)
    d = np.add.outer(np.arange(order + 1), np.arange(order + 1))
    np.testing.assert_allclose(geometric_moments(img, order, normalized=True), ref / L ** d,
                               rtol=1e-12, atol=1e-14)


@SETTINGS
@given(images, st.integers(0, 5))
def test_central_matches_brute_force_and_skimage(img, order):
    mu = central_moments(img, order)
    scale = np.abs(img).sum() * max(img.shape) ** np.add.outer(np.arange(order + 1),
                                                               np.arange(order + 1))
    np.testing.assert_allclose(mu, _brute_central(img, order), rtol=0, atol=1e-12 * scale.max())
    # scikit-image indexes [row power, column power]: the transpose (module notes).
    ref = skm.moments_central(img, center=skm.centroid(img), order=order)
    np.testing.assert_allclose(mu, ref.T, rtol=0, atol=1e-12 * scale.max())


def test_central_matches_opencv():
    img = _image(3, 40, 55)
    mu = central_moments(img, 3)
    m = cv2.moments(img)
    for p, q in [(2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)]:
        assert mu[p, q] == pytest.approx(m[f"mu{p}{q}"], rel=1e-10)
    g = geometric_moments(img, 1)
    assert g[0, 0] == pytest.approx(m["m00"], rel=1e-12)
    # OpenCV puts pixel centres at x = j; veil at j + 0.5 (SPEC §0).
    assert g[1, 0] == pytest.approx(m["m10"] + 0.5 * m["m00"], rel=1e-12)


@SETTINGS
@given(images, st.integers(0, 4))
def test_complex_matches_brute_force(img, order):
    x, y = _coords(img.shape)
    m00 = img.sum()
    z = (x - (x * img).sum() / m00) + 1j * (y - (y * img).sum() / m00)
    ref = np.array([[(z ** p * np.conj(z) ** q * img).sum() for q in range(order + 1)]
                    for p in range(order + 1)])
    c = complex_moments(img, order)
    scale = (np.abs(z) ** (2 * order) * img).sum() + img.sum()
    np.testing.assert_allclose(c, ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(c.T, np.conj(c), rtol=0, atol=1e-12 * scale)  # c_qp = conj c_pq


def test_mellin_real_orders_and_broadcasting():
    img = _image(4, 9, 13)
    x, y = _coords(img.shape)
    s = np.array([[0.5], [-1.25], [3.0]])  # (3, 1)
    v = np.array([1.0, 2.5])               # (2,)
    out = mellin_transform(img, s, v)
    assert out.shape == (3, 2)
    ref = np.array([[(x ** (a - 1) * y ** (b - 1) * img).sum() for b in v] for a in s[:, 0]])
    np.testing.assert_allclose(out, ref, rtol=1e-12)
    L = max(img.shape)
    np.testing.assert_allclose(mellin_transform(img, s, v, normalized=True),
                               ref / L ** (s + v - 2), rtol=1e-12)
    # integer orders are geometric moments shifted by one
    assert mellin_transform(img, 4, 2) == pytest.approx(geometric_moments(img, 3)[3, 1], rel=1e-13)


def test_batch_and_channel_axis_shapes_and_values():
    rng = np.random.default_rng(5)
    batch = rng.random((2, 3, 8, 11))
    mu = central_moments(batch, 3)
    assert mu.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(mu[1, 2], central_moments(batch[1, 2], 3), rtol=1e-13, atol=1e-12)
    colour = rng.random((8, 11, 3))
    c = complex_moments(colour, 2, channel_axis=-1)
    assert c.shape == (3, 3, 3)
    np.testing.assert_allclose(c[1], complex_moments(colour[..., 1], 2), rtol=1e-13)
    g = geometric_moments(np.moveaxis(colour, -1, 0)[None], 2, channel_axis=1)
    assert g.shape == (1, 3, 3, 3)
    m = mellin_transform(colour, [1.0, 2.0], 2.0, channel_axis=2)
    assert m.shape == (3, 2)


def test_integer_and_float32_inputs():
    rng = np.random.default_rng(6)
    u8 = rng.integers(0, 256, (10, 12), dtype=np.uint8)
    np.testing.assert_allclose(central_moments(u8, 4), central_moments(u8 / 255.0, 4),
                               rtol=1e-13, atol=1e-10)
    f32 = rng.random((10, 12)).astype(np.float32)
    np.testing.assert_allclose(central_moments(f32, 4), central_moments(f32.astype(float), 4),
                               rtol=1e-13, atol=1e-10)
    assert central_moments(f32, 2).dtype == np.float64


# ---------------------------------------------------------------- exact references, high order

def test_order_18_against_exact_rationals():
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (12, 10), dtype=np.uint8)
    order = 18
    f = [[Fraction(int(v), 255) for v in row] for row in img]
    xs = [Fraction(2 * j + 1, 2) for j in range(10)]
    ys = [Fraction(2 * i + 1, 2) for i in range(12)]
    m00 = sum(sum(r) for r in f)
    xc = sum(f[i][j] * xs[j] for i in range(12) for j in range(10)) / m00
    yc = sum(f[i][j] * ys[i] for i in range(12) for j in range(10)) / m00
    X = [[(x - xc) ** p for x in xs] for p in range(order + 1)]
    Y = [[(y - yc) ** q for y in ys] for q in range(order + 1)]
    S = [[sum(f[i][j] * X[p][j] for j in range(10)) for p in range(order + 1)]
         for i in range(12)]
    Sa = [[sum(f[i][j] * abs(X[p][j]) for j in range(10)) for p in range(order + 1)]
          for i in range(12)]
    mu = central_moments(img, order)
    worst = 0.0
    for p in range(order + 1):
        for q in range(order + 1):
            exact = sum(Y[q][i] * S[i][p] for i in range(12))
            bound = sum(abs(Y[q][i]) * Sa[i][p] for i in range(12))
            worst = max(worst, float(abs(Fraction(mu[p, q]) - exact) / bound))
    # relative to Σ|X^p Y^q| f, the scale of the rounding error; SPEC asks ~1e-13 at order 16
    assert worst < 1e-13


def test_order_40_on_4096_image_no_overflow_no_precision_loss():
    rng = np.random.default_rng(8)
    img = np.zeros((4096, 4096))
    ii, jj = rng.integers(0, 4096, 300), rng.integers(0, 4096, 300)
    img[ii, jj] = rng.random(300) + 0.1
    order = 40
    mu = central_moments(img, order, normalized=True)
    px = central_moments(img, order)
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(px))
    mpmath.mp.dps = 60
    # duplicate positions keep the last write: read the values back from the array
    coords = {(int(a), int(b)) for a, b in zip(ii, jj)}
    vals = [mpmath.mpf(float(img[a, b])) for a, b in coords]
    xs = [mpmath.mpf(b) + mpmath.mpf(0.5) for a, b in coords]
    ys = [mpmath.mpf(a) + mpmath.mpf(0.5) for a, b in coords]
    m00 = mpmath.fsum(vals)
    xc = mpmath.fsum(v * x for v, x in zip(vals, xs)) / m00
    yc = mpmath.fsum(v * y for v, y in zip(vals, ys)) / m00
    for p, q in [(40, 0), (0, 40), (40, 40), (17, 23), (39, 1)]:
        terms = [v * ((x - xc) / 4096) ** p * ((y - yc) / 4096) ** q
                 for v, x, y in zip(vals, xs, ys)]
        exact = mpmath.fsum(terms)
        bound = mpmath.fsum(abs(t) for t in terms)
        assert abs(mpmath.mpf(float(mu[p, q])) - exact) / bound < 1e-13
        assert px[p, q] == pytest.approx(float(exact * mpmath.mpf(4096) ** (p + q)), rel=1e-12,
                                         abs=1e-13 * float(bound * mpmath.mpf(4096) ** (p + q)))


def test_complex_order_16_against_mpmath():
    # binomial expansion from central moments: worst case grows like 2^((p+q)/2)·eps, measured
    # far better; pin < 1e-13 of Σ r^(p+q) f (the scale of its rounding error)
    img = _image(12, 12, 12)
    c = complex_moments(img, 16)
    mpmath.mp.dps = 34
    vals = [(mpmath.mpf(float(img[i, j])), mpmath.mpf(j) + 0.5, mpmath.mpf(i) + 0.5)
            for i in range(12) for j in range(12)]
    m00 = mpmath.fsum(v for v, _, _ in vals)
    xc = mpmath.fsum(v * x for v, x, _ in vals) / m00
    yc = mpmath.fsum(v * y for v, _, y in vals) / m00
    for p, q in [(16, 16), (16, 0), (15, 14), (3, 16)]:
        terms = [v * mpmath.mpc(x - xc, y - yc) ** p * mpmath.mpc(x - xc, yc - y) ** q
                 for v, x, y in vals]
        exact = mpmath.fsum(terms)
        bound = mpmath.fsum(abs(t) for t in terms)
        assert abs(mpmath.mpc(c[p, q].real, c[p, q].imag) - exact) / bound < 1e-13


def test_pixel_units_overflow_to_inf_silently_normalized_stays_finite():
    img = np.ones((1, 8192))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        px = geometric_moments(img, 90)
        nz = geometric_moments(img, 90, normalized=True)
    assert np.isinf(px[90, 0]) and np.all(np.isfinite(nz))


def test_skimage_center_none_loses_precision_where_veil_does_not():
    # scikit-image's binomial conversion of raw moments (center=None) at order 16: the reason
    # veil centres before taking powers (SPEC §1). Reference: centred brute force in float64
    # is exact enough here (the error is dominated by the conversion, not by the sums).
    img = _image(9, 64, 64)
    ours = central_moments(img, 16)
    brute = _brute_central(img, 16)
    theirs = skm.moments_central(img, order=16).T
    x, y = _coords(img.shape)
    m00 = img.sum()
    X, Y = np.abs(x - (x * img).sum() / m00), np.abs(y - (y * img).sum() / m00)
    bound = np.array([[(X ** p * Y ** q * img).sum() for q in range(17)] for p in range(17)])
    err_ours = np.max(np.abs(ours - brute) / bound)
    err_theirs = np.max(np.abs(theirs - brute) / bound)
    assert err_ours < 1e-13
    assert err_theirs > 1000 * err_ours


# ---------------------------------------------------------------- exact moment relations

@SETTINGS
@given(images, st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 4))
def test_full_convolution_binomial_relation(img, seed, kh, kw):
    # μ^g_pq = Σ_a Σ_b C(p,a) C(q,b) μ^f_{p−a,q−b} μ^h_ab for a normalized kernel h (SPEC §2)
    h = np.random.default_rng(seed).random((kh, kw)) + 0.05
    h /= h.sum()
    g = convolve2d(img, h, mode="full")
    order = 5
    mf, mh, mg = central_moments(img, order), central_moments(h, order), central_moments(g, order)
    pred = np.zeros_like(mg)
    for p in range(order + 1):
        for q in range(order + 1):
            a, b = np.arange(p + 1)[:, None], np.arange(q + 1)[None, :]
            pred[p, q] = np.sum(comb(p, a) * comb(q, b) * mf[p - a, q - b] * mh[:p + 1, :q + 1])
    scale = np.abs(mg).max() + np.abs(pred).max()
    np.testing.assert_allclose(mg, pred, rtol=0, atol=1e-11 * scale)


def test_first_order_blur_prediction():
    # μ^g_sv ≈ μ_sv + σ²[C(s,2) μ_{s−2,v} + C(v,2) μ_{s,v−2}] (SPEC §2) for an isotropic kernel.
    # What is left is the fourth-order term of the binomial relation (μ^h_40 = μ^h_04 = m4,
    # μ^h_22 = σ⁴ for a separable kernel), which vanishes for (3, 2) because μ_10 = 0.
    img = np.zeros((96, 96))
    img[30:66, 25:71] = _image(10, 36, 46)

    def mu_(m, a, b):
        return m[a, b] if a >= 0 and b >= 0 else 0.0

    for sigma in (1.0, 0.5):
        t = np.arange(-int(4 * sigma) - 1, int(4 * sigma) + 2)
        k1 = np.exp(-t ** 2 / (2 * sigma ** 2))
        k1 /= k1.sum()
        var, m4 = float((t ** 2 * k1).sum()), float((t ** 4 * k1).sum())
        g = convolve2d(img, np.outer(k1, k1), mode="full")
        mu, mg = central_moments(img, 8), central_moments(g, 8)
        for s, v in [(3, 2), (4, 2), (6, 1), (5, 3)]:
            first = var * (comb(s, 2) * mu_(mu, s - 2, v) + comb(v, 2) * mu_(mu, s, v - 2))
            change = mg[s, v] - mu[s, v]
            rest = change - first
            fourth = (m4 * (comb(s, 4) * mu_(mu, s - 4, v) + comb(v, 4) * mu_(mu, s, v - 4))
                      + var ** 2 * comb(s, 2) * comb(v, 2) * mu_(mu, s - 2, v - 2))
            assert abs(rest) < 0.1 * abs(change)  # the first-order term explains the change
            assert abs(rest - fourth) < 0.1 * abs(rest) + 1e-9 * abs(change)


def test_rot90_effect_on_central_and_complex_moments():
    # np.rot90 maps pixel centres (x, y) → (y, W − x): X' = Y, Y' = −X, z' = −i z exactly.
    img = _image(11, 7, 10)
    r = np.rot90(img)
    mu, mur = central_moments(img, 4), central_moments(r, 4)
    p, q = np.indices(mu.shape)
    np.testing.assert_allclose(mur, (-1.0) ** q * mu.T, rtol=1e-11, atol=1e-11)
    c, cr = complex_moments(img, 4), complex_moments(r, 4)
    np.testing.assert_allclose(cr, (-1j) ** (p - q) * c, rtol=1e-11, atol=1e-10)


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("func", [geometric_moments, central_moments, complex_moments])
@pytest.mark.parametrize("bad", [np.zeros((0, 4)), np.ones(5), np.array([[1.0, np.nan]]),
                                 np.array([[np.inf, 1.0]]), "image", None,
                                 np.ones((3, 3), dtype=complex)])
def test_bad_images_raise(func, bad):
    with pytest.raises(VeilError):
        func(bad, 2)


@pytest.mark.parametrize("func", [geometric_moments, central_moments, complex_moments])
@pytest.mark.parametrize("order", [-1, 2.5, "3", None, 10_000])
def test_bad_orders_raise(func, order):
    with pytest.raises(VeilError, match="order"):
        func(np.ones((3, 3)), order)


@pytest.mark.parametrize("func", [central_moments, complex_moments])
def test_no_mass_raises(func):
    with pytest.raises(VeilError, match="no mass"):
        func(np.zeros((4, 4)), 2)
    signed = np.array([[1.0, -1.0]])
    with pytest.raises(VeilError, match="no mass"):
        func(signed, 2)
    batch = np.ones((3, 4, 4))
    batch[1] = 0
    with pytest.raises(VeilError, match="image 1"):
        func(batch, 2)


def test_geometric_of_zero_image_is_zero_not_error():
    assert np.all(geometric_moments(np.zeros((3, 3)), 2) == 0)


def test_channel_axis_errors():
    with pytest.raises(VeilError, match="channel_axis"):
        central_moments(np.ones((4, 4)), 2, channel_axis=-1)
    with pytest.raises(VeilError, match="channel_axis"):
        central_moments(np.ones((4, 4, 3)), 2, channel_axis=5)


@pytest.mark.parametrize("s", [np.nan, np.inf, "a", [], 1j])
def test_mellin_bad_orders(s):
    with pytest.raises(VeilError):
        mellin_transform(np.ones((3, 3)), s, 1.0)


@pytest.mark.parametrize("func", [geometric_moments, central_moments, complex_moments])
def test_normalized_must_be_a_bool(func):
    with pytest.raises(VeilError, match="normalized"):
        func(np.ones((3, 3)), 2, normalized="no")
    with pytest.raises(VeilError, match="normalized"):
        mellin_transform(np.ones((3, 3)), 2.0, 1.0, normalized=1)
    assert func(np.ones((3, 3)), 1, normalized=np.bool_(True)).shape == (2, 2)
