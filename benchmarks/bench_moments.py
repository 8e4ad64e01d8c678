"""Benchmark of the moment engine and invariant families against scikit-image.

Prints a markdown table (medians of repeated runs, all in one process); with ``--write`` also
writes it to ``docs/performance.md``.

    .venv/bin/python benchmarks/bench_moments.py [--repeats 7] [--write]

(a) every invariant family at every order s, v ≤ 16 on a 1024 × 1024 float64 image
    (``veil.invariants.all_invariants``) vs ``skimage.measure.moments_central(img, order=16)``;
(b) a batch of 64 images of 256 × 256: ``central_moments(batch, 16)`` and the full invariant
    table vs a Python loop of scikit-image calls;
(c) Flusser–Suk C(p, q) for every p, q ≤ 16 with p + q odd on the 1024 × 1024 image;
(d) precision of the order-16 central moments against an exact rational reference.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import skimage
import skimage.measure as skm
from skimage import data
from skimage.transform import resize

import veil
from veil import invariants as inv
from veil.moments import central_moments


def paired(veil_func, peer_func, repeats):
    """Alternate veil and peer calls so both see the same machine load (shared 2 cores).

    Returns the median veil time, the median peer time and the median of the per-pair
    speed-ups ``peer / veil``, which is the most load-robust figure.
    """
    veil_func(), peer_func()  # warm-up (caches, allocator)
    tv, tp = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        veil_func()
        t1 = time.perf_counter()
        peer_func()
        t2 = time.perf_counter()
        tv.append(t1 - t0)
        tp.append(t2 - t1)
    ratio = statistics.median(p / v for p, v in zip(tp, tv))
    return statistics.median(tv), statistics.median(tp), ratio, min(tv), min(tp)


def exact_central(img_u8: np.ndarray, order: int):
    """Exact central moments (fractions) of ``img / 255`` and the bounds Σ|X^p Y^q| f."""
    H, W = img_u8.shape
    f = [[Fraction(int(v), 255) for v in row] for row in img_u8]
    xs = [Fraction(2 * j + 1, 2) for j in range(W)]
    ys = [Fraction(2 * i + 1, 2) for i in range(H)]
    m00 = sum(sum(r) for r in f)
    xc = sum(sum(r[j] for r in f) * xs[j] for j in range(W)) / m00
    yc = sum(sum(f[i]) * ys[i] for i in range(H)) / m00
    X = [[(x - xc) ** p for x in xs] for p in range(order + 1)]
    Y = [[(y - yc) ** q for y in ys] for q in range(order + 1)]
    S = [[sum(f[i][j] * X[p][j] for j in range(W)) for p in range(order + 1)] for i in range(H)]
    Sa = [[sum(f[i][j] * abs(X[p][j]) for j in range(W)) for p in range(order + 1)]
          for i in range(H)]
    mu = [[sum(Y[q][i] * S[i][p] for i in range(H)) for q in range(order + 1)]
          for p in range(order + 1)]
    bound = [[sum(abs(Y[q][i]) * Sa[i][p] for i in range(H)) for q in range(order + 1)]
             for p in range(order + 1)]
    return mu, bound


def max_rel_error(approx: np.ndarray, exact, bound) -> float:
    n = approx.shape[0]
    return max(float(abs(Fraction(float(approx[p, q])) - exact[p][q]) / bound[p][q])
               for p in range(n) for q in range(n))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed runs per case (median)")
    ap.add_argument("--write", action="store_true", help="write docs/performance.md")
    ap.add_argument("--append", action="store_true",
                    help="append this run to docs/performance.md as a further section")
    args = ap.parse_args(argv)
    R = max(5, args.repeats)

    big = resize(data.camera() / 255.0, (1024, 1024), anti_aliasing=True)
    big = np.ascontiguousarray(big, dtype=np.float64)
    rng = np.random.default_rng(0)
    small = resize(data.camera() / 255.0, (256, 256), anti_aliasing=True)
    batch = np.clip(small[None] * rng.uniform(0.5, 1.5, (64, 1, 1))
                    + 0.05 * rng.standard_normal((64, 256, 256)), 0, None)
    odd16 = [(p, q) for p in range(17) for q in range(17) if (p + q) % 2 == 1]

    rows = []
    load0 = os.getloadavg()

    def add(case, what, func, peer_what, peer, target):
        t, tp, speed, best, best_peer = paired(func, peer, R)
        rows.append((case, what, t, peer_what, tp, speed, best_peer / best, target))

    def sk16():
        return skm.moments_central(big, order=16)

    def separate():
        o = [(s, v) for s in range(17) for v in range(17)]
        inv.mellin_invariant(big, [(s, v) for s, v in o if s and v])
        inv.central_invariant(big, o)
        inv.combined_invariant(big, o)
        inv.complex_invariant(big, o)
        inv.hu_invariants(big)
        inv.blur_invariants(big, odd16)
        inv.blur_ratio_invariant(big, odd16)
        inv.blur_combined_invariant(big, odd16)

    def sk_loop():
        return [skm.moments_central(im, order=16) for im in batch]

    sk_name = "skimage moments_central(order=16)"
    add("(a) 1024², s, v ≤ 16", "all_invariants: k, P, B, Z, Hu, C, E1 (all orders)",
        lambda: inv.all_invariants(big, 16), sk_name, sk16, "veil ≤ skimage")
    add("(a) 1024², s, v ≤ 16", "the 8 family functions called one by one", separate,
        sk_name, sk16, "(informative)")
    add("(a) 1024², order 16", "central_moments(order=16)", lambda: central_moments(big, 16),
        sk_name, sk16, "(informative)")
    add("(b) 64 × 256²", "central_moments(batch, 16)", lambda: central_moments(batch, 16),
        "loop of skimage moments_central(order=16)", sk_loop, "≥ 5× faster")
    add("(b) 64 × 256²", "all_invariants(batch, 16)", lambda: inv.all_invariants(batch, 16),
        "loop of skimage moments_central(order=16)", sk_loop, "(informative)")
    add("(c) 1024²", f"blur_invariants: all {len(odd16)} C(p,q), p, q ≤ 16",
        lambda: inv.blur_invariants(big, odd16), sk_name, sk16, "(informative)")
    load1 = os.getloadavg()

    # (d) -----------------------------------------------------------------------------------
    img_u8 = (resize(data.camera(), (48, 48), anti_aliasing=True, preserve_range=True)
              .round().astype(np.uint8))
    exact, bound = exact_central(img_u8, 16)
    img = img_u8 / 255.0
    e_veil = max_rel_error(central_moments(img, 16), exact, bound)
    e_sk = max_rel_error(skm.moments_central(img, order=16).T, exact, bound)
    e_skc = max_rel_error(skm.moments_central(img, center=skm.centroid(img), order=16).T,
                          exact, bound)

    header = ["case", "veil", "time (ms)", "peer", "peer time (ms)",
              "speed-up (median of pairs)", "best/best", "target"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for case, what, t, pw, tp, sp, bb, target in rows:
        lines.append(f"| {case} | {what} | {1e3 * t:.1f} | {pw} | {1e3 * tp:.1f} | "
                     f"{sp:.1f}× | {bb:.1f}× | {target} |")
    prec = [
        "| method (48 × 48 camera, order 16) | max error / Σ\\|X^p Y^q\\| f |",
        "|---|---|",
        f"| veil central_moments | {e_veil:.1e} |",
        f"| skimage moments_central(center=None) | {e_sk:.1e} |",
        f"| skimage moments_central(center=centroid) | {e_skc:.1e} |",
        f"| ratio skimage(center=None) / veil | {e_sk / e_veil:.1e} (target ≥ 1e3) |",
    ]
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    env = (f"OPENBLAS_NUM_THREADS={threads}; Python {platform.python_version()}, "
           f"NumPy {np.__version__}, scikit-image {skimage.__version__}, veil {veil.__version__}; "
           f"{os.cpu_count()} CPU(s); "
           f"medians of {R} alternating veil/peer runs after one warm-up, all in one process; "
           f"1-min load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end of the "
           "timings.")
    table = "\n".join(lines) + "\n\n" + "\n".join(prec) + "\n\n" + env + "\n"
    print(table)
    path = Path(__file__).resolve().parents[1] / "docs" / "performance.md"
    if args.write:
        path.write_text(PREAMBLE + f"## Run with OPENBLAS_NUM_THREADS={threads}\n\n" + table
                        + POSTSCRIPT, encoding="utf-8")
        print(f"wrote {path}", file=sys.stderr)
    elif args.append:
        with path.open("a", encoding="utf-8") as fh:
            fh.write(f"\n## Run with OPENBLAS_NUM_THREADS={threads}\n\n" + table)
        print(f"appended to {path}", file=sys.stderr)
    return 0


PREAMBLE = """# Performance of the moment engine

Generated by `benchmarks/bench_moments.py --write` (a second run with `--append`).
**The machine has 2 cores and was shared by several other developers' jobs during the runs**
(load averages are in each section), so absolute times are noisy. veil and its peer are timed
alternately, call by call, so each pair sees the same load; the speed-up column is the median
of the per-pair ratios; "best/best" is the ratio of the fastest runs of each (the least
disturbed by other jobs). One run uses the default BLAS threads (what a user gets), one
`OPENBLAS_NUM_THREADS=1` (multi-threaded BLAS suffers most from an oversubscribed machine).

Targets: (a) the whole invariant table in no more time than scikit-image takes for its
order-16 central moments alone; (b) the batch at least 5× faster than a loop of scikit-image
calls; (d) order-16 precision at least 1000× better than `moments_central(center=None)`.

"""

POSTSCRIPT = """
Notes. veil computes each table as two matrix products with Vandermonde matrices of centred,
L-normalized coordinates (SPEC §1); `all_invariants` does one central pass up to order
2·(16 + 1) = 34 (needed by the complex moments of Z) and derives every family from it (the raw
moments of k by the stable binomial shift from the centroid to the origin). The pass reads the
pixels twice: row sums (the y-centroid), then the one large product `Y · F` (35 powers of the
centred y), whose row 0 gives the column sums and so the x-centroid; the small second product
`· Xᵀ` computes only the triangle p + q ≤ 34 that the families use. Products of at most 2^26
multiply-adds per image run on one BLAS thread (threadpoolctl), because on this loaded machine
waking OpenBLAS's second thread cost more than the arithmetic: before that limit the table
took a median 15–30 ms with default threads against 3.7 ms on one. scikit-image with
`center=None` converts raw moments in pixel units to central ones by the binomial formula,
which cancels catastrophically at high orders; with an explicit centre it is accurate but
needs the centroid first. The precision reference is
exact rational arithmetic (`fractions.Fraction`) on a 48 × 48 uint8 image.
"""


if __name__ == "__main__":
    sys.exit(main())
