"""The convolution engine shared by simulation, restoration and estimation.

Padding and boundary modes, the direct / FFT / DCT paths and their choice, the DCT eigenvalues of
symmetric kernels (reflect borders), a cache of kernel spectra, and the image and kernel checks
that every image-formation function applies. Kernels are applied per colour channel, over the
last two axes of a channel-first stack. A private leaf: imports only NumPy, SciPy, ``_validate``
and ``_errors``; :mod:`veil.simulate` re-exports the public :func:`convolve` and
:func:`dct_eigenvalues`.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

__all__ = [
    "CONVOLVE_METHODS",
    "CONVOLVE_MODES",
    "as_channels",
    "channel_values",
    "check_image",
    "check_image_scratch",
    "check_kernel",
    "convolve",
    "convolve_array",
    "convolve_eigen",
    "dct_eigenvalues",
    "dct_forward",
    "dct_inverse",
    "dct_lambda",
    "finish_output",
    "from_channels",
    "is_symmetric",
    "separable_factors",
    "split_eigenvalues",
    "split_kernel",
    "split_key",
    "split_lambda",
    "split_taper",
    "work_dtype",
]

#: Boundary modes accepted by :func:`convolve` (names as in :mod:`scipy.ndimage`).
CONVOLVE_MODES = ("reflect", "mirror", "nearest", "wrap", "constant")
#: Methods accepted by :func:`convolve`.
CONVOLVE_METHODS = ("auto", "direct", "fft", "dct")

# scipy.ndimage mode -> numpy.pad mode (scipy's "reflect" is numpy's "symmetric").
_NP_PAD = {"reflect": "symmetric", "mirror": "reflect", "nearest": "edge", "wrap": "wrap",
           "constant": "constant"}
_ND_MODE = {"reflect": "reflect", "mirror": "mirror", "nearest": "nearest",
            "wrap": "grid-wrap", "constant": "constant"}
_SPECTRUM_CACHE: OrderedDict[tuple, np.ndarray] = OrderedDict()
_SPECTRUM_CACHE_SIZE = 16


def _cached_spectrum(key: tuple, make: Callable[[], np.ndarray]) -> np.ndarray:
    # Kernel spectra are reused across calls (depth layers, repeated frames, estimation).
    hit = _SPECTRUM_CACHE.get(key)
    if hit is not None:
        _SPECTRUM_CACHE.move_to_end(key)
        return hit
    value = make()
    value.setflags(write=False)
    _SPECTRUM_CACHE[key] = value
    while len(_SPECTRUM_CACHE) > _SPECTRUM_CACHE_SIZE:
        _SPECTRUM_CACHE.popitem(last=False)
    return value


def _kernel_key(kernel: np.ndarray) -> tuple:
    digest = hashlib.blake2b(np.ascontiguousarray(kernel).tobytes(), digest_size=16).digest()
    return (kernel.shape, kernel.dtype.str, digest)


def check_kernel(kernel: Any, name: str = "kernel") -> np.ndarray:
    """A 2-D, odd-sized, finite kernel with some weight, as float64 (``VeilError`` otherwise)."""
    k = _validate.as_float_image(kernel, name, min_ndim=2, max_ndim=2)
    if k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        raise VeilError(f"{name} must have odd sizes (a centre pixel), got shape {k.shape}; "
                        "pad it with a row/column of zeros")
    if not np.any(k):
        raise VeilError(f"{name} is all zeros; a convolution kernel needs some weight")
    return k


def is_symmetric(kernel: np.ndarray) -> bool:
    """Whether ``h(-x, y) = h(x, y) = h(x, -y)`` (to 1e-12 of the peak); APSF kernels are."""
    tol = 1e-12 * float(np.max(np.abs(kernel)))
    return bool(np.all(np.abs(kernel - kernel[::-1, :]) <= tol)
                and np.all(np.abs(kernel - kernel[:, ::-1]) <= tol))


def separable_factors(kernel: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(col, row)`` with ``kernel == outer(col, row)``, or None when it is not rank one."""
    # Rank-1 test in O(n^2), not an O(n^3) SVD (seconds on the ~1300-px APSF kernels): a rank-1
    # h equals its column through the largest tap times that tap's row, divided by the tap.
    i, j = np.unravel_index(int(np.argmax(np.abs(kernel))), kernel.shape)
    pivot = float(kernel[i, j])
    if pivot == 0.0:
        return None
    col, row = kernel[:, j].astype(np.float64), kernel[i, :].astype(np.float64) / pivot
    if np.max(np.abs(kernel - np.outer(col, row))) > 1e-10 * abs(pivot):
        return None
    # Split the scale evenly so both 1-D passes see taps of similar size.
    scale = np.sqrt(np.abs(row).sum() / max(np.abs(col).sum(), 1e-300))
    return col * scale, row / scale


def _fold_axis(weights: np.ndarray, n: int, axis: int) -> np.ndarray:
    # Fold a symmetric kernel's offsets m onto 0..n for the period-2n symmetric extension
    # (cos(pi k m / n) is 2n-periodic and even in m), halving interior weights for DCT-I.
    r = weights.shape[axis] // 2
    m = np.abs(np.arange(-r, r + 1)) % (2 * n)
    m = np.where(m > n, 2 * n - m, m)
    if n == 1:  # a length-1 axis reflects every offset onto its single pixel
        m = np.zeros_like(m)
    shape = list(weights.shape)
    shape[axis] = n + 1
    out = np.zeros(shape)
    index: tuple[Any, ...] = (slice(None),) * axis + (m,)
    np.add.at(out, index, weights)
    scale = np.full(n + 1, 0.5)
    scale[0] = scale[-1] = 1.0
    return out * scale.reshape([-1 if a == axis else 1 for a in range(weights.ndim)])


def dct_eigenvalues(kernel: Any, shape: tuple[int, int]) -> np.ndarray:
    """Eigenvalues of convolution with a symmetric kernel under reflect borders.

    With half-sample symmetric ("reflect") boundaries, convolution by a kernel symmetric
    about both axes is diagonalized by the orthonormal 2-D DCT-II (Martucci 1994):
    ``DCT(h * f) = lam * DCT(f)`` with
    ``lam[k, l] = sum_{m,n} h[m, n] cos(pi k m / H) cos(pi l n / W)``, offsets ``m, n``
    from the kernel centre. Computed here by one DCT-I of the folded kernel.

    Parameters
    ----------
    kernel : (kh, kw) array_like
        Odd-sized kernel, symmetric about both axes.
    shape : (int, int)
        Image shape ``(H, W)``.

    Returns
    -------
    (H, W) ndarray of float64
        ``lam[0, 0] == kernel.sum()``.

    Raises
    ------
    VeilError
        Even-sized or asymmetric kernel, bad shape.

    References
    ----------
    S. A. Martucci, "Symmetric convolution and the discrete sine and cosine transforms",
    IEEE Trans. Signal Processing 42(5), 1994.

    Examples
    --------
    >>> import numpy as np
    >>> lam = dct_eigenvalues(np.full((3, 3), 1 / 9), (4, 4))
    >>> float(lam[0, 0])
    1.0
    """
    from scipy import fft as sfft

    k = check_kernel(kernel)
    if not is_symmetric(k):
        raise VeilError("kernel must be symmetric about both axes for the DCT method "
                        "(h[::-1, :] == h == h[:, ::-1]); use method='fft' otherwise")
    if not isinstance(shape, (tuple, list)) or len(shape) != 2:
        raise VeilError(f"shape must be an (H, W) pair of integers, got {shape!r}")
    h = _validate.check_int(shape[0], "shape[0]", minimum=1)
    w = _validate.check_int(shape[1], "shape[1]", minimum=1)
    rh, rw = k.shape[0] // 2, k.shape[1] // 2
    if rh < h and rw < w:
        # No offset reaches the period's end: the DCT-I input is just the kernel quadrant
        # (interior weight 2 h[m] for ±m, halved by the DCT-I convention).
        folded = np.zeros((h + 1, w + 1))
        folded[:rh + 1, :rw + 1] = k[rh:, rw:]
    else:
        folded = _fold_axis(_fold_axis(k, h, 0), w, 1)
    # DCT-I needs length >= 2; a length-1 axis has the single eigenvalue sum(h) along it.
    axes = tuple(a for a, n in enumerate((h, w)) if n > 1)
    lam = sfft.dctn(folded, type=1, axes=axes) if axes else folded
    return lam[:h, :w]


def as_channels(arr: np.ndarray) -> np.ndarray:
    """(H, W) -> (1, H, W); (H, W, C) -> (C, H, W) view (transforms run over the last 2 axes)."""
    return arr[None] if arr.ndim == 2 else np.moveaxis(arr, -1, 0)


def from_channels(stack: np.ndarray, ndim: int) -> np.ndarray:
    """Inverse of :func:`as_channels` for an image of ``ndim`` axes."""
    return stack[0] if ndim == 2 else np.moveaxis(stack, 0, -1)


def dct_forward(arr: np.ndarray, workers: int, *, scratch: bool = False) -> np.ndarray:
    """Orthonormal 2-D DCT-II of every channel of an (H, W) or (H, W, C) image: (C, H, W).

    ``scratch=True``: ``arr`` is the caller's working copy and may be overwritten.
    """
    from scipy import fft as sfft

    x = np.ascontiguousarray(as_channels(arr))
    # Overwrite only a private copy, never the caller's array (a view shares its memory);
    # transforming in place also spares a fresh full-size output (its page faults).
    return sfft.dctn(x, type=2, axes=(-2, -1), norm="ortho", workers=workers,
                     overwrite_x=scratch or not np.may_share_memory(x, arr))


def dct_inverse(spec: np.ndarray, ndim: int, workers: int) -> np.ndarray:
    """Inverse of :func:`dct_forward` (overwrites ``spec``), back to an image of ``ndim`` axes."""
    from scipy import fft as sfft

    out = sfft.idctn(spec, type=2, axes=(-2, -1), norm="ortho", workers=workers,
                     overwrite_x=True)
    return from_channels(out, ndim)


def dct_lambda(kernel: np.ndarray, shape: tuple[int, int], dtype: Any) -> np.ndarray:
    """Cached :func:`dct_eigenvalues` of ``kernel`` on ``shape`` in ``dtype`` (read-only)."""
    key = ("dct", *_kernel_key(kernel), shape, np.dtype(dtype).str)
    return _cached_spectrum(key, lambda: dct_eigenvalues(kernel, shape).astype(dtype))


def _conv_dct(arr: np.ndarray, kernel: np.ndarray, dtype: np.dtype, workers: int) -> np.ndarray:
    lam = dct_lambda(kernel, arr.shape[:2], dtype)
    spec = dct_forward(arr.astype(dtype, copy=False), workers)
    spec *= lam
    return dct_inverse(spec, arr.ndim, workers)


def _conv_fft(arr: np.ndarray, kernel: np.ndarray, mode: str, dtype: np.dtype,
              workers: int) -> np.ndarray:
    from scipy import fft as sfft

    kh, kw = kernel.shape
    ph, pw = kh // 2, kw // 2
    h, w = arr.shape[:2]
    pad = ((ph, ph), (pw, pw)) + (((0, 0),) if arr.ndim == 3 else ())
    padded = np.pad(arr.astype(dtype, copy=False), pad, mode=_NP_PAD[mode])  # type: ignore[call-overload]
    # Circular convolution of size >= H + 2 ph is exact on the rows we keep: no wrap-around
    # reaches them, so the minimal fast length suffices (no extra kh - 1 padding).
    n1 = sfft.next_fast_len(h + 2 * ph, real=True)
    n2 = sfft.next_fast_len(w + 2 * pw, real=True)
    cdtype = np.result_type(dtype, np.complex64)

    def make() -> np.ndarray:
        kp = np.zeros((n1, n2))
        kp[:kh, :kw] = kernel
        kp = np.roll(kp, (-ph, -pw), axis=(0, 1))
        return sfft.rfft2(kp, workers=workers).astype(cdtype)

    spec_k = _cached_spectrum(("fft", *_kernel_key(kernel), n1, n2, np.dtype(dtype).str), make)
    x = np.ascontiguousarray(as_channels(padded))
    spec = sfft.rfft2(x, s=(n1, n2), axes=(-2, -1), workers=workers)
    spec *= spec_k
    out = sfft.irfft2(spec, s=(n1, n2), axes=(-2, -1), workers=workers, overwrite_x=True)
    return from_channels(out[:, ph:ph + h, pw:pw + w], arr.ndim)


def _conv_direct(arr: np.ndarray, kernel: np.ndarray, mode: str) -> np.ndarray:
    from scipy import ndimage

    arr = arr.astype(np.float64, copy=False)
    nd_mode = _ND_MODE[mode]
    ph, pw = kernel.shape[0] // 2, kernel.shape[1] // 2
    h, w = arr.shape[:2]
    if ph >= h or pw >= w:
        # scipy.ndimage extends the border only once (garbage for kernels wider than the
        # image); numpy.pad reflects repeatedly, so pad explicitly and crop.
        pad = ((ph, ph), (pw, pw)) + (((0, 0),) if arr.ndim == 3 else ())
        big = _conv_direct(np.pad(arr, pad, mode=_NP_PAD[mode]),  # type: ignore[call-overload]
                           kernel, "constant")
        return big[ph:ph + h, pw:pw + w]
    sep = separable_factors(kernel)
    if sep is not None:
        out = ndimage.convolve1d(arr, sep[0], axis=0, mode=nd_mode)
        return ndimage.convolve1d(out, sep[1], axis=1, mode=nd_mode)
    weights = kernel if arr.ndim == 2 else kernel[:, :, None]
    return ndimage.convolve(arr, weights, mode=nd_mode)


def _choose_method(shape: tuple[int, ...], kernel: np.ndarray, mode: str) -> str:
    # Rough cost model: a direct tap per pixel costs about 2.5 times one N log2 N unit of a
    # transform pair (scipy 1.17, 512x512 gray); only this ratio matters.
    h, w = shape[:2]
    transform = "dct" if mode == "reflect" and is_symmetric(kernel) else "fft"
    if transform == "dct":
        n = h * w
    else:
        n = (h + kernel.shape[0]) * (w + kernel.shape[1])
    cost = 2.5 * n * np.log2(max(n, 2)) + 2e5
    if h * w * (kernel.shape[0] + kernel.shape[1]) > cost:
        return transform  # even a separable kernel loses: skip the rank-1 test
    taps = (kernel.shape[0] + kernel.shape[1]) if separable_factors(kernel) is not None \
        else kernel.size
    return "direct" if h * w * taps <= cost else transform


def convolve_array(arr: np.ndarray, kernel: np.ndarray, *, method: str = "auto",
                   mode: str = "reflect", precision: str = "auto",
                   workers: int = -1) -> np.ndarray:
    """Engine behind :func:`convolve` on a validated float image (float32/64 out)."""
    if method == "auto":
        method = _choose_method(arr.shape, kernel, mode)
    if method == "direct":
        return _conv_direct(arr, kernel, mode)
    dtype = np.dtype(np.float64 if precision == "double" else np.float32)
    if method == "dct":
        if mode != "reflect" or not is_symmetric(kernel):
            raise VeilError("method='dct' needs mode='reflect' and a kernel symmetric about "
                            "both axes; use method='fft' for this kernel/mode")
        return _conv_dct(arr, kernel, dtype, workers)
    return _conv_fft(arr, kernel, mode, dtype, workers)


def check_image_scratch(image: Any, channel_axis: int | None, name: str = "image",
                        dtype: type = np.float64) -> tuple[np.ndarray, bool]:
    """:func:`check_image` with ``channel_first_copy=True``, and whether the result may
    serve as the transforms' scratch (``dct_forward(..., scratch=True)``): writeable and
    sharing no memory with the caller's image (decided against the one conversion of
    ``image``, so array-likes are not converted twice)."""
    raw = _validate.as_array(image, name)
    arr = check_image(raw, channel_axis, name, dtype, channel_first_copy=True)
    fresh = isinstance(image, (list, tuple))  # np.asarray built raw itself
    owned = bool(arr.flags.writeable) and (fresh or not np.may_share_memory(arr, raw))
    return arr, owned


def check_image(image: Any, channel_axis: int | None, name: str = "image",
                dtype: type = np.float64, *, channel_first_copy: bool = False) -> np.ndarray:
    """A gray (H, W) or channels-last (H, W, C) float image (integers scaled to [0, 1]).

    ``channel_first_copy=True``: a colour result is a channels-last view of a C-contiguous
    (C, H, W) array (what the transforms read, :func:`as_channels`, without a second copy),
    made in the conversion's one pass (the input itself where it already is one).
    """
    if channel_first_copy:
        raw = _validate.as_array(image, name)
        if raw.ndim == 3 and channel_axis is not None:
            # the channel-axis rule of the plain path (a view), then one converting pass
            hwc = _validate.channels_last(raw, channel_axis, name)
            arr = _validate.as_float_image(hwc, name, min_ndim=2, max_ndim=3, dtype=dtype,
                                           axes=(2, 0, 1))
            return np.moveaxis(arr, 0, -1)
        image = raw  # converted once: an array-like is not converted again below
    arr = _validate.as_float_image(image, name, min_ndim=2, max_ndim=3, dtype=dtype)
    if channel_axis is not None:
        # Checked for gray images too: a wrong value is a mistake even where it is unused.
        _validate.check_int(channel_axis, "channel_axis", minimum=-3, maximum=2)
    if arr.ndim == 3:
        if channel_axis is None:
            raise VeilError(f"{name} has 3 dimensions {arr.shape}; give channel_axis= for "
                            "colour (default -1: channels last)")
        arr = _validate.channels_last(arr, channel_axis, name)
    return arr


def convolve(
    image: Any,
    kernel: Any,
    *,
    method: str = "auto",
    mode: str = "reflect",
    precision: str = "auto",
    channel_axis: int | None = -1,
    workers: int = -1,
) -> np.ndarray:
    """Convolve a gray or colour image with a 2-D kernel (per channel).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Integer images are scaled to [0, 1] first (SPEC §0).
    kernel : (kh, kw) array_like
        Odd-sized real kernel (true convolution: it is flipped, as in
        :func:`scipy.ndimage.convolve`).
    method : {"auto", "direct", "fft", "dct"}
        ``"direct"``: :func:`scipy.ndimage.convolve` (two 1-D passes when the kernel is rank one,
        found by an exact O(k²) test). ``"fft"``: pad by the kernel radius with the boundary mode,
        then one real FFT (:func:`scipy.fft.rfft2`, length from ``next_fast_len``) over all
        channels. ``"dct"``: for ``mode="reflect"`` and a kernel symmetric about both axes (every
        APSF kernel), the orthonormal DCT-II diagonalizes the convolution exactly, so no padding is
        needed (see :func:`dct_eigenvalues`); the fastest path for large kernels. ``"auto"``: direct
        when its cost (taps per pixel) is below that of a transform, otherwise ``"dct"`` when
        applicable, else ``"fft"``.
    mode : {"reflect", "mirror", "nearest", "wrap", "constant"}
        Boundary extension, named as in :mod:`scipy.ndimage`. ``"reflect"`` (half-sample
        symmetric, ``d c b a | a b c d``) conserves the image's total (mean brightness)
        exactly for a kernel that sums to one and is point-symmetric: the light leaving the
        frame is folded back onto it. ``"constant"`` (zeros) loses it at the borders.
    precision : {"auto", "single", "double"}
        Arithmetic of the transform methods. ``"auto"`` and ``"single"`` use float32 (about
        twice as fast); the measured maximum error against float64 is about 1e-6 of the
        image range (tests check 1e-5). ``"direct"`` always computes in float64.
    channel_axis : int or None
        Colour axis of a 3-D image (default last). Ignored for 2-D images.
    workers : int
        Threads for :mod:`scipy.fft` (-1: all cores).

    Returns
    -------
    ndarray of float64
        Same shape as ``image``.

    Raises
    ------
    VeilError
        Non-finite or empty input, wrong number of axes, even-sized or all-zero kernel,
        unknown method or mode, ``method="dct"`` with an asymmetric kernel or another mode.

    Notes
    -----
    Kernel spectra are cached (keyed by the kernel's bytes and the image size), so repeated
    calls with the same kernel and image size — depth layers, video frames — skip that work.

    References
    ----------
    S. A. Martucci, "Symmetric convolution and the discrete sine and cosine transforms",
    IEEE Trans. Signal Processing 42(5), 1994 (the DCT path).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((5, 5)); img[2, 2] = 1.0
    >>> k = np.outer([1, 2, 1], [1, 2, 1]) / 16
    >>> out = convolve(img, k)
    >>> out[1:4, 1:4] * 16
    array([[1., 2., 1.],
           [2., 4., 2.],
           [1., 2., 1.]])
    >>> bool(np.allclose(convolve(img, k, method="fft"), out))
    True
    """
    _validate.check_choice(method, "method", CONVOLVE_METHODS)
    _validate.check_choice(mode, "mode", CONVOLVE_MODES)
    _validate.check_choice(precision, "precision", ("auto", "single", "double"))
    workers = _validate.check_int(workers, "workers")
    arr = check_image(image, channel_axis)
    k = check_kernel(kernel)
    out = convolve_array(arr, k, method=method, mode=mode, precision=precision, workers=workers)
    out = out.astype(np.float64, copy=False)
    if channel_axis is not None and np.ndim(image) == 3 and channel_axis not in (-1, 2):
        out = np.moveaxis(out, -1, channel_axis)
    return out


def finish_output(out: np.ndarray, image: Any, channel_axis: int | None, *,
                  owned: bool = False) -> np.ndarray:
    """Channels-last result back to the input's channel axis and dtype family.

    ``owned=True``: ``out`` is a scratch array the caller no longer needs, so an integer
    result is scaled, rounded and clipped in place (the values of
    :func:`veil._validate.restore_dtype`, without its full-size temporaries).
    """
    if channel_axis is not None and np.ndim(image) == 3 and channel_axis not in (-1, 2):
        out = np.moveaxis(out, -1, channel_axis)
    like = np.asarray(image).dtype
    if owned and like.kind in "iu" and out.dtype.kind == "f":
        top = np.iinfo(like).max
        out *= float(top)
        np.rint(out, out=out)
        np.clip(out, 0, top, out=out)
        return out.astype(like)
    return _validate.restore_dtype(out, image)


def work_dtype(image: Any, precision: str) -> type:
    """Arithmetic of ``precision=`` ("auto": float32 unless the input is float64)."""
    _validate.check_choice(precision, "precision", ("auto", "single", "double"))
    if precision == "double" or (precision == "auto"
                                 and _validate.as_array(image).dtype == np.float64):
        return np.float64
    return np.float32


def channel_values(value: Any, name: str) -> np.ndarray:
    """A scalar or per-channel sequence of real numbers as a flat float array."""
    if isinstance(value, (str, bytes)) or value is None:
        raise VeilError(f"{name} must be a number or one number per channel, got {value!r}")
    arr = np.asarray(value)
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64).reshape(-1)


def split_taper(radius: np.ndarray, inner: float, outer: float) -> np.ndarray:
    """Raised-cosine weight of the near part: 1 up to ``inner`` pixels, 0 from ``outer``."""
    x = np.clip((np.asarray(radius, dtype=np.float64) - inner) / (outer - inner), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


def _radii(n: int, spacing: float) -> np.ndarray:
    r = (np.arange(n) - n // 2) * spacing
    return np.hypot(r[:, None], r[None, :])


def split_kernel(core: np.ndarray, coarse: np.ndarray, scale: int, inner: float,
                 outer: float) -> tuple[np.ndarray, np.ndarray]:
    """Split a wide kernel into a near part at full resolution and a far tail on a coarse grid.

    ``core`` is the kernel on the full grid restricted to the disc of radius ``outer`` pixels
    (any normalization); ``coarse`` the whole kernel on a grid ``scale`` times coarser (pixel
    integrals over ``scale × scale`` pixels). With the raised-cosine taper ``φ`` of
    :func:`split_taper` the near part is ``a · core · φ`` and the tail ``coarse · (1 − φ)``;
    ``a`` gives the near part the energy the coarse kernel puts under ``φ``, so the two sum
    to ``coarse.sum()``. The cusp stays exact at full resolution; the tail, which varies on
    scales of ``inner`` pixels and more, is sampled every ``scale`` pixels.

    Returns
    -------
    near : ndarray
        Odd-sized, full resolution, radius ``outer``.
    far : ndarray
        Odd-sized, on the coarse grid (offsets ``scale`` pixels apart).
    """
    if core.shape[1] != core.shape[0] or coarse.shape[1] != coarse.shape[0]:
        raise VeilError("split_kernel needs square kernels")
    phi_core = split_taper(_radii(core.shape[0], 1.0), inner, outer)
    phi_coarse = split_taper(_radii(coarse.shape[0], float(scale)), inner, outer)
    near = core * phi_core
    a = float(np.sum(coarse * phi_coarse)) / float(np.sum(near))
    return near * a, coarse * (1.0 - phi_coarse)


def _block_response(n: int, scale: int, count: int) -> np.ndarray:
    # Mass spread evenly over `scale` neighbouring pixels: the Dirichlet kernel
    # sin(pi k s / 2n) / (s sin(pi k / 2n)) on the DCT frequencies k = 0..count-1.
    k = np.arange(count, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.sin(np.pi * k * scale / (2 * n)) / (scale * np.sin(np.pi * k / (2 * n)))
    d[0] = 1.0
    return d


def split_eigenvalues(near: np.ndarray, far: np.ndarray, scale: int,
                      shape: tuple[int, int]) -> np.ndarray:
    """DCT eigenvalues (reflect borders) on ``shape`` of ``near`` plus the coarse tail ``far``.

    ``far``'s taps are ``scale`` pixels apart and stand for their mass spread over the
    ``scale × scale`` block each covers; its eigenvalues
    ``Σ_{m,n} far[m, n] cos(π k m s / H) cos(π l n s / W)`` (times the block response) are
    computed by two small matrix products for the frequencies the coarse taps resolve
    (``k < H / s``, ``l < W / s``) and are zero above. The result is that of one full-resolution
    kernel, applied exactly by the DCT path (no resampling of the image).
    """
    h, w = shape
    lam = dct_eigenvalues(near, shape)
    kh, kw = min(h, -(-h // scale)), min(w, -(-w // scale))
    offsets = (np.arange(far.shape[0]) - far.shape[0] // 2) * float(scale)
    ch = np.cos(np.pi * np.arange(kh)[:, None] * offsets[None, :] / h)
    cw = np.cos(np.pi * np.arange(kw)[:, None] * offsets[None, :] / w)
    tail = ch @ far @ cw.T
    tail *= _block_response(h, scale, kh)[:, None] * _block_response(w, scale, kw)[None, :]
    lam[:kh, :kw] += tail
    return lam


def split_key(near: np.ndarray, far: np.ndarray) -> tuple:
    """The cache key of a split kernel's parts (for :func:`split_lambda`'s ``key``)."""
    return (*_kernel_key(near), *_kernel_key(far))


def split_lambda(near: np.ndarray, far: np.ndarray, scale: int, shape: tuple[int, int],
                 dtype: Any, key: tuple | None = None) -> np.ndarray:
    """Cached :func:`split_eigenvalues` in ``dtype`` (read-only).

    ``key``: :func:`split_key` of the parts, where the caller keeps it with them (hashing
    the parts costs a few ms a call at 1080p).
    """
    key = ("split", *(split_key(near, far) if key is None else key), int(scale),
           tuple(shape), np.dtype(dtype).str)
    return _cached_spectrum(
        key, lambda: split_eigenvalues(near, far, scale, shape).astype(dtype))


def convolve_eigen(arr: np.ndarray, lam: np.ndarray, workers: int, *,
                   scratch: bool = False) -> np.ndarray:
    """Apply DCT eigenvalues ``lam`` (H, W) to every channel of a float image (reflect).

    ``scratch=True``: ``arr`` may be overwritten (see :func:`dct_forward`).
    """
    work = arr.astype(lam.dtype, copy=False)
    # a cast is a fresh copy, scratch as well
    spec = dct_forward(work, workers, scratch=scratch or work is not arr)
    spec *= lam
    return dct_inverse(spec, arr.ndim, workers)
