"""Batch jobs over image collections and huge images, on one machine or a Dask cluster.

Two kinds of scale (issue 8, SPEC §6):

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
  and whose output still has the recorded SHA-256; everything else is done again.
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

See ``docs/scale.md`` for cluster set-up and the settings that matter.
"""

from __future__ import annotations

import contextlib
import glob as _glob
import hashlib
import importlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import io as vio
from ._errors import VeilError
from ._validate import check_bool, check_choice, check_finite, check_int, check_scalar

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

MANIFEST_NAME = "manifest.jsonl"
TABLE_NAME = "features.parquet"
PARTS_DIR = "parts"

# Exceptions from a task that are about the machinery, not the image: resubmit those.
_MAX_RESUBMITS = 2


# --------------------------------------------------------------------------------------------
# Parameter distributions
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Uniform:
    """A parameter drawn uniformly from ``[low, high]`` for each image.

    Examples
    --------
    >>> Uniform(20, 200).sample(np.random.default_rng(0))
    134.6...
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        lo = check_scalar(self.low, "Uniform low")
        check_scalar(self.high, "Uniform high", low=lo)

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class LogUniform:
    """A positive parameter whose logarithm is uniform on ``[log low, log high]``.

    Examples
    --------
    >>> 20 <= LogUniform(20, 200).sample(np.random.default_rng(0)) <= 200
    True
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        lo = check_scalar(self.low, "LogUniform low", low=0, low_open=True)
        check_scalar(self.high, "LogUniform high", low=lo)

    def sample(self, rng: np.random.Generator) -> float:
        return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))


@dataclass(frozen=True)
class Choice:
    """A parameter drawn (with equal probabilities) from a list of values.

    Examples
    --------
    >>> Choice(("fog", "haze")).sample(np.random.default_rng(0)) in ("fog", "haze")
    True
    """

    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        if isinstance(self.values, (str, bytes)) or not isinstance(self.values, Iterable):
            raise VeilError(f"Choice values must be a sequence of values, got {self.values!r}")
        if len(tuple(self.values)) == 0:
            raise VeilError("Choice values is empty; give at least one value")
        object.__setattr__(self, "values", tuple(self.values))

    def sample(self, rng: np.random.Generator) -> Any:
        return _plain(self.values[int(rng.integers(len(self.values)))])


_DISTRIBUTIONS = (Uniform, LogUniform, Choice)


def _plain(value: Any) -> Any:
    """NumPy scalars → Python scalars (JSON-able, and equal after a JSON round trip)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def image_seed(seed: int, relpath: str) -> np.random.SeedSequence:
    """The random stream of one image: a function of ``(seed, relative path)`` only.

    The relative path is hashed (SHA-256) into the entropy of a
    :class:`numpy.random.SeedSequence`, so draws do not depend on the order in which images
    are listed or processed.

    Examples
    --------
    >>> a = image_seed(0, "a/b.png").generate_state(1)[0]
    >>> b = image_seed(0, "a/b.png").generate_state(1)[0]
    >>> bool(a == b), bool(a == image_seed(1, "a/b.png").generate_state(1)[0])
    (True, False)
    """
    seed = check_int(seed, "seed", minimum=0)
    if not isinstance(relpath, (str, os.PathLike)):
        raise VeilError(f"relpath must be a relative path (str), got {relpath!r}")
    digest = hashlib.sha256(Path(relpath).as_posix().encode("utf-8")).digest()
    return np.random.SeedSequence([seed, int.from_bytes(digest[:16], "little")])


def image_params(params: Mapping[str, Any] | None, seed: int, relpath: str) -> dict[str, Any]:
    """Resolve the parameters of one image: fixed values kept, distributions sampled.

    Parameters
    ----------
    params : mapping or None
        Name → fixed value, or a :class:`Uniform` / :class:`LogUniform` / :class:`Choice`.
    seed : int
        The batch seed (non-negative).
    relpath : str
        The image's path relative to the input root (the second half of its seed).

    Returns
    -------
    dict
        Name → value, JSON-serialisable for plain values.

    Examples
    --------
    >>> p = {"medium": "fog", "visibility": Uniform(20, 200)}
    >>> image_params(p, 0, "x.png") == image_params(p, 0, "x.png")
    True
    >>> image_params(p, 0, "x.png")["medium"]
    'fog'
    """
    out: dict[str, Any] = {}
    if params is not None and not isinstance(params, Mapping):
        raise VeilError(f"params must be a mapping name -> value or distribution, got "
                        f"{params!r}")
    if not params:
        return out
    rng = np.random.default_rng(image_seed(seed, relpath))
    # Sorted names: the draws do not depend on the order of the mapping either.
    for name in sorted(params):
        value = params[name]
        out[name] = value.sample(rng) if isinstance(value, _DISTRIBUTIONS) else _plain(value)
    return out


# --------------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """A named unit of work that :func:`run` applies to every image.

    Attributes
    ----------
    name : str
        The name used in :func:`run` and ``veil batch NAME``.
    func : callable or str
        ``kind="image"``: ``func(image, **params) -> image`` (an image array in the file's
        dtype in, an image array out). ``kind="table"``: ``func(images, **params) -> (N, F)``
        (a list of the chunk's images; one feature row per image; a
        :class:`pandas.DataFrame` names its columns). A string
        ``"module:attribute"`` is imported on the worker when the job runs, so a missing
        module fails that job only.
    kind : {"image", "table"}
        One output image per input, or one row of a Parquet table per input.
    chunk_size : int
        Images per Dask task (large for cheap table jobs, to amortise task overhead).
    as_gray : bool
        Read inputs as luminance (float64 in [0, 1]) instead of in their native dtype.
    seeded : bool
        Pass ``seed=`` (an integer derived from the batch seed and the image path) to
        ``func``, for jobs with randomness of their own.
    description : str
        One line for ``--help`` and :func:`jobs`.
    check : callable, optional
        ``check(params)`` run in the client on the first image's parameters before any work
        starts; raises :class:`VeilError` for a configuration that cannot work at all.
    """

    name: str
    func: Callable[..., Any] | str
    kind: str = "image"
    chunk_size: int = 1
    as_gray: bool = False
    seeded: bool = False
    description: str = ""
    check: Callable[[dict[str, Any]], None] | None = None

    def __post_init__(self) -> None:
        check_choice(self.kind, "kind", ("image", "table"))
        check_int(self.chunk_size, "chunk_size", minimum=1)
        if not (callable(self.func) or (isinstance(self.func, str) and ":" in self.func)):
            raise VeilError(f"func must be a callable or 'module:attribute', got {self.func!r}")


_JOBS: dict[str, Job] = {}


def register_job(name: str, func: Callable[..., Any] | str, *, kind: str = "image",
                 chunk_size: int | None = None, as_gray: bool = False, seeded: bool = False,
                 description: str = "", check: Callable[[dict[str, Any]], None] | None = None,
                 replace: bool = False) -> Job:
    """Register a custom job for :func:`run` (and ``veil batch`` in the same process).

    Parameters
    ----------
    name : str
        Job name; must not shadow a built-in or earlier job unless ``replace=True``.
    func : callable or str
        See :class:`Job`. A callable is shipped to the workers by pickling (cloudpickle), so
        it must be importable there by module name, or defined in ``__main__``; a string
        ``"package.module:function"`` is imported on the worker.
    kind, chunk_size, as_gray, seeded, description, check
        See :class:`Job`; ``chunk_size`` defaults to 1 image per task for image jobs and 256
        for table jobs.

    Returns
    -------
    Job
        The registered job.

    Raises
    ------
    VeilError
        Empty or taken name, bad ``kind`` or ``func``.

    Examples
    --------
    >>> job = register_job("invert_demo", lambda im: 255 - im, replace=True)
    >>> job.kind, "invert_demo" in jobs()
    ('image', True)
    """
    if not isinstance(name, str) or not name.strip():
        raise VeilError(f"name must be a non-empty string, got {name!r}")
    as_gray = check_bool(as_gray, "as_gray")
    seeded = check_bool(seeded, "seeded")
    replace = check_bool(replace, "replace")
    if name in _JOBS and not replace:
        raise VeilError(f"job {name!r} is already registered; pass replace=True to replace it")
    if chunk_size is None:
        chunk_size = 256 if kind == "table" else 1
    job = Job(name, func, kind=kind, chunk_size=chunk_size, as_gray=as_gray, seeded=seeded,
              description=description, check=check)
    _JOBS[name] = job
    return job


def jobs() -> dict[str, Job]:
    """The registered jobs, name → :class:`Job` (built-ins first).

    Examples
    --------
    >>> [name for name in ("simulate", "restore", "describe") if name in jobs()]
    ['simulate', 'restore', 'describe']
    """
    return dict(_JOBS)


def _resolve(func: Callable[..., Any] | str) -> Callable[..., Any]:
    if callable(func):
        return func
    module, _, attr = func.partition(":")
    try:
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise VeilError(f"job function {func!r} is not available ({type(exc).__name__}: "
                        f"{exc})") from None
    return obj


def _split_medium(func: Callable[..., Any], params: dict[str, Any]) -> tuple[Any, dict]:
    """``medium=NAME`` plus the rest → (``media.preset(NAME, **overrides)``, call keywords).

    Parameters that ``func`` (``simulate.medium`` / ``restore.medium``) accepts are passed to
    it; all others override the preset (e.g. ``visibility=``). A string ``depth`` is the
    path of a depth map (``.npy`` or an image file, metres).
    """
    import inspect

    from . import media

    params = dict(params)
    name = params.pop("medium")
    accepted = set(inspect.signature(func).parameters) - {"image", "medium"}
    call = {k: params.pop(k) for k in list(params) if k in accepted}
    if isinstance(call.get("depth"), str):
        path = Path(call["depth"]).expanduser()
        call["depth"] = (np.load(path, allow_pickle=False) if path.suffix.lower() == ".npy"
                         else vio.read_image(path)).astype(np.float64)
    return media.preset(name, **params), call


def _check_medium(func_name: str, params: Mapping[str, Any]) -> None:
    """Fail fast (before any worker starts) on a medium job that cannot run at all."""
    if "medium" not in params:
        if not {"T", "q"} <= set(params):
            raise VeilError(f"{func_name.split('.')[-1]} needs medium=NAME (--medium), or T= "
                            "and q= (--T, --q); got " + (", ".join(sorted(params)) or
                                                         "no parameters"))
        # An unknown keyword would fail every image alike: say so before the run.
        from . import restore, simulate

        func = simulate.weather if func_name.startswith("veil.simulate") else restore.unweather
        _check_keywords(func, params, func_name.split(".")[1])
        return
    module = importlib.import_module(func_name.rsplit(".", 1)[0])
    _split_medium(module.medium, dict(params))  # unknown preset or keyword: fail before the run


def _fft_threads() -> int:
    """FFT threads for a job: the worker's own thread count on Dask, all cores otherwise.

    scipy.fft's ``workers=-1`` inside each of N single-threaded worker processes would run
    N × cores threads on the machine's cores (oversubscription).
    """
    try:
        from distributed import get_worker

        return max(1, int(get_worker().state.nthreads))
    except Exception:
        return -1


def _check_keywords(func: Callable[..., Any], params: Mapping[str, Any], job: str) -> None:
    import inspect

    accepted = [n for n, p in inspect.signature(func).parameters.items()
                if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n != "image"]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise VeilError(f"{job}: unknown parameter(s) {', '.join(unknown)}; accepted: "
                        + ", ".join(accepted))


def simulate_image(image: np.ndarray, **params: Any) -> np.ndarray:
    """The ``"simulate"`` job on one image.

    With ``medium=NAME`` (a :func:`veil.media.preset` name; other parameters such as
    ``visibility=`` override the preset, ``depth=`` / ``layers=`` go to the simulation):
    :func:`veil.simulate.medium`. Without ``depth=`` (and for a medium with no distance of
    its own), the depth is :func:`veil.data.ground_plane_depth` with its defaults — a flat
    road seen by a level camera 1.5 m high, sky above 40 % of the height — as in
    :mod:`veil.augment`. Otherwise ``T=`` and ``q=`` (plus any keyword of
    :func:`veil.simulate.weather`): :func:`veil.simulate.weather`.

    Raises
    ------
    VeilError
        Neither ``medium`` nor ``T`` and ``q`` given, or bad values (from the simulation).
    """
    from . import simulate

    if "medium" in params:
        medium, call = _split_medium(simulate.medium, params)
        if (call.get("depth") is None and getattr(medium, "distance", None) is None
                and getattr(medium, "thickness", None) is None):
            # No scene distance: the documented synthetic road scene of veil.augment
            # (veil.data.ground_plane_depth defaults), so `--medium fog` alone works.
            from .data import ground_plane_depth

            call["depth"] = ground_plane_depth(np.shape(image))
        return simulate.medium(image, medium, **call)
    if "T" not in params or "q" not in params:
        raise VeilError("simulate needs medium=NAME, or T= and q= (weather); got "
                        + (", ".join(sorted(params)) or "no parameters"))
    params = dict(params)
    params.setdefault("workers", _fft_threads())
    _check_keywords(simulate.weather, params, "simulate")
    return simulate.weather(image, params.pop("T"), params.pop("q"), **params)


def restore_image(image: np.ndarray, **params: Any) -> np.ndarray:
    """The ``"restore"`` job on one image.

    With ``medium=NAME`` (see :func:`simulate_image`): :func:`veil.restore.medium`, whose
    ``.image`` is kept. Otherwise ``T=`` and ``q=``: :func:`veil.restore.unweather`.

    Raises
    ------
    VeilError
        Neither ``medium`` nor ``T`` and ``q`` given, or bad values (from the restoration).
    """
    from . import restore

    if "medium" in params:
        medium, call = _split_medium(restore.medium, params)
        restored: Any = restore.medium(image, medium, **call)
        return np.asarray(getattr(restored, "image", restored))
    if "T" not in params or "q" not in params:
        raise VeilError("restore needs medium=NAME, or T= and q= (weather); got "
                        + (", ".join(sorted(params)) or "no parameters"))
    params = dict(params)
    params.setdefault("workers", _fft_threads())
    _check_keywords(restore.unweather, params, "restore")
    result: Any = restore.unweather(image, params.pop("T"), params.pop("q"), **params)
    return np.asarray(getattr(result, "image", result))


def describe_images(images: Sequence[np.ndarray] | np.ndarray, *, family: str = "central",
                    orders: Any = None, n: int = 1) -> Any:
    """The ``"describe"`` job on a chunk of images: :func:`veil.matching.describe`.

    ``images`` is a list of 2-D (gray) or 3-D (colour, converted with
    :func:`veil.io.to_gray`) arrays, or an ``(N, H, W)`` array; :func:`veil.matching.describe`
    stacks same-sized images and computes them with one batched moment product. Returns a
    :class:`pandas.DataFrame` whose columns are the descriptor's ``feature_names``
    (``"P(6,3)"``, ...). ``family`` defaults to ``"central"``, like
    :func:`veil.matching.describe`.
    """
    from . import matching

    if isinstance(orders, list):
        orders = [tuple(o) if isinstance(o, list) else o for o in orders]
    if not isinstance(images, np.ndarray):
        # Colour → luminance here; gray images stay in their dtype, converted to float once
        # by describe (reading them as float first would cost a second pass).
        images = [vio.to_gray(im) if np.ndim(im) == 3 else im for im in images]
    import pandas as pd

    descriptor = matching.Descriptor(family, orders=orders, n=n)
    features = np.asarray(matching.describe(images, descriptor), dtype=np.float64)
    return pd.DataFrame(features, columns=list(descriptor.feature_names))


def _check_simulate(params: dict[str, Any]) -> None:
    _check_medium("veil.simulate.medium", params)


def _check_restore(params: dict[str, Any]) -> None:
    _check_medium("veil.restore.medium", params)


register_job("simulate", "veil.batch:simulate_image", check=_check_simulate,
             description="simulate a medium (medium=NAME, depth=) or weather (T=, q=) on "
             "each image")
register_job("restore", "veil.batch:restore_image", check=_check_restore,
             description="restore each image (medium=NAME, or T=, q=)")
register_job("describe", "veil.batch:describe_images", kind="table", chunk_size=500,
             description="invariant descriptors of each image into a Parquet "
             "table (family=, orders=, n=)")


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------

_GLOB_CHARS = set("*?[")


def _is_image(path: Path) -> bool:
    return path.suffix.lower() in vio.IMAGE_SUFFIXES and not path.name.startswith(".")


def collect_inputs(inputs: str | os.PathLike | Sequence[str | os.PathLike],
                   ) -> tuple[Path, list[Path]]:
    """List the input images and the root their relative paths are taken from.

    Parameters
    ----------
    inputs : str, path-like or sequence of them
        A folder (searched recursively for the suffixes in :data:`veil.io.IMAGE_SUFFIXES`;
        hidden files are skipped), a glob pattern (``"photos/**/*.jpg"``), a list file (any
        other suffix: one path per line, relative to the list file's folder; blank lines and
        ``#`` comments ignored), a single image, or a sequence of image paths.

    Returns
    -------
    root : Path
        The folder relative paths are measured from (the folder itself, the glob's fixed
        prefix, the list file's folder, or the common folder of the paths).
    files : list of Path
        Absolute paths, sorted, without duplicates. Listed files need not exist: a missing
        one fails in the batch (and is reported) instead of stopping it.

    Raises
    ------
    VeilError
        Nothing found, or a missing folder, list file or pattern.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for name in ("a.png", "sub/b.png", "notes.txt"):
    ...     (d / name).parent.mkdir(exist_ok=True); (d / name).touch()
    >>> root, files = collect_inputs(d)
    >>> [f.relative_to(root).as_posix() for f in files]
    ['a.png', 'sub/b.png']
    """
    if isinstance(inputs, (str, os.PathLike)):
        text = os.fspath(inputs)
        path = Path(text).expanduser()
        if path.is_dir():
            root = path.resolve()
            files = [p for p in root.rglob("*") if p.is_file() and _is_image(p)
                     and not any(part.startswith(".") for part in p.relative_to(root).parts)]
            if not files:
                raise VeilError(f"inputs {text!r}: no images in that folder (accepted "
                                "suffixes: " + ", ".join(vio.IMAGE_SUFFIXES) + ")")
            return root, sorted(files)
        if _GLOB_CHARS & set(text):
            files = [Path(p).resolve() for p in _glob.glob(text, recursive=True)]
            files = [p for p in files if p.is_file() and _is_image(p)]
            if not files:
                raise VeilError(f"inputs {text!r}: the pattern matches no image files")
            parts = Path(text).parts
            fixed = [p for p in parts[:next(i for i, p in enumerate(parts)
                                            if _GLOB_CHARS & set(p))]]
            root = Path(*fixed).resolve() if fixed else Path.cwd().resolve()
            return root, sorted(set(files))
        if not path.exists():
            raise VeilError(f"inputs {text!r}: no such file, folder or pattern")
        if path.suffix.lower() in vio.IMAGE_SUFFIXES:
            path = path.resolve()
            return path.parent, [path]
        base = path.resolve().parent
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise VeilError(f"inputs {text!r}: not a readable list file ({exc})") from None
        entries = [ln.strip() for ln in lines]
        listed = [Path(e).expanduser() for e in entries if e and not e.startswith("#")]
        if not listed:
            raise VeilError(f"inputs {text!r}: the list file names no images")
        files = sorted({(p if p.is_absolute() else base / p).resolve() for p in listed})
        return _common_root(files), files
    try:
        seq = [Path(os.fspath(p)).expanduser().resolve() for p in inputs]
    except TypeError:
        raise VeilError("inputs must be a folder, a glob, a list file or a sequence of paths, "
                        f"got {type(inputs).__name__}") from None
    if not seq:
        raise VeilError("inputs is an empty list; give at least one image path")
    files = sorted(set(seq))
    return _common_root(files), files


def _common_root(files: Sequence[Path]) -> Path:
    return Path(os.path.commonpath([str(f.parent) for f in files]))


def _read_params_csv(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise VeilError(f"params CSV {p}: no such file")
    try:
        df = pd.read_csv(p)
    except Exception as exc:
        raise VeilError(f"params CSV {p}: not a readable CSV ({type(exc).__name__}: {exc})"
                        ) from None
    if "path" not in df.columns:
        raise VeilError(f"params CSV {p}: needs a 'path' column; found "
                        + ", ".join(map(str, df.columns)))
    if df["path"].duplicated().any():
        dup = df["path"][df["path"].duplicated()].iloc[0]
        raise VeilError(f"params CSV {p}: path {dup!r} appears more than once")
    rows: dict[str, dict[str, Any]] = {}
    for rec in df.to_dict("records"):
        key = str(rec.pop("path"))
        # An empty cell means "use the batch value": drop NaN.
        rows[key] = {k: _plain(v) for k, v in rec.items()
                     if not (isinstance(v, float) and math.isnan(v))}
    return rows


# --------------------------------------------------------------------------------------------
# Manifest
# --------------------------------------------------------------------------------------------

def read_manifest(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """The latest record of each input in a manifest (``manifest.jsonl``).

    A last line cut short by a crash is ignored (it never completed).

    Parameters
    ----------
    path : str or path-like
        The manifest file, or the output folder that holds it.

    Returns
    -------
    dict
        Input (relative path) → its latest record (``input``, ``output``, ``job``,
        ``params``, ``status``, ``checksum``, ``error``, ``seconds``, ...).

    Raises
    ------
    VeilError
        A damaged line other than the last one (the manifest was edited or corrupted).
    """
    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    latest: dict[str, dict[str, Any]] = {}
    if not p.exists():
        return latest
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise VeilError(f"manifest {p}: not a readable text file ({_error_text(exc)})"
                        ) from None
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or not isinstance(rec.get("input"), str):
                raise json.JSONDecodeError("not a record with an 'input' path", line, 0)
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break  # an interrupted write
            raise VeilError(f"manifest {p}: line {i + 1} is not valid JSON; the manifest is "
                            "damaged (move it away to start afresh)") from None
        latest[rec["input"]] = rec
    return latest


class _Manifest:
    """Append-only JSON-lines writer; one instance, in the client process."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # A previous run killed in the middle of a line left an incomplete record (which
        # read_manifest ignores): cut it off, so that every line stays one whole record.
        if path.exists() and path.stat().st_size > 0:
            with open(path, "rb+") as fh:
                data = fh.read()
                if not data.endswith(b"\n"):
                    fh.truncate(data.rfind(b"\n") + 1)
        self._fh = open(path, "a", encoding="utf-8")

    def write(self, records: Iterable[dict[str, Any]]) -> None:
        for rec in records:
            self._fh.write(json.dumps(rec, sort_keys=True, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except (OSError, TypeError) as exc:
        raise VeilError(f"{path}: cannot be read for hashing ({_error_text(exc)})") from None
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# Tasks (run on the workers; they never raise for a bad image, they report it)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Item:
    input: str            # relative path (the manifest key)
    src: str              # absolute input path
    dst: str              # absolute output path ("" for table jobs)
    params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0


def _error_text(exc: BaseException) -> str:
    text = str(exc).strip().replace("\n", " ")
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _call(func: Callable[..., Any], job: Job, data: Any, item: _Item) -> Any:
    kwargs = dict(item.params)
    if job.seeded:
        kwargs["seed"] = item.seed
    return func(data, **kwargs)


def _image_task(job: Job, items: list[_Item]) -> list[dict[str, Any]]:
    records = []
    try:
        func = _resolve(job.func)
    except VeilError as exc:
        func, missing = None, exc
    for it in items:
        t0, c0 = time.perf_counter(), time.process_time()
        rec: dict[str, Any] = {"input": it.input, "output": None, "job": job.name,
                               "params": it.params, "checksum": None, "error": None}
        try:
            if func is None:
                raise missing
            image = vio.read_image(it.src, as_gray=job.as_gray)
            result = _call(func, job, image, it)
            Path(it.dst).parent.mkdir(parents=True, exist_ok=True)
            # The client has already decided this output is ours to (re)write.
            vio.write_image(it.dst, np.asarray(result), overwrite=True)
            rec["checksum"] = sha256_file(it.dst)
            rec["status"] = "done"
        except Exception as exc:  # one bad image must not stop the others
            rec["status"] = "failed"
            rec["error"] = _error_text(exc)
        rec["seconds"] = round(time.perf_counter() - t0, 6)
        # CPU time of the worker process (all its threads): the cost of the image whatever
        # else competes for the cores.
        rec["cpu_seconds"] = round(time.process_time() - c0, 6)
        rec["worker"] = _worker_name()
        records.append(rec)
    return records


def _table_task(job: Job, items: list[_Item]) -> dict[str, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    records: list[dict[str, Any]] = []
    good: list[tuple[_Item, np.ndarray]] = []
    for it in items:
        try:
            good.append((it, vio.read_image(it.src, as_gray=job.as_gray)))
        except Exception as exc:
            records.append(_table_failure(job, it, exc))
    features = None
    columns: list[str] | None = None
    try:
        func = _resolve(job.func)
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
                    f, columns = _as_table(_call(func, job, [im], it), 1)
                    rows.append(f[0])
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


def _table_failure(job: Job, it: _Item, exc: BaseException) -> dict[str, Any]:
    return {"input": it.input, "output": None, "job": job.name, "params": it.params,
            "status": "failed", "checksum": None, "error": _error_text(exc)}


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


# --------------------------------------------------------------------------------------------
# Executors: serial, or Dask (client.map + as_completed)
# --------------------------------------------------------------------------------------------

class _Serial:
    name = "serial"
    workers = 1

    def map_unordered(self, func: Callable[..., Any], job: Job, chunks: list[list[_Item]],
                      ) -> Iterator[tuple[list[_Item], Any]]:
        for chunk in chunks:
            yield chunk, func(job, chunk)

    def close(self) -> None:
        pass


class _Dask:
    def __init__(self, client: Any, owned: list[Any]) -> None:
        self.client = client
        self._owned = owned
        self.name = str(getattr(client, "scheduler", None) and client.scheduler.address)
        try:
            self.workers = max(1, sum(client.nthreads().values()))
        except Exception:
            self.workers = 1

    def map_unordered(self, func: Callable[..., Any], job: Job, chunks: list[list[_Item]],
                      ) -> Iterator[tuple[list[_Item], Any]]:
        from distributed import as_completed

        if not chunks:
            return
        tag = uuid.uuid4().hex[:8]
        keys = [f"veil-{job.name}-{tag}-{i}" for i in range(len(chunks))]
        futures = self.client.map(func, [job] * len(chunks), chunks, key=keys, pure=False)
        chunk_of = {f.key: c for f, c in zip(futures, chunks)}
        lost: list[tuple[str, list[_Item]]] = []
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
            for n in range(1, _MAX_RESUBMITS + 1):
                new = self.client.submit(func, job, chunk, key=f"{key}-retry{n}", pure=False)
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
        for obj in self._owned:
            with contextlib.suppress(Exception):
                obj.close()


def _executor(scheduler: Any, workers: int | None) -> _Serial | _Dask:
    if scheduler == "serial":
        return _Serial()
    from distributed import Client, LocalCluster

    if scheduler is not None and not isinstance(scheduler, str):
        if isinstance(scheduler, Client):
            return _Dask(scheduler, owned=[])
        raise VeilError(f"scheduler must be None, 'serial', 'threads', 'processes', "
                        f"'tcp://HOST:PORT' or a distributed.Client, got {scheduler!r}")
    if isinstance(scheduler, str) and "://" in scheduler:
        import dask

        try:
            client = Client(scheduler, timeout=dask.config.get("distributed.comm.timeouts.connect"))
        except Exception as exc:
            raise VeilError(f"scheduler={scheduler!r}: cannot connect to a Dask scheduler "
                            f"there ({_error_text(exc)})") from None
        return _Dask(client, owned=[client])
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
        # image temporary is a fresh, page-faulted mmap: measured 1.2-2x more CPU per image
        # (docs/scale.md). Unset it for veil's own short-lived workers, unless the user set it.
        cfg = {} if "MALLOC_TRIM_THRESHOLD_" in os.environ else {
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
        with dask.config.set(cfg):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
    client = Client(cluster)
    return _Dask(client, owned=[client, cluster])


# --------------------------------------------------------------------------------------------
# run()
# --------------------------------------------------------------------------------------------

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
        outputs are skipped, and an existing file that the manifest does not know fails.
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
        Unknown job, no inputs, bad parameters, outputs inside the inputs' paths, or a
        sampled / CSV parameter for a table job (whose parameters must be fixed).

    Notes
    -----
    An image is *skipped* when its latest manifest record is ``"done"`` for the same job and
    parameters and its output (or its table part) still has the recorded SHA-256. An output
    recorded for *other* parameters fails with an error naming ``overwrite``. Results are
    bit-for-bit the same whatever the scheduler, since each image is processed by the same
    deterministic function with parameters fixed before scheduling.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from veil.io import write_image
    >>> src, dst = pathlib.Path(tempfile.mkdtemp()), pathlib.Path(tempfile.mkdtemp())
    >>> for i in range(3):
    ...     _ = write_image(src / f"im{i}.png", np.full((4, 4), 10 * i, np.uint8))
    >>> _ = register_job("invert_demo", lambda im: 255 - im, replace=True)
    >>> r = run("invert_demo", src, dst, scheduler="serial", progress=False)
    >>> r.done, r.failed
    (3, 0)
    >>> run("invert_demo", src, dst, scheduler="serial", progress=False).skipped
    3
    """
    if not isinstance(job, str) or job not in _JOBS:
        raise VeilError(f"job={job!r} is not registered; choose one of "
                        + ", ".join(repr(j) for j in _JOBS))
    spec = _JOBS[job]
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

    csv_rows = _read_params_csv(params_csv) if params_csv is not None else {}
    if spec.kind == "table" and (csv_rows or any(isinstance(v, _DISTRIBUTIONS)
                                                 for v in (params or {}).values())):
        raise VeilError(f"job {job!r} builds one table: its parameters must be fixed values "
                        "(no ranges, choices or params CSV)")

    items = _plan(spec, root, files, out_dir, params, csv_rows, seed, suffix)
    if spec.check is not None:
        spec.check(dict(items[0].params))
    manifest_path = out_dir / MANIFEST_NAME
    previous = read_manifest(manifest_path)
    table_path = out_dir / TABLE_NAME if spec.kind == "table" else None
    if table_path is not None and table_path.exists() and not previous and not overwrite:
        raise VeilError(f"{table_path}: already exists and no manifest records it; pass "
                        "overwrite=True (--overwrite) to replace it")

    todo, skipped, conflicts = _triage(spec, items, previous, out_dir, overwrite)
    failures: list[tuple[str, str]] = []
    manifest = _Manifest(manifest_path)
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
        manifest.write({"input": it.input, "output": _out_rel(it, out_dir), "job": spec.name,
                        "params": it.params, "status": "pending", "checksum": None,
                        "error": None, "time": now} for it in todo)
        chunks = _chunks(spec, todo, chunk)
        if chunks:
            # Table jobs (describe) are PNG decoding and BLAS, both GIL-free: a thread pool
            # skips the worker start-up and the pickling of results (10 000 x 256² here:
            # 996 images/s on 2 threads vs 846 on 2 processes, docs/scale.md).
            executor = _executor("threads" if scheduler is None and spec.kind == "table"
                                 else scheduler, workers)
            name = executor.name
            bar = _progress(len(todo), spec.name, progress)
            try:
                task = _image_task if spec.kind == "image" else _table_task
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
          suffix: str | None) -> list[_Item]:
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
        items.append(_Item(rel, str(f), dst, p, img_seed))
    try:
        for it in items:
            json.dumps(it.params, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise VeilError(f"params must be JSON-serialisable numbers, strings or lists "
                        f"(they are recorded in the manifest): {exc}") from None
    return items


def _out_rel(it: _Item, out_dir: Path) -> str | None:
    return Path(it.dst).relative_to(out_dir).as_posix() if it.dst else None


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _triage(spec: Job, items: list[_Item], previous: dict[str, dict[str, Any]],
            out_dir: Path, overwrite: bool,
            ) -> tuple[list[_Item], list[_Item], list[tuple[_Item, str]]]:
    todo, skipped, conflicts = [], [], []
    part_sums: dict[str, str | None] = {}
    for it in items:
        rec = previous.get(it.input)
        if overwrite:
            todo.append(it)
            continue
        if rec is None:
            if it.dst and Path(it.dst).exists():
                conflicts.append((it, f"{it.dst}: already exists and the manifest does not "
                                      "record it; pass overwrite=True (--overwrite) to "
                                      "replace it"))
            else:
                todo.append(it)
            continue
        same = rec.get("job") == spec.name and _same(rec.get("params"), it.params)
        if rec.get("status") == "done" and not same:
            conflicts.append((it, f"{it.input}: done earlier with job {rec.get('job')!r} and "
                                  f"params {rec.get('params')}; pass overwrite=True "
                                  "(--overwrite) to redo it with the new ones"))
            continue
        if rec.get("status") == "done" and _verified(rec, it, out_dir, part_sums):
            skipped.append(it)
        else:
            todo.append(it)  # pending / failed / corrupted: ours to redo
    return todo, skipped, conflicts


def _verified(rec: dict[str, Any], it: _Item, out_dir: Path,
              part_sums: dict[str, str | None]) -> bool:
    target = out_dir / (rec.get("part") or rec.get("output") or "")
    if target == out_dir or not rec.get("checksum"):
        return False
    key = str(target)
    if key not in part_sums:
        part_sums[key] = sha256_file(target) if target.is_file() else None
    return part_sums[key] == rec["checksum"]


def _chunks(spec: Job, todo: list[_Item], size: int) -> list[list[_Item]]:
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def _records(spec: Job, chunk: list[_Item], result: Any, out_dir: Path,
             ) -> list[dict[str, Any]]:
    now = time.time()
    if isinstance(result, BaseException):  # the machinery gave up on this chunk
        err = _error_text(result)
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
    parts.mkdir(exist_ok=True)
    rel = f"{PARTS_DIR}/part-{uuid.uuid4().hex}.parquet"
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
    vio.atomic_write(table_path, lambda tmp: pq.write_table(table, tmp), overwrite=True)


def _progress(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="img", disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)


# --------------------------------------------------------------------------------------------
# Huge images: dask.array with overlap
# --------------------------------------------------------------------------------------------

_CHUNKED_SUFFIXES = (".zarr", ".tif", ".tiff", ".npy")


class _ChunkFile:
    """A picklable, lazily opened view of a chunked image file (a path, not a handle).

    Every read / write opens the file, so that a task graph holding it can travel to Dask
    worker processes (open TIFF and Zarr handles hold locks that do not pickle). On a
    cluster the path must be on a file system every worker sees.
    """

    def __init__(self, path: str, kind: str, shape: tuple[int, ...], dtype: Any) -> None:
        self.path, self.kind = path, kind
        self.shape, self.dtype, self.ndim = tuple(shape), np.dtype(dtype), len(shape)

    def _open(self, mode: str) -> Any:
        if self.kind == "zarr":
            import zarr

            return contextlib.nullcontext(zarr.open_array(self.path, mode=mode))
        if self.kind == "npy":
            return contextlib.nullcontext(np.load(self.path, mmap_mode=mode))  # type: ignore[arg-type]
        import tifffile
        import zarr

        store = tifffile.imread(self.path, aszarr=True)
        return _closing(zarr.open_array(store, mode="r"), store)

    def __getitem__(self, key: Any) -> np.ndarray:
        with self._open("r") as a:
            return np.asarray(a[key])

    def __setitem__(self, key: Any, value: np.ndarray) -> None:
        with self._open("r+") as a:
            a[key] = value
            if self.kind == "npy":
                a.flush()


@contextlib.contextmanager
def _closing(arr: Any, store: Any) -> Iterator[Any]:
    try:
        yield arr
    finally:
        store.close()


def _open_chunked(src: str | os.PathLike | np.ndarray, chunks: int) -> Any:
    import dask.array as da

    if isinstance(src, np.ndarray):
        if src.dtype.kind not in "biuf":
            raise VeilError(f"src must be a real numeric array, got dtype {src.dtype}")
        check_finite(src, "src")
        return da.from_array(src, chunks=_chunk_spec(src.shape, chunks))
    if not isinstance(src, (str, os.PathLike)):
        raise VeilError(f"src must be an array or a .zarr/.tif/.npy path, got {src!r}")
    p = Path(src)
    if not p.exists():
        raise VeilError(f"{p}: no such file or Zarr store")
    suffix = p.suffix.lower()
    try:
        if suffix == ".zarr":
            import zarr

            z = zarr.open_array(str(p), mode="r")
            view = _ChunkFile(str(p), "zarr", z.shape, z.dtype)
        elif suffix in (".tif", ".tiff"):
            import tifffile

            with tifffile.TiffFile(str(p)) as tif:
                series = tif.series[0]
                view = _ChunkFile(str(p), "tiff", series.shape, series.dtype)
        elif suffix == ".npy":
            m = np.load(p, mmap_mode="r")
            view = _ChunkFile(str(p), "npy", m.shape, m.dtype)
        else:
            raise VeilError(f"{p}: chunked images must be .zarr, .tif/.tiff or .npy, got "
                            f"{suffix!r}")
    except VeilError:
        raise
    except Exception as exc:
        raise VeilError(f"{p}: not a readable chunked image ({_error_text(exc)})") from None
    return da.from_array(view, chunks=_chunk_spec(view.shape, chunks), lock=False,
                         asarray=True, meta=np.empty((0,) * view.ndim, view.dtype))


def _chunk_spec(shape: tuple[int, ...], chunks: int) -> tuple[int, ...]:
    if len(shape) not in (2, 3):
        raise VeilError(f"a chunked image must be (H, W) or (H, W, C), got shape {shape}")
    if 0 in shape:
        raise VeilError(f"the chunked image is empty (shape {shape})")
    return (chunks, chunks) + ((shape[2],) if len(shape) == 3 else ())


def map_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None,
                func: Callable[[np.ndarray], np.ndarray], *, radius: int,
                chunks: int = 2048, boundary: str = "symmetric", dtype: Any = None,
                overwrite: bool = False, scheduler: Any = None, tile: int = 256,
                ) -> Path | np.ndarray:
    """Apply a local image operation to an image larger than memory, tile by tile.

    Each chunk is extended by ``radius`` pixels of its neighbours
    (:func:`dask.array.map_overlap`), processed by ``func``, and cropped back. When the
    result at a pixel depends only on input pixels within ``radius`` (a convolution with a
    kernel of that radius), the output equals ``func`` on the whole image up to
    floating-point rounding — whatever ``func`` does at its own array borders, since those
    pixels are cropped away. At the true image edges the image is first padded by ``radius``
    with :func:`numpy.pad` mode ``boundary``; choose the mode ``func`` itself uses at its
    borders (``"symmetric"`` = SciPy's ``mode="reflect"``, ``d c b a | a b c d``), and the
    edge pixels match too.

    Parameters
    ----------
    src : str, path-like or ndarray
        ``.zarr`` store (zarr 3), ``.tif``/``.tiff`` (tiled or not; read through
        ``tifffile``'s Zarr interface, without loading it), ``.npy`` (memory-mapped), or an
        array.
    dst : str, path-like or None
        ``.zarr``, ``.tif``/``.tiff`` (tiled, ``tile`` × ``tile``) or ``.npy``, written
        atomically (to a temporary name, then renamed); ``None`` returns the array (small
        images only — for tests).
    func : callable
        ``func(block) -> block`` of the same shape.
    radius : int
        Reach of ``func`` in pixels (kernel radius); the overlap depth.
    chunks : int
        Chunk side in pixels (the memory per task is about ``(chunks + 2 radius)²`` pixels
        times the working copies ``func`` makes).
    boundary : str
        :func:`numpy.pad` mode at the true image edges: ``"symmetric"``, ``"reflect"``,
        ``"edge"``, ``"wrap"`` or ``"constant"`` (zeros).
    dtype : dtype, optional
        dtype of the result (default: the input's, as for veil's simulations).
    overwrite : bool
        Replace an existing ``dst``.
    scheduler : None, str or distributed.Client
        Dask scheduler for the computation (``None``: Dask's default threads, or the active
        ``distributed`` client).
    tile : int
        Tile side of a TIFF output.

    Returns
    -------
    Path or ndarray
        ``dst``, or the result when ``dst`` is None.

    Raises
    ------
    VeilError
        Unknown format, existing ``dst`` without ``overwrite``, bad ``radius`` / ``chunks``.

    Examples
    --------
    >>> from scipy import ndimage
    >>> im = np.random.default_rng(0).random((50, 40))
    >>> box = lambda b: ndimage.uniform_filter(b, 5, mode="reflect")
    >>> out = map_chunked(im, None, box, radius=2, chunks=16)
    >>> bool(np.allclose(out, box(im)))
    True
    """
    import dask.array as da

    if not callable(func):
        raise VeilError(f"func must be a callable block -> block, got {func!r}")
    radius = check_int(radius, "radius", minimum=0)
    chunks = check_int(chunks, "chunks", minimum=max(16, radius))
    tile = check_int(tile, "tile", minimum=16)
    overwrite = check_bool(overwrite, "overwrite")
    check_choice(boundary, "boundary", ("symmetric", "reflect", "edge", "wrap", "constant"))
    target = None if dst is None else Path(dst)
    if target is not None:
        if target.suffix.lower() not in _CHUNKED_SUFFIXES:
            raise VeilError(f"{target}: chunked outputs must be .zarr, .tif/.tiff or .npy")
        if target.exists() and not overwrite:
            raise VeilError(f"{target}: already exists; pass overwrite=True (--overwrite) to "
                            "replace it")
    arr = _open_chunked(src, chunks)
    out_dtype = arr.dtype if dtype is None else np.dtype(dtype)
    h, w = arr.shape[:2]
    if radius > 0:
        pad = [(radius, radius), (radius, radius)] + [(0, 0)] * (arr.ndim - 2)
        if radius >= min(h, w):
            # dask pads by at most the array's own size; an image side shorter than the
            # overlap is small, so pad it in memory (NumPy repeats the reflection).
            np_mode: Any = boundary      # one of NumPy's pad modes (checked above)
            padded = da.from_array(np.pad(np.asarray(arr), pad, mode=np_mode))
        else:
            padded = da.pad(arr, pad, mode=boundary)
        # Chunks of the padded array: interior chunks of `chunks` plus the padding glued to
        # the outer ones, so no chunk is thinner than the overlap.
        spec = tuple(_pad_chunks(n, chunks, radius) for n in (h, w))
        padded = padded.rechunk(spec + ((arr.shape[2],) if arr.ndim == 3 else ()))
        depth = {0: radius, 1: radius} | ({2: 0} if arr.ndim == 3 else {})
        out = padded.map_overlap(_Cast(func, out_dtype), depth=depth, boundary="none",
                                 dtype=out_dtype, meta=np.empty((0,) * arr.ndim, out_dtype))
        out = out[radius:radius + h, radius:radius + w]
    else:
        out = arr.map_blocks(_Cast(func, out_dtype), dtype=out_dtype,
                             meta=np.empty((0,) * arr.ndim, out_dtype))
    out = out.rechunk(_chunk_spec(out.shape, chunks))
    with _dask_scheduler(scheduler) as compute_kw:
        if target is None:
            return np.asarray(out.compute(**compute_kw))
        _store_chunked(out, target, tile, overwrite, compute_kw)
        return target


class _Cast:
    """``func`` with its result cast to a fixed dtype (picklable, unlike a lambda)."""

    def __init__(self, func: Callable[[np.ndarray], np.ndarray], dtype: Any) -> None:
        self.func, self.dtype = func, np.dtype(dtype)

    def __call__(self, block: np.ndarray) -> np.ndarray:
        return np.asarray(self.func(block)).astype(self.dtype, copy=False)


def _pad_chunks(n: int, chunks: int, radius: int) -> tuple[int, ...]:
    sizes = [chunks] * (n // chunks) + ([n % chunks] if n % chunks else [])
    if len(sizes) > 1 and sizes[-1] < radius:
        last = sizes.pop()
        sizes[-1] += last
    sizes[0] += radius
    sizes[-1] += radius
    return tuple(sizes)


@contextlib.contextmanager
def _dask_scheduler(scheduler: Any) -> Iterator[dict[str, Any]]:
    if scheduler is None or scheduler in ("threads", "processes", "synchronous"):
        yield {} if scheduler is None else {"scheduler": scheduler}
        return
    if scheduler == "serial":
        yield {"scheduler": "synchronous"}
        return
    from distributed import Client

    if isinstance(scheduler, Client):
        yield {"scheduler": scheduler}
        return
    if isinstance(scheduler, str) and "://" in scheduler:
        client = Client(scheduler, timeout="20s")
        try:
            yield {"scheduler": client}
        finally:
            client.close()
        return
    raise VeilError(f"scheduler={scheduler!r} is not accepted; choose None, 'serial', "
                    "'threads', 'tcp://HOST:PORT' or a distributed.Client")


def _store_chunked(out: Any, target: Path, tile: int, overwrite: bool,
                   compute_kw: dict[str, Any]) -> None:
    suffix = target.suffix.lower()
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.exists():
        raise VeilError(f"{target}: folder {parent} does not exist")
    if suffix == ".zarr":
        import zarr

        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
        try:
            store = tmp / "data.zarr"
            zarr.create_array(str(store), shape=out.shape, dtype=out.dtype,
                              chunks=tuple(c[0] for c in out.chunks))
            # Blocks align with the Zarr chunks: disjoint writes, no lock needed.
            out.store(_ChunkFile(str(store), "zarr", out.shape, out.dtype), lock=False,
                      **compute_kw)
            if target.exists():
                shutil.rmtree(target)
            os.replace(store, target)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return
    if suffix == ".npy":
        def write_npy(tmp: str) -> None:
            m = np.lib.format.open_memmap(tmp, mode="w+", dtype=out.dtype, shape=out.shape)
            del m  # the header and the file size are set; blocks are written by the tasks
            out.store(_ChunkFile(tmp, "npy", out.shape, out.dtype), lock=False, **compute_kw)

        vio.atomic_write(target, write_npy, overwrite=overwrite)
        return
    import tifffile

    tile = check_int(tile, "tile", minimum=16)
    tile -= tile % 16  # TIFF tiles are multiples of 16
    h, w = out.shape[:2]

    def tiles() -> Iterator[np.ndarray]:
        # One band of tile rows in memory at a time, in the order TIFF stores tiles.
        for r0 in range(0, h, tile):
            band = np.asarray(out[r0:r0 + tile].compute(**compute_kw))
            for c0 in range(0, w, tile):
                t = band[:, c0:c0 + tile]
                if t.shape[:2] != (tile, tile):
                    full = np.zeros((tile, tile, *t.shape[2:]), t.dtype)
                    full[:t.shape[0], :t.shape[1]] = t
                    t = full
                yield t

    def write_tif(tmp: str) -> None:
        tifffile.imwrite(tmp, tiles(), shape=out.shape, dtype=out.dtype, tile=(tile, tile),
                         photometric="rgb" if out.ndim == 3 and out.shape[2] in (3, 4)
                         else "minisblack", bigtiff=out.nbytes > 2**31)

    vio.atomic_write(target, write_tif, overwrite=overwrite)


def kernel_radius(T: float, q: float, **kernel_kw: Any) -> int:
    """Radius in pixels of the weather kernel of (T, q) (:func:`veil.simulate.weather_kernel`).

    The overlap that makes tiled simulation exact (see :func:`map_chunked`). Keywords:
    those of :func:`veil.simulate.weather_kernel` (``model``, ``pixel_angle``, ...).
    """
    from . import simulate

    k = simulate.weather_kernel(T, q, include_direct=True, **kernel_kw)
    return int(max(k.shape) // 2)


_KERNEL_KW = ("model", "pixel_angle", "pixel_scale", "form", "energy", "max_size")


def simulate_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None, *,
                     T: float, q: float, chunks: int = 2048, overwrite: bool = False,
                     scheduler: Any = None, **params: Any) -> Path | np.ndarray:
    """:func:`veil.simulate.weather` on an image larger than memory (Zarr / tiled TIFF).

    The overlap is the radius of the weather kernel (:func:`kernel_radius`), so the result
    equals ``simulate.weather`` of the whole image up to rounding (see :func:`map_chunked`);
    the image edges use the same symmetric (SciPy ``"reflect"``) padding as
    :func:`veil.simulate.convolve`.

    Parameters
    ----------
    src, dst
        See :func:`map_chunked`.
    T, q : float
        Optical thickness and forward-scattering parameter (SPEC §4).
    chunks, overwrite, scheduler
        See :func:`map_chunked`.
    **params
        Further keywords of :func:`veil.simulate.weather` (``model``, ``pixel_angle``, ...).

    Returns
    -------
    Path or ndarray
        ``dst``, or the result when ``dst`` is None.
    """
    from . import simulate

    kernel_kw = {k: v for k, v in params.items() if k in _KERNEL_KW}
    radius = kernel_radius(T, q, **kernel_kw)
    params.setdefault("workers", 1)  # Dask runs the tiles in parallel already

    def block(b: np.ndarray) -> np.ndarray:
        return simulate.weather(b, T, q, **params)

    return map_chunked(src, dst, block, radius=radius, chunks=chunks, boundary="symmetric",
                       overwrite=overwrite, scheduler=scheduler)


def restore_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None, *,
                    T: float, q: float, balance: float = 1e-3, chunks: int = 2048,
                    depth: int | None = None, overwrite: bool = False, scheduler: Any = None,
                    **params: Any) -> Path | np.ndarray:
    """:func:`veil.restore.unweather` on an image larger than memory (Zarr / tiled TIFF).

    Each tile is restored with a Wiener (or Tikhonov) filter of *fixed* ``balance``, extended
    by ``depth`` pixels of its neighbours, and cropped back (:func:`map_chunked`).

    Warnings
    --------
    Deconvolution is not a local operation: the inverse filter's impulse response decays but
    never ends (the slower, the smaller the direct part ``e^{−T}`` and ``balance``), so the
    tiled result matches the whole-image :func:`veil.restore.unweather` with the same
    ``balance`` only approximately, and the difference shrinks as ``depth`` grows (measured in
    ``docs/scale.md`` and the tests). The default Wiener filter of :func:`unweather`
    (``balance=None``) estimates the signal spectrum from the whole image, which a tile
    cannot see: here ``balance`` must be a number. Richardson–Lucy would need an overlap of
    one kernel radius per iteration and is not offered.

    Parameters
    ----------
    src, dst, chunks, overwrite, scheduler
        See :func:`map_chunked`.
    T, q : float
        Weather parameters of the image.
    balance : float
        Regularization of the Wiener filter ``λ / (λ² + balance)`` (> 0).
    depth : int, optional
        Overlap in pixels (default: 4 × the kernel radius).
    **params
        Further keywords of :func:`veil.restore.unweather` (``model``, ``pixel_angle``,
        ``method="tikhonov"``, ...).

    Returns
    -------
    Path or ndarray
        ``dst``, or the result when ``dst`` is None.
    """
    from . import restore

    balance = check_scalar(balance, "balance", low=0.0, low_open=True)
    chunks = check_int(chunks, "chunks", minimum=16)
    method = params.pop("method", "wiener")
    check_choice(method, "method", ("wiener", "tikhonov"))
    kernel_kw = {k: v for k, v in params.items() if k in _KERNEL_KW}
    radius = 4 * kernel_radius(T, q, **kernel_kw) if depth is None else check_int(
        depth, "depth", minimum=0)
    params.setdefault("workers", 1)
    block = _Restore(restore.unweather, T, q, dict(params, method=method, balance=balance))
    return map_chunked(src, dst, block, radius=radius, chunks=max(chunks, radius),
                       boundary="symmetric", overwrite=overwrite, scheduler=scheduler)


class _Restore:
    def __init__(self, func: Callable[..., Any], T: float, q: float,
                 params: dict[str, Any]) -> None:
        self.func, self.T, self.q, self.params = func, T, q, params

    def __call__(self, block: np.ndarray) -> np.ndarray:
        result = self.func(block, self.T, self.q, **self.params)
        return np.asarray(getattr(result, "image", result))
