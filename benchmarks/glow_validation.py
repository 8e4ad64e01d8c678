"""Validate :func:`veil.estimate.from_glow` on glow that veil did not render itself.

Two independent sources of night glow:

1. **Monte Carlo.** The photon oracle :func:`veil.apsf.monte_carlo` (backward and forward
   estimators, combined bin by bin by inverse variance) gives the multiply scattered radiance
   around an isotropic point source in angle bins; the once-scattered light is the exact
   :func:`veil.apsf.single_scattering` (``skip_single=True`` in the oracle, so it is not counted
   twice). The profile is rendered on a pixel grid of the pixel angle ``from_glow`` assumes by
   default (:func:`veil.media.default_pixel_angle` of the width, equidistant projection, solid
   angle ``sin θ / θ``), integrated over each pixel's area by supersampling, plus the
   unscattered ``exp(−T)`` in the light's pixel, a constant background and Gaussian noise.
   The light is cut off at the frame (no mirrored glow), as in a camera.
2. **Rendered point lamps.** ``benchmarks/references/glow/*.npz``
   (``benchmarks/render_glow.py``): Mitsuba 3 renders (``volpath``, every order) of the light
   one small lamp (radius 0.4 of a pixel's footprint, hidden from the camera rays) scatters
   in an unbounded homogeneous HG medium, 120 × 160 pixels through a pinhole whose central
   pixel angle is ``from_glow``'s default; the unscattered ``exp(−T)`` (exact) is added in the
   lamp's pixel, scaled to the same flux, background and noise as the Monte Carlo images.
3. **Rendered night scene.** ``benchmarks/references/night_lamps.npz``: a Mitsuba 3 render
   (72 × 96, 40° lens) of five spherical lamps (radius 0.2 m) at 10–42 m in a homogeneous
   HG medium over a textured ground, lit by a dim sky. The true optical thickness of each lamp is
   ``sigma_t × distance(camera, lamp centre)`` and ``q`` is the medium's HG ``g``.

``from_glow`` runs with its default settings (lights found automatically, default pixel angle,
radius, noise estimate); for the render also with the known lamp positions (one lamp per fit,
each lamp has its own T) and with the render's true pixel angle. A case meets the target of
the issue when ``|ΔT|/T ≤ 10 %`` and ``|Δq| ≤ 0.03``.

Usage::

    python benchmarks/glow_validation.py [--quick] [--photons 40000] [--seed 0]

prints a markdown table (the one in ``docs/weather.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator

from veil import apsf, estimate
from veil.media import default_pixel_angle

ROOT = Path(__file__).resolve().parents[1]
NIGHT = ROOT / "benchmarks" / "references" / "night_lamps.npz"
GLOW = ROOT / "benchmarks" / "references" / "glow"

#: Oracle bins (degrees): fine near the cusp (the default pixel is 0.375° at 160 px).
MC_BINS_DEG = (0, 0.25, 0.5, 0.75, 1, 1.5, 2, 3, 4, 5, 6.5, 8, 10, 12.5, 15, 18, 22, 26, 30,
               35, 40, 60, 90, 180)
SHAPE = (120, 160)
FLUX = 500.0        # the light's total flux, in units of the image (background 0.03)
BACKGROUND = 0.03
NOISE = 2e-3
T_TARGET, Q_TARGET = 0.10, 0.03

FULL_CASES = [(T, q) for T in (0.5, 1.0, 2.0, 4.0, 8.0) for q in (0.6, 0.8, 0.9, 0.97)]
QUICK_CASES = [(0.5, 0.9), (2.0, 0.8), (4.0, 0.97), (8.0, 0.6)]
#: Broad halos (q <= 0.6, or T >= 8) get this many times the photons: their light is spread
#: over many bins far out, and at 40 000 photons the oracle's own noise decided the fit (T = 2,
#: q = 0.6 met the target on 4 of 5 oracle seeds and failed on the table's, 19 % off in T;
#: with 160 000 photons it met; so did T = 8 at q = 0.6 and 0.9, which had failed).
BROAD_PHOTONS = 4


def case_photons(T: float, q: float, photons: int) -> int:
    """Photons per oracle run for the case ``(T, q)`` (see :data:`BROAD_PHOTONS`)."""
    return photons * BROAD_PHOTONS if (q <= 0.6 or T >= 8.0) else photons


# ---------------------------------------------------------------------------------------------
# Monte Carlo glow

def multiple_scattering(T: float, q: float, photons: int, seed: int
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges (rad), multiply scattered radiance per bin and its standard error.

    The backward oracle (next-event estimation, diffusion tail) and the forward one
    (track-length tally, diffusion tail) are independent estimators of the same profile;
    they are combined bin by bin with inverse-variance weights.
    """
    edges = np.radians(np.asarray(MC_BINS_DEG, dtype=float))
    runs = [apsf.monte_carlo(T, q, photons=photons, seed=seed, bins=edges, skip_single=True,
                             method="backward"),
            apsf.monte_carlo(T, q, photons=photons, seed=seed + 1, bins=edges,
                             skip_single=True, method="forward", forward_tail=True)]
    rad = np.stack([r.radiance for r in runs])
    err = np.stack([r.radiance_error for r in runs])
    floor = 1e-6 * np.maximum(np.abs(rad).max(axis=0), 1e-300)
    wt = 1.0 / np.maximum(err, floor) ** 2
    mean = np.sum(wt * rad, axis=0) / np.sum(wt, axis=0)
    return edges, mean, 1.0 / np.sqrt(np.sum(wt, axis=0))


def radial_profile(T: float, q: float, edges: np.ndarray, ms: np.ndarray) -> Any:
    """``L(θ)`` per steradian: exact single scattering plus the binned multiple scattering.

    The multiple scattering is spread inside its bins by a monotone (PCHIP) interpolation of
    its cumulative energy, so each bin keeps exactly its Monte Carlo energy.
    """
    omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    cum = np.concatenate([[0.0], np.cumsum(np.maximum(ms, 0.0) * omega)])
    dcum = PchipInterpolator(edges, cum).derivative()
    th = np.geomspace(1e-6, edges[-2], 800)
    ss = apsf.single_scattering(th, T, q)
    total = ss + np.maximum(dcum(th), 0.0) / (2.0 * np.pi * np.sin(th))
    log_th, weighted = np.log(th), th * total          # θ·L is bounded at the 1/θ cusp

    def profile(theta: np.ndarray) -> np.ndarray:
        t = np.clip(theta, th[0], th[-1])
        return np.interp(np.log(t), log_th, weighted) / t

    return profile


def render_light(profile: Any, T: float, shape: tuple[int, int], pixel_angle: float,
                 centre: tuple[float, float], flux: float) -> np.ndarray:
    """A point light's image: its glow integrated over each pixel, ``flux e^{−T}`` in its pixel.

    ``centre`` is (row, col) in pixel units (integers are pixel centres); the frame cuts the
    glow off (no borders are mirrored).
    """
    h, w = shape
    rows, cols = np.mgrid[0:h, 0:w].astype(float)
    out = np.zeros(shape)
    core = (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2 <= 4.5 ** 2
    for mask, n_sub in ((~core, 8), (core, 64)):
        sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
        dy = rows[mask][:, None, None] + sub[None, :, None] - centre[0]
        dx = cols[mask][:, None, None] + sub[None, None, :] - centre[1]
        theta = pixel_angle * np.sqrt(dy * dy + dx * dx)
        vals = profile(theta) * np.sinc(theta / np.pi)   # sin θ / θ: equidistant solid angle
        out[mask] = vals.mean(axis=(1, 2)) * pixel_angle ** 2
    out *= flux
    out[int(np.floor(centre[0] + 0.5)), int(np.floor(centre[1] + 0.5))] += flux * math.exp(-T)
    return out


def monte_carlo_night(T: float, q: float, photons: int, seed: int,
                      centre: tuple[float, float] | None = None) -> tuple[np.ndarray, float]:
    """A noisy night image of one light seen through (T, q); also the oracle's time."""
    t0 = time.perf_counter()
    edges, ms, _ = multiple_scattering(T, q, photons, seed)
    seconds = time.perf_counter() - t0
    profile = radial_profile(T, q, edges, ms)
    h, w = SHAPE
    pa = default_pixel_angle(w)
    c = (h // 2, w // 2) if centre is None else centre
    img = BACKGROUND + render_light(profile, T, SHAPE, pa, c, FLUX)
    rng = np.random.default_rng(seed + 7)
    return img + rng.normal(0.0, NOISE, img.shape), seconds


# ---------------------------------------------------------------------------------------------
# the rendered point lamps

def glow_render(path: Path, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
    """A noisy night image of one rendered lamp (as :func:`monte_carlo_night` builds one)."""
    with np.load(path) as z:
        scattered = z["scattered"].astype(np.float64)
        scene = json.loads(str(z["scene"]))
    img = scattered * scene["flux_scale"]
    r, c = scene["lamp_pixel"]
    img[r, c] += math.exp(-scene["T"])  # the unscattered light: exact, in the lamp's pixel
    rng = np.random.default_rng(seed + 11)
    return BACKGROUND + FLUX * img + rng.normal(0.0, NOISE, img.shape), scene


def glow_render_rows(seed: int) -> list[dict[str, Any]]:
    rows = []
    for path in sorted(GLOW.glob("*.npz")):
        img, scene = glow_render(path, seed)
        T, g = float(scene["T"]), float(scene["g"])
        lamp = tuple(scene["lamp_pixel"])
        t0 = time.perf_counter()
        est = estimate.from_glow(img)
        found = [tuple(p) for p in est.lights.tolist()]
        rows.append(_row(f"Mitsuba lamp T={T:g} g={g:g} ({scene['spp']} spp), defaults"
                         + ("" if found == [lamp] else f" (lights found: {found})"),
                         T, g, est, time.perf_counter() - t0))
        if found != [lamp]:
            t0 = time.perf_counter()
            est = estimate.from_glow(img, lights=[lamp])
            rows.append(_row(f"Mitsuba lamp T={T:g} g={g:g}, lamp given", T, g, est,
                             time.perf_counter() - t0))
    return rows


#: Rings (pixels from the lamp) of the kernel comparison; beyond 30 px (11°) the pinhole's
#: projection differs from the equidistant grid of veil's kernel by more than 2 %.
RINGS_PX = ((0.5, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, 12.0), (12.0, 20.0), (20.0, 30.0))


def kernel_rows() -> list[dict[str, Any]]:
    """veil's calibrated kernel (``simulate.glow``) against each rendered lamp, ring by ring.

    The model is rendered on a canvas padded by 200 px (so no mirrored glow returns) with the
    render's pixel angle; both are the light per unit unscattered ``e^{−T}`` convention.
    """
    from veil import simulate

    rows = []
    for path in sorted(GLOW.glob("*.npz")):
        with np.load(path) as z:
            scat = z["scattered"].astype(np.float64)
            err = z["scattered_stderr"].astype(np.float64)
            scene = json.loads(str(z["scene"]))
        scat, err = scat * scene["flux_scale"], err * scene["flux_scale"]
        r0, c0 = scene["lamp_pixel"]
        pad = 200
        canvas = np.zeros((scat.shape[0] + 2 * pad, scat.shape[1] + 2 * pad))
        at = (r0 + pad, c0 + pad)
        canvas[at] = 1.0
        model = np.asarray(simulate.glow(canvas, scene["T"], scene["g"], lights=[at],
                                         pixel_angle=scene["pixel_angle"],
                                         channel_axis=None))[pad:-pad, pad:-pad]
        own = model[r0, c0] - math.exp(-scene["T"])  # the light scattered into its own pixel
        yy, xx = np.mgrid[0:scat.shape[0], 0:scat.shape[1]]
        rr = np.hypot(yy - r0, xx - c0)
        ratios, errs = [], []
        for a, b in RINGS_PX:
            m = (rr >= a) & (rr < b)
            ratios.append(float(model[m].mean() / scat[m].mean()))
            errs.append(float(np.sqrt(np.sum(err[m] ** 2)) / m.sum() / scat[m].mean()))
        window = rr < RINGS_PX[-1][1]
        window[r0, c0] = False
        total = float(model[window].sum() / scat[window].sum())
        rows.append(dict(T=scene["T"], g=scene["g"], spp=scene["spp"], own=own,
                         own_render=float(scat[r0, c0]), own_err=float(err[r0, c0]),
                         ratios=ratios, errs=errs, total=total))
    return rows


def kernel_markdown(rows: list[dict[str, Any]]) -> str:
    head = " | ".join(f"{a:g}–{b:g} px" for a, b in RINGS_PX)
    lines = [f"| T | g | own pixel: veil / render | {head} | all within 30 px |",
             "|---:|---:|---|" + "---:|" * len(RINGS_PX) + "---:|"]
    for r in rows:
        cells = " | ".join(f"{q:.3f} ± {e:.3f}" for q, e in zip(r["ratios"], r["errs"]))
        lines.append(f"| {r['T']:g} | {r['g']:g} | {r['own']:.4f} / {r['own_render']:.4f} ± "
                     f"{r['own_err']:.4f} | {cells} | {r['total']:.3f} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# the reference render

def night_reference() -> tuple[np.ndarray, dict[str, Any], list[tuple[float, float, float]]]:
    """Grey hazy image, scene description, and (row, col, T) of each lamp."""
    data = np.load(NIGHT)
    scene = json.loads(str(data["scene"]))
    gray = data["hazy"].astype(np.float64).mean(axis=-1)
    fx, fy, cx, cy = scene["camera"]
    pitch = math.radians(scene["camera_pitch_deg"])
    origin = np.array([0.0, scene["camera_height"], 0.0])
    forward = np.array([0.0, -math.sin(pitch), math.cos(pitch)])
    up = np.array([0.0, math.cos(pitch), math.sin(pitch)])
    right = np.cross(up, forward)
    sigma = float(np.mean(scene["sigma_t"]))
    lamps = []
    for pos in scene["lamps"]:
        v = np.asarray(pos, dtype=float) - origin
        z = float(v @ forward)
        # Mitsuba's film x runs against the camera's right vector (checked on the lamps).
        col = cx - fx * float(v @ right) / z - 0.5
        row = cy - fy * float(v @ up) / z - 0.5
        lamps.append((row, col, sigma * float(np.linalg.norm(v))))
    return gray, scene, lamps


# ---------------------------------------------------------------------------------------------
# the table

def _row(case: str, T: float, q: float, est: Any, seconds: float) -> dict[str, Any]:
    dT, dq = abs(est.T - T) / T, abs(est.q - q)
    inside = abs(est.T - T) <= 2 * est.T_se and abs(est.q - q) <= 2 * est.q_se
    return dict(case=case, T=T, q=q, T_est=est.T, T_se=est.T_se, q_est=est.q, q_se=est.q_se,
                dT=dT, dq=dq, within=inside, meets=dT <= T_TARGET and dq <= Q_TARGET,
                determined=est.determined, reason=est.reason, seconds=seconds)


def _fmt(v: float, digits: int) -> str:
    return "inf" if not math.isfinite(v) else f"{v:.{digits}f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| case | truth T | truth q | T ± se | q ± se | abs(ΔT)/T | abs(Δq) | within 2 SE "
             "| target | determined |",
             "|---|---:|---:|---:|---:|---:|---:|:---:|:---:|:---:|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['T']:.3g} | {r['q']:.3g} | {_fmt(r['T_est'], 3)} ± "
            f"{_fmt(r['T_se'], 3)} | {_fmt(r['q_est'], 3)} ± {_fmt(r['q_se'], 3)} | "
            f"{100 * r['dT']:.1f} % | {r['dq']:.3f} | {'yes' if r['within'] else 'no'} | "
            f"{'meets' if r['meets'] else 'fails'} | "
            f"{'yes' if r['determined'] else 'no'} |")
    return "\n".join(lines)


def run(quick: bool, photons: int, seed: int, renders_only: bool = False
        ) -> list[dict[str, Any]]:
    if renders_only:
        return glow_render_rows(seed)
    rows = []
    cases = QUICK_CASES if quick else FULL_CASES
    h, w = SHAPE
    extra = [] if quick else [("MC, light off pixel centre (+0.3, −0.4 px)", 2.0, 0.9,
                               (h // 2 + 0.3, w // 2 - 0.4)),
                              ("MC, light 8 px below the top edge", 2.0, 0.9, (8.0, w // 2))]
    todo = [(f"MC T={T:g} q={q:g}", T, q, None) for T, q in cases] + extra
    for k, (name, T, q, centre) in enumerate(todo):
        img, mc_s = monte_carlo_night(T, q, case_photons(T, q, photons), seed + 10 * k,
                                      centre)
        t0 = time.perf_counter()
        est = estimate.from_glow(img)
        rows.append(_row(name, T, q, est, time.perf_counter() - t0))
        if centre is not None and centre[0] < 10:
            # The same image with the glow mirrored at the frame (the model before 'cut').
            t0 = time.perf_counter()
            est = estimate.from_glow(img, borders="reflect")
            rows.append(_row(name + ', borders="reflect"', T, q, est,
                             time.perf_counter() - t0))
        print(f"  {name}: oracle {mc_s:.1f} s, from_glow {rows[-1]['seconds']:.1f} s",
              file=sys.stderr)
    rows += glow_render_rows(seed)
    gray, scene, lamps = night_reference()
    g, pa_true = float(scene["g"]), float(scene["pixel_angle"])
    sigma = float(np.mean(scene["sigma_t"]))
    radius_px = [scene["lamp_radius"] * sigma / T / pa_true for _, _, T in lamps]
    t0 = time.perf_counter()
    est = estimate.from_glow(gray)
    found = ", ".join(f"({r}, {c})" for r, c in est.lights.tolist())
    # Auto-detection finds the brightest (nearest) lamp: compare with its T.
    rows.append(_row(f"render, defaults (lights found: {found}) vs lamp 1", lamps[0][2], g,
                     est, time.perf_counter() - t0))
    for k, (r, c, T) in enumerate(lamps):
        # The lamp's pixel: the brightest within one pixel of its projected centre.
        r0, c0 = round(r), round(c)
        win = gray[r0 - 1:r0 + 2, c0 - 1:c0 + 2]
        dr, dc = np.unravel_index(int(np.argmax(win)), win.shape)
        at = (r0 - 1 + int(dr), c0 - 1 + int(dc))
        for label, pa in (("default pixel angle", None), ("true pixel angle", pa_true)):
            if quick and pa is None:
                continue
            t0 = time.perf_counter()
            est = estimate.from_glow(gray, lights=[at], pixel_angle=pa)
            rows.append(_row(f"render, lamp {k + 1} (pixel {at}, {radius_px[k]:.1f} px radius),"
                             f" given, {label}",
                             T, g, est, time.perf_counter() - t0))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="4 Monte Carlo cases with fewer photons, render with the true pixel "
                         "angle only")
    ap.add_argument("--photons", type=int, default=None,
                    help="photons per oracle run (default 40000, 12000 with --quick)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--renders", action="store_true",
                    help="only the rendered point lamps (benchmarks/references/glow)")
    args = ap.parse_args(argv)
    photons = args.photons or (12_000 if args.quick else 40_000)
    t0 = time.perf_counter()
    rows = run(args.quick, photons, args.seed, args.renders)
    h, w = SHAPE
    print(f"Monte Carlo: {h} × {w} image, pixel angle {default_pixel_angle(w):.5f} rad "
          f"(from_glow's default), flux {FLUX:g}, background {BACKGROUND:g}, noise σ "
          f"{NOISE:g}, {photons} photons per oracle run (backward + forward; "
          f"{BROAD_PHOTONS}× for q ≤ 0.6 or T ≥ 8), seed "
          f"{args.seed}. from_glow with default settings unless stated.\n")
    print(markdown(rows))
    krows = kernel_rows()
    if krows:
        print("\nveil's kernel (simulate.glow, calibrated, the render's pixel angle) over the "
              "rendered lamps' scattered light, ring by ring (± the render's standard error):\n")
        print(kernel_markdown(krows))
    n_mc = sum(r["case"].startswith("MC") for r in rows)
    n_ok, n_ok_mc = sum(r["meets"] for r in rows), sum(r["meets"] for r in rows[:n_mc])
    print(f"\n{n_ok} of {len(rows)} cases meet the target ({n_ok_mc}"
          f" of {n_mc} Monte Carlo); truth within 2 SE in "
          f"{sum(r['within'] for r in rows)} of {len(rows)}. "
          f"Total {time.perf_counter() - t0:.0f} s.")
    for r in rows:
        if not r["determined"]:
            print(f"- {r['case']}: determined=False ({r['reason']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
