"""``run``: a job over a collection of images, with the books kept in a manifest.

Planning (inputs, per-image parameters, what is already done) happens in the client; the
tasks run on an executor; results are recorded as they arrive. See :mod:`veil.batch`.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as vio
from .._errors import VeilError
from .._validate import check_int
from ._common import error_text
from .executors import make_executor
from .inputs import collect_inputs
from .manifest import MANIFEST_NAME, ManifestWriter, read_manifest, sha256_file
from .outdir import OutputLock, check_inside
from .params import DISTRIBUTIONS, image_params, image_seed, read_params_csv
from .registry import Job, jobs
from .tasks import WorkItem, image_task, table_task

__all__ = ["PARTS_DIR", "TABLE_NAME", "BatchResult", "run"]

TABLE_NAME = "features.parquet"
PARTS_DIR = "parts"


@dataclass(frozen=True)
class BatchResult:
    """What a :func:`run` did.

    Attributes
    ----------
    job : str
        The job name.
    done, skipped, failed : int
        Images processed now, skipped (already complete and verified), failed.
    failures : tuple of (str, str)
        ``(input, error)`` for every failed image, in input order.
    manifest : Path
        The manifest file (JSON lines).
    table : Path or None
        The Parquet table of a table job (``describe``).
    seconds : float
        Wall time of the processing phase.
    throughput : float
        ``done / seconds`` (images per second; 0 when nothing was done).
    scheduler : str
        Where it ran (``"serial"`` or the Dask scheduler's address).
    """

    job: str
    done: int
    skipped: int
    failed: int
    failures: tuple[tuple[str, str], ...]
    manifest: Path
    table: Path | None
    seconds: float
    throughput: float
    scheduler: str

    @property
    def ok(self) -> bool:
        """True when no image failed."""
        return self.failed == 0

    def summary(self) -> str:
        """One line: counts, throughput, where the manifest is."""
        text = (f"{self.job}: {self.done} done, {self.skipped} skipped, {self.failed} failed "
                f"in {self.seconds:.1f} s ({self.throughput:.1f} images/s); manifest "
                f"{self.manifest}")
        return text + (f"; table {self.table}" if self.table else "")


def run(job: str, inputs: str | os.PathLike | Sequence[str | os.PathLike],
        outputs: str | os.PathLike, *, params: Mapping[str, Any] | str | os.PathLike | None
        = None, params_csv: str | os.PathLike | None = None, seed: int = 0,
        scheduler: Any = None, workers: int | None = None, overwrite: bool = False,
        progress: bool = True, chunk_size: int | None = None, suffix: str | None = None,
        ) -> BatchResult:
    """Apply a job to a collection of images, serially or on Dask, keeping a manifest.

    Parameters
    ----------
    job : str
        ``"simulate"``, ``"restore"``, ``"describe"`` or a name given to
        :func:`register_job`.
    inputs : str, path-like or sequence
        A folder (recursive), a glob, a list file or a list of paths (see
        :func:`collect_inputs`).
    outputs : str or path-like
        Output folder (created if needed). Image jobs write each result at the input's
        relative path; table jobs write ``features.parquet`` (a ``path`` column plus one
        column per feature) and keep their chunks in ``parts/``. Both write
        ``manifest.jsonl``.
    params : mapping, or path of a CSV, optional
        Job parameters: name → fixed value or :class:`Uniform` / :class:`LogUniform` /
        :class:`Choice` (sampled per image, see :func:`image_params`). A string or path is
        read as ``params_csv``.
    params_csv : str or path-like, optional
        A CSV with a ``path`` column (relative to the input root, or as listed) and one
        column per parameter; its values override ``params`` for that image (an empty cell
        keeps the batch value). Every row must match an input.
    seed : int
        Batch seed for sampled parameters (and for ``seeded`` jobs).
    scheduler : None, "serial", "threads", "processes", "tcp://HOST:PORT" or Client
        ``None``: ``"processes"`` for image jobs, ``"threads"`` for table jobs (describe:
        decoding and BLAS release the GIL, and threads skip the worker start-up).
        ``"processes"``: a Dask ``LocalCluster`` of ``workers`` single-threaded
        processes (default: one per core), closed at the end; its workers run without Dask's
        ``MALLOC_TRIM_THRESHOLD_=65536`` unless that variable is set in the environment
        (see ``docs/scale.md``). ``"threads"``: one process,
        ``workers`` threads (only for jobs that release the GIL). ``"serial"``: in this
        process, no Dask. An address or a ``distributed.Client``: that cluster (not closed).
    workers : int, optional
        Local worker count (ignored with an existing cluster).
    overwrite : bool
        Redo every image and replace existing outputs. Without it, complete and verified
        outputs are skipped, an existing file that the manifest does not know fails, and
        results of another job or other parameters make the run refuse.
    progress : bool
        Show a tqdm progress bar (rate and ETA) on stderr.
    chunk_size : int, optional
        Images per task (default: the job's ``chunk_size``).
    suffix : str, optional
        Output suffix for image jobs (e.g. ``".png"``); default: the input's.

    Returns
    -------
    BatchResult
        Counts, failures with their errors, manifest and table paths, throughput.

    Raises
    ------
    VeilError
        Unknown job, no inputs, bad parameters, outputs inside the inputs' paths, a
        sampled / CSV parameter for a table job (whose parameters must be fixed); ``outputs``
        in use by another run (a lock), holding a ``manifest.jsonl`` that veil did not write,
        or holding results of another job or other parameters (without ``overwrite``).

    Notes
    -----
    An image is *skipped* when its latest manifest record is ``"done"`` for the same job and
    parameters and its output (or its table part) still has the recorded SHA-256; this is
    decided before any cluster starts, so a re-run with nothing left to do starts none.
    Outputs recorded for another job or *other* parameters make the whole run refuse (one
    line naming ``overwrite``) before anything is computed. Results are bit-for-bit the same
    whatever the scheduler, since each image is processed by the same deterministic function
    with parameters fixed before scheduling.

    The output folder is guarded: a lock file (``.veil-batch.lock``, see
    :class:`veil.batch.outdir.OutputLock`) lets one run at a time use it, and is taken over
    when the run that left it is gone (``kill -9``); no write follows a symbolic link out
    of it (the image fails instead); a file veil did not create is never modified.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from veil.io import write_image
    >>> src, dst = pathlib.Path(tempfile.mkdtemp()), pathlib.Path(tempfile.mkdtemp())
    >>> for i in range(3):
    ...     _ = write_image(src / f"im{i}.png", np.full((4, 4), 10 * i, np.uint8))
    >>> from veil.batch import register_job
    >>> _ = register_job("invert_demo", lambda im: 255 - im, replace=True)
    >>> r = run("invert_demo", src, dst, scheduler="serial", progress=False)
    >>> r.done, r.failed
    (3, 0)
    >>> run("invert_demo", src, dst, scheduler="serial", progress=False).skipped
    3
    """
    registered = jobs()
    if not isinstance(job, str) or job not in registered:
        raise VeilError(f"job={job!r} is not registered; choose one of "
                        + ", ".join(repr(j) for j in registered))
    spec = registered[job]
    seed = check_int(seed, "seed", minimum=0)
    if isinstance(params, (str, os.PathLike)):
        params, params_csv = None, params if params_csv is None else params_csv
    if params is not None and not isinstance(params, Mapping):
        raise VeilError(f"params must be a mapping or a CSV path, got {type(params).__name__}")
    chunk = spec.chunk_size if chunk_size is None else check_int(chunk_size, "chunk_size",
                                                                 minimum=1)
    if suffix is not None and (not isinstance(suffix, str)
                               or suffix.lower() not in vio.IMAGE_SUFFIXES):
        raise VeilError(f"suffix={suffix!r} is not accepted; choose one of "
                        + ", ".join(vio.IMAGE_SUFFIXES))

    root, files = collect_inputs(inputs)
    out_dir = Path(outputs).expanduser().resolve()
    if out_dir == root or out_dir in root.parents:
        raise VeilError(f"outputs {out_dir} contains the inputs ({root}); choose a folder "
                        "outside the input tree")
    # Outputs inside the input folder would be picked up by a later run: leave them out.
    files = [f for f in files if out_dir not in f.parents]
    if not files:
        raise VeilError("no inputs left outside the output folder")
    out_dir.mkdir(parents=True, exist_ok=True)

    csv_rows = read_params_csv(params_csv) if params_csv is not None else {}
    if spec.kind == "table" and (csv_rows or any(isinstance(v, DISTRIBUTIONS)
                                                 for v in (params or {}).values())):
        raise VeilError(f"job {job!r} builds one table: its parameters must be fixed values "
                        "(no ranges, choices or params CSV)")

    items = _plan(spec, root, files, out_dir, params, csv_rows, seed, suffix)
    # One run at a time on a folder: a second one would compute the same images again or
    # mix its outputs with ours. A lock left by a killed run is detected and taken over.
    lock = OutputLock(out_dir, f"batch job {spec.name!r}").acquire()
    try:
        return _run_locked(spec, items, out_dir, scheduler=scheduler, workers=workers,
                           overwrite=overwrite, progress=progress, chunk=chunk)
    finally:
        lock.release()


def _run_locked(spec: Job, items: list[WorkItem], out_dir: Path, *, scheduler: Any,
                workers: int | None, overwrite: bool, progress: bool, chunk: int,
                ) -> BatchResult:
    manifest_path = out_dir / MANIFEST_NAME
    previous = read_manifest(manifest_path)  # refuses a file that veil did not write
    table_path = out_dir / TABLE_NAME if spec.kind == "table" else None
    if table_path is not None and os.path.lexists(table_path) and not previous \
            and not overwrite:
        raise VeilError(f"{table_path}: already exists and no manifest records it; pass "
                        "overwrite=True (--overwrite) to replace it")
    if table_path is not None:  # where the parts and the table go must stay inside too
        check_inside(out_dir, out_dir / PARTS_DIR / "part.parquet")
        check_inside(out_dir, table_path)
    if not overwrite:
        _refuse_other_runs(spec, items, previous, out_dir)

    # Everything below is decided from the manifest and the files' checksums, before any
    # cluster starts: a re-run with nothing left to do starts none.
    todo, skipped, conflicts = _triage(items, previous, out_dir, overwrite)
    if todo and spec.check is not None:
        # Fail fast on a configuration that cannot work at all (the job's own check); with
        # nothing to do there is nothing to check, and the job's modules are not imported.
        spec.check(dict(todo[0].params))
    failures: list[tuple[str, str]] = []
    manifest = ManifestWriter(manifest_path)
    t0 = time.perf_counter()
    done = 0
    name = "serial"
    try:
        now = time.time()
        if conflicts:
            recs = [{"input": it.input, "output": _out_rel(it, out_dir), "job": spec.name,
                     "params": it.params, "status": "failed", "checksum": None,
                     "error": err, "seconds": 0.0, "time": now} for it, err in conflicts]
            manifest.write(recs)
            failures += [(it.input, err) for it, err in conflicts]
        if todo:
            manifest.write({"input": it.input, "output": _out_rel(it, out_dir),
                            "job": spec.name, "params": it.params, "status": "pending",
                            "checksum": None, "error": None, "time": now} for it in todo)
        chunks = _chunks(todo, chunk)
        if chunks:
            # Table jobs (describe) are PNG decoding and BLAS, both GIL-free: a thread pool
            # skips the worker start-up and the pickling of results (docs/scale.md).
            executor = make_executor("threads" if scheduler is None and spec.kind == "table"
                                     else scheduler, workers)
            name = executor.name
            bar = _progress(len(todo), spec.name, progress)
            try:
                task = image_task if spec.kind == "image" else table_task
                for chunk_items, result in executor.map_unordered(task, spec, chunks):
                    recs = _records(spec, chunk_items, result, out_dir)
                    manifest.write(recs)
                    for rec in recs:
                        if rec["status"] == "done":
                            done += 1
                        else:
                            failures.append((str(rec["input"]), str(rec["error"])))
                    bar.update(len(recs))
            finally:
                bar.close()
                executor.close()
    finally:
        manifest.close()
    seconds = time.perf_counter() - t0
    if table_path is not None:
        _assemble_table(out_dir, table_path)
    order = {it.input: i for i, it in enumerate(items)}
    failures.sort(key=lambda f: order.get(f[0], len(order)))
    return BatchResult(job=spec.name, done=done, skipped=len(skipped), failed=len(failures),
                       failures=tuple(failures), manifest=manifest_path, table=table_path,
                       seconds=seconds, throughput=done / seconds if done and seconds else 0.0,
                       scheduler=name)


def _plan(spec: Job, root: Path, files: list[Path], out_dir: Path,
          params: Mapping[str, Any] | None, csv_rows: dict[str, dict[str, Any]], seed: int,
          suffix: str | None) -> list[WorkItem]:
    by_key: dict[str, str] = {}
    rels = []
    for f in files:
        rel = f.relative_to(root).as_posix()
        rels.append(rel)
        by_key[rel] = rel
        by_key[str(f)] = rel
    rows: dict[str, dict[str, Any]] = {}
    unknown = []
    for key, row in csv_rows.items():
        k = key if key in by_key else Path(key).expanduser().as_posix()
        if k not in by_key:
            k = str(Path(key).expanduser().resolve())
        if k in by_key:
            rows[by_key[k]] = row
        else:
            unknown.append(key)
    if unknown:
        raise VeilError(f"params CSV names {len(unknown)} path(s) that are not inputs, e.g. "
                        f"{unknown[0]!r} (paths are relative to {root}, or absolute)")
    items = []
    for f, rel in zip(files, rels):
        p = image_params(params, seed, rel)
        p.update(rows.get(rel, {}))
        img_seed = int(image_seed(seed, rel).generate_state(1, np.uint32)[0]) if spec.seeded \
            else 0
        if spec.kind == "image":
            out_rel = Path(rel).with_suffix(suffix) if suffix else Path(rel)
            dst = str(out_dir / out_rel)
        else:
            dst = ""
        items.append(WorkItem(rel, str(f), dst, str(out_dir), p, img_seed))
    try:
        for it in items:
            json.dumps(it.params, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise VeilError(f"params must be JSON-serialisable numbers, strings or lists "
                        f"(they are recorded in the manifest): {exc}") from None
    return items


def _out_rel(it: WorkItem, out_dir: Path) -> str | None:
    return Path(it.dst).relative_to(out_dir).as_posix() if it.dst else None


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _refuse_other_runs(spec: Job, items: list[WorkItem], previous: dict[str, dict[str, Any]],
                       out_dir: Path) -> None:
    """One line, before any work, when ``out_dir`` holds results of a different run.

    Outputs done by another job or with other parameters are never replaced without
    ``overwrite``; the whole run is refused rather than failing every image alike.
    """
    others = []
    for it in items:
        rec = previous.get(it.input)
        if rec is not None and rec.get("status") == "done" and not (
                rec.get("job") == spec.name and _same(rec.get("params"), it.params)):
            others.append((it, rec))
    if not others:
        return
    it, rec = others[0]
    old = json.dumps(rec.get("params"), sort_keys=True)
    new = json.dumps(it.params, sort_keys=True)
    raise VeilError(f"--out {out_dir} holds the results of another run ({len(others)} of "
                    f"these inputs, e.g. {it.input!r}: job {rec.get('job')!r} with params "
                    f"{old}, this run: job {spec.name!r} with {new}); choose another --out, "
                    "or pass overwrite=True (--overwrite) to redo them")


def _triage(items: list[WorkItem], previous: dict[str, dict[str, Any]], out_dir: Path,
            overwrite: bool,
            ) -> tuple[list[WorkItem], list[WorkItem], list[tuple[WorkItem, str]]]:
    todo, skipped, conflicts = [], [], []
    part_sums: dict[str, str | None] = {}
    for it in items:
        if it.dst:
            try:
                check_inside(out_dir, it.dst)
            except VeilError as exc:
                conflicts.append((it, str(exc)))
                continue
        rec = previous.get(it.input)
        if overwrite:
            todo.append(it)
        elif rec is None:
            if it.dst and os.path.lexists(it.dst):
                conflicts.append((it, f"{it.dst}: already exists and the manifest does not "
                                      "record it; pass overwrite=True (--overwrite) to "
                                      "replace it"))
            else:
                todo.append(it)
        elif rec.get("status") == "done" and _verified(rec, out_dir, part_sums):
            skipped.append(it)
        else:
            todo.append(it)  # pending / failed / corrupted: ours to redo
    return todo, skipped, conflicts


def _verified(rec: dict[str, Any], out_dir: Path, part_sums: dict[str, str | None]) -> bool:
    target = out_dir / (rec.get("part") or rec.get("output") or "")
    if target == out_dir or not rec.get("checksum"):
        return False
    key = str(target)
    if key not in part_sums:
        part_sums[key] = sha256_file(target) if target.is_file() else None
    return part_sums[key] == rec["checksum"]


def _chunks(todo: list[WorkItem], size: int) -> list[list[WorkItem]]:
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def _records(spec: Job, chunk: list[WorkItem], result: Any, out_dir: Path,
             ) -> list[dict[str, Any]]:
    now = time.time()
    if isinstance(result, BaseException):  # the machinery gave up on this chunk
        err = error_text(result)
        return [{"input": it.input, "output": _out_rel(it, out_dir), "job": spec.name,
                 "params": it.params, "status": "failed", "checksum": None,
                 "error": f"task lost: {err}", "seconds": None, "time": now} for it in chunk]
    if spec.kind == "image":
        by_input = {it.input: it for it in chunk}
        for rec in result:
            rec["output"] = _out_rel(by_input[rec["input"]], out_dir)
            rec["time"] = now
        return list(result)
    records = result["records"]
    if result["paths"]:
        part = _write_part(out_dir, result["paths"], result["features"], result["columns"])
        checksum = sha256_file(out_dir / part)
        for rec in records:
            if rec["status"] == "done":
                rec["part"], rec["checksum"] = part, checksum
    for rec in records:
        rec["time"] = now
    return records


def _write_part(out_dir: Path, paths: list[str], features: np.ndarray,
                columns: list[str]) -> str:
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = out_dir / PARTS_DIR
    rel = f"{PARTS_DIR}/part-{uuid.uuid4().hex}.parquet"
    check_inside(out_dir, out_dir / rel)
    parts.mkdir(exist_ok=True)
    cols = {"path": pa.array(paths, pa.string())}
    for j, c in enumerate(columns):
        cols[c] = pa.array(features[:, j], pa.float64())
    vio.atomic_write(out_dir / rel, lambda tmp: pq.write_table(pa.table(cols), tmp))
    return rel


def _assemble_table(out_dir: Path, table_path: Path) -> None:
    """One Parquet table from the parts that hold each input's latest done record."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    latest = read_manifest(out_dir / MANIFEST_NAME)
    by_part: dict[str, list[str]] = {}
    for rec in latest.values():
        if rec.get("status") == "done" and rec.get("part"):
            by_part.setdefault(rec["part"], []).append(rec["input"])
    tables = []
    for part, inputs in sorted(by_part.items()):
        t = pq.read_table(out_dir / part)
        tables.append(t.filter(pc.is_in(t["path"], value_set=pa.array(inputs, pa.string()))))
    if tables:
        table = pa.concat_tables(tables, promote_options="default")
        table = table.sort_by("path")
    else:
        table = pa.table({"path": pa.array([], pa.string())})
    check_inside(out_dir, table_path)
    vio.atomic_write(table_path, lambda tmp: pq.write_table(table, tmp), overwrite=True)


def _progress(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="img", disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)
