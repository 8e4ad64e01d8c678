"""Descriptors, matching and the variance ratio (SPEC §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal, stats

from veil import VeilError, degrade, invariants
from veil.matching import (
    FAMILIES,
    Descriptor,
    describe,
    match,
    signed_log,
    standardize,
    variance_ratio,
)


@pytest.fixture(scope="module")
def database() -> list[np.ndarray]:
    """Twelve distinct bundled images, small, each with a zero margin for blur and shifts."""
    from veil.experiments import bundled_images

    names = ["moon", "camera", "coins", "astronaut", "coffee", "chelsea", "rocket", "page",
             "text", "clock", "cell", "hubble_deep_field"]
    return [degrade.embed(im, pad=12) for im in bundled_images(names, size=40).values()]


# --- Descriptor -------------------------------------------------------------------------------
def test_default_orders_are_the_invariants_defaults():
    assert Descriptor("mellin").orders == invariants.DEFAULT_MELLIN_ORDERS
    assert Descriptor("central").orders == invariants.DEFAULT_CENTRAL_ORDERS
    assert Descriptor("mellin").orders[0] == (13, 3)  # the thesis's Table 1.1
    assert Descriptor("central").orders[:2] == ((6, 3), (4, 3))  # Table 1.4
    assert Descriptor("hu").n_features == 7


def test_feature_names():
    assert Descriptor("combined", [(3, 2)], n=2).feature_names == ("B(3,2;n=2)",)
    assert Descriptor("blur_ratio", [(2, 1)]).feature_names == ("E1(2,1)",)
    assert Descriptor("hu").feature_names[-1] == "hu7"


@pytest.mark.parametrize(("kwargs", "msg"), [
    ({"family": "zernike"}, "family"),
    ({"family": "hu", "orders": [(2, 1)]}, "orders must be None"),
    ({"family": "central", "orders": [(3, 3)]}, "s == v"),
    ({"family": "blur", "orders": [(2, 2)]}, "s == v"),
    ({"family": "blur_ratio", "orders": [(3, 1)]}, "odd"),
    ({"family": "complex", "orders": [(1, 0)]}, "first-order"),
    ({"family": "combined", "n": 0}, "n=0"),
    ({"family": "central", "orders": []}, "empty"),
])
def test_descriptor_validation(kwargs, msg):
    with pytest.raises(VeilError, match=msg):
        Descriptor(**kwargs)


# --- describe ---------------------------------------------------------------------------------
@pytest.mark.parametrize("family", list(FAMILIES))
def test_describe_shapes_and_batches(database, family):
    d = Descriptor(family)
    mixed = [database[0], database[1][:-3], database[2]]  # two sizes
    feats = describe(mixed, d)
    assert feats.shape == (3, d.n_features) and feats.dtype == np.float64
    one = describe(mixed[1], d)
    np.testing.assert_allclose(one[0], feats[1], rtol=1e-12)
    if d.periodic:
        assert np.all(np.abs(feats) <= math.pi)


def test_describe_matches_the_invariant_functions(database):
    f = describe(np.stack(database[:2]), "central")  # moon, camera: both square
    np.testing.assert_allclose(f, invariants.central_invariant(np.stack(database[:2])))
    z = describe(database[:2], "complex")
    np.testing.assert_allclose(z, invariants.complex_invariant(np.stack(database[:2]),
                                                               phase=True))


def test_describe_names_the_undefined_feature():
    sym = np.zeros((9, 9))
    sym[2:7, 3:6] = 1.0  # symmetric about both axes: μ_{odd,·} = 0
    with pytest.raises(VeilError, match=r"image 0: feature P\(6,3\)"):
        describe([sym], "central")


def test_describe_rejects_bad_input():
    with pytest.raises(VeilError, match="empty"):
        describe([], "central")
    with pytest.raises(VeilError, match="dimensions"):
        describe([np.ones((4, 4, 3))], "central")
    with pytest.raises(VeilError, match="descriptor"):
        describe([np.ones((4, 4))], 3)


# --- match: exact invariances give 100 % ------------------------------------------------------
def _top1(db_imgs, queries, desc):
    db = describe(db_imgs, desc)
    idx, dist = match(describe(queries, desc), db, descriptor=desc)
    return float(np.mean(idx[:, 0] == np.arange(len(queries)))), dist


@pytest.mark.parametrize("family", ["mellin", "central", "combined", "complex", "blur",
                                    "blur_ratio", "blur_combined"])
def test_contrast_is_matched_perfectly(database, family):
    acc, dist = _top1(database, [degrade.contrast(im, 0.3 + 0.2 * i)
                                 for i, im in enumerate(database)], Descriptor(family))
    assert acc == 1.0
    assert np.all(dist[:, 0] < 1e-6)


@pytest.mark.parametrize("family", ["central", "combined", "complex", "hu", "blur",
                                    "blur_ratio", "blur_combined"])
def test_integer_translation_is_matched_perfectly(database, family):
    acc, _ = _top1(database, [degrade.translate(im, (-1) ** i * 5, 3 - i, pad=0)
                              for i, im in enumerate(database)], Descriptor(family))
    assert acc == 1.0


@pytest.mark.parametrize("family", ["complex", "hu"])
def test_quarter_turns_are_matched_perfectly(database, family):
    acc, _ = _top1(database, [np.rot90(im, 1 + i % 3) for i, im in enumerate(database)],
                   Descriptor(family))
    assert acc == 1.0


@pytest.mark.parametrize("family", ["blur", "blur_ratio", "blur_combined"])
def test_centrosymmetric_blur_is_matched_perfectly(database, family):
    rng = np.random.default_rng(0)
    queries = []
    for im in database:
        h = rng.random((5, 7))
        h = (h + h[::-1, ::-1]) / 2  # centrosymmetric, not diagonal-symmetric
        queries.append(signal.fftconvolve(im, h / h.sum(), mode="full"))
    acc, _ = _top1(database, queries, Descriptor(family))
    assert acc == 1.0


def test_pixel_replication_is_matched_by_the_combined_blur_invariant(database):
    # np.kron = anisotropic scaling followed by a box blur: exact for E1 combined
    acc, _ = _top1(database, [np.kron(im, np.ones((2, 3))) for im in database],
                   Descriptor("blur_combined"))
    assert acc == 1.0


# --- match: the algorithm ---------------------------------------------------------------------
def _brute(q, db, periodic=False):
    qz, dz = standardize(q, db, periodic=periodic)
    return np.sqrt(((qz[:, None, :] - dz[None, :, :]) ** 2).sum(-1))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 30), st.integers(1, 40), st.integers(1, 6), st.integers(0, 2**31))
def test_match_equals_brute_force(nq, nd, nf, seed):
    rng = np.random.default_rng(seed)
    db = rng.standard_normal((nd, nf)) * 10.0 ** rng.integers(-3, 4, nf)
    q = db[rng.integers(0, nd, nq)] * (1 + 0.01 * rng.standard_normal((nq, nf)))
    k = int(rng.integers(1, nd + 1))
    idx, dist = match(q, db, k, block=7)
    full = _brute(q, db)
    np.testing.assert_allclose(dist, np.sort(full, axis=1)[:, :k], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.take_along_axis(full, idx, 1), dist, rtol=1e-9, atol=1e-12)


def test_match_ties_and_self():
    db = np.array([[1.0, 2.0], [1.0, 2.0], [5.0, -3.0]])
    idx, dist = match(db, db, 2)
    assert idx[0].tolist() == [0, 1] and idx[1].tolist() == [0, 1]
    assert dist[2, 0] == 0.0


def test_phases_are_compared_on_the_circle():
    db = np.array([[math.pi - 0.01], [0.0], [1.5]])
    idx, _ = match([[-math.pi + 0.01]], db, periodic=True)
    assert idx[0, 0] == 0
    idx, _ = match([[-math.pi + 0.01]], db, descriptor=Descriptor("complex", [(2, 1)]))
    assert idx[0, 0] == 0


def test_standardize_survives_constant_features():
    db = np.array([[1.0, 3.0], [1.0, 4.0], [1.0, 8.0]])
    q, d = standardize([[1.0, 4.1]], db)
    assert np.all(np.isfinite(d)) and np.all(d[:, 0] == 0) and q[0, 0] == 0
    idx, _ = match([[2.0, 4.1]], db)
    assert idx[0, 0] == 1


def test_match_validation():
    db = np.ones((3, 2))
    with pytest.raises(VeilError, match="features per row"):
        match(np.ones((1, 3)), db)
    with pytest.raises(VeilError, match="k=4"):
        match(np.ones((1, 2)), db, 4)
    with pytest.raises(VeilError, match="non-finite"):
        match([[np.nan, 1.0]], db)
    with pytest.raises(VeilError, match="non-empty"):
        match(np.ones((1, 2)), np.ones((0, 2)))
    with pytest.raises(VeilError, match="periodic"):
        match(np.ones((1, 2)), db, periodic=[True])


@given(st.lists(st.floats(-1e12, 1e12), min_size=2, max_size=20))
def test_signed_log_is_odd_and_increasing(xs):
    x = np.sort(np.asarray(xs))
    y = signed_log(x, 0.5)
    assert np.all(np.diff(y) >= 0)
    np.testing.assert_allclose(signed_log(-x, 0.5), -y)
    with pytest.raises(VeilError, match="floor"):
        signed_log(x, 0.0)


# --- variance ratio ---------------------------------------------------------------------------
def test_variance_ratio_hand_computed():
    # classes A = {1, 3}, B = {4, 6, 8}, C = {10, 10}; overall mean 6
    # Var_b = [2·16 + 3·0 + 2·16] / 2 = 32;  Var_w = [2 + 8 + 0] / 4 = 2.5;  ratio 12.8
    x = [1.0, 3.0, 4.0, 6.0, 8.0, 10.0, 10.0]
    lab = ["A", "A", "B", "B", "B", "C", "C"]
    assert variance_ratio(x, lab) == pytest.approx(12.8)
    # it is the one-way ANOVA F statistic
    assert variance_ratio(x, lab) == pytest.approx(
        stats.f_oneway([1, 3], [4, 6, 8], [10, 10]).statistic)


def test_variance_ratio_per_feature():
    rng = np.random.default_rng(1)
    lab = np.repeat([0, 1, 2], 5)
    x = np.column_stack([rng.standard_normal(15), lab * 10 + rng.standard_normal(15)])
    r = variance_ratio(x, lab)
    assert r.shape == (2,) and r[1] > 50 * r[0]
    ref = stats.f_oneway(*(x[lab == k] for k in range(3))).statistic
    np.testing.assert_allclose(r, ref)


def test_variance_ratio_edge_cases():
    assert variance_ratio([1.0, 1.0, 2.0, 2.0], [0, 0, 1, 1]) == math.inf
    with pytest.raises(VeilError, match="constant"):
        variance_ratio([1.0, 1.0, 1.0], [0, 0, 1])
    with pytest.raises(VeilError, match="at least 2 classes"):
        variance_ratio([1.0, 2.0], [0, 0])
    with pytest.raises(VeilError, match="N > K"):
        variance_ratio([1.0, 2.0], [0, 1])
    with pytest.raises(VeilError, match="one label per sample"):
        variance_ratio([1.0, 2.0, 3.0], [0, 1])


def test_describe_names_an_overflow_of_an_intensity_dependent_family():
    img = np.zeros((24, 24))
    img[4:18, 6:20] = np.random.default_rng(2).random((14, 14)) + 0.1
    with pytest.raises(VeilError, match=r"overflows.*intensity"):
        describe(img * 1e-300, "hu")
    assert np.all(np.isfinite(describe(img * 1e-300, "central")))
