"""Render the reference suite with Mitsuba 3: benchmarks/references/<scene>.npz (SPEC §5).

Independent physics for veil's participating-media model: a textured ground (or walls and
boxes, or lamps at night) seen through a homogeneous Henyey–Greenstein medium, all scattering
orders (``volpath``, or ``volpathmis`` for chromatic media; path depth capped only at 100 000
scattering events, Russian roulette off), lit by a uniform sky of constant radiance. Each scene
stores, as float16 images of ``SHAPE`` pixels (linear radiance, RGB):

- ``clear``: no medium; ``hazy``: through the medium, with ``hazy_stderr`` its per-pixel
  standard error from ``passes`` independent renders (different seeds);
- ``path`` (+ ``path_stderr``): the medium's own light, every object black (BSDF 0, lamps off);
- ``object`` (+ ``object_stderr``): environment off, every object black but emitting its clear
  radiance (``object_clear``: the same emitters seen without the medium) — the objects' light
  that reaches the camera through the medium, direct and scattered;
- ``horizon`` (+ ``horizon_stderr``): the medium alone (no object at all), its radiance L∞;
- ``distance`` / ``zdepth`` (float32, metres, ``inf`` for the sky): the length along the ray
  through each pixel centre to the first surface, and its projection on the optical axis;
- ``scene``: the description as JSON (σ_t, albedo, g per channel, fov, pixel angle, geometry,
  spp, seeds, Mitsuba version, render times, noise).

Run (Mitsuba lives in its own environment, not in the project's .venv)::

    python3.11 -m venv /work/mitsuba-venv
    /work/mitsuba-venv/bin/pip install mitsuba==3.9.1 scikit-image
    apt-get install -y libllvm19        # the LLVM variants need libLLVM >= 16
    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so \\
        nice -n 10 /work/mitsuba-venv/bin/python benchmarks/render_references.py [scene ...]

Each scene is written to its own file as soon as it is done (existing files are skipped unless
``--force``); each pass of each part is also cached in ``--cache`` so an interrupted scene
resumes. ``--quick`` renders at 1/16 of the samples into a scratch folder (a smoke test).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "references"
SHAPE = (72, 96)  # (H, W)
FOV_X = 40.0  # degrees, horizontal
SKY = 1.0  # constant environment radiance (day)
RR_OFF = 1_000_000_000  # rr_depth: Russian roulette never starts
# Path depth: effectively unbounded. With max_depth = -1 some passes never finished — a path
# that never ends, most likely one that missed the boundary sphere (float precision) and
# walks on in an unbounded medium; 100 000 scattering events end it, far beyond any path
# that carries light here.
MAX_DEPTH = 100_000

# Fewer samples for the parts that are not compared pixel by pixel (the decomposition).
LIGHT_PARTS = {"clear": 2.0, "path": 0.5, "object": 0.25, "object_clear": 0.25}

# The scenes. sigma_t in m^-1 and albedo per channel (R, G, B); g the HG parameter; the medium
# is a sphere of radius `radius` (m) around the scene, cut by the ground (fog over the ground;
# optical radius >= 6 for the non-absorbing media; an absorbing medium that large is dark
# inside — the sky's light dies on the way in — so smog and water have radius 14–60 m, a
# layer a few absorption lengths thick). `spp` is the total
# per pixel for `hazy`, split into `passes` independent renders (the standard error). Grey
# media use `volpath`; chromatic ones (water) `volpathmis`, its spectral-MIS twin: plain
# `volpath` samples distances in one channel and was 10x noisier on a chromatic haze.
SCENES: dict[str, dict[str, Any]] = {
    "haze": dict(layout="ground", near=4.0, far=44.0, sigma_t=(0.015, 0.015, 0.015),
                 albedo=(1.0, 1.0, 1.0), g=0.75, radius=400.0, spp=480,
                 part_spp=LIGHT_PARTS),
    "fog": dict(layout="ground", near=4.0, far=44.0, sigma_t=(0.04, 0.04, 0.04),
                albedo=(1.0, 1.0, 1.0), g=0.88, radius=200.0, spp=640),
    "dense_fog": dict(layout="ground", near=4.0, far=44.0, sigma_t=(0.09, 0.09, 0.09),
                      albedo=(1.0, 1.0, 1.0), g=0.88, radius=90.0, spp=640),
    "smog": dict(layout="ground", near=4.0, far=44.0, sigma_t=(0.05, 0.05, 0.05),
                 albedo=(0.7, 0.7, 0.7), g=0.6, radius=60.0, spp=480, part_spp=LIGHT_PARTS),
    "water_ocean": dict(layout="ground", near=1.5, far=13.0, sigma_t=(0.42, 0.12, 0.09),
                        albedo=(0.15, 0.75, 0.85), g=0.9, radius=16.0, spp=480,
                        part_spp=LIGHT_PARTS),
    "water_coastal": dict(layout="ground", near=1.5, far=13.0, sigma_t=(0.55, 0.38, 0.5),
                          albedo=(0.3, 0.8, 0.6), g=0.9, radius=14.0, spp=480,
                          part_spp=LIGHT_PARTS),
    "objects_sky": dict(layout="objects", near=6.0, far=40.0, sigma_t=(0.03, 0.03, 0.03),
                        albedo=(1.0, 1.0, 1.0), g=0.85, radius=270.0, spp=480,
                        part_spp=LIGHT_PARTS),
    "night_lamps": dict(layout="night", near=4.0, far=44.0, sigma_t=(0.05, 0.05, 0.05),
                        albedo=(1.0, 1.0, 1.0), g=0.9, radius=160.0, spp=480, sky=0.03,
                        part_spp=LIGHT_PARTS),
    "clear_air": dict(layout="ground", near=4.0, far=44.0, sigma_t=(0.0, 0.0, 0.0),
                      albedo=(1.0, 1.0, 1.0), g=0.75, radius=100.0, spp=256),
}
PASSES = 16
# Samples of the other parts relative to `hazy` (the object term is darker and noisier).
PART_SPP = {"clear": 4.0, "hazy": 1.0, "path": 1.0, "object": 0.5, "object_clear": 0.5,
            "horizon": 0.125}
LAMPS = [(-3.0, 2.4, 10.0), (3.5, 2.8, 17.0), (-4.0, 3.0, 25.0), (4.0, 3.2, 33.0),
         (-1.0, 3.5, 42.0)]  # night: (x, y, z) of lamp centres, metres
LAMP_RADIUS = 0.2
# 2: the emitting ground is a baked square with uv in [0, 1]² (see Builder._objects)
EMIT_VERSION = 2
LAMP_RADIANCE = (40.0, 30.0, 18.0)


# ---------------------------------------------------------------------------------------------
# textures (scikit-image data, linear reflectance)

def _srgb_to_linear(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _albedo(img: np.ndarray, low: float = 0.04, high: float = 0.85) -> np.ndarray:
    x = np.asarray(img, np.float64)
    if x.ndim == 2:
        x = np.repeat(x[..., None], 3, axis=-1)
    x = x[..., :3] / (255.0 if x.max() > 1.5 else 1.0)
    return (low + (high - low) * _srgb_to_linear(x)).astype(np.float32)


def _textures() -> dict[str, np.ndarray]:
    from skimage import data

    checker = data.checkerboard().astype(np.float64) / 255.0  # 200 x 200
    colour = np.stack([checker, 0.3 + 0.4 * checker[::-1], 1.0 - 0.8 * checker.T], -1)
    return {"ground": _albedo(data.astronaut()), "wall": _albedo(data.coffee()),
            "box": _albedo(colour, 0.08, 0.8), "box2": _albedo(data.chelsea())}


# ---------------------------------------------------------------------------------------------
# geometry

def _ground_camera(near: float, far: float) -> tuple[float, float]:
    """Camera height and pitch (rad, down) so the centre column sees the ground from near to far."""
    h, w = SHAPE
    half_y = math.atan(math.tan(math.radians(FOV_X) / 2) * h / w)
    ratio = far / near
    lo, hi = half_y + 1e-6, math.pi / 2 - half_y
    for _ in range(200):  # bisection on sin(pitch + half) / sin(pitch - half) = far / near
        mid = 0.5 * (lo + hi)
        if math.sin(mid + half_y) / math.sin(mid - half_y) > ratio:
            lo = mid
        else:
            hi = mid
    pitch = 0.5 * (lo + hi)
    return near * math.sin(pitch + half_y), pitch


def _polygon_obj(path: Path, centre: tuple[float, float], radius: float,
                 uv: Any) -> None:
    """A flat 128-gon at y = 0 (normal +y), texture coordinates ``uv(x, z)``."""
    n = 128
    cx, cz = centre
    points = [(cx, cz)] + [(cx + radius * math.cos(2 * math.pi * k / n),
                            cz + radius * math.sin(2 * math.pi * k / n)) for k in range(n)]
    lines = []
    for x, z in points:
        u, v = uv(x, z)
        lines += [f"v {x:.6f} 0 {z:.6f}", f"vt {u:.6f} {v:.6f}"]
    for k in range(n):
        i, j = 2 + k, 2 + (k + 1) % n
        lines.append(f"f 1/1 {j}/{j} {i}/{i}")  # counter-clockwise seen from +y
    path.write_text("\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------------------
# Mitsuba scene dictionaries

class Builder:
    """Build the Mitsuba dictionaries of one scene's parts."""

    def __init__(self, name: str, spec: dict[str, Any], tmp: Path) -> None:
        import mitsuba as mi

        self.mi = mi
        self.name, self.spec, self.tmp = name, spec, tmp
        self.tex = _textures()
        self.sky = float(spec.get("sky", SKY))
        grey = len(set(spec["sigma_t"])) == 1 and len(set(spec["albedo"])) == 1
        self.integrator = "volpath" if grey else "volpathmis"
        layout = spec["layout"]
        if layout == "objects":
            self.cam_h, self.pitch = 1.6, math.radians(2.0)
        elif layout == "night":  # the lamps and the sky above the horizon are in the frame
            self.cam_h, self.pitch = 1.6, math.radians(8.0)
        else:
            self.cam_h, self.pitch = _ground_camera(spec["near"], spec["far"])
        self.origin = np.array([0.0, self.cam_h, 0.0])
        self.forward = np.array([0.0, -math.sin(self.pitch), math.cos(self.pitch)])
        self.centre = (0.0, 0.5 * (spec["near"] + spec["far"]))
        self.tile = 4.0 if spec["far"] > 20 else 1.5
        self.ground_obj = tmp / f"{name}_ground.obj"
        self.night_half = 60.0  # night: the baked ground texture spans this half-width (m)
        if layout == "night":
            self._bake_night()
            cx, cz, half = self.centre[0], self.centre[1], self.night_half
            # Row 0 of a bitmap is at v = 1 in Mitsuba (checked: clear = object_clear).
            uv = lambda x, z: ((x - cx + half) / (2 * half), 1 - (z - cz + half) / (2 * half))  # noqa: E731
        else:
            uv = lambda x, z: (x / self.tile, z / self.tile)  # noqa: E731
        _polygon_obj(self.ground_obj, self.centre, 0.999 * spec["radius"], uv)

    # -- pieces
    def _bitmap(self, arr: np.ndarray, wrap: str = "mirror") -> dict[str, Any]:
        return {"type": "bitmap", "bitmap": self.mi.Bitmap(np.ascontiguousarray(arr)),
                "raw": True, "wrap_mode": wrap, "filter_type": "bilinear"}

    def _medium(self) -> dict[str, Any]:
        s = self.spec
        return {"type": "homogeneous",
                "sigma_t": {"type": "rgb", "value": list(s["sigma_t"])},
                "albedo": {"type": "rgb", "value": list(s["albedo"])},
                "phase": {"type": "hg", "g": float(s["g"])}}

    def _surface(self, shape: dict[str, Any], albedo_tex: dict[str, Any],
                 emit_tex: dict[str, Any], mode: str, fog: bool) -> dict[str, Any]:
        """mode: 'lit' (diffuse), 'black' (BSDF 0), 'emit' (BSDF 0, emits its clear radiance)."""
        d = dict(shape)
        if mode == "lit":
            d["bsdf"] = {"type": "diffuse", "reflectance": albedo_tex}
        else:
            d["bsdf"] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0, 0, 0]}}
        if mode == "emit":
            d["emitter"] = {"type": "area", "radiance": emit_tex}
        if fog:
            d["exterior"] = {"type": "ref", "id": "fog"}
        return d

    def _objects(self, mode: str, fog: bool) -> dict[str, Any]:
        s, T = self.spec, self.mi.ScalarTransform4f
        shapes: dict[str, Any] = {}
        if s["layout"] == "night":
            g_alb, g_emit = self._bitmap(self.night_albedo, "clamp"), self._bitmap(
                self.night_emit, "clamp")
        elif mode == "emit":
            # Mitsuba's textured area emitter samples its radiance only at uv in [0, 1]²
            # (next-event estimation misses the rest; the result is biased low): the emitting
            # ground is a baked square with uv in [0, 1]² over the visible area, above a
            # disc of the texture's mean radiance for the scattered light from farther away.
            self._bake_emit_square()
            shapes["ground"] = self._surface(
                {"type": "obj", "filename": str(self.square_obj), "face_normals": True},
                self._bitmap(self.square_emit, "clamp"), self._bitmap(self.square_emit, "clamp"),
                mode, fog)
            mean = [float(v) for v in self.tex["ground"].reshape(-1, 3).mean(0) * self.sky]
            disc = {"type": "obj", "filename": str(self.ground_obj), "face_normals": True,
                    "to_world": T().translate([0.0, -1e-3, 0.0])}
            shapes["ground_far"] = self._surface(disc, {"type": "rgb", "value": [0, 0, 0]},
                                                 {"type": "rgb", "value": mean}, mode, fog)
            g_alb = g_emit = None
        else:
            g_alb = self._bitmap(self.tex["ground"])
            g_emit = self._bitmap(self.tex["ground"] * self.sky)
        if g_alb is not None and g_emit is not None:
            shapes["ground"] = self._surface({"type": "obj", "filename": str(self.ground_obj),
                                              "face_normals": True}, g_alb, g_emit, mode, fog)
        if s["layout"] == "objects":
            far = s["far"]
            wall = {"type": "rectangle",
                    "to_world": T().translate([0.0, 4.0, far]).scale([24.0, 4.0, 1.0])
                    @ T().rotate([0, 1, 0], 180)}
            shapes["wall"] = self._surface(wall, self._bitmap(self.tex["wall"]),
                                           self._bitmap(self.tex["wall"] * self.sky), mode, fog)
            boxes = [((-2.5, 1.0, 8.0), (1.0, 1.0, 1.0), 25, "box"),
                     ((3.0, 1.5, 14.0), (1.5, 1.5, 1.5), -30, "box2"),
                     ((-6.0, 2.5, 22.0), (2.0, 2.5, 2.0), 10, "box"),
                     ((7.0, 3.0, 30.0), (2.5, 3.0, 2.5), 40, "box2")]
            for k, (pos, size, angle, tex) in enumerate(boxes):
                cube = {"type": "cube",
                        "to_world": T().translate(list(pos)) @ T().rotate([0, 1, 0], angle)
                        @ T().scale(list(size))}
                shapes[f"box{k}"] = self._surface(cube, self._bitmap(self.tex[tex]),
                                                  self._bitmap(self.tex[tex] * self.sky),
                                                  mode, fog)
        if s["layout"] == "night":
            for k, pos in enumerate(LAMPS):
                lamp: dict[str, Any] = {"type": "sphere", "center": list(pos),
                                        "radius": LAMP_RADIUS,
                                        "bsdf": {"type": "diffuse",
                                                 "reflectance": {"type": "rgb",
                                                                 "value": [0, 0, 0]}}}
                if mode != "black":
                    lamp["emitter"] = {"type": "area",
                                       "radiance": {"type": "rgb",
                                                    "value": list(LAMP_RADIANCE)}}
                if fog:
                    lamp["exterior"] = {"type": "ref", "id": "fog"}
                shapes[f"lamp{k}"] = lamp
        return shapes

    def _bake_emit_square(self) -> None:
        """The ground's clear radiance baked over a square with uv in [0, 1]² (emit mode)."""
        if getattr(self, "square_emit", None) is not None:
            return
        spec, tile = self.spec, self.tile
        half = 0.55 * spec["far"] + 2.0
        cx, cz = self.centre
        n = int(min(2048, round(2 * half / tile * 128)))
        u = (np.arange(n) + 0.5) / n
        X, Z = np.meshgrid(cx - half + 2 * half * u, cz + half - 2 * half * u)  # row 0: v = 1
        # row 0 of a bitmap is at v = 1: the texel row follows 1 − v (checked against `clear`)
        alb = self._sample_ground(X / tile, 1.0 - Z / tile)
        self.square_emit = (alb * self.sky).astype(np.float32)
        self.square_obj = self.tmp / f"{self.name}_square.obj"
        corners = [(cx - half, cz - half), (cx + half, cz - half), (cx + half, cz + half),
                   (cx - half, cz + half)]
        lines = []
        for x, z in corners:
            lines += [f"v {x:.6f} 0 {z:.6f}",
                      f"vt {(x - cx + half) / (2 * half):.6f} {(z - cz + half) / (2 * half):.6f}"]
        lines += ["f 1/1 3/3 2/2", "f 1/1 4/4 3/3"]  # counter-clockwise seen from +y
        self.square_obj.write_text("\n".join(lines) + "\n")

    def _sample_ground(self, U: np.ndarray, V: np.ndarray) -> np.ndarray:
        """The ground albedo at texture coordinates (U, V) in tiles: mirror wrap, bilinear."""
        ground = self.tex["ground"]
        th, tw = ground.shape[:2]

        def mirror(c: np.ndarray, size: int) -> np.ndarray:
            period = np.mod(c, 2.0)
            return np.where(period < 1.0, period, 2.0 - period) * size - 0.5

        fu = np.clip(mirror(U, tw), 0, tw - 1)
        fv = np.clip(mirror(V, th), 0, th - 1)
        i0, j0 = np.floor(fv).astype(int), np.floor(fu).astype(int)
        i1, j1 = np.minimum(i0 + 1, th - 1), np.minimum(j0 + 1, tw - 1)
        a, b = (fv - i0)[..., None], (fu - j0)[..., None]
        return ((1 - a) * (1 - b) * ground[i0, j0] + (1 - a) * b * ground[i0, j1]
                + a * (1 - b) * ground[i1, j0] + a * b * ground[i1, j1]).astype(np.float32)

    def _bake_night(self) -> None:
        """Ground texture over the night scene's visible area: albedo and its clear radiance.

        The clear radiance of a diffuse ground lit by the sky (radiance ``sky``, the whole upper
        hemisphere) and by spherical lamps (radius r, radiance Le, centre at distance D,
        elevation angle θ above the ground) is ``ρ (sky + Σ Le (r/D)² sin θ)`` — exact for an
        unoccluded sphere entirely above the horizon.
        """
        # One texture over a square of half-width `night_half` around the centre, clamped
        # outside: it holds the lamps' pools of light and all but the last metres before the
        # horizon (4 cm texels, finer than the nearest pixels' footprint).
        half = self.night_half
        n = 3072
        cx, cz = self.centre
        u = (np.arange(n) + 0.5) / n
        xs = cx - half + 2 * half * u
        zs = cz - half + 2 * half * u
        X, Z = np.meshgrid(xs, zs)  # row = z (texture v), column = x (texture u)
        alb = self._sample_ground(X / self.tile, Z / self.tile)
        irr = np.full((*X.shape, 3), self.sky)
        for lx, ly, lz in LAMPS:
            d2 = (X - lx) ** 2 + ly ** 2 + (Z - lz) ** 2
            sin_elev = ly / np.sqrt(d2)
            irr += (np.array(LAMP_RADIANCE) * (LAMP_RADIUS ** 2 / d2 * sin_elev)[..., None])
        self.night_albedo = alb
        self.night_emit = (alb * irr).astype(np.float32)

    def _sensor(self, fog: bool, spp: int) -> dict[str, Any]:
        T = self.mi.ScalarTransform4f
        h, w = SHAPE
        sensor: dict[str, Any] = {
            "type": "perspective", "fov": FOV_X, "fov_axis": "x",
            "to_world": T().look_at(origin=list(self.origin),
                                    target=list(self.origin + self.forward), up=[0, 1, 0]),
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": w, "height": h, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
        }
        if fog:
            sensor["medium"] = {"type": "ref", "id": "fog"}
        return sensor

    def scene(self, part: str, spp: int) -> dict[str, Any]:
        fog = part in ("hazy", "path", "object", "horizon")
        d: dict[str, Any] = {"type": "scene",
                             "integrator": {"type": self.integrator, "max_depth": MAX_DEPTH,
                                            "rr_depth": RR_OFF}}
        if fog:
            d["fog"] = self._medium()
            d["boundary"] = {"type": "sphere", "radius": float(self.spec["radius"]),
                             "center": [self.centre[0], 0.0, self.centre[1]],
                             "bsdf": {"type": "null"},
                             "interior": {"type": "ref", "id": "fog"}}
        d["sensor"] = self._sensor(fog, spp)
        if part in ("clear", "hazy", "path", "horizon"):
            d["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": [self.sky] * 3}}
        mode = {"clear": "lit", "hazy": "lit", "path": "black", "object": "emit",
                "object_clear": "emit"}.get(part)
        if mode is not None:
            d.update(self._objects(mode, fog))
        return d

    def distances(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray length and z-depth through each pixel centre (inf where the ray meets nothing)."""
        mi = self.mi
        import drjit as dr

        scene = mi.load_dict(self.scene("clear", 1))
        sensor = scene.sensors()[0]
        h, w = SHAPE
        idx = dr.arange(mi.UInt32, h * w)
        x = (mi.Float(idx % w) + 0.5) / w
        y = (mi.Float(idx // w) + 0.5) / h
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(x, y), mi.Point2f(0.5, 0.5))
        si = scene.ray_intersect(ray)
        t = np.array(si.t, dtype=np.float64)
        valid = np.array(si.is_valid(), dtype=bool)
        direction = np.stack([np.array(ray.d.x), np.array(ray.d.y), np.array(ray.d.z)], -1)
        t = np.where(valid, t, np.inf)
        cosine = direction @ self.forward
        dist = t.reshape(h, w)
        return dist, (t * cosine).reshape(h, w)


# ---------------------------------------------------------------------------------------------
# rendering

def render_part(builder: Builder, part: str, spp_total: int, passes: int,
                cache: Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Mean and standard error of `passes` independent renders (seeds 0..passes-1)."""
    mi = builder.mi
    spp = max(1, round(spp_total / passes))
    # The cache key holds the scene's settings, so a changed scene never reuses old passes.
    # Both parts that render the ground as an emitter ("emit" mode) follow its version.
    extra = [EMIT_VERSION] if part in ("object", "object_clear") else []
    key = hashlib.sha1(json.dumps([builder.spec, SHAPE, FOV_X, builder.integrator, MAX_DEPTH,
                                   *extra], sort_keys=True).encode()).hexdigest()[:10]
    scene = None
    frames = []
    seconds = 0.0
    for seed in range(passes):
        f = cache / f"{builder.name}_{part}_{key}_{spp}_{seed}.npy"
        if f.exists():
            frames.append(np.load(f))
            continue
        if scene is None:
            scene = mi.load_dict(builder.scene(part, spp))
        t0 = time.perf_counter()
        img = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)[..., :3]
        seconds += time.perf_counter() - t0
        np.save(f, img)
        frames.append(img)
    stack = np.stack(frames).astype(np.float64)
    mean = stack.mean(0)
    stderr = stack.std(0, ddof=1) / math.sqrt(passes)
    info = {"spp": spp * passes, "passes": passes, "seeds": list(range(passes)),
            "seconds": round(seconds, 1)}
    return mean, stderr, info


def render_scene(name: str, spec: dict[str, Any], out: Path, cache: Path,
                 scale: float = 1.0) -> Path:
    import mitsuba as mi

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        builder = Builder(name, spec, Path(tmp))
        dist, zdepth = builder.distances()
        arrays: dict[str, np.ndarray] = {"distance": dist.astype(np.float32),
                                         "zdepth": zdepth.astype(np.float32)}
        parts: dict[str, Any] = {}
        for part, rel in (PART_SPP | spec.get("part_spp", {})).items():
            spp = max(PASSES, int(spec["spp"] * rel * scale))
            mean, err, info = render_part(builder, part, spp, PASSES, cache)
            arrays[part] = mean.astype(np.float16)
            if part not in ("clear", "object_clear"):
                arrays[f"{part}_stderr"] = err.astype(np.float16)
            rel_noise = float(np.sqrt(np.mean(err ** 2)) / max(np.mean(mean), 1e-12))
            info["relative_noise"] = round(rel_noise, 4)
            parts[part] = info
            print(f"  {name}/{part}: {info['spp']} spp, {info['seconds']} s, "
                  f"noise {100 * rel_noise:.2f} % of the mean", flush=True)
    h, w = SHAPE
    fov = math.radians(FOV_X)
    finite = dist[np.isfinite(dist)]
    desc = {
        "name": name, "layout": spec["layout"],
        "sigma_t": list(spec["sigma_t"]), "albedo": list(spec["albedo"]), "g": spec["g"],
        "medium": "homogeneous, Henyey-Greenstein phase; a sphere of radius `medium_radius` "
                  "(m) centred at `medium_centre`, cut by the ground plane",
        "medium_radius": spec["radius"],
        "medium_centre": [builder.centre[0], 0.0, builder.centre[1]],
        "optical_radius": [s * spec["radius"] for s in spec["sigma_t"]],
        "sky_radiance": builder.sky,
        "shape": [h, w], "fov_x_deg": FOV_X,
        "fov_y_deg": math.degrees(2 * math.atan(math.tan(fov / 2) * h / w)),
        "focal_px": w / (2 * math.tan(fov / 2)),
        "pixel_angle": 2 * math.tan(fov / 2) / w,
        "camera_height": builder.cam_h, "camera_pitch_deg": math.degrees(builder.pitch),
        "camera": [w / (2 * math.tan(fov / 2)), w / (2 * math.tan(fov / 2)), w / 2, h / 2],
        "distance_range": [float(finite.min()), float(finite.max())],
        "sky_fraction": float(np.mean(~np.isfinite(dist))),
        "texture_tile_m": builder.tile,
        "lamps": [list(p) for p in LAMPS] if spec["layout"] == "night" else [],
        "lamp_radius": LAMP_RADIUS, "lamp_radiance": list(LAMP_RADIANCE),
        "integrator": {"type": builder.integrator, "max_depth": MAX_DEPTH,
                       "rr_depth": RR_OFF},
        "sampler": "independent", "rfilter": "box", "parts": parts,
        "stderr": "standard deviation of the passes' means (ddof 1) / sqrt(passes)",
        "mitsuba_version": mi.__version__, "variant": mi.variant(),
        "render_seconds": round(time.perf_counter() - t0, 1),
        "units": "linear radiance, RGB; the sky has radiance `sky_radiance`",
    }
    arrays["scene"] = np.array(json.dumps(desc))
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.npz"
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help=f"default: all of {', '.join(SCENES)}")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--cache", type=Path,
                    default=Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                    / "veil-references")
    ap.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant (scalar_rgb "
                    "needs no LLVM, about 5x slower)")
    ap.add_argument("--force", action="store_true", help="re-render existing files")
    ap.add_argument("--quick", action="store_true",
                    help="1/16 of the samples, into benchmarks/out/references (smoke test)")
    args = ap.parse_args(argv)
    import mitsuba as mi

    mi.set_variant(args.variant)
    names = args.scenes or list(SCENES)
    unknown = [n for n in names if n not in SCENES]
    if unknown:
        ap.error(f"unknown scene(s) {unknown}; known: {list(SCENES)}")
    out, scale = args.out, 1.0
    cache = args.cache
    if args.quick:
        out, scale, cache = ROOT / "benchmarks" / "out" / "references", 1 / 16, cache / "quick"
    cache.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = out / f"{name}.npz"
        if path.exists() and not args.force:
            print(f"{name}: {path} exists, skipped")
            continue
        t0 = time.perf_counter()
        print(f"{name}: rendering", flush=True)
        render_scene(name, SCENES[name], out, cache, scale)
        print(f"{name}: {path} ({path.stat().st_size / 1e6:.2f} MB, "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
