"""Write docs/media.md and its figures (docs/img/media_*.png): participating media (SPEC §5).

Run:  .venv/bin/python benchmarks/media_report.py   (about a minute on 2 shared cores)

Everything in the page is measured by this script; the timing table between the
``<!-- bench:start -->`` / ``<!-- bench:end -->`` markers is written by bench_media.py and kept.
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

from veil import apsf, data, media, restore, simulate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "media.md"
IMG = ROOT / "docs" / "img"
BENCH_START, BENCH_END = "<!-- bench:start -->", "<!-- bench:end -->"
SPLIT_START, SPLIT_END = "<!-- split-error:start -->", "<!-- split-error:end -->"
MEMORY_START, MEMORY_END = "<!-- memory:start -->", "<!-- memory:end -->"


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
    # the per-pixel scatter reference of tests/simulate/test_simulate_medium.py, on 40x40
    rng = np.random.default_rng(7)
    img = rng.random((40, 40, 3))
    z = np.repeat(np.linspace(5.0, 40.0, 20), 2)[:, None] * np.ones((1, 40))
    z[8:20, 10:26] = 5.0
    med = media.Medium(beta=(0.08,) * 3, q=0.875, ambient=(0.7, 0.75, 0.8),
                       illumination=(0.8,) * 3, pixel_angle=0.02)
    ill, amb, beta = (np.asarray(v) for v in (med.illumination, med.ambient, med.beta))
    glow = np.zeros_like(img)
    for v in np.unique(z):
        T = float(beta[0] * v)
        S = min(apsf.glow_weights(T, med.q)[1], med.glow_limit * np.exp(-T))
        Tk, qk = apsf.glow_shape_point(T, med.q)
        k = apsf.kernel(Tk, qk, pixel_angle=med.pixel_angle)
        glow += S * simulate.convolve(np.where((z == v)[..., None], ill * img - amb, 0.0), k,
                                      method="fft", precision="double")
    t = np.exp(-z[..., None] * beta)
    ref = ill * t * img + amb * (1 - t) + glow
    rows = []
    for n in (1, 2, 4, 8, 16, 32):
        e = np.abs(simulate.medium(img, med, z, layers=n) - ref)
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
    rows = []
    for T in (0.25, 0.5, 1.0, 2.0, 4.0, 8.0):
        t, S = apsf.glow_weights(T, 0.875)
        rows.append(f"| {T:g} | {t:.3f} | {S:.3f} | {min(S, 1.4 * t):.3f} | "
                    f"{(t + min(S, 1.4 * t)) / t:.2f} |")
    return rows


def main() -> int:
    IMG.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gal = gallery()
    rest, summary = restoration()
    lay = layer_error()
    gs = glow_scale_error()
    en = energy_table()
    old = DOC.read_text() if DOC.exists() else ""
    bench = (old[old.index(BENCH_START):old.index(BENCH_END) + len(BENCH_END)]
             if BENCH_START in old and BENCH_END in old else
             f"{BENCH_START}\n(run benchmarks/bench_media.py)\n{BENCH_END}")
    split = (old[old.index(SPLIT_START):old.index(SPLIT_END) + len(SPLIT_END)]
             if SPLIT_START in old and SPLIT_END in old else
             f"{SPLIT_START}\n(run benchmarks/bench_weather.py --split-error)\n{SPLIT_END}")
    memory = (old[old.index(MEMORY_START):old.index(MEMORY_END) + len(MEMORY_END)]
              if MEMORY_START in old and MEMORY_END in old else
              f"{MEMORY_START}\n(run benchmarks/bench_memory.py)\n{MEMORY_END}")
    d = {k: v[0] for k, v in summary.items()}
    known = "depth known"
    margins = [d[(v, 0.0, "restore.medium, " + known)]
               - d[(v, 0.0, "dark channel prior (He et al.)")] for v in (30.0, 15.0, 8.0)]
    margins_u = [d[(v, 0.0, "restore.medium, depth unknown")]
                 - d[(v, 0.0, "dark channel prior (He et al.)")] for v in (30.0, 15.0, 8.0)]
    text = PAGE.format(
        gallery="\n".join(gal), restoration="\n".join(rest), layers="\n".join(lay),
        glow_scale="\n".join(gs), energy="\n".join(en), bench=bench, split=split, memory=memory,
        known_margin=f"{min(margins):.1f}–{max(margins):.1f}",
        unknown_margin=f"{min(margins_u):.1f}–{max(margins_u):.1f}",
        seconds=f"{time.perf_counter() - t0:.0f}",
        cal="provisional " if apsf.calibration_table().get("provisional") else "")
    DOC.write_text(text)
    print(f"wrote {DOC} ({time.perf_counter() - t0:.0f} s)")
    return 0


PAGE = """# Participating media: atmosphere, water, misty glass, lens (SPEC §5)

`veil.media` describes a medium per colour channel; `veil.simulate.medium` renders it on a
clear image with depth; `veil.restore.medium` inverts it; `veil.simulate.single_scattering`
and `veil.restore.dark_channel` are the baselines (Foggy Cityscapes, He et al.).
All numbers and figures on this page are written by `benchmarks/media_report.py`
(this run: {seconds} s, on a 2-core machine shared with other jobs) and
`benchmarks/bench_media.py`, with the {cal}APSF calibration of `veil.apsf`.

## The model

Per channel c, with ℓ the distance along the ray, `T_c = β_c ℓ`, `t_c = e^(−T_c)`,
`t^B_c = e^(−β^B_c ℓ)`, ambient `L_c`, illumination `ι_c`:

    I_c = ι_c t_c f_c  +  L_c (1 − t^B_c)  +  Σ_y S_c(y) h_(T_c(y),q)(x − y) (ι_c f_c(y) − L_c)

1. **Direct signal** `ι t f`: fine detail follows `exp(−βℓ)`; the scene is lit through the
   medium (`ι`, relative to clear air: 1 in every preset, so depth 0 returns the input; give
   the physical light loss, 0.5–0.8 measured in renders for haze and fog, when known, SPEC §5).
2. **Veil** `L (1 − t^B)`: the airlight, or Akkaynak & Treibitz's backscatter under water
   (`β^B ≠ β^D` when given).
3. **Glow**: the multiple-scattered light is the APSF glow (`veil.apsf.kernel`, 40° cone) of
   the scene's *contrast with the ambient*. This is the first-order perturbation of a uniform
   environment of radiance L (in which the image is L everywhere): an object's scattered light
   replaces the share of the veil that forward scattering would have drawn from its direction.
   Consequences, all tested: a scene as bright as the ambient is invisible at any depth map
   (exact); in front of a large dark surface the veil stays below `L(1 − t)` (as the renders
   of SPEC §5 show); zero extinction returns the input; infinite depth returns L.

**Glow weight.** The APSF's scattered fraction `S(T, q)` is that of a point source within 40°.
With the current calibration it is large — the light within the cone barely decreases:

| T | e^(−T) | S(T, 0.875) | S_eff = min(S, 1.4 e^(−T)) | (t + S_eff)/t |
|---|---|---|---|---|
{energy}

Used as is, a dense medium would never fade to the ambient: the image would tend to the
40°-wide blur of the scene (dark murk in front of a dark scene). Physically based renders of
extended scenes (SPEC §5) show the object light at 1.2–2.4× its direct transmission, so the
weight is capped at the measured upper end, `Medium.glow_limit = 1.4` (`inf` restores the
point-source weights). Outside the calibrated T range (1–8) `S` follows single scattering
(`∝ 1 − e^(−T)`) below and a non-increasing log-linear extrapolation above; the kernel shape
is that of the nearest calibrated (T, q). This is the weakest part of the model: revisit it
when the calibration is final.

**Depth layers.** The direct and veil terms are exact per pixel. The glow varies with depth:
each pixel is split linearly between its two neighbouring layers (hat weights in ℓ, layers
uniform between the nearest and farthest finite distance); every source spreads with the
kernel of its *own* distance (scatter, not gather). So a near bright object glows over the
background beside it — as its light scattered in the medium in front of it does — and no mask
renormalization is needed (no seams or dark halos at depth edges); the occlusion of the
background's scattered light by a near object is not modelled. The masked layers are
block-averaged onto a coarse grid in one `np.bincount` pass, transformed by one DCT-II per
channel (reflect borders are exact in the DCT basis, `simulate.dct_eigenvalues`), weighted by
each layer's kernel eigenvalues, summed and transformed back once.

Error against the per-pixel reference (each of 20 distinct distances spread by its own kernel,
40×40 image, a near object in front of a ramp, images in [0, 1], glow of mean magnitude ≈ 0.2):

| layers | max error | mean error |
|---|---|---|
{layers}

Coarse glow grid (`glow_scale`; "auto" = 4 for 741×500, 8 for 1080p) against full resolution,
motorcycle in fog V = 10 m:

| glow_scale | max error | mean error |
|---|---|---|
{glow_scale}

**Any pixel angle: the split kernel.** The glow of the 40° cone spans 1.33× the image width
at the default pixel angle (`veil.media.default_pixel_angle`: a 60° lens, `fov / width`), so
at 1080p its full-resolution kernel would be 2539 pixels wide and at 8K over 10 000.
`simulate.weather` and `simulate.glow` therefore split it (`veil._convolution.split_kernel`):
the near part — the cusp and the direct light, up to `4 s` pixels, fading out by `8 s` with a
raised cosine — stays at full resolution; the far tail is the kernel built on a grid `s` times
coarser (`veil._grid.kernel_scale`: the coarse-grid rule of `simulate.medium`, coarser where
the kernel would exceed `apsf.MAX_KERNEL_SIZE`), weighted by one minus the same taper. The two
are added as DCT eigenvalues of one full-resolution kernel (`split_eigenvalues`: the tail's
cosine sums by two small matrix products, times the block response), so the image is
transformed once at full resolution, never resampled, and the kernel sums to exactly 1
(energy conserved). `glow_scale=1` gives the full-resolution kernel.

{split}

## Media on bundled images

The motorcycle (Middlebury 2014, scikit-image) with its metric depth (2.1–5.0 m,
`data.motorcycle(fill_invalid=True)`, ray length from `data.MOTORCYCLE_CAMERA`); the
astronaut with a synthetic depth ramp (`data.ramp_depth`). A scene a few metres deep needs
visibilities of metres to tens of metres to look foggy (SPEC §5.1).

![media gallery](img/media_gallery.png)

| image | medium | seconds |
|---|---|---|
{gallery}

## Restoration

Multiple-scattering fog (`simulate.medium`, 8 layers) on the motorcycle at three densities
(T at the mean distance 3.5 m), without and with Gaussian noise σ = 0.01; PSNR / SSIM against
the clear image. `restore.medium` knows the medium (β, q, ι, L); "depth unknown" takes the
transmission from the dark channel prior (guided filter), inverts `τ = t + S_eff` for T and
then the glow; the dark channel prior (He et al., ω = 0.95, t0 = 0.1, r = 60, ε = 1e-3) knows
nothing. It does not model the illumination ι (a darker scene), which costs it part of its
PSNR: the degraded input is often closer to the truth than its output.

| V (m) | T at 3.5 m | noise σ | method | PSNR (dB) | SSIM |
|---|---|---|---|---|---|
{restoration}

Noiseless, depth known, the margin over the dark channel prior is {known_margin} dB (target
≥ 3 dB); with the depth unknown {unknown_margin} dB (target: not below it). The noiseless
depth-known result is the exact inverse of the same forward model (a consistency check, not a
claim about real fog); with noise the `1/t` division amplifies it in the far field (t0 = 0.05
bounds the gain).

![restoration](img/media_restoration.png)

Weak points: the model is that of `veil.apsf`'s calibration (albedo 1, one HG lobe); ι and L
are constant over the image; the prior-based transmission inherits the dark channel's
failure on bright, colourless objects; the flat-port option zooms without refraction
distortion.

## Memory

`simulate.medium` keeps, besides its output, one channel's transmission at a time, the glow
operator's per-pixel bin index (int32) and layer weight (float32), and the coarse layer
stacks; the glow is added back band by band of rows, integers are converted in place. Before
allocating, `simulate.medium`, `weather` and `glow` estimate their working memory from the
image's shape and dtype and raise `VeilError` above the limit: `VEIL_MEMORY_LIMIT` (bytes or
`4G`-style sizes; `0` / `none` switches it off), by default 80 % of the memory available at
the call (`/proc/meminfo`'s MemAvailable). Peaks scale with the pixel count (the coarse grid's
share shrinks as the coarse factor grows), so the 1000×750 ratios hold for 4000×3000.

{memory}

## Speed

{bench}
"""

if __name__ == "__main__":
    sys.exit(main())
