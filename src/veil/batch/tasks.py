"""The tasks that run on the workers: they never raise for a bad image, they report it."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as vio
from .._errors import VeilError
from ._common import error_text
from .manifest import sha256_file
from .outdir import check_inside
from .registry import Job, resolve_func

__all__ = ["WorkItem", "image_task", "read_input", "table_task"]


@dataclass(frozen=True)
class WorkItem:
    """One image of a batch, as planned by the client."""

    input: str            # relative path (the manifest key)
    src: str              # absolute input path
    dst: str              # absolute output path ("" for table jobs)
    out_root: str         # the output folder every write must stay inside
    params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0


def read_input(path: str, *, as_gray: bool = False) -> np.ndarray:
    """Read one input image, with the errors a batch reports for it.

    Raises
    ------
    VeilError
        A dangling symbolic link, a suffix veil does not read, or what
        :func:`veil.io.read_image` refuses.
    """
    p = Path(path)
    if p.is_symlink() and not p.exists():
        raise VeilError(f"{p}: dangling symbolic link (to {os.readlink(p)})")
    if p.suffix.lower() not in vio.IMAGE_SUFFIXES:
        raise VeilError(f"{p}: unsupported image suffix {p.suffix!r}; accepted: "
                        + ", ".join(vio.IMAGE_SUFFIXES))
    return vio.read_image(p, as_gray=as_gray)


def _call(func: Callable[..., Any], job: Job, data: Any, item: WorkItem) -> Any:
    kwargs = dict(item.params)
    if job.seeded:
        kwargs["seed"] = item.seed
    return func(data, **kwargs)


def image_task(job: Job, items: list[WorkItem]) -> list[dict[str, Any]]:
    """Process a chunk of an image job; one manifest record per image."""
    records = []
    func: Callable[..., Any] | None = None
    missing: VeilError | None = None
    try:
        func = resolve_func(job.func)
    except VeilError as exc:
        missing = exc
    for it in items:
        t0, c0 = time.perf_counter(), time.process_time()
        rec: dict[str, Any] = {"input": it.input, "output": None, "job": job.name,
                               "params": it.params, "checksum": None, "error": None}
        try:
            if func is None:
                raise missing or VeilError(f"job {job.name!r} has no function")
            image = read_input(it.src, as_gray=job.as_gray)
            result = _call(func, job, image, it)
            # Never through a symbolic link that leaves the output folder: checked before
            # the folders are made and again just before the write.
            check_inside(it.out_root, it.dst)
            Path(it.dst).parent.mkdir(parents=True, exist_ok=True)
            check_inside(it.out_root, it.dst)
            # The client has already decided this output is ours to (re)write.
            vio.write_image(it.dst, np.asarray(result), overwrite=True)
            rec["checksum"] = sha256_file(it.dst)
            rec["status"] = "done"
        except Exception as exc:  # one bad image must not stop the others
            rec["status"] = "failed"
            rec["error"] = error_text(exc)
        rec["seconds"] = round(time.perf_counter() - t0, 6)
        # CPU time of the worker process (all its threads): the cost of the image whatever
        # else competes for the cores.
        rec["cpu_seconds"] = round(time.process_time() - c0, 6)
        rec["worker"] = _worker_name()
        records.append(rec)
    return records


def table_task(job: Job, items: list[WorkItem]) -> dict[str, Any]:
    """Process a chunk of a table job: its records, and the feature rows of the good images."""
    t0, c0 = time.perf_counter(), time.process_time()
    records: list[dict[str, Any]] = []
    good: list[tuple[WorkItem, np.ndarray]] = []
    for it in items:
        try:
            good.append((it, read_input(it.src, as_gray=job.as_gray)))
        except Exception as exc:
            records.append(_table_failure(job, it, exc))
    features = None
    columns: list[str] | None = None
    try:
        func = resolve_func(job.func)
    except VeilError as exc:
        records += [_table_failure(job, it, exc) for it, _ in good]
        good = []
    if good:
        try:
            batch_input: Any = [im for _, im in good]
            # A table job's parameters are the same for the whole chunk (checked by run()).
            features, columns = _as_table(_call(func, job, batch_input, good[0][0]), len(good))
        except Exception:
            # Find the culprit(s): redo one by one, so a bad image fails alone.
            rows, ok = [], []
            for it, im in good:
                try:
                    row, columns = _as_table(_call(func, job, [im], it), 1)
                    rows.append(row[0])
                    ok.append((it, im))
                except Exception as exc:
                    records.append(_table_failure(job, it, exc))
            good = ok
            features = np.asarray(rows, dtype=np.float64) if rows else None
    per_image = (time.perf_counter() - t0) / max(len(items), 1)
    cpu_per_image = (time.process_time() - c0) / max(len(items), 1)
    for it, _ in good:
        records.append({"input": it.input, "output": None, "job": job.name,
                        "params": it.params, "status": "done", "checksum": None,
                        "error": None})
    for rec in records:
        rec["seconds"] = round(per_image, 6)
        rec["cpu_seconds"] = round(cpu_per_image, 6)
        rec["worker"] = _worker_name()
    return {"records": records, "paths": [it.input for it, _ in good],
            "features": features, "columns": columns}


def _table_failure(job: Job, it: WorkItem, exc: BaseException) -> dict[str, Any]:
    return {"input": it.input, "output": None, "job": job.name, "params": it.params,
            "status": "failed", "checksum": None, "error": error_text(exc)}


def _as_table(result: Any, n: int) -> tuple[np.ndarray, list[str]]:
    columns = None
    if hasattr(result, "columns") and hasattr(result, "to_numpy"):
        columns = [str(c) for c in result.columns]
        result = result.to_numpy()
    arr = np.asarray(result, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n:
        raise VeilError(f"a table job must return one feature row per image ({n}), got "
                        f"shape {arr.shape}")
    return arr, columns or [f"f{i}" for i in range(arr.shape[1])]


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except Exception:
        return f"pid{os.getpid()}"
