"""Where the tasks run: in this process, or on Dask (``Client.map`` + ``as_completed``).

A Dask ``LocalCluster`` sized to the machine (one single-threaded worker process per core, or
one process with N threads), an existing cluster (an address or a ``distributed.Client``), or
no Dask at all (``"serial"``). Chunks whose worker died are retried, alone, after the rest.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable, Iterator
from typing import Any

from .._errors import VeilError
from .._validate import check_int
from ._common import error_text
from .registry import Job
from .tasks import WorkItem

__all__ = ["DaskExecutor", "SerialExecutor", "make_executor"]

# Exceptions from a task that are about the machinery, not the image: resubmit those.
MAX_RESUBMITS = 2

Chunk = list[WorkItem]


class SerialExecutor:
    """Every chunk in this process, in order."""

    name = "serial"
    workers = 1

    def map_unordered(self, func: Callable[[Job, Chunk], Any], job: Job, chunks: list[Chunk],
                      ) -> Iterator[tuple[Chunk, Any]]:
        """``(chunk, func(job, chunk))`` for every chunk."""
        for chunk in chunks:
            yield chunk, func(job, chunk)

    def close(self) -> None:
        """Nothing to release."""


class DaskExecutor:
    """Chunks as Dask tasks on ``client``; closes the objects in ``owned`` at the end."""

    def __init__(self, client: Any, owned: list[Any]) -> None:
        self.client = client
        self._owned = owned
        self.name = str(getattr(client, "scheduler", None) and client.scheduler.address)
        try:
            self.workers = max(1, sum(client.nthreads().values()))
        except Exception:
            self.workers = 1

    def map_unordered(self, func: Callable[[Job, Chunk], Any], job: Job, chunks: list[Chunk],
                      ) -> Iterator[tuple[Chunk, Any]]:
        """``(chunk, result)`` as tasks finish; ``result`` is the exception of a lost chunk."""
        from distributed import as_completed

        if not chunks:
            return
        tag = uuid.uuid4().hex[:8]
        keys = [f"veil-{job.name}-{tag}-{i}" for i in range(len(chunks))]
        futures = self.client.map(func, [job] * len(chunks), chunks, key=keys, pure=False)
        chunk_of = {f.key: c for f, c in zip(futures, chunks)}
        lost: list[tuple[str, Chunk]] = []
        for fut in as_completed(futures):
            chunk = chunk_of.pop(fut.key)
            if fut.status == "finished":
                result = fut.result()
                fut.release()
                yield chunk, result
            else:
                # The task itself never raises for a bad image, so an error here is the
                # machinery (KilledWorker after worker deaths, a lost connection).
                lost.append((fut.key, chunk))
                fut.release()
        del futures
        # Retry lost chunks one at a time, after everything else: a chunk that kills its
        # worker (a poison image) then takes no innocent chunk down with it.
        for key, chunk in lost:
            exc: BaseException = RuntimeError("lost")
            for attempt in range(1, MAX_RESUBMITS + 1):
                new = self.client.submit(func, job, chunk, key=f"{key}-retry{attempt}",
                                         pure=False)
                try:
                    result = new.result()
                except Exception as err:  # KilledWorker, CommClosedError, ...
                    exc = err
                    continue
                finally:
                    new.release()
                yield chunk, result
                break
            else:
                yield chunk, exc

    def close(self) -> None:
        """Close the client and cluster this executor started (not a user's cluster)."""
        for obj in self._owned:
            with contextlib.suppress(Exception):
                obj.close()


def make_executor(scheduler: Any, workers: int | None) -> SerialExecutor | DaskExecutor:
    """The executor for ``run(scheduler=, workers=)`` (see :func:`veil.batch.run`)."""
    if scheduler == "serial":
        return SerialExecutor()
    from distributed import Client, LocalCluster

    if scheduler is not None and not isinstance(scheduler, str):
        if isinstance(scheduler, Client):
            return DaskExecutor(scheduler, owned=[])
        raise VeilError(f"scheduler must be None, 'serial', 'threads', 'processes', "
                        f"'tcp://HOST:PORT' or a distributed.Client, got {scheduler!r}")
    if isinstance(scheduler, str) and "://" in scheduler:
        import dask

        try:
            client = Client(scheduler, timeout=dask.config.get("distributed.comm.timeouts.connect"))
        except Exception as exc:
            raise VeilError(f"scheduler={scheduler!r}: cannot connect to a Dask scheduler "
                            f"there ({error_text(exc)})") from None
        return DaskExecutor(client, owned=[client])
    if scheduler not in (None, "processes", "threads"):
        raise VeilError(f"scheduler={scheduler!r} is not accepted; choose None, 'serial', "
                        "'threads', 'processes', 'tcp://HOST:PORT' or a distributed.Client")
    n = (os.cpu_count() or 1) if workers is None else check_int(workers, "workers", minimum=1)
    if scheduler == "threads":
        cluster = LocalCluster(n_workers=1, threads_per_worker=n, processes=False,
                               dashboard_address=None)
    else:
        import dask

        # One single-threaded process per core: no GIL contention, and NumPy's BLAS/OpenMP
        # pools pinned to 1 thread (Dask's nanny sets OMP/MKL/OPENBLAS_NUM_THREADS=1).
        # Dask's MALLOC_TRIM_THRESHOLD_=65536 freezes glibc's mmap threshold, so every large
        # image temporary is a fresh, page-faulted mmap, which costs CPU per image (measured
        # in docs/scale.md). Unset it for veil's own short-lived workers, unless the user
        # set it.
        cfg = {} if "MALLOC_TRIM_THRESHOLD_" in os.environ else {
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
        with dask.config.set(cfg):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
    client = Client(cluster)
    return DaskExecutor(client, owned=[client, cluster])
