"""Throughput of describe + match, and the thesis's k-vs-C compute-time comparison.

* A database of 10 000 feature vectors (P, the thesis's Table 1.4 orders) from 64 × 64 crops of
  scikit-image's bundled images, and 1000 queries (contrast-changed copies of 1000 of those
  crops, so the right answer is known): the time to describe the 1000 queries (one batched
  moment product) and to match them against the 10 000 vectors. Target: < 1 s together.
* k, P, C and E1 on the full-size 512 × 512 moon (thesis: 0.047 s for k, 31 s for C).

Medians of several runs. Results go between the ``<!-- bench-matching -->`` markers of
``docs/invariance.md`` (the rest of that page is written by ``invariance_report.py``).

Usage::

    python benchmarks/bench_matching.py [--no-doc]
"""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

# Single-threaded BLAS: when the cores are busy, multi-threaded BLAS stalls small products
# for tens of milliseconds, which would measure the load, not the code.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from veil import experiments  # noqa: E402
from veil.matching import Descriptor, describe, match  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "invariance.md"
START, END = "<!-- bench-matching:start -->", "<!-- bench-matching:end -->"


def crops(n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` distinct ``size``² crops (no position drawn twice) of the bundled images."""
    ims = list(experiments.bundled_images(size=256).values())
    out = np.empty((n, size, size))
    per = -(-n // len(ims))
    k = 0
    for im in ims:
        h, w = im.shape[0] - size + 1, im.shape[1] - size + 1
        for pos in rng.choice(h * w, min(per, n - k, h * w), replace=False):
            y, x = divmod(int(pos), w)
            out[k] = im[y:y + size, x:x + size]
            k += 1
    if k < n:
        raise RuntimeError("not enough distinct crops")
    return out + 1e-3  # no all-zero crop


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def run(repeats: int = 5) -> dict:
    rng = np.random.default_rng(0)
    desc = Descriptor("central")
    db_imgs = crops(10_000, 64, rng)
    db = describe(db_imgs, desc)
    pick = rng.choice(len(db_imgs), 1000, replace=False)
    queries = db_imgs[pick] * rng.uniform(0.5, 2.0, (1000, 1, 1))
    t_desc, qf = median_time(lambda: describe(queries, desc), repeats)
    t_match, (idx, _) = median_time(lambda: match(qf, db, 1, descriptor=desc), repeats)
    # a hit: the query's own crop, or a pixel-identical one (flat regions repeat)
    same = np.all(db_imgs[idx[:, 0]] == db_imgs[pick], axis=(1, 2))
    acc = float(np.mean((idx[:, 0] == pick) | same))
    t_match5, _ = median_time(lambda: match(qf, db, 5, descriptor=desc), repeats)
    timing = experiments.k_vs_c_timing(repeats=max(repeats, 15))
    return {"describe_1000": t_desc, "match_1000x10000": t_match, "match_top5": t_match5,
            "top1": acc, "timing": timing, "features": desc.n_features}


def markdown(res: dict) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [
        START,
        "### Matching throughput",
        "",
        f"Measured by `benchmarks/bench_matching.py` on this machine ({cpu}, "
        f"{os.cpu_count()} cores shared with other jobs, single-threaded BLAS; medians of 5 "
        "runs, so treat them as upper bounds). Descriptor: P at the Table 1.4 orders "
        f"({res['features']} features), 64 × 64 images.",
        "",
        "| step | seconds |",
        "|---|---|",
        f"| describe 1000 query images (one batched moment product) | {res['describe_1000']:.3f} |",
        f"| match 1000 queries against 10 000 vectors, k = 1 | {res['match_1000x10000']:.3f} |",
        f"| match, k = 5 | {res['match_top5']:.3f} |",
        f"| **describe + match (target < 1 s)** | "
        f"**{res['describe_1000'] + res['match_1000x10000']:.3f}** |",
        "",
        f"The 1000 queries (contrast-changed database crops) retrieve their own crop (or a "
        f"pixel-identical one) with top-1 = {100 * res['top1']:.1f} %.",
        "",
        "### k against Flusser's C: compute time (thesis: 0.047 s for k, 31 s for C)",
        "",
        "One 512 × 512 image (the bundled moon), median of 15 calls per family, the families "
        "taking turns, single-threaded BLAS:",
        "",
        "| family | orders | seconds (veil) | seconds (thesis) |",
        "|---|---|---|---|",
    ]
    for r in res["timing"].itertuples():
        th = "—" if np.isnan(r.thesis_seconds) else f"{r.thesis_seconds:g}"
        lines.append(f"| {r.family} | {r.orders} | {r.seconds:.4f} | {th} |")
    t = res["timing"].set_index("family")["seconds"]
    ratio = t["blur"] / t["mellin"]
    if ratio >= 10:
        cost = f"k is cheaper than C here by {ratio:.0f}×"
    elif ratio > 1.25:
        cost = f"k is cheaper than C here by {ratio:.1f}×, not by orders of magnitude"
    elif ratio >= 0.8:
        cost = "k and C cost about the same here"
    else:
        cost = f"C is even cheaper than k here ({1 / ratio:.1f}×)"
    lines += [
        "",
        f"In veil every family is one pass of moments (two matrix products) plus a small "
        f"recursion on the moment table, so C costs {ratio:.1f}× the time of k, not the ~660× "
        "of the thesis (0.047 s against 31 s): the thesis's gap came from its implementation "
        f"of C, not from the invariant; {cost}. (Absolute times depend on the machine's load; "
        "the ratio is the meaningful number.)",
        END,
    ]
    return "\n".join(lines)


def update_doc(block: str) -> None:
    text = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    if START in text and END in text:
        head, rest = text.split(START, 1)
        _, tail = rest.split(END, 1)
        text = head + block + tail
    else:
        text = text.rstrip() + "\n\n## Performance of matching\n\n" + block + "\n"
    DOC.write_text(text, encoding="utf-8")


def main() -> int:
    res = run()
    block = markdown(res)
    print(block)
    if "--no-doc" not in sys.argv:
        update_doc(block)
    return 0


if __name__ == "__main__":
    sys.exit(main())
