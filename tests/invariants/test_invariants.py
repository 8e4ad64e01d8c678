"""Tests of veil.invariants: exact invariances (hypothesis), peers, conventions, bad input."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import skimage.measure as skm
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import convolve2d
from scipy.special import comb

from veil import VeilError
from veil import invariants as inv
from veil.moments import central_moments

SETTINGS = settings(max_examples=20, deadline=None)

# Low orders on small images: the exact invariances hold at every order, and low orders keep the
# rounding noise of the ratios (amplified by |numerator|/|denominator|) far below the tolerance.
P_ORDERS = [(3, 2), (2, 1), (4, 1), (1, 3), (2, 4), (5, 2)]
Z_ORDERS = [(2, 1), (3, 1), (2, 0), (3, 0), (4, 1)]
C_ORDERS = [(3, 0), (2, 1), (1, 2), (0, 3), (4, 1), (3, 2), (2, 3)]
E1_ORDERS = [(3, 0), (2, 1), (4, 1), (3, 2), (1, 2)]
RTOL = 1e-7


def _image(seed: int, h: int, w: int, sparse: bool) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.random((h, w))
    if sparse:
        img *= rng.random((h, w)) < 0.5
        img[rng.integers(h), rng.integers(w)] = 1.0
    return img


images = st.builds(_image, st.integers(0, 2**32 - 1), st.integers(3, 10), st.integers(3, 10),
                   st.booleans())


def _close(a, b, rtol=RTOL):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol, equal_nan=True)


def _all_families(img):
    return {
        "P": inv.central_invariant(img, P_ORDERS),
        "B": inv.combined_invariant(img, P_ORDERS),
        "Z": inv.complex_invariant(img, Z_ORDERS),
        "C": inv.blur_invariants(img, C_ORDERS),
        "E1": inv.blur_ratio_invariant(img, E1_ORDERS),
        "E1c": inv.blur_combined_invariant(img, E1_ORDERS),
    }


def _embed(img, top, left, shape):
    out = np.zeros(shape)
    out[top:top + img.shape[0], left:left + img.shape[1]] = img
    return out


# ---------------------------------------------------------------- exact invariances

@SETTINGS
@given(images, st.floats(0.05, 20.0))
def test_contrast_invariance_all_families(img, eta):
    ref, got = _all_families(img), _all_families(eta * img)
    for name in ref:
        _close(got[name], ref[name])
    _close(inv.mellin_invariant(eta * img, [(3, 2), (1.5, 4.0)]),
           inv.mellin_invariant(img, [(3, 2), (1.5, 4.0)]))


@SETTINGS
@given(images, st.floats(0.05, 20.0))
def test_contrast_covariance_of_hu_and_raw_blur(img, eta):
    # Hu's φ_k are homogeneous of degree −d_k in the contrast; C scales like the image.
    d = np.array([1, 2, 3, 3, 6, 4, 6])
    _close(inv.hu_invariants(eta * img), inv.hu_invariants(img) * eta ** -d.astype(float))
    _close(inv.blur_invariants(eta * img, C_ORDERS, normalize=False),
           eta * inv.blur_invariants(img, C_ORDERS, normalize=False))
    pq = np.array(C_ORDERS).sum(axis=1)
    _close(inv.blur_invariants(eta * img, C_ORDERS, normalize="scale"),
           eta ** (-pq / 2) * inv.blur_invariants(img, C_ORDERS, normalize="scale"))


@SETTINGS
@given(images, st.integers(0, 6), st.integers(0, 6), st.integers(0, 6), st.integers(0, 6))
def test_integer_translation_in_zero_background(img, t1, l1, t2, l2):
    shape = (img.shape[0] + 6, img.shape[1] + 6)
    a, b = _embed(img, t1, l1, shape), _embed(img, t2, l2, shape)
    fa, fb = _all_families(a), _all_families(b)
    for name in fa:
        _close(fa[name], fb[name])
    _close(inv.hu_invariants(a), inv.hu_invariants(b))


def test_mellin_is_not_translation_invariant():
    # documented weakness (SPEC §2): k is taken about the image origin
    img = _image(1, 8, 8, False)
    a, b = _embed(img, 0, 0, (20, 20)), _embed(img, 9, 5, (20, 20))
    ka, kb = inv.mellin_invariant(a, [(3, 2)]), inv.mellin_invariant(b, [(3, 2)])
    assert abs(ka[0] - kb[0]) > 0.05 * abs(ka[0])


@SETTINGS
@given(images, st.integers(1, 3))
def test_rot90_invariance_of_z_and_hu(img, k):
    # np.rot90 maps pixel centres exactly: z → (−i)^k z, so c_pq → (−i)^{k(p−q)} c_pq.
    r = np.rot90(img, k)
    _close(inv.complex_invariant(r, Z_ORDERS), inv.complex_invariant(img, Z_ORDERS))
    _close(inv.complex_invariant(r, Z_ORDERS, n=2, phase=True),
           inv.complex_invariant(img, Z_ORDERS, n=2, phase=True))
    np.testing.assert_allclose(inv.hu_invariants(r), inv.hu_invariants(img), rtol=1e-8,
                               atol=1e-14)


@SETTINGS
@given(images, st.sampled_from([1, 3, 5]), st.sampled_from([1, 3, 5]))
def test_point_sampled_anisotropic_scaling_b_and_e1(img, r, t):
    # Zero-insertion upsampling by odd factors puts f(j, i) at exactly (r x, t y): an exact
    # anisotropic scaling of the sampled image (moments of a point measure, μ_pq → r^p t^q μ_pq).
    H, W = img.shape
    big = np.zeros((t * H, r * W))
    big[(t - 1) // 2::t, (r - 1) // 2::r] = img
    _close(inv.combined_invariant(big, P_ORDERS), inv.combined_invariant(img, P_ORDERS))
    _close(inv.blur_combined_invariant(big, E1_ORDERS),
           inv.blur_combined_invariant(img, E1_ORDERS))
    if r == t:
        _close(inv.central_invariant(big, P_ORDERS), inv.central_invariant(img, P_ORDERS))
        _close(inv.blur_ratio_invariant(big, E1_ORDERS),
               inv.blur_ratio_invariant(img, E1_ORDERS))


@SETTINGS
@given(images, st.integers(1, 4), st.integers(1, 4))
def test_pixel_replication_exact_for_e1_predicted_for_b(img, r, t):
    # np.kron(f, ones((t, r))) = zero-insertion scaling by (r, t) followed by an r × t box blur.
    # E1 is exactly blur invariant, so it is exact here (even factors too). B is not: its
    # moments get the box's even moments D_a = Σ_k δ_k^a (δ_k = k + ½ − r/2), and B of the
    # replicated image equals B computed from the predicted moments
    # μ'_pq = Σ_{a,b} C(p,a) C(q,b) r^{p−a} t^{q−b} D^r_a D^t_b μ_{p−a,q−b} (to rounding).
    big = np.kron(img, np.ones((t, r)))
    _close(inv.blur_combined_invariant(big, E1_ORDERS),
           inv.blur_combined_invariant(img, E1_ORDERS))
    if r == t:
        _close(inv.blur_ratio_invariant(big, E1_ORDERS),
               inv.blur_ratio_invariant(img, E1_ORDERS))
    order = 7
    mu = central_moments(img, order)
    Dr = [np.sum((np.arange(r) + 0.5 - r / 2) ** a) for a in range(order + 1)]
    Dt = [np.sum((np.arange(t) + 0.5 - t / 2) ** a) for a in range(order + 1)]
    pred = np.zeros_like(mu)
    for p in range(order + 1):
        for q in range(order + 1):
            pred[p, q] = sum(comb(p, a) * comb(q, b) * r ** (p - a) * t ** (q - b) * Dr[a] * Dt[b]
                             * mu[p - a, q - b] for a in range(p + 1) for b in range(q + 1))
    got = central_moments(big, order)
    np.testing.assert_allclose(got, pred, rtol=1e-9, atol=1e-9 * np.abs(pred).max())
    tiny = 1e-9 * np.abs(pred).max()
    for s, v in P_ORDERS:
        if min(abs(pred[v, s]), abs(pred[s + 1, v + 1])) <= tiny:
            continue  # a vanishing denominator: NaN by convention, tested elsewhere
        b_pred = (pred[s, v] / pred[v, s]) * (pred[v + 1, s + 1] / pred[s + 1, v + 1])
        _close(inv.combined_invariant(big, [(s, v)])[0], b_pred, rtol=1e-6)


def _centrosymmetric_kernel(seed, kh, kw):
    h = np.random.default_rng(seed).random((kh, kw))
    return h + h[::-1, ::-1]


@SETTINGS
@given(images, st.integers(0, 2**32 - 1), st.integers(1, 5), st.integers(1, 5))
def test_exact_blur_invariance_of_c_and_e1(img, seed, kh, kw):
    h = _centrosymmetric_kernel(seed, kh, kw)
    g = convolve2d(img, h / h.sum(), mode="full")
    _close(inv.blur_invariants(g, C_ORDERS), inv.blur_invariants(img, C_ORDERS), rtol=1e-6)
    g = convolve2d(img, h, mode="full")  # unnormalized kernel: a contrast change on top
    _close(inv.blur_ratio_invariant(g, E1_ORDERS), inv.blur_ratio_invariant(img, E1_ORDERS),
           rtol=1e-6)
    _close(inv.blur_combined_invariant(g, E1_ORDERS),
           inv.blur_combined_invariant(img, E1_ORDERS), rtol=1e-6)


def test_k_p_b_are_only_approximately_blur_invariant():
    # SPEC §2 honesty note: measurable change, small for a wide object and a narrow kernel.
    img = np.zeros((80, 80))
    img[20:60, 15:65] = _image(2, 40, 50, False)
    t = np.arange(-6, 7)
    k1 = np.exp(-t ** 2 / 8.0)
    g = convolve2d(img, np.outer(k1, k1) / k1.sum() ** 2, mode="full")
    for func in (inv.central_invariant, inv.combined_invariant):
        a, b = func(img, [(3, 2)]), func(g, [(3, 2)])
        rel = abs(b[0] - a[0]) / abs(a[0])
        assert 1e-6 < rel < 0.05
    e1a, e1b = inv.blur_ratio_invariant(img, [(3, 2)]), inv.blur_ratio_invariant(g, [(3, 2)])
    assert abs(e1b[0] - e1a[0]) < 1e-8 * abs(e1a[0])


# ---------------------------------------------------------------- cross-checks with peers

def test_hu_against_opencv_and_skimage():
    img = np.zeros((50, 60))
    img[10:30, 5:40] = _image(3, 20, 35, True)
    ours = inv.hu_invariants(img)
    np.testing.assert_allclose(ours, cv2.HuMoments(cv2.moments(img)).ravel(), rtol=1e-8)
    # scikit-image indexes [row, column]: on the transposed image it uses our convention;
    # on the image itself φ7 (odd under reflection) flips sign.
    sk_t = skm.moments_hu(skm.moments_normalized(skm.moments_central(img.T, order=3), 3))
    np.testing.assert_allclose(ours, sk_t, rtol=1e-8)
    sk = skm.moments_hu(skm.moments_normalized(skm.moments_central(img, order=3), 3))
    np.testing.assert_allclose(ours[:6], sk[:6], rtol=1e-8)
    np.testing.assert_allclose(ours[6], -sk[6], rtol=1e-8)


def _flusser_reference(mu, p, q, memo):
    # literal recursion of SPEC §2 on pixel-unit central moments from scikit-image
    if (p + q) % 2 == 0:
        return 0.0
    if (p, q) not in memo:
        acc = 0.0
        for n in range(p + 1):
            for m in range(q + 1):
                if 0 < n + m < p + q:
                    acc += (comb(p, n) * comb(q, m) * _flusser_reference(mu, p - n, q - m, memo)
                            * mu[n, m])
        memo[p, q] = mu[p, q] - acc / mu[0, 0]
    return memo[p, q]


def test_flusser_against_literal_recursion_on_skimage_moments():
    img = _image(4, 14, 17, False)
    mu = skm.moments_central(img, center=skm.centroid(img), order=7).T  # [x power, y power]
    orders = [(p, q) for p in range(6) for q in range(6) if p + q <= 7]
    memo: dict = {}
    ref = np.array([_flusser_reference(mu, p, q, memo) for p, q in orders])
    raw = inv.blur_invariants(img, orders, normalize=False)
    scale = np.array([np.sqrt(central_moments(img, 12)[2 * p, 0]
                              * central_moments(img, 12)[0, 2 * q]) for p, q in orders])
    np.testing.assert_allclose(raw, ref, rtol=0, atol=1e-10 * scale.max())
    assert np.all(raw[[(p + q) % 2 == 0 for p, q in orders]] == 0)
    np.testing.assert_allclose(inv.blur_invariants(img, orders), raw / img.sum(), rtol=1e-12)


def test_complex_invariant_definition_and_phase():
    img = _image(5, 12, 15, False)
    from veil.moments import complex_moments
    c = complex_moments(img, 6)
    for (p, q), n in [((2, 1), 1), ((3, 0), 2), ((4, 1), 1)]:
        z = (c[p, q] / c[q, p]) * (c[q + n, p + n] / c[p + n, q + n])
        got = inv.complex_invariant(img, [(p, q)], n=n)[0]
        assert got == pytest.approx(z, rel=1e-9)
        assert abs(got) == pytest.approx(1.0, rel=1e-12)
        assert inv.complex_invariant(img, [(p, q)], n=n, phase=True)[0] == pytest.approx(
            np.angle(z), abs=1e-9)


def test_mellin_definition():
    from veil.moments import mellin_transform
    img = _image(6, 9, 11, False)
    orders = [(3, 2), (13, 3), (0.5, 2.5)]
    k = inv.mellin_invariant(img, orders)
    for (s, v), val in zip(orders, k):
        assert val == pytest.approx(mellin_transform(img, s, v) / mellin_transform(img, v, s),
                                    rel=1e-11)


# ---------------------------------------------------------------- conventions and shapes

def test_zero_denominator_returns_nan_without_warnings():
    sym = np.zeros((21, 21))
    sym[5:16, 4:17] = 1.0  # symmetric about both axes: every odd moment vanishes
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = inv.central_invariant(sym, [(3, 2), (2, 2), (4, 2), (2, 1)])
        z = inv.complex_invariant(sym, [(2, 1), (2, 0)])
        e = inv.blur_ratio_invariant(sym, [(2, 1)])
        c = inv.blur_invariants(sym, [(2, 1), (3, 0)])
    assert np.isnan(p[0]) and p[1] == 1.0 and np.isfinite(p[2]) and np.isnan(p[3])
    assert np.isnan(z[0]) and np.isfinite(z[1])
    assert np.isnan(e[0])
    assert np.all(c == 0)  # zero numerators are exact zeros, not noise
    # zero numerator over a non-zero denominator gives an exact 0
    tri = np.zeros((15, 15))
    tri[4:11, 4:11] = np.tril(np.ones((7, 7)))
    tri = tri + tri[::-1, :]  # symmetric about the horizontal axis only: μ_p,odd = 0
    assert inv.central_invariant(tri, [(2, 3)])[0] == 0.0
    assert np.isnan(inv.central_invariant(tri, [(3, 2)])[0])


def test_zero_convention_is_invariant_to_contrast():
    sym = np.zeros((21, 21))
    sym[5:16, 4:17] = 1.0
    for eta in (1e-6, 1.0, 1e6):
        assert np.isnan(inv.central_invariant(eta * sym, [(3, 2)])[0])


def test_batch_channel_axis_and_all_invariants_agree():
    rng = np.random.default_rng(7)
    batch = rng.random((3, 12, 14))
    one = inv.central_invariant(batch[1], P_ORDERS)
    _close(inv.central_invariant(batch, P_ORDERS)[1], one, rtol=1e-12)
    colour = np.moveaxis(batch, 0, -1)
    out = inv.complex_invariant(colour, Z_ORDERS, channel_axis=-1)
    assert out.shape == (3, len(Z_ORDERS))
    _close(out[2], inv.complex_invariant(batch[2], Z_ORDERS), rtol=1e-12)
    assert inv.hu_invariants(batch).shape == (3, 7)
    table = inv.all_invariants(batch, max_order=5)
    checks = {
        "mellin": inv.mellin_invariant, "central": inv.central_invariant,
        "combined": inv.combined_invariant, "complex": inv.complex_invariant,
        "blur": inv.blur_invariants, "blur_ratio": inv.blur_ratio_invariant,
        "blur_combined": inv.blur_combined_invariant,
    }
    for name, func in checks.items():
        orders, values = table[name]
        assert values.shape == (3, len(orders))
        _close(values, func(batch, orders), rtol=1e-9)
    _close(table["hu"][1], inv.hu_invariants(batch), rtol=1e-12)


def test_defaults():
    for const in (inv.DEFAULT_BLUR_ORDERS, inv.DEFAULT_BLUR_RATIO_ORDERS,
                  inv.DEFAULT_BLUR_COMBINED_ORDERS):
        assert all((p + q) % 2 == 1 for p, q in const)
    assert inv.DEFAULT_MELLIN_ORDERS[0] == (13, 3)
    img = np.zeros((64, 64))
    img[10:50, 12:54] = _image(8, 40, 42, False)
    for func, const in [(inv.mellin_invariant, inv.DEFAULT_MELLIN_ORDERS),
                        (inv.central_invariant, inv.DEFAULT_CENTRAL_ORDERS),
                        (inv.combined_invariant, inv.DEFAULT_COMBINED_ORDERS),
                        (inv.complex_invariant, inv.DEFAULT_COMPLEX_ORDERS),
                        (inv.blur_invariants, inv.DEFAULT_BLUR_ORDERS),
                        (inv.blur_ratio_invariant, inv.DEFAULT_BLUR_RATIO_ORDERS),
                        (inv.blur_combined_invariant, inv.DEFAULT_BLUR_COMBINED_ORDERS)]:
        vals = func(img)
        assert vals.shape == (len(const),) and np.all(np.isfinite(vals))


def test_integer_images_are_scaled():
    rng = np.random.default_rng(9)
    u8 = rng.integers(0, 256, (12, 12), dtype=np.uint8)
    _close(inv.hu_invariants(u8), inv.hu_invariants(u8 / 255.0), rtol=1e-12)


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("func", [inv.central_invariant, inv.combined_invariant,
                                  inv.complex_invariant, inv.blur_invariants])
@pytest.mark.parametrize("orders", [[(-1, 2)], [(2.5, 1)], [], "ab", [(1, 2, 3)]])
def test_bad_orders(func, orders):
    with pytest.raises(VeilError):
        func(np.ones((4, 4)), orders)


@pytest.mark.parametrize("func", [inv.blur_ratio_invariant, inv.blur_combined_invariant])
def test_blur_family_needs_odd_orders(func):
    with pytest.raises(VeilError, match="odd"):
        func(np.ones((4, 4)), [(2, 2)])


@pytest.mark.parametrize("func", [inv.central_invariant, inv.combined_invariant,
                                  inv.complex_invariant, inv.hu_invariants,
                                  inv.blur_invariants, inv.blur_ratio_invariant,
                                  inv.blur_combined_invariant])
def test_no_mass_and_bad_images(func):
    with pytest.raises(VeilError, match="no mass"):
        func(np.zeros((5, 5)))
    for bad in (np.array([[np.nan, 1.0]]), np.ones(4), np.zeros((0, 3))):
        with pytest.raises(VeilError):
            func(bad)


def test_bad_n_and_normalize():
    with pytest.raises(VeilError, match="n"):
        inv.combined_invariant(np.ones((4, 4)), [(2, 1)], n=0)
    with pytest.raises(VeilError, match="normalize"):
        inv.blur_invariants(np.ones((4, 4)), normalize="both")
    with pytest.raises(VeilError, match="max_order"):
        inv.all_invariants(np.ones((4, 4)), max_order=0)
    with pytest.raises(VeilError):
        inv.mellin_invariant(np.ones((4, 4)), [(np.nan, 1.0)])


@pytest.mark.parametrize("n", [1, 2])
def test_all_invariants_agree_with_each_family_signed_image(n):
    # a signed image (|f| marginals for the zero bounds) and n = 2 (a wider triangle of moments)
    img = np.random.default_rng(8).standard_normal((11, 13)) + 0.4
    table = inv.all_invariants(img, max_order=4, n=n)
    for name, func in (("central", inv.central_invariant), ("blur", inv.blur_invariants),
                       ("blur_ratio", inv.blur_ratio_invariant)):
        orders, values = table[name]
        _close(values, func(img, orders), rtol=1e-9)
    for name, func in (("combined", inv.combined_invariant), ("complex", inv.complex_invariant),
                       ("blur_combined", inv.blur_combined_invariant)):
        orders, values = table[name]
        _close(values, func(img, orders, n=n), rtol=1e-9)
