"""The output folder is guarded: one run at a time (a lock), no write that leaves it."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from batch_helpers import blur_job, make_images, manifest_lines

import veil
from veil import VeilError, batch
from veil.batch.outdir import LOCK_NAME, OutputLock, check_inside
from veil.batch.registry import jobs
from veil.batch.tasks import WorkItem, image_task
from veil.io import read_image


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and not p.is_symlink()}


# --------------------------------------------------------------------------------------------
# symbolic links inside --out
# --------------------------------------------------------------------------------------------

def test_a_symlinked_subfolder_does_not_carry_writes_out(tmp_path):
    src, out, elsewhere = tmp_path / "in", tmp_path / "out", tmp_path / "elsewhere"
    files = make_images(src, 6)  # img00, img03 in a/; img01, img04 in b/c/; the rest at top
    elsewhere.mkdir()
    out.mkdir()
    (out / "a").symlink_to(elsewhere, target_is_directory=True)
    res = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert (res.done, res.failed) == (4, 2)
    failed = dict(res.failures)
    assert set(failed) == {"a/img00.png", "a/img03.png"}
    for error in failed.values():
        assert "would leave --out" in error and "symbolic link" in error and "\n" not in error
    assert _tree(elsewhere) == {}, "a write went through the link"
    assert batch.read_manifest(out)["a/img00.png"]["status"] == "failed"
    # The other images are there and right.
    assert np.array_equal(read_image(out / "b/c/img01.png"), blur_job(read_image(files[1])))


def test_a_symlinked_output_file_is_not_written_through(tmp_path):
    src, out, elsewhere = tmp_path / "in", tmp_path / "out", tmp_path / "elsewhere"
    make_images(src, 3)
    elsewhere.mkdir()
    victim = elsewhere / "note.txt"
    victim.write_bytes(b"precious")
    out.mkdir()
    (out / "img02.png").symlink_to(victim)
    (out / "inside.png").write_bytes(b"x")
    res = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert res.failed == 1 and res.failures[0][0] == "img02.png"
    assert "would leave --out" in res.failures[0][1]
    assert victim.read_bytes() == b"precious" and (out / "img02.png").is_symlink()


def test_links_that_stay_inside_are_fine(tmp_path):
    out = tmp_path / "out"
    (out / "real").mkdir(parents=True)
    (out / "alias").symlink_to(out / "real", target_is_directory=True)
    assert check_inside(out, out / "alias" / "x.png") == (out / "real" / "x.png").resolve()
    # --out itself may be a link: it is resolved first.
    (tmp_path / "out_link").symlink_to(out, target_is_directory=True)
    assert check_inside(tmp_path / "out_link", tmp_path / "out_link" / "y.png")
    with pytest.raises(VeilError, match="leave --out"):
        check_inside(out, out / ".." / "escape.png")


def test_the_worker_checks_again_just_before_writing(tmp_path):
    """A link made after the client planned the work (a race) still cannot carry a write."""
    src, out, elsewhere = tmp_path / "in", tmp_path / "out", tmp_path / "elsewhere"
    (f,) = make_images(src, 1)
    elsewhere.mkdir()
    out.mkdir()
    (out / "a").symlink_to(elsewhere, target_is_directory=True)
    item = WorkItem("a/img00.png", str(f), str(out / "a" / "sub" / "img00.png"), str(out))
    (rec,) = image_task(jobs()["test_blur"], [item])
    assert rec["status"] == "failed" and "would leave --out" in rec["error"]
    assert _tree(elsewhere) == {} and not (elsewhere / "sub").exists()


def test_table_parts_through_a_link_are_refused(tmp_path):
    src, out, elsewhere = tmp_path / "in", tmp_path / "out", tmp_path / "elsewhere"
    make_images(src, 3)
    elsewhere.mkdir()
    out.mkdir()
    (out / batch.PARTS_DIR).symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(VeilError, match="would leave --out"):
        batch.run("test_stats", src, out, scheduler="serial", progress=False)
    assert _tree(elsewhere) == {}
    assert not (out / LOCK_NAME).exists()  # released on the error


# --------------------------------------------------------------------------------------------
# the lock
# --------------------------------------------------------------------------------------------

def test_a_second_run_on_a_locked_out_refuses_in_one_line(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    out.mkdir()
    with OutputLock(out, "someone else"):
        with pytest.raises(VeilError, match="in use by someone else") as err:
            batch.run("test_blur", src, out, scheduler="serial", progress=False)
        assert "\n" not in str(err.value) and f"pid {os.getpid()}" in str(err.value)
    assert not (out / LOCK_NAME).exists()
    assert batch.run("test_blur", src, out, scheduler="serial", progress=False).done == 2
    assert not (out / LOCK_NAME).exists()  # released on a normal exit


def test_concurrent_runs_the_second_refuses(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 6)
    results: dict[str, object] = {}

    def first() -> None:
        results["first"] = batch.run("test_slow", src, out, params={"delay": 0.3},
                                     scheduler="serial", progress=False)

    thread = threading.Thread(target=first)
    thread.start()
    deadline = time.time() + 30
    while not (out / LOCK_NAME).exists() and time.time() < deadline:
        time.sleep(0.01)
    with pytest.raises(VeilError, match="in use by batch job 'test_slow'"):
        batch.run("test_slow", src, out, params={"delay": 0.3}, scheduler="serial",
                  progress=False)
    thread.join()
    first_result = results["first"]
    assert isinstance(first_result, batch.BatchResult) and first_result.done == 6
    done = [r for r in manifest_lines(out / batch.MANIFEST_NAME) if r["status"] == "done"]
    assert len(done) == 6  # nothing computed twice


def _write_lock(out: Path, **fields) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rec = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time() - 60,
           "what": "batch job 'x'", "token": "old"} | fields
    (out / LOCK_NAME).write_text(json.dumps(rec))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.mark.parametrize("stale", ["dead pid", "reused pid", "rebooted", "empty file"])
def test_a_stale_lock_is_taken_over(tmp_path, stale):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    if stale == "dead pid":
        _write_lock(out, pid=_dead_pid())
    elif stale == "reused pid":  # our pid, but the lock says it was started at another time
        _write_lock(out, start_ticks=1)
    elif stale == "rebooted":
        _write_lock(out, boot="another-boot-id")
    else:
        out.mkdir()
        (out / LOCK_NAME).write_text("")
    res = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert (res.done, res.failed) == (2, 0)
    assert not (out / LOCK_NAME).exists()
    assert not [p for p in out.iterdir() if p.name.startswith(LOCK_NAME)]


def test_a_lock_from_another_host_is_respected(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 1)
    _write_lock(out, host="some-other-host.example", pid=_dead_pid())
    with pytest.raises(VeilError, match=r"some-other-host.*delete .*veil-batch.lock"):
        batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert (out / LOCK_NAME).exists()


def test_the_lock_is_released_on_keyboard_interrupt(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 4)
    marker = tmp_path / "marker"
    marker.touch()
    with pytest.raises(KeyboardInterrupt):
        batch.run("test_interrupted", src, out, params={"marker": str(marker), "after": 2},
                  scheduler="serial", progress=False)
    assert not (out / LOCK_NAME).exists()


_KILLED_RUN = """
import sys
sys.path.insert(0, {helpers!r})
import batch_helpers
from veil import batch
batch.run("test_slow", {src!r}, {out!r}, params={{"delay": 0.3}}, scheduler="serial",
          progress=False)
"""


def test_kill_9_leaves_a_stale_lock_the_next_run_takes_over(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    files = make_images(src, 12)
    script = _KILLED_RUN.format(helpers=str(Path(__file__).parent), src=str(src), out=str(out))
    env = dict(os.environ, PYTHONPATH=str(Path(veil.__file__).parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    try:
        deadline = time.time() + 120
        done: list[dict] = []
        while time.time() < deadline and proc.poll() is None:
            if (out / batch.MANIFEST_NAME).exists():
                done = [r for r in manifest_lines(out / batch.MANIFEST_NAME)
                        if r["status"] == "done"]
                if len(done) >= 3:
                    break
            time.sleep(0.05)
        assert proc.poll() is None and len(done) >= 3, "the run ended before it was killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert (out / LOCK_NAME).exists()  # left behind by kill -9
    res = batch.run("test_slow", src, out, params={"delay": 0.3}, scheduler="serial",
                    progress=False)
    assert res.failed == 0 and res.done + res.skipped == 12 and res.skipped >= 3
    for f in files:  # nothing lost: every output is there and right
        rel = f.relative_to(src)
        assert np.array_equal(read_image(out / rel), read_image(f))
    assert not (out / LOCK_NAME).exists()
