"""Tests of veil.augment: the albumentations-style transforms and their fast renderers."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import veil.augment as va
from veil import VeilError, media, simulate

RNG = np.random.default_rng(20261213)
IMG = (RNG.random((48, 64, 3)) * 255).astype(np.uint8)


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    return out.stdout.strip()


# ------------------------------------------------------------------ imports stay light

def test_import_registers_the_classes_with_albumentations():
    # a fresh process: the classes are known to albumentations' registry right after import
    pytest.importorskip("albumentations")
    out = _run("import veil.augment\n"
               "from albumentations.core.serialization import SERIALIZABLE_REGISTRY as R\n"
               "print(all(f'veil.augment.{n}' in R for n in veil.augment.TRANSFORMS))")
    assert out == "True"


def test_without_albumentations_the_plain_protocol_is_used():
    code = ("import sys; sys.modules['albumentations'] = None\n"
            "import numpy as np, veil.augment as va\n"
            "t = va.Fog(p=1.0, seed=1)\n"
            "img = np.full((24, 32, 3), 100, np.uint8); m = np.ones((24, 32), np.uint8)\n"
            "out = t(image=img, mask=m, bboxes=[(1, 2, 3, 4)])\n"
            "print(type(t).__mro__[-2].__name__, out['mask'] is m, out['bboxes'],"
            " out['image'].dtype, 'torch' in sys.modules)")
    assert _run(code) == "_PlainTransform True [(1, 2, 3, 4)] uint8 False"


# ------------------------------------------------------------------ parameter ranges

@given(st.floats(0.01, 1e4), st.floats(1.0, 100.0), st.integers(0, 2 ** 32 - 1),
       st.booleans())
@settings(max_examples=60, deadline=None)
def test_sample_range_stays_within_bounds(lo, factor, seed, log):
    rng = np.random.default_rng(seed)
    hi = lo * factor
    v = va.sample_range(rng, (lo, hi), log=log)
    assert lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)


def test_log_uniform_has_equal_mass_per_factor():
    rng = np.random.default_rng(0)
    v = np.array([va.sample_range(rng, (20.0, 200.0), log=True) for _ in range(4000)])
    # the geometric middle sqrt(20 * 200) splits the draws in halves
    frac = np.mean(v < math.sqrt(20.0 * 200.0))
    assert abs(frac - 0.5) < 0.04
    u = np.array([va.sample_range(rng, (20.0, 200.0)) for _ in range(4000)])
    assert abs(np.mean(u < 110.0) - 0.5) < 0.04


def test_degenerate_range_still_consumes_a_draw():
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    assert va.sample_range(a, (3.0, 3.0)) == 3.0
    b.random()
    assert a.random() == b.random()


@pytest.mark.parametrize("kwargs", [
    {"visibility": (200.0, 20.0)},          # low > high
    {"visibility": -5.0},                   # negative visibility
    {"q": (0.5, 1.0)},                      # q must be < 1
    {"visibility": "dense"},                # not a number
    {"p": 1.5},
    {"layers": 0},
    {"seed": -1},
])
def test_bad_arguments_raise(kwargs):
    with pytest.raises(VeilError):
        va.Fog(**kwargs)


def test_underwater_rejects_unknown_jerlov_type():
    with pytest.raises(VeilError, match="jerlov"):
        va.Underwater(jerlov="2C")


# ------------------------------------------------------------------ targets, p, seeds

def test_targets_other_than_the_image_pass_through_unchanged():
    mask = RNG.integers(0, 5, IMG.shape[:2]).astype(np.uint8)
    masks = [mask.copy(), mask.copy()]
    bboxes = [(0.1, 0.2, 0.4, 0.5, 3)]
    keypoints = [(10.0, 12.0)]
    t = va.Haze(p=1.0, seed=3, distance=(500.0, 2000.0))
    out = t(image=IMG, mask=mask, masks=masks, bboxes=bboxes, keypoints=keypoints,
            label="car")
    assert out["mask"] is mask and out["masks"] is masks
    assert out["bboxes"] == bboxes and out["keypoints"] == keypoints and out["label"] == "car"
    assert out["image"].dtype == np.uint8 and out["image"].shape == IMG.shape
    assert not np.array_equal(out["image"], IMG)


@pytest.mark.parametrize("p", [0.0, 0.3, 1.0])
def test_p_is_honoured(p):
    img = IMG[:16, :16]
    t = va.Fog(p=p, seed=11, distance=50.0)
    n = 300
    applied = 0
    for _ in range(n):
        out = t(image=img)["image"]
        applied += bool(t.params)
        if not t.params:
            assert out is img  # not applied: the very same array
    sd = math.sqrt(n * p * (1 - p))
    assert abs(applied - n * p) <= 4 * sd + 1e-9


def test_seed_reproduces_the_sequence_and_seeds_differ():
    def run(seed):
        t = va.Mist(p=0.7, seed=seed, distance=(100.0, 900.0))
        return [t(image=IMG)["image"] for _ in range(4)]

    a, b, c = run(7), run(7), run(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_parameters_are_drawn_per_call_within_ranges():
    t = va.Fog(visibility=(20.0, 200.0), q=(0.85, 0.9), p=1.0, seed=2)
    vis = []
    for _ in range(20):
        t(image=IMG[:8, :8])
        vis.append(t.params["visibility"])
        assert 0.85 <= t.params["q"] <= 0.9
    assert min(vis) >= 20.0 and max(vis) <= 200.0 and len(set(vis)) == 20


# ------------------------------------------------------------------ albumentations

def test_albumentations_compose_end_to_end():
    A = pytest.importorskip("albumentations")
    depth = np.tile(np.linspace(5.0, 120.0, IMG.shape[0])[:, None], (1, IMG.shape[1]))
    mask = (RNG.random(IMG.shape[:2]) > 0.5).astype(np.uint8)
    bboxes = [(4, 6, 30, 40)]

    def pipeline(seed):
        return A.Compose(
            [A.HorizontalFlip(p=1.0), va.Fog(p=1.0), va.Underwater(p=0.5),
             A.OneOf([va.Haze(p=1.0), va.LensBlur(p=1.0)], p=1.0)],
            bbox_params=A.BboxParams(format="pascal_voc", label_fields=["labels"]),
            additional_targets={"depth": "mask"}, strict=True, seed=seed)

    out = pipeline(3)(image=IMG, mask=mask, bboxes=bboxes, labels=[1], depth=depth)
    ref = A.Compose([A.HorizontalFlip(p=1.0)],
                    bbox_params=A.BboxParams(format="pascal_voc", label_fields=["labels"]),
                    additional_targets={"depth": "mask"})(
        image=IMG, mask=mask, bboxes=bboxes, labels=[1], depth=depth)
    assert isinstance(va.Fog(), A.ImageOnlyTransform)
    assert out["image"].dtype == np.uint8 and out["image"].shape == IMG.shape
    np.testing.assert_array_equal(out["mask"], ref["mask"])       # flipped, not fogged
    np.testing.assert_allclose(out["bboxes"], ref["bboxes"])
    np.testing.assert_array_equal(out["depth"], ref["depth"])
    again = pipeline(3)(image=IMG, mask=mask, bboxes=bboxes, labels=[1], depth=depth)
    np.testing.assert_array_equal(out["image"], again["image"])   # Compose(seed=) reproduces


def test_own_seed_survives_compose_without_seed_and_pickles():
    A = pytest.importorskip("albumentations")
    a = A.Compose([va.Fog(p=1.0, seed=5, distance=80.0)])(image=IMG)["image"]
    b = A.Compose([va.Fog(p=1.0, seed=5, distance=80.0)])(image=IMG)["image"]
    np.testing.assert_array_equal(a, b)
    t = pickle.loads(pickle.dumps(va.RainVeil(p=0.25, seed=1)))
    assert type(t) is va.RainVeil and t.p == 0.25 and t.visibility == (300.0, 3000.0)
    assert "visibility=(300.0, 3000.0)" in repr(t)


# ------------------------------------------------------------------ physics of the presets

def test_fog_sky_rows_take_the_ambient_colour_and_depth_is_used():
    t = va.Fog(p=1.0, seed=0, ambient=0.8, illumination=0.7)
    out = t(image=IMG)["image"].astype(float) / 255
    sky = np.isinf(va.synthetic_depth(IMG.shape))[:, 0]
    # the sky is L plus the scattered contrast of the scene below: this scene is darker
    # than the horizon (ι f ≈ 0.35 < L), so it shadows the sky nearest to it
    rows = out[sky].mean(axis=(1, 2))
    assert np.abs(out[sky] - 0.8).max() < 0.05 and np.abs(rows.mean() - 0.8) < 0.04
    assert rows.max() <= 0.8 + 1 / 255 and abs(rows[0] - 0.8) < abs(rows[-1] - 0.8)
    near = t(image=IMG, depth=np.full(IMG.shape[:2], 1.0))["image"]
    far = t(image=IMG, depth=np.full(IMG.shape[:2], 400.0))["image"]
    # the far scene loses its contrast to the veil, the near one keeps it
    assert near.std() > 2 * far.std()


def test_underwater_open_ocean_loses_red_first():
    img = np.full((32, 32, 3), 200, np.uint8)
    out = va.Underwater(jerlov="I", distance=8.0, scene_depth=0.0, p=1.0,
                        seed=0)(image=img)["image"].astype(float)
    r, _g, b = out[..., 0].mean(), out[..., 1].mean(), out[..., 2].mean()
    assert r < b


def test_lens_blur_conserves_the_mean_and_misty_glass_lowers_contrast():
    img = (RNG.random((40, 40, 3)) > 0.5).astype(np.float32)
    lens = va.LensBlur(blur=1.5, glare=0.0, p=1.0, seed=0)(image=img)["image"]
    assert lens.dtype == np.float32
    np.testing.assert_allclose(lens.mean(axis=(0, 1)), img.mean(axis=(0, 1)), atol=2e-3)
    assert lens.std() < img.std()
    misty = va.MistyGlass(density=2.0, p=1.0, seed=0)(image=img)["image"]
    assert misty.std() < 0.5 * img.std()


def test_night_glow_spreads_only_the_lights():
    img = np.full((48, 48, 3), 0.05, np.float32)
    img[24, 24] = 1.0
    out = va.NightGlow(T=2.0, q=0.9, threshold=0.9, p=1.0, seed=0)(image=img)["image"]
    assert out[24, 27, 0] > 0.05 and out[24, 24, 0] < 1.0
    assert abs(float(out.sum() - img.sum())) < 1e-2 * img.sum()
    # away from the light the scene is unchanged apart from the faint far glow
    assert np.all(out[0, 0] >= 0.05 - 1e-6) and np.all(out[0, 0] < 0.06)


def test_gray_and_rgba_images():
    g = IMG[..., 0]
    out = va.Fog(p=1.0, seed=1)(image=g)["image"]
    assert out.shape == g.shape and out.dtype == np.uint8
    rgba = np.concatenate([IMG, np.full((*IMG.shape[:2], 1), 77, np.uint8)], axis=-1)
    out = va.Haze(p=1.0, seed=1)(image=rgba)["image"]
    assert out.shape == rgba.shape and (out[..., 3] == 77).all()
    with pytest.raises(VeilError, match="channels"):
        va.Fog(p=1.0)(image=np.zeros((8, 8, 5), np.uint8))


def test_bad_depth_targets_raise():
    t = va.Fog(p=1.0, seed=0)
    with pytest.raises(VeilError, match="shape"):
        t(image=IMG, depth=np.ones((10, 10)))
    with pytest.raises(VeilError):
        t(image=IMG, depth=-np.ones(IMG.shape[:2]))


# ------------------------------------------------------------------ fast renderers vs reference

@pytest.mark.parametrize("weather,visibility", [("fog", 40.0), ("haze", 3000.0),
                                                ("mist", 700.0)])
@pytest.mark.parametrize("depth_kind", ["ground", "map"])
def test_fast_medium_agrees_with_simulate_medium(weather, visibility, depth_kind):
    img = RNG.random((64, 96, 3))
    if depth_kind == "ground":
        depth = va.synthetic_depth(img.shape)
    else:
        depth = 3.0 + 150.0 * RNG.random((64, 96))
        depth[:5] = np.inf
    m = media.atmosphere(weather, visibility=visibility, pixel_angle=0.01)
    ref = simulate.medium(img, m, depth, layers=4)
    fast = va.fast_medium(img, m, depth, layers=4)
    assert fast.dtype == np.float32
    # float32 and interpolated kernel bins (10 % in T, 0.01 in q): far below a uint8 step
    assert np.abs(fast - ref).max() < 5e-4
    assert np.abs(fast - ref).mean() < 1e-4


def test_fast_medium_underwater_backscatter_matches():
    img = RNG.random((40, 56, 3))
    m = media.water("3C", backscatter=1.5, pixel_angle=0.01)
    np.testing.assert_allclose(va.fast_medium(img, m, 4.0, layers=1),
                               simulate.medium(img, m, 4.0, layers=1), atol=2e-3)


def test_fast_false_is_the_reference():
    t1 = va.Fog(p=1.0, seed=9, fast=False, distance=60.0)
    out = t1(image=IMG)["image"]
    prm = t1.params
    m = media.atmosphere("fog", visibility=prm["visibility"], wavelength_exponent=0.0,
                         # the airlight in the image is ι L∞ (media.veil_radiance)
                         ambient=tuple(np.asarray(media.AMBIENT["fog"]) /
                                       max(media.AMBIENT["fog"]) * prm["ambient"]
                                       / prm["illumination"]),
                         q=prm["q"], illumination=(prm["illumination"],) * 3,
                         pixel_angle=math.radians(60.0) / IMG.shape[1])
    ref = simulate.medium(IMG.astype(np.float32) / 255, m, prm["distance"], layers=4)
    assert np.abs(out.astype(float) - np.rint(np.clip(ref, 0, 1) * 255)).max() <= 1


def test_fast_glow_agrees_with_simulate_glow():
    img = RNG.random((48, 64, 3)) ** 6
    T, q = math.exp(0.9), 0.88            # on a kernel-shape bin: only float32 differs
    ref = simulate.glow(img, T, q, threshold=0.8, pixel_angle=0.02)
    out = va.fast_glow(img, T, q, threshold=0.8, pixel_angle=0.02, glow_scale=1)
    np.testing.assert_allclose(out, ref, atol=2e-5)
    coarse = va.fast_glow(img, 2.1, 0.87, threshold=0.8, pixel_angle=0.02)
    assert np.abs(coarse - simulate.glow(img, 2.1, 0.87, threshold=0.8,
                                         pixel_angle=0.02)).max() < 5e-3


def test_fast_medium_refuses_constant_media():
    with pytest.raises(VeilError):
        va.fast_medium(IMG, media.misty_glass(1.0), 1.0)


def test_replay_and_serialization_roundtrip():
    A = pytest.importorskip("albumentations")
    rc = A.ReplayCompose([va.Fog(p=1.0, distance=50.0)])
    out = rc(image=IMG)
    again = A.ReplayCompose.replay(out["replay"], image=IMG)
    np.testing.assert_array_equal(out["image"], again["image"])
    back = A.from_dict(A.to_dict(A.Compose([va.Haze(p=0.4, visibility=(900.0, 5000.0))])))
    t = back.transforms[0]
    assert type(t) is va.Haze and t.p == 0.4 and tuple(t.visibility) == (900.0, 5000.0)


def test_a_saved_pipeline_loads_in_a_fresh_process(tmp_path):
    A = pytest.importorskip("albumentations")
    path = tmp_path / "pipe.json"
    A.save(A.Compose([va.Fog(p=1.0, seed=4, distance=(30.0, 90.0)), va.NightGlow(p=0.5)]),
           str(path))
    code = (f"import numpy as np, albumentations as A, veil.augment\n"
            f"pipe = A.load({str(path)!r})\n"
            "img = np.full((16, 20, 3), 120, np.uint8)\n"
            "print(type(pipe.transforms[0]).__name__, pipe.transforms[0].distance,"
            " pipe(image=img)['image'].shape)")
    code = code.replace("import numpy as np, albumentations as A, veil.augment",
                        "import numpy as np, veil.augment\nimport albumentations as A")
    assert _run(code) == "Fog (30.0, 90.0) (16, 20, 3)"


def test_seed_is_serialized_and_from_dict_reproduces():
    A = pytest.importorskip("albumentations")
    t = va.Haze(p=1.0, seed=17, distance=(100.0, 900.0))
    d = A.to_dict(t)
    assert d["transform"]["seed"] == 17
    back = A.from_dict(d)
    np.testing.assert_array_equal(back(image=IMG)["image"],
                                  va.Haze(p=1.0, seed=17, distance=(100.0, 900.0))(
                                      image=IMG)["image"])


def test_replay_params_are_scalars_and_json_and_read_the_depth_target():
    import json

    A = pytest.importorskip("albumentations")
    depth = np.tile(np.linspace(5.0, 120.0, IMG.shape[0])[:, None], (1, IMG.shape[1]))
    rc = A.ReplayCompose([va.Fog(p=1.0)])
    out = rc(image=IMG, depth=depth)
    params = out["replay"]["transforms"][0]["params"]
    assert all(np.ndim(v) == 0 for k, v in params.items() if k != "shape")
    json.dumps(out["replay"])                                  # no H x W array inside
    again = A.ReplayCompose.replay(out["replay"], image=IMG, depth=depth)
    np.testing.assert_array_equal(out["image"], again["image"])
    other = A.ReplayCompose.replay(out["replay"], image=IMG, depth=depth * 3)
    assert not np.array_equal(other["image"], out["image"])    # the depth of the new call


@pytest.mark.parametrize("cls", [va.Fog, va.NightGlow, va.MistyGlass])
def test_nested_lists_are_converted_like_the_rest_of_the_api(cls):
    img = (IMG[:12, :16].astype(np.float64) / 255).tolist()
    out = cls(p=1.0, seed=2)(image=img)["image"]
    ref = cls(p=1.0, seed=2)(image=np.asarray(img))["image"]
    assert isinstance(out, np.ndarray)
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("bad", [[["a", "b"], ["c", "d"]], [[1.0, 2.0], [3.0]], "image", 3.0])
def test_bad_image_containers_raise_veil_error(bad):
    with pytest.raises(VeilError):
        va.Fog(p=1.0)(image=bad)

