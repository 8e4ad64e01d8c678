"""The report's inputs: reading files and folders, the bundled images, synthetic depth."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import as_float_image
from ._context import ReportContext, ReportInput, new_figure, slug
from ._markup import escape, figure_html, panel_html

#: Longest side (pixels) images are resized to before processing: full and quick runs.
WORK_SIZE = 256
QUICK_WORK_SIZE = 96
#: Smallest image side (pixels) the report accepts (the two-image estimator needs 16).
MIN_SIDE = 16
#: Depth (m) given to images without one: a ramp from the bottom row to the top row.
SYNTHETIC_DEPTH = (3.0, 12.0)


def as_rgb_float(image: Any, name: str) -> np.ndarray:
    """``image`` as RGB float64 in [0, 1] (gray repeated, alpha dropped); refuses tiny ones."""
    arr = as_float_image(image, name, min_ndim=2, max_ndim=3)
    if arr.ndim == 3:
        if arr.shape[-1] == 4:
            arr = arr[..., :3]
        elif arr.shape[-1] == 1:
            arr = arr[..., 0]
        elif arr.shape[-1] != 3:
            raise VeilError(f"{name} has {arr.shape[-1]} channels; the report accepts "
                            "gray, RGB or RGBA images")
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=-1)
    if min(arr.shape[:2]) < MIN_SIDE:
        raise VeilError(f"{name} is {arr.shape[1]}x{arr.shape[0]} pixels; the report needs "
                        f"at least {MIN_SIDE} pixels on each side")
    top = float(arr.max())
    if top > 1.0:  # float data in other units (a radiance map, a 0-255 float image)
        arr = arr / top
    return np.clip(arr, 0.0, 1.0)


def fit_to_size(image: np.ndarray, size: int, depth: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """Resize so that the longest side is ``size`` (never enlarges)."""
    from skimage.transform import resize

    h, w = image.shape[:2]
    scale = size / max(h, w)
    if scale >= 1.0:
        return image, depth
    shape = (max(8, round(h * scale)), max(8, round(w * scale)))
    out = resize(image, (*shape, image.shape[2]), anti_aliasing=True, order=1)
    if depth is not None:
        # nearest neighbour: invalid depths (inf) must not be smeared into valid ones
        depth = resize(depth, shape, order=0, anti_aliasing=False, preserve_range=True)
    return np.clip(out, 0.0, 1.0), depth


def expand_paths(paths: Iterable[Any]) -> Iterable[tuple[str, Any]]:
    """Yield ``(label, path-or-array)``; folders give their (non-hidden) files, sorted."""
    for k, item in enumerate(paths):
        if isinstance(item, np.ndarray):
            yield f"array{k}", item
            continue
        p = Path(item)
        if p.is_dir() and p.suffix.lower() not in image_suffixes():
            entries = sorted(q for q in p.iterdir() if not q.name.startswith("."))
            files = [q for q in entries
                     if q.is_file() or q.suffix.lower() in image_suffixes()]
            if not files:
                yield str(p), VeilError(f"{p}: folder holds no files")
            for q in files:
                yield str(q), q
        else:
            yield str(p), p


def image_suffixes() -> tuple[str, ...]:
    """The file suffixes :func:`veil.io.read_image` reads (imported when first needed)."""
    from ..io import IMAGE_SUFFIXES

    return IMAGE_SUFFIXES


def read_inputs(images: Any, size: int) -> tuple[list[ReportInput], list[tuple[str, str]]]:
    """The usable inputs, and ``(label, one-line reason)`` for each one that is not."""
    from ..io import read_image

    good: list[ReportInput] = []
    failed: list[tuple[str, str]] = []
    names: set[str] = set()

    def unique(stem: str) -> str:
        base = slug(stem)
        name, k = base, 2
        while name in names:
            name, k = f"{base}-{k}", k + 1
        names.add(name)
        return name

    if isinstance(images, Mapping):
        items: list[tuple[str, Any]] = [(str(k), v) for k, v in images.items()]
        named = True
    else:
        if isinstance(images, (str, os.PathLike, np.ndarray)):
            images = [images]
        items = list(expand_paths(images))
        named = False
    for label, item in items:
        try:
            if isinstance(item, Exception):
                raise item
            if isinstance(item, np.ndarray):
                arr, source, stem = item, "array given to build_report", label
            elif named and not isinstance(item, (str, os.PathLike)):
                arr, source, stem = np.asarray(item), "array given to build_report", label
            else:
                p = Path(item)
                suffix = p.suffix.lower()
                if p.is_file() and suffix not in image_suffixes():
                    raise VeilError(f"{p}: not an image file (suffix {suffix or 'none'!r}; "
                                    f"accepted: {', '.join(image_suffixes())})")
                arr = read_image(p)
                source, stem = p.name, (label if named else p.stem)
            rgb = as_rgb_float(arr, label)
            rgb, _ = fit_to_size(rgb, size)
            good.append(ReportInput(unique(stem), rgb, source))
        except VeilError as exc:
            msg = str(exc)
            failed.append((label, msg if msg.startswith(label) else f"{label}: {msg}"))
    return good, failed


def default_inputs(size: int, quick: bool) -> list[ReportInput]:
    """The bundled images: the motorcycle with its real depth, and a few scikit-image
    images (a synthetic depth ramp is added later)."""
    from .. import data as vdata

    img, depth = vdata.motorcycle(fill_invalid=True)
    rgb0 = as_rgb_float(img, "motorcycle")
    rgb, depth_fit = fit_to_size(rgb0, size, np.asarray(depth, float))
    # intrinsics scale with the image (pixel centres: c' = (c + 0.5) s - 0.5)
    sy, sx = rgb.shape[0] / rgb0.shape[0], rgb.shape[1] / rgb0.shape[1]
    fx, fy, cx, cy = (float(v) for v in vdata.MOTORCYCLE_CAMERA)
    cam = (fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
    out = [ReportInput("motorcycle", rgb, "skimage.data.stereo_motorcycle() (Middlebury 2014)",
                       depth_fit,
                       "real depth from the Middlebury disparity (2.1–5.0 m; the 7 % of pixels "
                       "without disparity take their nearest valid depth)", cam, True)]
    wanted = ["coffee"] if quick else ["astronaut", "coffee"]
    bundled = vdata.images(wanted)
    for name in wanted:
        rgb, _ = fit_to_size(as_rgb_float(bundled[name], name), size)
        out.append(ReportInput(name, rgb, f"skimage.data.{name}()", bundled=True))
    return out


def add_synthetic_depth(inputs: list[ReportInput]) -> None:
    """Give inputs without depth a synthetic depth ramp (documented on the page)."""
    # A ramp, not a ground plane with sky: most photographs are not of an open horizon,
    # and a sky at infinite depth would show as pure ambient colour in every medium.
    for inp in inputs:
        if inp.depth is not None:
            continue
        shape = inp.image.shape[:2]
        rows = np.linspace(SYNTHETIC_DEPTH[1], SYNTHETIC_DEPTH[0], shape[0])[:, None]
        inp.depth = np.broadcast_to(rows, shape).copy()
        inp.synthetic_depth = True
        inp.depth_note = (f"no depth known: a synthetic depth ramp from {SYNTHETIC_DEPTH[0]:g} m "
                          f"(bottom row) to {SYNTHETIC_DEPTH[1]:g} m (top row)")


def section_inputs(ctx: ReportContext) -> str:
    parts = []
    for inp in ctx.inputs:
        src = ctx.input_src[inp.name]
        h_, w_ = inp.image.shape[:2]
        cap = f"<b>{escape(inp.name)}</b> — {escape(inp.source)}; processed at {w_}×{h_} px"
        if inp.depth is not None:
            cap += f"; {escape(inp.depth_note)}"
        parts.append(panel_html(src, inp.name, cap))
    gallery = f'<div class="grid">{"".join(parts)}</div>'
    depth = [inp for inp in ctx.inputs if inp.depth is not None and not inp.synthetic_depth]
    figs = ""
    if depth:
        fig = new_figure(3.2 * len(depth), 2.8)
        axes = fig.subplots(1, len(depth), squeeze=False)[0]
        for ax, inp in zip(axes, depth):
            d = np.asarray(inp.depth, float)
            d = np.where(np.isfinite(d), d, np.nan)
            im = ax.imshow(d, cmap="viridis")
            ax.set_title(inp.name, fontsize=9)
            ax.set_xlabel("column (px)")
            ax.set_ylabel("row (px)")
            fig.colorbar(im, ax=ax, label="depth (m)", shrink=0.85)
        figs = figure_html(ctx.save_figure("depth_maps.png", fig), "depth maps",
                           "Depth maps used by the depth-aware media (metres; blank = invalid "
                           "disparity).")
    return gallery + figs
