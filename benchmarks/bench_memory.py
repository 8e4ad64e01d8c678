"""Peak working memory of the simulation functions, measured with tracemalloc.

Run:  .venv/bin/python benchmarks/bench_memory.py [--sizes 1000x750,2000x1500] [--no-doc]

For each RGB float64 image size: the peak of the memory NumPy allocates during one warm call
(kernels and eigenvalues cached, as in a batch), beyond the input, in MB and as a multiple of
the float64 image — ``simulate.medium`` with a depth map (with and without sky pixels) and
from uint8, ``simulate.weather`` (default split kernel). Also the working memory the guard
of ``veil._memory`` plans for the same call. The table is printed and written between the
memory markers of docs/media.md. Other parts of veil may add their rows (one function per
row, see ``CASES``).
"""

from __future__ import annotations

import argparse
import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

from veil import media, simulate
from veil.simulate import depth_media, weathering

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "media.md"
START, END = "<!-- memory:start -->", "<!-- memory:end -->"


def peak_bytes(fn: Callable[[], object]) -> int:
    fn()  # warm: kernels and their eigenvalues cached
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def cases(h: int, w: int) -> list[tuple[str, Callable[[], object], float]]:
    rng = np.random.default_rng(0)
    img = rng.random((h, w, 3))
    img8 = (img * 255).astype(np.uint8)
    depth = np.linspace(2.0, 80.0, h * w).reshape(h, w)
    sky = depth.copy()
    sky[: h // 5] = np.inf
    fog = media.preset("fog", visibility=40.0)
    img64 = float(img.nbytes)
    return [
        ("simulate.medium (fog, depth map, float64)",
         lambda: simulate.medium(img, fog, depth), depth_media.MEMORY_FACTOR * img64),
        ("simulate.medium (fog, depth map with 20 % sky, float64)",
         lambda: simulate.medium(img, fog, sky), depth_media.MEMORY_FACTOR * img64),
        ("simulate.medium (fog, depth map, uint8 in/out)",
         lambda: simulate.medium(img8, fog, depth), (depth_media.MEMORY_FACTOR + 1) * img64),
        ("simulate.weather (T=2, q=0.875, default pixel angle, float64)",
         lambda: simulate.weather(img, 2.0, 0.875),
         weathering.MEMORY_FACTOR * img64 + 3 * 8.0 * h * w),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="1000x750,2000x1500",
                    help="comma-separated WIDTHxHEIGHT of the RGB test images")
    ap.add_argument("--no-doc", action="store_true", help="print only")
    args = ap.parse_args(argv)
    rows = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.lower().split("x"))
        img64 = 8.0 * h * w * 3
        for name, fn, planned in cases(h, w):
            peak = peak_bytes(fn)
            rows.append(f"| {w}×{h} | {name} | {peak / 2 ** 20:.1f} | {peak / img64:.2f} | "
                        f"{planned / img64:.2f} |")
            print(rows[-1], flush=True)
    block = "\n".join([
        START,
        "Peak memory allocated during one warm call beyond the input (tracemalloc: NumPy "
        "arrays and Python objects), RGB images; × = multiple of the image as float64 "
        "(H·W·3·8 bytes). Planned: what the working-memory guard (`VEIL_MEMORY_LIMIT`, "
        "default 80 % of the available memory) checks before allocating. Written by "
        "`benchmarks/bench_memory.py`.",
        "",
        "| image | call | peak MB | peak × | planned × |",
        "|---|---|---|---|---|",
        *rows,
        END,
    ])
    print(block)
    if not args.no_doc and DOC.exists():
        text = DOC.read_text()
        if START in text and END in text:
            a, b = text.index(START), text.index(END) + len(END)
            DOC.write_text(text[:a] + block + text[b:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
