"""Reading and writing image files, safely.

Images are read in their native dtype (uint8, uint16, float) so that results can be written
back in the input's format (SPEC §0). Writes are atomic: the data goes to a temporary file in
the destination folder, which is then renamed over the target, so a crash never leaves a
half-written image. Existing files are never replaced unless ``overwrite=True``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import VeilError
from ._validate import as_float_image, check_bool

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_PIXELS",
    "atomic_write",
    "read_image",
    "to_gray",
    "write_image",
]

#: File suffixes veil reads and writes (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp", ".npy")

#: Largest image (pixels per channel) read without ``max_pixels=`` — guards against
#: decompression bombs and accidental multi-gigabyte loads (use :mod:`veil.batch` for those).
MAX_PIXELS = 20_000 * 20_000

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


def read_image(path: str | os.PathLike, *, as_gray: bool = False,
               max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read an image file into a NumPy array.

    Parameters
    ----------
    path : str or path-like
        PNG, JPEG, TIFF, BMP, WebP, or ``.npy`` (a 2-D or 3-D numeric array).
    as_gray : bool
        Convert to luminance with :func:`to_gray` (float64 in [0, 1]).
    max_pixels : int
        Refuse images with more pixels than this (per channel).

    Returns
    -------
    ndarray
        ``(H, W)`` or ``(H, W, C)`` in the file's dtype (float64 when ``as_gray``). An alpha
        channel is kept unless ``as_gray``; palette images are expanded to RGB.

    Raises
    ------
    VeilError
        Missing, unreadable, non-image or oversized file.
    """
    p = _as_path(path)
    if not p.exists():
        raise VeilError(f"{p}: no such file")
    if p.is_dir():
        raise VeilError(f"{p}: is a folder, expected an image file")
    if not os.access(p, os.R_OK):
        raise VeilError(f"{p}: not readable (permission denied)")
    suffix = p.suffix.lower()
    try:
        if suffix == ".npy":
            arr = np.load(p, allow_pickle=False)
        elif suffix in (".tif", ".tiff"):
            import tifffile

            with tifffile.TiffFile(p) as tif:
                shape = tif.series[0].shape
                if int(np.prod(shape[:2])) > max_pixels:
                    raise VeilError(f"{p}: {shape[0]}x{shape[1]} pixels exceeds max_pixels="
                                    f"{max_pixels}; use veil.batch for huge images")
                arr = tif.asarray()
        else:
            from PIL import Image

            Image.MAX_IMAGE_PIXELS = None  # we check the size ourselves, with a clear error
            with Image.open(p) as opened:
                im: Image.Image = opened   # .convert() gives an Image, not an ImageFile
                if im.width * im.height > max_pixels:
                    raise VeilError(f"{p}: {im.width}x{im.height} pixels exceeds max_pixels="
                                    f"{max_pixels}; use veil.batch for huge images")
                if im.mode == "P":
                    im = im.convert("RGBA" if "transparency" in im.info else "RGB")
                elif im.mode in ("LA", "PA"):
                    im = im.convert("RGBA")
                elif im.mode in ("CMYK", "YCbCr", "LAB", "HSV"):
                    im = im.convert("RGB")
                elif im.mode == "I;16B":
                    im = im.convert("I;16")
                arr = np.asarray(im)
                if arr.dtype == np.int32:  # 16-bit PNGs decode as mode I
                    arr = arr.astype(np.uint16)
    except VeilError:
        raise
    except Exception as exc:  # PIL / tifffile raise many types for bad files
        raise VeilError(f"{p}: not a readable image ({type(exc).__name__}: {exc})") from None
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise VeilError(f"{p}: expected a 2-D or 3-D image, got shape {arr.shape}")
    if arr.ndim == 2 and arr.shape[0] * arr.shape[1] > max_pixels:
        raise VeilError(f"{p}: {arr.shape[1]}x{arr.shape[0]} pixels exceeds max_pixels")
    if check_bool(as_gray, "as_gray"):
        return to_gray(arr)
    return arr


def atomic_write(path: str | os.PathLike, writer: Any, *, overwrite: bool = False,
                 suffix: str | None = None) -> Path:
    """Call ``writer(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file lives in the destination folder (same file system, so the rename is
    atomic) and is removed if ``writer`` fails.
    """
    target = _as_path(path)
    if not callable(writer):
        raise VeilError(f"writer must be a callable writer(tmp_path), got {writer!r}")
    overwrite = check_bool(overwrite, "overwrite")
    if target.exists() and not overwrite:
        raise VeilError(f"{target}: already exists; pass overwrite=True (--overwrite) "
                        "to replace it")
    if target.is_dir():
        raise VeilError(f"{target}: is a folder, expected a file name")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.exists():
        raise VeilError(f"{target}: folder {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or target.suffix,
                               dir=parent)
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def write_image(path: str | os.PathLike, image: np.ndarray, *,
                overwrite: bool = False) -> Path:
    """Write an image atomically, in a format chosen by the suffix.

    uint8 goes to any format; uint16 to PNG or TIFF; float arrays to TIFF (float32) or
    ``.npy`` (as is) — other formats get a clear error instead of silent truncation.

    Raises
    ------
    VeilError
        Existing file without ``overwrite``, unknown suffix, or a dtype the format cannot hold.
    """
    target = _as_path(path)
    suffix = target.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise VeilError(f"{target}: unknown image suffix {target.suffix!r}; accepted: "
                        + ", ".join(IMAGE_SUFFIXES))
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise VeilError(f"image must be (H, W) or (H, W, C), got shape {arr.shape}")
    if arr.dtype.kind == "f":
        as_float_image(arr)  # rejects NaN / Inf before anything is written

    def writer(tmp: str) -> None:
        if suffix == ".npy":
            with open(tmp, "wb") as fh:
                np.save(fh, arr, allow_pickle=False)
        elif suffix in (".tif", ".tiff"):
            import tifffile

            data = arr.astype(np.float32) if arr.dtype == np.float64 else arr
            tifffile.imwrite(tmp, data)
        else:
            from PIL import Image

            if arr.dtype == np.uint16 and suffix == ".png":
                if arr.ndim != 2:
                    raise VeilError("16-bit colour PNG is not supported by Pillow; "
                                    "write .tif for 16-bit colour")
                Image.fromarray(arr).save(tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
                return
            if arr.dtype != np.uint8:
                raise VeilError(f"{target}: {suffix} holds 8-bit data, got dtype {arr.dtype}; "
                                "write .tif or .npy for floats")
            data = arr[..., 0] if arr.ndim == 3 and arr.shape[-1] == 1 else arr
            fmt = {".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF"}.get(suffix)
            fmt = fmt or suffix[1:].upper()
            extra = {"compress_level": PNG_COMPRESS_LEVEL} if fmt == "PNG" else {}
            Image.fromarray(data).save(tmp, format=fmt, **extra)

    return atomic_write(target, writer, overwrite=overwrite)
