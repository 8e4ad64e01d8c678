"""Report sections on inversion: restoration beside the dark channel prior, estimation."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from .. import estimate, media, restore, simulate
from .._errors import VeilError
from ._context import (
    DCT_METHOD,
    ReportContext,
    SectionUnavailable,
    new_figure,
    quality_metrics,
    run_subsection,
    scene_depth,
    slug,
    to_unit_range,
    with_pixel_angle,
    with_sensor_noise,
)
from ._markup import escape, figure_html, format_value, html_table, link_html, note_html, panel_html


def section_restoration(ctx: ReportContext) -> str:
    sigma = 0.005   # sensor noise added to every degraded image (σ, image units)

    def deconvolution() -> str:
        inp = ctx.inputs[0]
        pa = inp.pixel_angle
        cases = [(1.5, 0.85)] if ctx.quick else [(1.5, 0.85), (3.0, 0.9)]
        rows, panels = [], []
        for T, q in ctx.bar(cases, "deconvolution"):
            weathered = simulate.weather(inp.image, T, q, pixel_angle=pa, method=DCT_METHOD)
            g = with_sensor_noise(to_unit_range(weathered), sigma, 1)
            outs = {"degraded": g,
                    "Wiener": to_unit_range(restore.unweather(g, T, q, method="wiener",
                                                              pixel_angle=pa)),
                    "Richardson–Lucy": to_unit_range(restore.unweather(
                        g, T, q, method="richardson_lucy", pixel_angle=pa,
                        iterations=10 if ctx.quick else 25))}
            for label, img in outs.items():
                src = ctx.save_png(f"deconv_{inp.name}_T{T:g}_{slug(label)}.png", img)
                m = quality_metrics(inp.image, img)
                panels.append(panel_html(src, label, f"{escape(label)}, T = {T:g}, q = {q:g}: "
                                         f"{m['psnr_db']:.2f} dB, SSIM {m['ssim']:.3f}"))
                rows.append({"image": inp.name, "T": T, "q": q, "result": label, **m})
        csv_ = ctx.save_csv("restoration_deconvolution.csv", rows)
        ctx.summary["deconvolution"] = rows
        return (html_table(rows, "Deconvolution with the known APSF: PSNR (dB) and SSIM "
                           "against the clear image")
                + f'<div class="grid">{"".join(panels)}</div>'
                + note_html(f"<code>veil.restore.unweather(g, T, q)</code> on "
                            f"<code>veil.simulate.weather(f, T, q)</code> plus Gaussian noise "
                            f"σ = {sigma:g}. " + link_html(csv_, "data (CSV)")))

    def media_restoration() -> str:
        # moderate media (optical thickness about 1 over the scene): dense fog leaves
        # nothing to restore but noise
        choices = {"fog (V = 300 m)": ("fog", {"visibility": 300.0}),
                   "underwater (Jerlov II)": ("underwater", {})}
        names = list(choices) if not ctx.quick else list(choices)[:1]
        rows, blocks = [], []
        jobs = [(inp, n) for inp in ctx.inputs for n in names if inp.depth is not None]
        if ctx.quick:
            jobs = jobs[:1]
        for inp, n in ctx.bar(jobs, "restoration"):
            key, kw = choices[n]
            med = with_pixel_angle(media.preset(key, **kw), inp)
            depth, how = scene_depth(inp, med)
            rendered = simulate.medium(inp.image, med, depth, camera=inp.camera)
            g = with_sensor_noise(to_unit_range(rendered), sigma, 2)
            outs: dict[str, np.ndarray] = {"degraded": g}
            known = restore.medium(g, med, depth, camera=inp.camera)
            outs["veil, known medium + depth"] = to_unit_range(known.image)
            try:
                outs["veil, blind"] = to_unit_range(restore.medium(g).image)
            except VeilError as exc:  # the priors may find nothing to work with
                ctx.summary.setdefault("notes", []).append(
                    f"restore.medium without a medium: {exc}")
            outs["dark channel prior"] = to_unit_range(restore.dark_channel(g))
            panels = []
            for label, img in outs.items():
                src = ctx.save_png(f"restore_{inp.name}_{slug(n)}_{slug(label)}.png", img)
                m = quality_metrics(inp.image, img)
                panels.append(panel_html(src, label, f"{escape(label)}: {m['psnr_db']:.2f} dB, "
                                         f"SSIM {m['ssim']:.3f}"))
                rows.append({"image": inp.name, "medium": n, "depth": how, "result": label,
                             **m})
            blocks.append(f"<p><b>{escape(inp.name)}</b> in <b>{escape(n)}</b> ({escape(how)})</p>"
                          f'<div class="grid">{"".join(panels)}</div>')
        csv_ = ctx.save_csv("restoration_media.csv", rows)
        ctx.summary["media_restoration"] = rows
        return (html_table(rows, "Media restoration against the dark channel prior: PSNR (dB) "
                           "and SSIM against the clear image")
                + "".join(blocks)
                + note_html("<code>veil.restore.medium</code> (with the true medium and depth, "
                            "and blind) beside <code>veil.restore.dark_channel</code> (He, Sun & "
                            "Tang), on <code>veil.simulate.medium</code> renderings plus noise "
                            f"σ = {sigma:g}. The clear image is the ground truth. "
                            + link_html(csv_, "data (CSV)")))

    def as_given() -> str:
        user = [inp for inp in ctx.inputs if not inp.bundled]
        if not user:
            return note_html("Only bundled images in this report: see above for restorations "
                             "with ground truth.")
        panels = []
        for inp in ctx.bar(user, "as given"):
            panels.append(panel_html(ctx.input_src[inp.name], inp.name, f"{escape(inp.name)}"))
            img = to_unit_range(restore.medium(inp.image).image)
            panels.append(panel_html(ctx.save_png(f"asgiven_{inp.name}_veil.png", img),
                                     f"{inp.name} veil", "veil, blind"))
            img = to_unit_range(restore.dark_channel(inp.image))
            panels.append(panel_html(ctx.save_png(f"asgiven_{inp.name}_dcp.png", img),
                                     f"{inp.name} dark channel", "dark channel prior"))
        return (f'<div class="grid">{"".join(panels)}</div>'
                + note_html("Your images as given, restored without knowing the medium: "
                            "<code>veil.restore.medium(image)</code> (transmission from the "
                            "prior, then the glow deconvolved) and the dark channel prior. No "
                            "ground truth: judge by eye; an image without haze is made "
                            "worse."))

    parts = [run_subsection(ctx, "Deconvolution of the APSF (thesis ch. 2)", deconvolution),
             run_subsection(ctx, "Media: veil against the dark channel prior (thesis ch. 3)",
                            media_restoration),
             run_subsection(ctx, "Your images, as given", as_given)]
    if len(ctx.partial) == len(parts):
        raise SectionUnavailable("; ".join(ctx.partial))
    return "".join(parts)


def scalar_fields(obj: Any) -> dict[str, Any]:
    """The scalar fields of a dataclass result (e.g. ``PairEstimate``), for a table row."""
    items = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    return {k: v for k, v in items.items()
            if isinstance(v, (int, float, str, bool, np.generic, type(None)))}


def section_estimation(ctx: ReportContext) -> str:
    inp = ctx.inputs[0]
    pa = inp.pixel_angle
    from ..io import to_gray

    f = to_gray(inp.image)
    if max(f.shape) > 160:
        # the fit's cost grows with the pixel count: half size (and pixels twice the angle)
        from skimage.transform import resize

        f = resize(f, (f.shape[0] // 2, f.shape[1] // 2), anti_aliasing=True)
        pa = 2.0 * pa
    pairs = [((1.5, 0.8), (3.0, 0.8), "fourier")]
    if not ctx.quick:
        pairs += [((2.0, 0.9), (4.0, 0.9), "fourier"), ((2.0, 0.9), (4.0, 0.9), "mellin")]
    rows, shown = [], []
    for k, ((T1, q1), (T2, q2), method) in enumerate(ctx.bar(pairs, "estimation")):
        w1 = simulate.weather(f, T1, q1, pixel_angle=pa, method=DCT_METHOD)
        w2 = simulate.weather(f, T2, q2, pixel_angle=pa, method=DCT_METHOD)
        g1 = with_sensor_noise(to_unit_range(w1), 0.002, 10 + k)
        g2 = with_sensor_noise(to_unit_range(w2), 0.002, 20 + k)
        t0 = time.perf_counter()
        r = estimate.from_pair(g1, g2, pixel_angle=pa, method=method)
        dt = time.perf_counter() - t0
        row: dict[str, Any] = {"true T1": T1, "true q1": q1, "true T2": T2, "true q2": q2}
        fields = scalar_fields(r)
        row.update({f"est {k_}": v for k_, v in fields.items()})
        row["seconds"] = dt
        rows.append(row)
        view: dict[str, Any] = {"method": fields["method"],
                                "true (T1, q1; T2, q2)": f"{T1:g}, {q1:g}; {T2:g}, {q2:g}"}
        for p in ("T1", "q1", "T2", "q2"):
            v, se = fields[p], fields[f"{p}_se"]
            view[f"estimated {p}"] = (format_value(v) if se is None
                                      else f"{format_value(v)} ± {format_value(se, 2)}")
        view["determined"] = fields["determined"]
        view["reason"] = fields["reason"] or "—"
        view["seconds"] = dt
        shown.append(view)
    csv_ = ctx.save_csv("estimation.csv", rows)
    ctx.summary["estimation"] = rows
    html_ = html_table(shown, f"Two-image estimation on {inp.name} (gray, {f.shape[1]}×"
                       f"{f.shape[0]} px): true and estimated weather parameters (± standard "
                       "error from the Jacobian)")
    fig = new_figure(8.0, 3.4)
    axT, axq = fig.subplots(1, 2)
    fourier = [r for r in rows if r["est method"] == "fourier"]
    for p in ("T1", "T2", "q1", "q2"):
        ax = axT if p.startswith("T") else axq
        x = [r[f"true {p}"] for r in fourier]
        y = [float(r[f"est {p}"]) if r[f"est {p}"] is not None else np.nan for r in fourier]
        err = [r[f"est {p}_se"] for r in fourier]
        if all(e is not None and np.isfinite(float(e)) for e in err):
            ax.errorbar(x, y, yerr=[float(e) for e in err], fmt="o", label=p, capsize=3)
        else:
            ax.plot(x, y, "o", label=p)
    for ax, lab, lim in ((axT, "optical thickness T", (0, 6)),
                         (axq, "forward-scattering q", (0.6, 1.0))):
        ax.plot(lim, lim, "k--", lw=0.8, label="ideal")
        ax.set_xlabel(f"true {lab}")
        ax.set_ylabel(f"estimated {lab}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    html_ += figure_html(ctx.save_figure("estimation.png", fig), "estimation",
                         "Estimated against true parameters, Fourier method (dashed: perfect "
                         "estimate; error bars: 1 standard error).")
    html_ += note_html("<code>veil.estimate.from_pair(g1, g2)</code> on two renderings of the "
                       "same scene, <code>veil.simulate.weather(f, T, q)</code> plus noise "
                       "σ = 0.002; the clear scene is never given to the estimator. "
                       + link_html(csv_, "data (CSV)"))
    return html_
