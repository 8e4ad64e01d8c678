"""Reading and writing image files, safely.

Images are read in their native dtype (uint8, uint16, float) so that results can be written
back in the input's format (SPEC §0): 16-bit PNGs and TIFFs of every layout (gray, gray +
alpha, RGB, RGBA) stay 16-bit, 1-bit images become 8-bit, EXIF orientation is applied, TIFF
axes come from the file's metadata. The size of the decoded array is checked from the file's
header before anything is decoded. Writes are atomic: the data goes to a temporary file in
the destination folder, which is then renamed over the target, so a crash never leaves a
half-written image; the file gets the mode any newly created file gets (``0o666`` less the
umask). Existing files are never replaced unless ``overwrite=True``. Nothing here changes
process-wide state (Pillow's own size limit is bypassed for this module's reads only).
"""

from __future__ import annotations

import os
import secrets
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from . import _png
from ._errors import VeilError
from ._validate import as_float_image, check_bool, check_channels_last, check_int

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_BYTES",
    "MAX_PIXELS",
    "atomic_write",
    "convert_for",
    "read_image",
    "to_gray",
    "write_image",
]

#: File suffixes veil reads and writes (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp", ".npy")

#: Largest image (pixels per channel) read without ``max_pixels=`` — guards against
#: decompression bombs and accidental multi-gigabyte loads (use :mod:`veil.batch` for those).
MAX_PIXELS = 20_000 * 20_000

#: Largest decoded array (bytes: pixels × channels × bytes per sample) read without
#: ``max_bytes=``, checked from the file's header before decoding: a few hundred kilobytes
#: of compressed PNG can decode to gigabytes. Assign to change the default for the process.
MAX_BYTES = 1 << 30

#: zlib level for PNG output. OpenCV's default (1): ~3x faster to write than Pillow's 6 on a
#: 1280x720 photo, for files ~15 % larger — batch jobs are otherwise dominated by PNG writing.
PNG_COMPRESS_LEVEL = 1


def to_gray(image: np.ndarray) -> np.ndarray:
    """Luminance of an RGB(A) image, float64 in [0, 1] for integer input.

    Uses the ITU-R BT.709 weights of :func:`skimage.color.rgb2gray`
    (``0.2125 R + 0.7154 G + 0.0721 B``); an alpha channel is dropped. Gray images pass
    through (converted to float).

    Examples
    --------
    >>> import numpy as np
    >>> to_gray(np.full((2, 2, 3), 255, np.uint8))
    array([[1., 1.],
           [1., 1.]])
    """
    arr = as_float_image(image, "image", min_ndim=2, max_ndim=3)
    check_channels_last(arr, "image")
    if arr.ndim == 2:
        return arr
    if arr.shape[-1] == 4:
        arr = arr[..., :3]
    if arr.shape[-1] == 1:
        return arr[..., 0]
    if arr.shape[-1] != 3:
        raise VeilError(f"image has {arr.shape[-1]} channels; to_gray accepts 1, 3 or 4")
    return arr @ np.array([0.2125, 0.7154, 0.0721])



def _as_path(path: Any, name: str = "path") -> Path:
    if not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise VeilError(f"{name} must be a file name (str or path-like), got {path!r}")
    return Path(path)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------

def _check_size(p: Path, shape: tuple[int, ...], itemsize: int, max_pixels: int,
                max_bytes: int) -> None:
    """Refuse a decoded array of ``shape`` (H, W[, C]) over the pixel or byte limit."""
    height, width = int(shape[0]), int(shape[1])
    samples = int(np.prod([int(n) for n in shape], dtype=np.float64))
    nbytes = samples * itemsize
    if height * width > max_pixels:
        raise VeilError(f"{p}: {width}x{height} pixels exceeds max_pixels={max_pixels}; "
                        "pass a larger max_pixels= or use veil.batch for huge images")
    if nbytes > max_bytes:
        raise VeilError(f"{p}: {width}x{height} pixels x {samples // (height * width)} "
                        f"channel(s) x {itemsize} byte(s) decodes to {nbytes} bytes, over "
                        f"max_bytes={max_bytes}; pass a larger max_bytes= (or set "
                        "veil.io.MAX_BYTES) or use veil.batch for huge images")


def _orient(arr: np.ndarray, code: Any) -> np.ndarray:
    """Apply an EXIF / TIFF orientation code (1-8) to an (H, W[, C]) array."""
    try:
        code = int(code)
    except (TypeError, ValueError):
        return arr
    if code == 2:
        arr = arr[:, ::-1]
    elif code == 3:
        arr = arr[::-1, ::-1]
    elif code == 4:
        arr = arr[::-1]
    elif code == 5:
        arr = arr.swapaxes(0, 1)
    elif code == 6:
        arr = np.rot90(arr, -1)
    elif code == 7:
        arr = arr.swapaxes(0, 1)[::-1, ::-1]
    elif code == 8:
        arr = np.rot90(arr, 1)
    return np.ascontiguousarray(arr)


def _exif_orientation(payload: bytes | None) -> int:
    if not payload:
        return 1
    from PIL import Image

    exif = Image.Exif()
    try:
        exif.load(payload)
        return int(exif.get(0x0112, 1))
    except Exception:  # a broken EXIF block does not make the pixels unreadable
        return 1


def _pil_open(fp: BinaryIO, name: str) -> Any:
    """``PIL.Image.open`` without its process-wide ``MAX_IMAGE_PIXELS`` check.

    The size is checked by :func:`_check_size` against this call's limits instead, so
    neither a global (``Image.MAX_IMAGE_PIXELS``) nor a warning filter is changed.
    """
    from PIL import Image

    prefix = fp.read(16)
    for loader in (Image.preinit, Image.init):
        loader()
        for fmt in list(Image.ID):
            factory, accept = Image.OPEN[fmt]
            if accept is not None:
                verdict = accept(prefix)
                if not verdict or isinstance(verdict, str):
                    continue
            fp.seek(0)
            try:
                return factory(fp, name)
            except (SyntaxError, IndexError, TypeError, struct.error):
                continue
    raise VeilError(f"{name}: not a readable image (unknown file format)")


# Pillow modes converted before reading out the array, and the channels they give.
_PIL_CONVERT = {"1": "L", "P": "RGB", "PA": "RGBA", "La": "LA", "RGBa": "RGBA", "RGBX": "RGB",
                "CMYK": "RGB", "YCbCr": "RGB", "LAB": "RGB", "HSV": "RGB"}
_PIL_ITEMSIZE = {"I": 4, "F": 4, "I;16": 2, "I;16L": 2, "I;16B": 2, "I;16N": 2}


def _read_pil(p: Path, max_pixels: int, max_bytes: int) -> np.ndarray:
    with open(p, "rb") as fp:
        head = fp.read(33)
        header = _png.read_header(head)
        if header is not None:
            _check_size(p, (header.height, header.width, header.channels),
                        2 if header.bit_depth == 16 else 1, max_pixels, max_bytes)
            if header.needs_own_decoder:
                fp.seek(0)
                return _read_png16(p, fp.read())
        fp.seek(0)
        im = _pil_open(fp, str(p))
        mode = im.mode
        target = _PIL_CONVERT.get(mode)
        if mode == "P" and "transparency" in im.info:
            target = "RGBA"
        bands = len(im.getbands()) if target is None else len(target)
        if mode == "P":
            bands = len(target or "RGB")
        _check_size(p, (im.height, im.width, bands), _PIL_ITEMSIZE.get(mode, 1),
                    max_pixels, max_bytes)
        im.load()
        if target is not None:
            im = im.convert(target)
        arr = np.asarray(im)
        orientation = im.getexif().get(0x0112, 1)
    if arr.dtype == np.int32:    # mode I: 32-bit integer samples
        if arr.size and (arr.min() < 0 or arr.max() > 65535):
            raise VeilError(f"{p}: 32-bit integer samples outside 0..65535; save the image "
                            "as a float TIFF or .npy")
        arr = arr.astype(np.uint16)
    elif arr.dtype.kind == "u" and not arr.dtype.isnative:
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return _orient(arr, orientation)


def _read_png16(p: Path, data: bytes) -> np.ndarray:
    """16-bit gray + alpha, RGB or RGBA PNG, all 16 bits kept (Pillow keeps 8)."""
    arr, exif = _png.decode(data, str(p))
    return _orient(arr, _exif_orientation(exif))


def _read_npy(p: Path, max_pixels: int, max_bytes: int) -> np.ndarray:
    mapped = np.load(p, mmap_mode="r", allow_pickle=False)
    if mapped.ndim in (2, 3) and mapped.size:
        _check_size(p, mapped.shape, mapped.dtype.itemsize, max_pixels, max_bytes)
    return np.array(mapped)


def _tiff_layout(series: Any) -> tuple[str, tuple[int, ...], int | None, list[int]]:
    """Axes, shape, the channel axis and the page axes of a tifffile series."""
    axes, shape = str(series.axes), tuple(int(n) for n in series.shape)
    if "Y" not in axes or "X" not in axes:
        raise VeilError(f"TIFF series with axes {axes!r} has no Y and X axes")
    present = [a for a in "SC" if a in axes and shape[axes.index(a)] > 1]
    if len(present) > 1:
        raise VeilError(f"TIFF with both samples and channels (axes {axes!r}) is not "
                        "supported; save one image per file")
    chan = axes.index(present[0]) if present else None
    pages = [i for i, a in enumerate(axes) if a not in "YX" and i != chan and shape[i] > 1]
    return axes, shape, chan, pages


def _read_tiff(p: Path, max_pixels: int, max_bytes: int, page: int) -> np.ndarray:
    import tifffile

    with tifffile.TiffFile(p) as tif:
        all_series = tif.series
        if not all_series:
            raise VeilError(f"{p}: TIFF without images")
        if len(all_series) > 1:
            if page >= len(all_series):
                raise VeilError(f"{p}: page={page} is out of range; the file holds "
                                f"{len(all_series)} images (pages 0..{len(all_series) - 1})")
            series, index_in_series = all_series[page], 0
        else:
            series, index_in_series = all_series[0], page
        axes, shape, chan, page_axes = _tiff_layout(series)
        n_images = int(np.prod([shape[i] for i in page_axes], dtype=np.int64))
        if index_in_series >= n_images:
            raise VeilError(f"{p}: page={page} is out of range; the file holds {n_images} "
                            f"image(s) (axes {axes!r}, shape {shape}; pages 0..{n_images - 1})")
        chosen = dict(zip(page_axes, np.unravel_index(index_in_series,
                                                      [shape[i] for i in page_axes]),
                          strict=True))
        out_shape = (shape[axes.index("Y")], shape[axes.index("X")]) + (
            (shape[chan],) if chan is not None else ())
        _check_size(p, out_shape, np.dtype(series.dtype).itemsize, max_pixels, max_bytes)
        data = _tiff_pages(series, axes, shape, chosen, chan, max_bytes, p)
        keyframe = series.keyframe
        photometric = int(getattr(keyframe, "photometric", 1))
        colormap = getattr(keyframe, "colormap", None)
        orientation = 1
        tag = keyframe.tags.get("Orientation") if hasattr(keyframe, "tags") else None
        if tag is not None:
            orientation = tag.value
    # keep Y, X and the channel axis; index every other axis
    index = tuple(slice(None) if a in "YX" or i == chan else int(chosen.get(i, 0))
                  for i, a in enumerate(axes))
    kept = [i for i, a in enumerate(axes) if a in "YX" or i == chan]
    order = [kept.index(axes.index("Y")), kept.index(axes.index("X"))]
    if chan is not None:
        order.append(kept.index(chan))
    arr = np.transpose(np.asarray(data[index]), order)
    if photometric == 3 and colormap is not None and arr.ndim == 2:     # palette
        cmap = np.asarray(colormap).T
        arr = cmap[arr]
        if cmap.dtype == np.uint16 and np.all(cmap % 257 == 0):
            arr = (arr // 257).astype(np.uint8)
    elif photometric == 5 and arr.ndim == 3 and arr.shape[-1] == 4 and arr.dtype == np.uint8:
        ink = arr.astype(np.float64) / 255.0                              # CMYK
        rgb = (1.0 - ink[..., :3]) * (1.0 - ink[..., 3:])
        arr = np.rint(rgb * 255.0).astype(np.uint8)
    elif photometric == 0 and arr.dtype.kind == "u":                      # min-is-white
        arr = np.iinfo(arr.dtype).max - arr
    return _orient(arr, orientation)


def _tiff_pages(series: Any, axes: str, shape: tuple[int, ...], chosen: dict[int, Any],
                chan: int | None, max_bytes: int, p: Path) -> np.ndarray:
    """The part of a TIFF series holding the chosen image, with the series' axes.

    Only the pages of the chosen image are read when each page holds one index of the
    leading axes; ``chosen`` is updated to index the returned array.
    """
    n_lead = len(axes) - len(str(series.keyframe.axes))
    lead_shape = shape[:n_lead]
    pages = list(series.pages)
    lead_only = all(i < n_lead for i in chosen)
    if chosen and n_lead > 0 and lead_only and len(pages) == int(np.prod(lead_shape)):
        # pages[k] holds the index np.unravel_index(k, lead_shape) of the leading axes
        grid = [range(n) if i == chan else ([int(chosen[i])] if i in chosen else [0])
                for i, n in enumerate(lead_shape)]
        numbers = np.ravel_multi_index(np.ix_(*[np.asarray(g) for g in grid]), lead_shape)
        stack = np.stack([np.asarray(pages[int(k)].asarray()) for k in numbers.ravel()])
        data = stack.reshape(numbers.shape + stack.shape[1:])
        # the fixed leading axes now have length 1: index them at 0
        for i in chosen:
            chosen[i] = 0
        return data
    if not chosen:
        return np.asarray(series.asarray())
    total = int(np.prod(shape)) * np.dtype(series.dtype).itemsize
    if total > max_bytes:
        raise VeilError(f"{p}: this multi-page TIFF layout (axes {axes!r}) is read whole, "
                        f"{total} bytes, over max_bytes={max_bytes}")
    return np.asarray(series.asarray())


def read_image(path: str | os.PathLike, *, as_gray: bool = False,
               max_pixels: int | None = None, max_bytes: int | None = None,
               page: int = 0) -> np.ndarray:
    """Read an image file into a NumPy array.

    Parameters
    ----------
    path : str or path-like
        PNG, JPEG, TIFF, BMP, WebP, or ``.npy`` (a 2-D or 3-D numeric array).
    as_gray : bool
        Convert to luminance with :func:`to_gray` (float64 in [0, 1]).
    max_pixels : int, optional
        Refuse images with more pixels (height × width) than this; default
        :data:`MAX_PIXELS`.
    max_bytes : int, optional
        Refuse images whose decoded array (pixels × channels × bytes per sample) is larger;
        default :data:`MAX_BYTES`. Both limits are checked from the file's header, before
        decoding.
    page : int
        Which image of a multi-page TIFF (the first by default; the axes come from the
        file's metadata, so planar ``(3, H, W)`` files read as ``(H, W, 3)``).

    Returns
    -------
    ndarray
        ``(H, W)`` or ``(H, W, C)`` in the file's dtype (float64 when ``as_gray``): 16-bit
        files of every layout as uint16, 1-bit images as uint8 (0 / 255). An alpha channel
        is kept unless ``as_gray`` (gray + alpha as ``(H, W, 2)``); palette images are
        expanded to RGB(A); CMYK and other colour spaces are converted to RGB; the EXIF
        (TIFF) orientation is applied.

    Raises
    ------
    VeilError
        Missing, unreadable, non-image or oversized file, or a page out of range.

    Examples
    --------
    >>> import os, tempfile, numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "rgb16.png")
    >>> img = np.arange(2 * 3 * 3, dtype=np.uint16).reshape(2, 3, 3) * 3000
    >>> _ = write_image(path, img)
    >>> back = read_image(path)
    >>> back.dtype, bool(np.array_equal(back, img))
    (dtype('uint16'), True)
    """
    p = _as_path(path)
    limit_px = MAX_PIXELS if max_pixels is None else check_int(max_pixels, "max_pixels",
                                                                minimum=1)
    limit_b = MAX_BYTES if max_bytes is None else check_int(max_bytes, "max_bytes", minimum=1)
    page = check_int(page, "page", minimum=0)
    if not p.exists():
        raise VeilError(f"{p}: no such file" + (" (a link to a missing file)"
                                                 if p.is_symlink() else ""))
    if p.is_dir():
        raise VeilError(f"{p}: is a folder, expected an image file")
    if not os.access(p, os.R_OK):
        raise VeilError(f"{p}: not readable (permission denied)")
    suffix = p.suffix.lower()
    try:
        if suffix == ".npy":
            arr = _read_npy(p, limit_px, limit_b)
        elif suffix in (".tif", ".tiff"):
            arr = _read_tiff(p, limit_px, limit_b, page)
        else:
            arr = _read_pil(p, limit_px, limit_b)
    except VeilError:
        raise
    except MemoryError:
        raise VeilError(f"{p}: not enough memory to decode this image") from None
    except Exception as exc:  # PIL / tifffile raise many types for bad files
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise VeilError(f"{p}: not a readable image ({type(exc).__name__}: {text})") from None
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise VeilError(f"{p}: expected a 2-D or 3-D image, got shape {arr.shape}")
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * np.uint8(255)   # 1-bit images are processed as 8-bit
    _check_size(p, arr.shape, arr.dtype.itemsize, limit_px, limit_b)
    if check_bool(as_gray, "as_gray"):
        return to_gray(arr)
    return arr


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------

def _create_temp(parent: Path, name: str, suffix: str) -> Path:
    """A new empty file next to the target, created with mode 0o666 (the umask applies)."""
    for _ in range(100):
        tmp = parent / f".{name}.{secrets.token_hex(4)}{suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise VeilError(f"{parent}: could not create a temporary file")  # pragma: no cover


def atomic_write(path: str | os.PathLike, writer: Callable[[str], Any], *,
                 overwrite: bool = False, suffix: str | None = None) -> Path:
    """Call ``writer(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file lives in the destination folder (same file system, so the rename is
    atomic) and is removed if ``writer`` fails. It is created with mode ``0o666`` less the
    process umask — the mode of any newly created file — and keeps it through the rename
    even if ``writer`` replaces the file.

    Examples
    --------
    >>> import os, tempfile
    >>> target = os.path.join(tempfile.mkdtemp(), "notes.txt")
    >>> path = atomic_write(target, lambda tmp: open(tmp, "w").write("hello"))
    >>> path.read_text()
    'hello'
    """
    target = _as_path(path)
    if not callable(writer):
        raise VeilError(f"writer must be a callable writer(tmp_path), got {writer!r}")
    overwrite = check_bool(overwrite, "overwrite")
    if target.is_dir():
        raise VeilError(f"{target}: is a folder, expected a file name")
    if (target.exists() or target.is_symlink()) and not overwrite:
        raise VeilError(f"{target}: already exists; pass overwrite=True to replace it")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise VeilError(f"{target}: folder {parent} does not exist")
    tmp = _create_temp(parent, target.name, suffix or target.suffix)
    mode = os.stat(tmp).st_mode & 0o777
    try:
        writer(str(tmp))
        if os.stat(tmp).st_mode & 0o777 != mode:
            os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise
    return target


#: What each format holds: dtypes, and channel counts.
_FORMAT_DTYPES = {".png": (np.uint8, np.uint16), ".jpg": (np.uint8,), ".jpeg": (np.uint8,),
                  ".bmp": (np.uint8,), ".webp": (np.uint8,)}
_FORMAT_CHANNELS = {".png": (1, 2, 3, 4), ".jpg": (1, 3), ".jpeg": (1, 3), ".bmp": (1, 3, 4),
                    ".webp": (1, 3, 4)}


def convert_for(path: str | os.PathLike, image: Any) -> np.ndarray:
    """Convert ``image`` to what the format of ``path``'s suffix holds.

    8-bit only formats (JPEG, BMP, WebP) get uint8 (16-bit scaled by 1/257, floats clipped to
    [0, 1] and scaled); PNG keeps uint8 / uint16 and stores floats as 16-bit; JPEG drops
    an alpha channel, BMP and WebP store gray + alpha as RGBA. TIFF and ``.npy`` hold
    everything, so the image is returned as it is. Booleans become uint8 0 / 255.

    Examples
    --------
    >>> import numpy as np
    >>> convert_for("out.jpg", np.array([[0, 65535]], np.uint16))
    array([[  0, 255]], dtype=uint8)
    """
    suffix = _as_path(path).suffix.lower()
    arr = as_float_image(image, "image", min_ndim=2, max_ndim=3) if not isinstance(
        image, np.ndarray) or image.dtype.kind not in "biuf" else image
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise VeilError(f"image must be (H, W) or (H, W, C), got shape {arr.shape}")
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * np.uint8(255)
    dtypes = _FORMAT_DTYPES.get(suffix)
    if dtypes is None:
        return arr
    if arr.dtype not in dtypes:
        want: type[np.unsignedinteger[Any]] = np.uint16 if np.uint16 in dtypes else np.uint8
        if arr.dtype == np.uint16 and want is np.uint8:
            arr = ((arr.astype(np.uint32) + 128) // 257).astype(np.uint8)
        else:
            unit = np.clip(as_float_image(arr, "image"), 0.0, 1.0)
            arr = np.rint(unit * float(np.iinfo(want).max)).astype(want)
    channels = 1 if arr.ndim == 2 else arr.shape[-1]
    if channels not in _FORMAT_CHANNELS[suffix] and arr.ndim == 3:
        if channels == 2:       # gray + alpha
            arr = arr[..., 0] if suffix in (".jpg", ".jpeg") else arr[..., [0, 0, 0, 1]]
        elif channels == 4:     # RGBA → RGB
            arr = arr[..., :3]
    return arr


def write_image(path: str | os.PathLike, image: np.ndarray, *,
                overwrite: bool = False, convert: bool = False) -> Path:
    """Write an image atomically, in a format chosen by the suffix.

    uint8 goes to any format; uint16 (gray, gray + alpha, RGB, RGBA) to PNG or TIFF; float
    arrays to TIFF (float32) or ``.npy`` (as is); booleans as uint8 0 / 255. Without
    ``convert``, other combinations get a clear error instead of silent truncation; with
    ``convert=True`` the image is converted to what the format holds (:func:`convert_for`).

    Raises
    ------
    VeilError
        Existing file without ``overwrite``, unknown suffix, or a dtype the format cannot
        hold (without ``convert``).
    """
    target = _as_path(path)
    suffix = target.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise VeilError(f"{target}: unknown image suffix {target.suffix!r}; accepted: "
                        + ", ".join(IMAGE_SUFFIXES))
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise VeilError(f"image must be (H, W) or (H, W, C), got shape {arr.shape}")
    if suffix != ".npy":      # .npy holds any array; image formats need channels last
        check_channels_last(arr, "image")
    if arr.dtype.kind == "f":
        as_float_image(arr)  # rejects NaN / Inf before anything is written
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8) * np.uint8(255)
    if check_bool(convert, "convert"):
        arr = convert_for(target, arr)

    def writer(tmp: str) -> None:
        if suffix == ".npy":
            with open(tmp, "wb") as fh:
                np.save(fh, arr, allow_pickle=False)
        elif suffix in (".tif", ".tiff"):
            import tifffile

            data = arr.astype(np.float32) if arr.dtype == np.float64 else arr
            if data.ndim == 3 and data.shape[-1] == 1:
                data = data[..., 0]
            if data.ndim == 3 and data.shape[-1] not in (3, 4):
                # tifffile would take (H, W, C) for C pages of W x C; say it is one image
                extra = ["unassalpha"] if data.shape[-1] == 2 else None
                tifffile.imwrite(tmp, data, photometric="minisblack", planarconfig="contig",
                                 extrasamples=extra)
            else:
                tifffile.imwrite(tmp, data)
        else:
            from PIL import Image

            data = arr[..., 0] if arr.ndim == 3 and arr.shape[-1] == 1 else arr
            if data.dtype == np.uint16 and suffix == ".png":
                if data.ndim == 2:
                    Image.fromarray(data).save(tmp, format="PNG",
                                               compress_level=PNG_COMPRESS_LEVEL)
                else:
                    Path(tmp).write_bytes(_png.encode(data, PNG_COMPRESS_LEVEL))
                return
            if data.dtype != np.uint8:
                raise VeilError(f"{target}: {suffix} holds 8-bit data, got dtype {arr.dtype}; "
                                "write .tif or .npy for floats (or pass convert=True)")
            channels = 1 if data.ndim == 2 else data.shape[-1]
            if channels not in _FORMAT_CHANNELS[suffix]:
                raise VeilError(f"{target}: {suffix} holds "
                                + "/".join(map(str, _FORMAT_CHANNELS[suffix]))
                                + f" channels, got {channels}; write .tif or .npy "
                                "(or pass convert=True)")
            fmt = {".jpg": "JPEG", ".jpeg": "JPEG"}.get(suffix) or suffix[1:].upper()
            save_options = {"compress_level": PNG_COMPRESS_LEVEL} if fmt == "PNG" else {}
            Image.fromarray(data).save(tmp, format=fmt, **save_options)

    return atomic_write(target, writer, overwrite=overwrite)
