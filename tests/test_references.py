"""Integrity of the stored Mitsuba 3 reference renders (benchmarks/references/*.npz).

Cheap checks on the data only (nothing is rendered): every part present with the same shape,
finite and non-negative, the noise as stated, the scene description complete, and physical
sanity — the medium alone in uniform light conserves energy, the medium's own light grows with
distance, the direct light fades with it, and a medium of zero extinction changes nothing.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

REFS = Path(__file__).resolve().parents[1] / "benchmarks" / "references"
FILES = sorted(REFS.glob("*.npz"))
IMAGES = ("clear", "hazy", "hazy_stderr", "path", "path_stderr", "object", "object_stderr",
          "object_clear", "horizon", "horizon_stderr")
FIELDS = ("name", "layout", "sigma_t", "albedo", "g", "medium_radius", "sky_radiance", "shape",
          "fov_x_deg", "pixel_angle", "focal_px", "camera", "distance_range", "integrator",
          "parts", "mitsuba_version", "render_seconds")


def _load(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "scene"}
        desc = json.loads(str(z["scene"]))
    return arrays, desc


def test_suite_present_and_compact():
    assert len(FILES) >= 8, f"expected at least 8 reference scenes in {REFS}"
    assert sum(p.stat().st_size for p in FILES) <= 20e6
    layouts = {_load(p)[1]["layout"] for p in FILES}
    assert {"ground", "objects", "night"} <= layouts


@pytest.fixture(params=FILES, ids=[p.stem for p in FILES], scope="module")
def ref(request):
    return _load(request.param)


def test_parts_and_shapes(ref):
    arrays, desc = ref
    h, w = desc["shape"]
    for k in IMAGES:
        assert arrays[k].shape == (h, w, 3), k
        assert arrays[k].dtype == np.float16, k
        x = arrays[k].astype(np.float64)
        assert np.isfinite(x).all(), k
        assert (x >= 0).all(), k
    for k in ("distance", "zdepth"):
        assert arrays[k].shape == (h, w)
        d = arrays[k].astype(np.float64)
        assert not np.isnan(d).any()
        assert (d[np.isfinite(d)] > 0).all()


def test_description(ref):
    _, desc = ref
    for k in FIELDS:
        assert k in desc, k
    assert len(desc["sigma_t"]) == len(desc["albedo"]) == 3
    assert all(0 <= a <= 1 for a in desc["albedo"])
    assert -1 < desc["g"] < 1
    assert desc["integrator"]["type"] in ("volpath", "volpathmis")
    depth = desc["integrator"]["max_depth"]
    assert depth == -1 or depth >= 10 ** 5  # unbounded, or beyond any path carrying light
    assert desc["integrator"]["rr_depth"] >= 10 ** 6  # Russian roulette off
    w = desc["shape"][1]
    assert np.isclose(desc["pixel_angle"], 2 * np.tan(np.radians(desc["fov_x_deg"]) / 2) / w)
    assert np.isclose(desc["focal_px"], 1 / desc["pixel_angle"])
    for part in ("clear", "hazy", "path", "object", "horizon"):
        info = desc["parts"][part]
        assert info["passes"] == len(info["seeds"]) >= 4
        assert info["spp"] >= info["passes"]


def test_geometry(ref):
    arrays, desc = ref
    dist = arrays["distance"].astype(np.float64)
    z = arrays["zdepth"].astype(np.float64)
    finite = np.isfinite(dist)
    assert np.array_equal(finite, np.isfinite(z))
    assert (z[finite] <= dist[finite] * (1 + 1e-6)).all()  # z-depth: projection of the ray
    lo, hi = desc["distance_range"]
    assert np.isclose(dist[finite].min(), lo, rtol=1e-3)
    assert np.isclose(dist[finite].max(), hi, rtol=1e-3)
    # the medium encloses everything the camera sees
    assert hi < desc["medium_radius"]
    if desc["layout"] == "ground":
        assert finite.all()  # the texture covers the whole frame


def test_noise_level(ref):
    arrays, desc = ref
    hazy = arrays["hazy"].astype(np.float64)
    err = arrays["hazy_stderr"].astype(np.float64)
    rel = np.sqrt(np.mean(err ** 2)) / hazy.mean()
    assert np.isclose(rel, desc["parts"]["hazy"]["relative_noise"], rtol=0.05, atol=2e-3)
    # 4–6 % for grey media over the ground; chromatic water (spectral MIS, light that reaches
    # the seabed through several absorption lengths) and lamps at night are noisier.
    # Lamps in fog are the hardest: fireflies around small bright sources (stated, 39 %).
    grey_day = desc["integrator"]["type"] == "volpath" and desc["layout"] != "night"
    limit = 0.5 if desc["layout"] == "night" else 0.06 if grey_day else 0.15
    assert 0 < rel < limit
    clear_rel = desc["parts"]["clear"]["relative_noise"]
    if desc["layout"] != "night":  # at night the lamps' edges dominate the clear noise
        assert clear_rel < 0.03  # the model input is much less noisy than the hazy render


def test_horizon_conserves_energy(ref):
    # A non-absorbing medium in a uniform environment shows exactly the environment.
    arrays, desc = ref
    if min(desc["albedo"]) < 1 or max(desc["sigma_t"]) == 0:
        pytest.skip("absorbing or empty medium")
    horizon = arrays["horizon"].astype(np.float64).mean(axis=(0, 1))
    assert np.allclose(horizon, desc["sky_radiance"], rtol=0.01)


def test_absorbing_horizon_darker(ref):
    arrays, desc = ref
    if min(desc["albedo"]) >= 1:
        pytest.skip("non-absorbing medium")
    horizon = arrays["horizon"].astype(np.float64).mean(axis=(0, 1))
    assert (horizon < desc["sky_radiance"]).all()
    if max(desc["albedo"]) - min(desc["albedo"]) > 0.2:  # chromatic absorption (water)
        assert np.argmin(horizon) == np.argmin(desc["albedo"])  # the most absorbed: darkest


def _bins(dist: np.ndarray, x: np.ndarray, n: int = 4) -> np.ndarray:
    finite = np.isfinite(dist)
    edges = np.quantile(dist[finite], np.linspace(0, 1, n + 1))
    return np.array([x[finite & (dist >= a) & (dist <= b)].mean()
                     for a, b in itertools.pairwise(edges)])


def test_path_radiance_grows_with_distance(ref):
    arrays, desc = ref
    if max(desc["sigma_t"]) == 0:
        assert np.abs(arrays["path"].astype(np.float64)).max() < 1e-3  # nothing to scatter
        return
    dist = arrays["distance"].astype(np.float64)
    path = arrays["path"].astype(np.float64).mean(-1)
    if desc["layout"] == "night":
        pytest.skip("lamp light, not the distance, sets the path radiance at night")
    means = _bins(dist, path)
    assert means[-1] > means[0]
    assert np.all(np.diff(means) > -0.02 * means[-1])


def test_direct_light_fades_with_distance(ref):
    # Object term over its clear-air value: falls with distance, and never far above the
    # direct transmission plus all the object light that scattering can add.
    arrays, desc = ref
    if max(desc["sigma_t"]) == 0:
        pytest.skip("no medium")
    if desc["layout"] == "night":
        pytest.skip("the lamps' glow lands on pixels of every distance")
    dist = arrays["distance"].astype(np.float64)
    obj = arrays["object"].astype(np.float64).mean(-1)
    obj_clear = arrays["object_clear"].astype(np.float64).mean(-1)
    ratio = _bins(dist, obj) / _bins(dist, obj_clear)
    assert ratio[-1] < ratio[0] <= 1.05


def test_clear_air_changes_nothing(ref):
    arrays, desc = ref
    if max(desc["sigma_t"]) > 0:
        pytest.skip("a medium")
    clear = arrays["clear"].astype(np.float64)
    hazy = arrays["hazy"].astype(np.float64)
    err = arrays["hazy_stderr"].astype(np.float64)
    # residual within the combined noise of the two renders
    assert np.sqrt(np.mean((hazy - clear) ** 2)) < 2 * np.sqrt(np.mean(err ** 2)) + 1e-3
    assert np.allclose(arrays["horizon"].astype(np.float64), desc["sky_radiance"], rtol=0.02)


def test_hazy_between_parts(ref):
    # hazy ≈ path + ι · object with 0 < ι ≤ ~1: the scene is lit through the medium.
    arrays, desc = ref
    if max(desc["sigma_t"]) == 0:
        pytest.skip("no medium")
    hazy = arrays["hazy"].astype(np.float64)
    path = arrays["path"].astype(np.float64)
    obj = arrays["object"].astype(np.float64)
    ill = np.sum(obj * (hazy - path)) / np.sum(obj * obj)
    # 0.18 in the coastal water: its sea floor is lit through a few absorption lengths
    assert 0.1 < ill < 1.3
