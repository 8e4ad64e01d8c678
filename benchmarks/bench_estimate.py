"""Timing and accuracy of two-image estimation, ``veil.estimate.from_pair``, with DEFAULT
settings (model "calibrated", method "fourier", pixel angle ``None``: 60° over the width).

Pairs: bundled images resized to ``size``², each weathered twice by
``veil.simulate.weather`` (default settings, float64) at random (T, q) in [1.2, 6] ×
[0.7, 0.95] (|T1 − T2| ≥ 0.5), white noise at 40 dB added (σ = std / 100) and clipped at 0.
Reports wall and CPU seconds per pair (median; and the first pair of each size alone: it
builds the size's transfer and start grid, which later pairs of that size reuse), median
|ΔT|/T, median |Δq|, the fraction of parameters within 2 standard errors of the truth, and
the fraction determined (the coverage also among determined pairs only: an undetermined
pair's infinite errors cover any truth).

    python benchmarks/bench_estimate.py [--sizes 256,1024] [--pairs 4] [--seed 0] [--square]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from veil import estimate, experiments, simulate

IMAGES = ("camera", "astronaut", "coffee", "moon", "coins", "chelsea", "rocket", "clock")


def pairs(size: int, n: int, seed: int, square: bool = False):
    imgs = experiments.bundled_images(IMAGES, size=size)
    if square:  # every image size × size (the 256², 1024²): one shape per size
        from skimage import transform

        imgs = {k: transform.resize(v, (size, size), anti_aliasing=True)
                for k, v in imgs.items()}
    names = list(imgs)
    rng = np.random.default_rng([seed, size])
    for i in range(n):
        f = imgs[names[i % len(names)]]
        T1, T2 = rng.uniform(1.2, 6.0, 2)
        if abs(T1 - T2) < 0.5:
            T2 = T1 + 0.5 if T1 < 5.5 else T1 - 0.5
        q1, q2 = rng.uniform(0.7, 0.95, 2)
        g1 = simulate.weather(f, T1, q1, precision="double")
        g2 = simulate.weather(f, T2, q2, precision="double")
        g1 = np.clip(g1 + rng.normal(0, g1.std() / 100, g1.shape), 0, None)
        g2 = np.clip(g2 + rng.normal(0, g2.std() / 100, g2.shape), 0, None)
        yield names[i % len(names)], np.array([T1, q1, T2, q2]), g1, g2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="256,1024")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--square", action="store_true",
                    help="resize every image to size × size (one shape: later pairs reuse "
                         "the first pair's transfer and spline)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print("| size | pairs | wall s (median) | CPU s (median) | first pair wall s | "
          "median abs(dT)/T | median abs(dq) | within 2 SE | within 2 SE (determined) | "
          "determined |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for size in (int(s) for s in args.sizes.split(",")):
        walls, cpus, dts, dqs, within, det = [], [], [], [], [], []
        within_det: list[bool] = []
        for name, truth, g1, g2 in pairs(size, args.pairs, args.seed, args.square):
            t0, c0 = time.perf_counter(), time.process_time()
            e = estimate.from_pair(g1, g2)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            est = np.array([e.T1, e.q1, e.T2, e.q2])
            se = np.array([e.T1_se, e.q1_se, e.T2_se, e.q2_se])
            dts += list(np.abs(est[::2] - truth[::2]) / truth[::2])
            dqs += list(np.abs(est[1::2] - truth[1::2]))
            within += list(np.abs(est - truth) <= 2 * se)
            if e.determined:  # an undetermined pair's infinite errors always "cover"
                within_det += list(np.abs(est - truth) <= 2 * se)
            det.append(e.determined)
            z = (est - truth) / se
            print(f"  {size} {name}: truth {np.round(truth, 3)} estimate {np.round(est, 3)} "
                  f"SE {np.array2string(se, precision=2, floatmode='maxprec')} "
                  f"z {np.round(z, 1)} {walls[-1]:.2f} s {e.reason[:50]}", flush=True)
        print(f"| {size}² | {len(walls)} | {np.median(walls):.2f} | {np.median(cpus):.2f} | "
              f"{walls[0]:.2f} | {np.median(dts):.2%} | {np.median(dqs):.4f} | "
              f"{np.mean(within):.0%} | "
              f"{np.mean(within_det) if within_det else float('nan'):.0%} | "
              f"{np.mean(det):.0%} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
