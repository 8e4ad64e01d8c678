"""What every report section shares: results, the inputs, the writing context, helpers."""

from __future__ import annotations

import csv
import io
import re
import sys
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._markup import escape, note_html

#: Horizontal field of view (radians) assumed for images without camera intrinsics.
FIELD_OF_VIEW = np.radians(50.0)


class ReportWarning(UserWarning):
    """A report section could not be rendered (module missing or computation failed)."""


class SectionUnavailable(Exception):
    """Raised inside a section when a dependency it needs is not installed."""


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


@dataclass
class ReportInput:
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


def with_pixel_angle(med: Any, inp: ReportInput) -> Any:
    """The medium (a :class:`veil.media.Medium`) with the input's pixel angle unless the
    medium fixes its own."""
    if med.pixel_angle is None:
        return med.replace(pixel_angle=inp.pixel_angle)
    return med


def slug(text: str) -> str:
    """``text`` as a safe file-name part (letters, digits, ``_``, ``-``)."""
    s = re.sub(r"[^A-Za-z0-9_-]+", "-", text).strip("-").lower()
    return s or "image"


class ReportContext:
    """Where a section writes its files, and the helpers it uses to do so."""

    def __init__(self, out: Path, quick: bool, progress: bool, inputs: list[ReportInput]):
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
        from ..io import write_image

        arr = np.asarray(image)
        if arr.dtype != np.uint8:
            arr = np.clip(np.rint(np.nan_to_num(arr, nan=0.0) * 255.0), 0, 255)
            arr = arr.astype(np.uint8)
        path = write_image(self._path(name), arr, overwrite=True)
        return self.rel(path)

    def save_figure(self, name: str, fig: Any) -> str:
        from ..io import atomic_write

        path = atomic_write(self._path(name),
                            lambda tmp: fig.savefig(tmp, format="png", dpi=100),
                            overwrite=True)
        return self.rel(path)

    def save_text(self, name: str, text: str) -> str:
        from ..io import atomic_write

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


def new_figure(width: float = 7.0, height: float = 4.0) -> Any:
    """A matplotlib Figure on the Agg canvas, without touching pyplot's global state."""
    agg = optional_import("matplotlib.backends.backend_agg")
    figure = optional_import("matplotlib.figure")
    fig = figure.Figure(figsize=(width, height), layout="constrained")
    agg.FigureCanvasAgg(fig)
    return fig


def optional_import(module: str) -> Any:
    """Import a third-party ``module`` a section needs, else :class:`SectionUnavailable`.

    The section is then shown as unavailable, with the install hint of
    :func:`veil._optional.require` (the extra that provides it), instead of failing.
    """
    from .._optional import MissingDependencyError, require

    try:
        return require(module, "this report section")
    except MissingDependencyError as exc:
        raise SectionUnavailable(str(exc)) from None


def run_subsection(ctx: ReportContext, title: str, fn: Callable[[], str]) -> str:
    """A sub-section: rendered, or a visible note if what it needs is missing or fails.

    The section stays "ok" when at least one sub-section renders; the others are recorded
    in ``ctx.partial`` (the section's status becomes "partial" and a warning is issued).
    """
    head = f"<h3>{escape(title)}</h3>" if title else ""
    try:
        return head + fn()
    except SectionUnavailable as exc:
        ctx.partial.append(f"{title}: {exc}")
        return head + note_html(f"section unavailable: {escape(exc)}", "unavailable")
    except Exception as exc:
        where = traceback.extract_tb(exc.__traceback__)[-1]
        reason = f"{type(exc).__name__}: {exc}"
        ctx.partial.append(f"{title}: failed with {reason}")
        ctx.sub_failed = True
        return head + note_html(f"section unavailable: it failed with {escape(reason)} "
                                f"({escape(Path(where.filename).name)}:{where.lineno})", "failed")


def quality_metrics(ref: np.ndarray, img: np.ndarray) -> dict[str, float]:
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


def to_unit_range(img: Any) -> np.ndarray:
    from .._validate import as_float_image

    return np.clip(as_float_image(img, "image"), 0.0, 1.0)


def with_sensor_noise(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img + sigma * rng.standard_normal(img.shape), 0.0, 1.0)


# APSF kernels are symmetric about both axes, so the DCT path of veil.simulate is exact
# (reflect borders); naming it skips the per-call method choice (symmetry and rank tests).
DCT_METHOD = "dct"

#: Median scene distance (m) at which the atmospheric presets are shown (see scene_depth).
ATMOSPHERE_DISTANCE = 100.0


def scene_depth(inp: ReportInput, med: Any) -> tuple[np.ndarray, str]:
    """The depth a medium is shown at, and a caption.

    Water, misty glass and the lens are shown at the image's own depth. The atmosphere's
    extinction is of the order of 1e-3 to 1e-2 per metre, invisible over the 2–5 m of the
    motorcycle scene: atmospheric presets are shown with the depth scaled so that the
    median finite depth is :data:`ATMOSPHERE_DISTANCE` (the same scene, farther away).
    """
    d = np.asarray(inp.depth, float)
    if med.kind != "atmosphere":
        return d, "own depth"
    finite = d[np.isfinite(d)]
    med_d = float(np.median(finite)) if finite.size else 1.0
    k = ATMOSPHERE_DISTANCE / med_d
    return d * k, f"depth ×{k:.3g} (median {ATMOSPHERE_DISTANCE:g} m)"
