"""The built-in jobs of veil.batch (simulate, restore, describe) end to end on small images."""

from __future__ import annotations

import numpy as np
import pytest
from batch_helpers import make_images

from veil import VeilError, batch
from veil.io import read_image


def test_builtin_jobs_match_the_library(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from veil import matching, restore, simulate

    src = tmp_path / "in"
    files = make_images(src, 3)
    kw = {"T": 2.0, "q": 0.9, "pixel_angle": 0.02}
    res = batch.run("simulate", src, tmp_path / "sim", params=kw, scheduler="serial",
                    progress=False)
    assert (res.done, res.failed) == (3, 0)
    for f in files:
        rel = f.relative_to(src)
        expect = simulate.weather(read_image(f), 2.0, 0.9, pixel_angle=0.02)
        assert np.array_equal(read_image(tmp_path / "sim" / rel), expect)
    res = batch.run("restore", tmp_path / "sim", tmp_path / "res", params=kw,
                    scheduler="serial", progress=False)
    assert (res.done, res.failed) == (3, 0)
    rel = files[0].relative_to(src)
    expect = restore.unweather(read_image(tmp_path / "sim" / rel), 2.0, 0.9, pixel_angle=0.02)
    assert np.array_equal(read_image(tmp_path / "res" / rel), expect)
    # A medium without depth= gets the documented synthetic road depth (ground plane).
    res = batch.run("simulate", src, tmp_path / "road", params={"medium": "fog"},
                    scheduler="serial", progress=False)
    assert (res.done, res.failed) == (3, 0)
    from veil import media as _media
    from veil.data import ground_plane_depth

    img0 = read_image(files[0])
    expect = simulate.medium(img0, _media.preset("fog"), ground_plane_depth(img0.shape))
    assert np.array_equal(read_image(tmp_path / "road" / rel), expect)
    with pytest.raises(VeilError, match=r"preset|medium"):
        batch.run("simulate", src, tmp_path / "bad", params={"medium": "no-such-medium"},
                  scheduler="serial", progress=False)
    res = batch.run("simulate", src, tmp_path / "fog", params={
        "medium": "fog", "visibility": batch.Uniform(20, 60), "depth": 10.0},
        scheduler="serial", progress=False)
    assert (res.done, res.failed) == (3, 0)
    rec = batch.read_manifest(res.manifest)[rel.as_posix()]
    from veil import media

    expect = simulate.medium(read_image(files[0]),
                             media.preset("fog", visibility=rec["params"]["visibility"]), 10.0)
    assert np.array_equal(read_image(tmp_path / "fog" / rel), expect)
    res = batch.run("describe", src, tmp_path / "desc", params={"family": "hu"},
                    scheduler="serial", progress=False)
    table = pq.read_table(res.table).to_pandas()
    ims = [read_image(src / p) for p in table["path"]]
    ref = matching.describe(ims, matching.Descriptor("hu"))
    assert list(table.columns[1:]) == list(matching.Descriptor("hu").feature_names)
    np.testing.assert_array_equal(table.iloc[:, 1:].to_numpy(), ref)
