"""Write docs/invariance.md: which invariant descriptor survives which degradation (SPEC §3).

Runs :func:`veil.experiments.invariance_report` on the bundled scikit-image images (every
family at its default orders, every registered degradation at three strengths, plus the
combination), a second, smaller run with low-order variants under noise, and the analogues of
the thesis's Tables 1.1, 1.4, 1.5, 1.6 and its B and Z experiments; then writes the page. The
matching-throughput block between the ``<!-- bench-matching -->`` markers is kept (filled by
``bench_matching.py``).

Usage::

    python benchmarks/invariance_report.py [--repeats 3] [--size 128]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

# Single-threaded BLAS: when the cores are busy, multi-threaded BLAS stalls small products
# for tens of milliseconds, which would measure the load, not the code.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from veil import experiments  # noqa: E402
from veil.experiments import DEGRADATIONS  # noqa: E402
from veil.matching import FAMILIES, Descriptor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "invariance.md"
START, END = "<!-- bench-matching:start -->", "<!-- bench-matching:end -->"

SYMBOL = {f: FAMILIES[f][1] for f in FAMILIES}
LABEL = {"mellin": "k", "central": "P", "combined": "B", "complex": "Z", "hu": "Hu",
         "blur": "C", "blur_ratio": "E1 ratio", "blur_combined": "E1 comb."}
ORDER = list(FAMILIES)
THESIS = ("mellin", "central", "combined")
E1 = ("blur_ratio", "blur_combined")

LOW_ORDER = {
    "P low (s+v ≤ 5)": Descriptor("central", [(2, 1), (3, 0), (3, 2), (4, 1), (5, 0)]),
    "B low": Descriptor("combined", [(2, 1), (3, 0), (3, 1), (4, 1)]),
    "Z low": Descriptor("complex", [(2, 1), (2, 0), (3, 1), (3, 0)]),
    "E1 ratio low (3, 5)": Descriptor("blur_ratio", [(3, 0), (2, 1), (5, 0), (4, 1), (3, 2)]),
}


def strength_label(deg: str, s: float) -> str:
    if deg == "rotation":
        return f"{math.degrees(s):.0f}°"
    if deg == "combination":
        return f"level {s:g}"
    return f"{s:g}"


def pct(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{100 * x:.0f}"


def top1_table(df: pd.DataFrame, cols: list[str], labels: dict[str, str]) -> str:
    head = "| degradation | strength | " + " | ".join(labels[c] for c in cols) + " |"
    lines = [head, "|---|---|" + "---|" * len(cols)]
    for (deg, s), g in df.groupby(["degradation", "strength"], sort=False):
        vals = g.set_index("key").top1.reindex(cols)
        best = vals.max()
        cells = []
        for c in cols:
            v = vals[c]
            ex = bool(g.set_index("key").exact.get(c, False))
            txt = pct(v) + ("*" if ex else "")
            cells.append(f"**{txt}**" if np.isclose(v, best) else txt)
        lines.append(f"| {deg} | {strength_label(deg, s)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def value_table(df: pd.DataFrame, cols: list[str], labels: dict[str, str], col: str,
                fmt: str) -> str:
    head = "| degradation | strength | " + " | ".join(labels[c] for c in cols) + " |"
    lines = [head, "|---|---|" + "---|" * len(cols)]
    for (deg, s), g in df.groupby(["degradation", "strength"], sort=False):
        vals = g.set_index("key")[col].reindex(cols)
        cells = ["—" if not np.isfinite(v) else format(v, fmt) for v in vals]
        lines.append(f"| {deg} | {strength_label(deg, s)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def winners(df: pd.DataFrame, n_queries: int) -> tuple[str, dict[str, str]]:
    """Per degradation: the family with the best mean top-1 (ties: smaller deviation).

    E1 and the best of k, P, B tie when their mean top-1 differ by at most one query per cell.
    """
    lines = ["| degradation | winner (mean top-1 over the 3 strengths) | runner-up | "
             "best of k, P, B | best E1 | E1 vs k, P, B |", "|---|---|---|---|---|---|"]
    verdict = {}
    for deg, g in df.groupby("degradation", sort=False):
        m = g.groupby("key").agg(top1=("top1", "mean"),
                                 dev=("median_rel_deviation", "median"))
        m = m.sort_values(["top1", "dev"], ascending=[False, True])
        first, second = m.index[0], m.index[1]
        th = m.loc[list(THESIS)].sort_values(["top1", "dev"], ascending=[False, True])
        e1 = m.loc[list(E1)].sort_values(["top1", "dev"], ascending=[False, True])
        t_best, e_best = th.index[0], e1.index[0]
        dt, de = th.top1.iloc[0], e1.top1.iloc[0]
        if abs(de - dt) <= 1.0 / n_queries + 1e-9:
            v = "tie" if max(de, dt) >= 0.5 else "tie (both fail)"
        else:
            v = "E1 better" if de > dt else "E1 worse"
        verdict[deg] = v
        lines.append(f"| {deg} | {LABEL[first]} ({pct(m.top1.iloc[0])} %) | "
                     f"{LABEL[second]} ({pct(m.top1.iloc[1])} %) | {LABEL[t_best]} "
                     f"({pct(dt)} %) | {LABEL[e_best]} ({pct(de)} %) | {v} |")
    return "\n".join(lines), verdict


def thesis_block(tab: experiments.ThesisTable, digits: int = 5) -> str:
    vals = tab.values
    lines = ["| feature | " + " | ".join(vals.columns) + " |",
             "|---|" + "---|" * len(vals.columns)]
    for name, row in vals.iterrows():
        cells = ["n/a" if not np.isfinite(v) else f"{v:.{digits}g}" for v in row]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    imgs = "; ".join(f"{k} {v}" for k, v in tab.images.items())
    s = tab.summary
    summ = ["| feature | within-class spread (std of value/original) | max within | "
            "min foreign | variance ratio |", "|---|---|---|---|---|"]
    for name, r in s.iterrows():
        if not np.isfinite(r.within_rel_std):
            summ.append(f"| {name} | n/a | n/a | n/a | n/a |")
            continue
        summ.append(f"| {name} | {r.within_rel_std:.2e} | {r.within_max_rel_dev:.2e} | "
                    f"{r.foreign_min_rel_dev:.2e} | {r.variance_ratio:.3g} |")
    top1 = s.top1.dropna()
    t1 = f"{100 * top1.iloc[0]:.0f} %" if len(top1) else "n/a"
    return ("\n".join(lines) + f"\n\nImages: {imgs}.\n\n" + "\n".join(summ)
            + f"\n\nTop-1 of every image against the originals: {t1}; compute time "
              f"{1e3 * tab.seconds_per_image:.2f} ms per image.\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    t_all = time.perf_counter()
    images = experiments.bundled_images(size=args.size)
    fams = [Descriptor(f) for f in ORDER]
    df = experiments.invariance_report(images, fams, repeats=args.repeats, seed=args.seed,
                                       size=args.size)
    df["key"] = df["family"]
    t_main = time.perf_counter() - t_all

    low_fams = [Descriptor(f) for f in ("central", "combined", "complex", "blur_ratio")]
    low_fams += list(LOW_ORDER.values())
    low = experiments.invariance_report(images, low_fams, ["noise", "noise_canvas",
                                                           "combination"],
                                        repeats=args.repeats, seed=args.seed, size=args.size)
    keys = ["central", "combined", "complex", "blur_ratio", *LOW_ORDER]
    low["key"] = [keys[i % len(keys)] for i in range(len(low))]
    low_labels = {**LABEL, **{k: k for k in LOW_ORDER}}

    tables = {
        "1.1": experiments.thesis_table_1_1(),
        "1.4": experiments.thesis_table_1_4(),
        "1.5": experiments.thesis_table_1_5(),
        "B": experiments.thesis_combined(),
        "Z": experiments.thesis_complex(),
    }
    flusser = experiments.thesis_flusser_comparison()
    t_total = time.perf_counter() - t_all

    win_table, verdict = winners(df, len(images) * args.repeats)
    combo = df[df.degradation == "combination"]
    combo_best = combo.loc[combo.groupby("strength").top1.idxmax()]
    combo_low = low[low.degradation == "combination"]
    canvas = experiments.common_canvas(images, growth=1.2)
    side = next(iter(canvas.values())).shape[0]

    order_rows = []
    for f in ORDER:
        d = Descriptor(f)
        o = "Hu's φ1–φ7" if d.orders is None else " ".join(f"({s:g},{v:g})" for s, v in d.orders)
        order_rows.append(f"| {LABEL[f]} (`{f}`) | {o} |")
    deg_rows = [f"| {k} | {', '.join(strength_label(k, s) for s in v.strengths)} | "
                f"{v.description} | {', '.join(LABEL[f] for f in v.exact_for) or '—'} |"
                for k, v in DEGRADATIONS.items()]

    p_c = flusser["P"].summary
    c_c = flusser["C"].summary
    odd = [i for i in c_c.index if np.isfinite(c_c.loc[i, "within_rel_std"])]
    p_odd = [i.replace("C", "P") for i in odd]
    t11 = tables["1.1"].summary

    def mean_top1(fam: str, deg: str) -> float:
        return float(df[(df.family == fam) & (df.degradation == deg)].top1.mean())

    e1_better = [d for d, v in verdict.items() if v == "E1 better"]
    blur8 = df[(df.degradation == "gaussian_blur") & (df.strength == df[
        df.degradation == "gaussian_blur"].strength.max())].set_index("family")
    dev_p_blur = f"{blur8.loc['central', 'median_rel_deviation']:.1e}"
    top1_p_blur8 = float(blur8.loc["central", "top1"])
    top1_e1_blur8 = float(blur8.loc[list(E1), "top1"].max())
    top1_b_blur8 = float(blur8.loc["combined", "top1"])
    top1_k_blur8 = float(blur8.loc["mellin", "top1"])
    e1_worse = [d for d, v in verdict.items() if v == "E1 worse"]
    e1_tie = [d for d, v in verdict.items() if v.startswith("tie")]

    def best_of(deg: str) -> str:
        m = df[df.degradation == deg].groupby("family").top1.mean().sort_values()
        top = m[m >= m.iloc[-1] - 1e-9].index
        return ", ".join(LABEL[f] for f in ORDER if f in top) + f" ({pct(m.iloc[-1])} %)"

    worst_combo = combo.groupby("strength").top1.max().min()
    cm = combo.groupby("family").top1.mean().sort_values(ascending=False)
    combo_rank = ", ".join(f"{LABEL[f]} {pct(v)} %" for f, v in cm.items())
    sc = df[(df.degradation == "scaling") & (df.family == "blur")]
    c_scale15 = pct(float(sc[sc.strength == sc.strength.max()].top1.iloc[0]))
    low_p_combo = float(low[(low.key == "P low (s+v ≤ 5)")
                            & (low.degradation == "combination")].top1.mean())
    summary = "\n".join([
        f"* **Target {'met' if worst_combo >= 0.95 else 'NOT met'}:** under the combination "
        f"the best family reaches at least {pct(worst_combo)} % top-1 at every level (target "
        f"≥ 95 %). Mean over the three levels: {combo_rank}; the low-order P variant "
        f"(s + v ≤ 5) gets {pct(low_p_combo)} %.",
        f"* **Similarity transforms:** Z and Hu are the only rotation-proof families "
        f"(best under rotation: {best_of('rotation')}); Hu is not contrast invariant "
        f"({pct(mean_top1('hu', 'contrast'))} % under contrast).",
        f"* **Anisotropic scaling and stretching:** B and E1 combined (exact) and, "
        f"empirically, C/μ00 (best: {best_of('stretching')} under stretching).",
        "* **Blur:** every family keeps at least "
        f"{pct(df[df.degradation.str.endswith('_blur')].top1.min())} % top-1 under Gaussian "
        "blur up to σ = 8 px and pillbox blur up to radius 10 px on 128-px images; only C and "
        "E1 are exact.",
        f"* **Noise:** k is the most robust ({pct(mean_top1('mellin', 'noise_canvas'))} % with "
        "noise over the whole zero canvas) but k is not translation invariant "
        f"({pct(mean_top1('mellin', 'translation'))} % under translation); the central-moment "
        "families need the object segmented (noise only on its frame).",
        "* **E1 vs k, P, B:** E1 "
        + (f"beats the best of k, P, B under {', '.join(e1_better)}" if e1_better else
           "never beats the best of k, P, B by more than one query per cell here")
        + f"; it loses under {', '.join(e1_worse) or 'nothing'}.",
    ])

    existing = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    bench = ""
    if START in existing and END in existing:
        bench = START + existing.split(START, 1)[1].split(END, 1)[0] + END
    else:
        bench = (START + "\n_Run `python benchmarks/bench_matching.py` to fill this "
                 "section._\n" + END)

    fam_labels = {f: LABEL[f] for f in ORDER}
    batch = np.stack(list(canvas.values()))
    per_image = {}
    for f in ORDER:
        d = Descriptor(f)
        d.compute(batch[:1])
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            d.compute(batch)
            ts.append(time.perf_counter() - t0)
        per_image[f] = float(np.median(ts)) / len(batch)
    times = ", ".join(f"{LABEL[f]} {1e3 * per_image[f]:.2f} ms" for f in ORDER)
    text = f"""# Invariance report: which descriptor survives which degradation

This page is written by `benchmarks/invariance_report.py` (whole run: {t_total:.0f} s on a
2-core machine shared with other jobs; {t_main:.0f} s of it for the main table). Every number
below was measured by that script; rerun it to regenerate the page. It is the thesis's chapter-1
experiment made systematic (SPEC §3): the thesis showed a handful of images per descriptor, here
every descriptor family meets every degradation at three strengths on a database of
{len(images)} distinct images.

**How to read it.** A *query* is a degraded copy of one database image; it is *retrieved* when
its nearest database entry (`veil.matching.match`: sign-preserving log of the invariants,
standardized per feature over the database, Z phases on the circle) is its original. *Top-1* is
the fraction of queries retrieved ({len(images)} images × {args.repeats} random draws per
strength = {len(images) * args.repeats} queries per cell, so one miss is
{100 / (len(images) * args.repeats):.1f} points). An asterisk marks families that are *exactly*
invariant to that degradation in the continuous domain; the others are at best approximately
invariant.

## Summary

{summary}

## Set-up

* Images: `{", ".join(images)}` from `skimage.data` (gray via BT.709 luminance, longest side
  {args.size} px), each embedded in the centre of one common {side} × {side} zero canvas
  (1.2 × the largest diagonal: every image survives any rotation, and the geometric
  degradations grow the frame when they need more, so no object ever leaves it — moments need
  the whole object). Excluded: `cat` (the same picture as `chelsea`), `checkerboard`,
  `shepp_logan_phantom` and `colorwheel` (symmetric: some ratio denominators vanish, the
  features are undefined).
* Seed {args.seed}; every random choice (shift direction, sign of an angle, of a log-scale
  factor, noise) comes from it.
* Families, at their default orders (the thesis's tables for k and P; `veil.invariants` for the
  others):

| family | orders (s, v) |
|---|---|
{chr(10).join(order_rows)}

* Degradations (`veil.experiments.DEGRADATIONS`; add more with
  `veil.experiments.register_degradation`):

| degradation | strengths | what | exactly invariant families |
|---|---|---|---|
{chr(10).join(deg_rows)}

## Retrieval top-1 (%)

Best family per row in bold; `*` = exactly invariant.

{top1_table(df, ORDER, fam_labels)}

## Which family wins, per degradation

{win_table}

**E1 against the thesis's k, P, B.** E1 (the blur-ratio invariants of SPEC §2, Flusser's C
made contrast- and scale-free by the thesis's ratio construction) beats the best of k, P, B
under {", ".join(e1_better) or "no degradation"}; ties (within one query per cell) under
{", ".join(e1_tie) or "none"}; loses under {", ".join(e1_worse) or "none"}. Its exact blur
invariance shows in the deviations (rounding level, against {dev_p_blur} for P at Gaussian
σ = 8 px) and pays in retrieval only where the approximate invariants start to miss
(P: {pct(top1_p_blur8)} %, B: {pct(top1_b_blur8)} %, E1: {pct(top1_e1_blur8)} % top-1 at
σ = 8 px — though k, the best of the three there, still reaches {pct(top1_k_blur8)} %, which
is why the verdict is a tie). It multiplies C's
noise (two ratios of moments up to order 7 for the default E1 ratio orders), so it is the more
fragile one under noise.

## The combination (target: best family ≥ 95 % top-1)

Contrast × Gaussian blur σ ≤ 3 px × translation × scaling × noise on the image's frame:

| level | best family | top-1 |
|---|---|---|
{chr(10).join(f"| {strength_label('combination', r.strength)} | {LABEL[r.family]} | "
              f"{pct(r.top1)} % |" for r in combo_best.itertuples())}

C/μ00 is not scale invariant (under scaling by r, C(p, q)/μ00 changes by r^(p+q)), yet it does
well here and under anisotropic scaling: in the log domain of the matching a scaling is a shift
of about (p + q)·log r, small for r ≤ 1.3 compared with the spread of C between images. At the
largest uniform scaling of the main table (r = 1.5) it drops to {c_scale15} % top-1.

## Median relative deviation of the features

`|f(query) − f(original)| / |f(original)|`, median over images, draws and features (for Z the
circular phase difference over π). 0 = exactly invariant on the pixel grid.

{value_table(df, ORDER, fam_labels, "median_rel_deviation", ".2g")}

## Discrimination: between/within-class variance ratio

Thesis eqs. 1.34–1.35, classes = the images, samples = each original and its degraded copies,
in the matching's signed-log domain (Z: phases unwrapped around the original's); median over
the features. Large = the feature moves less under the degradation than it differs between
images. Ratios of 10²⁵ and more mean the within-class spread is rounding error (an exact
invariance on the grid); they rank nothing beyond "exact".

{value_table(df, ORDER, fam_labels, "variance_ratio", ".3g")}

## Compute time

Per image, one batched `describe` of the {len(images)} database canvases ({side} × {side}),
median of 5 runs: {times}. (The report's `seconds_per_image` column times every cell, including
queries whose frames grew and are described one by one; it is noisier.)

## Noise: on the frame or on the whole canvas, and the order of the features

The moment invariants assume an object on a zero background. When noise covers only the image's
frame (`noise`, and the combination) the default families survive; when it also covers the zero
background (`noise_canvas`: what an unsegmented frame gives) far-away noisy pixels carry large
weights (`x^p y^q` with p + q up to 25 for P(12,13)) and the high-order central-moment features
break down (k, whose Mellin sums have no cancelling signs, and the low-order Hu and C hold up
best; see the main table). Low-order variants (labelled *low*) trade discrimination for
robustness:

{top1_table(low, keys, low_labels)}

## The thesis's tables, regenerated

The moon of `skimage.data` is the class of interest (the thesis used a moon photograph, its
Figure 1.3); other bundled images are the foreign images. Blur "k × k" is a Gaussian whose ±3σ
spans the kernel (the thesis does not say which kernel it used); noise σ in grey levels of an
8-bit image. Our images differ from the thesis's, so the values do; the *shape* of the result is
what compares. "Within-class spread" is the thesis's normalized standard deviation (value
divided by the original's value).

### Table 1.1 analogue: k(s, v) (contrast, blur, noise)

{thesis_block(tables["1.1"])}
### Table 1.4 analogue: P(s, v) (contrast, translation, scaling, blur)

{thesis_block(tables["1.4"])}
### Table 1.5 analogue: P(s, v) among foreign images

{thesis_block(tables["1.5"])}
### Tables 1.3 / 1.6 analogue: P(s, v) against Flusser's C(s, v)

Same images as Table 1.5. C is normalized by μ00 (contrast invariant; the thesis's C was not,
which is why it calls C unsuited to contrast changes); n/a where s + v is even (C ≡ 0, the
thesis's "0 (n/a)").

{thesis_block(flusser["C"], 4)}
### B(s, v) experiment (§1.5.3; its table did not survive the OCR)

{thesis_block(tables["B"])}
### Z(p, q) experiment (§1.5.4; its table did not survive the OCR)

Values are phases of Z in radians; spreads are circular differences over π.

{thesis_block(tables["Z"])}
## Where we agree with the thesis, and where we do not

* **Agrees — k, P are stable under contrast and blur and separate foreign images.** In the
  Table 1.1 analogue every moon variant stays within {100 * t11.within_max_rel_dev.max():.2f} %
  of the original's k (the thesis's Table 1.1: up to about 4 %, e.g. k(2,12) from 49.0 to
  50.8), and all {len(tables["1.1"].images)}
  images are assigned to the right class. Contrast is exact (image (e) equals (a) to rounding).
* **Agrees, with the honesty note — blur invariance of k, P, B is approximate.** Their median
  deviation grows with the blur width (table above), as SPEC §2 predicts for ordinary
  convolution; the thesis's own tables show a drift of a few per cent (Table 1.4: P(13,3)
  from 9.97 to 10.63). It is small enough for retrieval here
  ({pct(mean_top1("central", "gaussian_blur"))} % mean top-1 for P under Gaussian blur up to
  σ = 8 px), because the blur stays small compared with the differences between images.
* **Disagrees — P against C (Tables 1.3 / 1.6).** The thesis reports a smaller normalized spread
  for its descriptor than for C. With an exact implementation C is *exactly* blur invariant: its
  within-class spread here is {c_c.loc[odd, "within_rel_std"].max():.1e} (rounding) against
  {p_c.loc[p_odd, "within_rel_std"].min():.1e}–{p_c.loc[p_odd, "within_rel_std"].max():.1e} for
  P at the same orders. The thesis's C values vary by 5–10 % within a class (Table 1.3:
  C(6,7) from −6.96 to −7.73 × 10⁻⁴⁴ over one focus series), which an exact C cannot do under
  blur with the whole object in the frame. Likely causes: real defocus crossing the frame
  border (Figure 1.2 is a photographed focus series; C's exactness needs the whole blurred
  object inside the frame, P's approximate invariance degrades more gracefully), or raw
  pixel-unit moments at order 13 losing precision. What holds is that C vanishes at even
  orders ("0 (n/a)") and, unnormalized, is not contrast invariant — hence E1. On
  discrimination the thesis found C's variance ratio at (9,2) larger than P's (3.22 × 10¹⁴
  against 2.77 × 10⁷); so do we ({c_c.loc["C(9,2)", "variance_ratio"]:.2g} against
  {p_c.loc["P(9,2)", "variance_ratio"]:.2g}), for the same reason: C's within-class spread
  is rounding.
* **Disagrees — compute time.** The thesis reports 0.047 s for k against 31 s for C; in veil
  both are one moment pass and cost within a small factor of each other (see the timing table
  below).
* **Not claimed by the thesis, measured here.** k is not translation invariant (its top-1
  under translation is {pct(mean_top1("mellin", "translation"))} % on average) and degrades
  under scaling about the frame centre; P and B are not rotation invariant; Z and Hu are. Hu is
  not contrast invariant.
* **Noise.** The thesis found k robust to additive noise (Table 1.1, images h, i, l, m). That
  holds here, even more than the thesis says: k keeps {pct(mean_top1("mellin", "noise"))} %
  mean top-1 with noise on the frame and {pct(mean_top1("mellin", "noise_canvas"))} % with
  noise on the whole canvas, because its Mellin sums weigh every pixel positively from the
  image corner (nothing cancels), whereas central moments are small differences of large
  terms. The central-moment families survive noise on the frame (P
  {pct(mean_top1("central", "noise"))} %, Z {pct(mean_top1("complex", "noise"))} %) but not on
  the zero background an object is embedded in (P {pct(mean_top1("central", "noise_canvas"))} %,
  Z {pct(mean_top1("complex", "noise_canvas"))} %): they need a segmented object.

## Performance of matching

{bench}
"""
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text(text, encoding="utf-8")
    print(f"wrote {DOC} in {time.perf_counter() - t_all:.0f} s")
    print(combo_best[["strength", "family", "top1"]].to_string())
    print(combo_low.pivot_table(index="strength", columns="key", values="top1"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
