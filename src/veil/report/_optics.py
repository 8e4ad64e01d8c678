"""Report sections on image formation: the APSF, the media gallery, weather and night glow."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .. import apsf, media, simulate
from .._errors import VeilError
from ..plot import apsf_profiles
from ._context import (
    ATMOSPHERE_DISTANCE,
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
)
from ._markup import escape, figure_html, format_value, html_table, link_html, note_html, panel_html


def section_apsf(ctx: ReportContext) -> str:
    """APSF profiles of the three models against the photon Monte Carlo oracle."""
    cases = [(1.5, 0.8), (4.0, 0.9)] if ctx.quick else [(1.5, 0.8), (2.0, 0.9),
                                                        (4.0, 0.85)]
    photons = 10_000 if ctx.quick else 50_000
    cone = float(apsf.GLOW_CONE)
    models: dict[str, Callable[[np.ndarray, float, float], np.ndarray]] = {
        "Narasimhan–Nayar series": apsf.nn_apsf,
        "thesis GGD (p = kT, σ = (1−q)/q, radians)": apsf.ggd_apsf,
        "calibrated GGD": apsf.calibrated_apsf,
    }
    fig = new_figure(4.2 * len(cases), 3.8)
    axes = fig.subplots(1, len(cases), squeeze=False)[0]
    rows: list[dict[str, Any]] = []
    fid: list[dict[str, Any]] = []
    for ax, (T, q) in zip(axes, ctx.bar(cases, "APSF / Monte Carlo")):
        t0 = time.perf_counter()
        mc = apsf.monte_carlo(T, q, photons=photons, seed=0)
        t_mc = time.perf_counter() - t0
        m = mc.within(cone)
        edges = mc.edges[: int(m.sum()) + 1]
        omega = mc.solid_angle[m]
        ref = mc.radiance[m]
        err = mc.radiance_error[m]
        energy = float(np.sum(ref * omega))
        # the library's own figure (every profile at unit energy within the cone)
        apsf_profiles(T, q, ax=ax, oracle=mc, within=cone)
        mc_half = float(np.degrees(mc.half_energy_angle(cone)))
        # expected L1 of the oracle's own noise against the truth: E|N(0, σ)| = σ √(2/π)
        floor = float(np.sqrt(2.0 / np.pi) * np.sum(err * omega) / energy)
        fid.append({"T": T, "q": q, "model": "Monte Carlo oracle", "L1 vs oracle": 0.0,
                    "oracle noise floor (L1)": floor,
                    "half-energy angle (°)": mc_half,
                    "scattered fraction in 40°": energy, "e^-T": float(np.exp(-T)),
                    "seconds": t_mc})
        fine = np.linspace(edges[1] * 0.5, edges[-1], 300)
        for label, fn in models.items():
            def profile(t: np.ndarray, fn: Callable[..., np.ndarray] = fn, T: float = T,
                        q: float = q) -> np.ndarray:
                return fn(t, T, q)

            try:
                binned = apsf.bin_average(profile, edges)
                curve = np.asarray(fn(fine, T, q), float)
            except VeilError as exc:   # e.g. the series refuses T <= 1
                fid.append({"T": T, "q": q, "model": label, "note": str(exc)})
                continue
            scale = energy / float(np.sum(binned * omega))  # compare shapes at equal energy
            own = label.startswith("calibrated")
            row = {"T": T, "q": q, "model": label,
                   "L1 vs oracle": apsf.profile_l1(binned, ref, omega),
                   "half-energy angle (°)": float(np.degrees(
                       apsf.half_energy_angle(profile, cone)))}
            if own:
                row["scattered fraction in 40°"] = float(np.sum(binned * omega))
            fid.append(row)
            rows += [{"T": T, "q": q, "model": label, "theta_rad": float(t),
                      "radiance": float(v * (1.0 if own else scale))}
                     for t, v in zip(fine[::5], curve[::5])]
        rows += [{"T": T, "q": q, "model": "monte_carlo", "theta_rad": float(t),
                  "radiance": float(v), "radiance_error": float(e)}
                 for t, v, e in zip(mc.theta[m], ref, err)]
        ax.set_xlim(0, np.degrees(cone))
        ax.grid(True, which="both", alpha=0.3)
    src = ctx.save_figure("apsf_profiles.png", fig)
    csv_ = ctx.save_csv("apsf_profiles.csv", rows)
    csv_f = ctx.save_csv("apsf_fidelity.csv", fid)
    ctx.summary["apsf"] = fid
    cols = ["T", "q", "model", "L1 vs oracle", "oracle noise floor (L1)",
            "half-energy angle (°)",
            "scattered fraction in 40°", "e^-T", "seconds", "note"]
    cols = [c for c in cols if any(c in r for r in fid)]
    return (figure_html(src, "APSF profiles",
                        "Angular profile of the scattered light of a point source (the APSF) "
                        "within 40°: the photon Monte Carlo oracle (points, 1σ error bars) "
                        "against the Narasimhan–Nayar series, the thesis's GGD rule and the "
                        "calibrated GGD; every profile normalized to unit energy within 40° "
                        "(<code>veil.plot.apsf_profiles</code>), so that shapes compare. The "
                        "unscattered light (e<sup>−T</sup>, a delta at θ = 0) is not drawn.")
            + html_table(fid, "Fidelity against the oracle within 40°: normalized L1 distance "
                         "of the binned profiles (veil.apsf.profile_l1; 0 = identical, 2 = "
                         "disjoint). Distances near the oracle's noise floor (the L1 its own "
                         f"error bars imply at {photons:,} photons) are not resolved", cols)
            + note_html(link_html(csv_, "profiles (CSV)") + " · "
                        + link_html(csv_f, "fidelity (CSV)")))


def distinct_presets() -> list[tuple[str, Any, list[str]]]:
    """(name, medium, aliases) for the presets, aliases (same parameters) merged."""
    seen: dict[tuple, int] = {}
    out: list[tuple[str, Any, list[str]]] = []
    for name, med in media.PRESETS.items():
        key = tuple((f.name, repr(getattr(med, f.name))) for f in dataclasses.fields(med)
                    if f.name != "name")
        if key in seen:
            out[seen[key]][2].append(name)
            continue
        seen[key] = len(out)
        out.append((name, med, []))
    return out


def medium_row(name: str, med: media.Medium, aliases: Sequence[str]) -> dict[str, Any]:
    """One row of the presets table."""
    def per_channel(v: Any) -> str:
        if v is None:
            return "—"
        return " / ".join(format_value(float(x), 3) for x in v)

    beta = med.beta
    row: dict[str, Any] = {"preset": name, "kind": med.kind,
                           "β R/G/B (1/m)": per_channel(beta),
                           "β backscatter (1/m)": per_channel(med.beta_backscatter),
                           "T (layer)": per_channel(med.thickness),
                           "q": med.q,
                           "ambient R/G/B": per_channel(med.ambient),
                           "illumination": per_channel(med.illumination)}
    if med.kind == "atmosphere" and beta:
        g = float(beta[len(beta) // 2])
        row["visibility (m, ε=0.02)"] = 3.912 / g if g > 0 else float("inf")
    row["aliases"] = ", ".join(aliases) or "—"
    return row


def section_media(ctx: ReportContext) -> str:
    """Every distinct media preset rendered on every input."""
    presets = distinct_presets()
    layers = 4 if ctx.quick else 8
    rows = [medium_row(n, m, a) for n, m, a in presets]
    csv_p = ctx.save_csv("media_presets.csv", rows)
    parts = [html_table(rows, "The media presets (veil.media.PRESETS; aliases with identical "
                        "parameters merged)")]
    metrics = []
    jobs = [(inp, p) for inp in ctx.inputs for p in presets]
    panels: dict[str, list[str]] = {inp.name: [panel_html(ctx.input_src[inp.name], "clear",
                                                          "clear")] for inp in ctx.inputs}
    for inp, (name, med, _) in ctx.bar(jobs, "media gallery", total=len(jobs)):
        depth, how = scene_depth(inp, med)
        rendered = simulate.medium(inp.image, with_pixel_angle(med, inp), depth, layers=layers,
                                   camera=inp.camera)
        out = to_unit_range(rendered)
        src = ctx.save_png(f"medium_{inp.name}_{slug(name)}.png", out)
        panels[inp.name].append(panel_html(src, f"{inp.name} {name}",
                                           f"<b>{escape(name)}</b> — {escape(how)}"))
        metrics.append({"image": inp.name, "preset": name, "depth": how,
                        "mean_rgb": " / ".join(f"{v:.3f}" for v in out.mean(axis=(0, 1))),
                        **quality_metrics(inp.image, out)})
    for inp in ctx.inputs:
        parts.append(f"<h3>{escape(inp.name)}</h3><p class=\"note\">{escape(inp.depth_note)}</p>"
                     f'<div class="grid">{"".join(panels[inp.name])}</div>')
    csv_m = ctx.save_csv("media_gallery.csv", metrics)
    ctx.summary["media"] = {"presets": [n for n, _, _ in presets], "layers": layers}
    parts.append(note_html(
        f"<code>veil.simulate.medium(image, medium, depth, layers={layers})</code>: per "
        "channel, the direct signal attenuated by exp(−βℓ), the veiling light "
        "L(1 − exp(−β<sup>B</sup>ℓ)) and the multiple-scattered glow of the APSF, with "
        "depth layers for the depth-varying kernel (SPEC §5). Atmospheric presets are "
        f"shown with the scene placed farther away (median depth {ATMOSPHERE_DISTANCE:g} m; "
        "their extinction is invisible over a few metres); water, misty glass and the "
        "lens at the image's own depth. "
        + link_html(csv_p, "presets (CSV)") + " · "
        + link_html(csv_m, "PSNR / SSIM of each rendering against the clear image (CSV)")))
    return "".join(parts)


def section_weather(ctx: ReportContext) -> str:
    """Weather on the first input, the glow kernels, and night glow around lamps."""
    inp = ctx.inputs[0]
    pa = inp.pixel_angle
    names = ["fog", "rain"] if ctx.quick else ["haze", "mist", "fog", "rain"]
    Ts = (3.0,) if ctx.quick else (1.5, 3.0, 5.0)
    parts = []

    def gallery() -> str:
        panels = [panel_html(ctx.input_src[inp.name], "clear", "clear")]
        rows = []
        jobs = [(n, T) for n in names for T in Ts]
        for n, T in ctx.bar(jobs, "weather"):
            q = float(apsf.WEATHER[n].q)
            out = to_unit_range(simulate.weather(inp.image, T, q, pixel_angle=pa,
                                                 method=DCT_METHOD))
            src = ctx.save_png(f"weather_{inp.name}_{n}_T{T:g}.png", out)
            panels.append(panel_html(src, f"{n} T={T:g}",
                                     f"{escape(n)}: T = {T:g}, q = {q:g}"))
            rows.append({"image": inp.name, "weather": n, "T": T, "q": q,
                         **quality_metrics(inp.image, out)})
        csv_ = ctx.save_csv("weather.csv", rows)
        ctx.summary["weather"] = rows
        return (f'<div class="grid">{"".join(panels)}</div>'
                + note_html("<code>veil.simulate.weather(image, T, q)</code>: the "
                            "energy-conserving image-formation kernel (direct part "
                            "e<sup>−T</sup> as a delta, scattered part as the calibrated "
                            "glow), no airlight — the thesis's night-vision setting. q is the "
                            "weather class's typical Henyey–Greenstein parameter. "
                            "Default pixel angle of <code>veil.apsf</code>. "
                            + link_html(csv_, "PSNR / SSIM against the clear image (CSV)")))

    def kernels() -> str:
        fig = new_figure(7.0, 3.4)
        ax = fig.subplots()
        rows = []
        for n in names:
            q = float(apsf.WEATHER[n].q)
            for T in dict.fromkeys((Ts[0], Ts[-1])):
                k = np.asarray(simulate.weather_kernel(T, q, include_direct=False,
                                                       pixel_angle=pa), float)
                c = k.shape[0] // 2
                prof = k[c, c:]
                r = np.arange(prof.size)
                ax.semilogy(r[prof > 0], prof[prof > 0], label=f"{n}, T={T:g}")
                rows += [{"weather": n, "T": T, "q": q, "offset_px": int(i),
                          "value": float(v)} for i, v in zip(r, prof)]
        ax.set_xlabel("offset from the source (pixels)")
        ax.set_ylabel("glow kernel weight (per pixel)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        src = ctx.save_figure("weather_kernels.png", fig)
        csv_ = ctx.save_csv("weather_kernels.csv", rows)
        return figure_html(src, "glow kernels",
                           "Central row of the glow (scattered-light) kernel, each summing to 1 "
                           "over the image plane, for each weather class at the smallest and "
                           "largest T shown. " + link_html(csv_, "data (CSV)"))

    def night() -> str:
        # a night scene: the image darkened, with three point lamps far brighter than a
        # pixel can hold (a street lamp outshines a night scene by 10^3-10^4)
        dark = inp.image * 0.12
        hgt, wid = dark.shape[:2]
        pos = np.rint(np.array([[hgt * 0.3, wid * 0.25], [hgt * 0.5, wid * 0.6],
                                [hgt * 0.35, wid * 0.85]])).astype(int)
        intensity = 3000.0
        lamps = np.column_stack([pos, np.full(len(pos), intensity)])
        base = dark.copy()
        base[pos[:, 0], pos[:, 1]] = 1.0
        panels = [panel_html(ctx.save_png(f"night_{inp.name}_clear.png", base), "night",
                             "night scene, clear air (three point lamps)")]
        cases = [("fog", 2.0)] if ctx.quick else [("haze", 1.2), ("mist", 1.5), ("fog", 2.0)]
        for n, T in cases:
            q = float(apsf.WEATHER[n].q)
            out = to_unit_range(simulate.glow(base, T, q, lights=lamps, pixel_angle=pa,
                                              method=DCT_METHOD))
            src = ctx.save_png(f"night_{inp.name}_{n}.png", out)
            panels.append(panel_html(src, f"glow {n}", f"{escape(n)}: T = {T:g}, q = {q:g}"))
        return (f'<div class="grid">{"".join(panels)}</div>'
                + note_html("<code>veil.simulate.glow(image, T, q, lights=…)</code>: only the "
                            "lamps are spread (their energy is conserved), the dark scene is left "
                            f"as it is. Each lamp has {intensity:g}× the value of a white pixel "
                            "(shown clipped at white)."))

    parts.append(run_subsection(ctx, "Weather on a clear image", gallery))
    parts.append(run_subsection(ctx, "Glow kernels", kernels))
    parts.append(run_subsection(ctx, "Night glow around lamps", night))
    if len(ctx.partial) == len(parts):
        raise SectionUnavailable("; ".join(ctx.partial))
    return "".join(parts)
