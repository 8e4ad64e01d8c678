"""Write docs/media.md and its figures (docs/img/media_*.png): participating media (SPEC §5).

Run:  .venv/bin/python benchmarks/media_report.py   (about a minute on 2 shared cores)

The page's prose is written by hand; this script rewrites only its measured blocks (between
``<!-- name:start -->`` / ``<!-- name:end -->`` markers: run, energy, layers, glow-scale,
gallery, restoration) and the figures. The bench, split-error and memory blocks are written by
bench_media.py, bench_weather.py --split-error and bench_memory.py.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from veil import data, media, restore, simulate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "media.md"
IMG = ROOT / "docs" / "img"


def _show(ax, im, title):
    ax.imshow(np.clip(im, 0, 1), cmap="gray" if im.ndim == 2 else None)
    ax.set_title(title, fontsize=8)
    ax.axis("off")


def metrics(out, ref):
    out = np.clip(np.asarray(out, float), 0, 1)
    return (peak_signal_noise_ratio(ref, out, data_range=1.0),
            structural_similarity(ref, out, channel_axis=-1, data_range=1.0))


def gallery() -> list[str]:
    moto, depth = data.motorcycle(as_float=True, fill_invalid=True)
    cam = data.MOTORCYCLE_CAMERA
    rows = []
    panels = [("clear", moto)]
    specs = [
        ("fog, V = 10 m", media.atmosphere("fog", visibility=10.0)),
        ("haze, V = 40 m, γ = 1.3", media.atmosphere("haze", visibility=40.0)),
        ("water Jerlov II", media.water("II")),
        ("water Jerlov 9C", media.water("9C")),
        ("water II, flat port", media.water("II", flat_port=True)),
    ]
    for title, med in specs:
        t0 = time.perf_counter()
        out = simulate.medium(moto, med, depth, camera=cam)
        rows.append(f"| motorcycle | {title} | {time.perf_counter() - t0:.2f} |")
        panels.append((title, out))
    for title, med in [("misty glass, T = 1.5", media.misty_glass(1.5)),
                       ("lens, blur T = 1, glare 0.05", media.lens(1.0, glare=0.05))]:
        t0 = time.perf_counter()
        out = simulate.medium(moto, med)
        rows.append(f"| motorcycle | {title} | {time.perf_counter() - t0:.2f} |")
        panels.append((title, out))
    panels.append(("single scattering β = 0.27 /m", simulate.single_scattering(
        moto, depth, 0.27, camera=cam)))
    # a bundled image without depth: a synthetic ramp (2 m at the bottom, 30 m at the top);
    # visibilities scaled to that depth range
    astro = data.images(["astronaut"])["astronaut"].astype(float) / 255
    ramp = data.ramp_depth(astro.shape, 30.0, 2.0)
    panels2 = [("clear (ramp depth 2–30 m)", astro)]
    for title, med in [("fog V = 30 m", media.atmosphere("fog", visibility=30.0)),
                       ("mist V = 60 m, γ = 0.5", media.atmosphere("mist", visibility=60.0)),
                       ("haze V = 150 m, γ = 1.3",
                        media.atmosphere("haze", visibility=150.0)),
                       ("rain V = 100 m", media.atmosphere("rain", visibility=100.0))]:
        t0 = time.perf_counter()
        out = simulate.medium(astro, med, ramp)
        rows.append(f"| astronaut | {title} | {time.perf_counter() - t0:.2f} |")
        panels2.append((title, out))
    panels2.append(("single scattering β = 0.1 /m",
                    simulate.single_scattering(astro, ramp, 0.1)))
    fig, axes = plt.subplots(3, 6, figsize=(18, 8.4))
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (t, im) in zip(axes[:2].ravel(), panels):
        _show(ax, im, t)
    for ax, (t, im) in zip(axes[2], panels2):
        _show(ax, im, t)
    fig.tight_layout()
    fig.savefig(IMG / "media_gallery.png", dpi=70)
    plt.close(fig)
    return rows


def restoration() -> tuple[list[str], dict]:
    moto, depth = data.motorcycle(as_float=True, fill_invalid=True)
    cam = data.MOTORCYCLE_CAMERA
    rows = []
    shown = {}
    summary = {}
    for vis in (30.0, 15.0, 8.0):
        fog = media.atmosphere("fog", visibility=vis)
        hazy = simulate.medium(moto, fog, depth, camera=cam)
        for noise in (0.0, 0.01):
            obs = hazy
            if noise:
                obs = np.clip(hazy + np.random.default_rng(0).normal(0, noise, hazy.shape), 0, 1)
            res = {
                "degraded input": obs,
                "dark channel prior (He et al.)": restore.dark_channel(obs),
                "restore.medium, depth unknown": restore.medium(obs, fog).image,
                "restore.medium, depth known": restore.medium(obs, fog, depth,
                                                              camera=cam).image,
            }
            for name, im in res.items():
                p, s = metrics(im, moto)
                summary[(vis, noise, name)] = (p, s)
                rows.append(f"| {vis:g} | {fog.beta[0] * 3.5:.2f} | {noise:g} | {name} | "
                            f"{p:.2f} | {s:.3f} |")
            if vis == 15.0 and noise == 0.0:
                shown = res
    fig, axes = plt.subplots(1, 5, figsize=(17, 2.9))
    _show(axes[0], moto, "ground truth")
    for ax, (name, im) in zip(axes[1:], shown.items()):
        p, s = metrics(im, moto)
        _show(ax, im, f"{name}\nPSNR {p:.1f} dB, SSIM {s:.3f}")
    fig.tight_layout()
    fig.savefig(IMG / "media_restoration.png", dpi=70)
    plt.close(fig)
    return rows, summary


def layer_error() -> list[str]:
    # the per-pixel reference of tests/simulate/test_simulate_medium.py (every distance its own
    # kernel, every pixel its own surface weights), on its 40x40 scene
    sys.path.insert(0, str(ROOT / "tests" / "simulate"))
    from test_simulate_medium import FOG, _reference, _rng_image

    img = _rng_image((40, 40, 3), 7)
    z = np.repeat(np.linspace(5.0, 40.0, 20), 2)[:, None] * np.ones((1, 40))
    z[8:20, 10:26] = 5.0
    ref = _reference(img, z, FOG)
    rows = ["| layers | max error | mean error |", "|---|---|---|"]
    for n in (1, 2, 4, 8, 16, 32):
        e = np.abs(simulate.medium(img, FOG, z, layers=n) - ref)
        rows.append(f"| {n} | {e.max():.4f} | {e.mean():.5f} |")
    return rows


def glow_scale_error() -> list[str]:
    moto, depth = data.motorcycle(as_float=True, fill_invalid=True)
    fog = media.atmosphere("fog", visibility=10.0)
    ref = simulate.medium(moto, fog, depth, camera=data.MOTORCYCLE_CAMERA, glow_scale=1)
    rows = []
    for s in (2, 4, 8):
        e = np.abs(simulate.medium(moto, fog, depth, camera=data.MOTORCYCLE_CAMERA,
                                   glow_scale=s) - ref)
        rows.append(f"| {s} | {e.max():.4f} | {e.mean():.5f} |")
    return rows


def energy_table() -> list[str]:
    """The surface weights of veil._surface at q = 0.875, ω = 1 (S^o = S^d there) for three
    incidence cosines, and the veil left in front of a black surface relative to
    Koschmieder's."""
    from veil import _surface

    rows = ["| T | e^(−T) | S (μ = 0.1) | S (μ = 0.5) | S (μ = 1) | veil ratio "
            "(1 − t − S)/(1 − t), μ = 0.1 / 0.5 / 1 |", "|---|---|---|---|---|---|"]
    for T in (0.25, 0.5, 1.0, 2.0, 4.0, 8.0):
        t = float(np.exp(-T))
        S = [float(_surface.surface_weights(np.array(T), 0.875, mu)[1]) for mu in (0.1, 0.5, 1.0)]
        ratios = " / ".join(f"{(1 - t - v) / (1 - t):.2f}" for v in S)
        rows.append(f"| {T:g} | {t:.3f} | {S[0]:.3f} | {S[1]:.3f} | {S[2]:.3f} | {ratios} |")
    return rows


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with what lies between ``<!-- name:start -->`` and ``<!-- name:end -->``
    replaced by ``body`` (the page's prose is kept as written)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    if start not in text or end not in text:
        raise SystemExit(f"{DOC} has no {start} ... {end} block: add the markers around the "
                         f"part this script writes")
    head, rest = text.split(start, 1)
    sep = "\n" if "\n" in body else ""  # a one-line body stays inline
    return head + start + sep + body + sep + end + rest.split(end, 1)[1]


def main() -> int:
    IMG.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gal = gallery()
    rest, summary = restoration()
    lay = layer_error()
    gs = glow_scale_error()
    en = energy_table()
    d = {k: v[0] for k, v in summary.items()}
    margins = [d[(v, 0.0, "restore.medium, depth known")]
               - d[(v, 0.0, "dark channel prior (He et al.)")] for v in (30.0, 15.0, 8.0)]
    margins_u = [d[(v, 0.0, "restore.medium, depth unknown")]
                 - d[(v, 0.0, "dark channel prior (He et al.)")] for v in (30.0, 15.0, 8.0)]
    restoration_md = "\n".join([
        "| V (m) | T at 3.5 m | noise σ | method | PSNR (dB) | SSIM |",
        "|---|---|---|---|---|---|", *rest, "",
        f"Noiseless, depth known, the margin over the dark channel prior is "
        f"{min(margins):.1f}–{max(margins):.1f} dB (target",
        f"≥ 3 dB); with the depth unknown {min(margins_u):.1f}–{max(margins_u):.1f} dB "
        "(target: not below it). The noiseless",
        "depth-known result is the exact inverse of the same forward model (a consistency "
        "check, not a",
        "claim about real fog); with noise the `1/t` division amplifies it in the far field "
        "(t0 = 0.05",
        "bounds the gain)."])
    text = DOC.read_text()
    for name, body in (("energy", "\n".join(en)), ("layers", "\n".join(lay)),
                       ("glow-scale", "| glow_scale | max error | mean error |\n|---|---|---|\n"
                        + "\n".join(gs)),
                       ("gallery", "| image | medium | seconds |\n|---|---|---|\n"
                        + "\n".join(gal)),
                       ("restoration", restoration_md),
                       ("run", f"{time.perf_counter() - t0:.0f} s")):
        text = replace_block(text, name, body)
    DOC.write_text(text)
    print(f"wrote {DOC} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
