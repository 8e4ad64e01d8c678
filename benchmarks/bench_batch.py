"""Throughput of veil.batch: simulate serial vs 2 local workers, describe at scale, re-runs, and the
effect of MALLOC_TRIM_THRESHOLD_ on a large-array workload in a Dask worker.

Run: ``.venv/bin/python benchmarks/bench_batch.py [simulate] [describe] [malloc] [rerun]
[--quick]`` (all four by default). Results are printed and written to ``out/bench_batch.json``;
``docs/scale.md`` quotes them. Targets: simulate with 2 workers ≥ 1.7× serial on
200 images of 1280×720; describe ≥ 1000 images/s with 2 workers on 10 000 images of 256×256.

The machine may be shared: each timing is a median of repeats where affordable, and the
load average before and after is recorded.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out"


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _smooth_images(n: int, shape: tuple[int, ...], seed: int) -> list[np.ndarray]:
    """Distinct images with natural-ish content (scikit-image photos, shifted and scaled)."""
    from skimage import data, transform

    rng = np.random.default_rng(seed)
    bases = [data.astronaut(), data.coffee(), data.chelsea(), data.rocket()]
    h, w = shape[:2]
    resized = []
    for b in bases:
        im = transform.resize(b, (h, w), anti_aliasing=True, preserve_range=True)
        resized.append(im if len(shape) == 3 else im.mean(axis=-1))
    out = []
    for i in range(n):
        im = np.roll(resized[i % len(resized)], (int(rng.integers(h)), int(rng.integers(w))),
                     axis=(0, 1))
        im = im * rng.uniform(0.6, 1.0) + rng.uniform(0, 40)
        out.append(np.clip(im, 0, 255).astype(np.uint8))
    return out


def _write_images(folder: Path, images: list[np.ndarray], suffix: str = ".png") -> None:
    from veil.io import write_image

    for i, im in enumerate(images):
        sub = folder / f"d{i // 1000:02d}"
        sub.mkdir(parents=True, exist_ok=True)
        write_image(sub / f"im{i:05d}{suffix}", im)


def _summary(r) -> dict:
    from veil import batch

    recs = [x for x in batch.read_manifest(r.manifest).values() if x["status"] == "done"]
    cpu = [x["cpu_seconds"] for x in recs if x.get("cpu_seconds") is not None]
    return {"seconds": round(r.seconds, 2), "images_per_s": round(r.throughput, 2),
            "median_task_s": round(statistics.median(x["seconds"] for x in recs), 4),
            "cpu_s_per_image": round(sum(cpu) / len(cpu), 4) if cpu else None}


def bench_simulate(work: Path, quick: bool) -> dict:
    from distributed import Client, LocalCluster

    from veil import batch

    n = 24 if quick else 200
    src = work / "sim_in"
    t = time.perf_counter()
    # 50 distinct frames, each written 4 times under other names: generation stays cheap.
    frames = _smooth_images(min(n, 50), (720, 1280, 3), seed=1)
    _write_images(src, [frames[i % len(frames)] for i in range(n)])
    gen = time.perf_counter() - t
    # method="dct" explicitly: simulate.weather's "auto" choice runs an SVD of the
    # (~1300 x 1300) kernel on every call (seconds per image at the time of writing); "dct"
    # is what "auto" picks for these symmetric kernels anyway.
    method = os.environ.get("VEIL_BENCH_METHOD", "dct")
    params = {"T": batch.Uniform(1.5, 3.0), "q": 0.9, "method": method}
    res: dict = {"images": n, "shape": [720, 1280, 3], "format": "png uint8",
                 "params": f"T ~ U(1.5, 3), q = 0.9, method={method} (weather, calibrated "
                           "APSF, default pixel angle)",
                 "generate_s": round(gen, 1), "load_before": _load()}

    def one(name: str, scheduler, extra=None, workers=None) -> dict:
        out = work / f"sim_out_{name}"
        shutil.rmtree(out, ignore_errors=True)
        p = dict(params, **(extra or {}))
        r = batch.run("simulate", src, out, params=p, seed=0, scheduler=scheduler,
                      workers=workers, progress=False)
        assert r.failed == 0, r.failures[:3]
        return _summary(r)

    # Serial, as a user gets it (scipy.fft may use both cores inside one image).
    res["serial"] = one("serial", "serial")
    # The default scheduler: run() starts (and closes) its own 2-process LocalCluster,
    # start-up included in the time.
    res["dask_2_workers_own_cluster"] = one("dask_own", None, None, workers=2)
    # An existing cluster with Dask's defaults (MALLOC_TRIM_THRESHOLD_=65536 in the workers).
    t = time.perf_counter()
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    res["cluster_start_s"] = round(time.perf_counter() - t, 2)
    try:
        res["dask_2_workers"] = one("dask", client)
        t = time.perf_counter()
        again = batch.run("simulate", src, work / "sim_out_dask", params=params,
                          scheduler=client, progress=False)
        assert again.skipped == n
        res["dask_2_workers_rerun_all_skipped_s"] = round(time.perf_counter() - t, 2)
    finally:
        client.close()
        cluster.close()
    for key in ("dask_2_workers_own_cluster", "dask_2_workers"):
        d = res[key]
        d["speedup_vs_serial_wall"] = round(d["images_per_s"] / res["serial"]["images_per_s"], 2)
        # Contention-free estimate: the same CPU seconds per image on 2 dedicated cores.
        d["speedup_vs_serial_cpu_estimate"] = round(
            res["serial"]["cpu_s_per_image"] / (d["cpu_s_per_image"] / 2), 2)
    # Where one image's time goes (serial, one thread), for the scaling estimate.
    from veil import io, simulate

    files = sorted(src.rglob("*.png"))[:10]
    tr, ts, tw = [], [], []
    for f in files:
        t0 = time.perf_counter()
        im = io.read_image(f)
        t1 = time.perf_counter()
        g = simulate.weather(im, 2.2, 0.9, workers=1, method=method)
        t2 = time.perf_counter()
        io.write_image(work / "tmp_one.png", g, overwrite=True)
        t3 = time.perf_counter()
        tr.append(t1 - t0)
        ts.append(t2 - t1)
        tw.append(t3 - t2)
    res["per_image_ms"] = {"read_png": round(1e3 * statistics.median(tr), 1),
                           "simulate": round(1e3 * statistics.median(ts), 1),
                           "write_png": round(1e3 * statistics.median(tw), 1)}
    res["output_mb_per_image"] = round(
        sum(f.stat().st_size for f in (work / "sim_out_dask").rglob("*.png")) / n / 1e6, 2)
    res["load_after"] = _load()
    return res


def bench_describe(work: Path, quick: bool) -> dict:
    from distributed import Client, LocalCluster

    from veil import batch

    n = 1000 if quick else 10_000
    src = work / "desc_in"
    t = time.perf_counter()
    frames = _smooth_images(256, (256, 256), seed=2)
    rng = np.random.default_rng(3)
    ims = []
    for i in range(n):  # distinct: a random flip/roll of one of 256 frames
        im = np.roll(frames[i % 256], int(rng.integers(256)), axis=int(rng.integers(2)))
        ims.append(im[::-1] if i % 2 else im)
    _write_images(src, ims)
    res: dict = {"images": n, "shape": [256, 256], "format": "png uint8 gray",
                 "descriptor": "central (default orders)",
                 "generate_s": round(time.perf_counter() - t, 1), "load_before": _load()}
    del ims
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    try:
        for chunk in (100, 500):
            out = work / f"desc_out_{chunk}"
            shutil.rmtree(out, ignore_errors=True)
            r = batch.run("describe", src, out, params={"family": "central"},
                          scheduler=client, progress=False, chunk_size=chunk)
            assert r.failed == 0, r.failures[:3]
            res[f"dask_2_workers_chunk{chunk}"] = _summary(r)
        t = time.perf_counter()
        r2 = batch.run("describe", src, work / "desc_out_500", params={"family": "central"},
                       scheduler=client, progress=False)
        res["rerun_all_skipped_s"] = round(time.perf_counter() - t, 2)
        assert r2.skipped == n
    finally:
        client.close()
        cluster.close()
    out = work / "desc_out_serial"
    shutil.rmtree(out, ignore_errors=True)
    r = batch.run("describe", src, out, params={"family": "central"}, scheduler="serial",
                  progress=False, chunk_size=500)
    res["serial_chunk500"] = _summary(r)
    # Per-image costs, one core: decode, to float, moments + invariants (batched).
    from veil import io, matching

    files = sorted(src.rglob("*.png"))[:1000]
    t0 = time.perf_counter()
    raw = [io.read_image(f) for f in files]
    t1 = time.perf_counter()
    gray = np.stack([io.to_gray(im) for im in raw])
    t2 = time.perf_counter()
    matching.describe(gray, matching.Descriptor("central"))
    t3 = time.perf_counter()
    k = len(files)
    res["per_image_ms"] = {"read_png": round(1e3 * (t1 - t0) / k, 3),
                           "to_float": round(1e3 * (t2 - t1) / k, 3),
                           "describe_batched": round(1e3 * (t3 - t2) / k, 3)}
    res["input_kb_per_image"] = round(sum(f.stat().st_size for f in files) / k / 1e3, 1)
    res["load_after"] = _load()
    return res


_MALLOC_CHILD = textwrap.dedent("""
    import json, sys, time
    import dask
    from distributed import Client, LocalCluster

    def work(n, size):
        import time
        import numpy as np
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        acc = 0.0
        for _ in range(n):
            # Fresh large temporaries each step, as image pipelines make them.
            a = rng.random((size, size))
            b = np.fft.rfft2(a)
            c = np.fft.irfft2(b * b.conj(), s=a.shape)
            acc += float((a * 2.0 + c).sum())
        return time.perf_counter() - t

    def main():
        value, reps, n, size = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
        env = None if value == "unset" else int(value)
        with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                              env}):
            cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
            seen = list(client.run(lambda: __import__("os").environ.get(
                "MALLOC_TRIM_THRESHOLD_")).values())[0]
            times = [client.submit(work, n, size, pure=False).result() for _ in range(reps)]
            client.close()
            cluster.close()
        print(json.dumps({"env_seen_by_worker": seen, "times": times}))

    if __name__ == "__main__":
        main()
""")


def bench_malloc(work: Path, quick: bool) -> dict:
    script = work / "malloc_child.py"
    script.write_text(_MALLOC_CHILD)
    reps, n, size = (3, 4, 1024) if quick else (3, 8, 2048)
    res: dict = {"workload": f"{n}x (random {size}x{size} float64, rfft2, irfft2, sums) in "
                             "one single-threaded Dask worker process", "reps": reps,
                 "load_before": _load()}
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    # Alternate the settings round by round so that load changes hit all of them alike.
    settings = ["65536", "unset", str(1 << 30)]
    runs: dict[str, list[float]] = {s: [] for s in settings}
    seen = {}
    for _ in range(2):
        for s in settings:
            out = subprocess.run([sys.executable, str(script), s, str(reps), str(n),
                                  str(size)], capture_output=True, text=True, env=env,
                                 check=True, timeout=900)
            rec = json.loads(out.stdout.strip().splitlines()[-1])
            runs[s] += rec["times"]
            seen[s] = rec["env_seen_by_worker"]
    for s in settings:
        label = {"65536": "dask_default_65536", "unset": "unset_glibc_default"}.get(
            s, "1GiB")
        res[label] = {"median_s": round(statistics.median(runs[s]), 3),
                      "min_s": round(min(runs[s]), 3), "env_seen": seen[s]}
    res["ratio_dask_default_over_unset"] = round(
        res["dask_default_65536"]["median_s"] / res["unset_glibc_default"]["median_s"], 3)
    res["load_after"] = _load()
    return res


def bench_rerun(work: Path, quick: bool) -> dict:
    """``veil batch`` as a user runs it: a first run, then a re-run with nothing left to do.

    40 small images (128 × 96 RGB PNG), weather with T = 2, q = 0.9 at a pixel angle of
    0.02 rad (a small kernel), the default scheduler (a LocalCluster of 2 worker processes).
    Each round: a fresh --out, the first run, then the re-run; wall and CPU seconds of the
    whole command (process start and imports included; CPU includes the worker processes).
    """
    import resource

    src = work / "rerun_in"
    _write_images(src, _smooth_images(40, (96, 128, 3), seed=5))
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    rounds = 1 if quick else 3
    first, again, first_cpu, again_cpu = [], [], [], []
    res: dict = {"load_before": _load(), "images": 40, "shape": [96, 128, 3]}

    def cli(out: Path) -> tuple[float, float]:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "veil", "batch", "simulate", str(src), "--out",
                        str(out), "--T", "2", "--q", "0.9", "--param", "pixel_angle=0.02",
                        "--workers", "2", "--no-progress"], env=env, check=True,
                       capture_output=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return wall, cpu

    for i in range(rounds):
        out = work / f"rerun_out{i}"
        wall, cpu = cli(out)
        first.append(wall)
        first_cpu.append(cpu)
        wall, cpu = cli(out)
        again.append(wall)
        again_cpu.append(cpu)
        shutil.rmtree(out)
    res |= {"first_wall_s": [round(x, 2) for x in first],
            "rerun_wall_s": [round(x, 2) for x in again],
            "first_cpu_s": [round(x, 2) for x in first_cpu],
            "rerun_cpu_s": [round(x, 2) for x in again_cpu],
            "ratio_wall_median": round(statistics.median(again) / statistics.median(first), 3),
            "ratio_cpu_median": round(statistics.median(again_cpu)
                                      / statistics.median(first_cpu), 3),
            "load_after": _load()}
    return res


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    quick = "--quick" in sys.argv
    which = args or ["simulate", "describe", "malloc", "rerun"]
    OUT.mkdir(exist_ok=True)
    results: dict = {"cpus": os.cpu_count(), "quick": quick,
                     "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}
    work = Path(tempfile.mkdtemp(prefix="veil_bench_batch_"))
    try:
        for name in which:
            t = time.perf_counter()
            results[name] = {"simulate": bench_simulate, "describe": bench_describe,
                             "malloc": bench_malloc, "rerun": bench_rerun}[name](work, quick)
            results[name]["wall_s"] = round(time.perf_counter() - t, 1)
            print(name, json.dumps(results[name], indent=1), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    path = OUT / ("bench_batch_quick.json" if quick else "bench_batch.json")
    old = json.loads(path.read_text()) if path.exists() else {}
    old.update(results)
    path.write_text(json.dumps(old, indent=1))
    print("written", path)


if __name__ == "__main__":
    main()
