"""Restoration measured on data veil did not make → docs/restoration.md.

Run:  PYTHONPATH=src .venv/bin/python benchmarks/restoration_report.py [--scale 4] [--no-write]

Cases (each at three densities unless a render):
- classical single-scattering fog (Koschmieder, ``I = J t + L (1 − t)``, ``t = exp(−β z)``,
  β = 3.912 / V, L a sky colour) on the Middlebury motorcycle with its real depth;
- the Akkaynak–Treibitz underwater model (``I = J e^{−β^D z} + B∞ (1 − e^{−β^B z})``, distinct
  β^D, β^B per channel, SPEC §5.1) on the motorcycle;
- veil's own model (:func:`veil.simulate.medium`) on the motorcycle;
- the Mitsuba 3 references in benchmarks/references/*.npz (clear + hazy + distance).

Rows: the degraded input, the dark channel prior (``restore.dark_channel``), the color
attenuation prior (``restore.color_attenuation``), haze-lines (``restore.haze_lines``), Sea-thru
with the depth map (``restore.sea_thru``, every case has one), veil blind
(``restore.medium(img)``) and veil informed (``restore.medium(img, medium, depth)`` with the
medium as a user would describe it: the preset for the visibility / water, the true ambient).
Metrics: PSNR, PSNR after the best per-channel gain, SSIM, CIEDE2000, and the error of the
blind transmission / depth where the truth is known.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from skimage.color import deltaE_ciede2000, rgb2lab
from skimage.metrics import structural_similarity

from veil import data, media, restore, simulate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "restoration.md"
START, END = "<!-- report:start -->", "<!-- report:end -->"
SKY = (0.85, 0.88, 0.92)
VISIBILITIES = (30.0, 15.0, 7.5)            # m, the motorcycle is 2–5 m deep
WATER_BD = np.array([0.33, 0.20, 0.29])     # R, G, B m⁻¹ (Jerlov 3C K_d)
WATER_BB = np.array([0.25, 0.18, 0.22])     # backscatter coefficients, distinct from β^D
WATER_B = np.array([0.10, 0.35, 0.40])      # veiling light B∞
WATER_SCALES = (1.0, 2.0, 4.0)


def psnr(x: np.ndarray, ref: np.ndarray) -> float:
    mse = float(np.mean((x - ref) ** 2))
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def gain_psnr(x: np.ndarray, ref: np.ndarray) -> float:
    num = (x * ref).reshape(-1, 3).sum(0)
    den = np.maximum((x * x).reshape(-1, 3).sum(0), 1e-12)
    return psnr(np.clip(x * (num / den), 0, None), ref)


def metrics(x: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    x = np.clip(np.asarray(x, float), 0, 1)
    return {"psnr": psnr(x, ref), "gain": gain_psnr(x, ref),
            "ssim": float(structural_similarity(x, ref, channel_axis=-1, data_range=1.0)),
            "de": float(np.mean(deltaE_ciede2000(rgb2lab(x), rgb2lab(ref))))}


def motorcycle_cases(scale: int):
    img, z = data.motorcycle(as_float=True, fill_invalid=True)
    img, z = img[::scale, ::scale].copy(), z[::scale, ::scale].copy()
    pa = 0.002 * scale  # ~40° over 741 px
    L = np.array(SKY)
    for name, V in zip(("thin", "medium", "dense"), VISIBILITIES):
        beta = 3.912 / V
        t = np.exp(-beta * z)[..., None]
        informed = media.atmosphere("fog", visibility=V, ambient=SKY, pixel_angle=pa)
        yield (f"classical fog, V = {V:g} m ({name})", img, img * t + L * (1 - t), z, t[..., 0],
               informed, None)
    for name, k in zip(("thin", "medium", "dense"), WATER_SCALES):
        td = np.exp(-k * WATER_BD * z[..., None])
        tb = np.exp(-k * WATER_BB * z[..., None])
        informed = media.Medium(beta=tuple(k * WATER_BD), beta_backscatter=tuple(k * WATER_BB),
                                q=0.9, ambient=tuple(WATER_B), pixel_angle=pa, kind="water")
        yield (f"underwater A–T, ×{k:g} ({name})", img, img * td + WATER_B * (1 - tb), z,
               td.mean(-1), informed, None)
    for name, V in zip(("thin", "medium", "dense"), VISIBILITIES):
        fog = media.atmosphere("fog", visibility=V, pixel_angle=pa)
        yield (f"veil model, fog V = {V:g} m ({name})", img, simulate.medium(img, fog, z), z,
               np.exp(-fog.beta[1] * z), fog, None)


def mitsuba_cases():
    from fidelity_report import load, render_illumination

    for path in sorted((ROOT / "benchmarks" / "references").glob("*.npz")):
        d = np.load(path, allow_pickle=False)
        scene = json.loads(str(d["scene"]))
        sig = np.asarray(scene["sigma_t"], float)
        if not np.any(sig > 0):
            continue                        # clear air: nothing to restore
        clear = np.asarray(d["clear"], float)
        hazy = np.asarray(d["hazy"], float)
        # a robust white point (lamps are far brighter than the scene)
        peak = max(float(np.percentile(clear, 99.5)), 1e-6)
        clear, hazy = np.clip(clear / peak, 0, 1), np.clip(hazy / peak, 0, 1)
        dist = np.asarray(d["distance"], float)
        horizon = tuple(float(v) for v in
                        np.clip(np.asarray(d["horizon"], float).reshape(-1, 3).mean(0) / peak,
                                1e-3, None))
        # the medium as its physics says: σ_t, g, the albedo, the horizon radiance
        informed = media.atmosphere(
            "fog", visibility=3.912 / float(sig.mean()), ambient=horizon,
            pixel_angle=scene["pixel_angle"]).replace(
                beta=tuple(sig), beta_backscatter=tuple(sig), q=float(scene["g"]),
                albedo=tuple(float(a) for a in scene["albedo"]))
        t_true = np.exp(-np.where(np.isfinite(dist), dist, np.inf)[..., None] * sig).mean(-1)
        label = "/".join(f"{v:g}" for v in sig) if np.ptp(sig) > 0 else f"{sig[0]:g}"
        # the scene's illumination as the render's parts give it (docs/fidelity.md), for a
        # user who knows it too
        lit = render_illumination(load(path))
        yield (f"Mitsuba {scene['name']} (σ_t = {label} m⁻¹)", clear, hazy, dist, t_true,
               informed, lit)


def run(scale: int) -> tuple[list[dict], float]:
    rows = []
    t_start = time.perf_counter()
    for label, clear, hazy, z, t_true, informed, lit in [*motorcycle_cases(scale),
                                                         *mitsuba_cases()]:
        est = restore.estimate_medium(hazy, z)
        t_err = float(np.mean(np.abs(est.transmission - t_true)))
        ok = (t_true > 0.05) & np.isfinite(z)
        d_err = float(np.median(np.abs(est.depth[ok] - z[ok]) / z[ok])) if ok.any() else np.nan
        outs = {"degraded input": hazy,
                "dark channel prior": restore.dark_channel(hazy),
                "color attenuation prior": restore.color_attenuation(hazy),
                "haze-lines": restore.haze_lines(hazy),
                "Sea-thru": restore.sea_thru(hazy, z),
                "veil blind": restore.medium(hazy).image}
        fitted = restore.medium(hazy, informed, z)
        outs["veil informed"] = fitted.image
        # the model alone, without the fitted weight of its multiple-scattering terms
        outs["veil informed, κ = 1"] = restore.medium(hazy, informed, z,
                                                      multiple_scattering=1.0).image
        if lit is not None:
            # the medium and the scene's illumination ι (which the default leaves at 1)
            lit_medium = informed.replace(illumination=(min(max(lit, 1e-3), 2.0),) * 3)
            outs["veil informed, ι given"] = restore.medium(hazy, lit_medium, z).image
        low = float(np.mean(t_true < 0.05))
        rows.append({"case": label, "t_err": t_err, "depth_err": d_err, "low_t": low,
                     "kappa": float(fitted.multiple_scattering),
                     "results": {k: metrics(v, clear) for k, v in outs.items()}})
    return rows, time.perf_counter() - t_start


def table(rows: list[dict]) -> str:
    lines = ["| case | method | PSNR | gain PSNR | SSIM | ΔE00 |",
             "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        for k, m in r["results"].items():
            lines.append(f"| {r['case']} | {k} | {m['psnr']:.2f} | {m['gain']:.2f} | "
                         f"{m['ssim']:.3f} | {m['de']:.2f} |")
    lines += ["", "| case | blind t MAE | blind depth-from-haze median rel. error | "
              "fraction t < 0.05 | blind − max(input, DCP, CAP, HL) PSNR / gain / SSIM | "
              "informed − max(DCP, CAP, HL, Sea-thru) PSNR | informed, ι given − the same "
              "| fitted κ |",
              "|---|---:|---:|---:|---|---:|---:|---:|"]
    # Blind veil is compared with the single-image priors; informed veil (given the depth)
    # with all baselines, Sea-thru (which needs the depth) included.
    blind_baselines = ("dark channel prior", "color attenuation prior", "haze-lines")
    baselines = (*blind_baselines, "Sea-thru")
    for r in rows:
        res = r["results"]
        ref = {k: max(res[m][k] for m in ("degraded input", *blind_baselines))
               for k in ("psnr", "gain", "ssim")}
        best = max(res[m]["psnr"] for m in baselines)
        b = res["veil blind"]
        lines.append(
            f"| {r['case']} | {r['t_err']:.3f} | {r['depth_err']:.2f} | {r['low_t']:.2f} | "
            f"{b['psnr'] - ref['psnr']:+.2f} / {b['gain'] - ref['gain']:+.2f} / "
            f"{b['ssim'] - ref['ssim']:+.3f} | "
            f"{res['veil informed']['psnr'] - best:+.2f} | "
            + (f"{res['veil informed, ι given']['psnr'] - best:+.2f}"
               if "veil informed, ι given" in res else "")
            + f" | {r['kappa']:.2f} |")
    return "\n".join(lines)


def bench(runs: int = 3) -> str:
    """Wall time of restore.medium on 1920×1080 RGB, blind and informed (median of ``runs``
    warm runs after one cold run)."""
    import statistics

    from scipy import ndimage

    moto, depth = data.motorcycle(as_float=True, fill_invalid=True)
    zoom = (1080 / moto.shape[0], 1920 / moto.shape[1])
    img = np.clip(ndimage.zoom(moto, (*zoom, 1), order=1), 0, 1)
    z = ndimage.zoom(depth, zoom, order=0)
    fog = media.atmosphere("fog", visibility=15.0, pixel_angle=0.002 * 741 / 1920)
    hazy = simulate.medium(img, fog, z)
    lines = ["| call (1920×1080 RGB float64) | cold s | median warm s |", "|---|---:|---:|"]
    calls = {"restore.medium(img) (blind)": lambda: restore.medium(hazy),
             "restore.medium(img, fog, depth) (informed)": lambda: restore.medium(hazy, fog, z),
             "restore.estimate_medium(img)": lambda: restore.estimate_medium(hazy),
             "restore.dark_channel(img)": lambda: restore.dark_channel(hazy),
             "restore.color_attenuation(img)": lambda: restore.color_attenuation(hazy),
             "restore.haze_lines(img)": lambda: restore.haze_lines(hazy),
             "restore.sea_thru(img, depth)": lambda: restore.sea_thru(hazy, z)}
    for name, fn in calls.items():
        t0 = time.perf_counter()
        fn()
        cold = time.perf_counter() - t0
        warm = []
        for _ in range(runs):
            t0 = time.perf_counter()
            fn()
            warm.append(time.perf_counter() - t0)
        lines.append(f"| {name} | {cold:.2f} | {statistics.median(warm):.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, default=4, help="motorcycle subsampling (default 4)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--bench", action="store_true", help="only time restore.medium at 1080p")
    args = ap.parse_args(argv)
    if args.bench:
        print(bench())
        return 0
    rows, seconds = run(args.scale)
    md = (f"Settings: motorcycle subsampled by {args.scale} "
          f"({(500 + args.scale - 1) // args.scale}×{(741 + args.scale - 1) // args.scale} px); "
          f"default parameters everywhere; run time {seconds:.0f} s.\n\n" + table(rows))
    print(md)
    if not args.no_write and DOC.exists():
        text = DOC.read_text()
        if START in text and END in text:
            head, rest = text.split(START, 1)
            DOC.write_text(head + START + "\n" + md + "\n" + END + rest.split(END, 1)[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
