"""Tensor checks, padding of any width and batched FFT convolution."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .._errors import VeilError

PAD_MODES = ("reflect", "mirror", "wrap", "nearest", "constant")


# --------------------------------------------------------------------------------------------
# validation helpers for tensors
# --------------------------------------------------------------------------------------------

def float32_for_half(fn: Callable[..., torch.Tensor]) -> Callable[..., torch.Tensor]:
    """Run ``fn`` in float32 on float16 / bfloat16 images and return their dtype.

    ``torch.fft`` has no bfloat16 (and float16 only for powers of two on CUDA), and the
    glow's sums need more than 8 bits of mantissa; the images are upcast once (autograd
    follows the cast) and the result is rounded back.
    """
    @functools.wraps(fn)
    def wrapper(images: Any, *args: Any, **kwargs: Any) -> torch.Tensor:
        if isinstance(images, torch.Tensor) and images.dtype in (torch.float16,
                                                                 torch.bfloat16):
            return fn(images.float(), *args, **kwargs).to(images.dtype)
        return fn(images, *args, **kwargs)

    return wrapper


def check_images(images: Any, name: str = "images") -> torch.Tensor:
    if not isinstance(images, torch.Tensor):
        raise VeilError(f"{name} must be a torch.Tensor of shape (B, C, H, W), "
                        f"got {type(images).__name__}")
    if images.ndim != 4:
        raise VeilError(f"{name} must have shape (B, C, H, W) (4 dimensions), "
                        f"got shape {tuple(images.shape)}")
    if images.numel() == 0:
        raise VeilError(f"{name} is empty (shape {tuple(images.shape)})")
    if not images.is_floating_point():
        raise VeilError(f"{name} must be a floating-point tensor in [0, 1] (convert uint8 with "
                        f"images.float() / 255), got dtype {images.dtype}")
    if not bool(torch.isfinite(images).all()):
        raise VeilError(f"{name} contains non-finite values (NaN or Inf)")
    return images


def param(value: Any, name: str, like: torch.Tensor, *, low: float | None = None,
           high: float | None = None, low_open: bool = False,
           high_open: bool = False) -> torch.Tensor:
    """A parameter as a ``(B, C)`` tensor on ``like``'s device and dtype.

    Accepts a scalar, a ``(B,)`` tensor (one value per sample), a ``(C,)`` sequence or array
    (one per channel, same for all samples) or a ``(B, C)`` tensor. Tensors keep their graph.
    """
    B, C = like.shape[0], like.shape[1]
    if isinstance(value, torch.Tensor):
        t = value.to(device=like.device, dtype=like.dtype)
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise VeilError(f"{name} must be a number, a sequence or a tensor, "
                            f"got {type(value).__name__}") from None
        t = torch.as_tensor(arr, device=like.device, dtype=like.dtype)
        if t.ndim == 1 and t.shape[0] == C and C != B:
            t = t.reshape(1, C)
    if t.ndim == 0 or (t.ndim == 1 and t.shape[0] == 1):
        t = t.reshape(1, 1)
    elif t.ndim == 1:
        if t.shape[0] == B:
            t = t.reshape(B, 1)
        elif t.shape[0] == C:
            t = t.reshape(1, C)
        else:
            raise VeilError(f"{name} has shape {tuple(t.shape)}; accepted: a scalar, (B,)=({B},) "
                            f"per sample, (C,)=({C},) per channel or (B, C)=({B}, {C})")
    elif t.ndim == 2:
        if t.shape[0] not in (1, B) or t.shape[1] not in (1, C):
            raise VeilError(f"{name} has shape {tuple(t.shape)}; accepted (B, C)=({B}, {C}) "
                            "or broadcastable to it")
    else:
        raise VeilError(f"{name} has shape {tuple(t.shape)}; accepted: a scalar, (B,), (C,) "
                        "or (B, C)")
    t = t.expand(B, C)
    det = t.detach()
    if not bool(torch.isfinite(det).all()):
        raise VeilError(f"{name} contains non-finite values; only finite values are accepted")
    if low is not None:
        bad = (det <= low) if low_open else (det < low)
        if bool(bad.any()):
            top = "inf)" if high is None else f"{high:g}" + (")" if high_open else "]")
            raise VeilError(f"{name} has values out of range (min {float(det.min()):g}); "
                            f"accepted {'(' if low_open else '['}{low:g}, {top}")
    if high is not None:
        bad = (det >= high) if high_open else (det > high)
        if bool(bad.any()):
            raise VeilError(f"{name} has values out of range (max {float(det.max()):g}); "
                            f"accepted up to {high:g}{' (exclusive)' if high_open else ''}")
    return t


# --------------------------------------------------------------------------------------------
# padding and FFT convolution
# --------------------------------------------------------------------------------------------

def _pad_index(n: int, before: int, after: int, mode: str, device: torch.device) -> torch.Tensor:
    """Source indices of a padded axis for any pad width (np.pad-like, periodic extension)."""
    idx = torch.arange(-before, n + after, device=device)
    if mode == "reflect":  # scipy.ndimage "reflect" = half-sample symmetric: d c b a | a b c d
        period = 2 * n
        m = torch.remainder(idx, period)
        return torch.where(m >= n, period - 1 - m, m)
    if mode == "mirror":  # whole-sample symmetric: d c b | a b c d
        if n == 1:
            return torch.zeros_like(idx)
        period = 2 * n - 2
        m = torch.remainder(idx, period)
        return torch.where(m >= n, period - m, m)
    if mode == "wrap":
        return torch.remainder(idx, n)
    # nearest
    return idx.clamp(0, n - 1)


def pad(images: torch.Tensor, radius: int | tuple[int, int], mode: str = "reflect",
        cval: float = 0.0) -> torch.Tensor:
    """Pad the last two axes of a tensor by ``radius`` pixels on every side.

    Unlike :func:`torch.nn.functional.pad`, any pad width is accepted (the extension is
    periodic, as in :func:`numpy.pad`), which matters for glow kernels wider than the image.

    Parameters
    ----------
    images : torch.Tensor
        ``(..., H, W)``.
    radius : int or (int, int)
        Pad width along H and W.
    mode : {"reflect", "mirror", "wrap", "nearest", "constant"}
        The names of :mod:`scipy.ndimage`: ``"reflect"`` repeats the edge pixel
        (``d c b a | a b c d``, NumPy's ``"symmetric"``), ``"mirror"`` does not
        (``d c b | a b c d``, NumPy's ``"reflect"``).
    cval : float
        Fill value for ``mode="constant"``.

    Returns
    -------
    torch.Tensor
        ``(..., H + 2 rh, W + 2 rw)``, differentiable (a gather).

    Raises
    ------
    VeilError
        Unknown mode or a negative radius.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import pad
    >>> pad(torch.arange(3.0).reshape(1, 3), (0, 2))
    tensor([[1., 0., 0., 1., 2., 2., 1.]])
    >>> pad(torch.arange(3.0).reshape(1, 3), (0, 2), mode="mirror")
    tensor([[2., 1., 0., 1., 2., 1., 0.]])
    """
    if mode not in PAD_MODES:
        raise VeilError(f"mode={mode!r} is not accepted; choose one of "
                        + ", ".join(repr(m) for m in PAD_MODES))
    if isinstance(radius, (tuple, list)):
        rh, rw = int(radius[0]), int(radius[1])
    else:
        rh = rw = int(radius)
    if rh < 0 or rw < 0:
        raise VeilError(f"radius={radius!r} must be >= 0")
    if rh == 0 and rw == 0:
        return images
    if mode == "constant":
        return F.pad(images, (rw, rw, rh, rh), mode="constant", value=float(cval))
    H, W = images.shape[-2], images.shape[-1]
    ih = _pad_index(H, rh, rh, mode, images.device)
    iw = _pad_index(W, rw, rw, mode, images.device)
    return images.index_select(-2, ih).index_select(-1, iw)


def _fast_len(n: int) -> int:
    import scipy.fft

    return int(scipy.fft.next_fast_len(n, real=True))


def _as_kernels(kernels: Any, like: torch.Tensor) -> torch.Tensor:
    if not isinstance(kernels, torch.Tensor):
        arr = np.asarray(kernels, dtype=np.float64)
        kernels = torch.as_tensor(arr)
    k = kernels.to(device=like.device, dtype=like.dtype)
    if k.ndim < 2 or k.ndim > 4:
        raise VeilError(f"kernels must have shape (k, k), (C, k, k) or (B, C, k, k), "
                        f"got {tuple(k.shape)}")
    while k.ndim < 4:
        k = k.unsqueeze(0)
    kh, kw = k.shape[-2:]
    if kh % 2 == 0 or kw % 2 == 0:
        raise VeilError(f"kernels must have odd sizes (a centre pixel), got {kh}x{kw}")
    B, C = like.shape[:2]
    if k.shape[0] not in (1, B) or k.shape[1] not in (1, C):
        raise VeilError(f"kernels of shape {tuple(k.shape)} do not broadcast to the images' "
                        f"(B, C) = ({B}, {C})")
    if not bool(torch.isfinite(k.detach()).all()):
        raise VeilError("kernels contain non-finite values")
    return k


class Spectrum:
    """The padded image and its real FFT, shared by several kernels (depth layers)."""

    def __init__(self, images: torch.Tensor, rh: int, rw: int, mode: str) -> None:
        self.H, self.W = images.shape[-2:]
        self.rh, self.rw = rh, rw
        padded = pad(images, (rh, rw), mode)
        self.shape = (_fast_len(padded.shape[-2]), _fast_len(padded.shape[-1]))
        self.spectrum = torch.fft.rfft2(padded, s=self.shape)

    def kernel_spectrum(self, k: torch.Tensor) -> torch.Tensor:
        kh, kw = k.shape[-2:]
        # Centre the kernel on pixel (0, 0) of the FFT grid: the circular correlation then
        # equals the linear convolution on the un-padded region (no wrap-around reaches it).
        kpad = torch.zeros((*k.shape[:-2], *self.shape), dtype=k.dtype, device=k.device)
        kpad[..., :kh, :kw] = k
        kpad = torch.roll(kpad, shifts=(-(kh // 2), -(kw // 2)), dims=(-2, -1))
        return torch.fft.rfft2(kpad)

    def convolve(self, k: torch.Tensor) -> torch.Tensor:
        out = torch.fft.irfft2(self.spectrum * self.kernel_spectrum(k), s=self.shape)
        return out[..., self.rh:self.rh + self.H, self.rw:self.rw + self.W]


@float32_for_half
def fft_convolve(images: torch.Tensor, kernels: Any, *, mode: str = "reflect") -> torch.Tensor:
    """Convolve a batch of images with per-sample, per-channel kernels by real FFT.

    Parameters
    ----------
    images : torch.Tensor
        ``(B, C, H, W)`` floating point.
    kernels : torch.Tensor or array_like
        ``(k, k)`` (one kernel for everything), ``(C, k, k)`` per channel, or
        ``(B, C, k, k)`` / ``(B, 1, k, k)`` per sample; odd sizes (the centre pixel is the
        origin). NumPy kernels (e.g. :func:`veil.apsf.kernel`) are moved to the images' device.
    mode : str
        Border handling before the FFT, as in :func:`pad` (default ``"reflect"``, the
        convention of :func:`veil.simulate.convolve`: brightness is conserved at the borders).

    Returns
    -------
    torch.Tensor
        ``(B, C, H, W)``, same dtype and device; differentiable in both arguments.

    Raises
    ------
    VeilError
        Wrong shapes, even kernel sizes, non-finite values, unknown mode.

    Notes
    -----
    A true convolution (the kernel is flipped); for the centro-symmetric APSF kernels this is
    the same as correlation. The FFT size is the padded size rounded up to a fast length
    (:func:`scipy.fft.next_fast_len`), which never wraps onto the returned region. In float32
    the result agrees with a direct sum to about ``1e-6`` of the image's range.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import fft_convolve
    >>> x = torch.zeros(1, 1, 5, 5); x[0, 0, 2, 2] = 1.0
    >>> k = torch.tensor([[0.0, 1.0, 0.0], [1.0, 4.0, 1.0], [0.0, 1.0, 0.0]]) / 8
    >>> y = fft_convolve(x, k)
    >>> round(float(y.sum()), 6), round(float(y[0, 0, 2, 2]), 6)
    (1.0, 0.5)
    """
    images = check_images(images)
    k = _as_kernels(kernels, images)
    if mode not in PAD_MODES:
        raise VeilError(f"mode={mode!r} is not accepted; choose one of "
                        + ", ".join(repr(m) for m in PAD_MODES))
    kh, kw = k.shape[-2:]
    return Spectrum(images, kh // 2, kw // 2, mode).convolve(k)

