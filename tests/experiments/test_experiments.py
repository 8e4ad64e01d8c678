"""The invariance report and the thesis-table analogues (small sizes; full ones in benchmarks/)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from veil import VeilError, experiments
from veil.experiments import DEGRADATIONS, invariance_report, register_degradation

COLUMNS = ["family", "degradation", "strength", "median_rel_deviation", "top1",
           "variance_ratio", "seconds_per_image"]


@pytest.fixture(scope="module")
def small():
    return experiments.bundled_images(["moon", "camera", "coins", "page", "clock", "cell"],
                                      size=32)


def test_bundled_images_and_canvas(small):
    assert all(max(im.shape) == 32 and im.dtype == np.float64 for im in small.values())
    assert all(0 <= im.min() and im.max() <= 1 for im in small.values())
    canvas = experiments.common_canvas(small, growth=1.2)
    shapes = {im.shape for im in canvas.values()}
    assert len(shapes) == 1
    side = shapes.pop()[0]
    assert side >= 1.2 * math.hypot(32, 32)
    for n, im in canvas.items():
        assert im.sum() == pytest.approx(small[n].sum())
    with pytest.raises(VeilError, match=r"skimage\.data"):
        experiments.bundled_images(["no_such_image"])


def test_report_columns_and_exact_invariances(small):
    df = invariance_report(small, ["central", "complex", "hu"], ["contrast", "translation"],
                           repeats=1)
    assert set(COLUMNS) <= set(df.columns)
    assert len(df) == 3 * 2 * 3
    exact = df[df.exact]
    assert set(exact.family) == {"central", "complex", "hu"}
    assert (exact.top1 == 1.0).all()
    assert (exact.median_rel_deviation < 1e-9).all()
    # Hu's invariants are not contrast invariant: they move
    hu = df[(df.family == "hu") & (df.degradation == "contrast")]
    assert not hu.exact.any() and (hu.median_rel_deviation > 0.1).all()


def test_report_is_reproducible(small):
    a = invariance_report(small, ["central"], ["noise", "combination"], repeats=1, seed=3)
    b = invariance_report(small, ["central"], ["noise", "combination"], repeats=1, seed=3)
    cols = [c for c in a.columns if c != "seconds_per_image"]
    assert a[cols].equals(b[cols])


def test_pluggable_degradations(small):
    calls = []

    def darken(im, s, _rng):
        calls.append(s)
        return im * s

    df = invariance_report(small, ["central"], {"darken": darken},
                           strengths={"darken": [0.5, 0.25]}, repeats=1)
    assert list(df.strength) == [0.5, 0.25] and (df.top1 == 1.0).all()
    assert calls == [0.5] * len(small) + [0.25] * len(small)
    try:
        register_degradation("test_darken", darken, (0.5,), exact_for=("central",))
        with pytest.raises(VeilError, match="already registered"):
            register_degradation("test_darken", darken, (0.5,))
        df = invariance_report(small, ["central"], ["test_darken"], repeats=1)
        assert bool(df.exact.iloc[0]) and float(df.top1.iloc[0]) == 1.0
    finally:
        DEGRADATIONS.pop("test_darken", None)
    with pytest.raises(VeilError, match="strengths"):
        register_degradation("x", darken, ())
    with pytest.raises(VeilError, match="callable"):
        register_degradation("x", 3, (1.0,))
    with pytest.raises(VeilError, match="exact_for"):
        register_degradation("x", darken, (1.0,), exact_for=("zernike",))


def test_default_degradations_keep_the_object_in_frame(small):
    canvas = experiments.common_canvas(small, growth=1.2)
    im = canvas["camera"]
    assert set(DEGRADATIONS) >= {"contrast", "translation", "scaling", "anisotropic_scaling",
                                 "stretching", "rotation", "gaussian_blur", "pillbox_blur",
                                 "noise", "combination"}
    big = np.pad(im, 60)  # far more zero background than any degradation needs
    for name, entry in DEGRADATIONS.items():
        for s in entry.strengths:
            out = entry.apply(im, s, np.random.default_rng(1))
            assert np.all(np.isfinite(out)), name
            if name.startswith("noise") or name == "combination":
                continue
            # nothing left the frame: the same degradation in a huge canvas has the same mass
            ref = entry.apply(big, s, np.random.default_rng(1))
            assert out.sum() == pytest.approx(ref.sum(), rel=1e-9), (name, s)
    frame = experiments.degradations.frame_mask(im)
    noisy = DEGRADATIONS["noise"].apply(im, 0.05, np.random.default_rng(0))
    assert np.all(noisy[~frame] == 0) and np.any(noisy[frame] != im[frame])
    everywhere = DEGRADATIONS["noise_canvas"].apply(im, 0.05, np.random.default_rng(0))
    assert np.all(everywhere[~frame] != 0)


def test_report_validation(small):
    with pytest.raises(VeilError, match="at least 2"):
        invariance_report({"a": small["moon"]}, ["central"], ["contrast"])
    with pytest.raises(VeilError, match="degradations entry"):
        invariance_report(small, ["central"], ["melting"])
    with pytest.raises(VeilError, match="repeats"):
        invariance_report(small, ["central"], ["contrast"], repeats=0)
    with pytest.raises(VeilError, match="must be callable"):
        invariance_report(small, ["central"], {"x": 3})


def test_table_1_1_k_stays_put_within_the_class():
    t = experiments.thesis_table_1_1(size=48)
    assert t.values.shape == (9, 14)
    assert sum(c == "moon" for c in t.classes.values()) == 10
    s = t.summary
    assert (s.within_max_rel_dev < 0.02).all()  # contrast exact, blur/noise approximately
    assert float(s.top1.iloc[0]) == 1.0
    # the contrast-changed image (e) has exactly the original's values (k is contrast exact)
    np.testing.assert_allclose(t.values["(e)"], t.values["(a)"], rtol=1e-12)


def test_table_1_4_and_1_5_shapes():
    t4 = experiments.thesis_table_1_4(size=48)
    assert list(t4.values.index[:2]) == ["P(6,3)", "P(4,3)"]
    np.testing.assert_allclose(t4.values["(c)"], t4.values["(a)"], rtol=1e-12)
    t5 = experiments.thesis_table_1_5(size=48)
    assert t5.classes["(e)"] == t5.classes["(d)"] != "moon"


def test_flusser_comparison_c_is_exactly_blur_invariant():
    out = experiments.thesis_flusser_comparison(size=48)
    p, c = out["P"].summary, out["C"].summary
    # C vanishes for even s + v: undefined there, as the thesis's "0 (n/a)"
    assert c.loc["C(2,6)"].isna().all() and c.loc["C(9,2)"].notna().all()
    odd = [i for i in c.index if not c.loc[i].isna().all()]
    # C/μ00 is exactly invariant to the class's degradations (blur, contrast); P only
    # approximately (SPEC §2 honesty note)
    assert (c.loc[odd, "within_max_rel_dev"] < 1e-8).all()
    p_odd = p.loc[[i.replace("C", "P") for i in odd], "within_max_rel_dev"]
    assert (p_odd > 1e-7).all()


def test_b_and_z_experiments():
    b = experiments.thesis_combined(size=48)
    z = experiments.thesis_complex(size=48)
    assert float(b.summary.top1.iloc[0]) == 1.0
    assert z.values.abs().max().max() <= math.pi
    assert b.classes["(b)"] == z.classes["(b)"] == "moon"


def test_k_vs_c_timing():
    df = experiments.k_vs_c_timing(np.random.default_rng(0).random((24, 24)), repeats=1)
    assert list(df.family) == ["mellin", "central", "blur", "blur_ratio"]
    assert (df.seconds > 0).all()
    assert df.thesis_seconds.iloc[0] == 0.047
