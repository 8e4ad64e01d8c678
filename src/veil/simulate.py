"""Simulation of participating media on clear images (SPEC §4 applications, §5).

- :func:`weather`, :func:`glow` — the multiple-scattering spread of the atmosphere (thesis ch. 2).
- :func:`medium`, :func:`single_scattering` — depth-aware media with ambient light (thesis ch. 3)
  and the single-scattering baseline.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from . import _validate
from ._errors import VeilError

# ---------------------------------------------------------------------------------------------
# Convolution engine (weather developer). Shared by weather(), glow(), the depth layers of
# medium() and by veil.restore. Kernels are applied per colour channel.
# ---------------------------------------------------------------------------------------------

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


def _cached(key: tuple, make: Callable[[], np.ndarray]) -> np.ndarray:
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


def _check_kernel(kernel: Any, name: str = "kernel") -> np.ndarray:
    k = _validate.as_float_image(kernel, name, min_ndim=2, max_ndim=2)
    if k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        raise VeilError(f"{name} must have odd sizes (a centre pixel), got shape {k.shape}; "
                        "pad it with a row/column of zeros")
    if not np.any(k):
        raise VeilError(f"{name} is all zeros; a convolution kernel needs some weight")
    return k


def _is_symmetric(kernel: np.ndarray) -> bool:
    # Symmetric about both axes: h(-x, y) = h(x, y) = h(x, -y) (APSF kernels are).
    tol = 1e-12 * float(np.max(np.abs(kernel)))
    return bool(np.all(np.abs(kernel - kernel[::-1, :]) <= tol)
                and np.all(np.abs(kernel - kernel[:, ::-1]) <= tol))


def _separable(kernel: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    # Rank-1 test by SVD: h = u v^T exactly (up to 1e-10 of the leading singular value).
    u, s, vt = np.linalg.svd(kernel)
    if s.size > 1 and s[1] > 1e-10 * s[0]:
        return None
    root = np.sqrt(s[0])
    return u[:, 0] * root, vt[0] * root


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
    np.add.at(out, (slice(None),) * axis + (m,), weights)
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

    k = _check_kernel(kernel)
    if not _is_symmetric(k):
        raise VeilError("kernel must be symmetric about both axes for the DCT method "
                        "(h[::-1, :] == h == h[:, ::-1]); use method='fft' otherwise")
    h = _validate.check_int(shape[0], "shape[0]", minimum=1)
    w = _validate.check_int(shape[1], "shape[1]", minimum=1)
    folded = _fold_axis(_fold_axis(k, h, 0), w, 1)
    # DCT-I needs length >= 2; a length-1 axis has the single eigenvalue sum(h) along it.
    axes = tuple(a for a, n in enumerate((h, w)) if n > 1)
    lam = sfft.dctn(folded, type=1, axes=axes) if axes else folded
    return lam[:h, :w]


def _as_channels(arr: np.ndarray) -> np.ndarray:
    # (H, W) -> (1, H, W); (H, W, C) -> (C, H, W) view (transforms run over the last 2 axes).
    return arr[None] if arr.ndim == 2 else np.moveaxis(arr, -1, 0)


def _from_channels(stack: np.ndarray, ndim: int) -> np.ndarray:
    return stack[0] if ndim == 2 else np.moveaxis(stack, 0, -1)


def _dct_forward(arr: np.ndarray, workers: int) -> np.ndarray:
    from scipy import fft as sfft

    x = np.ascontiguousarray(_as_channels(arr))
    return sfft.dctn(x, type=2, axes=(-2, -1), norm="ortho", workers=workers,
                     overwrite_x=x is not arr)


def _dct_inverse(spec: np.ndarray, ndim: int, workers: int) -> np.ndarray:
    from scipy import fft as sfft

    out = sfft.idctn(spec, type=2, axes=(-2, -1), norm="ortho", workers=workers,
                     overwrite_x=True)
    return _from_channels(out, ndim)


def _dct_lambda(kernel: np.ndarray, shape: tuple[int, int], dtype: np.dtype) -> np.ndarray:
    key = ("dct", *_kernel_key(kernel), shape, np.dtype(dtype).str)
    return _cached(key, lambda: dct_eigenvalues(kernel, shape).astype(dtype))


def _conv_dct(arr: np.ndarray, kernel: np.ndarray, dtype: np.dtype, workers: int) -> np.ndarray:
    lam = _dct_lambda(kernel, arr.shape[:2], dtype)
    spec = _dct_forward(arr.astype(dtype, copy=False), workers)
    spec *= lam
    return _dct_inverse(spec, arr.ndim, workers)


def _conv_fft(arr: np.ndarray, kernel: np.ndarray, mode: str, dtype: np.dtype,
              workers: int) -> np.ndarray:
    from scipy import fft as sfft

    kh, kw = kernel.shape
    ph, pw = kh // 2, kw // 2
    h, w = arr.shape[:2]
    pad = ((ph, ph), (pw, pw)) + (((0, 0),) if arr.ndim == 3 else ())
    padded = np.pad(arr.astype(dtype, copy=False), pad, mode=_NP_PAD[mode])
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

    spec_k = _cached(("fft", *_kernel_key(kernel), n1, n2, np.dtype(dtype).str), make)
    x = np.ascontiguousarray(_as_channels(padded))
    spec = sfft.rfft2(x, s=(n1, n2), axes=(-2, -1), workers=workers)
    spec *= spec_k
    out = sfft.irfft2(spec, s=(n1, n2), axes=(-2, -1), workers=workers, overwrite_x=True)
    return _from_channels(out[:, ph:ph + h, pw:pw + w], arr.ndim)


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
        big = _conv_direct(np.pad(arr, pad, mode=_NP_PAD[mode]), kernel, "constant")
        return big[ph:ph + h, pw:pw + w]
    sep = _separable(kernel)
    if sep is not None:
        out = ndimage.convolve1d(arr, sep[0], axis=0, mode=nd_mode)
        return ndimage.convolve1d(out, sep[1], axis=1, mode=nd_mode)
    weights = kernel if arr.ndim == 2 else kernel[:, :, None]
    return ndimage.convolve(arr, weights, mode=nd_mode)


def _choose_method(shape: tuple[int, ...], kernel: np.ndarray, mode: str) -> str:
    # Cost model, calibrated on this project's 2-core machine (scipy 1.17, 1080p RGB):
    # direct ~ 1.0 ns per multiply-add, a 2-D real transform pair ~ 4 ns * N log2 N.
    h, w = shape[:2]
    taps = (kernel.shape[0] + kernel.shape[1]) if _separable(kernel) is not None \
        else kernel.size
    direct = 1.0 * h * w * taps
    transform = "dct" if mode == "reflect" and _is_symmetric(kernel) else "fft"
    if transform == "dct":
        n = h * w
    else:
        n = (h + kernel.shape[0]) * (w + kernel.shape[1])
    cost = 4.0 * n * np.log2(max(n, 2)) + 2e5
    return "direct" if direct <= cost else transform


def _convolve(arr: np.ndarray, kernel: np.ndarray, *, method: str = "auto",
              mode: str = "reflect", precision: str = "auto", workers: int = -1) -> np.ndarray:
    """Engine behind :func:`convolve` on a validated float image (float32/64 out)."""
    if method == "auto":
        method = _choose_method(arr.shape, kernel, mode)
    if method == "direct":
        return _conv_direct(arr, kernel, mode)
    dtype = np.dtype(np.float64 if precision == "double" else np.float32)
    if method == "dct":
        if mode != "reflect" or not _is_symmetric(kernel):
            raise VeilError("method='dct' needs mode='reflect' and a kernel symmetric about "
                            "both axes; use method='fft' for this kernel/mode")
        return _conv_dct(arr, kernel, dtype, workers)
    return _conv_fft(arr, kernel, mode, dtype, workers)


def _check_image(image: Any, channel_axis: int | None, name: str = "image",
                 dtype: type = np.float64) -> np.ndarray:
    arr = _validate.as_float_image(image, name, min_ndim=2, max_ndim=3, dtype=dtype)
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
        ``"direct"``: :func:`scipy.ndimage.convolve` (two 1-D passes when the kernel is rank
        one, tested by SVD). ``"fft"``: pad by the kernel radius with the boundary mode, then
        one real FFT (:func:`scipy.fft.rfft2`, length from ``next_fast_len``) over all
        channels. ``"dct"``: for ``mode="reflect"`` and a kernel symmetric about both axes
        (every APSF kernel), the orthonormal DCT-II diagonalizes the convolution exactly, so
        no padding is needed (see :func:`dct_eigenvalues`); the fastest path for large
        kernels. ``"auto"``: direct when its cost (taps per pixel) is below that of a
        transform, otherwise ``"dct"`` when applicable, else ``"fft"``.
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
    arr = _check_image(image, channel_axis)
    k = _check_kernel(kernel)
    out = _convolve(arr, k, method=method, mode=mode, precision=precision, workers=workers)
    out = out.astype(np.float64, copy=False)
    if image is not None and np.ndim(image) == 3 and channel_axis not in (-1, 2):
        out = np.moveaxis(out, -1, channel_axis)
    return out
