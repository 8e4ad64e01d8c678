"""Write docs/weather.md: estimation, restoration and weather-invariant matching (SPEC §4 apps).

Stages (each caches its table in ``benchmarks/out/`` so the page can be rebuilt quickly):

1. ``estimation`` — :func:`veil.estimate.from_pair` (Fourier and thesis-Mellin) on pairs made
   from bundled images under the WEATHER presets, at 40 and 30 dB SNR.
2. ``restoration`` — :func:`veil.restore.deconvolve` (Wiener, Tikhonov, Richardson–Lucy) vs
   :func:`skimage.restoration.wiener` and :func:`skimage.restoration.richardson_lucy` given the
   same kernel: PSNR / SSIM.
3. ``invariance`` — the weather rows of :func:`veil.experiments.invariance_report`
   (degradations from :mod:`veil._weather_degradations`).

The block between ``<!-- bench-weather:start -->`` and ``<!-- bench-weather:end -->`` is kept
(written by ``benchmarks/bench_weather.py``).

Usage::

    python benchmarks/weather_report.py [--stages estimation,restoration,invariance]
                                        [--size 160] [--reuse]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from veil import estimate, experiments, restore, simulate
from veil.apsf import WEATHER, calibration_table

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "weather.md"
OUT = ROOT / "benchmarks" / "out"
START, END = "<!-- bench-weather:start -->", "<!-- bench-weather:end -->"
IMAGES = ("moon", "camera", "coins", "astronaut", "coffee", "chelsea", "rocket", "clock",
          "brick", "cell")
PA = 0.02  # radians per pixel (see veil._weather_degradations.DEFAULT_PIXEL_ANGLE)


def presets() -> dict[str, float]:
    cal = calibration_table()
    lo, hi = min(cal["q"]), max(cal["q"])
    return {n: w.q for n, w in WEATHER.items() if lo <= w.q <= hi}


def add_noise(g: np.ndarray, snr_db: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    sigma = float(g.std()) / 10 ** (snr_db / 20)
    return np.clip(g + rng.normal(0, sigma, g.shape), 0, None), sigma


def quantize8(g: np.ndarray) -> np.ndarray:
    """What an 8-bit file of the weathered image holds (clipped, rounded)."""
    return np.round(np.clip(g, 0.0, 1.0) * 255.0).astype(np.uint8)


def stage_estimation(size: int, seed: int = 0, snrs: tuple[float, ...] = (40.0, 30.0),
                     methods: tuple[str, ...] = ("fourier", "mellin"), uint8: bool = False,
                     n_images: int = 8, pixel_angle: float | None = None) -> pd.DataFrame:
    """Pairs weathered and estimated with ``pixel_angle`` (None: the default settings,
    60° over the width, in both simulate.weather and from_pair)."""
    kw = {} if pixel_angle is None else {"pixel_angle": pixel_angle}
    rng = np.random.default_rng(seed)
    imgs = experiments.bundled_images(IMAGES[:n_images], size=size)
    pre = presets()
    names = list(pre)
    rows = []
    for snr in snrs:
        rng = np.random.default_rng([seed, int(snr)])  # each SNR reproducible alone
        for img_name, f in imgs.items():
            for p1 in names:
                p2 = names[int(rng.integers(len(names)))]
                q1 = float(np.clip(pre[p1] + rng.uniform(-0.02, 0.02), 0.7, 0.95))
                q2 = float(np.clip(pre[p2] + rng.uniform(-0.02, 0.02), 0.7, 0.95))
                T1 = float(rng.uniform(1.2, 6.0))
                T2 = float(rng.uniform(1.2, 6.0))
                if abs(T1 - T2) < 0.5:
                    T2 = T1 + 0.5 if T1 < 5.5 else T1 - 0.5
                g1, _ = add_noise(simulate.weather(f, T1, q1, **kw,
                                                   precision="double"), snr, rng)
                g2, _ = add_noise(simulate.weather(f, T2, q2, **kw,
                                                   precision="double"), snr, rng)
                if uint8:
                    g1, g2 = quantize8(g1), quantize8(g2)
                for method in methods:
                    t0 = time.perf_counter()
                    try:
                        e = estimate.from_pair(g1, g2, method=method, **kw)
                        vals = (e.T1, e.q1, e.T2, e.q2, e.determined, e.reason)
                        ses = (e.T1_se, e.q1_se, e.T2_se, e.q2_se)
                    except Exception as exc:
                        vals = (np.nan, np.nan, np.nan, np.nan, False, repr(exc))
                        ses = (np.inf,) * 4
                    rows.append(dict(snr_db=snr, size=size, input="uint8" if uint8 else
                                     "float", image=img_name, preset1=p1, preset2=p2,
                                     method=method, T1=T1, q1=q1, T2=T2, q2=q2,
                                     T1_hat=vals[0], q1_hat=vals[1], T2_hat=vals[2],
                                     q2_hat=vals[3], determined=vals[4], reason=vals[5],
                                     T1_se=ses[0], q1_se=ses[1], T2_se=ses[2], q2_se=ses[3],
                                     seconds=time.perf_counter() - t0))
                print(f"estimation {snr:g} dB {img_name} {p1}/{p2}", file=sys.stderr)
    return pd.DataFrame(rows)


def stage_restoration(size: int, seed: int = 1) -> pd.DataFrame:
    from skimage import metrics
    from skimage import restoration as skr

    rng = np.random.default_rng(seed)
    imgs = experiments.bundled_images(IMAGES[:8], size=size)
    rows = []
    restore_presets = {n: q for n, q in presets().items() if n in ("haze", "fog")}
    for img_name, f in imgs.items():
        for preset, q in restore_presets.items():
            for T in (2.0, 4.0):
                k = simulate.weather_kernel(T, q, pixel_angle=PA)
                g, sigma = add_noise(simulate.weather(f, T, q, pixel_angle=PA,
                                                      precision="double"), 40.0, rng)
                var = float(g.var())
                cands = {
                    "degraded": g,
                    "veil wiener (auto)": restore.deconvolve(g, k, method="wiener"),
                    "veil tikhonov (GCV)": restore.deconvolve(g, k, method="tikhonov"),
                    "veil richardson_lucy": restore.deconvolve(g, k, method="richardson_lucy"),
                    "skimage wiener": skr.wiener(g, k, balance=sigma**2 / var),
                    "skimage richardson_lucy": skr.richardson_lucy(g, k, num_iter=30,
                                                                    clip=False),
                }
                for name, r in cands.items():
                    r = np.clip(r, 0, 1)
                    rows.append(dict(image=img_name, preset=preset, T=T, method=name,
                                     psnr=metrics.peak_signal_noise_ratio(f, r, data_range=1.0),
                                     ssim=metrics.structural_similarity(f, r, data_range=1.0)))
            print(f"restoration {img_name} {preset}", file=sys.stderr)
    return pd.DataFrame(rows)


def stage_invariance(size: int, repeats: int) -> pd.DataFrame:
    from veil import _weather_degradations as wd

    added, _ = wd.register(pixel_angle=PA)
    imgs = experiments.bundled_images(IMAGES, size=size)
    return experiments.invariance_report(images=imgs, degradations=added, repeats=repeats,
                                         seed=0)


def fmt(x: float, digits: int = 1) -> str:
    return "—" if not np.isfinite(x) else f"{x:.{digits}f}"


def estimation_md(df: pd.DataFrame) -> str:
    lines = ["| SNR | input | size | method | pairs | determined | median abs(ΔT)/T | "
             "90th pct abs(ΔT)/T | median abs(Δq) | 90th pct abs(Δq) | determined: median "
             "abs(ΔT)/T | SE coverage (2σ, determined) | median s / pair |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    df = df.copy()
    if "size" not in df:
        df["size"] = 128
    if "input" not in df:
        df["input"] = "float"
    df["size"] = df["size"].fillna(128).astype(int)
    df["input"] = df["input"].fillna("float")
    df = df.sort_values(["size", "input", "snr_db"], ascending=[True, True, False],
                        kind="stable")
    for (size, inp, snr, method), g in df.groupby(["size", "input", "snr_db", "method"],
                                                 sort=False):
        rt = np.concatenate([np.abs(g.T1_hat - g.T1) / g.T1, np.abs(g.T2_hat - g.T2) / g.T2])
        dq = np.concatenate([np.abs(g.q1_hat - g.q1), np.abs(g.q2_hat - g.q2)])
        rt = np.where(np.isfinite(rt), rt, np.inf)
        dq = np.where(np.isfinite(dq), dq, np.inf)
        d = g[g.determined.astype(bool)]
        if len(d):
            rtd = np.concatenate([np.abs(d.T1_hat - d.T1) / d.T1,
                                  np.abs(d.T2_hat - d.T2) / d.T2])
            det_txt = f"{100 * np.median(rtd):.1f} %"
        else:
            det_txt = "—"
        cov_txt = "—"
        if len(d) and "T1_se" in d:
            z = np.concatenate([np.abs(d[f"{n}_hat"] - d[n]) / d[f"{n}_se"]
                                for n in ("T1", "q1", "T2", "q2")])
            z = z[np.isfinite(z)]
            if z.size:
                cov_txt = f"{100 * np.mean(z <= 2):.0f} %"
        lines.append(f"| {snr:g} dB | {inp} | {size} | {method} | {len(g)} | "
                     f"{100 * g.determined.mean():.0f} % | "
                     f"{100 * np.median(rt):.1f} % | {100 * np.quantile(rt, 0.9):.1f} % | "
                     f"{np.median(dq):.3f} | {np.quantile(dq, 0.9):.3f} | {det_txt} | "
                     f"{cov_txt} | {g.seconds.median():.2f} |")
    det = df[(df.method == "fourier") & df.determined.astype(bool) & (df.input == "float")
             & (df["size"] == 128)]
    if len(det):
        rt = np.concatenate([np.abs(det.T1_hat - det.T1) / det.T1,
                             np.abs(det.T2_hat - det.T2) / det.T2])
        dq = np.concatenate([np.abs(det.q1_hat - det.q1), np.abs(det.q2_hat - det.q2)])
        lines.append("")
        lines.append(f"Fourier, float 128 px, only the pairs it reports as determined "
                     f"({len(det)}, both SNRs pooled): median "
                     f"abs(ΔT)/T {100 * np.median(rt):.1f} %, median abs(Δq) "
                     f"{np.median(dq):.3f}.")
    return "\n".join(lines)


def restoration_md(df: pd.DataFrame) -> str:
    order = list(dict.fromkeys(df.method))
    base = df[df.method == "degraded"].set_index(["image", "preset", "T"])
    lines = ["| T | method | median PSNR (dB) | median PSNR gain (dB) | median SSIM | "
             "median SSIM gain |", "|---|---|---|---|---|---|"]
    for T, gT in df.groupby("T"):
        for m in order:
            g = gT[gT.method == m].set_index(["image", "preset", "T"])
            gain = g.psnr - base.psnr.loc[g.index]
            sgain = g.ssim - base.ssim.loc[g.index]
            lines.append(f"| {T:g} | {m} | {g.psnr.median():.2f} | {gain.median():+.2f} | "
                         f"{g.ssim.median():.3f} | {sgain.median():+.3f} |")
    return "\n".join(lines)


def invariance_md(df: pd.DataFrame) -> str:
    lines = ["| degradation | T | " + " | ".join(dict.fromkeys(df.family)) + " |"]
    fams = list(dict.fromkeys(df.family))
    lines.append("|---|---|" + "---|" * len(fams))
    for (deg, s), g in df.groupby(["degradation", "strength"], sort=False):
        cells = []
        for fam in fams:
            r = g[g.family == fam]
            if not len(r):
                cells.append("—")
                continue
            r = r.iloc[0]
            cells.append(f"{100 * r.top1:.0f} % / {fmt(100 * r.median_rel_deviation, 1)}")
        lines.append(f"| {deg} | {s:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def page(est: pd.DataFrame | None, rest: pd.DataFrame | None, inv: pd.DataFrame | None,
         bench_block: str, meta: dict[str, str]) -> str:
    pre = presets()
    skipped = [n for n in WEATHER if n not in pre]
    parts = [
        "# Weather: simulation, two-image estimation, restoration, invariant matching",
        "",
        "*Written by `benchmarks/weather_report.py` "
        f"({meta.get('date', '')}; {meta.get('cmd', '')}); timings by "
        "`benchmarks/bench_weather.py`. Every number below was measured on this project's "
        "shared 2-core machine; none is copied from the thesis.*",
        "",
        "## What the functions do (SPEC §4, applications)",
        "",
        "- `veil.simulate.weather(image, T, q)` — `g = f * h`, with `h` the energy-conserving "
        "image-formation kernel of `veil.apsf.kernel(..., include_direct=True)`: the unscattered "
        "`e^{-T}` part as a delta, the scattered part as the calibrated glow. Reflect borders "
        "(half-sample symmetric): with a symmetric kernel summing to one, the mean brightness "
        "is unchanged exactly (tested). Kernels are large (the 40° glow cone: ~1300 px at the "
        "default 1 mrad/px), so large kernels go through the exact DCT path: for reflect "
        "borders and a kernel symmetric about both axes the orthonormal DCT-II diagonalizes "
        "the convolution (Martucci 1994) — no padding, one real transform pair over all "
        "channels in float32.",
        "- `veil.simulate.glow(image, T, q, lights=...)` — only the lights are spread: "
        "`out = image·(1 − M) + (gain·L) * h`; the lights' energy is conserved (`gain=1`).",
        "- `veil.simulate.convolve` — direct (separable by SVD test), padded rFFT (any mode, "
        "any kernel), exact DCT; `auto` picks by a cost model; all agree (tests: 1e-11 in "
        "double, 1e-5 in single precision).",
        "- `veil.estimate.from_pair(g1, g2)` — see below.",
        "- `veil.restore.deconvolve` / `unweather` — Wiener (signal power estimated from the "
        "image's radial power spectrum minus the noise), Tikhonov (Laplacian, α by GCV), "
        "Richardson–Lucy (stopped at the noise level); all in the DCT basis that matches the "
        "reflect-border blur model; noise σ from the wavelet (Haar HH) median absolute "
        "deviation.",
        "",
        f"Presets: the calibrated APSF covers q in [{min(calibration_table()['q']):g}, "
        f"{max(calibration_table()['q']):g}] and T in [{min(calibration_table()['T']):g}, "
        f"{max(calibration_table()['T']):g}], so the measurements use "
        + ", ".join(f"{n} (q = {q:g})" for n, q in pre.items())
        + (f"; {', '.join(skipped)} (q outside that range) cannot be rendered with the "
           "energy-conserving kernel and are not measured." if skipped else "."),
        f"Pixel angle of the restoration and invariance measurements: {PA:g} rad/px (a wide "
        f"lens on images of ~{meta.get('size', '')} px); the estimation stage uses the default "
        "settings (60° over the width) unless --pixel-angle is given.",
        "",
        "## Two-image estimation (SPEC §4 app. 2)",
        "",
        "Model: `g_i = f * h_i + n_i`, f unknown, white noise of unknown variance v_i. In "
        "the DCT basis (reflect borders, symmetric kernels) `G_i = λ_i F + N_i` exactly. "
        "With `ρ = λ1/λ2` the statistics `G1 (G1 − ρ G2) = G1 (N1 − ρ N2)` and "
        "`G2 (G2 − G1/ρ)` have means v1 and v2 whatever the scene. The Fourier estimator "
        "averages them over ~100–200 radial frequency bands (each low-frequency coefficient "
        "with its own ratio; bands one DCT index wide at low frequency, 2 % of the frequency "
        "wide above), and fits (T1, q1, T2, q2) by weighted least squares with the two noise "
        "variances as intercepts shared by all bands, solved in closed form at every trial "
        "(variable projection): the noise levels are estimated with the weather, not read "
        "off the images beforehand. Weights are the 2×2 inverse covariances of the band "
        "statistics given F (each low-frequency coefficient with its own eigenvalues, the "
        "scene power per band), refreshed between rounds (iteratively reweighted least "
        "squares, first round tempered by the λ1 = λ2 intercepts); three fits start from "
        "the best pairs in distinct basins of an 8 × 5 grid of kernels ranked by the "
        "profile χ² on a subset of coefficients, and the best is kept. Integer or "
        "8/16-bit-quantized input floors the noise variances at "
        "half the quantization variance (step²/12). Standard errors from `s² (JᵀJ)⁻¹` with "
        "`s² = max(1, RMS²)`, widened along the valley (below) by two profile fits with T1 "
        "held at ±15 % and by the other starts' solutions (offset / sqrt(Δχ²)). "
        "Identifiability: the data fix only `λ1/λ2`; "
        "`determined=False` with a reason for identical conditions (λ1 = λ2 explains the "
        "pair), a (near-)singular Jacobian, an estimate on the edge of the search range, "
        "a second solution more than 3 SE away that fits within Δχ² < 9 (ambiguous), "
        "a poor fit (RMS residual > 3 noise units; > 10 for quantized input, whose error is "
        "not white on smooth images), or standard errors above 25 % of T or 0.05 in q. The "
        "Mellin variant fits the thesis's `M(g1)/M(g2) = M(h1)/M(h2)` (thesis eq. 1.3), "
        "which holds for Mellin convolution, not ordinary convolution (unchanged; its rows "
        "are those of the previous run).",
        "",
        "Pairs: each of 8 bundled images (moon, camera, coins, astronaut, coffee, chelsea, "
        "rocket, clock; 128 px; the 512 px row: moon and camera only) under one preset "
        "(q jittered by ±0.02) "
        "and a random second preset, T1, T2 uniform in [1.2, 6] (at least 0.5 apart), white "
        "noise at the stated SNR (σ = std(g) / 10^(SNR/20)); `uint8` rows then clip and "
        "round the pair to 8 bits, as a file would hold it. Noise estimated by the "
        "estimator. SE coverage: the share of |estimate − truth| ≤ 2 SE over the four "
        "parameters of the determined pairs (95 % for honest Gaussian errors).",
        "",
        estimation_md(est) if est is not None else "*(not run)*",
        "",
        "Before this estimator (the per-coefficient profile likelihood with the noise ratio "
        "read off the images, same pairs and seeds, float input, 128 px): 40 dB — 91 % "
        "determined, median abs(ΔT)/T 1.1 %, 90th pct 12.6 %, 3.61 s / pair; 30 dB — 84 %, "
        "7.1 %, 32.2 %, 4.04 s; determined pairs pooled 2.7 %. On the lead's 512² camera "
        "pairs (T 2 / 4, q 0.85) it gave T 1.79 / 3.72 at 40 dB and failed on 8-bit input "
        "(T1 1.27, at the range edge); see the report of this change for the new values. "
        "It now refuses more pairs (the flags below), and those it keeps are closer.",
        "",
        "Why pairs are refused (this run): rain's q = 0.95 is the upper end of the "
        "calibrated q range, so true values sit on the edge and are flagged; the pair nearly "
        "fixes only λ1/λ2, so a common change of both kernels (both T and q lower together) "
        "is a long, curved, shallow valley — fits from different starts that end more than "
        "3 SE apart within Δχ² < 9 are reported as ambiguous. Weak points, measured: the "
        "standard errors are widened along that valley by two profile fits (T1 held at "
        "±15 %) but still cover the truth less often than Gaussian errors would (the "
        "coverage column; 95 % expected); at 30 dB and for 8-bit input a few determined "
        "pairs are off by more than 10 % in T, biased low along the valley. Pure 8-bit "
        "quantization of smooth images without other noise is not white (flat areas keep "
        "one level): the fit accepts RMS residuals up to 10 there and inflates the errors by "
        "it. Runtime: 1.6–2 s per pair at 128 px on this shared machine (the previous "
        "estimator 3.6–4 s), but 25 s at 512 px: three starts plus two profile fits evaluate "
        "several hundred trial kernel pairs, each over every coefficient of the lowest bands "
        "and all bands — far from the ≪ 1 s aimed at (a tabulated λ(T, q) per band would be "
        "the fix).",
        "",
        "## Restoration (SPEC §4 app. 3)",
        "",
        "The first 8 images under haze and fog at T = 2 and 4 (32 cases), 40 dB noise, "
        "restored with the true kernel. skimage's `wiener` (periodic FFT, Laplacian "
        "regularizer by default) gets `balance = σ² / var(g)`; its `richardson_lucy` 30 "
        "iterations.",
        "",
        restoration_md(rest) if rest is not None else "*(not run)*",
        "",
        "Reading this table fairly: the blur was simulated with reflect borders, which veil's "
        "DCT-domain deconvolution models exactly; skimage's `wiener` assumes a periodic image "
        "and `richardson_lucy` zero borders (light lost at the frame), and with kernels about "
        "half the image width (71 px on 128 px) that mismatch dominates their scores — it "
        "measures the boundary model as much as the method. veil's Richardson–Lucy stops at "
        "the noise level (discrepancy principle) within 50 iterations, too early for the "
        "strong glow at T = 4: the linear filters are the better choice there.",
        "",
        "## Weather-invariant matching (SPEC §4 app. 4)",
        "",
        "Rows added to `veil.experiments.invariance_report` by "
        "`veil._weather_degradations.register()` (through `experiments.register_degradation`): "
        "`weather_<preset>` (APSF blur, zero canvas grown so no light is lost) and "
        "`weather_<preset>+geometry+noise` (shift 8 px, scale 1.2^±1, blur, noise σ = 0.005). "
        "Cells: top-1 matching rate / median relative feature deviation (%).",
        "",
        invariance_md(inv) if inv is not None else "*(not run)*",
        "",
        "Why Hu reads 0.0 under weather alone: a radially symmetric kernel that keeps the "
        "mass adds the same variance to μ20 and μ02 and leaves μ11 and every third-order "
        "central moment unchanged, so Hu's φ2 … φ7 are exactly invariant (checked: φ1 of "
        "camera went 0.339 → 0.426, φ2, φ3 identical) and the median over the 7 features is "
        "0; φ1 alone carries the change. The same argument makes the Flusser–Suk C and E1 "
        "families exact (≈1e-14 here). With geometry and noise (this run): Hu and C keep "
        "100 % top-1 in every row, Z 85–100 %, E1 80–100 %, P 55–95 %, B 70–100 %, k (Mellin) "
        "20–60 %, being origin-dependent under the shift.",
        "",
        "## Timings",
        "",
        START,
        bench_block.strip() or "*(run `benchmarks/bench_weather.py`)*",
        END,
        "",
    ]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--stages", default="estimation,restoration,invariance")
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--reuse", action="store_true", help="use cached CSVs of skipped stages")
    ap.add_argument("--snr", default="40,30", help="SNRs (dB) of the estimation stage")
    ap.add_argument("--methods", default="fourier,mellin",
                    help="estimators of the estimation stage")
    ap.add_argument("--images", type=int, default=8,
                    help="estimation: the first N bundled images (fewer for large sizes)")
    ap.add_argument("--uint8", action="store_true",
                    help="estimation: quantize the noisy pair to 8 bits (what a file holds)")
    ap.add_argument("--pixel-angle", type=float, default=None,
                    help="estimation: radians per pixel (default: the default settings)")
    args = ap.parse_args(argv)
    methods = tuple(args.methods.split(","))
    OUT.mkdir(parents=True, exist_ok=True)
    stages = set(args.stages.split(","))
    tables: dict[str, pd.DataFrame | None] = {}
    snrs = tuple(float(x) for x in args.snr.split(","))
    for name, fn in (("estimation", lambda: stage_estimation(args.size, snrs=snrs,
                                                             methods=methods,
                                                             uint8=args.uint8,
                                                             n_images=args.images,
                                                             pixel_angle=args.pixel_angle)),
                     ("restoration", lambda: stage_restoration(args.size)),
                     ("invariance", lambda: stage_invariance(128, args.repeats))):
        path = OUT / f"weather_{name}.csv"
        parts = sorted(OUT.glob(f"weather_{name}_*.csv"))
        if name == "estimation" and name in stages and (
                args.snr != "40,30" or args.uint8 or args.methods != "fourier,mellin"):
            # a part file (the page is then built from all parts with --stages none --reuse)
            tag = args.snr.replace(",", "_") + ("_u8" if args.uint8 else "") + (
                f"_s{args.size}" if args.size != 128 else "") + (
                f"_{args.methods.replace(',', '_')}" if args.methods != "fourier,mellin"
                else "")
            path = OUT / f"weather_{name}_{tag}.csv"
        elif name not in stages and not path.exists() and parts:
            tables[name] = pd.concat([pd.read_csv(p) for p in parts], ignore_index=True)
            continue
        if name in stages:
            t0 = time.perf_counter()
            df = fn()
            df.to_csv(path, index=False)
            print(f"{name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
            tables[name] = df
        elif path.exists():
            tables[name] = pd.read_csv(path)
        else:
            tables[name] = None
    block = ""
    if DOC.exists():
        text = DOC.read_text()
        if START in text and END in text:
            block = text.split(START, 1)[1].split(END, 1)[0]
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "cmd": "python benchmarks/weather_report.py " + " ".join(argv or sys.argv[1:]),
            "size": str(args.size)}
    DOC.write_text(page(tables["estimation"], tables["restoration"], tables["invariance"],
                        block, meta))
    print(DOC)
    return 0


if __name__ == "__main__":
    sys.exit(main())
