"""Weather and night glow: the atmosphere's multiple-scattering spread on a clear image
(SPEC §4 application 1, thesis §2.3.1)."""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np

from .. import _grid, _validate
from .._convolution import (
    CONVOLVE_METHODS,
    check_image,
    check_image_scratch,
    convolve_array,
    convolve_eigen,
    dct_lambda,
    finish_output,
    split_kernel,
    split_key,
    split_lambda,
    work_dtype,
)
from .._errors import VeilError
from .._memory import check_memory, image_bytes

__all__ = ["glow", "warn_large_kernel", "weather", "weather_eigenvalues", "weather_kernel"]


@functools.lru_cache(maxsize=64)
def _apsf_kernel(T: float, q: float, model: str, pixel_angle: float | None,
                 pixel_scale: float | None, form: str, energy: float, include_direct: bool,
                 max_size: int | None) -> np.ndarray:
    # Kernels depend only on these scalars; building one (pixel-area integration) costs more
    # than applying it, so repeated calls (frames, depth layers, estimation) reuse it.
    from .. import apsf

    opts: dict[str, Any] = {"model": model, "form": form, "energy": energy,
                            "include_direct": include_direct}
    if pixel_angle is not None:
        opts["pixel_angle"] = pixel_angle
    if pixel_scale is not None:
        opts["pixel_scale"] = pixel_scale
    if max_size is not None:
        opts["max_size"] = max_size
    k = np.asarray(apsf.kernel(T, q, **opts), dtype=np.float64)
    k.setflags(write=False)
    return k


def weather_kernel(T: float, q: float, *, model: str = "calibrated",
                   pixel_angle: float | None = None, pixel_scale: float | None = None,
                   form: str = "radial", energy: float = 0.995, include_direct: bool = True,
                   max_size: int | None = None) -> np.ndarray:
    """The image-formation kernel of :func:`weather` (cached :func:`veil.apsf.kernel`).

    ``include_direct=True`` gives ``w δ + (1 − w) h_glow`` with
    ``w = e^{−T} / (e^{−T} + scattered_fraction(T, q))`` (SPEC §4); ``False`` the glow only.
    Other arguments as in :func:`veil.apsf.kernel` (``None``: its defaults, e.g.
    ``apsf.DEFAULT_PIXEL_ANGLE``; :func:`weather` and :func:`glow`, which know the image,
    use :func:`veil.media.default_pixel_angle` of its width instead). The result is read-only
    (shared by the cache). This is the full-resolution kernel; :func:`weather` splits wide
    ones (see its ``glow_scale``).
    """
    T = _validate.check_scalar(T, "T", low=0.0, low_open=True)
    q = _validate.check_scalar(q, "q", low=0.0, high=1.0, low_open=True, high_open=True)
    pa = None if pixel_angle is None else _validate.check_scalar(
        pixel_angle, "pixel_angle", low=0.0, low_open=True)
    ps = None if pixel_scale is None else _validate.check_scalar(
        pixel_scale, "pixel_scale", low=0.0, low_open=True)
    ms = None if max_size is None else _validate.check_int(max_size, "max_size", minimum=1)
    return _apsf_kernel(T, q, str(model), pa, ps, str(form), float(energy),
                        bool(include_direct), ms)


#: The near part of a split kernel is exact at full resolution up to ``SPLIT_INNER · s`` pixels
#: and fades out by ``SPLIT_OUTER · s`` (``s`` the coarse-grid factor); beyond, the glow is
#: sampled every ``s`` pixels (the error against the full-resolution kernel is in
#: docs/media.md).
SPLIT_INNER: int = 4
SPLIT_OUTER: int = 8

#: A kernel more than this many times the image's larger side draws a warning: its glow
#: spreads far beyond the frame (usually a pixel angle too small for the image).
LARGE_KERNEL_RATIO: float = 8.0


@functools.lru_cache(maxsize=32)
def _split_kernels(T: float, q: float, model: str, pixels_per_unit: float, form: str,
                   energy: float, scale: int, max_size: int | None
                   ) -> tuple[np.ndarray, np.ndarray, tuple] | None:
    """Near (full resolution) and far (coarse) parts of the image-formation kernel, and
    their spectrum cache key (:func:`veil._convolution.split_key`, kept with them).

    None when the kernel fits within the near part anyway (the full kernel is small).
    """
    from .. import apsf

    coarse = _apsf_kernel(T, q, model, None, pixels_per_unit / scale, form, energy, False,
                          max_size)
    inner, outer = SPLIT_INNER * scale, SPLIT_OUTER * scale
    if (coarse.shape[0] // 2) * scale <= outer:
        return None
    core = np.asarray(apsf.kernel(T, q, model=model, pixel_scale=pixels_per_unit, form=form,
                                  energy=1.0, include_direct=False,
                                  cone=outer / pixels_per_unit), dtype=np.float64)
    near, far = split_kernel(core, coarse, scale, inner, outer)
    # The direct (unscattered) weight w of apsf.kernel(include_direct=True), read off the
    # coarse kernels so the rule stays apsf's: centre = w + (1 - w) * glow centre.
    with_direct = _apsf_kernel(T, q, model, None, pixels_per_unit / scale, form, energy, True,
                               max_size)
    c = coarse.shape[0] // 2
    g0 = float(coarse[c, c])
    w = (float(with_direct[c, c]) - g0) / (1.0 - g0)
    near = (1.0 - w) * near
    near[near.shape[0] // 2, near.shape[1] // 2] += w
    far = (1.0 - w) * far
    for part in (near, far):
        part.setflags(write=False)
    return near, far, split_key(near, far)


def _pixels_per_unit(model: str, pixel_angle: float | None, pixel_scale: float | None,
                     width: int) -> tuple[float | None, float | None]:
    """``(pixel_angle, pixel_scale)`` with the camera-aware default filled in."""
    if pixel_scale is not None or model == "thesis":
        return pixel_angle, pixel_scale
    if pixel_angle is None:
        from ..media import default_pixel_angle

        pixel_angle = default_pixel_angle(width)
    return pixel_angle, None


def warn_large_kernel(side: int, shape: tuple[int, ...]) -> None:
    """``UserWarning`` when a kernel side exceeds :data:`LARGE_KERNEL_RATIO` × the image."""
    big = max(shape[0], shape[1])
    if side > LARGE_KERNEL_RATIO * big:
        warnings.warn(f"the glow kernel is {side} pixels wide, {side / big:.0f}× the image "
                      f"({shape[1]}×{shape[0]}): its light spreads far beyond the frame. The "
                      "pixel angle is probably too small for this image; the default "
                      "(pixel_angle=None) is veil.media.default_pixel_angle(width), a 60° lens",
                      UserWarning, stacklevel=4)


def _weather_operator(T: float, q: float, shape: tuple[int, ...], dtype: type, *, model: str,
                      pixel_angle: float | None, pixel_scale: float | None, form: str,
                      energy: float, max_size: int | None, method: str,
                      glow_scale: int | str) -> tuple[str, np.ndarray]:
    """``("kernel", k)`` for a full-resolution kernel or ``("eigen", λ)`` for a split one."""
    from .. import apsf

    _validate.check_choice(method, "method", CONVOLVE_METHODS)
    auto = glow_scale is None or (isinstance(glow_scale, str) and glow_scale == "auto")
    fixed = None if auto else _validate.check_int(glow_scale, "glow_scale", minimum=1)
    pa, ps = _pixels_per_unit(str(model), pixel_angle, pixel_scale, shape[1])
    if str(model) == "thesis" or method in ("direct", "fft") or fixed == 1:
        k = weather_kernel(T, q, model=model, pixel_angle=pa, pixel_scale=ps, form=form,
                           energy=energy, include_direct=True, max_size=max_size)
        warn_large_kernel(k.shape[0], shape)
        return "kernel", k
    T = _validate.check_scalar(T, "T", low=0.0, low_open=True)
    q = _validate.check_scalar(q, "q", low=0.0, high=1.0, low_open=True, high_open=True)
    unit = _validate.check_scalar(ps, "pixel_scale", low=0.0, low_open=True) if ps is not None \
        else 1.0 / _validate.check_scalar(pa, "pixel_angle", low=0.0, low_open=True)
    limit = max_size if max_size is not None else apsf.MAX_KERNEL_SIZE
    limit = _validate.check_int(limit, "max_size", minimum=1)
    radius = apsf.GLOW_CONE * unit  # the widest the angular kernels get, in pixels
    scale = _grid.kernel_scale((shape[0], shape[1]), radius, limit) if fixed is None else fixed
    parts = None if scale == 1 else _split_kernels(
        T, q, str(model), float(unit), str(form), float(energy), scale,
        None if max_size is None else limit)
    if parts is None:
        k = weather_kernel(T, q, model=model, pixel_angle=pa, pixel_scale=ps, form=form,
                           energy=energy, include_direct=True, max_size=max_size)
        warn_large_kernel(k.shape[0], shape)
        return "kernel", k
    near, far, key = parts
    warn_large_kernel(far.shape[0] * scale, shape)
    return "eigen", split_lambda(near, far, scale, (shape[0], shape[1]), dtype, key)


def weather_eigenvalues(T: float, q: float, shape: tuple[int, int], *,
                        model: str = "calibrated", pixel_angle: float | None = None,
                        pixel_scale: float | None = None, form: str = "radial",
                        energy: float = 0.995, max_size: int | None = None,
                        glow_scale: int | str = "auto", precision: str = "single"
                        ) -> np.ndarray:
    """DCT eigenvalues (reflect borders) of the kernel :func:`weather` applies on ``shape``.

    The operator of ``weather(image, T, q, ...)`` for an image of ``shape`` (H, W), as used
    by deconvolution: ``DCT(weather(f)) = λ · DCT(f)`` per channel. Wide kernels are split
    (near part at full resolution, far tail on the coarse grid, see :func:`weather`'s
    ``glow_scale``), so any image size and pixel angle has eigenvalues without an oversized
    kernel. ``pixel_angle=None``: :func:`veil.media.default_pixel_angle` of ``shape[1]``.

    Returns
    -------
    (H, W) ndarray, float32 (``precision="single"``) or float64, read-only (cached).

    Examples
    --------
    >>> lam = weather_eigenvalues(2.0, 0.9, (48, 64))
    >>> lam.shape, round(float(lam[0, 0]), 5)
    ((48, 64), 1.0)
    """
    if not isinstance(shape, (tuple, list)) or len(shape) != 2:
        raise VeilError(f"shape must be an (H, W) pair of integers, got {shape!r}")
    hw = (_validate.check_int(shape[0], "shape[0]", minimum=1),
          _validate.check_int(shape[1], "shape[1]", minimum=1))
    _validate.check_choice(precision, "precision", ("single", "double"))
    dtype = np.float64 if precision == "double" else np.float32
    kind, value = _weather_operator(T, q, hw, dtype, model=model, pixel_angle=pixel_angle,
                                    pixel_scale=pixel_scale, form=form, energy=energy,
                                    max_size=max_size, method="auto", glow_scale=glow_scale)
    return value if kind == "eigen" else dct_lambda(value, hw, dtype)


def _apply_operator(arr: np.ndarray, op: tuple[str, np.ndarray], method: str, dtype: type,
                    workers: int, scratch: bool = False) -> np.ndarray:
    kind, value = op
    if kind == "eigen":
        return convolve_eigen(arr, value, workers, scratch=scratch)
    return convolve_array(arr, value, method=method, mode="reflect",
                          precision="double" if dtype == np.float64 else "single",
                          workers=workers)


#: Planned working memory of :func:`weather` and :func:`glow` beyond their input, in units
#: of the image as float64 (one float64 image-sized plane per pixel for the eigenvalues).
MEMORY_FACTOR: float = 2.0


def _check_memory(image: Any) -> None:
    img64, is64 = image_bytes(image)
    shape: tuple[int, ...] = tuple(getattr(image, "shape", ()))
    plane = 8.0 * shape[0] * shape[1] if len(shape) >= 2 else img64
    check_memory(img64 * (MEMORY_FACTOR + (0.0 if is64 else 1.0)) + 3 * plane,
                 "simulate.weather")


def weather(
    image: Any,
    T: float,
    q: float,
    *,
    model: str = "calibrated",
    pixel_angle: float | None = None,
    pixel_scale: float | None = None,
    form: str = "radial",
    energy: float = 0.995,
    max_size: int | None = None,
    glow_scale: int | str = "auto",
    method: str = "auto",
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Render weather on a clear image: ``g = f * h_{T,q}`` (thesis §2.3.1, SPEC §4 app. 1).

    The kernel is the energy-conserving image-formation kernel of
    :func:`veil.apsf.kernel` with ``include_direct=True``: the unscattered part (weight
    ``e^{−T}``) stays sharp as a delta, the scattered part (``scattered_fraction(T, q)``)
    spreads as the glow, and the kernel sums to one. There is no ambient light (airlight):
    this is the thesis's night-vision setting; :func:`medium` adds airlight and depth.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Clear image; uint8 / uint16 / float. The output has the same dtype.
    T : float
        Optical thickness ``β d`` (> 0).
    q : float
        Henyey–Greenstein forward-scattering parameter in (0, 1).
    model, pixel_scale, form, energy, max_size
        Passed to :func:`veil.apsf.kernel` (``None``: its defaults).
    pixel_angle : float, optional
        Radians per pixel. ``None`` (and no ``pixel_scale``):
        :func:`veil.media.default_pixel_angle` of the image width, a 60° lens. A kernel more
        than :data:`LARGE_KERNEL_RATIO` times the image's larger side draws a ``UserWarning``.
    glow_scale : int or "auto", default "auto"
        The glow beyond ``SPLIT_INNER · s`` pixels is sampled on a grid ``s`` times coarser
        (the near part, with the cusp and the direct light, stays at full resolution; see
        :func:`veil._convolution.split_kernel`), and the two parts are applied together as
        one full-resolution kernel in the DCT domain. "auto": the coarse-grid rule of
        :func:`veil.simulate.medium` (1 up to 2^15 pixels, 8 for 1080p), coarser where the
        kernel would otherwise exceed ``max_size``, so any image size and pixel angle works.
        ``1``: the full-resolution kernel. The measured difference is in ``docs/media.md``.
    method : {"auto", "direct", "fft", "dct"}
        As in :func:`convolve`. The APSF kernel is symmetric, so "auto" takes the exact DCT
        path for large kernels (timings for 1080p RGB in ``docs/weather.md``); "direct" and
        "fft" use the full-resolution kernel.
    precision : {"auto", "single", "double"}
        ``"auto"``: float32 arithmetic unless the input is float64.
    channel_axis : int or None
        Colour axis of a 3-D image (default last).
    workers : int
        Threads for :mod:`scipy.fft`.

    Returns
    -------
    ndarray
        The weathered image, same shape and dtype as ``image`` (integers rounded and
        clipped). With reflect borders the mean brightness is unchanged.

    Raises
    ------
    VeilError
        Bad image, T or q out of range, unknown model or method.

    Notes
    -----
    Weak points: the kernel is shift-invariant (one T for the whole frame: a scene at one
    distance); use :func:`veil.simulate.medium` with a depth map otherwise. Saturated pixels
    of integer images under-represent bright sources, so glow around them is too faint — see
    :func:`glow` and its ``gain``.

    References
    ----------
    S. G. Narasimhan and S. K. Nayar, "Shedding light on the weather", CVPR 2003 (APSF).
    The thesis, chapter 2, §2.3.1 (simulation of weather conditions).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((64, 64), np.uint8); img[32, 32] = 255
    >>> out = weather(img, 2.0, 0.9)
    >>> out.dtype, out.shape
    (dtype('uint8'), (64, 64))
    """
    dtype = work_dtype(image, precision)
    _check_memory(image)
    arr, owned = check_image_scratch(image, channel_axis, dtype=dtype)
    op = _weather_operator(T, q, arr.shape, dtype, model=model, pixel_angle=pixel_angle,
                           pixel_scale=pixel_scale, form=form, energy=energy,
                           max_size=max_size, method=method, glow_scale=glow_scale)
    workers = _validate.check_int(workers, "workers")
    # the converted copy is the transform's scratch (never the caller's own array)
    out = _apply_operator(arr, op, method, dtype, workers, owned)
    return finish_output(out, image, channel_axis, owned=True)


def _light_map(arr: np.ndarray, lights: Any, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (mask of light pixels (H, W), light intensities shaped like ``arr``)."""
    h, w = arr.shape[:2]
    if lights is None:
        lum = arr if arr.ndim == 2 else (
            arr[..., :3] @ np.array([0.2125, 0.7154, 0.0721], arr.dtype) if arr.shape[-1] >= 3
            else arr.mean(axis=-1))
        peak = float(lum.max())
        mask = (lum >= threshold * peak) if peak > 0 else np.zeros((h, w), bool)
        return mask, arr * (mask if arr.ndim == 2 else mask[..., None])
    pts = np.asarray(lights)
    if pts.dtype == bool:
        if pts.shape != (h, w):
            raise VeilError(f"lights as a mask must have the image's shape {(h, w)}, "
                            f"got {pts.shape}")
        return pts, arr * (pts if arr.ndim == 2 else pts[..., None])
    if pts.ndim == 1 and pts.size in (2, 3):
        pts = pts[None]
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.dtype.kind not in "iuf":
        raise VeilError("lights must be None, a boolean (H, W) mask, or an (n, 2) / (n, 3) "
                        f"array of (row, col[, intensity]); got shape {pts.shape}")
    _validate.check_finite(pts.astype(float), "lights")
    rows = np.rint(pts[:, 0]).astype(int)
    cols = np.rint(pts[:, 1]).astype(int)
    if np.any((rows < 0) | (rows >= h) | (cols < 0) | (cols >= w)):
        raise VeilError(f"lights positions must lie inside the image (rows 0..{h - 1}, "
                        f"cols 0..{w - 1})")
    mask = np.zeros((h, w), bool)
    mask[rows, cols] = True
    light = np.zeros_like(arr)
    if pts.shape[1] == 3:
        if np.any(pts[:, 2] < 0):
            raise VeilError("lights intensities (third column) must be >= 0")
        vals = pts[:, 2].astype(arr.dtype)
        np.add.at(light, (rows, cols), vals if arr.ndim == 2 else vals[:, None])
    else:
        light[mask] = arr[mask]
    return mask, light


def glow(
    image: Any,
    T: float,
    q: float,
    *,
    lights: Any = None,
    threshold: float = 0.95,
    gain: float = 1.0,
    model: str = "calibrated",
    pixel_angle: float | None = None,
    pixel_scale: float | None = None,
    form: str = "radial",
    energy: float = 0.995,
    max_size: int | None = None,
    glow_scale: int | str = "auto",
    method: str = "auto",
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Night glow around light sources (thesis §2.3.1, night vision; SPEC §4 app. 1).

    Only the lights are spread; the rest of the scene is left as it is (at night the lights
    dominate and there is no ambient light). With ``L`` the light image (the image's values
    at the light pixels, or the given intensities) and ``M`` the light pixels,

    ``out = image · (1 − M) + (gain · L) * h_{T,q}``,

    with ``h`` the energy-conserving image-formation kernel (direct ``e^{−T}`` part plus
    glow, see :func:`weather`). Energy: each light's total ``gain · L`` is conserved (spread,
    not created); with ``gain=1`` the image's total is unchanged up to integer clipping.
    Use ``gain > 1`` for saturated sources, whose true brightness exceeds their clipped
    pixels.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Night image; uint8 / uint16 / float, dtype kept.
    T, q : float
        Optical thickness (> 0) and forward-scattering parameter in (0, 1).
    lights : None, (n, 2) or (n, 3) array_like, or (H, W) bool array
        ``None``: pixels whose luminance (BT.709) is at least ``threshold`` times the image's
        maximum. ``(row, col)`` positions (rounded to the nearest pixel) take the image's
        value there; a third column gives the intensity (same units as the float image,
        all channels). A boolean mask selects light pixels directly.
    threshold : float
        In (0, 1]; used when ``lights`` is None.
    gain : float
        Multiplier of the lights' intensity (>= 0).
    model, pixel_angle, pixel_scale, form, energy, max_size, glow_scale, method, precision,
    channel_axis, workers
        As in :func:`weather`.

    Returns
    -------
    ndarray
        Same shape and dtype as ``image``.

    Raises
    ------
    VeilError
        Bad image, parameters, or lights outside the image.

    Notes
    -----
    Weak points: thresholding finds lights only as the brightest pixels (a bright white
    wall counts as a light); the glow is computed for a light at one distance (one T).

    References
    ----------
    S. G. Narasimhan and S. K. Nayar, "Shedding light on the weather", CVPR 2003.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((33, 33), 0.1); img[16, 16] = 1.0
    >>> out = glow(img, 2.0, 0.9, lights=[(16, 16)])
    >>> bool(out[16, 20] > 0.1), bool(abs(out.sum() - img.sum()) < 1e-6)
    (True, True)
    """
    dtype = work_dtype(image, precision)
    _check_memory(image)
    arr = check_image(image, channel_axis, dtype=dtype)
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0,
                                       low_open=True)
    gain = _validate.check_scalar(gain, "gain", low=0.0)
    op = _weather_operator(T, q, arr.shape, dtype, model=model, pixel_angle=pixel_angle,
                           pixel_scale=pixel_scale, form=form, energy=energy,
                           max_size=max_size, method=method, glow_scale=glow_scale)
    workers = _validate.check_int(workers, "workers")
    mask, light = _light_map(arr, lights, threshold)
    m = mask if arr.ndim == 2 else mask[..., None]
    spread = _apply_operator(light * gain, op, method, dtype, workers)
    out = np.where(m, 0.0, arr) + spread
    return finish_output(out.astype(dtype, copy=False), image, channel_axis)
