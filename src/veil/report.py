"""The HTML report behind ``veil report`` and ``veil demo`` (SPEC §6).

:func:`build_report` regenerates the thesis's figures and tables from the library itself and
writes them as a static folder that any browser opens offline::

    DIR/index.html        one page, inline CSS, no script, relative links only
    DIR/assets/*.png      figures (matplotlib, Agg) and image panels
    DIR/assets/*.csv      the numbers behind each figure and table
    DIR/report.json       machine-readable summary: sections, timings, failures

The page is a list of independent sections (APSF profiles against the Monte Carlo oracle,
the media gallery, restorations beside the dark channel prior, two-image estimation, the
invariance report, timings). Each section renders from the public API only; a section
whose module is missing, or whose computation fails, is replaced by a visible
"section unavailable: <reason>" note and a :class:`ReportWarning` — the rest of the
report is still written. Inputs that cannot be read are listed, one line each, and the
report is written for the others.

What the report is *not*: a benchmark. The sizes are small so that the whole run takes a
couple of minutes (``quick=True``: seconds); every number on the page is measured on the
images and sizes stated next to it, on whatever machine ran the report.

Warnings
--------
Choices the page states next to the results, because they shape them:

- images are resized to 256 px (96 px in quick mode) and the APSF's pixel angle follows
  from the camera (the motorcycle's ``1/f_x``) or an assumed 50° field of view;
- images without a depth map get a synthetic ramp (3 m at the bottom to 12 m at the top);
- atmospheric presets are shown with the scene's depth scaled to a median of 100 m (their
  extinction is invisible over a few metres); water, glass and lens at the image's depth;
- quick mode uses so few photons and queries that APSF distances sit near the oracle's
  noise floor and top-1 accuracies move in steps of 1/5: use it to preview, not to conclude;
- user images "as given" have no ground truth: their restorations are for the eye only.
"""

from __future__ import annotations

import csv
import html
import importlib
import io
import json
import os
import platform
import re
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from . import __version__
from ._errors import VeilError

__all__ = [
    "SECTIONS",
    "ReportResult",
    "ReportWarning",
    "SectionResult",
    "build_report",
]

#: Longest side (pixels) images are resized to before processing: full and quick runs.
WORK_SIZE = 256
QUICK_WORK_SIZE = 96
#: Smallest image side (pixels) the report accepts (the two-image estimator needs 16).
MIN_SIDE = 16
#: Depth (m) given to images without one: a ramp from the bottom row to the top row.
SYNTHETIC_DEPTH = (3.0, 12.0)
#: Horizontal field of view (radians) assumed for images without camera intrinsics.
FIELD_OF_VIEW = np.radians(50.0)


class ReportWarning(UserWarning):
    """A report section could not be rendered (module missing or computation failed)."""


class _Unavailable(Exception):
    """Raised inside a section when an API it needs is not there."""


@dataclass(frozen=True)
class SectionResult:
    """How one section of the report went.

    ``status`` is ``"ok"``, ``"partial"`` (some of its parts are missing),
    ``"unavailable"`` (a module or function it needs is missing) or ``"failed"`` (it, or
    one of its parts, raised); ``reason`` says why for all but the first.
    """

    key: str
    title: str
    status: str
    reason: str = ""
    seconds: float = 0.0


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote and what went wrong.

    Attributes
    ----------
    out_dir, index : Path
        The report folder and its ``index.html``.
    images : tuple of str
        Names of the images the report was made for.
    failed : tuple of (str, str)
        ``(input, reason)`` for every input that could not be read.
    sections : tuple of SectionResult
        One per section, in page order.
    timings : dict
        Seconds per stage (``"reading_inputs"``, each section key, ``"total"``).
    """

    out_dir: Path
    index: Path
    images: tuple[str, ...]
    failed: tuple[tuple[str, str], ...]
    sections: tuple[SectionResult, ...]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every input was read and every section rendered."""
        return not self.failed and all(s.status == "ok" for s in self.sections)


# --------------------------------------------------------------------------------------
# inputs


@dataclass
class _Input:
    name: str
    image: np.ndarray            # float64 (H, W, 3) in [0, 1], resized to the work size
    source: str                  # where it came from, for captions
    depth: np.ndarray | None = None   # metres, same (H, W); None = no real depth
    depth_note: str = ""
    camera: tuple[float, float, float, float] | None = None  # (fx, fy, cx, cy), pixels
    bundled: bool = False             # a bundled image (the clear scene is known)
    synthetic_depth: bool = False     # depth made up by the report (a ramp)

    @property
    def pixel_angle(self) -> float:
        """Radians per pixel: 1/f_x of the camera, else a 50° horizontal field of view.

        The APSF is a function of angle; a small image of a scene has large pixels. (The
        library's default, 1 mrad, suits full-size photographs.)
        """
        if self.camera is not None:
            return 1.0 / float(self.camera[0])
        return FIELD_OF_VIEW / self.image.shape[1]


def _at(med: Any, inp: _Input) -> Any:
    """The medium with the input's pixel angle unless the medium fixes its own."""
    if getattr(med, "pixel_angle", 0.0) is None and hasattr(med, "replace"):
        return med.replace(pixel_angle=inp.pixel_angle)
    return med


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_-]+", "-", text).strip("-").lower()
    return s or "image"


def _as_rgb_float(image: Any, name: str) -> np.ndarray:
    from ._validate import as_float_image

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


def _fit(image: np.ndarray, size: int, depth: np.ndarray | None = None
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


def _expand(paths: Iterable[Any]) -> Iterable[tuple[str, Any]]:
    """Yield ``(label, path-or-array)``; folders give their (non-hidden) files, sorted."""
    for k, item in enumerate(paths):
        if isinstance(item, np.ndarray):
            yield f"array{k}", item
            continue
        p = Path(item)
        if p.is_dir() and p.suffix.lower() not in _image_suffixes():
            entries = sorted(q for q in p.iterdir() if not q.name.startswith("."))
            files = [q for q in entries
                     if q.is_file() or q.suffix.lower() in _image_suffixes()]
            if not files:
                yield str(p), VeilError(f"{p}: folder holds no files")
            for q in files:
                yield str(q), q
        else:
            yield str(p), p


def _image_suffixes() -> tuple[str, ...]:
    from .io import IMAGE_SUFFIXES

    return IMAGE_SUFFIXES


def _read_inputs(images: Any, size: int
                 ) -> tuple[list[_Input], list[tuple[str, str]]]:
    from .io import read_image

    good: list[_Input] = []
    failed: list[tuple[str, str]] = []
    names: set[str] = set()

    def unique(stem: str) -> str:
        base = _slug(stem)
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
        items = list(_expand(images))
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
                if p.is_file() and suffix not in _image_suffixes():
                    raise VeilError(f"{p}: not an image file (suffix {suffix or 'none'!r}; "
                                    f"accepted: {', '.join(_image_suffixes())})")
                arr = read_image(p)
                source, stem = p.name, (label if named else p.stem)
            rgb = _as_rgb_float(arr, label)
            rgb, _ = _fit(rgb, size)
            good.append(_Input(unique(stem), rgb, source))
        except VeilError as exc:
            msg = str(exc)
            failed.append((label, msg if msg.startswith(label) else f"{label}: {msg}"))
    return good, failed


def _default_inputs(size: int, quick: bool) -> tuple[list[_Input], list[str]]:
    """The bundled images: the motorcycle with its real depth, and a few scikit-image
    images with a synthetic depth ramp. Returns the inputs and notes."""
    notes: list[str] = []
    out: list[_Input] = []
    try:
        from . import data as vdata

        img, depth = vdata.motorcycle(fill_invalid=True)
        rgb0 = _as_rgb_float(img, "motorcycle")
        rgb, depth_fit = _fit(rgb0, size, np.asarray(depth, float))
        cam = None
        if hasattr(vdata, "MOTORCYCLE_CAMERA"):
            # intrinsics scale with the image (pixel centres: c' = (c + 0.5) s - 0.5)
            sy, sx = rgb.shape[0] / rgb0.shape[0], rgb.shape[1] / rgb0.shape[1]
            fx, fy, cx, cy = tuple(vdata.MOTORCYCLE_CAMERA)
            cam = (fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
        out.append(_Input("motorcycle", rgb, "skimage.data.stereo_motorcycle() "
                          "(Middlebury 2014)", depth_fit,
                          "real depth from the Middlebury disparity (2.1–5.0 m; the 7 % "
                          "of pixels without disparity take their nearest valid depth)",
                          cam, True))
        wanted = ["coffee"] if quick else ["astronaut", "coffee"]
        bundled = vdata.images(wanted)
    except (ImportError, AttributeError) as exc:
        notes.append(f"veil.data is not available ({exc}); using scikit-image directly, "
                     "without the motorcycle's depth")
        import skimage.data as sd

        bundled = {"astronaut": sd.astronaut(), "coffee": sd.coffee()}
        wanted = ["coffee"] if quick else ["astronaut", "coffee"]
    for name in wanted:
        if name in bundled:
            rgb, _ = _fit(_as_rgb_float(bundled[name], name), size)
            out.append(_Input(name, rgb, f"skimage.data.{name}()", bundled=True))
    return out, notes


def _add_synthetic_depth(inputs: list[_Input]) -> None:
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


# --------------------------------------------------------------------------------------
# the writing context


class _Ctx:
    """Where a section writes its files, and the helpers it uses to do so."""

    def __init__(self, out: Path, quick: bool, progress: bool, inputs: list[_Input]):
        self.out = out
        self.assets = out / "assets"
        self.quick = quick
        self.progress = progress
        self.inputs = inputs
        self.summary: dict[str, Any] = {}
        self.partial: list[str] = []      # sub-sections of the current section not shown
        self.sub_failed = False
        self._written: set[str] = set()
        self.input_src: dict[str, str] = {}

    # -- files -------------------------------------------------------------------------
    def _path(self, name: str) -> Path:
        if name in self._written:
            raise RuntimeError(f"report asset {name} written twice")
        self._written.add(name)
        return self.assets / name

    def rel(self, path: Path) -> str:
        return path.relative_to(self.out).as_posix()

    def save_png(self, name: str, image: np.ndarray) -> str:
        """Write an image panel (float in [0, 1] or uint8) and return its relative URL."""
        from .io import write_image

        arr = np.asarray(image)
        if arr.dtype != np.uint8:
            arr = np.clip(np.rint(np.nan_to_num(arr, nan=0.0) * 255.0), 0, 255)
            arr = arr.astype(np.uint8)
        path = write_image(self._path(name), arr, overwrite=True)
        return self.rel(path)

    def save_figure(self, name: str, fig: Any) -> str:
        from .io import atomic_write

        path = atomic_write(self._path(name),
                            lambda tmp: fig.savefig(tmp, format="png", dpi=100),
                            overwrite=True)
        return self.rel(path)

    def save_text(self, name: str, text: str) -> str:
        from .io import atomic_write

        def writer(tmp: str) -> None:
            Path(tmp).write_text(text, encoding="utf-8")

        return self.rel(atomic_write(self._path(name), writer, overwrite=True))

    def save_csv(self, name: str, rows: Sequence[Mapping[str, Any]]) -> str:
        buf = io.StringIO()
        if rows:
            keys: list[str] = []
            for r in rows:
                keys += [k for k in r if k not in keys]
            w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
        return self.save_text(name, buf.getvalue())

    def bar(self, items: Iterable[Any], desc: str, total: int | None = None) -> Iterable[Any]:
        from tqdm.auto import tqdm

        return tqdm(items, desc=f"  {desc}", total=total, disable=not self.progress,
                    file=sys.stderr, leave=False, dynamic_ncols=True)


def _figure(width: float = 7.0, height: float = 4.0) -> Any:
    """A matplotlib Figure on the Agg canvas, without touching pyplot's global state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _need(module: str, *names: str) -> Any:
    """Import ``veil.<module>`` and check it has ``names``; else :class:`_Unavailable`."""
    full = f"veil.{module}"
    try:
        mod = importlib.import_module(full)
    except ImportError as exc:  # ModuleNotFoundError included
        if exc.name and (exc.name == full or full.startswith(exc.name + ".")):
            raise _Unavailable(f"{full} is not available yet") from None
        raise _Unavailable(f"{full} could not be imported ({exc})") from None
    missing = [n for n in names if not hasattr(mod, n)]
    if missing:
        raise _Unavailable(f"{full} has no {', '.join(missing)} yet")
    return mod


# --------------------------------------------------------------------------------------
# HTML helpers (plain strings, everything user-provided goes through html.escape)


def h(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _fmt(value: Any, digits: int = 4) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not np.isfinite(v):
            return "—" if np.isnan(v) else ("∞" if v > 0 else "−∞")
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 10 ** (-digits + 1)):
            return f"{v:.{digits - 1}e}"
        return f"{v:.{digits}g}"
    if value is None:
        return "—"
    return str(value)


def _table(rows: Sequence[Mapping[str, Any]], caption: str = "",
           columns: Sequence[str] | None = None, cls: str = "") -> str:
    if not rows:
        return f'<p class="empty">{h(caption)}: no rows</p>'
    cols = list(columns or rows[0].keys())
    head = "".join(f"<th>{h(c)}</th>" for c in cols)

    def cell(v: Any) -> str:
        # text left-aligned, numbers right-aligned (tabular figures)
        num = isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
        return f"<td>{h(_fmt(v))}</td>" if num or v is None else \
            f'<td class="t">{h(_fmt(v))}</td>'

    body = "\n".join("<tr>" + "".join(cell(r.get(c)) for c in cols) + "</tr>" for r in rows)
    cap = f"<caption>{h(caption)}</caption>" if caption else ""
    klass = f' class="{h(cls)}"' if cls else ""
    return (f'<div class="tablewrap"><table{klass}>{cap}<thead><tr>{head}</tr></thead>'
            f"<tbody>\n{body}\n</tbody></table></div>")


def _img(src: str, alt: str, caption: str = "", width: int | None = None) -> str:
    """A figure; ``caption`` is HTML (escape what comes from users before passing it)."""
    w = f' style="max-width:{width}px"' if width else ""
    cap = f"<figcaption>{caption}</figcaption>" if caption else ""
    return (f'<figure class="fig"{w}><img src="{h(src)}" alt="{h(alt)}" loading="eager">'
            f"{cap}</figure>")


def _panel(src: str, alt: str, caption: str = "") -> str:
    """An image panel shown at a common width (small quick-mode images are enlarged)."""
    cap = f"<figcaption>{caption}</figcaption>" if caption else ""
    return (f'<figure class="panel"><img src="{h(src)}" alt="{h(alt)}" loading="eager">'
            f"{cap}</figure>")


def _link(src: str, text: str) -> str:
    return f'<a href="{h(src)}">{h(text)}</a>'


def _note(text: str, cls: str = "note") -> str:
    return f'<p class="{cls}">{text}</p>'


# --------------------------------------------------------------------------------------
# sections: each takes the context and returns its HTML body


def _section_inputs(ctx: _Ctx) -> str:
    parts = []
    for inp in ctx.inputs:
        src = ctx.input_src[inp.name]
        h_, w_ = inp.image.shape[:2]
        cap = f"<b>{h(inp.name)}</b> — {h(inp.source)}; processed at {w_}×{h_} px"
        if inp.depth is not None:
            cap += f"; {h(inp.depth_note)}"
        parts.append(_panel(src, inp.name, cap))
    gallery = f'<div class="grid">{"".join(parts)}</div>'
    depth = [inp for inp in ctx.inputs if inp.depth is not None and not inp.synthetic_depth]
    figs = ""
    if depth:
        fig = _figure(3.2 * len(depth), 2.8)
        axes = fig.subplots(1, len(depth), squeeze=False)[0]
        for ax, inp in zip(axes, depth):
            d = np.asarray(inp.depth, float)
            d = np.where(np.isfinite(d), d, np.nan)
            im = ax.imshow(d, cmap="viridis")
            ax.set_title(inp.name, fontsize=9)
            ax.set_xlabel("column (px)")
            ax.set_ylabel("row (px)")
            fig.colorbar(im, ax=ax, label="depth (m)", shrink=0.85)
        figs = _img(ctx.save_figure("depth_maps.png", fig), "depth maps",
                    "Depth maps used by the depth-aware media (metres; blank = invalid "
                    "disparity).")
    return gallery + figs


def _section_descriptors(ctx: _Ctx) -> str:
    mod = _need("_demo_table", "descriptor_table")
    size = 64 if ctx.quick else 128
    rows = list(mod.descriptor_table(size=size))
    csv_ = ctx.save_csv("descriptor_table.csv", rows)
    copies = list(dict.fromkeys(r["copy"] for r in rows))
    table = []
    for lab in dict.fromkeys(r["descriptor"] for r in rows):
        cells = {r["copy"]: r for r in rows if r["descriptor"] == lab}
        row: dict[str, Any] = {"descriptor": lab,
                               f"value on {copies[0]}": cells[copies[0]]["value"]}
        for c in copies[1:]:
            unit = " (rad)" if cells[c]["measure"] == "rad" else ""
            row[f"{c}{unit}"] = cells[c]["deviation"]
        table.append(row)
    ctx.summary["descriptors"] = rows
    return (_table(table, f"The four thesis descriptors on scikit-image's camera ({size} px "
                   f"in a {2 * size} px zero canvas) and on degraded copies: the value on the "
                   "original, then the relative deviation (circular distance in radians for "
                   "arg Z) of each copy")
            + _note("The table printed by <code>veil demo</code>. k is not translation "
                    "invariant (it is taken about the image origin); k, P and B are only "
                    "approximately blur invariant; of the four, only Z is rotation invariant. "
                    + _link(csv_, "data (CSV)")))


def _section_apsf(ctx: _Ctx) -> str:
    apsf = _need("apsf", "nn_apsf", "ggd_apsf", "calibrated_apsf", "monte_carlo",
                 "bin_average", "profile_l1")
    cases = [(1.5, 0.8), (4.0, 0.9)] if ctx.quick else [(1.5, 0.8), (2.0, 0.9),
                                                         (4.0, 0.85)]
    photons = 10_000 if ctx.quick else 50_000
    cone = float(getattr(apsf, "GLOW_CONE", None) or np.radians(40.0))
    models: dict[str, Callable[[np.ndarray, float, float], np.ndarray]] = {
        "Narasimhan–Nayar series": apsf.nn_apsf,
        "thesis GGD (p = kT, σ = (1−q)/q, radians)": apsf.ggd_apsf,
        "calibrated GGD": apsf.calibrated_apsf,
    }
    plotter: Callable[..., Any] | None
    try:
        from .plot import apsf_profiles as plotter
    except ImportError:
        plotter = None
    fig = _figure(4.2 * len(cases), 3.8)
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
        deg = np.degrees(mc.theta[m])
        if plotter is not None:   # the library's own figure (unit energy within 40°)
            plotter(T, q, ax=ax, oracle=mc, within=cone)
        else:
            ax.errorbar(deg, ref, yerr=err, fmt="o", ms=3, color="k", capsize=2,
                        label=f"Monte Carlo oracle ({photons:,} photons)")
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
            try:
                binned = apsf.bin_average(lambda t, fn=fn, T=T, q=q: fn(t, T, q), edges)
                curve = np.asarray(fn(fine, T, q), float)
            except VeilError as exc:   # e.g. the series refuses T <= 1
                fid.append({"T": T, "q": q, "model": label, "note": str(exc)})
                continue
            scale = energy / float(np.sum(binned * omega))  # compare shapes at equal energy
            own = label.startswith("calibrated")
            if plotter is None:
                ax.semilogy(np.degrees(fine), curve * (1.0 if own else scale), label=label)
            row = {"T": T, "q": q, "model": label,
                   "L1 vs oracle": apsf.profile_l1(binned, ref, omega)}
            hf = getattr(apsf, "half_energy_angle", None)
            if hf is not None:
                row["half-energy angle (°)"] = float(np.degrees(
                    hf(lambda t, fn=fn, T=T, q=q: fn(t, T, q), cone)))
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
        if plotter is None:
            ax.set_title(f"T = {T:g}, q = {q:g}", fontsize=10)
            ax.set_xlabel("angle from the source θ (degrees)")
            ax.set_ylabel("scattered radiance (sr⁻¹, rel. to clear-air irradiance)")
            lo = max(float(np.min(ref[ref > 0])) * 0.3, 1e-6) if np.any(ref > 0) else 1e-6
            ax.set_ylim(bottom=lo)
    if plotter is None:
        axes[0].legend(fontsize=7, loc="upper right")
    src = ctx.save_figure("apsf_profiles.png", fig)
    csv_ = ctx.save_csv("apsf_profiles.csv", rows)
    csv_f = ctx.save_csv("apsf_fidelity.csv", fid)
    ctx.summary["apsf"] = fid
    cols = ["T", "q", "model", "L1 vs oracle", "oracle noise floor (L1)",
            "half-energy angle (°)",
            "scattered fraction in 40°", "e^-T", "seconds", "note"]
    cols = [c for c in cols if any(c in r for r in fid)]
    how = ("every profile normalized to unit energy within 40° "
           "(<code>veil.plot.apsf_profiles</code>)" if plotter is not None else
           "the series and the thesis GGD scaled to the oracle's energy within 40°, the "
           "calibrated GGD in its own absolute units")
    return (_img(src, "APSF profiles",
                 "Angular profile of the scattered light of a point source (the APSF) "
                 "within 40°: the photon Monte Carlo oracle (points, 1σ error bars) against "
                 "the Narasimhan–Nayar series, the thesis's GGD rule and the calibrated GGD; "
                 f"{how}, so that shapes compare. The unscattered light (e<sup>−T</sup>, a "
                 "delta at θ = 0) is not drawn.")
            + _table(fid, "Fidelity against the oracle within 40°: normalized L1 distance "
                     "of the binned profiles (veil.apsf.profile_l1; 0 = identical, 2 = "
                     "disjoint). Distances near the oracle's noise floor (the L1 its own "
                     f"error bars imply at {photons:,} photons) are not resolved", cols)
            + _note(_link(csv_, "profiles (CSV)") + " · " + _link(csv_f, "fidelity (CSV)")))


# APSF kernels are symmetric about both axes, so the DCT path of veil.simulate is exact
# (reflect borders); naming it skips the per-call method choice (symmetry and rank tests).
_DCT = "dct"

#: Median scene distance (m) at which the atmospheric presets are shown (see _scene_depth).
ATMOSPHERE_DISTANCE = 100.0


def _scene_depth(inp: _Input, med: Any) -> tuple[np.ndarray, str]:
    """The depth a medium is shown at, and a caption.

    Water, misty glass and the lens are shown at the image's own depth. The atmosphere's
    extinction is of the order of 1e-3 to 1e-2 per metre, invisible over the 2–5 m of the
    motorcycle scene: atmospheric presets are shown with the depth scaled so that the
    median finite depth is :data:`ATMOSPHERE_DISTANCE` (the same scene, farther away).
    """
    d = np.asarray(inp.depth, float)
    if getattr(med, "kind", "") != "atmosphere":
        return d, "own depth"
    finite = d[np.isfinite(d)]
    med_d = float(np.median(finite)) if finite.size else 1.0
    k = ATMOSPHERE_DISTANCE / med_d
    return d * k, f"depth ×{k:.3g} (median {ATMOSPHERE_DISTANCE:g} m)"


def _distinct_presets(media: Any) -> list[tuple[str, Any, list[str]]]:
    """(name, medium, aliases) for the presets, aliases (same parameters) merged."""
    import dataclasses

    seen: dict[tuple, int] = {}
    out: list[tuple[str, Any, list[str]]] = []
    for name, med in media.PRESETS.items():
        try:
            key = tuple((f.name, repr(getattr(med, f.name))) for f in dataclasses.fields(med)
                        if f.name != "name")
        except TypeError:
            key = (name,)
        if key in seen:
            out[seen[key]][2].append(name)
            continue
        seen[key] = len(out)
        out.append((name, med, []))
    return out


def _medium_row(name: str, med: Any, aliases: Sequence[str]) -> dict[str, Any]:
    def trip(v: Any) -> str:
        if v is None:
            return "—"
        return " / ".join(_fmt(float(x), 3) for x in v)

    beta = getattr(med, "beta", None)
    row: dict[str, Any] = {"preset": name, "kind": getattr(med, "kind", ""),
                           "β R/G/B (1/m)": trip(beta),
                           "β backscatter (1/m)": trip(getattr(med, "beta_backscatter", None)),
                           "T (layer)": trip(getattr(med, "thickness", None)),
                           "q": getattr(med, "q", None),
                           "ambient R/G/B": trip(getattr(med, "ambient", None)),
                           "illumination": trip(getattr(med, "illumination", None))}
    if getattr(med, "kind", "") == "atmosphere" and beta:
        g = float(beta[len(beta) // 2])
        row["visibility (m, ε=0.02)"] = 3.912 / g if g > 0 else float("inf")
    row["aliases"] = ", ".join(aliases) or "—"
    return row


def _section_media(ctx: _Ctx) -> str:
    media = _need("media", "PRESETS")
    sim = _need("simulate", "medium")
    presets = _distinct_presets(media)
    layers = 4 if ctx.quick else 8
    rows = [_medium_row(n, m, a) for n, m, a in presets]
    csv_p = ctx.save_csv("media_presets.csv", rows)
    parts = [_table(rows, "The media presets (veil.media.PRESETS; aliases with identical "
                    "parameters merged)")]
    metrics = []
    jobs = [(inp, p) for inp in ctx.inputs for p in presets]
    panels: dict[str, list[str]] = {inp.name: [_panel(ctx.input_src[inp.name], "clear",
                                                      "clear")] for inp in ctx.inputs}
    for inp, (name, med, _) in ctx.bar(jobs, "media gallery", total=len(jobs)):
        depth, how = _scene_depth(inp, med)
        out = _to_unit(sim.medium(inp.image, _at(med, inp), depth, layers=layers,
                                  camera=inp.camera))
        src = ctx.save_png(f"medium_{inp.name}_{_slug(name)}.png", out)
        panels[inp.name].append(_panel(src, f"{inp.name} {name}",
                                       f"<b>{h(name)}</b> — {h(how)}"))
        metrics.append({"image": inp.name, "preset": name, "depth": how,
                        "mean_rgb": " / ".join(f"{v:.3f}" for v in out.mean(axis=(0, 1))),
                        **_metrics(inp.image, out)})
    for inp in ctx.inputs:
        parts.append(f"<h3>{h(inp.name)}</h3><p class=\"note\">{h(inp.depth_note)}</p>"
                     f'<div class="grid">{"".join(panels[inp.name])}</div>')
    csv_m = ctx.save_csv("media_gallery.csv", metrics)
    ctx.summary["media"] = {"presets": [n for n, _, _ in presets], "layers": layers}
    parts.append(_note(
        f"<code>veil.simulate.medium(image, medium, depth, layers={layers})</code>: per "
        "channel, the direct signal attenuated by exp(−βℓ), the veiling light "
        "L(1 − exp(−β<sup>B</sup>ℓ)) and the multiple-scattered glow of the APSF, with "
        "depth layers for the depth-varying kernel (SPEC §5). Atmospheric presets are "
        f"shown with the scene placed farther away (median depth {ATMOSPHERE_DISTANCE:g} m; "
        "their extinction is invisible over a few metres); water, misty glass and the "
        "lens at the image's own depth. "
        + _link(csv_p, "presets (CSV)") + " · "
        + _link(csv_m, "PSNR / SSIM of each rendering against the clear image (CSV)")))
    return "".join(parts)


def _sub(ctx: _Ctx, title: str, fn: Callable[[], str]) -> str:
    """A sub-section: rendered, or a visible note if what it needs is missing or fails.

    The section stays "ok" when at least one sub-section renders; the others are recorded
    in ``ctx.partial`` (the section's status becomes "partial" and a warning is issued).
    """
    head = f"<h3>{h(title)}</h3>" if title else ""
    try:
        return head + fn()
    except _Unavailable as exc:
        ctx.partial.append(f"{title}: {exc}")
        return head + _note(f"section unavailable: {h(exc)}", "unavailable")
    except Exception as exc:
        where = traceback.extract_tb(exc.__traceback__)[-1]
        reason = f"{type(exc).__name__}: {exc}"
        ctx.partial.append(f"{title}: failed with {reason}")
        ctx.sub_failed = True
        return head + _note(f"section unavailable: it failed with {h(reason)} "
                            f"({h(Path(where.filename).name)}:{where.lineno})", "failed")


def _metrics(ref: np.ndarray, img: np.ndarray) -> dict[str, float]:
    """PSNR (dB) and SSIM against the ground truth, images in [0, 1]."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    ref = np.asarray(ref, float)
    img = np.clip(np.asarray(img, float), 0.0, 1.0)
    kw: dict[str, Any] = {"data_range": 1.0}
    if ref.ndim == 3:
        kw["channel_axis"] = -1
    win = min(7, *[d if d % 2 else d - 1 for d in ref.shape[:2]])
    return {"psnr_db": float(peak_signal_noise_ratio(ref, img, data_range=1.0)),
            "ssim": float(structural_similarity(ref, img, win_size=win, **kw))}


def _to_unit(img: Any) -> np.ndarray:
    from ._validate import as_float_image

    return np.clip(as_float_image(img, "image"), 0.0, 1.0)


def _section_weather(ctx: _Ctx) -> str:
    apsf = _need("apsf", "WEATHER")
    sim = _need("simulate", "weather", "glow")
    inp = ctx.inputs[0]
    pa = inp.pixel_angle
    names = [n for n in (("fog", "rain") if ctx.quick else ("haze", "mist", "fog", "rain"))
             if n in apsf.WEATHER]
    Ts = (3.0,) if ctx.quick else (1.5, 3.0, 5.0)
    parts = []

    def gallery() -> str:
        panels = [_panel(ctx.input_src[inp.name], "clear", "clear")]
        rows = []
        jobs = [(n, T) for n in names for T in Ts]
        for n, T in ctx.bar(jobs, "weather"):
            q = float(apsf.WEATHER[n].q)
            out = _to_unit(sim.weather(inp.image, T, q, pixel_angle=pa, method=_DCT))
            src = ctx.save_png(f"weather_{inp.name}_{n}_T{T:g}.png", out)
            panels.append(_panel(src, f"{n} T={T:g}",
                                 f"{h(n)}: T = {T:g}, q = {q:g}"))
            rows.append({"image": inp.name, "weather": n, "T": T, "q": q,
                         **_metrics(inp.image, out)})
        csv_ = ctx.save_csv("weather.csv", rows)
        ctx.summary["weather"] = rows
        return (f'<div class="grid">{"".join(panels)}</div>'
                + _note("<code>veil.simulate.weather(image, T, q)</code>: the "
                        "energy-conserving image-formation kernel (direct part "
                        "e<sup>−T</sup> as a delta, scattered part as the calibrated "
                        "glow), no airlight — the thesis's night-vision setting. q is the "
                        "weather class's typical Henyey–Greenstein parameter. "
                        "Default pixel angle of <code>veil.apsf</code>. "
                        + _link(csv_, "PSNR / SSIM against the clear image (CSV)")))

    def kernels() -> str:
        k_fn = getattr(sim, "weather_kernel", None)
        if k_fn is None:
            raise _Unavailable("veil.simulate has no weather_kernel yet")
        fig = _figure(7.0, 3.4)
        ax = fig.subplots()
        rows = []
        for n in names:
            q = float(apsf.WEATHER[n].q)
            for T in dict.fromkeys((Ts[0], Ts[-1])):
                k = np.asarray(k_fn(T, q, include_direct=False, pixel_angle=pa), float)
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
        return _img(src, "glow kernels",
                    "Central row of the glow (scattered-light) kernel, each summing to 1 "
                    "over the image plane, for each weather class at the smallest and "
                    "largest T shown. " + _link(csv_, "data (CSV)"))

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
        panels = [_panel(ctx.save_png(f"night_{inp.name}_clear.png", base), "night",
                         "night scene, clear air (three point lamps)")]
        cases = [("fog", 2.0)] if ctx.quick else [("haze", 1.2), ("mist", 1.5), ("fog", 2.0)]
        for n, T in [c for c in cases if c[0] in apsf.WEATHER]:
            q = float(apsf.WEATHER[n].q)
            out = _to_unit(sim.glow(base, T, q, lights=lamps, pixel_angle=pa, method=_DCT))
            src = ctx.save_png(f"night_{inp.name}_{n}.png", out)
            panels.append(_panel(src, f"glow {n}", f"{h(n)}: T = {T:g}, q = {q:g}"))
        return (f'<div class="grid">{"".join(panels)}</div>'
                + _note("<code>veil.simulate.glow(image, T, q, lights=…)</code>: only the "
                        "lamps are spread (their energy is conserved), the dark scene is left "
                        f"as it is. Each lamp has {intensity:g}× the value of a white pixel "
                        "(shown clipped at white)."))

    parts.append(_sub(ctx, "Weather on a clear image", gallery))
    parts.append(_sub(ctx, "Glow kernels", kernels))
    parts.append(_sub(ctx, "Night glow around lamps", night))
    if len(ctx.partial) == len(parts):
        raise _Unavailable("; ".join(ctx.partial))
    return "".join(parts)


def _noisy(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img + sigma * rng.standard_normal(img.shape), 0.0, 1.0)


def _section_restoration(ctx: _Ctx) -> str:
    sigma = 0.005   # sensor noise added to every degraded image (σ, image units)

    def deconvolution() -> str:
        sim = _need("simulate", "weather")
        rest = _need("restore", "unweather")
        inp = ctx.inputs[0]
        pa = inp.pixel_angle
        cases = [(1.5, 0.85)] if ctx.quick else [(1.5, 0.85), (3.0, 0.9)]
        rows, panels = [], []
        for T, q in ctx.bar(cases, "deconvolution"):
            g = _noisy(_to_unit(sim.weather(inp.image, T, q, pixel_angle=pa, method=_DCT)),
                       sigma, 1)
            outs = {"degraded": g,
                    "Wiener": _to_unit(rest.unweather(g, T, q, method="wiener", pixel_angle=pa)),
                    "Richardson–Lucy": _to_unit(rest.unweather(
                        g, T, q, method="richardson_lucy", pixel_angle=pa,
                        iterations=10 if ctx.quick else 25))}
            for label, img in outs.items():
                src = ctx.save_png(f"deconv_{inp.name}_T{T:g}_{_slug(label)}.png", img)
                m = _metrics(inp.image, img)
                panels.append(_panel(src, label, f"{h(label)}, T = {T:g}, q = {q:g}: "
                                     f"{m['psnr_db']:.2f} dB, SSIM {m['ssim']:.3f}"))
                rows.append({"image": inp.name, "T": T, "q": q, "result": label, **m})
        csv_ = ctx.save_csv("restoration_deconvolution.csv", rows)
        ctx.summary["deconvolution"] = rows
        return (_table(rows, "Deconvolution with the known APSF: PSNR (dB) and SSIM "
                       "against the clear image")
                + f'<div class="grid">{"".join(panels)}</div>'
                + _note(f"<code>veil.restore.unweather(g, T, q)</code> on "
                        f"<code>veil.simulate.weather(f, T, q)</code> plus Gaussian noise "
                        f"σ = {sigma:g}. " + _link(csv_, "data (CSV)")))

    def media_restoration() -> str:
        media = _need("media", "preset")
        sim = _need("simulate", "medium")
        rest = _need("restore", "medium", "dark_channel")
        # moderate media (optical thickness about 1 over the scene): dense fog leaves
        # nothing to restore but noise
        choices = {"fog (V = 300 m)": ("fog", {"visibility": 300.0}),
                   "underwater (Jerlov II)": ("underwater", {})}
        names = list(choices) if not ctx.quick else list(choices)[:1]
        rows, blocks = [], []
        jobs = [(inp, n) for inp in ctx.inputs for n in names if inp.depth is not None]
        if ctx.quick:
            jobs = jobs[:1]
        for inp, n in ctx.bar(jobs, "restoration"):
            key, kw = choices[n]
            med = _at(media.preset(key, **kw), inp)
            depth, how = _scene_depth(inp, med)
            g = _noisy(_to_unit(sim.medium(inp.image, med, depth, camera=inp.camera)),
                       sigma, 2)
            outs: dict[str, np.ndarray] = {"degraded": g}
            known = rest.medium(g, med, depth, camera=inp.camera)
            outs["veil, known medium + depth"] = _to_unit(getattr(known, "image", known))
            try:
                blind = rest.medium(g)
                outs["veil, blind"] = _to_unit(getattr(blind, "image", blind))
            except (TypeError, VeilError) as exc:
                ctx.summary.setdefault("notes", []).append(
                    f"restore.medium without a medium: {exc}")
            dcp = rest.dark_channel(g)
            outs["dark channel prior"] = _to_unit(getattr(dcp, "image", dcp[0]
                                                          if isinstance(dcp, tuple) else dcp))
            panels = []
            for label, img in outs.items():
                src = ctx.save_png(f"restore_{inp.name}_{_slug(n)}_{_slug(label)}.png", img)
                m = _metrics(inp.image, img)
                panels.append(_panel(src, label, f"{h(label)}: {m['psnr_db']:.2f} dB, "
                                     f"SSIM {m['ssim']:.3f}"))
                rows.append({"image": inp.name, "medium": n, "depth": how, "result": label,
                             **m})
            blocks.append(f"<p><b>{h(inp.name)}</b> in <b>{h(n)}</b> ({h(how)})</p>"
                          f'<div class="grid">{"".join(panels)}</div>')
        csv_ = ctx.save_csv("restoration_media.csv", rows)
        ctx.summary["media_restoration"] = rows
        return (_table(rows, "Media restoration against the dark channel prior: PSNR (dB) "
                       "and SSIM against the clear image")
                + "".join(blocks)
                + _note("<code>veil.restore.medium</code> (with the true medium and depth, "
                        "and blind) beside <code>veil.restore.dark_channel</code> (He, Sun & "
                        "Tang), on <code>veil.simulate.medium</code> renderings plus noise "
                        f"σ = {sigma:g}. The clear image is the ground truth. "
                        + _link(csv_, "data (CSV)")))

    def as_given() -> str:
        rest = _need("restore", "dark_channel")
        user = [inp for inp in ctx.inputs if not inp.bundled]
        if not user:
            return _note("Only bundled images in this report: see above for restorations "
                         "with ground truth.")
        blind = getattr(rest, "medium", None)
        panels = []
        for inp in ctx.bar(user, "as given"):
            panels.append(_panel(ctx.input_src[inp.name], inp.name, f"{h(inp.name)}"))
            if blind is not None:
                r = blind(inp.image)
                img = _to_unit(getattr(r, "image", r))
                panels.append(_panel(ctx.save_png(f"asgiven_{inp.name}_veil.png", img),
                                     f"{inp.name} veil", "veil, blind"))
            dcp = rest.dark_channel(inp.image)
            img = _to_unit(getattr(dcp, "image", dcp[0] if isinstance(dcp, tuple) else dcp))
            panels.append(_panel(ctx.save_png(f"asgiven_{inp.name}_dcp.png", img),
                                 f"{inp.name} dark channel", "dark channel prior"))
        return (f'<div class="grid">{"".join(panels)}</div>'
                + _note("Your images as given, restored without knowing the medium: "
                        "<code>veil.restore.medium(image)</code> (transmission from the "
                        "prior, then the glow deconvolved) and the dark channel prior. No "
                        "ground truth: judge by eye; an image without haze is made "
                        "worse."))

    parts = [_sub(ctx, "Deconvolution of the APSF (thesis ch. 2)", deconvolution),
             _sub(ctx, "Media: veil against the dark channel prior (thesis ch. 3)",
                  media_restoration),
             _sub(ctx, "Your images, as given", as_given)]
    if len(ctx.partial) == len(parts):
        raise _Unavailable("; ".join(ctx.partial))
    return "".join(parts)


def _scalar_fields(obj: Any) -> dict[str, Any]:
    """The scalar fields of a (frozen) dataclass result, for a table row."""
    import dataclasses

    if dataclasses.is_dataclass(obj):
        items = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    else:
        items = dict(vars(obj))
    return {k: v for k, v in items.items()
            if isinstance(v, (int, float, str, bool, np.generic, type(None)))}


def _section_estimation(ctx: _Ctx) -> str:
    sim = _need("simulate", "weather")
    est = _need("estimate", "from_pair")
    inp = ctx.inputs[0]
    pa = inp.pixel_angle
    from .io import to_gray

    f = to_gray(inp.image)
    if max(f.shape) > 160:
        # the fit's cost grows with the pixel count: half size (and pixels twice the angle)
        from skimage.transform import resize

        f = resize(f, (f.shape[0] // 2, f.shape[1] // 2), anti_aliasing=True)
        pa = 2.0 * pa
    pairs = [((1.5, 0.8), (3.0, 0.8), "fourier")]
    if not ctx.quick:
        pairs += [((2.0, 0.9), (4.0, 0.9), "fourier"), ((2.0, 0.9), (4.0, 0.9), "mellin")]
    rows, shown = [], []
    for k, ((T1, q1), (T2, q2), method) in enumerate(ctx.bar(pairs, "estimation")):
        g1 = _noisy(_to_unit(sim.weather(f, T1, q1, pixel_angle=pa, method=_DCT)), 0.002,
                    10 + k)
        g2 = _noisy(_to_unit(sim.weather(f, T2, q2, pixel_angle=pa, method=_DCT)), 0.002,
                    20 + k)
        t0 = time.perf_counter()
        r = est.from_pair(g1, g2, pixel_angle=pa, method=method)
        dt = time.perf_counter() - t0
        row: dict[str, Any] = {"true T1": T1, "true q1": q1, "true T2": T2, "true q2": q2}
        fields = _scalar_fields(r)
        row.update({f"est {k_}": v for k_, v in fields.items()})
        row["seconds"] = dt
        rows.append(row)
        view: dict[str, Any] = {"method": fields.get("method", method),
                                "true (T1, q1; T2, q2)": f"{T1:g}, {q1:g}; {T2:g}, {q2:g}"}
        for p in ("T1", "q1", "T2", "q2"):
            v, se = fields.get(p), fields.get(f"{p}_se")
            view[f"estimated {p}"] = (_fmt(v) if se is None else f"{_fmt(v)} ± {_fmt(se, 2)}")
        view["determined"] = fields.get("determined")
        view["reason"] = fields.get("reason") or "—"
        view["seconds"] = dt
        shown.append(view)
    csv_ = ctx.save_csv("estimation.csv", rows)
    ctx.summary["estimation"] = rows
    html_ = _table(shown, f"Two-image estimation on {inp.name} (gray, {f.shape[1]}×"
                   f"{f.shape[0]} px): true and estimated weather parameters (± standard "
                   "error from the Jacobian)")
    keys = [("T1", "true T1"), ("T2", "true T2"), ("q1", "true q1"), ("q2", "true q2")]
    have = [(p, t) for p, t in keys if f"est {p}" in rows[0]]
    if have:
        fig = _figure(8.0, 3.4)
        axT, axq = fig.subplots(1, 2)
        rows_f = [r for r in rows if r.get("est method", "fourier") == "fourier"]
        for p, t in have:
            ax = axT if p.startswith("T") else axq
            rows = rows_f
            x = [r[t] for r in rows]
            y = [float(r[f"est {p}"]) if r[f"est {p}"] is not None else np.nan for r in rows]
            err = [r.get(f"est {p}_se") for r in rows]
            if all(e is not None and np.isfinite(float(e)) for e in err):
                ax.errorbar(x, y, yerr=[float(e) for e in err if e is not None], fmt="o",
                            label=p, capsize=3)
            else:
                ax.plot(x, y, "o", label=p)
        for ax, lab, lim in ((axT, "optical thickness T", (0, 6)),
                             (axq, "forward-scattering q", (0.6, 1.0))):
            ax.plot(lim, lim, "k--", lw=0.8, label="ideal")
            ax.set_xlabel(f"true {lab}")
            ax.set_ylabel(f"estimated {lab}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        html_ += _img(ctx.save_figure("estimation.png", fig), "estimation",
                      "Estimated against true parameters, Fourier method (dashed: perfect "
                      "estimate; error bars: 1 standard error).")
    html_ += _note("<code>veil.estimate.from_pair(g1, g2)</code> on two renderings of the "
                   "same scene, <code>veil.simulate.weather(f, T, q)</code> plus noise "
                   "σ = 0.002; the clear scene is never given to the estimator. "
                   + _link(csv_, "data (CSV)"))
    return html_


_DEG_ORDER = ("contrast", "translation", "scaling", "anisotropic_scaling", "stretching",
              "rotation", "gaussian_blur", "pillbox_blur", "noise", "combination")


def _section_invariance(ctx: _Ctx) -> str:
    exp = _need("experiments", "invariance_report", "bundled_images")
    # The quick configuration: few, small images, one degraded query per image and
    # strength. Enough to show which family stays put and which does not; coarse top-1.
    if ctx.quick:
        names, size, repeats = list(exp.DEFAULT_IMAGE_NAMES[:5]), 40, 1
    else:
        names, size, repeats = list(exp.DEFAULT_IMAGE_NAMES), 96, 2
    images = exp.bundled_images(names, size=size)
    df = exp.invariance_report(images, repeats=repeats, seed=0)
    records = df.to_dict("records")
    csv_ = ctx.save_csv("invariance_report.csv", records)
    ctx.summary["invariance"] = {
        "images": names, "size": size, "repeats": repeats, "rows": len(records),
        "mean_top1": {str(k): float(v) for k, v in df.groupby("family")["top1"].mean().items()}}
    fams = list(dict.fromkeys(df["family"]))
    degs = [d for d in _DEG_ORDER if d in set(df["degradation"])]
    degs += [d for d in dict.fromkeys(df["degradation"]) if d not in degs]

    def pivot(col: str, agg: str) -> list[dict[str, Any]]:
        rows = []
        for f in fams:
            sub = df[df["family"] == f]
            row: dict[str, Any] = {"family": f}
            for d in degs:
                vals = sub[sub["degradation"] == d].sort_values("strength")[col]
                if len(vals):
                    v = vals.mean() if agg == "mean" else vals.iloc[-1]
                    row[d] = bool(v) if vals.dtype == bool else float(v)
            rows.append(row)
        return rows

    top1 = pivot("top1", "mean")
    dev = pivot("median_rel_deviation", "last")
    html_ = _table(top1, "Top-1 retrieval accuracy, mean over the three strengths "
                   "(rows: descriptor family; columns: degradation)")
    html_ += _table(dev, "Median relative deviation of the features at the strongest "
                    "degradation (0 = unchanged)")
    if "exact" in df:
        html_ += _table(pivot("exact", "last"),
                        "Exactly invariant in the continuous domain (theory, SPEC §2)? "
                        "Measured deviations above are on the pixel grid")
    if "variance_ratio" in df:
        html_ += _table(pivot("variance_ratio", "mean"),
                        "Between/within-class variance ratio (thesis eqs. 1.34–1.35), mean "
                        "over strengths: larger separates the images better")

    # retrieval accuracy against the strength, one panel per degradation
    ncol = 5
    nrow = -(-len(degs) // ncol)
    fig = _figure(2.7 * ncol, 2.3 * nrow + 0.6)
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax, d in zip(axes, degs):
        sub = df[df["degradation"] == d]
        for f in fams:
            ff = sub[sub["family"] == f].sort_values("strength")
            ax.plot(ff["strength"], ff["top1"], marker="o", ms=3, label=f)
        ax.set_title(d.replace("_", " "), fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(_STRENGTH_UNITS.get(d, "strength"), fontsize=8)
        ax.set_ylabel("top-1 accuracy", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[len(degs):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(fams), fontsize=8)
    src = ctx.save_figure("retrieval_accuracy.png", fig)
    html_ += _img(src, "retrieval accuracy",
                  f"Top-1 retrieval accuracy of a degraded query against a database of "
                  f"{len(names)} bundled scikit-image images ({size} px, gray, embedded in "
                  f"a common zero canvas), {repeats} degraded quer"
                  f"{'y' if repeats == 1 else 'ies'} per image and strength: each step is "
                  f"1/{len(names) * repeats}. "
                  "<code>veil.experiments.invariance_report</code>.")
    reg = getattr(exp, "DEGRADATIONS", {})
    drows = [{"degradation": d,
              "strengths": ", ".join(f"{v:g}" for v in sorted(set(
                  df[df["degradation"] == d]["strength"]))),
              "what": getattr(reg.get(d), "description", "")} for d in degs]
    html_ += _table(drows, "Degradations and their strengths")
    html_ += _note(_link(csv_, "all records (CSV)") + " — columns as documented in "
                   "<code>veil.experiments.invariance_report</code>.")
    return html_ + _sub(ctx, "The thesis's tables, regenerated", lambda: _thesis_tables(ctx))


_THESIS_TABLES = (("thesis_table_1_1", "Table 1.1 — Mellin invariant k"),
                  ("thesis_table_1_4", "Table 1.4 — central-moment invariant P"),
                  ("thesis_table_1_5", "Table 1.5 — discrimination of P among foreign images"),
                  ("thesis_combined", "§1.5.3 — combined invariant B"),
                  ("thesis_complex", "§1.5.4 — complex-moment invariant Z (phases)"))


def _thesis_tables(ctx: _Ctx) -> str:
    exp = _need("experiments", *[n for n, _ in _THESIS_TABLES])
    size = 64 if ctx.quick else 128
    parts = []
    for fname, title in ctx.bar(_THESIS_TABLES, "thesis tables"):
        tab = getattr(exp, fname)(size=size)
        vals = tab.values.reset_index(names="feature")
        rows = vals.to_dict("records")
        summ = tab.summary.reset_index(names="feature").to_dict("records")
        csv_v = ctx.save_csv(f"{fname}_values.csv", rows)
        csv_s = ctx.save_csv(f"{fname}_summary.csv", summ)
        legend = "; ".join(f"{h(k)} {h(v)}" for k, v in tab.images.items())
        parts.append(f"<h3>{h(title)}</h3>"
                     + _table(rows, f"{tab.name}: feature values per image")
                     + _note("Images: " + legend + ".")
                     + _table(summ, "Per feature: spread within the moon's class, smallest "
                              "deviation of a foreign image, variance ratio, top-1")
                     + _note(_link(csv_v, "values (CSV)") + " · "
                             + _link(csv_s, "summary (CSV)")))
    return (_note(f"<code>veil.experiments.thesis_*</code> at {size} px: analogues of the "
                  "thesis's chapter-1 tables on scikit-image's moon (the class of interest) "
                  "and foreign images. The images differ from the thesis's, so the numbers "
                  "do; what compares is which descriptor stays put and which discriminates.")
            + "".join(parts))


#: x-axis labels of the degradation strengths in the retrieval plot.
_STRENGTH_UNITS = {
    "contrast": "contrast factor η", "translation": "shift (px)",
    "scaling": "scale factor r", "anisotropic_scaling": "scale factor r",
    "stretching": "stretch factor r", "rotation": "angle (rad)",
    "gaussian_blur": "σ (px)", "pillbox_blur": "radius (px)", "noise": "noise σ",
    "combination": "level",
}


#: The report's sections in page order: ``(key, title, function)``.
SECTIONS: tuple[tuple[str, str, Callable[[_Ctx], str]], ...] = (
    ("inputs", "Images", _section_inputs),
    ("apsf", "Atmospheric point spread function against the Monte Carlo oracle",
     _section_apsf),
    ("media", "Participating media on the images", _section_media),
    ("weather", "Weather and night glow (multiple-scattering APSF)", _section_weather),
    ("restoration", "Restoration beside the dark channel prior", _section_restoration),
    ("estimation", "Weather from two images", _section_estimation),
    ("descriptors", "Invariant descriptors", _section_descriptors),
    ("invariance", "Invariance report and retrieval", _section_invariance),
)


# --------------------------------------------------------------------------------------
# page


_CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;
color:#1d2125;background:#fafbfc}
header{background:#22313f;color:#fff;padding:18px 28px}
header h1{margin:0 0 4px;font-size:24px}header p{margin:0;opacity:.85}
nav{padding:10px 28px;background:#e8edf2;font-size:14px}
nav a{margin-right:14px;color:#22313f}
main{padding:8px 28px 40px;max-width:1400px}
section{background:#fff;border:1px solid #dde3e9;border-radius:6px;margin:18px 0;
padding:6px 18px 14px}
h2{font-size:19px;border-bottom:1px solid #e3e7eb;padding-bottom:4px}
h3{font-size:16px;margin:16px 0 6px}
.gallery{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}
figure.fig{margin:6px 0;display:inline-block;vertical-align:top}
figure.fig img{max-width:100%;height:auto;border:1px solid #ccd3da;display:block}
figure.panel{margin:0;width:200px;display:inline-block;vertical-align:top}
figure.panel img{width:200px;height:auto;border:1px solid #ccd3da;display:block}
figure.panel figcaption{font-size:12px}
.grid{display:flex;flex-wrap:wrap;gap:8px;margin:6px 0 14px}
figcaption{font-size:13px;color:#4a545e;margin-top:3px;max-width:720px}
.tablewrap{overflow-x:auto;margin:8px 0}
table{border-collapse:collapse;font-size:13px;font-variant-numeric:tabular-nums}
caption{text-align:left;font-weight:600;padding:4px 0;color:#33404c}
th,td{border:1px solid #d5dbe1;padding:3px 8px;text-align:right}
th{background:#eef2f6}td:first-child,th:first-child,td.t{text-align:left}
tbody tr:nth-child(even){background:#f7f9fb}
.unavailable{background:#fff4e0;border-left:4px solid #e0a030;padding:8px 12px}
.failed{background:#fdecea;border-left:4px solid #d9534f;padding:8px 12px}
.note{color:#4a545e;font-size:13px}
.problems li{font-family:ui-monospace,monospace;font-size:13px}
pre{background:#f3f5f7;padding:10px;overflow-x:auto;font-size:12px}
footer{padding:10px 28px;color:#6a747e;font-size:12px}
"""


def _page(ctx: _Ctx, sections: list[tuple[str, str, str, SectionResult]],
          failed: Sequence[tuple[str, str]], notes: Sequence[str], quick: bool) -> str:
    nav = "".join(f'<a href="#{key}">{h(title)}</a>' for key, title, _, _ in sections)
    body = []
    hl = _highlights(ctx.summary)
    if hl:
        items = "".join(f"<li>{x}</li>" for x in hl)
        body.append('<section id="highlights"><h2>Highlights of this run</h2>'
                    f"<ul>{items}</ul>" + _note("Measured in this run, at the sizes stated "
                                                 "in each section.") + "</section>")
    if failed or notes:
        items = "".join(f"<li>{h(msg)}</li>" for _, msg in failed)
        block = ""
        if failed:
            block += (f"<p>{len(failed)} input(s) could not be used; the report covers the "
                      f"others.</p><ul class=\"problems\">{items}</ul>")
        block += "".join(_note(h(n)) for n in notes)
        body.append(f'<section id="problems"><h2>Problems with the inputs</h2>{block}'
                    "</section>")
    for key, title, content, res in sections:
        body.append(f'<section id="{h(key)}"><h2>{h(title)}</h2>\n{content}\n'
                    f'<p class="note">section time: {res.seconds:.2f} s</p></section>')
    mode = "quick mode (small sizes)" if quick else "full mode"
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>veil report</title>
<link rel="icon" href="data:,">
<style>{_CSS}</style>
</head>
<body>
<header><h1>veil report</h1>
<p>Vision through participating media — the thesis's figures and tables regenerated by
veil {h(__version__)}; {h(mode)}; {len(ctx.inputs)} image(s); {h(stamp)}.</p></header>
<nav>{nav}<a href="report.json">report.json</a></nav>
<main>
{"".join(body)}
</main>
<footer>Static page: no script, no network; every figure and table has its data in
<code>assets/</code>. Python {h(platform.python_version())} on {h(platform.machine())}.
</footer>
</body>
</html>
"""


def _section_timings(ctx: _Ctx, results: Sequence[SectionResult], t_inputs: float,
                     total: float) -> str:
    rows = [{"stage": "reading inputs", "status": "ok", "seconds": round(t_inputs, 3)}]
    rows += [{"stage": r.title, "status": r.status, "seconds": round(r.seconds, 3)}
             for r in results]
    rows.append({"stage": "total (before writing the page)", "status": "",
                 "seconds": round(total, 3)})
    csv_ = ctx.save_csv("timings.csv", rows)
    fig = _figure(7.0, 0.35 * len(rows) + 1.0)
    ax = fig.subplots()
    names = [r["stage"] for r in rows[:-1]][::-1]
    secs = [r["seconds"] for r in rows[:-1]][::-1]
    ax.barh(names, secs, color="#4c78a8")
    ax.set_xlabel("wall-clock time (s)")
    ax.tick_params(axis="y", labelsize=8)
    src = ctx.save_figure("timings.png", fig)
    return (_table(rows, "Wall-clock time of each stage (this run, this machine)")
            + _img(src, "timings", "Time per stage of this run (seconds, wall clock; the "
                   "machine may have been shared).")
            + _note(_link(csv_, "data (CSV)")))


def _highlights(summary: Mapping[str, Any]) -> list[str]:
    """One sentence per headline result that this run measured (HTML)."""
    out: list[str] = []
    fid = summary.get("apsf") or []
    cal = [r for r in fid if r.get("model") == "calibrated GGD" and "L1 vs oracle" in r]
    nn = [r for r in fid if r.get("model", "").startswith("Narasimhan") and "L1 vs oracle" in r]
    if cal and nn:
        out.append("APSF: against the photon Monte Carlo oracle the calibrated GGD is at "
                   f"L1 {min(r['L1 vs oracle'] for r in cal):.2f}–"
                   f"{max(r['L1 vs oracle'] for r in cal):.2f}, the Narasimhan–Nayar series "
                   f"at {min(r['L1 vs oracle'] for r in nn):.2f}–"
                   f"{max(r['L1 vs oracle'] for r in nn):.2f} (0 = identical shapes).")
    dec = summary.get("deconvolution") or []
    deg = [r for r in dec if r["result"] == "degraded"]
    wie = [r for r in dec if r["result"] == "Wiener"]
    if deg and wie:
        gain = np.mean([w["psnr_db"] - d["psnr_db"] for d, w in zip(deg, wie)])
        out.append(f"Deconvolution with the known APSF (Wiener) gains {gain:.1f} dB PSNR on "
                   "average over the weathered image.")
    med = summary.get("media_restoration") or []
    if med:
        def mean(label: str) -> float:
            v = [r["psnr_db"] for r in med if r["result"] == label]
            return float(np.mean(v)) if v else float("nan")
        parts = [f"{lab} {mean(lab):.1f} dB" for lab in
                 ("degraded", "veil, known medium + depth", "veil, blind",
                  "dark channel prior") if np.isfinite(mean(lab))]
        out.append("Media restoration, mean PSNR against the clear images: "
                   + ", ".join(parts) + ".")
    est = [r for r in summary.get("estimation") or [] if r.get("est method") == "fourier"]
    if est and all(f"est {k}" in est[0] for k in ("T1", "T2")):
        ok = [r for r in est if r.get("est determined", True)]
        errs = [abs(float(r[f"est {k}"]) / r[f"true {k}"] - 1.0) for r in ok
                for k in ("T1", "T2")
                if r[f"est {k}"] is not None and np.isfinite(float(r[f"est {k}"]))]
        text = f"Two-image estimation (Fourier), {len(est)} pair(s): "
        if errs:
            text += (f"optical thickness within {100 * max(errs):.0f} % of the truth where "
                     "the pair determines it")
        if len(ok) < len(est):
            text += ("; " if errs else "") + f"{len(est) - len(ok)} pair(s) flagged as not "
            text += "determined"
        out.append(text + ".")
    inv = (summary.get("invariance") or {}).get("mean_top1")
    if inv:
        best = sorted(inv.items(), key=lambda kv: -kv[1])[:3]
        out.append("Recognition through degradations: best mean top-1 retrieval "
                   + ", ".join(f"{h(k)} {v:.2f}" for k, v in best)
                   + f" (of {len(inv)} families).")
    return out


def _run_section(ctx: _Ctx, key: str, title: str, fn: Callable[[_Ctx], str]
                 ) -> tuple[str, SectionResult]:
    t0 = time.perf_counter()
    ctx.partial, ctx.sub_failed = [], False
    try:
        content = fn(ctx)
        status, reason = "ok", ""
        if ctx.partial:
            status = "failed" if ctx.sub_failed else "partial"
            reason = "; ".join(ctx.partial)
    except _Unavailable as exc:
        status, reason = "unavailable", str(exc)
        content = _note(f"section unavailable: {h(reason)}", "unavailable")
    except Exception as exc:  # a bug in a module must not take the whole report down
        status = "failed"
        reason = f"{type(exc).__name__}: {exc}"
        where = traceback.extract_tb(exc.__traceback__)[-1]
        content = _note(f"section unavailable: it failed with {h(reason)} "
                        f"({h(Path(where.filename).name)}:{where.lineno})", "failed")
    dt = time.perf_counter() - t0
    if status != "ok":
        warnings.warn(f"report section {key!r} {status}: {reason}", ReportWarning,
                      stacklevel=3)
    return content, SectionResult(key, title, status, reason, dt)


def build_report(
    images: Any = None,
    out_dir: str | os.PathLike = "out/report",
    *,
    quick: bool = False,
    progress: bool = True,
    overwrite: bool = False,
    sections: Sequence[str] | None = None,
    log: TextIO | None = None,
) -> ReportResult:
    """Write the HTML report of veil's models on a set of images.

    Parameters
    ----------
    images : None, sequence of paths / folders / arrays, or mapping name → array
        ``None`` uses the bundled images (the Middlebury motorcycle with its real depth,
        and scikit-image's astronaut and coffee with a synthetic depth ramp, 3 m at the
        bottom to 12 m at the top).
        A folder contributes its files (not its sub-folders), sorted by name. Images are
        read with :func:`veil.io.read_image`, converted to RGB float in [0, 1] (float
        data above 1 is divided by its maximum, negative values clipped) and resized so
        that their longest side is 256 px (96 px with ``quick``). Images under 16 px a
        side are refused (one line each, like unreadable files).
    out_dir : path
        The report folder; created if needed. ``out_dir/index.html`` is the page.
    quick : bool
        Small sizes everywhere (images, photon counts, invariance database): seconds
        instead of minutes, for tests and previews.
    progress : bool
        Show a tqdm progress bar for the sections and inside the long ones (stderr).
    overwrite : bool
        Replace an existing report in ``out_dir``.
    sections : sequence of str, optional
        Keys of :data:`SECTIONS` to render (default: all); the timings close the page.
    log : file, optional
        Where each input problem is reported, one line each (default ``sys.stderr``).

    Returns
    -------
    ReportResult
        Paths, the images used, the inputs that failed and how each section went.

    Raises
    ------
    VeilError
        ``out_dir`` holds a report and ``overwrite`` is false, ``sections`` names an
        unknown section, or none of the given inputs could be read.

    Warns
    -----
    ReportWarning
        For each section that is unavailable or failed (the page says so too).

    Notes
    -----
    Input problems (missing, non-image, unreadable or unusable files) are not fatal:
    each is written as one line to ``log`` and listed at the top of the page, and the
    report covers the other images. Only when nothing at all can be read is it an error
    (with a single input, its problem is the error message itself: one line).

    The report runs with one BLAS thread (threadpoolctl, restored afterwards) unless
    ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` is set: its
    matrices are small, and on a loaded machine spinning BLAS threads cost more than they
    give. The run time grows linearly with the number of images (every medium preset is
    rendered on each).

    Examples
    --------
    >>> import tempfile, warnings, numpy as np
    >>> from veil.report import build_report
    >>> img = np.random.default_rng(0).random((32, 32))
    >>> with tempfile.TemporaryDirectory() as d, warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     res = build_report({"noise": img}, d, quick=True, progress=False,
    ...                        sections=["inputs"])
    ...     (res.index.name, res.images, res.failed)
    ('index.html', ('noise',), ())
    """
    t_start = time.perf_counter()
    log = sys.stderr if log is None else log
    out = Path(out_dir)
    keys = [k for k, _, _ in SECTIONS]
    chosen = keys if sections is None else list(sections)
    unknown = [k for k in chosen if k not in keys]
    if unknown:
        raise VeilError(f"sections: unknown {', '.join(map(repr, unknown))}; "
                        f"accepted: {', '.join(keys)}")
    index = out / "index.html"
    if out.exists() and not out.is_dir():
        raise VeilError(f"{out}: exists and is not a folder")
    if not overwrite and (index.exists() or (out / "assets").exists()):
        raise VeilError(f"{out}: already holds a report; pass overwrite=True "
                        "(--overwrite) to replace it")

    size = QUICK_WORK_SIZE if quick else WORK_SIZE
    notes: list[str] = []
    t0 = time.perf_counter()
    if images is None:
        inputs, notes = _default_inputs(size, quick)
        failed: list[tuple[str, str]] = []
    else:
        inputs, failed = _read_inputs(images, size)
    if not inputs:
        if len(failed) == 1:  # one input, one problem: one line (the CLI's error line)
            raise VeilError(f"{failed[0][1]}; no report written")
        for _, msg in failed:
            print(f"veil report: {msg}", file=log)
        raise VeilError(f"none of the {len(failed)} input(s) could be read; no report "
                        "written")
    for _, msg in failed:
        print(f"veil report: {msg}", file=log)
    _add_synthetic_depth(inputs)
    t_inputs = time.perf_counter() - t0

    out.mkdir(parents=True, exist_ok=True)
    (out / "assets").mkdir(exist_ok=True)
    with _one_blas_thread():
        return _render(out, index, inputs, failed, notes, quick, progress, chosen, t_start,
                       t_inputs)


def _one_blas_thread() -> Any:
    """One BLAS thread while the report runs, unless the user set a thread count.

    The report's linear algebra is on small matrices (kernel SVDs, moment tables), where
    BLAS threads only spin; on the loaded 2-core development machine their oversubscription
    made a 153×153 SVD take 2.7 s instead of 0.01 s (measured). FFTs keep their workers.
    """
    import contextlib

    if any(os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                       "MKL_NUM_THREADS")):
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _render(out: Path, index: Path, inputs: list[_Input], failed: list[tuple[str, str]],
            notes: list[str], quick: bool, progress: bool, chosen: Sequence[str],
            t_start: float, t_inputs: float) -> ReportResult:
    ctx = _Ctx(out, quick, progress, inputs)
    for inp in inputs:  # every section may show the clear images
        ctx.input_src[inp.name] = ctx.save_png(f"input_{inp.name}.png", inp.image)

    from tqdm.auto import tqdm

    rendered: list[tuple[str, str, str, SectionResult]] = []
    todo = [s for s in SECTIONS if s[0] in chosen]
    with tqdm(todo, desc="veil report", disable=not progress, file=sys.stderr,
              unit="section", dynamic_ncols=True) as bar:
        for key, title, fn in bar:
            bar.set_postfix_str(key)
            content, res = _run_section(ctx, key, title, fn)
            rendered.append((key, title, content, res))
    results = [r for *_, r in rendered]
    total = time.perf_counter() - t_start
    content, tres = _run_section(
        ctx, "timings", "Timings",
        lambda c: _section_timings(c, results, t_inputs, total))
    rendered.append(("timings", "Timings", content, tres))
    results.append(tres)

    timings = {"reading_inputs": t_inputs, **{r.key: r.seconds for r in results}}
    timings["total"] = time.perf_counter() - t_start
    summary = {
        "veil_version": __version__,
        "quick": quick,
        "images": [{"name": i.name, "source": i.source, "shape": list(i.image.shape),
                    "depth": i.depth_note or None} for i in inputs],
        "failed": [{"input": a, "reason": b} for a, b in failed],
        "notes": notes,
        "sections": [{"key": r.key, "title": r.title, "status": r.status,
                      "reason": r.reason, "seconds": round(r.seconds, 4)} for r in results],
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
        "results": ctx.summary,
    }
    from .io import atomic_write

    atomic_write(out / "report.json",
                 lambda tmp: Path(tmp).write_text(
                     json.dumps(summary, indent=2, default=_json_default), encoding="utf-8"),
                 overwrite=True)
    page = _page(ctx, rendered, failed, notes, quick)
    atomic_write(index, lambda tmp: Path(tmp).write_text(page, encoding="utf-8"),
                 overwrite=True)
    return ReportResult(out, index, tuple(i.name for i in inputs), tuple(failed),
                        tuple(results), timings)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)
