"""Simulation of participating media on clear images (SPEC §4 applications, §5).

- :func:`weather`, :func:`glow` — the multiple-scattering spread of the atmosphere (thesis ch. 2).
- :func:`medium`, :func:`single_scattering` — depth-aware media with ambient light (thesis ch. 3)
  and the single-scattering baseline.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from . import _convolution, _grid, _validate
from ._convolution import (
    CONVOLVE_METHODS,
    CONVOLVE_MODES,
    channel_values,
    check_image,
    convolve,
    convolve_array,
    dct_eigenvalues,
    finish_output,
    work_dtype,
)
from ._errors import VeilError

__all__ = [
    "CONVOLVE_METHODS",
    "CONVOLVE_MODES",
    "convolve",
    "dct_eigenvalues",
    "glow",
    "medium",
    "single_scattering",
    "weather",
    "weather_kernel",
]

# Engine names other modules still import from here; their home is veil._convolution.
_as_channels = _convolution.as_channels
_channel_values = _convolution.channel_values
_check_image = _convolution.check_image
_check_kernel = _convolution.check_kernel
_convolve = _convolution.convolve_array
_dct_forward = _convolution.dct_forward
_dct_inverse = _convolution.dct_inverse
_dct_lambda = _convolution.dct_lambda
_output = _convolution.finish_output
_from_channels = _convolution.from_channels
_is_symmetric = _convolution.is_symmetric

# ---------------------------------------------------------------------------------------------
# Weather and night glow (weather developer; SPEC §4 application 1).
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _apsf_kernel(T: float, q: float, model: str, pixel_angle: float | None,
                 pixel_scale: float | None, form: str, energy: float, include_direct: bool,
                 max_size: int | None) -> np.ndarray:
    # Kernels depend only on these scalars; building one (pixel-area integration) costs more
    # than applying it, so repeated calls (frames, depth layers, estimation) reuse it.
    from . import apsf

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
    Other arguments as in :func:`veil.apsf.kernel` (``None``: its defaults). The result is
    read-only (shared by the cache).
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
    model, pixel_angle, pixel_scale, form, energy, max_size
        Passed to :func:`veil.apsf.kernel` (``None``: its defaults, e.g.
        ``apsf.DEFAULT_PIXEL_ANGLE`` radians per pixel).
    method : {"auto", "direct", "fft", "dct"}
        As in :func:`convolve`. The APSF kernel is symmetric, so "auto" takes the exact DCT
        path for large kernels (timings for 1080p RGB in ``docs/weather.md``).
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
    distance); use :func:`medium` with a depth map otherwise. Saturated pixels of integer
    images under-represent bright sources, so glow around them is too faint — see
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
    arr = check_image(image, channel_axis, dtype=dtype)
    k = weather_kernel(T, q, model=model, pixel_angle=pixel_angle, pixel_scale=pixel_scale,
                       form=form, energy=energy, include_direct=True, max_size=max_size)
    _validate.check_choice(method, "method", CONVOLVE_METHODS)
    workers = _validate.check_int(workers, "workers")
    out = convolve_array(arr, k, method=method, mode="reflect",
                    precision="double" if dtype == np.float64 else "single", workers=workers)
    return finish_output(out, image, channel_axis)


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
    model, pixel_angle, pixel_scale, form, energy, max_size, method, precision,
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
    arr = check_image(image, channel_axis, dtype=dtype)
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0,
                                       low_open=True)
    gain = _validate.check_scalar(gain, "gain", low=0.0)
    k = weather_kernel(T, q, model=model, pixel_angle=pixel_angle, pixel_scale=pixel_scale,
                       form=form, energy=energy, include_direct=True, max_size=max_size)
    _validate.check_choice(method, "method", CONVOLVE_METHODS)
    workers = _validate.check_int(workers, "workers")
    mask, light = _light_map(arr, lights, threshold)
    m = mask if arr.ndim == 2 else mask[..., None]
    spread = convolve_array(light * gain, k, method=method, mode="reflect",
                       precision="double" if dtype == np.float64 else "single",
                       workers=workers)
    out = np.where(m, 0.0, arr) + spread
    return finish_output(out.astype(dtype, copy=False), image, channel_axis)


# ---------------------------------------------------------------------------------------------
# Participating media with depth and the single-scattering baseline (media developer;
# SPEC §5, §5.1). The glow of every depth layer is summed in the DCT domain (reflect borders
# are exact there, see dct_eigenvalues), on a grid `scale` times coarser than the image: the
# glow is wide and low-frequency, the sharp detail travels in the direct term at full size.
# ---------------------------------------------------------------------------------------------


def _as_medium(medium: Any) -> Any:
    from . import media as _media

    if isinstance(medium, str):
        return _media.preset(medium)
    if not isinstance(medium, _media.Medium):
        raise VeilError("medium must be a veil.media.Medium or a preset name "
                        f"(one of {sorted(_media.PRESETS)}), got {type(medium).__name__}")
    return medium


def _medium_channels(med: Any, n: int) -> dict[str, Any]:
    # Per-channel medium fields broadcast to the image's n channels (gray: the mean).
    def per(vals: Any, name: str) -> np.ndarray | None:
        if vals is None:
            return None
        a = np.asarray(vals, dtype=np.float64).reshape(-1)
        if a.size == n:
            return a
        if a.size == 1:
            return np.repeat(a, n)
        if n == 1:
            return np.array([a.mean()])
        raise VeilError(f"medium.{name} has {a.size} channels but the image has {n}; use a "
                        f"medium with {n} channels (or 1)")
    return {"beta": per(med.beta, "beta"), "beta_b": per(med.beta_backscatter,
                                                         "beta_backscatter"),
            "ambient": per(med.ambient, "ambient"), "illum": per(med.illumination,
                                                                "illumination"),
            "thickness": per(med.thickness, "thickness")}


def _check_camera(camera: Any) -> tuple[float, float, float, float]:
    try:
        vals = tuple(float(v) for v in camera)
    except (TypeError, ValueError):
        raise VeilError("camera must be (fx, fy, cx, cy) in pixels (or veil.data.Camera), "
                        f"got {camera!r}") from None
    if len(vals) != 4:
        raise VeilError(f"camera must be (fx, fy, cx, cy), got {len(vals)} values")
    fx = _validate.check_scalar(vals[0], "camera fx", low=0.0, low_open=True)
    fy = _validate.check_scalar(vals[1], "camera fy", low=0.0, low_open=True)
    cx = _validate.check_scalar(vals[2], "camera cx")
    cy = _validate.check_scalar(vals[3], "camera cy")
    return fx, fy, cx, cy


def _check_depth(depth: Any, shape: tuple[int, int], name: str = "depth") -> np.ndarray | float:
    """z-depth in metres: a scalar or an (H, W) map; NaN / +inf mean infinitely far."""
    if isinstance(depth, (str, bytes)) or depth is None:
        raise VeilError(f"{name} must be a number or an (H, W) array of metres, got {depth!r}")
    arr = np.asarray(depth)
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be numeric (metres), got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim == 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (0, 2) or (arr.ndim == 2 and arr.shape != shape):
        raise VeilError(f"{name} must be a scalar or have the image's shape {shape}, "
                        f"got shape {arr.shape}")
    if arr.size == 0:
        raise VeilError(f"{name} is empty")
    if np.any(arr < 0) or np.any(arr == -np.inf):
        raise VeilError(f"{name} has negative values (min {np.nanmin(arr):g}); depth is a "
                        "distance in metres, >= 0 (use inf or NaN for sky)")
    arr = np.where(np.isnan(arr), np.inf, arr)
    return float(arr) if arr.ndim == 0 else arr


def _ray_length(z: np.ndarray | float, shape: tuple[int, int], camera: Any,
                magnification: float = 1.0) -> np.ndarray | float:
    # ℓ = z · sqrt(1 + ((u − c_x)/f_x)² + ((v − c_y)/f_y)²)  (SPEC §5.1; u = column, v = row,
    # OpenCV convention as calibration files give it). A flat port's magnification m makes
    # the apparent focal length m·f.
    if camera is None:
        return z
    fx, fy, cx, cy = _check_camera(camera)
    h, w = shape
    u = (np.arange(w) - cx) / (fx * magnification)
    v = (np.arange(h) - cy) / (fy * magnification)
    factor = np.sqrt(1.0 + v[:, None] ** 2 + u[None, :] ** 2)
    with np.errstate(invalid="ignore"):
        return np.asarray(z) * factor


def _zoom_about(arr: np.ndarray, m: float, centre: tuple[float, float],
                order: int) -> np.ndarray:
    # Apparent magnification m about `centre` (row, col): out(p) = in(c + (p - c) / m).
    from scipy import ndimage

    h, w = arr.shape[:2]
    rows = centre[0] + (np.arange(h) - centre[0]) / m
    cols = centre[1] + (np.arange(w) - centre[1]) / m
    coords = np.meshgrid(rows, cols, indexing="ij")
    if arr.ndim == 2:
        return ndimage.map_coordinates(arr, coords, order=order, mode="nearest")
    return np.stack([ndimage.map_coordinates(arr[..., c], coords, order=order, mode="nearest")
                     for c in range(arr.shape[-1])], axis=-1)


# The coarse-grid rules live in veil._grid (one home for NumPy, augment and torch).
_check_scale = _grid.check_glow_scale
_downsample = _grid.downsample
_upsample = _grid.upsample


def _energy_weights(T: float, q: float) -> tuple[float, float]:
    """``(exp(−T), S)`` for any T: :func:`veil.apsf.glow_weights` (the off-grid rule)."""
    from . import apsf

    return apsf.glow_weights(T, q)


def _kernel_Tq(T: float, q: float) -> tuple[float, float]:
    # The (T, q) at which the glow kernel's shape is taken (nearest calibrated point).
    from . import apsf

    return apsf.glow_shape_point(T, q)


@functools.lru_cache(maxsize=48)
def _glow_eigen(T: float, q: float, model: str, pixel_angle: float | None,
                shape: tuple[int, int], include_direct: bool = False) -> np.ndarray:
    # DCT-domain eigenvalues of the glow kernel h_{T,q} on a grid of `shape` (float32).
    k = weather_kernel(T, q, model=model, pixel_angle=pixel_angle,
                       include_direct=include_direct)
    lam = dct_eigenvalues(k, shape).astype(np.float32)
    lam.setflags(write=False)
    return lam


def _dct2(x: np.ndarray) -> np.ndarray:
    from scipy import fft as sfft

    return sfft.dctn(x, type=2, axes=(0, 1), norm="ortho", workers=-1)


def _idct2(x: np.ndarray) -> np.ndarray:
    from scipy import fft as sfft

    return sfft.idctn(x, type=2, axes=(0, 1), norm="ortho", workers=-1)


def _layer_nodes(ell: np.ndarray | float, layers: int) -> np.ndarray:
    """Distances (m) of the depth layers: uniform between the nearest and farthest finite ℓ."""
    finite = np.asarray(ell)[np.isfinite(ell)]
    if finite.size == 0:
        return np.zeros(0)
    lo, hi = float(finite.min()), float(finite.max())
    if layers == 1 or hi - lo <= 1e-9 * max(hi, 1.0):
        return np.array([float(np.median(finite)) if layers == 1 else lo])
    return np.linspace(lo, hi, layers)


def _layer_weights(ell: np.ndarray | float, nodes: np.ndarray, k: int) -> np.ndarray | float:
    # Hat function of node k (linear interpolation in ℓ between neighbouring layers); 0 on
    # the sky. With one node every finite pixel has weight 1.
    if nodes.size == 1:
        return np.where(np.isfinite(ell), 1.0, 0.0)
    e = np.zeros(nodes.size)
    e[k] = 1.0
    ell_arr = np.asarray(ell, dtype=np.float64)
    return np.where(np.isfinite(ell_arr), np.interp(np.where(np.isfinite(ell_arr), ell_arr,
                                                             nodes[-1]), nodes, e), 0.0)


class _Glow:
    """The layered glow operator ``G x = Σ_k S_k · h_k * (W_k x)`` of :func:`medium`.

    Layers are distances ``nodes`` (m); per channel the optical thickness of layer k is
    ``T_kc = beta_c · nodes[k]`` (or the medium's constant thickness), ``S_kc`` the scattered
    fraction and ``h_kc`` the glow kernel of :func:`veil.apsf.kernel` at the coarse grid's
    pixel angle ``scale · pixel_angle``. ``W_k`` are hat functions in ℓ (each pixel split
    linearly between its two neighbouring layers); the masked images are block-averaged onto
    the coarse grid in one pass (``np.bincount``), transformed together by one DCT-II per
    channel, weighted by the kernels' DCT eigenvalues, summed over layers and transformed
    back once.
    """

    def __init__(self, ell: np.ndarray | float, shape: tuple[int, int], T_nodes: np.ndarray,
                 nodes: np.ndarray, q: float, model: str, pixel_angle: float | None,
                 scale: int, glow_limit: float = math.inf):
        from . import apsf

        h, w = shape
        self.shape, self.nodes, self.scale = shape, nodes, scale
        hc, wc = -(-h // scale), -(-w // scale)
        self.coarse = (hc, wc)
        pa = apsf.DEFAULT_PIXEL_ANGLE if pixel_angle is None else pixel_angle
        K = T_nodes.shape[0]
        self.T = T_nodes  # (K, C)
        self.S = np.zeros_like(T_nodes)
        self.eig = np.zeros((K, T_nodes.shape[1], hc, wc), np.float32)
        for k in range(K):
            for c in range(T_nodes.shape[1]):
                t = float(T_nodes[k, c])
                if not np.isfinite(t) or t <= 1e-9:
                    continue  # no scattering at T = 0
                # Glow weight: the APSF's scattered fraction, capped at glow_limit · e^{-T}
                # (see Medium.glow_limit).
                self.S[k, c] = min(_energy_weights(t, float(q))[1], glow_limit * math.exp(-t))
                tk, qk = _kernel_Tq(t, float(q))
                self.eig[k, c] = self.S[k, c] * _glow_eigen(
                    round(tk, 12), qk, str(model), float(pa * scale), self.coarse)
        # Layer index k0 and fraction a of every pixel (ℓ between nodes k0 and k0 + 1);
        # the sky goes to a dummy layer K that is dropped.
        ell_map = np.broadcast_to(np.asarray(ell, dtype=np.float64), shape)
        finite = np.isfinite(ell_map)
        if K == 1:
            k0 = np.zeros(shape, np.int64)
            a = np.zeros(shape, np.float32)
        else:
            pos = np.interp(np.where(finite, ell_map, nodes[0]), nodes, np.arange(K))
            k0 = np.minimum(np.floor(pos).astype(np.int64), K - 2)
            a = (pos - k0).astype(np.float32)
        k0 = np.where(finite, k0, K)
        a = np.where(finite, a, 0.0).astype(np.float32)
        rows = np.arange(h) // scale
        cols = np.arange(w) // scale
        block = (rows[:, None] * wc + cols[None, :]).reshape(-1)
        nb = hc * wc
        self._i0 = (k0.reshape(-1) * nb + block)
        self._i1 = np.minimum(k0.reshape(-1) + 1, K) * nb + block
        self._a = a.reshape(-1)
        self._nbins = (K + 1) * nb
        counts = np.bincount(block, minlength=nb).astype(np.float32)
        self._inv_count = 1.0 / np.maximum(counts, 1.0)
        self.finite = finite

    def layer_stack(self, xc: np.ndarray) -> np.ndarray:
        """Block means of ``W_k · x`` for one channel ``x`` (H, W): (K, Hc, Wc)."""
        K = self.T.shape[0]
        nb = self.coarse[0] * self.coarse[1]
        x = xc.reshape(-1).astype(np.float32)
        ax = self._a * x
        acc = np.bincount(self._i0, weights=x - ax, minlength=self._nbins)
        if K > 1:
            acc += np.bincount(self._i1, weights=ax, minlength=self._nbins)
        stack = acc[: K * nb].reshape(K, nb) * self._inv_count
        return stack.reshape(K, *self.coarse).astype(np.float32)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``Σ_k S_k h_k * (W_k x)`` for ``x`` (H, W, C): each source spreads by its layer."""
        return self.apply_stacks([self.layer_stack(x[..., c]) for c in range(x.shape[-1])])

    def apply_stacks(self, stacks: list[np.ndarray]) -> np.ndarray:
        """The glow from per-channel coarse layer stacks (K, Hc, Wc) (see layer_stack)."""
        from scipy import fft as sfft

        nch = len(stacks)
        acc = np.empty((*self.coarse, nch), np.float32)
        for c in range(nch):
            spec = sfft.dctn(stacks[c], type=2, axes=(1, 2), norm="ortho", workers=-1)
            acc[..., c] = np.einsum("kij,kij->ij", spec, self.eig[:, c])
        return _upsample(_idct2(acc), self.shape, self.scale)


def medium(
    image: Any,
    medium: Any,
    depth: Any = None,
    *,
    layers: int = 8,
    camera: Any = None,
    glow_scale: int | str = "auto",
    precision: str = "auto",
    channel_axis: int | None = -1,
) -> np.ndarray:
    r"""Render a participating medium with depth on a clear image (SPEC §5, thesis ch. 3).

    Per colour channel c, with ℓ the distance along the ray (metres), the direct optical
    thickness ``T_c = β_c ℓ``, ``t_c = exp(−T_c)``, the backscatter transmission
    ``t^B_c = exp(−β^B_c ℓ)``, the scattered fraction ``S_c = scattered_fraction(T_c, q)``
    (capped: ``min(S, glow_limit · t_c)``, see :class:`veil.media.Medium`) and glow kernel
    ``h_{T_c, q}`` of :mod:`veil.apsf`, illumination ``ι_c`` and ambient ``L_c``:

    .. math::

        I_c = ι_c t_c f_c + L_c (1 − t^B_c) + \sum_y S_c(y)\, h_{T_c(y)}(x − y)\,
              (ι_c f_c(y) − L_c)

    - ``ι_c t_c f_c`` — the direct signal: fine detail attenuated by ``exp(−β ℓ)``, the
      scene lit through the medium (``ι``, SPEC §5: 0.5–0.8 for haze / fog);
    - ``L_c (1 − t^B_c)`` — the veiling light (airlight; Akkaynak & Treibitz's backscatter
      term under water);
    - the last term is the multiple-scattered light, a wide low-frequency glow of weight
      ``S`` (``apsf.energy_weights``). It is the glow of the object's *contrast* with the
      ambient: linearizing about a uniform environment of radiance ``L`` — in which the
      image is ``L`` everywhere — the scattered object light ``S · ι f * h`` replaces the
      share ``S · L`` of the veil that forward scattering would have drawn from that
      direction. So a scene of radiance ``L`` stays ``L``, the veil in front of a large
      dark surface stays below ``L (1 − t)`` (both observed in physically based renders,
      SPEC §5), and the object light is ``(t + S)/t`` = 1.2–2.4× its direct transmission.

    The lens (``medium.kind == "lens"``) conserves energy instead:
    ``I = (1 − g) · (w f + (1 − w) h * f) + g L`` with ``w = t / (t + S)`` and glare ``g``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Clear image (scene radiance), uint8 / uint16 / float; the output keeps the dtype.
        A gray image uses the channel mean of the medium's coefficients.
    medium : veil.media.Medium or str
        The medium, or a preset name (:data:`veil.media.PRESETS`).
    depth : float or (H, W) array_like, optional
        z-depth in metres (≥ 0), or a scalar distance. ``+inf`` and NaN mean infinitely far
        (sky, or no measurement): such pixels show the ambient colour ``L`` and emit no glow.
        ``None``: ``medium.distance``; not needed for a medium with constant ``thickness``
        (misty glass, lens), which ignores it.
    layers : int, default 8
        Number of depth layers (≥ 1) for the depth-varying glow. The direct and veil terms
        are exact per pixel; only the glow kernel is interpolated linearly between layers
        placed uniformly in ℓ. More layers: more accurate, proportionally slower (the error
        against a per-pixel reference is measured in ``tests/test_simulate_medium.py``).
    camera : (fx, fy, cx, cy) or veil.data.Camera, optional
        Intrinsics in pixels: the distance along the ray is
        ``ℓ = z · sqrt(1 + ((u − c_x)/f_x)² + ((v − c_y)/f_y)²)`` (SPEC §5.1). Without it
        ``ℓ = depth``.
    glow_scale : int or "auto", default "auto"
        The glow is computed on a grid this many times coarser (block means, kernels at the
        coarse pixel angle) and interpolated back: "auto" keeps images up to 2^15 pixels at
        full resolution and uses 4 for 741×500, 8 for 1080p (measured error in
        docs/media.md: mean 2e-4, max 2e-3 at 8).
    precision : {"auto", "single", "double"}, default "auto"
        Arithmetic of the per-pixel terms: "auto" is float64 up to 2^20 pixels and float32
        above (relative error ~1e-7, twice less memory traffic). The glow is always float32.
    channel_axis : int or None, default -1
        Colour axis of a 3-D image.

    Returns
    -------
    ndarray
        The degraded image, same shape and dtype family as ``image`` (float output clipped
        at 0 below; integers clipped and rounded).

    Raises
    ------
    VeilError
        Bad image; depth negative, of another shape, or missing; bad camera; a medium whose
        channel count differs from the image's; ``layers < 1``.

    Notes
    -----
    Halos at depth edges: each source pixel spreads with the kernel of its *own* distance
    (scatter, not gather), so a bright near object glows over the farther background next
    to it — as scattered light in the medium in front of it does — and a distant one spreads
    its wider glow over the near object. The masks are not renormalized (no dark or bright
    seams from normalization); the occlusion of scattered background light by a near object
    is not modelled. Weak points: a single scattering albedo of 1 for the kernel; ι and L
    are constant over the image; the flat-port magnification zooms about the principal point
    without modelling refraction's distortion.

    References
    ----------
    The thesis, chapter 3; S. G. Narasimhan and S. K. Nayar, "Vision and the atmosphere",
    IJCV 48(3), 2002; D. Akkaynak and T. Treibitz, "A revised underwater image formation
    model", CVPR 2018.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.media import Medium
    >>> img = np.full((32, 32, 3), 0.5)
    >>> clear = Medium(beta=(0.0, 0.0, 0.0))
    >>> bool(np.allclose(medium(img, clear, 10.0), img))
    True
    >>> fog = Medium(beta=(0.1, 0.1, 0.1), q=0.9, ambient=(0.8, 0.8, 0.8))
    >>> out = medium(img, fog, np.full((32, 32), np.inf))
    >>> bool(np.allclose(out, 0.8))
    True
    """
    med = _as_medium(medium)
    arr = check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    layers = _validate.check_int(layers, "layers", minimum=1)
    _validate.check_choice(precision, "precision", ("auto", "single", "double"))
    p = _medium_channels(med, nch)
    scale = _check_scale(glow_scale, (h, w))
    if med.magnification != 1.0:
        if camera is not None:
            _fx, _fy, cx, cy = _check_camera(camera)
            centre = (cy, cx)
        else:
            centre = ((h - 1) / 2.0, (w - 1) / 2.0)
        f = _zoom_about(f, med.magnification, centre, order=1)

    if p["thickness"] is not None:
        out = _medium_constant(f, med, p, scale)
    else:
        if depth is None:
            if med.distance is None:
                raise VeilError(f"depth is required for medium {med.name!r} (a distance in "
                                "metres or an (H, W) depth map); or give the medium a "
                                "distance")
            depth = med.distance
        z = _check_depth(depth, (h, w))
        if med.magnification != 1.0 and np.ndim(z) == 2:
            z = _zoom_about(np.asarray(z), med.magnification, centre, order=0)
        ell = _ray_length(z, (h, w), camera, med.magnification)
        work = np.float64 if (precision == "double" or (
            precision == "auto" and h * w <= 2 ** 20)) else np.float32
        out = _medium_depth(f.astype(work, copy=False), med, p, ell, layers, scale, work)
    out = np.maximum(out, 0.0)
    if gray:
        out = out[..., 0]
    return finish_output(out, image, channel_axis)


def _medium_depth(f: np.ndarray, med: Any, p: dict, ell: np.ndarray | float, layers: int,
                  scale: int, work: type = np.float64) -> np.ndarray:
    h, w, nch = f.shape
    beta, beta_b, amb, ill = p["beta"], p["beta_b"], p["ambient"], p["illum"]
    ell_map = np.broadcast_to(np.asarray(ell, dtype=np.float64), (h, w))
    sky = ~np.isfinite(ell_map)
    any_sky = bool(sky.any())
    ell_safe: np.ndarray = (np.where(sky, 0.0, ell_map) if any_sky else ell_map).astype(
        work, copy=False)
    out: np.ndarray = np.empty((h, w, nch), work)
    contrast = np.empty((h, w, nch), np.float32)
    for c in range(nch):
        t = np.exp(ell_safe * work(-beta[c]))  # direct transmission
        t_b = t if beta_b[c] == beta[c] else np.exp(ell_safe * -beta_b[c])
        fc = f[..., c]
        out[..., c] = ill[c] * t * fc + amb[c] * (1.0 - t_b)
        contrast[..., c] = ill[c] * fc - amb[c]  # the sky emits no glow (layer weights 0)
    if any_sky:
        out[sky] = amb  # infinitely far: only the ambient light
    if np.any(beta > 0) and not np.all(sky):
        e = ell_map if np.ndim(ell) else float(ell)
        nodes = _layer_nodes(e, layers)
        glow_op = _Glow(e, (h, w), nodes[:, None] * beta[None, :], nodes, med.q, med.model,
                        med.pixel_angle, scale, med.glow_limit)
        out += glow_op.apply(contrast)
    return out


def _medium_constant(f: np.ndarray, med: Any, p: dict, scale: int) -> np.ndarray:
    # Thin layer of constant optical thickness (misty glass) or a lens.
    h, w, _ = f.shape
    T = p["thickness"]
    t = np.exp(-T)
    glow_op = _Glow(1.0, (h, w), T[None, :], np.array([1.0]), med.q, med.model,
                    med.pixel_angle, scale, math.inf if med.kind == "lens" else med.glow_limit)
    if med.kind == "lens":
        S = np.array([_energy_weights(float(x), float(med.q))[1] for x in T])
        wdir = t / (t + S)
        spread = glow_op.apply(f) / np.where(S > 0, S, 1.0)  # h * f (unit-weight glow)
        blurred = wdir * f + (1.0 - wdir) * spread
        glare = med.glare
        amb = p["ambient"] if p["ambient"] is not None else f.mean(axis=(0, 1))
        return (1.0 - glare) * blurred + glare * amb
    amb, ill = p["ambient"], p["illum"]
    t_b = np.exp(-T)
    return ill * t * f + amb * (1.0 - t_b) + glow_op.apply(ill * f - amb)


def _dark_channel(img: np.ndarray, patch: int) -> np.ndarray:
    # He, Sun & Tang eq. (5): min over colour, then a patch x patch minimum filter.
    from scipy import ndimage

    return ndimage.minimum_filter(img.min(axis=-1), size=patch, mode="nearest")


def _airlight(img: np.ndarray, dark: np.ndarray, fraction: float = 0.001) -> np.ndarray:
    # He, Sun & Tang §4.4: among the brightest `fraction` of the dark channel, the colour of
    # the input pixel with the highest intensity.
    n = max(1, round(fraction * dark.size))
    idx = np.argpartition(dark.reshape(-1), dark.size - n)[-n:]
    flat = img.reshape(-1, img.shape[-1])[idx]
    return flat[np.argmax(flat.sum(axis=-1))].copy()


def single_scattering(
    image: Any,
    depth: Any,
    beta: Any,
    ambient: Any = None,
    *,
    camera: Any = None,
    guided: bool = True,
    radius: int = 20,
    eps: float = 1e-3,
    patch: int = 15,
    channel_axis: int | None = -1,
) -> np.ndarray:
    """Single-scattering fog, the Foggy Cityscapes baseline (Sakaridis et al. 2018).

    ``I = R t + L (1 − t)``, ``t = exp(−β ℓ)`` (their eqs. 1–2), with ℓ the distance along
    the ray from the depth and the camera (SPEC §5.1); the transmission map is refined by a
    guided filter guided by the clear image ``R`` (their §3, to align the depth's edges with
    the image's), and L is estimated, when not given, as in He, Sun & Tang: the brightest
    0.1 % of the clear image's dark channel. Implemented from the paper.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        The clear image R; dtype kept.
    depth : float or (H, W) array_like
        z-depth in metres (≥ 0; inf / NaN = sky: t = 0, the pixel becomes L).
    beta : float or sequence
        Attenuation coefficient in m⁻¹ (≥ 0); Foggy Cityscapes uses 0.005, 0.01, 0.02
        (visibility 600, 300, 150 m with ε = 0.05). A sequence gives one per channel.
    ambient : float or sequence, optional
        Atmospheric light L; default estimated from the clear image.
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the ray length; without them ℓ = depth.
    guided : bool, default True
        Refine t with a guided filter (colour guide R; the fast, subsampled variant above
        2^17 pixels).
    radius : int, default 20
        Guided-filter radius in pixels (our default; the paper works at 2048×1024).
    eps : float, default 1e-3
        Guided-filter regularization.
    patch : int, default 15
        Dark-channel patch for the L estimate.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray
        The foggy image, same shape and dtype family as ``image``.

    Raises
    ------
    VeilError
        Bad image, depth or parameters.

    Notes
    -----
    Weak points (why veil offers :func:`medium`): no multiple scattering — distant detail
    fades but never blurs, and the scene is not dimmed by the fog's illumination; a single
    L; ``t`` after guided filtering can leave halos where depth and image edges disagree.

    References
    ----------
    C. Sakaridis, D. Dai, L. Van Gool, "Semantic foggy scene understanding with synthetic
    data", IJCV 126(9), 2018. K. He, J. Sun, X. Tang, "Single image haze removal using dark
    channel prior", IEEE TPAMI 33(12), 2011.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((16, 16, 3), 0.2)
    >>> out = single_scattering(img, 100.0, 0.01, ambient=0.9)
    >>> round(float(out[0, 0, 0]), 4)   # 0.2 e^-1 + 0.9 (1 - e^-1)
    0.6425
    """
    from ._guided import auto_subsample, guided_filter

    arr = check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    b = channel_values(beta, "beta")
    if b.size not in (1, nch):
        raise VeilError(f"beta must be a scalar or one value per channel ({nch}), got {beta!r}")
    for v in b:
        _validate.check_scalar(v, "beta", low=0.0)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    patch = _validate.check_int(patch, "patch", minimum=1)
    z = _check_depth(depth, (h, w))
    ell = np.broadcast_to(np.asarray(_ray_length(z, (h, w), camera), float), (h, w))
    if ambient is None:
        amb = _airlight(f, _dark_channel(f, patch))
    else:
        amb = channel_values(ambient, "ambient")
        if amb.size not in (1, nch):
            raise VeilError(f"ambient must be a scalar or one value per channel ({nch})")
        for v in amb:
            _validate.check_scalar(v, "ambient", low=0.0)
        amb = np.broadcast_to(amb, (nch,))
    with np.errstate(over="ignore", invalid="ignore"):
        t = np.exp(-ell[..., None] * b)
    t = np.where(np.isfinite(ell)[..., None], t, 0.0)
    if _validate.check_bool(guided, "guided") and np.ptp(t) > 0:
        guide = f if nch == 3 else f.mean(axis=-1)
        sub = auto_subsample((h, w), radius)
        t = np.stack([guided_filter(guide, t[..., c], radius, eps, subsample=sub)
                      for c in range(t.shape[-1])], axis=-1)
        t = np.clip(t, 0.0, 1.0)
    out = f * t + amb * (1.0 - t)
    if gray:
        out = out[..., 0]
    return finish_output(out, image, channel_axis)
