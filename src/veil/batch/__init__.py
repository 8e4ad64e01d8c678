"""Batch jobs over image collections and huge images, on one machine or a Dask cluster.

Two kinds of scale (SPEC §6):

- **Many images** — :func:`run` applies a job (``"simulate"``, ``"restore"``, ``"describe"``
  or one registered with :func:`register_job`) to a folder, a glob, a list file or a list of
  paths. It runs in-process (``scheduler="serial"``), on a Dask ``LocalCluster`` sized to the
  machine (the default: one single-threaded worker *process* per core), or on an existing
  Dask cluster (``scheduler="tcp://HOST:PORT"``). Dask does the scheduling
  (``Client.map`` / ``as_completed``); this module only plans the work and keeps the books.
- **Huge images** — :func:`simulate_chunked`, :func:`restore_chunked` and the generic
  :func:`map_chunked` process an image larger than memory with :mod:`dask.array`
  (``map_overlap`` with an overlap equal to the kernel radius), reading from and writing to
  Zarr, tiled TIFF or ``.npy``.

Book-keeping rules (no data lost, nothing done twice):

- Outputs are written atomically (:func:`veil.io.write_image`: temporary name, then rename).
- A JSON-lines manifest (``manifest.jsonl`` in the output folder) gets one record per image as
  results arrive, written, flushed and fsync'ed by the client process only (workers never
  write to it). Before work starts, every image about to be processed gets a ``"pending"``
  record, so a later run knows which existing outputs are its own half-finished work.
- A re-run skips an image whose latest record is ``"done"`` with the same job and parameters
  and whose output still has the recorded SHA-256; everything else is done again. This is
  decided before any cluster starts: with nothing left to do, none starts.
- The output folder is guarded (:mod:`~veil.batch.outdir`): one run at a time (a lock file,
  taken over when the run that left it is gone), no write through a symbolic link that
  leads out of it, and no change to a file veil did not create (a foreign
  ``manifest.jsonl`` is refused). Results of another job or other parameters make a run
  refuse unless ``overwrite=True``.
- A failed image is recorded with its error and counted in :class:`BatchResult`; the command
  line exits non-zero when any failed. Nothing is skipped silently.
- An image whose worker process died is recomputed elsewhere (Dask reschedules the tasks of a
  lost worker; when the scheduler gives up on a task, :func:`run` retries it up to twice more,
  alone, after the rest — so an image that kills its worker fails by itself, never its
  neighbours).

Per-image parameters are fixed values, random draws (:class:`Uniform`, :class:`LogUniform`,
:class:`Choice`) made with a seed derived from ``(seed, relative path)`` — so an image gets
the same parameters whatever the scheduling order, the worker count or the other inputs —
or rows of a CSV file with a ``path`` column (which override both).

Modules: :mod:`~veil.batch.params` (fixed, sampled and CSV parameters),
:mod:`~veil.batch.inputs` (folders, globs, list files), :mod:`~veil.batch.manifest`,
:mod:`~veil.batch.registry` (jobs), :mod:`~veil.batch.tasks` (what the workers run),
:mod:`~veil.batch.executors` (serial, Dask), :mod:`~veil.batch.outdir` (the lock, writes
kept inside the output folder), :mod:`~veil.batch.runner` (:func:`run`) and
:mod:`~veil.batch.chunked` (huge images). Everything public is importable from
:mod:`veil.batch` itself.

See ``docs/scale.md`` for cluster set-up and the settings that matter.
"""

from .chunked import kernel_radius, map_chunked, restore_chunked, simulate_chunked
from .inputs import collect_inputs
from .manifest import MANIFEST_NAME as MANIFEST_NAME
from .manifest import read_manifest, sha256_file
from .params import Choice, LogUniform, Uniform, image_params, image_seed
from .registry import Job, describe_images, jobs, register_job, restore_image, simulate_image
from .runner import PARTS_DIR as PARTS_DIR
from .runner import TABLE_NAME as TABLE_NAME
from .runner import BatchResult, run

__all__ = [
    "BatchResult",
    "Choice",
    "Job",
    "LogUniform",
    "Uniform",
    "collect_inputs",
    "describe_images",
    "image_params",
    "image_seed",
    "jobs",
    "kernel_radius",
    "map_chunked",
    "read_manifest",
    "register_job",
    "restore_chunked",
    "restore_image",
    "run",
    "sha256_file",
    "simulate_chunked",
    "simulate_image",
]
