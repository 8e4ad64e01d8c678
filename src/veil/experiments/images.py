"""Test images of the experiments: scikit-image's bundled images in a common zero canvas."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .. import degrade
from .._errors import VeilError
from .._validate import as_float_image, check_int, check_scalar

__all__ = ["DEFAULT_IMAGE_NAMES", "bundled_images", "common_canvas"]

#: scikit-image images that load without a download and give finite features for every
#: family (``cat`` duplicates ``chelsea``; ``checkerboard``, ``shepp_logan_phantom`` and
#: ``colorwheel`` are symmetric, which makes some ratio denominators vanish).
DEFAULT_IMAGE_NAMES: tuple[str, ...] = (
    "moon", "camera", "coins", "astronaut", "coffee", "chelsea", "rocket", "page", "text",
    "clock", "brick", "grass", "gravel", "cell", "hubble_deep_field", "immunohistochemistry",
    "microaneurysms",
)


# --------------------------------------------------------------------------------------------
# images
# --------------------------------------------------------------------------------------------
def bundled_images(names: Iterable[str] | None = None, *, size: int | None = 160
                   ) -> dict[str, np.ndarray]:
    """Gray float64 versions of scikit-image's bundled images.

    Parameters
    ----------
    names : iterable of str, optional
        ``skimage.data`` function names (default :data:`DEFAULT_IMAGE_NAMES`).
    size : int or None
        Longest side after an anti-aliased resize (:func:`skimage.transform.resize`),
        ``[8, 4096]``; None keeps the full size.

    Returns
    -------
    dict
        name → ``(H, W)`` float64 in [0, 1] (colour through :func:`veil.io.to_gray`).

    Raises
    ------
    VeilError
        An unknown name or a bad ``size``.

    Examples
    --------
    >>> bundled_images(["moon"], size=64)["moon"].shape
    (64, 64)
    """
    import skimage.data
    import skimage.transform

    names = list(DEFAULT_IMAGE_NAMES if names is None else names)
    if size is not None:
        size = check_int(size, "size", minimum=8, maximum=4096)
    out = {}
    for name in names:
        fn = getattr(skimage.data, str(name), None)
        if fn is None or not callable(fn) or str(name).startswith("_"):
            raise VeilError(f"{name!r} is not an image of skimage.data")
        img = _luminance(np.asarray(fn()), str(name))
        if size is not None and max(img.shape) != size:
            f = size / max(img.shape)
            shape = (max(1, round(img.shape[0] * f)), max(1, round(img.shape[1] * f)))
            img = skimage.transform.resize(img, shape, anti_aliasing=True, order=1)
        out[str(name)] = np.clip(img, 0.0, None)
    return out


def _luminance(image: np.ndarray, name: str) -> np.ndarray:
    """Gray float64 image: BT.709 luminance (:func:`skimage.color.rgb2gray`, the weights of
    :func:`veil.io.to_gray`) of an RGB(A) image in [0, 1]; gray images pass through."""
    from skimage.color import rgb2gray

    arr = as_float_image(image, name, min_ndim=2, max_ndim=3)
    if arr.ndim == 3 and arr.shape[-1] == 1:
        return arr[..., 0]
    if arr.ndim == 3:
        return rgb2gray(arr[..., :3])
    return arr


def common_canvas(images: Mapping[str, Any], *, growth: float = 1.2
                  ) -> dict[str, np.ndarray]:
    """Embed every image in the centre of one square zero canvas.

    The side is ``ceil(growth · max diagonal)`` rounded up to even, so each image survives a
    rotation by any angle combined with a scaling up to ``growth / 1`` and a translation of
    about ``(growth − 1) · diagonal / 2`` without leaving the frame.

    Parameters
    ----------
    images : mapping
        name → 2-D image.
    growth : float
        Canvas side over the largest diagonal, ``[1, 10]``.

    Returns
    -------
    dict
        name → embedded float64 image, all of the same shape.

    Raises
    ------
    VeilError
        Empty mapping, non-2-D images, ``growth`` out of range.

    Examples
    --------
    >>> c = common_canvas({"a": np.ones((3, 4)), "b": np.ones((5, 2))}, growth=1.0)
    >>> {k: v.shape for k, v in c.items()}
    {'a': (6, 6), 'b': (6, 6)}
    """
    growth = check_scalar(growth, "growth", low=1.0, high=10.0)
    if not images:
        raise VeilError("images is empty")
    ims = {k: as_float_image(v, f"images[{k!r}]", min_ndim=2, max_ndim=2)
           for k, v in images.items()}
    diag = max(math.hypot(*im.shape) for im in ims.values())
    side = math.ceil(growth * diag)
    side += side % 2
    return {k: degrade.embed(im, shape=(side, side)) for k, im in ims.items()}
