"""Timing of the restoration building blocks with and without the OpenCV fast paths.

1080p RGB (1920×1080), guided filter radius 30 (ε = 1e-3, full resolution and the default
``subsample="auto"``), the dark channel's 15×15 minimum filter and the whole dark channel
prior, each best of ``--repeats`` runs, with OpenCV (``cv2.boxFilter`` / ``cv2.erode``) and
with SciPy only (``VEIL_NO_OPENCV=1``). Prints a Markdown table.

    python benchmarks/bench_restore.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np

from veil import _dark, _guided, _opencv, restore


def best(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    img = rng.random((1080, 1920, 3)) * 0.5 + 0.3
    src = rng.random((1080, 1920))
    cases = {
        "guided filter, RGB guide, r=30, subsample=1":
            lambda: _guided.guided_filter(img, src, 30, 1e-3),
        "guided filter, RGB guide, r=30, subsample=auto (3)":
            lambda: _guided.guided_filter(img, src, 30, 1e-3,
                                          subsample=_guided.auto_subsample(src.shape, 30)),
        "dark channel (15×15 minimum filter)": lambda: _dark.dark_channel(img, 15),
        "restore.dark_channel (whole prior, defaults)": lambda: restore.dark_channel(img),
    }
    if _opencv.opencv() is None:
        print("OpenCV is not installed: only the SciPy column is measured")
    rows = []
    for name, fn in cases.items():
        os.environ.pop("VEIL_NO_OPENCV", None)
        fast = best(fn, args.repeats) if _opencv.opencv() is not None else float("nan")
        os.environ["VEIL_NO_OPENCV"] = "1"
        slow = best(fn, args.repeats)
        os.environ.pop("VEIL_NO_OPENCV")
        rows.append((name, fast, slow))
    print("| 1080p RGB | OpenCV (ms) | SciPy only (ms) | speed-up |")
    print("|---|---:|---:|---:|")
    for name, fast, slow in rows:
        print(f"| {name} | {fast * 1e3:.0f} | {slow * 1e3:.0f} | {slow / fast:.1f}× |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
