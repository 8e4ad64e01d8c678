"""Jobs: named units of work that :func:`veil.batch.run` applies to every image.

The built-in jobs are ``"simulate"``, ``"restore"`` (one output image per input) and
``"describe"`` (one row of a Parquet table per input). Their functions are named by strings
(``"veil.batch:simulate_image"``) and imported on the worker when the job runs.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as vio
from .._errors import VeilError
from .._validate import check_bool, check_choice, check_int

__all__ = ["Job", "describe_images", "jobs", "register_job", "resolve_func", "restore_image",
           "simulate_image"]


@dataclass(frozen=True)
class Job:
    """A named unit of work that :func:`veil.batch.run` applies to every image.

    Attributes
    ----------
    name : str
        The name used in :func:`veil.batch.run` and ``veil batch NAME``.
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
    """Register a custom job for :func:`veil.batch.run` (and ``veil batch`` in the same process).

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


def resolve_func(func: Callable[..., Any] | str) -> Callable[..., Any]:
    """A job's function: the callable itself, or ``"module:attr.attr"`` imported now.

    Raises
    ------
    VeilError
        The module or attribute cannot be imported.
    """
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


def _split_medium(func: Callable[..., Any], params: dict[str, Any],
                  ) -> tuple[Any, dict[str, Any]]:
    """``medium=NAME`` plus the rest → (``media.preset(NAME, **overrides)``, call keywords).

    Parameters that ``func`` (``simulate.medium`` / ``restore.medium``) accepts are passed to
    it; all others override the preset (e.g. ``visibility=``). A string ``depth`` is the
    path of a depth map (``.npy`` or an image file, metres).
    """
    from .. import media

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
    """Fail fast (before any worker starts) on a medium job that cannot run at all.

    ``func_name`` is the dotted name of the medium function (``"veil.simulate.medium"``);
    without ``medium=`` the weather function of the same module is checked instead.
    """
    module_name, _, _ = func_name.rpartition(".")
    job = module_name.rpartition(".")[2]
    if "medium" not in params:
        if not {"T", "q"} <= set(params):
            raise VeilError(f"{job} needs medium=NAME (--medium), or T= and q= (--T, --q); "
                            "got " + (", ".join(sorted(params)) or "no parameters"))
        # An unknown keyword would fail every image alike: say so before the run.
        from .. import restore, simulate

        func = simulate.weather if module_name == "veil.simulate" else restore.unweather
        _check_keywords(func, params, job)
        return
    module = importlib.import_module(module_name)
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
    from .. import simulate

    if "medium" in params:
        medium, call = _split_medium(simulate.medium, params)
        if (call.get("depth") is None and getattr(medium, "distance", None) is None
                and getattr(medium, "thickness", None) is None):
            # No scene distance: the documented synthetic road scene of veil.augment
            # (veil.data.ground_plane_depth defaults), so `--medium fog` alone works.
            from ..data import ground_plane_depth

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
    from .. import restore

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
    from .. import matching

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
