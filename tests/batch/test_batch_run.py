"""Tests of veil.batch: collections on Dask (no data lost, nothing done twice) and huge images."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from veil import VeilError, batch
from veil.io import read_image, write_image

# The stand-in jobs below travel to the worker processes by value (no import of this module
# there, whatever sys.path the workers have).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

N_IMAGES = 30


# --------------------------------------------------------------------------------------------
# stand-in jobs (deterministic, cheap)
# --------------------------------------------------------------------------------------------

def blur_job(image, *, sigma=1.0, gain=1.0):
    out = ndimage.gaussian_filter(image.astype(np.float64) / 255.0, sigma) * gain
    return np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8)


def dying_job(image, *, marker, victim, sigma=1.0):
    """Kill the worker process the first time it meets ``victim`` (once, via a marker)."""
    if image[0, 0] == victim and not os.path.exists(marker):
        try:
            from distributed import get_worker

            get_worker()
        except ValueError:  # not on a worker: never kill the test process
            return blur_job(image, sigma=sigma)
        Path(marker).touch()
        os._exit(1)
    return blur_job(image, sigma=sigma)


def interrupted_job(image, *, marker, after, sigma=1.0):
    """Like Ctrl-C in the middle of a serial run: raise KeyboardInterrupt while a marker exists."""
    if os.path.exists(marker) and image[0, 0] == after:
        raise KeyboardInterrupt
    return blur_job(image, sigma=sigma)


def stats_job(images):
    return np.stack([[im.mean(), im.std(), im.max()] for im in images])


batch.register_job("test_blur", blur_job, replace=True)
batch.register_job("test_dying", dying_job, replace=True)
batch.register_job("test_interrupted", interrupted_job, replace=True)
batch.register_job("test_stats", stats_job, kind="table", chunk_size=7, as_gray=True,
                   replace=True)


# --------------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    cl = distributed.Client(cluster)
    yield cl
    cl.close()
    cluster.close()


def _make_images(root: Path, n: int = N_IMAGES) -> list[Path]:
    rng = np.random.default_rng(42)
    paths = []
    for i in range(n):
        img = rng.integers(0, 256, (24, 20), dtype=np.uint8)
        img[0, 0] = i  # an id the stand-in jobs can see
        sub = root / ("a" if i % 3 == 0 else "b/c" if i % 3 == 1 else "")
        sub.mkdir(parents=True, exist_ok=True)
        paths.append(write_image(sub / f"img{i:02d}.png", img))
    return paths


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    _make_images(root)
    return root


def _lines(manifest: Path) -> list[dict]:
    return [json.loads(x) for x in manifest.read_text().splitlines() if x.strip()]


def _outputs(out: Path) -> list[str]:
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*.png"))


# --------------------------------------------------------------------------------------------
# parameters and inputs
# --------------------------------------------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32), names=st.lists(
    st.text("abcxyz/._0123", min_size=1, max_size=12), min_size=2, max_size=8, unique=True))
def test_image_params_depend_only_on_seed_and_path(seed, names):
    params = {"visibility": batch.Uniform(20, 200), "medium": "fog",
              "T": batch.LogUniform(1.5, 4), "kind": batch.Choice(("a", "b", "c"))}
    names = list({Path(n).as_posix(): n for n in names})  # "a/" and "a" are one path
    forward = {n: batch.image_params(params, seed, n) for n in names}
    backward = {n: batch.image_params(params, seed, n) for n in reversed(names)}
    assert forward == backward
    for p in forward.values():
        assert 20 <= p["visibility"] <= 200 and 1.5 <= p["T"] <= 4 and p["medium"] == "fog"
    # Different images get different draws (equal floats would be a broken seed derivation).
    assert len({p["visibility"] for p in forward.values()}) == len(names)


def test_image_params_change_with_seed():
    p = {"x": batch.Uniform(0, 1)}
    assert batch.image_params(p, 0, "a.png") != batch.image_params(p, 1, "a.png")


def test_collect_inputs_folder_glob_list(images, tmp_path):
    root, files = batch.collect_inputs(images)
    assert root == images.resolve() and len(files) == N_IMAGES
    _, globbed = batch.collect_inputs(str(images / "**" / "*.png"))
    assert globbed == files
    listing = tmp_path / "list.txt"
    rels = [f.relative_to(images).as_posix() for f in files[:5]]
    listing.write_text("# some images\n\n" + "\n".join(str(images / r) for r in rels) + "\n")
    _, listed = batch.collect_inputs(listing)
    assert listed == files[:5]
    with pytest.raises(VeilError, match="no such"):
        batch.collect_inputs(tmp_path / "missing")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(VeilError, match="no images"):
        batch.collect_inputs(tmp_path / "empty_dir")


def test_bad_arguments(images, tmp_path):
    with pytest.raises(VeilError, match="not registered"):
        batch.run("nope", images, tmp_path / "o")
    with pytest.raises(VeilError, match="contains the inputs"):
        batch.run("test_blur", images, images.parent, scheduler="serial", progress=False)
    with pytest.raises(VeilError, match="fixed values"):
        batch.run("test_stats", images, tmp_path / "t", params={"x": batch.Uniform(0, 1)},
                  scheduler="serial", progress=False)
    with pytest.raises(VeilError, match="scheduler"):
        batch.run("test_blur", images, tmp_path / "s", scheduler="bogus", progress=False)
    with pytest.raises(VeilError, match="Uniform high"):
        batch.Uniform(2, 1)


# --------------------------------------------------------------------------------------------
# Dask equals serial; killed workers; re-runs
# --------------------------------------------------------------------------------------------

def test_dask_equals_serial_bit_for_bit(images, tmp_path, client):
    params = {"sigma": batch.Uniform(0.5, 2.0), "gain": 0.9}
    serial = batch.run("test_blur", images, tmp_path / "serial", params=params, seed=3,
                       scheduler="serial", progress=False)
    dask = batch.run("test_blur", images, tmp_path / "dask", params=params, seed=3,
                     scheduler=client, progress=False)
    assert (serial.done, serial.failed, dask.done, dask.failed) == (N_IMAGES, 0, N_IMAGES, 0)
    assert _outputs(tmp_path / "serial") == _outputs(tmp_path / "dask")
    for rel in _outputs(tmp_path / "serial"):
        assert (tmp_path / "serial" / rel).read_bytes() == (tmp_path / "dask" / rel).read_bytes()
    ms, md = batch.read_manifest(serial.manifest), batch.read_manifest(dask.manifest)
    assert ms.keys() == md.keys() and len(ms) == N_IMAGES
    for key in ms:
        assert ms[key]["params"] == md[key]["params"]
        assert ms[key]["checksum"] == md[key]["checksum"]
    # Both workers took part (the work was really distributed).
    assert len({r["worker"] for r in md.values()}) == 2
    # The sampled sigmas are the documented per-image draws.
    for key, rec in ms.items():
        assert rec["params"] == batch.image_params(params, 3, key)


def test_scheduler_address_and_threads_give_the_same_bytes(images, tmp_path, client):
    files = sorted(images.rglob("*.png"))[:4]
    runs = {}
    for name, sched in (("serial", "serial"), ("tcp", client.scheduler.address),
                        ("threads", "threads")):
        r = batch.run("test_blur", files, tmp_path / name, params={"sigma": 1.3},
                      scheduler=sched, workers=2, progress=False)
        assert (r.done, r.failed) == (4, 0)
        runs[name] = {k: v["checksum"] for k, v in batch.read_manifest(r.manifest).items()}
    assert runs["serial"] == runs["tcp"] == runs["threads"]
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), \
            pytest.raises(VeilError, match="cannot connect"):
        batch.run("test_blur", files, tmp_path / "x", scheduler="tcp://127.0.0.1:1",
                  progress=False)


def test_killed_worker_loses_nothing_and_duplicates_nothing(images, tmp_path, client):
    marker = tmp_path / "killed"
    out = tmp_path / "out"
    res = batch.run("test_dying", images, out, params={"marker": str(marker), "victim": 7},
                    scheduler=client, progress=False)
    assert marker.exists(), "the stand-in job did not kill its worker"
    assert (res.done, res.failed, res.skipped) == (N_IMAGES, 0, 0)
    assert len(_outputs(out)) == N_IMAGES
    done = [r for r in _lines(res.manifest) if r["status"] == "done"]
    assert sorted(r["input"] for r in done) == sorted(batch.read_manifest(out))
    assert len(done) == N_IMAGES  # one record each: nothing recorded twice
    # The images were the ones the job computes (victim included).
    for r in done:
        src = read_image(images / r["input"])
        assert np.array_equal(read_image(out / r["output"]), blur_job(src))
    assert not [p for p in out.rglob(".*") if p.is_file()], "temporary files left behind"


def poison_job(image, *, victim):
    """Kill the worker process every time it meets ``victim`` (a poison image)."""
    if image[0, 0] == victim:
        from distributed import get_worker

        get_worker()  # never kill the test process itself
        os._exit(1)
    return blur_job(image)


batch.register_job("test_poison", poison_job, replace=True)


def test_poison_image_is_recorded_failed_not_skipped(tmp_path):
    import dask
    import distributed

    src = tmp_path / "in"
    _make_images(src, 4)
    # allowed-failures=0: the scheduler gives up at the first death (KilledWorker), so the
    # resubmissions of run() are what is exercised, quickly.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1,
                                           dashboard_address=None, silence_logs=50)
        client = distributed.Client(cluster)
    try:
        res = batch.run("test_poison", src, tmp_path / "out", params={"victim": 2},
                        scheduler=client, progress=False)
    finally:
        client.close()
        cluster.close()
    assert (res.done, res.failed) == (3, 1)
    (path, error), = res.failures
    assert path.endswith("img02.png") and "task lost" in error and "KilledWorker" in error
    assert batch.read_manifest(res.manifest)[path]["status"] == "failed"


def test_rerun_after_interruption_does_only_the_rest(images, tmp_path):
    marker = tmp_path / "interrupt"
    marker.touch()
    out = tmp_path / "out"
    params = {"marker": str(marker), "after": 13}
    with pytest.raises(KeyboardInterrupt):
        batch.run("test_interrupted", images, out, params=params, scheduler="serial",
                  progress=False)
    first = batch.read_manifest(out)
    finished = {k for k, r in first.items() if r["status"] == "done"}
    assert 0 < len(finished) < N_IMAGES
    assert all(r["status"] == "pending" for k, r in first.items() if k not in finished)
    mtimes = {k: (out / k).stat().st_mtime_ns for k in finished}
    # A crash in the middle of a manifest line must not break the next run.
    with open(out / batch.MANIFEST_NAME, "a") as fh:
        fh.write('{"input": "img')
    marker.unlink()
    second = batch.run("test_interrupted", images, out, params=params, scheduler="serial",
                       progress=False)
    assert second.skipped == len(finished)
    assert second.done == N_IMAGES - len(finished) and second.failed == 0
    assert {k: (out / k).stat().st_mtime_ns for k in finished} == mtimes  # not redone
    assert all(r["status"] == "done" for r in batch.read_manifest(out).values())
    # A third run has nothing to do; a damaged output is detected and redone alone.
    victim = sorted(finished)[0]
    (out / victim).write_bytes(b"not the image any more")
    third = batch.run("test_interrupted", images, out, params=params, scheduler="serial",
                      progress=False)
    assert (third.done, third.skipped) == (1, N_IMAGES - 1)
    assert np.array_equal(read_image(out / victim), blur_job(read_image(images / victim)))


def test_changed_params_and_foreign_outputs_are_not_silently_reused(images, tmp_path):
    out = tmp_path / "out"
    files = sorted(images.rglob("*.png"))[:4]
    batch.run("test_blur", files, out, params={"sigma": 1.0}, scheduler="serial",
              progress=False)
    res = batch.run("test_blur", files, out, params={"sigma": 2.0}, scheduler="serial",
                    progress=False)
    assert res.failed == 4 and "overwrite" in res.failures[0][1]
    res = batch.run("test_blur", files, out, params={"sigma": 2.0}, scheduler="serial",
                    progress=False, overwrite=True)
    assert (res.done, res.failed) == (4, 0)
    # A file that is not ours is never replaced without overwrite.
    other = tmp_path / "other"
    (other / files[0].parent.name).mkdir(parents=True)
    rel = files[0].relative_to(batch.collect_inputs(files)[0])
    (other / rel).parent.mkdir(parents=True, exist_ok=True)
    (other / rel).write_bytes(b"precious")
    res = batch.run("test_blur", files, other, scheduler="serial", progress=False)
    assert res.failed == 1 and res.done == 3 and "already exists" in res.failures[0][1]
    assert (other / rel).read_bytes() == b"precious"


def test_corrupt_and_missing_inputs_are_reported_not_fatal(images, tmp_path, client):
    bad = tmp_path / "in"
    files = _make_images(bad, 6)
    files[2].write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    listing = tmp_path / "list.txt"
    listing.write_text("\n".join(str(f) for f in files) + f"\n{bad / 'gone.png'}\n")
    res = batch.run("test_blur", listing, tmp_path / "out", scheduler=client, progress=False)
    assert (res.done, res.failed) == (5, 2)
    failed = dict(res.failures)
    assert set(failed) == {files[2].relative_to(bad).as_posix(), "gone.png"}
    assert "not a readable image" in failed[files[2].relative_to(bad).as_posix()]
    assert "no such file" in failed["gone.png"]
    recs = batch.read_manifest(res.manifest)
    assert {k for k, r in recs.items() if r["status"] == "failed"} == set(failed)
    assert all(r["error"] for r in recs.values() if r["status"] == "failed")


def test_params_csv_overrides_per_image(images, tmp_path):
    files = sorted(images.rglob("*.png"))[:3]
    root = batch.collect_inputs(files)[0]
    rels = [f.relative_to(root).as_posix() for f in files]
    csv = tmp_path / "p.csv"
    csv.write_text("path,sigma\n" f"{rels[0]},2.5\n" f"{files[1]},\n")
    res = batch.run("test_blur", files, tmp_path / "out", params={"sigma": 0.7},
                    params_csv=csv, scheduler="serial", progress=False)
    recs = batch.read_manifest(res.manifest)
    assert recs[rels[0]]["params"]["sigma"] == 2.5  # from the CSV
    assert recs[rels[1]]["params"]["sigma"] == 0.7  # empty cell: the batch value
    assert recs[rels[2]]["params"]["sigma"] == 0.7  # no row
    csv.write_text("path,sigma\nnot/an/input.png,1\n")
    with pytest.raises(VeilError, match="not inputs"):
        batch.run("test_blur", files, tmp_path / "out2", params_csv=csv, scheduler="serial")


def test_table_job_one_parquet_table(images, tmp_path, client):
    pq = pytest.importorskip("pyarrow.parquet")
    src = tmp_path / "in"
    files = _make_images(src, 20)
    files[5].write_bytes(b"broken")
    res = batch.run("test_stats", src, tmp_path / "out", scheduler=client, progress=False)
    assert (res.done, res.failed) == (19, 1)
    table = pq.read_table(res.table).to_pandas()
    assert list(table.columns) == ["path", "f0", "f1", "f2"]
    assert list(table["path"]) == sorted(table["path"]) and len(table) == 19
    for _, row in table.iterrows():
        im = read_image(src / row["path"], as_gray=True)
        assert row["f0"] == im.mean() and row["f1"] == im.std()
    # Fix the broken file: the re-run describes it alone and the table has all 20.
    write_image(files[5], np.full((24, 20), 5, np.uint8), overwrite=True)
    again = batch.run("test_stats", src, tmp_path / "out", scheduler="serial", progress=False)
    assert (again.done, again.skipped, again.failed) == (1, 19, 0)
    assert len(pq.read_table(again.table)) == 20


def test_cli_summary_and_exit_status(images, tmp_path):
    from veil.cli import main

    out = tmp_path / "out"
    files = [str(f) for f in sorted(images.rglob("*.png"))[:3]]
    assert main(["batch", "test_blur", *files, "--out", str(out), "--param", "sigma=0.5:1.5",
                 "--scheduler", "serial", "--no-progress"]) == 0
    recs = batch.read_manifest(out)
    assert all(0.5 <= r["params"]["sigma"] <= 1.5 for r in recs.values()) and len(recs) == 3
    Path(tmp_path / "bad.png").write_bytes(b"nope")
    code = main(["batch", "test_blur", *files, str(tmp_path / "bad.png"), "--out",
                 str(tmp_path / "out2"), "--scheduler", "serial", "--no-progress"])
    assert code != 0
    assert main(["batch", "nope", files[0], "--out", str(out)]) != 0


# --------------------------------------------------------------------------------------------
# huge images: chunked with overlap
# --------------------------------------------------------------------------------------------

def _box_kernel(radius: int) -> np.ndarray:
    x = np.arange(-radius, radius + 1)
    k = np.exp(-(x[:, None] ** 2 + x[None, :] ** 2) / (radius + 1.0))
    return k / k.sum()


@pytest.mark.parametrize("shape", [(70, 53), (61, 47, 3)])
def test_map_chunked_equals_in_memory(shape):
    from veil.simulate import convolve

    image = np.random.default_rng(1).random(shape)
    k = _box_kernel(6)

    def conv(b):
        return convolve(b, k, method="fft", mode="reflect", precision="double")

    whole = conv(image)
    tiled = batch.map_chunked(image, None, conv, radius=6, chunks=16)
    np.testing.assert_allclose(tiled, whole, rtol=0, atol=1e-12)
    # Too small an overlap is visibly wrong: the test can fail.
    short = batch.map_chunked(image, None, conv, radius=2, chunks=16)
    assert np.abs(short - whole).max() > 1e-4


@pytest.mark.parametrize("suffix", [".zarr", ".tif", ".npy"])
def test_map_chunked_files(tmp_path, suffix):
    import tifffile
    import zarr

    image = (np.random.default_rng(2).random((90, 75)) * 255).astype(np.uint8)
    src = tmp_path / "big.tif"
    tifffile.imwrite(src, image, tile=(32, 32))

    def box(b):
        return ndimage.uniform_filter(b, 7, mode="reflect")

    dst = tmp_path / f"out{suffix}"
    assert batch.map_chunked(src, dst, box, radius=3, chunks=32) == dst
    if suffix == ".zarr":
        got = zarr.open_array(str(dst), mode="r")[...]
    elif suffix == ".tif":
        got = tifffile.imread(dst)
        assert tifffile.TiffFile(dst).pages[0].is_tiled
    else:
        got = np.load(dst)
    assert np.array_equal(got, box(image))
    with pytest.raises(VeilError, match="already exists"):
        batch.map_chunked(src, dst, box, radius=3, chunks=32)
    # From the Zarr output back through the chunked reader.
    if suffix == ".zarr":
        again = batch.map_chunked(dst, None, box, radius=3, chunks=32)
        assert np.array_equal(again, box(box(image)))


def test_simulate_chunked_equals_simulate_weather(tmp_path):
    import tifffile

    from veil import simulate

    kw = {"pixel_angle": 0.02}  # a kernel of radius ~30: small enough for a test image
    radius = batch.kernel_radius(2.0, 0.9, **kw)
    assert radius == simulate.weather_kernel(2.0, 0.9, **kw).shape[0] // 2
    assert 8 < radius <= 48  # the chunks below (48) must hold the overlap
    image = np.random.default_rng(3).random((150, 130))
    whole = simulate.weather(image, 2.0, 0.9, precision="double", **kw)
    tiled = batch.simulate_chunked(image, None, T=2.0, q=0.9, chunks=48, precision="double",
                                   **kw)
    np.testing.assert_allclose(tiled, whole, rtol=0, atol=1e-12)
    # uint8 colour through a tiled TIFF: the same bytes as the in-memory simulation (away
    # from rounding ties, which float rounding differences of ~1e-16 cannot reach here).
    rgb = (np.random.default_rng(4).random((120, 100, 3)) * 255).astype(np.uint8)
    src = tmp_path / "in.tif"
    tifffile.imwrite(src, rgb, tile=(32, 32), photometric="rgb")
    out = batch.simulate_chunked(src, tmp_path / "out.tif", T=2.0, q=0.9, chunks=48,
                                 precision="double", **kw)
    got = tifffile.imread(out)
    ref = simulate.weather(rgb, 2.0, 0.9, precision="double", **kw)
    assert got.dtype == np.uint8 and np.abs(got.astype(int) - ref).max() <= 1
    assert np.mean(got != ref) < 1e-3


def test_restore_chunked_approximates_whole_image_restoration():
    from veil import restore, simulate

    kw = {"pixel_angle": 0.02}
    f = np.random.default_rng(5).random((160, 140))
    g = simulate.weather(f, 1.5, 0.9, precision="double", **kw)
    whole = restore.unweather(g, 1.5, 0.9, balance=1e-3, precision="double", **kw)
    errs = []
    for depth in (32, 128):
        tiled = batch.restore_chunked(g, None, T=1.5, q=0.9, balance=1e-3, depth=depth,
                                      chunks=48, precision="double", **kw)
        errs.append(np.abs(tiled - whole).max())
    # Deconvolution is not local: the match improves with the overlap and is close at 4 radii.
    assert errs[1] < errs[0] and errs[1] < 1e-9
    with pytest.raises(VeilError, match="balance"):
        batch.restore_chunked(g, None, T=1.5, q=0.9, balance=0, **kw)


# --------------------------------------------------------------------------------------------
# the built-in jobs, end to end (small images)
# --------------------------------------------------------------------------------------------

def test_builtin_jobs_match_the_library(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from veil import matching, restore, simulate

    src = tmp_path / "in"
    files = _make_images(src, 3)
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
