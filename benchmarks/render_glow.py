"""Render night glow with Mitsuba 3: benchmarks/references/glow/<case>.npz (SPEC §3).

Independent glow for :func:`veil.estimate.from_glow` and the APSF: one isotropic point lamp
(intensity 1 W/sr) at ``DISTANCE`` metres in front of a pinhole camera, on the centre of pixel
``LAMP_PIXEL``, inside a homogeneous Henyey–Greenstein medium that fills a sphere around the
lamp reaching ``MARGIN`` mean free paths beyond the camera (an unbounded medium, as the APSF
assumes); no sky, no ground. ``volpath``, path depth capped only at 100 000 events, Russian
roulette off, box pixel filter. Mitsuba renders the scattered light, every order (a point
light is never hit by a camera ray); the unscattered light is exact and analytic —
``e^{−T} I / d²`` over the lamp pixel's solid angle, in that pixel alone — and is added by
whoever uses the render (``benchmarks/glow_validation.py``).

Each case stores (float32, grey: the medium is the same in every channel, so the channels'
mean is kept): ``scattered`` (the mean of ``PASSES`` independent renders, seeds
0..PASSES-1), ``scattered_stderr`` (their standard error), ``lamp`` (row, col) and ``scene``
(JSON: T, g, distance, σ_t, the lamp's intensity and direction, fov, pixel angle,
``flux_scale`` — the factor that turns ``scattered`` into the glow of a lamp whose
unscattered light in its pixel is ``e^{−T}`` — spp, Mitsuba version, render time).

Run (Mitsuba's own environment, as for render_references.py)::

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so \\
        nice -n 10 /work/mitsuba-venv/bin/python benchmarks/render_glow.py [case ...]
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

# the suite's render settings, one home: path depth capped only at 100 000 events, Russian
# roulette off
from render_references import MAX_DEPTH, RR_OFF

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "references" / "glow"
SHAPE = (120, 160)  # (H, W): the Monte Carlo validation's frame
# The horizontal field of view whose central pixel angle is veil's default for 160 columns
# (60° / 160 rad per pixel): 2 atan(80 · π/480).
FOV_X = math.degrees(2.0 * math.atan(SHAPE[1] / 2 * math.radians(60.0) / SHAPE[1]))
LAMP_PIXEL = (60, 80)  # (row, col) whose centre the lamp sits on
DISTANCE = 20.0  # metres from the camera to the lamp's centre
LAMP_FRACTION = 0.4  # the lamp's radius over one pixel's footprint at DISTANCE
MARGIN = 12.0  # mean free paths of medium beyond the camera
PASSES = 8

# (T, g, spp): T = σ_t × DISTANCE.
CASES: dict[str, tuple[float, float, int]] = {
    "glow_T0.5_g0.9": (0.5, 0.90, 2048),
    "glow_T1_g0.8": (1.0, 0.80, 2048),
    "glow_T2_g0.9": (2.0, 0.90, 2048),
    "glow_T2_g0.95": (2.0, 0.95, 2048),
    "glow_T4_g0.9": (4.0, 0.90, 2048),
    "glow_T2_g0.7": (2.0, 0.70, 2048),
}


def _pixel_direction(mi: Any, sensor: Any, row: int, col: int) -> np.ndarray:
    h, w = SHAPE
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f((col + 0.5) / w, (row + 0.5) / h),
                               mi.Point2f(0.5, 0.5))
    d = np.array([ray.d.x[0], ray.d.y[0], ray.d.z[0]], dtype=np.float64)
    return d / np.linalg.norm(d)


def scene_dict(mi: Any, T: float, g: float, spp: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The Mitsuba scene and its description."""
    h, w = SHAPE
    sensor = {"type": "perspective", "fov": FOV_X, "fov_axis": "x",
              "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[0, 0, 1],
                                                         up=[0, 1, 0]),
              "sampler": {"type": "independent", "sample_count": spp},
              "film": {"type": "hdrfilm", "width": w, "height": h, "pixel_format": "rgb",
                       "rfilter": {"type": "box"}}}
    probe = mi.load_dict(sensor)
    direction = _pixel_direction(mi, probe, *LAMP_PIXEL)
    centre = DISTANCE * direction
    pixel_angle = 2.0 * math.tan(math.radians(FOV_X) / 2.0) / w  # at the image centre
    radius = LAMP_FRACTION * pixel_angle * DISTANCE
    beta = T / DISTANCE
    sensor["medium"] = {"type": "ref", "id": "fog"}
    d = {"type": "scene",
         "integrator": {"type": "volpath", "max_depth": MAX_DEPTH, "rr_depth": RR_OFF,
                        "hide_emitters": True},
         "fog": {"type": "homogeneous", "sigma_t": {"type": "rgb", "value": [beta] * 3},
                 "albedo": {"type": "rgb", "value": [1.0] * 3},
                 "phase": {"type": "hg", "g": float(g)}},
         "boundary": {"type": "sphere", "radius": DISTANCE + MARGIN / beta,
                      "center": centre.tolist(), "bsdf": {"type": "null"},
                      "interior": {"type": "ref", "id": "fog"}},
         "lamp": {"type": "sphere", "radius": radius, "center": centre.tolist(),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0] * 3}},
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [1.0] * 3}},
                  "exterior": {"type": "ref", "id": "fog"}},
         "sensor": sensor}
    # The pixel's solid angle at the lamp (its direction's Jacobian on the film).
    cos3 = float(direction[2]) ** 3
    omega = pixel_angle ** 2 * cos3
    intensity = math.pi * radius ** 2  # W/sr of a sphere of radiance 1
    desc = {"T": T, "g": g, "distance": DISTANCE, "sigma_t": beta, "albedo": 1.0,
            "lamp_radius": radius, "lamp_radius_px": LAMP_FRACTION,
            "lamp_intensity": intensity, "lamp_pixel": list(LAMP_PIXEL),
            "lamp_direction": direction.tolist(),
            "medium_radius": DISTANCE + MARGIN / beta, "shape": [h, w], "fov_x_deg": FOV_X,
            "pixel_angle": pixel_angle, "pixel_solid_angle_at_lamp": omega,
            # scattered × flux_scale: the glow of a lamp whose unscattered light in its pixel
            # is e^{−T} (not rendered: a point light is never hit by a camera ray)
            "flux_scale": omega * DISTANCE ** 2 / intensity,
            "integrator": d["integrator"], "sampler": "independent", "rfilter": "box",
            "units": "radiance; the lamp's intensity is 1 W/sr"}
    return d, desc


def render_case(mi: Any, name: str, T: float, g: float, spp: int, out: Path) -> Path:
    t0 = time.perf_counter()
    per = max(1, spp // PASSES)
    d, desc = scene_dict(mi, T, g, per)
    scene = mi.load_dict(d)
    frames = []
    for seed in range(PASSES):
        img = np.array(mi.render(scene, spp=per, seed=seed), dtype=np.float64)[..., :3]
        frames.append(img.mean(-1))
        print(f"  {name}: pass {seed + 1}/{PASSES} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    stack = np.stack(frames)
    mean, err = stack.mean(0), stack.std(0, ddof=1) / math.sqrt(PASSES)
    desc |= {"spp": per * PASSES, "passes": PASSES, "seeds": list(range(PASSES)),
             "mitsuba_version": mi.__version__, "variant": mi.variant(),
             "render_seconds": round(time.perf_counter() - t0, 1)}
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.npz"
    np.savez_compressed(path, scattered=mean.astype(np.float32),
                        scattered_stderr=err.astype(np.float32),
                        lamp=np.array(LAMP_PIXEL), scene=np.array(json.dumps(desc)))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", help=f"default: all of {', '.join(CASES)}")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--force", action="store_true", help="re-render existing files")
    args = ap.parse_args(argv)
    import mitsuba as mi

    mi.set_variant(args.variant)
    names = args.cases or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; known: {list(CASES)}")
    for name in names:
        path = args.out / f"{name}.npz"
        if path.exists() and not args.force:
            print(f"{name}: {path} exists, skipped")
            continue
        T, g, spp = CASES[name]
        path = render_case(mi, name, T, g, spp, args.out)
        print(f"{name}: {path} ({path.stat().st_size / 1e6:.2f} MB)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
