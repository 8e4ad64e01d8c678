"""veil.batch.run: collections serially and on Dask (no data lost, nothing done twice)."""

from __future__ import annotations

import numpy as np
import pytest
from batch_helpers import (
    N_IMAGES,
    blur_job,
    make_images,
    manifest_lines,
    output_pngs,
)

from veil import VeilError, batch
from veil.io import read_image, write_image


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
    assert output_pngs(tmp_path / "serial") == output_pngs(tmp_path / "dask")
    for rel in output_pngs(tmp_path / "serial"):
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
    assert len(output_pngs(out)) == N_IMAGES
    done = [r for r in manifest_lines(res.manifest) if r["status"] == "done"]
    assert sorted(r["input"] for r in done) == sorted(batch.read_manifest(out))
    assert len(done) == N_IMAGES  # one record each: nothing recorded twice
    # The images were the ones the job computes (victim included).
    for r in done:
        src = read_image(images / r["input"])
        assert np.array_equal(read_image(out / r["output"]), blur_job(src))
    assert not [p for p in out.rglob(".*") if p.is_file()], "temporary files left behind"


def test_poison_image_is_recorded_failed_not_skipped(tmp_path):
    import dask
    import distributed

    src = tmp_path / "in"
    make_images(src, 4)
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
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    # Other parameters on the same --out: the run is refused in one line, nothing changes.
    with pytest.raises(VeilError, match=r"another run \(4 of these inputs.*overwrite") as err:
        batch.run("test_blur", files, out, params={"sigma": 2.0}, scheduler="serial",
                  progress=False)
    assert "\n" not in str(err.value)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    # ... and so is another job.
    with pytest.raises(VeilError, match=r"job 'test_blur'.*this run: job 'test_interrupted'"):
        batch.run("test_interrupted", files, out, params={"sigma": 1.0, "marker": "x",
                                                           "after": -1},
                  scheduler="serial", progress=False)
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


def test_corrupt_and_missing_inputs_are_reported_not_fatal(tmp_path, client):
    bad = tmp_path / "in"
    files = make_images(bad, 6)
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


def test_table_job_one_parquet_table(tmp_path, client):
    pq = pytest.importorskip("pyarrow.parquet")
    src = tmp_path / "in"
    files = make_images(src, 20)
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


def test_a_rerun_with_nothing_to_do_starts_no_executor(tmp_path, monkeypatch):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 5)
    first = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert first.done == 5

    def no_cluster(scheduler, workers):
        del scheduler, workers
        raise AssertionError("an executor was started although every output verifies")

    import veil.batch.runner

    monkeypatch.setattr(veil.batch.runner, "make_executor", no_cluster)
    again = batch.run("test_blur", src, out, progress=False)  # default: a LocalCluster
    assert (again.done, again.skipped, again.failed, again.scheduler) == (0, 5, 0, "serial")
    # A damaged output is not "nothing to do".
    (out / "img02.png").write_bytes(b"damaged")
    with pytest.raises(AssertionError, match="executor"):
        batch.run("test_blur", src, out, progress=False)
