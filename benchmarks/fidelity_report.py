"""Write docs/fidelity.md and docs/img/fidelity_*.png: veil's media model against Mitsuba 3.

Run:  PYTHONPATH=src .venv/bin/python benchmarks/fidelity_report.py   (about a minute)

Reads the reference renders of benchmarks/references/*.npz (written by
benchmarks/render_references.py; nothing is rendered here) and, for each scene, predicts the
hazy render from its clear render with the physics given — ``β = σ_t`` per channel, ``q = g``,
the per-pixel distance along the ray as the depth, the pixel angle of the camera, the
single-scattering albedo where the model takes one — and two numbers per channel fitted by
least squares to the render:

- fit (a): illumination ι and ambient L per channel;
- fit (b): the ambient set to the horizon radiance L∞ of the medium (the render of the medium
  alone, its mean per channel), only ι fitted.

Models: veil's :func:`veil.simulate.medium`; Koschmieder ``ι J t + L (1 − t)``,
``t = exp(−σ_t ℓ)``; the single-scattering baseline :func:`veil.simulate.single_scattering`
(Koschmieder with its guided-filter transmission, guided by the clear image), ι and L applied
to its two terms. The script uses only veil's public API and works with whatever model the
checked-out veil has: rerun it after the model changes.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image
from scipy.optimize import least_squares

import veil
from veil import media, simulate

ROOT = Path(__file__).resolve().parents[1]
REFS = ROOT / "benchmarks" / "references"
DOC = ROOT / "docs" / "fidelity.md"
IMG = ROOT / "docs" / "img"
STDERR_FLOOR = 1e-4  # radiance; keeps the normalized residual finite where a render is exact
Model = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (illumination, ambient) -> image


def load(path: Path) -> dict[str, Any]:
    """One reference scene: float64 arrays and its description."""
    with np.load(path) as z:
        ref: dict[str, Any] = {k: z[k].astype(np.float64) for k in z.files if k != "scene"}
        ref["scene"] = json.loads(str(z["scene"]))
    return ref


# ---------------------------------------------------------------------------------------------
# the models, each as a function of (illumination, ambient) per channel

def _medium_kwargs(desc: dict[str, Any]) -> dict[str, Any]:
    kw: dict[str, Any] = {"beta": tuple(desc["sigma_t"]), "q": float(desc["g"]),
                          "pixel_angle": float(desc["pixel_angle"])}
    fields = {f.name for f in dataclasses.fields(media.Medium)}
    if "albedo" in fields:  # the single-scattering albedo, where the model takes one
        kw["albedo"] = tuple(desc["albedo"])
    return kw


def veil_model(ref: dict[str, Any]) -> Model:
    clear, ell, desc = ref["clear"], ref["distance"], ref["scene"]
    base = _medium_kwargs(desc)

    def predict(ill: np.ndarray, amb: np.ndarray) -> np.ndarray:
        med = media.Medium(ambient=tuple(amb), illumination=tuple(ill), **base)
        return np.asarray(simulate.medium(clear, med, ell), np.float64)

    return predict


def koschmieder_model(ref: dict[str, Any]) -> Model:
    clear, ell = ref["clear"], ref["distance"]
    beta = np.asarray(ref["scene"]["sigma_t"])
    with np.errstate(over="ignore", invalid="ignore"):
        t = np.where(np.isfinite(ell)[..., None], np.exp(-ell[..., None] * beta), 0.0)

    def predict(ill: np.ndarray, amb: np.ndarray) -> np.ndarray:
        return ill * clear * t + amb * (1.0 - t)

    return predict


def single_scattering_model(ref: dict[str, Any]) -> Model:
    clear, ell = ref["clear"], ref["distance"]
    beta = tuple(ref["scene"]["sigma_t"])
    direct = np.asarray(simulate.single_scattering(clear, ell, beta, ambient=0.0), np.float64)
    veil_term = np.asarray(simulate.single_scattering(clear, ell, beta, ambient=1.0),
                           np.float64) - direct  # 1 - t, t guided by the clear image

    def predict(ill: np.ndarray, amb: np.ndarray) -> np.ndarray:
        return ill * direct + amb * veil_term

    return predict


MODELS: dict[str, Callable[[dict[str, Any]], Model]] = {
    "veil": veil_model, "Koschmieder": koschmieder_model,
    "single scattering": single_scattering_model,
}


# ---------------------------------------------------------------------------------------------
# fitting and scoring

#: A jump of the log distance between 4-neighbours above which both pixels count as "on a
#: depth edge" (their footprints may hold two surfaces, or a surface and the sky).
EDGE_LOG_JUMP = 0.1


def depth_edges(ell: np.ndarray) -> np.ndarray:
    """Pixels on a depth discontinuity: next to the sky, or where ln ℓ bends sharply.

    The renders' radiance is the mean over each pixel's footprint (box filter), their
    distance that of the ray through its centre: where the footprint straddles an edge the
    pixel's light comes partly from a surface its distance does not describe (a lamp that
    covers a third of a pixel whose centre sees the sky). No model given one distance per
    pixel can be right there. An edge is a surface pixel with a sky 4-neighbour (and that
    neighbour), or one where the second difference of ln ℓ along a row or a column exceeds
    EDGE_LOG_JUMP (with both neighbours that share the jump); a plane seen at a grazing
    angle bends ln ℓ only gently, except in the last rows before its horizon.
    """
    finite = np.isfinite(ell)
    lg = np.log(np.where(finite, ell, 1.0))
    edge = np.zeros(ell.shape, bool)
    for axis in (0, 1):
        n = ell.shape[axis]
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(0, n - 1), slice(1, n)
        sky_step = finite[tuple(lo)] != finite[tuple(hi)]
        edge[tuple(lo)] |= sky_step
        edge[tuple(hi)] |= sky_step
        three = [[slice(None)] * 2 for _ in range(3)]
        for k in range(3):
            three[k][axis] = slice(k, n - 2 + k)
        d2 = np.abs(np.diff(lg, n=2, axis=axis)) > EDGE_LOG_JUMP
        d2 &= finite[tuple(three[0])] & finite[tuple(three[1])] & finite[tuple(three[2])]
        for k in range(3):
            edge[tuple(three[k])] |= d2
    return edge


def fit(model: Model, target: np.ndarray, horizon: np.ndarray | None,
        mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares (ι, L) per channel — or ι alone with L = horizon — and the prediction.

    Starts from the linear solution (every model here is affine in ι and L up to clipping at
    0) and refines it on the model itself, so a model that is not affine is still fitted.
    ``mask`` (H, W): fit on those pixels only.
    """
    nch = target.shape[-1]
    keep = np.ones(target.shape[:-1], bool) if mask is None else np.asarray(mask, bool)
    one, zero = np.ones(nch), np.zeros(nch)
    a = model(one, zero)  # the ι term
    b = model(one, one) - a  # the L term
    ill0, amb0 = np.empty(nch), np.empty(nch)
    for c in range(nch):
        ac, bc, tc = a[..., c][keep], b[..., c][keep], target[..., c][keep]
        if horizon is None:
            m = np.stack([ac, bc], 1)
            (ill0[c], amb0[c]), *_ = np.linalg.lstsq(m, tc, rcond=None)
        else:
            amb0[c] = horizon[c]
            r = tc - horizon[c] * bc
            ill0[c] = float(np.sum(ac * r) / max(np.sum(ac ** 2), 1e-30))
    ill0 = np.clip(ill0, 1e-3, 2.0)  # veil.media.Medium accepts illumination in (0, 2]
    amb0 = np.clip(amb0, 0.0, None)

    if horizon is None:
        def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return x[:nch], x[nch:]
        x0 = np.concatenate([ill0, amb0])
        lo = np.concatenate([np.full(nch, 1e-3), zero])
        hi = np.concatenate([np.full(nch, 2.0), np.full(nch, np.inf)])
    else:
        def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return x, horizon
        x0, lo, hi = ill0, np.full(nch, 1e-3), np.full(nch, 2.0)

    def residual(x: np.ndarray) -> np.ndarray:
        return (model(*unpack(x)) - target)[keep].ravel()

    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=0.1, diff_step=1e-4,
                        max_nfev=60)
    ill, amb = unpack(sol.x)
    return ill, amb, model(ill, amb)


def scores(pred: np.ndarray, ref: dict[str, Any], mask: np.ndarray | None = None
           ) -> dict[str, float]:
    """ρ = RMS(model − render) / RMS(stderr); χ = RMS((model − render) / stderr)."""
    keep = np.ones(pred.shape[:-1], bool) if mask is None else mask
    err = np.maximum(ref["hazy_stderr"], STDERR_FLOOR)[keep]
    res = (pred - ref["hazy"])[keep]
    rho = float(np.sqrt(np.mean(res ** 2) / np.mean(err ** 2)))
    chi = float(np.sqrt(np.mean((res / err) ** 2)))
    return {"rho": rho, "chi": chi}


def distance_trend(pred: np.ndarray, ref: dict[str, Any]) -> list[tuple[str, float]]:
    """Mean (model − render) / mean(render) in distance bins (signed; sky excluded)."""
    ell = ref["distance"]
    finite = np.isfinite(ell)
    edges = np.quantile(ell[finite], [0, 0.25, 0.5, 0.75, 1.0])
    res = (pred - ref["hazy"]).mean(-1)
    scale = float(ref["hazy"][finite].mean())
    out = []
    for lo, hi in itertools.pairwise(edges):
        m = finite & (ell >= lo) & (ell <= hi)
        out.append((f"{lo:.0f}–{hi:.0f} m", float(res[m].mean() / scale)))
    return out


def render_illumination(ref: dict[str, Any]) -> float:
    """The scene's illumination ι in a render: ``hazy ≈ path + ι · object`` (least squares
    over the pixels that see a surface; interactions of the two included in ι)."""
    m = np.isfinite(ref["distance"])
    rest = (ref["hazy"] - ref["path"])[m].ravel()
    o = ref["object"][m].ravel()
    return float(np.sum(o * rest) / max(np.sum(o * o), 1e-30))


def physics(ref: dict[str, Any]) -> dict[str, float]:
    """What the render's parts say about the image formation (means over non-sky pixels)."""
    ell, desc = ref["distance"], ref["scene"]
    beta = np.asarray(desc["sigma_t"])
    finite = np.isfinite(ell)
    with np.errstate(over="ignore", invalid="ignore"):
        t = np.where(finite[..., None], np.exp(-ell[..., None] * beta), 0.0)
    L_inf = ref["horizon"].mean(axis=(0, 1))
    path, obj, obj_clear = ref["path"], ref["object"], ref["object_clear"]
    m = finite
    airlight = float(path[m].mean() / max((L_inf * (1 - t))[m].mean(), 1e-12))
    glow_gain = float(obj[m].mean() / max((obj_clear * t)[m].mean(), 1e-12))
    ill = render_illumination(ref)
    # veil's veil in front of the same black scene with L = L∞ (the model's shadowing of the
    # medium by the scene), against the render's path radiance
    med = media.Medium(ambient=tuple(L_inf), **_medium_kwargs(desc))
    veil_path = np.asarray(simulate.medium(np.zeros_like(ref["clear"]), med, ell), np.float64)
    veil_airlight = float(veil_path[m].mean() / max((L_inf * (1 - t))[m].mean(), 1e-12))
    err = np.maximum(ref["path_stderr"], STDERR_FLOOR)
    path_rho = float(np.sqrt(np.mean((veil_path - path)[m] ** 2) / np.mean(err[m] ** 2)))
    # and its object light (sky off: ambient 0) against the object render
    dark = media.Medium(ambient=(0.0,) * len(L_inf), **_medium_kwargs(desc))
    veil_obj = np.asarray(simulate.medium(obj_clear, dark, ell), np.float64)
    veil_gain = float(veil_obj[m].mean() / max((obj_clear * t)[m].mean(), 1e-12))
    return {"L_inf": float(L_inf.mean()), "airlight_ratio": airlight, "glow_gain": glow_gain,
            "illumination": ill, "t_mean": float(t[m].mean()),
            "veil_airlight_ratio": veil_airlight, "path_rho": path_rho,
            "veil_glow_gain": veil_gain}


# ---------------------------------------------------------------------------------------------
# report

def _srgb(x: np.ndarray, scale: float) -> np.ndarray:
    y = np.clip(x * scale, 0.0, 1.0)
    return np.where(y <= 0.0031308, 12.92 * y, 1.055 * y ** (1 / 2.4) - 0.055)


def figure(name: str, ref: dict[str, Any], preds: dict[str, np.ndarray]) -> str:
    """Clear, render, and (model − render) / stderr maps (channel mean) for each model."""
    hazy = ref["hazy"]
    scale = 1.0 / max(float(np.quantile(ref["clear"], 0.99)), 1e-6)
    err = np.maximum(ref["hazy_stderr"], STDERR_FLOOR)
    keys = list(preds)
    fig, axes = plt.subplots(1, 2 + len(keys), figsize=(2.1 * (2 + len(keys)), 2.0))
    axes[0].imshow(_srgb(ref["clear"], scale))
    axes[0].set_title("clear", fontsize=7)
    axes[1].imshow(_srgb(hazy, scale))
    axes[1].set_title("Mitsuba (hazy)", fontsize=7)
    im = None
    for ax, k in zip(axes[2:], keys):
        z = ((preds[k] - hazy) / err).mean(-1) * np.sqrt(3)  # unit variance for pure noise
        im = ax.imshow(z, cmap="RdBu_r", vmin=-10, vmax=10)
        ax.set_title(f"{k}: (model−render)/σ", fontsize=6)
    for ax in axes:
        ax.axis("off")
    if im is not None:
        fig.colorbar(im, ax=axes[-1], fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
    fig.suptitle(name, fontsize=8)
    fig.tight_layout()
    IMG.mkdir(parents=True, exist_ok=True)
    out = IMG / f"fidelity_{name}.png"
    fig.savefig(out, dpi=64)
    plt.close(fig)
    # A 64-colour palette: the maps are noise, which a full-colour PNG cannot compress.
    Image.open(out).convert("RGB").quantize(64).save(out, optimize=True)
    return out.relative_to(DOC.parent).as_posix()


def _git_rev() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def evaluate(path: Path) -> dict[str, Any]:
    ref = load(path)
    desc = ref["scene"]
    L_inf = ref["horizon"].mean(axis=(0, 1))
    row: dict[str, Any] = {"name": path.stem, "desc": desc, "L_inf": L_inf,
                           "noise": float(np.sqrt(np.mean(ref["hazy_stderr"] ** 2))
                                          / ref["hazy"].mean()),
                           "physics": physics(ref), "fits": {}, "fits_single": {}}
    single = ~depth_edges(ref["distance"])
    row["edge_share"] = float(1.0 - single.mean())
    preds = {}
    for mname, make in MODELS.items():
        t0 = time.perf_counter()
        model = make(ref)
        for fname, horizon in (("a", None), ("b", L_inf)):
            ill, amb, pred = fit(model, ref["hazy"], horizon)
            row["fits"][(mname, fname)] = {"ill": ill, "amb": amb, **scores(pred, ref),
                                           "trend": distance_trend(pred, ref)}
            preds[f"{mname} ({fname})"] = pred
            # the same fit on the pixels off depth edges (one surface per footprint)
            ill, amb, pred = fit(model, ref["hazy"], horizon, mask=single)
            row["fits_single"][(mname, fname)] = scores(pred, ref, single)
        row.setdefault("seconds", {})[mname] = time.perf_counter() - t0
    order = ["veil (a)", "veil (b)", "Koschmieder (a)", "single scattering (a)"]
    row["figure"] = figure(path.stem, ref, {k: preds[k] for k in order})
    return row


def _fmt3(v: np.ndarray) -> str:
    return "/".join(f"{x:.3g}" if 0 < abs(x) < 0.1 else f"{x:.2f}" for x in v)


def write(rows: list[dict[str, Any]]) -> str:
    taus = [tau for r in rows for tau in r["desc"]["optical_radius"] if tau > 0]
    tau_lo, tau_hi = min(taus, default=0.0), max(taus, default=0.0)
    lines = [
        "# Fidelity: veil's media model against Mitsuba 3 renders",
        "",
        "Written by `benchmarks/fidelity_report.py` from the reference renders in",
        "`benchmarks/references/` (`benchmarks/render_references.py`, Mitsuba "
        f"{rows[0]['desc']['mitsuba_version']}); veil {veil.__version__} at commit "
        f"`{_git_rev()}`, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
        "Rerun it after the model changes: the numbers below are today's.",
        "",
        "## The renders",
        "",
        "Each scene is a homogeneous Henyey–Greenstein medium (σ_t, single-scattering albedo,",
        "g per channel) filling a hemisphere over a textured ground (fog lying on the ground;",
        f"optical radius {tau_lo:.0f}–{tau_hi:.0f}), lit by a uniform sky of constant",
        "radiance, seen by a pinhole camera of 40° horizontal field of view at "
        f"{rows[0]['desc']['shape'][1]}×{rows[0]['desc']['shape'][0]} pixels. `volpath`",
        "(`volpathmis`, its spectral-MIS form, for the chromatic water),",
        "path depth capped only at 100 000 events, Russian roulette off, box pixel filter;",
        "every part is the mean of",
        "16 independent renders (seeds 0–15), the standard error σ per pixel from their spread.",
        "The parts: `clear` (no medium), `hazy`, `path` (the medium's own light, objects black),",
        "`object` (sky off, objects black and emitting their clear radiance), `horizon` (the",
        "medium alone: L∞), `distance` along the ray and `zdepth`.",
        "",
        "Layouts: *ground* — the camera looks down at the ground so that the centre column",
        "sees it from 4 m (bottom row) to 44 m (top row), 1.5–13 m for water (the seabed); the",
        "reflectance is scikit-image's astronaut (linear, 0.04–0.85) mirror-tiled every 4 m",
        "(1.5 m under water), so the texture covers the whole frame. *objects* — camera 1.6 m",
        "high, four textured boxes 8–30 m away on the ground, a 48 m × 8 m wall at 40 m and open",
        "sky above it (depth discontinuities). *night* — five spherical lamps (radius 0.2 m,",
        "radiance 40/30/18) 10–42 m away and 2.4–3.5 m high light the ground, sky radiance",
        "0.03, the sky above the horizon in the frame.",
        "",
        "Notes. An absorbing medium that encloses the scene with a large optical radius is dark",
        "inside (the sky's light dies on the way in: the smog at radius 160 m rendered at 1 % of",
        "the sky), so smog and water fill spheres of radius 14–60 m, a few absorption lengths:",
        "their L∞ is below the sky's radiance and depends on that size (`medium_radius` in each",
        "file). Path depth is capped at 100 000 events because an unbounded depth (−1) left",
        "some passes running for ever (a path that never ends). Plain `volpath` on a chromatic",
        "haze was about 10× noisier than `volpathmis`.",
        "",
        "| scene | layout | σ_t (m⁻¹, R/G/B) | albedo | g | distance (m) | sky | L∞ | noise |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        d = r["desc"]
        lines.append(
            f"| {r['name']} | {d['layout']} | {_fmt3(d['sigma_t'])} | {_fmt3(d['albedo'])} | "
            f"{d['g']:.2f} | {d['distance_range'][0]:.1f}–{d['distance_range'][1]:.1f} | "
            f"{100 * d['sky_fraction']:.0f} % | {_fmt3(r['L_inf'])} | "
            f"{100 * r['noise']:.1f} % |")
    lines += [
        "",
        "*noise*: RMS(σ) / mean(hazy) of the stored mean image. *sky*: share of pixels whose",
        "ray meets nothing (distance ∞).",
        "",
        "## Residual over render noise",
        "",
        "**ρ = RMS(model − render) / RMS(σ)** over all pixels and channels, σ the render's",
        "per-pixel standard error: ρ = 1 is a model as good as the render's noise allows; a",
        "model off by k times the noise has ρ ≈ sqrt(1 + k²). χ (in parentheses) is",
        "RMS((model − render)/σ), pixel by pixel (weighs dark, low-noise pixels more). The fits",
        "minimize the plain squared residual (what ρ measures). (a): ι and L fitted per channel;",
        "(b): L = L∞, only ι fitted.",
        "",
    ]
    models = list(MODELS)
    head = "| scene | " + " | ".join(f"{m} (a)" for m in models) + " | " + " | ".join(
        f"{m} (b)" for m in models) + " |"
    lines += [head, "| --- " * (1 + 2 * len(models)) + "|"]
    for r in rows:
        cells = [f"{r['fits'][(m, f)]['rho']:.1f} ({r['fits'][(m, f)]['chi']:.1f})"
                 for f in ("a", "b") for m in models]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The same fits on the pixels off depth edges only (`depth_edges`: a surface pixel",
        "next to the sky and that sky pixel, or three pixels in a row or column where the",
        f"second difference of ln ℓ exceeds {EDGE_LOG_JUMP:g} — a plane at a grazing angle",
        "bends ln ℓ gently, except in the last rows before its horizon). A",
        "render's pixel is the mean radiance over its footprint, its distance that of the",
        "centre ray, so at an edge a pixel's light comes partly from a surface its distance",
        "does not describe — a lamp covering a third of a pixel whose centre sees the sky is",
        "40 times brighter than the sky the model is told is there. *edges*: the share of",
        "pixels left out.",
        "",
        "| scene | edges | " + " | ".join(f"{m} (a)" for m in models) + " | " + " | ".join(
            f"{m} (b)" for m in models) + " |",
        "| --- " * (2 + 2 * len(models)) + "|",
    ]
    for r in rows:
        cells = [f"{r['fits_single'][(m, f)]['rho']:.1f} ({r['fits_single'][(m, f)]['chi']:.1f})"
                 for f in ("a", "b") for m in models]
        lines.append(f"| {r['name']} | {100 * r['edge_share']:.0f} % | " + " | ".join(cells)
                     + " |")
    n = len(rows)
    va = [r["fits"][("veil", "a")]["rho"] for r in rows]
    vb = [r["fits"][("veil", "b")]["rho"] for r in rows]
    ka = [r["fits"][("Koschmieder", "a")]["rho"] for r in rows]
    kb = [r["fits"][("Koschmieder", "b")]["rho"] for r in rows]
    takes_albedo = "albedo" in {f.name for f in dataclasses.fields(media.Medium)}
    lines += [
        "",
        "Against the targets of the fidelity issue (ρ, this suite):",
        f"- fit (a) ρ ≤ 2 on every scene: {sum(v <= 2 for v in va)} of {n} "
        f"(worst {max(va):.1f});",
        f"- fit (b) ρ ≤ 3 on every scene: {sum(v <= 3 for v in vb)} of {n} "
        f"(worst {max(vb):.1f});",
        "- never worse than Koschmieder with the same fit: "
        f"(a) {sum(v <= k for v, k in zip(va, ka))} of {n}, "
        f"(b) {sum(v <= k for v, k in zip(vb, kb))} of {n}.",
        "- off depth edges: fit (a) ρ ≤ 2 on "
        f"{sum(r['fits_single'][('veil', 'a')]['rho'] <= 2 for r in rows)} of {n}, fit (b)"
        f" ρ ≤ 3 on {sum(r['fits_single'][('veil', 'b')]['rho'] <= 3 for r in rows)} of {n}.",
        "",
        "veil's `Medium` " + ("takes the single-scattering albedo: it is given." if takes_albedo
                              else "has no single-scattering albedo yet: the renders' albedo "
                              "is not passed (absorption shows only through the fit)."),
    ]
    lines += [
        "",
        "## Fitted parameters",
        "",
        "ι and L per channel (R/G/B) of fit (a), and ι of fit (b) (where L = L∞).",
        "",
        "| scene | veil ι (a) | veil L (a) | veil ι (b) | Koschmieder ι (a) | "
        "Koschmieder L (a) | L∞ |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        va, vb, ka = r["fits"][("veil", "a")], r["fits"][("veil", "b")], r["fits"][
            ("Koschmieder", "a")]
        lines.append(f"| {r['name']} | {_fmt3(va['ill'])} | {_fmt3(va['amb'])} | "
                     f"{_fmt3(vb['ill'])} | {_fmt3(ka['ill'])} | {_fmt3(ka['amb'])} | "
                     f"{_fmt3(r['L_inf'])} |")
    lines += [
        "",
        "## Residual against distance",
        "",
        "Mean signed residual (model − render) of veil's fit (a), as a fraction of the render's",
        "mean, in four distance quartiles (near → far; sky excluded).",
        "",
        "| scene | quartile 1 | quartile 2 | quartile 3 | quartile 4 |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        tr = r["fits"][("veil", "a")]["trend"]
        lines.append(f"| {r['name']} | " + " | ".join(f"{v:+.3f} ({k})" for k, v in tr) + " |")
    lines += [
        "",
        "## What the render's parts say",
        "",
        "Means over the pixels that see a surface, t = exp(−σ_t ℓ):",
        "- *airlight ratio* = mean(path) / mean(L∞ (1 − t)): the medium's own light in front of",
        "  the (black) objects against the classical airlight with the horizon radiance; below 1",
        "  where the scene shadows the medium;",
        "- *veil's ratio* = the same for veil's model (`simulate.medium` of a black scene with",
        "  L = L∞, the physics given: its shadowing of the medium by the scene, nothing fitted),",
        "  and *path ρ* its RMS error over the path render's noise; *× ι*: the same ratio with",
        "  the render's illumination given, as the model's medium light follows it",
        "  (`media.veil_radiance`: ι × veil's ratio);",
        "- *glow gain* = mean(object) / mean(t · object_clear): the objects' light that reaches",
        "  the camera, direct and scattered, against its direct transmission, and *veil's gain*",
        "  the same for `simulate.medium` of `object_clear` with ambient 0 (the physics given);",
        "- *illumination* = the least-squares ι in hazy ≈ path + ι · object: the scene lit",
        "  through the medium (and the light it exchanges with the medium) against clear air.",
        "",
        "The `object` parts before 2026-12-18 were **biased low**: the emitting ground was one",
        "textured area emitter over many texture tiles, and Mitsuba 3 samples a textured",
        "emitter only at uv in [0, 1]², so next-event estimation missed most of the ground",
        "while MIS still down-weighted the paths that hit it (a uniform emitter of radiance 1",
        "under dense fog gave 0.20–0.92 where a constant one gives 1 − path, 0.72–0.98). The",
        "emitting ground is now a baked square with uv in [0, 1]² over the visible area above",
        "a disc of the texture's mean radiance (`render_references.py`, `EMIT_VERSION = 2`;",
        "with a uniform texture and the sky on, `object + path` is 1.00 ± 0.01 everywhere, as",
        "it must be in a conservative medium). The glow gains of the old renders (1.04–1.49),",
        "which had set veil's former cap `glow_limit = 1.4`, were too low.",
        "",
        "| scene | mean t | L∞ (mean) | airlight ratio | veil's ratio | × ι | path ρ | "
        "glow gain | veil's gain | illumination |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        p = r["physics"]
        lines.append(f"| {r['name']} | {p['t_mean']:.2f} | {p['L_inf']:.3f} | "
                     f"{p['airlight_ratio']:.2f} | {p['veil_airlight_ratio']:.2f} | "
                     f"{p['veil_airlight_ratio'] * p['illumination']:.2f} | "
                     f"{p['path_rho']:.1f} | {p['glow_gain']:.2f} | "
                     f"{p['veil_glow_gain']:.2f} | {p['illumination']:.2f} |")
    lines += ["", "## Residual maps", "",
              "(model − render) / σ, the channel mean scaled to unit variance for pure noise",
              "(colour range ±10): clear render, hazy render, veil (a), veil (b), Koschmieder",
              "(a), single scattering (a).", ""]
    for r in rows:
        lines += [f"![{r['name']}]({r['figure']})", ""]
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    paths = sorted(REFS.glob("*.npz"))
    if argv:
        paths = [p for p in paths if p.stem in argv]
    if not paths:
        print(f"no reference renders in {REFS}: run benchmarks/render_references.py")
        return 1
    rows = []
    for p in paths:
        t0 = time.perf_counter()
        rows.append(evaluate(p))
        fa = rows[-1]["fits"]
        print(f"{p.stem}: " + ", ".join(f"{m}/{f} {fa[(m, f)]['rho']:.2f}"
                                        for (m, f) in fa) +
              f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    DOC.write_text(write(rows))
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
