"""Timings of the participating-media functions on 1920×1080 RGB.

Run:  .venv/bin/python benchmarks/bench_media.py

- ``simulate.medium`` (depth map, 8 layers) beside ``simulate.single_scattering`` (Foggy
  Cityscapes baseline) and albumentations ``RandomFog``;
- ``restore.medium`` (depth known / unknown) beside ``restore.dark_channel``.

Median of 5 warm runs (kernels cached, as for video frames or a batch) and the first, cold
run (kernels built). On a shared machine the wall times are noisy; the CPU time is printed
beside them.
The markdown table is printed and written into docs/media.md between the bench markers.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

from veil import data, media, restore, simulate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "media.md"
BENCH_START, BENCH_END = "<!-- bench:start -->", "<!-- bench:end -->"
RUNS = 5


def timed(fn, runs=RUNS):
    """(cold wall, median warm wall, median warm CPU time of this process) in seconds.

    On a machine shared by many jobs the wall time mostly measures waiting; the process CPU
    time (all threads) is closer to what an idle machine would show.
    """
    t0 = time.perf_counter()
    fn()
    cold = time.perf_counter() - t0
    warm, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        warm.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return cold, statistics.median(warm), statistics.median(cpu)


def main() -> int:
    import albumentations as A

    moto, depth = data.motorcycle(as_float=True, fill_invalid=True)
    zoom = (1080 / moto.shape[0], 1920 / moto.shape[1])
    img = np.clip(ndimage.zoom(moto, (*zoom, 1), order=1), 0, 1)
    z = ndimage.zoom(depth, zoom, order=0)
    img8 = (img * 255).round().astype(np.uint8)
    s = 1920 / 741
    cam = (994.978 * s, 994.978 * s, 311.193 * s, 254.877 * s)
    fog = media.atmosphere("fog", visibility=10.0)
    hazy = simulate.medium(img, fog, z, camera=cam)
    rand_fog = A.RandomFog(fog_coef_range=(0.5, 0.5), p=1.0)
    cases = [
        ("simulate.medium (depth map, 8 layers, float64)",
         lambda: simulate.medium(img, fog, z, layers=8, camera=cam), 0.5),
        ("simulate.medium (uint8 in/out)",
         lambda: simulate.medium(img8, fog, z, layers=8, camera=cam), None),
        ("simulate.single_scattering (guided filter)",
         lambda: simulate.single_scattering(img, z, 0.27, camera=cam), None),
        ("albumentations RandomFog (uint8)",
         lambda: rand_fog(image=img8)["image"], None),
        ("restore.medium (depth known)",
         lambda: restore.medium(hazy, fog, z, camera=cam), 1.0),
        ("restore.medium (depth unknown: dark channel prior)",
         lambda: restore.medium(hazy, fog), 1.0),
        ("restore.dark_channel (He et al.)", lambda: restore.dark_channel(hazy), None),
    ]
    x = np.random.default_rng(1).random((1080, 1920))
    _, exp_ms, _ = timed(lambda: np.exp(x))
    load0 = os.getloadavg()[0]
    rows = []
    for name, fn, target in cases:
        cold, warm, cpu = timed(fn)
        tgt = "" if target is None else (
            f"≤ {target:g} s: wall {'yes' if warm <= target else 'no'}, "
            f"CPU {'yes' if cpu <= target else 'no'}")
        rows.append(f"| {name} | {warm:.3f} | {cpu:.3f} | {cold:.3f} | {tgt} |")
        print(rows[-1], flush=True)
    table = "\n".join([
        BENCH_START,
        f"1920×1080 RGB (the motorcycle and its depth map, zoomed), fog V = 10 m. Median of "
        f"{RUNS} warm runs (wall clock and this process's CPU time, all threads) and the first "
        "(cold: APSF kernels and their DCT eigenvalues built) run, seconds; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
        f"average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at "
        f"the end; a load gauge, `np.exp` of 1920×1080 float64, took {exp_ms * 1e3:.1f} ms "
        "(a few ms on an idle core). Written by `benchmarks/bench_media.py`.",
        "",
        "| function | median wall (s) | median CPU (s) | cold wall (s) | target |",
        "|---|---|---|---|---|",
        *rows,
        BENCH_END,
    ])
    if DOC.exists():
        text = DOC.read_text()
        if BENCH_START in text and BENCH_END in text:
            a, b = text.index(BENCH_START), text.index(BENCH_END) + len(BENCH_END)
            DOC.write_text(text[:a] + table + text[b:])
        else:
            DOC.write_text(text + "\n\n" + table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
