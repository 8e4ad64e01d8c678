"""Batched, differentiable simulation of participating media on PyTorch tensors.

The NumPy functions of :mod:`veil.simulate` work on one ``(H, W, C)`` image at a time. This
module runs the same image formation (SPEC §4 applications, §5) on batches of
``(B, C, H, W)`` tensors, with per-sample parameters, on whatever device the input lives
(CPU or CUDA; nothing here assumes CUDA), and differentiably with respect to the image *and*
the medium parameters (optical thickness, forward-scattering ``q``, extinction, ambient light),
so that the medium can be fitted by gradient descent or sampled inside a training graph.

- :func:`fft_convolve` — per-sample, per-channel convolution by real FFT (``torch.fft.rfft2``)
  with the border convention of :func:`veil.simulate.convolve`.
- :func:`apsf_kernel` — the calibrated generalized-Gaussian APSF of :mod:`veil.apsf` re-written
  in torch, so that it is differentiable in ``T`` and ``q``.
- :func:`weather` — SPEC §4 application 1: ``g = f * h_{T,q}`` with the energy-conserving
  image-formation kernel.
- :func:`medium` — SPEC §5: attenuation with the depth-dependent multiple-scattering spread plus
  ambient light, by depth layers with *soft* (linear) layer weights so that the result stays
  differentiable in depth and extinction.
- :class:`Fog`, :class:`Haze`, ... — torchvision-v2-style transforms (subclasses of
  ``torchvision.transforms.v2.Transform`` when torchvision imports, otherwise of
  ``torch.nn.Module`` with the same call conventions).

PyTorch is an optional dependency (``pip install 'veil[torch]'``); ``import veil`` never
imports it, only ``import veil.torch`` does.

Notes
-----
The module is called ``veil.torch``; inside it ``import torch`` is an absolute import
(Python 3) and binds the real PyTorch package, never this module.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

try:
    import torch
    import torch.nn.functional as F  # noqa: N812 (the PyTorch convention)
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError("veil.torch needs PyTorch; install it with pip install 'veil[torch]' "
                      "(torch==2.13.0)") from exc

from ._errors import VeilError

__all__ = [
    "apsf_kernel",
    "fft_convolve",
    "layer_weights",
    "medium",
    "pad",
    "weather",
]

_PAD_MODES = ("reflect", "mirror", "wrap", "nearest", "constant")


# --------------------------------------------------------------------------------------------
# validation helpers for tensors
# --------------------------------------------------------------------------------------------

def _check_images(images: Any, name: str = "images") -> torch.Tensor:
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


def _param(value: Any, name: str, like: torch.Tensor, *, low: float | None = None,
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
    if t.ndim == 0:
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
            raise VeilError(f"{name} has values out of range (min {float(det.min()):g}); "
                            f"accepted {'(' if low_open else '['}{low:g}, "
                            f"{'inf)' if high is None else f'{high:g}' + (')' if high_open else ']')}")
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
    if mode not in _PAD_MODES:
        raise VeilError(f"mode={mode!r} is not accepted; choose one of "
                        + ", ".join(repr(m) for m in _PAD_MODES))
    rh, rw = (radius, radius) if isinstance(radius, numbers.Integral) else radius
    rh, rw = int(rh), int(rw)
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


class _Spectrum:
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
    images = _check_images(images)
    k = _as_kernels(kernels, images)
    if mode not in _PAD_MODES:
        raise VeilError(f"mode={mode!r} is not accepted; choose one of "
                        + ", ".join(repr(m) for m in _PAD_MODES))
    kh, kw = k.shape[-2:]
    return _Spectrum(images, kh // 2, kw // 2, mode).convolve(k)


# --------------------------------------------------------------------------------------------
# soft depth layers
# --------------------------------------------------------------------------------------------

def layer_weights(values: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Soft (piecewise-linear, "tent") weights of each pixel on a set of layer centres.

    Parameters
    ----------
    values : torch.Tensor
        ``(B, 1, H, W)`` per-pixel value (depth or optical thickness).
    centers : torch.Tensor
        ``(B, L)`` increasing layer centres per sample.

    Returns
    -------
    torch.Tensor
        ``(B, L, H, W)`` non-negative weights summing to 1 over ``L``: a pixel between two
        centres is shared linearly between them (values outside the range go to the end
        layer). Linear interpolation between the blurred layers is what makes the layered
        image continuous — and differentiable — in depth, unlike hard layer masks.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import layer_weights
    >>> w = layer_weights(torch.tensor([[[[0.0, 0.25, 2.0]]]]), torch.tensor([[0.0, 1.0]]))
    >>> w[0, :, 0].tolist()
    [[1.0, 0.75, 0.0], [0.0, 0.25, 1.0]]
    """
    B, L = centers.shape
    if L == 1:
        return torch.ones_like(values).expand(B, 1, *values.shape[-2:])
    c = centers.reshape(B, L, 1, 1)
    lo, hi = c[:, :-1], c[:, 1:]
    width = (hi - lo).clamp_min(torch.finfo(values.dtype).tiny)
    # fraction of the way from centre l to l+1, clamped: the "hat" functions of the centres
    u = ((values - lo) / width).clamp(0.0, 1.0)  # (B, L-1, H, W)
    ones = torch.ones_like(u[:, :1])
    zeros = torch.zeros_like(u[:, :1])
    # weight of centre l = (1 - u_l) (rising part of l) + u_{l-1} (falling part from l-1) - ...
    # written as differences of the clamped ramps so that they sum to exactly 1
    ramps = torch.cat([ones, u, zeros], dim=1)  # r_0 = 1, r_l = u_{l-1}, r_L = 0
    return ramps[:, :-1] - ramps[:, 1:]
