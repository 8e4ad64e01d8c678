"""Speed of veil.apsf: 513×513 kernels of every model and the Monte Carlo oracle (SPEC §4).

Targets: a 513×513 kernel of any model in ≤ 50 ms (uncached); the oracle at 10⁶ photons in
≤ 60 s. Prints a markdown table and writes it between the bench markers of docs/apsf.md.

Usage::

    python benchmarks/bench_apsf.py            # kernels (median of 7) + one 10⁶-photon run
    python benchmarks/bench_apsf.py --no-mc    # kernels only
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from veil import apsf
from veil.apsf import _single as apsf_single
from veil.apsf import calibrated as apsf_calibrated
from veil.apsf import kernels as apsf_kernels

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "apsf.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
T, Q = 2.0, 0.85

CASES = [
    ("calibrated", "radial"), ("calibrated", "separable"), ("ggd", "radial"),
    ("ggd", "separable"), ("thesis", "radial"), ("thesis", "separable"), ("nn", "radial"),
]


def size_for(model: str, form: str, scale: float) -> int:
    return apsf.kernel(T, Q, model=model, form=form, pixel_scale=scale).shape[0]


def scale_for_513(model: str, form: str) -> float:
    """Pixels per unit giving a kernel side of (about) 513."""
    s = 100.0 if model != "thesis" else 50.0
    for _ in range(30):
        n = size_for(model, form, s)
        if abs(n - 513) <= 2:
            break
        s *= (513 / n) ** 0.9
    return s


def bench_kernels(repeats: int = 7) -> list[tuple[str, str, int, float, float]]:
    rows = []
    for model, form in CASES:
        s = scale_for_513(model, form)
        times = []
        for _ in range(repeats):
            apsf_kernels._kernel_cached.cache_clear()
            apsf_single.shape_at.cache_clear()   # the single-scattering table too
            apsf_calibrated._shape.cache_clear()
            t0 = time.perf_counter()
            h = apsf.kernel(T, Q, model=model, form=form, pixel_scale=s)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        apsf.kernel(T, Q, model=model, form=form, pixel_scale=s)
        cached = time.perf_counter() - t0
        rows.append((model, form, h.shape[0], statistics.median(times) * 1e3, cached * 1e3))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-mc", action="store_true")
    ap.add_argument("--photons", type=int, default=1_000_000)
    ns = ap.parse_args(argv)
    apsf.kernel(T, Q)                     # load the calibration, warm imports
    rows = bench_kernels()
    out = [f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
           "shared with other developers (medians; noisy). T = 2, q = 0.85.", "",
           "| model | form | size | median render (ms, uncached) | cached call (ms) | "
           "≤ 50 ms |", "|---|---|---|---|---|---|"]
    for model, form, n, ms, cms in rows:
        out.append(f"| {model} | {form} | {n}×{n} | {ms:.1f} | {cms:.2f} | "
                   f"{'yes' if ms <= 50 else 'no'} |")
    times = []
    for _ in range(5):
        apsf_single.shape_at.cache_clear()
        t0 = time.perf_counter()
        apsf_single.shape_at(T, Q)
        times.append(time.perf_counter() - t0)
    out += ["", f"The uncached calibrated kernel includes its single-scattering shape, "
            f"interpolated from the packaged table "
            f"({statistics.median(times) * 1e3:.0f} ms here) once per (T, q), then cached "
            f"(load average {os.getloadavg()[0]:.1f} during this run)."]
    if not ns.no_mc:
        out += ["", "| oracle | photons | wall s | CPU s (this process) | load average | "
                "≤ 60 s |", "|---|---|---|---|---|---|"]
        for Tm, qm, meth in [(4.0, 0.9, "backward"), (4.0, 0.9, "forward")]:
            t0, c0 = time.perf_counter(), time.process_time()
            r = apsf.monte_carlo(Tm, qm, photons=ns.photons, seed=1, method=meth)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            load = os.getloadavg()[0]
            verdict = "yes" if dt <= 60 else "wall no, CPU " + ("yes" if dc <= 60 else "no")
            out.append(f"| {meth}, T = {Tm:g}, q = {qm:g} (mean {r.orders_mean:.0f} steps per "
                       f"path) | {r.photons:,} | {dt:.1f} | {dc:.1f} | {load:.1f} | {verdict} |")
        out.append("")
        out.append("(one run of each, not repeated: on this 2-core machine shared by several "
                   "developers the wall time depends mostly on the load; the CPU time of the "
                   "process is the fairer number)")
    if ns.no_mc and DOC.exists():
        # keep the oracle rows of the previous run (the kernels were re-measured only)
        old = DOC.read_text(encoding="utf-8")
        if START in old and "| oracle |" in old:
            block = old[old.index(START):old.index(END)]
            out += ["", "Oracle (from an earlier run of this script):", ""]
            out += block[block.index("| oracle |"):].rstrip().splitlines()
    table = "\n".join(out)
    print(table)
    if DOC.exists():
        text = DOC.read_text(encoding="utf-8")
        if START in text and END in text:
            text = text[: text.index(START)] + f"{START}\n{table}\n{END}" + \
                text[text.index(END) + len(END):]
            DOC.write_text(text, encoding="utf-8")
            print(f"updated {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
