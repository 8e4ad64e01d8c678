"""Images larger than memory, tile by tile: :func:`dask.array.map_overlap` on Zarr, TIFF, .npy.

Each chunk is processed with an overlap of its neighbours equal to the reach of the operation
(the kernel radius), then cropped, so that a local operation gives the whole-image result.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as vio
from .._errors import VeilError
from .._optional import require
from .._validate import check_bool, check_choice, check_finite, check_int, check_scalar
from ._common import error_text
from ._memory import check_memory

__all__ = ["BOUNDARIES", "BOUNDARY_ALIASES", "kernel_radius", "map_chunked", "restore_chunked",
           "simulate_chunked"]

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
    da = require("dask.array", "veil.batch's chunked images")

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
            zarr = require("zarr", "reading a Zarr store")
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
        raise VeilError(f"{p}: not a readable chunked image ({error_text(exc)})") from None
    return da.from_array(view, chunks=_chunk_spec(view.shape, chunks), lock=False,
                         asarray=True, meta=np.empty((0,) * view.ndim, view.dtype))


def _chunk_spec(shape: tuple[int, ...], chunks: int) -> tuple[int, ...]:
    if len(shape) not in (2, 3):
        raise VeilError(f"a chunked image must be (H, W) or (H, W, C), got shape {shape}")
    if 0 in shape:
        raise VeilError(f"the chunked image is empty (shape {shape})")
    return (chunks, chunks) + ((shape[2],) if len(shape) == 3 else ())


#: ``boundary=`` names of :func:`map_chunked` (those of :func:`dask.array.map_overlap`) and
#: the :func:`numpy.pad` mode each one is (``None``: no padding).
BOUNDARIES = {"reflect": "symmetric", "periodic": "wrap", "nearest": "edge",
              "constant": "constant", "none": None}
#: Further accepted names, SciPy's and NumPy's, and the Dask name each one is. ``"mirror"``
#: (SciPy; NumPy's ``"reflect"``, ``d c b | a b c d``) has no Dask name.
BOUNDARY_ALIASES = {"symmetric": "reflect", "edge": "nearest", "wrap": "periodic",
                    "grid-wrap": "periodic", "mirror": "mirror"}

# float64 copies of a block that a typical local operation keeps at once (input cast,
# output, transform buffers); the chunked simulation and restoration keep more.
_GENERIC_COPIES = 4
_TRANSFORM_COPIES = 8


def _pad_mode(boundary: Any) -> str | None:
    """``boundary=`` → NumPy pad mode, or None for no padding."""
    names = (*BOUNDARIES, *BOUNDARY_ALIASES)
    if not isinstance(boundary, str) or boundary not in names:
        raise VeilError(f"boundary={boundary!r} is not accepted; choose one of Dask's "
                        "'reflect' (d c b a | a b c d), 'periodic', 'nearest', 'none' (no "
                        "padding: func's own border rule) or 'constant' (zeros); also SciPy's "
                        "'mirror' (d c b | a b c d) and 'wrap'")
    if boundary == "mirror":
        return "reflect"
    return BOUNDARIES[BOUNDARY_ALIASES.get(boundary, boundary)]


def map_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None,
                func: Callable[[np.ndarray], np.ndarray], *, radius: int,
                chunks: int = 2048, boundary: str = "reflect", dtype: Any = None,
                overwrite: bool = False, scheduler: Any = None, tile: int = 256,
                max_memory: int | str | None = None) -> Path | np.ndarray:
    """Apply a local image operation to an image larger than memory, tile by tile.

    Each chunk is extended by ``radius`` pixels of its neighbours
    (:func:`dask.array.map_overlap`), processed by ``func``, and cropped back. When the
    result at a pixel depends only on input pixels within ``radius`` (a convolution with a
    kernel of that radius), the output equals ``func`` on the whole image up to
    floating-point rounding — whatever ``func`` does at its own array borders, since those
    pixels are cropped away. At the true image edges the image is first extended by
    ``radius`` as ``boundary`` says; choose the rule ``func`` itself uses at its borders
    (``"reflect"`` for SciPy's ``mode="reflect"``), or ``"none"``, and the edge pixels match
    too.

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
        The extension at the true image edges, named as in
        :func:`dask.array.map_overlap`:

        ============== ======================= ================ =================
        ``boundary``   extension               SciPy ``mode=``  NumPy pad mode
        ============== ======================= ================ =================
        ``"reflect"``  ``d c b a | a b c d``   ``"reflect"``    ``"symmetric"``
        ``"periodic"`` ``a b c d | a b c d``   ``"wrap"``       ``"wrap"``
        ``"nearest"``  ``a a a a | a b c d``   ``"nearest"``    ``"edge"``
        ``"constant"`` ``0 0 0 0 | a b c d``   ``"constant"``   ``"constant"``
        ``"none"``     none: ``func`` sees the true edges and applies its own rule
        ``"mirror"``   ``d c b | a b c d``     ``"mirror"``     ``"reflect"``
        ============== ======================= ================ =================

        SciPy's ``"wrap"`` / ``"grid-wrap"`` and NumPy's ``"symmetric"`` / ``"edge"`` are
        accepted as the names they equal. ``"none"`` matches ``func`` on the whole image
        for any edge rule of ``func`` that looks only near the edge (SciPy's reflect,
        mirror, nearest, constant), not for a periodic one (use ``"periodic"``).
        ``"reflect"`` used to mean NumPy's reflect, which is ``"mirror"`` now.
    dtype : dtype, optional
        dtype of the result (default: the input's, as for veil's simulations).
    overwrite : bool
        Replace an existing ``dst``.
    scheduler : None, str or distributed.Client
        Dask scheduler for the computation (``None``: Dask's default threads, or the active
        ``distributed`` client).
    tile : int
        Tile side of a TIFF output.
    max_memory : int or str, optional
        Working-memory limit in bytes (``"4G"`` works too) for the tasks that run at once
        on this machine (and the result, when ``dst`` is None); default: the
        ``VEIL_MEMORY_LIMIT`` environment variable, else 80 % of the available memory. It is
        checked from the shapes and dtypes before anything is read or allocated.

    Returns
    -------
    Path or ndarray
        ``dst``, or the result when ``dst`` is None.

    Raises
    ------
    VeilError
        Unknown format or ``boundary``, existing ``dst`` without ``overwrite``, bad
        ``radius`` / ``chunks``, or a working memory over ``max_memory``.

    Examples
    --------
    >>> from scipy import ndimage
    >>> im = np.random.default_rng(0).random((50, 40))
    >>> box = lambda b: ndimage.uniform_filter(b, 5, mode="reflect")
    >>> out = map_chunked(im, None, box, radius=2, chunks=16)
    >>> bool(np.allclose(out, box(im)))
    True
    >>> wrapped = lambda b: ndimage.uniform_filter(b, 5, mode="wrap")
    >>> out = map_chunked(im, None, wrapped, radius=2, chunks=16, boundary="periodic")
    >>> bool(np.allclose(out, wrapped(im)))
    True
    """
    return _map_chunked(src, dst, func, radius=radius, chunks=chunks, boundary=boundary,
                        dtype=dtype, overwrite=overwrite, scheduler=scheduler, tile=tile,
                        max_memory=max_memory, copies=_GENERIC_COPIES)


def _map_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None,
                 func: Callable[[np.ndarray], np.ndarray], *, radius: int, chunks: int,
                 boundary: str, dtype: Any, overwrite: bool, scheduler: Any,
                 tile: int, max_memory: int | str | None, copies: int) -> Path | np.ndarray:
    da = require("dask.array", "veil.batch's chunked images")

    if not callable(func):
        raise VeilError(f"func must be a callable block -> block, got {func!r}")
    radius = check_int(radius, "radius", minimum=0)
    chunks = check_int(chunks, "chunks", minimum=max(16, radius))
    tile = check_int(tile, "tile", minimum=16)
    overwrite = check_bool(overwrite, "overwrite")
    mode = _pad_mode(boundary)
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
    pad = radius if mode is not None else 0
    spec = tuple(_pad_chunks(n, chunks, radius, pad) for n in (h, w))
    _check_chunked_memory(arr, spec, radius, out_dtype, scheduler, target, tile, copies,
                          max_memory)
    channels = ((arr.shape[2],) if arr.ndim == 3 else ())
    meta = np.empty((0,) * arr.ndim, out_dtype)
    if radius > 0:
        widths = [(pad, pad), (pad, pad)] + [(0, 0)] * (arr.ndim - 2)
        if mode is None:
            padded = arr
        elif radius >= min(h, w):
            # dask pads by at most the array's own size; an image side shorter than the
            # overlap is small, so pad it in memory (NumPy repeats the reflection).
            np_mode: Any = mode
            padded = da.from_array(np.pad(np.asarray(arr), widths, mode=np_mode))
        else:
            padded = da.pad(arr, widths, mode=mode)
        # Chunks of the padded array: interior chunks of `chunks` plus the padding glued to
        # the outer ones, so no chunk is thinner than the overlap.
        padded = padded.rechunk(spec + channels)
        # Along an axis held by one chunk there is no neighbour to overlap with.
        depth = {i: (radius if len(spec[i]) > 1 else 0) for i in (0, 1)}
        depth |= {2: 0} if arr.ndim == 3 else {}
        out = padded.map_overlap(_Cast(func, out_dtype), depth=depth, boundary="none",
                                 dtype=out_dtype, meta=meta)
        if pad:
            out = out[pad:pad + h, pad:pad + w]
    else:
        out = arr.map_blocks(_Cast(func, out_dtype), dtype=out_dtype, meta=meta)
    out = out.rechunk(_chunk_spec(out.shape, chunks))
    with _dask_scheduler(scheduler) as compute_kw:
        if target is None:
            return np.asarray(out.compute(**compute_kw))
        _store_chunked(out, target, tile, overwrite, compute_kw)
        return target


def _parallel_tasks(scheduler: Any) -> int | None:
    """Tasks that run at once on this machine (None: on a cluster, not here)."""
    if scheduler in ("serial", "synchronous"):
        return 1
    if scheduler is None and "distributed" in sys.modules:  # no import just to ask
        try:
            from distributed import get_client

            get_client()
            return None  # the active distributed client runs the tasks
        except ValueError:
            pass
    if scheduler in (None, "threads", "processes"):
        import dask

        workers = dask.config.get("num_workers", None)
        return int(workers) if workers else (os.cpu_count() or 1)
    return None


def _check_chunked_memory(arr: Any, spec: tuple[tuple[int, ...], ...], radius: int,
                          out_dtype: np.dtype, scheduler: Any, target: Path | None, tile: int,
                          copies: int, max_memory: int | str | None) -> None:
    """Estimate the working memory from shapes and dtypes; refuse it over the limit."""
    channels = arr.shape[2] if arr.ndim == 3 else 1
    side_h, side_w = (max(s) + (2 * radius if len(s) > 1 else 0) for s in spec)
    block = side_h * side_w * channels
    per_task = block * (8 * copies + arr.dtype.itemsize + out_dtype.itemsize)
    parallel = _parallel_tasks(scheduler)
    needed = per_task * (parallel or 1)
    h, w = arr.shape[:2]
    if target is None:
        needed += 2 * h * w * channels * out_dtype.itemsize  # the blocks and their concatenation
    elif target.suffix.lower() in (".tif", ".tiff"):
        needed += 2 * min(tile, h) * w * channels * out_dtype.itemsize  # one band of tiles
    if parallel is None:
        needed = per_task  # on a cluster: one task is what one worker must hold
    check_memory(needed, f"the chunked computation ({parallel or 1} task(s) at once on "
                 f"blocks of {side_h} x {side_w} x {channels}"
                 + (", and the whole result in memory" if target is None else "") + ")",
                 max_memory, hint="use smaller chunks=, fewer tasks at once "
                 "(scheduler='synchronous'), or a file dst")


class _Cast:
    """``func`` with its result cast to a fixed dtype (picklable, unlike a lambda)."""

    def __init__(self, func: Callable[[np.ndarray], np.ndarray], dtype: Any) -> None:
        self.func, self.dtype = func, np.dtype(dtype)

    def __call__(self, block: np.ndarray) -> np.ndarray:
        return np.asarray(self.func(block)).astype(self.dtype, copy=False)


def _pad_chunks(n: int, chunks: int, radius: int, pad: int) -> tuple[int, ...]:
    """Chunk sizes along one axis of ``n`` pixels padded by ``pad`` on both sides.

    A last chunk thinner than the overlap ``radius`` is merged into its neighbour; the
    padding is glued to the outer chunks.
    """
    sizes = [chunks] * (n // chunks) + ([n % chunks] if n % chunks else [])
    if len(sizes) > 1 and sizes[-1] < radius:
        last = sizes.pop()
        sizes[-1] += last
    sizes[0] += pad
    sizes[-1] += pad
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
        zarr = require("zarr", "writing a Zarr store")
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
    from .. import simulate

    k = simulate.weather_kernel(T, q, include_direct=True, **kernel_kw)
    return int(max(k.shape) // 2)


_KERNEL_KW = ("model", "pixel_angle", "pixel_scale", "form", "energy", "max_size")


def simulate_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None, *,
                     T: float, q: float, chunks: int = 2048, overwrite: bool = False,
                     scheduler: Any = None, max_memory: int | str | None = None,
                     **params: Any) -> Path | np.ndarray:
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
    chunks, overwrite, scheduler, max_memory
        See :func:`map_chunked`.
    **params
        Further keywords of :func:`veil.simulate.weather` (``model``, ``pixel_angle``, ...).

    Returns
    -------
    Path or ndarray
        ``dst``, or the result when ``dst`` is None.
    """
    from .. import simulate

    kernel_kw = {k: v for k, v in params.items() if k in _KERNEL_KW}
    radius = kernel_radius(T, q, **kernel_kw)
    params.setdefault("workers", 1)  # Dask runs the tiles in parallel already

    def block(b: np.ndarray) -> np.ndarray:
        return simulate.weather(b, T, q, **params)

    return _map_chunked(src, dst, block, radius=radius, chunks=chunks, boundary="reflect",
                        dtype=None, overwrite=overwrite, scheduler=scheduler, tile=256,
                        max_memory=max_memory, copies=_TRANSFORM_COPIES)


def restore_chunked(src: str | os.PathLike | np.ndarray, dst: str | os.PathLike | None, *,
                    T: float, q: float, balance: float = 1e-3, chunks: int = 2048,
                    depth: int | None = None, overwrite: bool = False, scheduler: Any = None,
                    max_memory: int | str | None = None, **params: Any) -> Path | np.ndarray:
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
    src, dst, chunks, overwrite, scheduler, max_memory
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
    from .. import restore

    balance = check_scalar(balance, "balance", low=0.0, low_open=True)
    chunks = check_int(chunks, "chunks", minimum=16)
    method = params.pop("method", "wiener")
    check_choice(method, "method", ("wiener", "tikhonov"))
    kernel_kw = {k: v for k, v in params.items() if k in _KERNEL_KW}
    radius = 4 * kernel_radius(T, q, **kernel_kw) if depth is None else check_int(
        depth, "depth", minimum=0)
    params.setdefault("workers", 1)
    block = _Restore(restore.unweather, T, q, dict(params, method=method, balance=balance))
    return _map_chunked(src, dst, block, radius=radius, chunks=max(chunks, radius),
                        boundary="reflect", dtype=None, overwrite=overwrite,
                        scheduler=scheduler, tile=256, max_memory=max_memory,
                        copies=_TRANSFORM_COPIES)


class _Restore:
    def __init__(self, func: Callable[..., Any], T: float, q: float,
                 params: dict[str, Any]) -> None:
        self.func, self.T, self.q, self.params = func, T, q, params

    def __call__(self, block: np.ndarray) -> np.ndarray:
        result = self.func(block, self.T, self.q, **self.params)
        return np.asarray(getattr(result, "image", result))
