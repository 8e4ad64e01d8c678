"""Throughput of veil.augment / veil.torch on 1920x1080 RGB beside albumentations RandomFog.

One run writes a markdown table between the ``bench:start`` / ``bench:end`` markers of
``docs/augment.md`` (and prints it). Medians of several calls; the machine may be shared, so
the numbers are indicative (the script says which device and how many threads it used).

    .venv/bin/python benchmarks/bench_augment.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "augment.md"


def frame() -> np.ndarray:
    """A natural 1080p RGB frame (scikit-image's astronaut, resized)."""
    import cv2
    from skimage import data

    return cv2.resize(data.astronaut(), (1920, 1080), interpolation=cv2.INTER_LINEAR)


def timed(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def row(name: str, times: list[float], per_call: int = 1, note: str = "") -> str:
    med = statistics.median(times)
    return (f"| {name} | {per_call / med:.2f} | {1000 * med / per_call:.0f} | {len(times)} "
            f"| {note} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no torch batch")
    args = ap.parse_args()
    n = 5 if args.quick else 15

    import albumentations as A

    import veil.augment as va
    from veil import media, simulate
    from veil.augment import _sampling

    img = frame()
    rows = []

    fog_alb = A.RandomFog(p=1.0)  # defaults: fog_coef_range=(0.3, 1), alpha_coef=0.08
    fog_alb.set_random_seed(0)
    fog_alb(image=img)
    fog = va.Fog(p=1.0, seed=0)
    cold = timed(lambda: fog(image=img), 5)     # kernels of new parameter bins being built
    timed(lambda: fog(image=img), 40)           # warm the bins of the default ranges
    # interleaved, so that both see the same load on a shared machine
    t_alb, t_fog = [], []
    for _ in range(2 * n):
        t_alb += timed(lambda: fog_alb(image=img), 1)
        t_fog += timed(lambda: fog(image=img), 1)
    rows.append(row("albumentations `RandomFog()` (defaults, p=1)", t_alb,
                    note="white discs + blur, no depth"))
    rows.append(row("veil `augment.Fog()` first 5 calls (cold kernel cache)", cold,
                    note="default ranges, synthetic ground-plane depth"))
    rows.append(row("veil `augment.Fog()` (warm)", t_fog,
                    note="default ranges, synthetic ground-plane depth, 4 layers; "
                         "interleaved with RandomFog"))
    ratios = sorted(a / b for a, b in zip(t_alb, t_fog))

    rng = np.random.default_rng(0)
    depth = va.synthetic_depth(img.shape) * (1.0 + 0.2 * rng.random(img.shape[:2]))
    fog_d = va.Fog(p=1.0, seed=1)
    timed(lambda: fog_d(image=img, depth=depth), 20)
    t_depth = timed(lambda: fog_d(image=img, depth=depth), n)
    rows.append(row("veil `augment.Fog()` with a per-pixel depth map (warm)", t_depth,
                    note="general depth path"))

    ref = va.Fog(p=1.0, seed=0, fast=False)
    timed(lambda: ref(image=img), 3)
    t_ref = timed(lambda: ref(image=img), max(3, n // 3))
    rows.append(row("veil `augment.Fog(fast=False)` (= `simulate.medium`, 4 layers)", t_ref,
                    note="reference renderer"))

    # accuracy of the fast renderer against the reference, in uint8 levels
    errs = []
    img_f = img.astype(np.float64) / 255.0
    for V in (25.0, 60.0, 150.0):
        m = media.atmosphere("fog", visibility=V, pixel_angle=_sampling.DEFAULT_FOV / 1920)
        d = va.synthetic_depth(img.shape)
        a = va.fast_medium(img_f, m, d, layers=4)
        b = simulate.medium(img_f, m, d, layers=4)
        errs.append((V, 255 * np.abs(a - b).max(), 255 * np.abs(a - b).mean()))

    speedup = statistics.median(t_alb) / statistics.median(t_fog)
    torch_rows = []
    if not args.quick:
        import torch

        import veil.torch as vt

        x = torch.as_tensor(np.repeat(img.transpose(2, 0, 1)[None], 16, axis=0))
        tfog = vt.Fog(p=1.0, seed=0)
        tfog(x[:2])
        t_cpu = timed(lambda: tfog(x), 2)
        torch_rows.append(row(f"veil `torch.Fog()` batch 16, CPU ({torch.get_num_threads()} "
                              "threads)", t_cpu, 16, note="uint8 (16, 3, 1080, 1920)"))
        if torch.cuda.is_available():
            xg = x.cuda()
            tfog(xg[:2])
            torch.cuda.synchronize()

            def run_gpu() -> None:
                tfog(xg)
                torch.cuda.synchronize()

            t_gpu = timed(run_gpu, 5)
            torch_rows.append(row(f"veil `torch.Fog()` batch 16, {torch.cuda.get_device_name()}",
                                  t_gpu, 16, note="uint8 (16, 3, 1080, 1920)"))
        else:
            torch_rows.append("| veil `torch.Fog()` batch 16, GPU | — | — | 0 | no CUDA device "
                              "on the benchmark machine |")

    lines = [
        f"Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on {platform.machine()}"
        f", {os.cpu_count()} cores (shared with other jobs: indicative), Python "
        f"{sys.version.split()[0]}, numpy {np.__version__}, albumentations {A.__version__}.",
        "",
        "| transform (1920×1080 RGB uint8) | images/s | ms/image | calls | notes |",
        "|---|---|---|---|---|",
        *rows, *torch_rows,
        "",
        f"veil `Fog` (warm) / `RandomFog`: **{speedup:.1f}×** the throughput (ratio of the "
        f"medians; per interleaved pair: median {statistics.median(ratios):.1f}×, "
        f"lowest {ratios[0]:.1f}×).",
        "",
        "Fast renderer vs `simulate.medium` (same medium, same ground-plane depth, 4 layers), "
        "in uint8 levels:",
        "",
        "| visibility (m) | max abs error | mean abs error |",
        "|---|---|---|",
        *[f"| {V:g} | {mx:.2f} | {mn:.3f} |" for V, mx, mn in errs],
    ]
    table = "\n".join(lines)
    print(table)
    if DOC.exists() and not args.quick:
        text = DOC.read_text(encoding="utf-8")
        start, end = "<!-- bench:start -->", "<!-- bench:end -->"
        if start in text and end in text:
            head, rest = text.split(start, 1)
            _, tail = rest.split(end, 1)
            DOC.write_text(f"{head}{start}\n{table}\n{end}{tail}", encoding="utf-8")
            print(f"wrote {DOC.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
