"""build_report: read the inputs, run every section, write the page and report.json."""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from threadpoolctl import threadpool_limits

from .. import __version__
from .._errors import VeilError
from ._context import (
    ReportContext,
    ReportInput,
    ReportResult,
    ReportWarning,
    SectionResult,
    SectionUnavailable,
    new_figure,
)
from ._inputs import (
    QUICK_WORK_SIZE,
    WORK_SIZE,
    add_synthetic_depth,
    default_inputs,
    read_inputs,
    section_inputs,
)
from ._markup import escape, figure_html, html_table, link_html, note_html, page_html
from ._optics import section_apsf, section_media, section_weather
from ._recognition import section_descriptors, section_invariance
from ._restoration import section_estimation, section_restoration

#: The report's sections in page order: ``(key, title, function)``.
SECTIONS: tuple[tuple[str, str, Callable[[ReportContext], str]], ...] = (
    ("inputs", "Images", section_inputs),
    ("apsf", "Atmospheric point spread function against the Monte Carlo oracle",
     section_apsf),
    ("media", "Participating media on the images", section_media),
    ("weather", "Weather and night glow (multiple-scattering APSF)", section_weather),
    ("restoration", "Restoration beside the dark channel prior", section_restoration),
    ("estimation", "Weather from two images", section_estimation),
    ("descriptors", "Invariant descriptors", section_descriptors),
    ("invariance", "Invariance report and retrieval", section_invariance),
)


def section_timings(ctx: ReportContext, results: Sequence[SectionResult], t_inputs: float,
                    total: float) -> str:
    rows = [{"stage": "reading inputs", "status": "ok", "seconds": round(t_inputs, 3)}]
    rows += [{"stage": r.title, "status": r.status, "seconds": round(r.seconds, 3)}
             for r in results]
    rows.append({"stage": "total (before writing the page)", "status": "",
                 "seconds": round(total, 3)})
    csv_ = ctx.save_csv("timings.csv", rows)
    fig = new_figure(7.0, 0.35 * len(rows) + 1.0)
    ax = fig.subplots()
    names = [r["stage"] for r in rows[:-1]][::-1]
    secs = [r["seconds"] for r in rows[:-1]][::-1]
    ax.barh(names, secs, color="#4c78a8")
    ax.set_xlabel("wall-clock time (s)")
    ax.tick_params(axis="y", labelsize=8)
    src = ctx.save_figure("timings.png", fig)
    return (html_table(rows, "Wall-clock time of each stage (this run, this machine)")
            + figure_html(src, "timings", "Time per stage of this run (seconds, wall clock; the "
                          "machine may have been shared).")
            + note_html(link_html(csv_, "data (CSV)")))


def run_section(ctx: ReportContext, key: str, title: str, fn: Callable[[ReportContext], str]
                 ) -> tuple[str, SectionResult]:
    t0 = time.perf_counter()
    ctx.partial, ctx.sub_failed = [], False
    try:
        content = fn(ctx)
        status, reason = "ok", ""
        if ctx.partial:
            status = "failed" if ctx.sub_failed else "partial"
            reason = "; ".join(ctx.partial)
    except SectionUnavailable as exc:
        status, reason = "unavailable", str(exc)
        content = note_html(f"section unavailable: {escape(reason)}", "unavailable")
    except Exception as exc:  # a bug in a module must not take the whole report down
        status = "failed"
        reason = f"{type(exc).__name__}: {exc}"
        where = traceback.extract_tb(exc.__traceback__)[-1]
        content = note_html(f"section unavailable: it failed with {escape(reason)} "
                            f"({escape(Path(where.filename).name)}:{where.lineno})", "failed")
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
    matrices are small, and spinning BLAS threads cost more than they give there. The run
    time grows linearly with the number of images (every medium preset is rendered on each).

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
    keys = [k for k, _, _ in _current_sections()]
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
    t0 = time.perf_counter()
    if images is None:
        inputs = default_inputs(size, quick)
        failed: list[tuple[str, str]] = []
    else:
        inputs, failed = read_inputs(images, size)
    if not inputs:
        if len(failed) == 1:  # one input, one problem: one line (the CLI's error line)
            raise VeilError(f"{failed[0][1]}; no report written")
        for _, msg in failed:
            print(f"veil report: {msg}", file=log)
        raise VeilError(f"none of the {len(failed)} input(s) could be read; no report "
                        "written")
    for _, msg in failed:
        print(f"veil report: {msg}", file=log)
    add_synthetic_depth(inputs)
    t_inputs = time.perf_counter() - t0

    out.mkdir(parents=True, exist_ok=True)
    (out / "assets").mkdir(exist_ok=True)
    with _one_blas_thread():
        return _render(out, index, inputs, failed, quick, progress, chosen, t_start,
                       t_inputs)


def _one_blas_thread() -> Any:
    """One BLAS thread while the report runs, unless the user set a thread count.

    The report's linear algebra is on small matrices (kernel SVDs, moment tables), where
    extra BLAS threads only spin and compete with the FFT workers (docs/performance.md).
    """
    if any(os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                       "MKL_NUM_THREADS")):
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _current_sections() -> tuple[tuple[str, str, Callable[[ReportContext], str]], ...]:
    """``veil.report.SECTIONS`` as it is now (a tuple assigned there takes effect)."""
    return importlib.import_module("veil.report").SECTIONS


def _render(out: Path, index: Path, inputs: list[ReportInput], failed: list[tuple[str, str]],
            quick: bool, progress: bool, chosen: Sequence[str],
            t_start: float, t_inputs: float) -> ReportResult:
    ctx = ReportContext(out, quick, progress, inputs)
    for inp in inputs:  # every section may show the clear images
        ctx.input_src[inp.name] = ctx.save_png(f"input_{inp.name}.png", inp.image)

    from tqdm.auto import tqdm

    rendered: list[tuple[str, str, str, SectionResult]] = []
    todo = [s for s in _current_sections() if s[0] in chosen]
    with tqdm(todo, desc="veil report", disable=not progress, file=sys.stderr,
              unit="section", dynamic_ncols=True) as bar:
        for key, title, fn in bar:
            bar.set_postfix_str(key)
            content, res = run_section(ctx, key, title, fn)
            rendered.append((key, title, content, res))
    results = [r for *_, r in rendered]
    total = time.perf_counter() - t_start
    content, tres = run_section(
        ctx, "timings", "Timings",
        lambda c: section_timings(c, results, t_inputs, total))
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
        "notes": [],  # kept for readers of report.json; no note is produced any more
        "sections": [{"key": r.key, "title": r.title, "status": r.status,
                      "reason": r.reason, "seconds": round(r.seconds, 4)} for r in results],
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
        "results": ctx.summary,
    }
    from ..io import atomic_write

    atomic_write(out / "report.json",
                 lambda tmp: Path(tmp).write_text(
                     json.dumps(summary, indent=2, default=_json_default), encoding="utf-8"),
                 overwrite=True)
    page = page_html(ctx, rendered, failed, quick)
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
