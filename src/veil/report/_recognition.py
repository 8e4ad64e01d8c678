"""Report sections on recognition: the descriptor table, the invariance report, thesis tables."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import experiments
from .._demo_table import descriptor_table
from ._context import ReportContext, new_figure, run_subsection
from ._markup import escape, figure_html, html_table, link_html, note_html


def section_descriptors(ctx: ReportContext) -> str:
    size = 64 if ctx.quick else 128
    rows = list(descriptor_table(size=size))
    csv_ = ctx.save_csv("descriptor_table.csv", rows)
    copies = list(dict.fromkeys(r["copy"] for r in rows))
    table = []
    for lab in dict.fromkeys(r["descriptor"] for r in rows):
        cells = {r["copy"]: r for r in rows if r["descriptor"] == lab}
        row: dict[str, Any] = {"descriptor": lab,
                               f"value on {copies[0]}": cells[copies[0]]["value"]}
        for c in copies[1:]:
            unit = " (rad)" if cells[c]["measure"] == "rad" else ""
            row[f"{c}{unit}"] = cells[c]["deviation"]
        table.append(row)
    ctx.summary["descriptors"] = rows
    return (html_table(table, f"The four thesis descriptors on scikit-image's camera ({size} px "
                       f"in a {2 * size} px zero canvas) and on degraded copies: the value on the "
                       "original, then the relative deviation (circular distance in radians for "
                       "arg Z) of each copy")
            + note_html("The table printed by <code>veil demo</code>. k is not translation "
                        "invariant (it is taken about the image origin); k, P and B are only "
                        "approximately blur invariant; of the four, only Z is rotation invariant. "
                        + link_html(csv_, "data (CSV)")))


_DEGRADATION_ORDER = ("contrast", "translation", "scaling", "anisotropic_scaling", "stretching",
                      "rotation", "gaussian_blur", "pillbox_blur", "noise", "combination")


def section_invariance(ctx: ReportContext) -> str:
    # The quick configuration: few, small images, one degraded query per image and
    # strength. Enough to show which family stays put and which does not; coarse top-1.
    if ctx.quick:
        names, size, repeats = list(experiments.DEFAULT_IMAGE_NAMES[:5]), 40, 1
    else:
        names, size, repeats = list(experiments.DEFAULT_IMAGE_NAMES), 96, 2
    images = experiments.bundled_images(names, size=size)
    df = experiments.invariance_report(images, repeats=repeats, seed=0)
    records = df.to_dict("records")
    csv_ = ctx.save_csv("invariance_report.csv", records)
    ctx.summary["invariance"] = {
        "images": names, "size": size, "repeats": repeats, "rows": len(records),
        "mean_top1": {str(k): float(v) for k, v in df.groupby("family")["top1"].mean().items()}}
    fams = list(dict.fromkeys(df["family"]))
    degs = [d for d in _DEGRADATION_ORDER if d in set(df["degradation"])]
    degs += [d for d in dict.fromkeys(df["degradation"]) if d not in degs]

    def pivot(col: str, agg: str) -> list[dict[str, Any]]:
        rows = []
        for f in fams:
            sub = df[df["family"] == f]
            row: dict[str, Any] = {"family": f}
            for d in degs:
                vals = sub[sub["degradation"] == d].sort_values("strength")[col]
                if len(vals):
                    v = vals.mean() if agg == "mean" else vals.iloc[-1]
                    row[d] = bool(v) if vals.dtype == bool else float(v)
            rows.append(row)
        return rows

    top1 = pivot("top1", "mean")
    dev = pivot("median_rel_deviation", "last")
    html_ = html_table(top1, "Top-1 retrieval accuracy, mean over the three strengths "
                       "(rows: descriptor family; columns: degradation)")
    html_ += html_table(dev, "Median relative deviation of the features at the strongest "
                        "degradation (0 = unchanged)")
    html_ += html_table(pivot("exact", "last"),
                        "Exactly invariant in the continuous domain (theory, SPEC §2)? "
                        "Measured deviations above are on the pixel grid")
    html_ += html_table(pivot("variance_ratio", "mean"),
                        "Between/within-class variance ratio (thesis eqs. 1.34–1.35), mean "
                        "over strengths: larger separates the images better")

    # retrieval accuracy against the strength, one panel per degradation
    ncol = 5
    nrow = -(-len(degs) // ncol)
    fig = new_figure(2.7 * ncol, 2.3 * nrow + 0.6)
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax, d in zip(axes, degs):
        sub = df[df["degradation"] == d]
        for f in fams:
            ff = sub[sub["family"] == f].sort_values("strength")
            ax.plot(ff["strength"], ff["top1"], marker="o", ms=3, label=f)
        ax.set_title(d.replace("_", " "), fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(_STRENGTH_UNITS.get(d, "strength"), fontsize=8)
        ax.set_ylabel("top-1 accuracy", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[len(degs):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(fams), fontsize=8)
    src = ctx.save_figure("retrieval_accuracy.png", fig)
    html_ += figure_html(src, "retrieval accuracy",
                         f"Top-1 retrieval accuracy of a degraded query against a database of "
                         f"{len(names)} bundled scikit-image images ({size} px, gray, embedded in "
                         f"a common zero canvas), {repeats} degraded quer"
                         f"{'y' if repeats == 1 else 'ies'} per image and strength: each step is "
                         f"1/{len(names) * repeats}. "
                         "<code>veil.experiments.invariance_report</code>.")
    drows = [{"degradation": d,
              "strengths": ", ".join(f"{v:g}" for v in sorted(set(
                  df[df["degradation"] == d]["strength"]))),
              "what": getattr(experiments.DEGRADATIONS.get(d), "description", "")} for d in degs]
    html_ += html_table(drows, "Degradations and their strengths")
    html_ += note_html(link_html(csv_, "all records (CSV)") + " — columns as documented in "
                       "<code>veil.experiments.invariance_report</code>.")
    return html_ + run_subsection(ctx, "The thesis's tables, regenerated",
                                  lambda: _thesis_tables_html(ctx))


_THESIS_TABLES = (("thesis_table_1_1", "Table 1.1 — Mellin invariant k"),
                  ("thesis_table_1_4", "Table 1.4 — central-moment invariant P"),
                  ("thesis_table_1_5", "Table 1.5 — discrimination of P among foreign images"),
                  ("thesis_combined", "§1.5.3 — combined invariant B"),
                  ("thesis_complex", "§1.5.4 — complex-moment invariant Z (phases)"))


def _thesis_tables_html(ctx: ReportContext) -> str:
    size = 64 if ctx.quick else 128
    parts = []
    for fname, title in ctx.bar(_THESIS_TABLES, "thesis tables"):
        tab = getattr(experiments, fname)(size=size)
        vals = tab.values.reset_index(names="feature")
        rows = vals.to_dict("records")
        summ = tab.summary.reset_index(names="feature").to_dict("records")
        csv_v = ctx.save_csv(f"{fname}_values.csv", rows)
        csv_s = ctx.save_csv(f"{fname}_summary.csv", summ)
        legend = "; ".join(f"{escape(k)} {escape(v)}" for k, v in tab.images.items())
        parts.append(f"<h3>{escape(title)}</h3>"
                     + html_table(rows, f"{tab.name}: feature values per image")
                     + note_html("Images: " + legend + ".")
                     + html_table(summ, "Per feature: spread within the moon's class, smallest "
                                  "deviation of a foreign image, variance ratio, top-1")
                     + note_html(link_html(csv_v, "values (CSV)") + " · "
                                 + link_html(csv_s, "summary (CSV)")))
    return (note_html(f"<code>veil.experiments.thesis_*</code> at {size} px: analogues of the "
                      "thesis's chapter-1 tables on scikit-image's moon (the class of interest) "
                      "and foreign images. The images differ from the thesis's, so the numbers "
                      "do; what compares is which descriptor stays put and which discriminates.")
            + "".join(parts))


#: x-axis labels of the degradation strengths in the retrieval plot.
_STRENGTH_UNITS = {
    "contrast": "contrast factor η", "translation": "shift (px)",
    "scaling": "scale factor r", "anisotropic_scaling": "scale factor r",
    "stretching": "stretch factor r", "rotation": "angle (rad)",
    "gaussian_blur": "σ (px)", "pillbox_blur": "radius (px)", "noise": "noise σ",
    "combination": "level",
}
