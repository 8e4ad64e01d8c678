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

import functools
import math
import numbers
from typing import Any

import numpy as np

try:
    import torch
    import torch.nn.functional as F
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError("veil.torch needs PyTorch; install it with pip install 'veil[torch]' "
                      "(torch==2.13.0)") from exc

from ._errors import VeilError

__all__ = [
    "HAS_TORCHVISION",
    "TRANSFORMS",
    "Fog",
    "Haze",
    "LensBlur",
    "Mist",
    "MistyGlass",
    "NightGlow",
    "RainVeil",
    "Underwater",
    "apsf_kernel",
    "fft_convolve",
    "from_media",
    "glow",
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
    if mode not in _PAD_MODES:
        raise VeilError(f"mode={mode!r} is not accepted; choose one of "
                        + ", ".join(repr(m) for m in _PAD_MODES))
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


# --------------------------------------------------------------------------------------------
# the calibrated APSF in torch (differentiable in T and q)
# --------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4096)
def _calib_scalar(T: float, q: float) -> tuple[float, float, float]:
    from . import apsf

    g = apsf.calibrated_params(T, q)
    return (g.p, g.sigma, apsf.scattered_fraction(T, q))


def _calib_numpy(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(p, sigma, S) of the calibrated model at each (T, q) (float64, shape (..., 3))."""
    T = np.asarray(T, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    out = np.zeros((*T.shape, 3))
    for idx in np.ndindex(T.shape):
        out[idx] = _calib_scalar(float(T[idx]), float(q[idx]))
    return out


def _calib_range() -> tuple[float, float, float, float]:
    from . import apsf

    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    return t_lo, t_hi, q_lo, q_hi


class _Calibrated(torch.autograd.Function):
    """(p, σ, S)(T, q) of :mod:`veil.apsf`'s calibration with its derivatives.

    The forward values are :func:`veil.apsf.calibrated_params` and
    :func:`veil.apsf.scattered_fraction` themselves (so the torch kernels equal the NumPy
    ones); the derivatives are central differences of those smooth interpolants (bicubic
    splines in ``(log T, q)``), one-sided at the edges of the calibrated grid.
    """

    @staticmethod
    def forward(ctx: Any, T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        Tn = T.detach().cpu().double().numpy()
        qn = q.detach().cpu().double().numpy()
        ctx.save_for_backward(T, q)
        return torch.as_tensor(_calib_numpy(Tn, qn), dtype=T.dtype, device=T.device)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        T, q = ctx.saved_tensors
        if getattr(ctx, "jac", None) is None:   # computed once, reused by repeated backward
            ctx.jac = _Calibrated._jacobian(T, q)
        dT, dq = ctx.jac
        g = grad.detach().cpu().double().numpy()
        gT = torch.as_tensor((g * dT).sum(-1), dtype=T.dtype, device=T.device)
        gq = torch.as_tensor((g * dq).sum(-1), dtype=q.dtype, device=q.device)
        return gT, gq

    @staticmethod
    def _jacobian(T: torch.Tensor, q: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        Tn = T.detach().cpu().double().numpy()
        qn = q.detach().cpu().double().numpy()
        t_lo, t_hi, q_lo, q_hi = _calib_range()
        h = 1e-6
        lt = np.log(Tn)
        up_t = np.minimum(lt + h, math.log(t_hi))
        dn_t = np.maximum(lt - h, math.log(t_lo))
        up_q = np.minimum(qn + h, q_hi)
        dn_q = np.maximum(qn - h, q_lo)
        dT = (_calib_numpy(np.exp(up_t), qn) - _calib_numpy(np.exp(dn_t), qn)) / (
            (up_t - dn_t)[..., None] * Tn[..., None])           # d/dT = d/dlogT / T
        dq = (_calib_numpy(Tn, up_q) - _calib_numpy(Tn, dn_q)) / (up_q - dn_q)[..., None]
        return dT, dq


_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def _energy_radius(p: np.ndarray, A_px: np.ndarray, pa: float, energy: float,
                   limit: float) -> np.ndarray:
    """Half-size R of each kernel: the rule of :func:`veil.apsf.kernel` (radial form).

    The radius enclosing ``energy`` of the profile's energy (1-D Gauss–Legendre quadrature
    on log-spaced panels, the same panels as :mod:`veil.apsf`), rounded to the smallest odd
    square. Integer, so not differentiated.
    """
    out = np.zeros(p.shape, dtype=np.int64)
    for idx in np.ndindex(p.shape):
        out[idx] = _radius_scalar(float(p[idx]), float(A_px[idx]), pa, energy, limit)
    return out


@functools.lru_cache(maxsize=4096)
def _radius_scalar(p: float, A_px: float, pa: float, energy: float, limit: float) -> int:
    edges = np.concatenate([[0.0], np.geomspace(limit * 1e-7, limit, 1500)])
    lo, hi = edges[:-1, None], edges[1:, None]
    t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * _GL_X          # (panels, 8)
    v = np.exp(-((t / A_px) ** p)) * np.sinc(t * pa / np.pi)
    v = np.where(t <= limit, v, 0.0)
    cum = np.cumsum(0.5 * (hi[:, 0] - lo[:, 0]) * ((v * 2 * np.pi * t) @ _GL_W))
    rho = float(np.interp(energy * cum[-1], np.concatenate([[0.0], cum]), edges))
    return max(0, math.ceil(min(rho, limit) - 0.5 - 1e-9))


def _kernel_Tq(T: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(T, q) at which a glow kernel's *shape* is taken: clamped to the calibrated grid.

    The rule of :func:`veil.simulate.medium` for media whose optical thickness leaves the
    grid of :mod:`veil.apsf` (thin fog near the camera, very thick far away).
    """
    t_lo, t_hi, q_lo, q_hi = _calib_range()
    return T.clamp(t_lo, t_hi), q.clamp(q_lo, q_hi)


def _scattered_extended(T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Scattered fraction S(T, q), extended beyond the calibrated grid, differentiable.

    The extension of :func:`veil.simulate.medium`: q clamped to the grid; below the smallest
    T, single scattering ``S ∝ 1 − exp(−T)`` from the grid's first value; above the largest,
    log-linear in T with the grid's last slope (never growing); ``S = 0`` at ``T ≤ 0``.
    """
    t_lo, t_hi, q_lo, q_hi = _calib_range()
    qc = q.clamp(q_lo, q_hi)
    inside = T.clamp(t_lo, t_hi)
    s_in = _Calibrated.apply(inside, qc)[..., 2]
    s_lo = _Calibrated.apply(torch.full_like(T, t_lo), qc)[..., 2]
    s_hi = _Calibrated.apply(torch.full_like(T, t_hi), qc)[..., 2]
    s_08 = _Calibrated.apply(torch.full_like(T, 0.8 * t_hi), qc)[..., 2]
    Tpos = T.clamp_min(1e-300)
    below = s_lo * (1.0 - torch.exp(-Tpos)) / (1.0 - math.exp(-t_lo))
    slope = (torch.log(s_hi.clamp_min(1e-300) / s_08.clamp_min(1e-300)) / (0.2 * t_hi)
             ).clamp_max(0.0)
    above = s_hi * torch.exp(slope * (T - t_hi))
    S = torch.where(T < t_lo, below, torch.where(T > t_hi, above, s_in))
    return torch.where(T > 0, S, torch.zeros_like(S))


def _ggd_scale(p: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    # A = sqrt(σ² Γ(1/p) / Γ(3/p)), in logs (stable for small p), as veil.apsf.GGDParams.A
    return sigma * torch.exp(0.5 * (torch.lgamma(1.0 / p) - torch.lgamma(3.0 / p)))


def _radial_kernels(p: torch.Tensor, A_px: torch.Tensor, R: np.ndarray, pa: float,
                    limit: float) -> torch.Tensor:
    """Pixel-integrated radial kernels, the sampling scheme of :func:`veil.apsf.kernel`.

    Pixel centres, 16×16 supersampling within 6 pixels of the centre, 64×64 (by symmetry a
    quarter) in the centre pixel, square truncation at each kernel's ``R``, normalized to 1.
    All kernels are returned on the common size ``2 max(R) + 1`` (zeros outside their own
    square), shape ``(*p.shape, S, S)``.
    """
    shape = p.shape
    p = p.reshape(-1)
    A = A_px.reshape(-1)
    Rn = torch.as_tensor(R.reshape(-1), device=p.device)
    Rmax = int(R.max()) if R.size else 0
    dev, dt = p.device, p.dtype

    def prof(r: torch.Tensor) -> torch.Tensor:
        # r: (..., a, b) pixel radii; the kernel parameters broadcast over a leading N axis
        extra = r.ndim - 2
        pe = p.reshape(-1, *([1] * (extra + 2)))
        Ae = A.reshape(-1, *([1] * (extra + 2)))
        v = torch.exp(-((r / Ae) ** pe)) * torch.sinc(r * (pa / math.pi))
        return torch.where(r <= limit, v, torch.zeros_like(v))

    ax = torch.arange(Rmax + 1, device=dev, dtype=dt)
    r = torch.sqrt(ax[:, None] ** 2 + ax[None, :] ** 2)
    r = torch.where(r == 0, torch.ones_like(r), r)          # (0, 0) is replaced below
    quad = prof(r)                                           # (N, R+1, R+1)
    ns = min(Rmax + 1, 6)
    sub = (torch.arange(16, device=dev, dtype=dt) + 0.5) / 16 - 0.5
    cx = ax[:ns, None] + sub[None, :]                        # (ns, 16)
    rr = torch.sqrt(cx[:, None, :, None] ** 2 + cx[None, :, None, :] ** 2)  # (ns, ns, 16, 16)
    zone = prof(rr).mean(dim=(-2, -1))                      # (N, ns, ns)
    s = (torch.arange(64, device=dev, dtype=dt) + 0.5) / 128
    rc = torch.sqrt(s[:, None] ** 2 + s[None, :] ** 2)
    centre = prof(rc).mean(dim=(-2, -1))                     # (N,)
    quad = torch.cat([torch.cat([zone, quad[:, :ns, ns:]], dim=2), quad[:, ns:, :]], dim=1)
    quad = torch.cat([torch.cat([centre.reshape(-1, 1, 1), quad[:, :1, 1:]], dim=2),
                      quad[:, 1:, :]], dim=1)
    keep = ax[None, :] <= Rn[:, None].to(dt)                  # (N, R+1)
    quad = quad * (keep[:, :, None] & keep[:, None, :]).to(dt)
    top = torch.cat([quad.flip(1)[:, :-1], quad], dim=1)     # rows -R..R
    full = torch.cat([top.flip(2)[:, :, :-1], top], dim=2)  # cols -R..R
    total = full.sum(dim=(-2, -1), keepdim=True)
    full = full / torch.where(total > 0, total, torch.ones_like(total))
    return full.reshape(*shape, 2 * Rmax + 1, 2 * Rmax + 1)


def apsf_kernel(T: Any, q: Any, *, pixel_angle: float | None = None, energy: float = 0.995,
                include_direct: bool = False, size: int | None = None,
                device: Any = None, dtype: Any = None) -> torch.Tensor:
    """The calibrated APSF kernel of :func:`veil.apsf.kernel`, in torch, differentiable.

    Same model (generalized Gaussian in angle with ``(p, σ)`` from the Monte Carlo
    calibration, the solid-angle factor of the equidistant projection, the 40° cone), same
    pixel integration and truncation (radial form), so the kernels equal the NumPy ones to
    rounding — but ``T`` and ``q`` may be tensors that require gradients, of any shape.

    Parameters
    ----------
    T, q : float or torch.Tensor
        Optical thickness and forward-scattering parameter, broadcast together, inside the
        calibrated range of :mod:`veil.apsf` (see :func:`veil.apsf.calibration_table`).
    pixel_angle : float, optional
        Radians per pixel (default :data:`veil.apsf.DEFAULT_PIXEL_ANGLE`).
    energy : float
        Enclosed-energy fraction that sets each kernel's size, as in :func:`veil.apsf.kernel`.
    include_direct : bool
        ``True``: the energy-conserving image-formation kernel ``w δ + (1 − w) h`` with
        ``w = e^{−T} / (e^{−T} + S)``.
    size : int, optional
        Common odd side of the returned kernels (zero-padded or cropped); default the
        largest of the kernels' own sizes.
    device, dtype
        Of the result when ``T`` and ``q`` are not tensors (default float32, CPU).

    Returns
    -------
    torch.Tensor
        ``(*shape, k, k)`` kernels summing to 1.

    Raises
    ------
    VeilError
        ``(T, q)`` outside the calibration, bad ``pixel_angle`` / ``energy`` / ``size``.

    Examples
    --------
    >>> import numpy as np, torch
    >>> from veil import apsf
    >>> from veil.torch import apsf_kernel
    >>> T = torch.tensor(2.0, dtype=torch.float64, requires_grad=True)
    >>> k = apsf_kernel(T, 0.9, pixel_angle=0.02)
    >>> ref = apsf.kernel(2.0, 0.9, pixel_angle=0.02)
    >>> k.shape == ref.shape, bool(np.allclose(k.detach().numpy(), ref, atol=1e-12))
    (True, True)
    >>> k[k.shape[0] // 2, k.shape[1] // 2].backward()
    >>> bool(T.grad < 0)   # thicker media spread more light away from the centre
    True
    """
    from . import apsf

    pa = apsf.DEFAULT_PIXEL_ANGLE if pixel_angle is None else float(pixel_angle)
    if not (math.isfinite(pa) and pa > 0):
        raise VeilError(f"pixel_angle={pixel_angle!r} must be > 0 radians per pixel")
    if not (0 < energy <= 1):
        raise VeilError(f"energy={energy!r} must be in (0, 1]")
    ref = T if isinstance(T, torch.Tensor) else (q if isinstance(q, torch.Tensor) else None)
    dt = ref.dtype if ref is not None and ref.is_floating_point() else (dtype or torch.float32)
    dev = ref.device if ref is not None else torch.device(device or "cpu")
    Tt = torch.as_tensor(T, dtype=dt, device=dev)
    qt = torch.as_tensor(q, dtype=dt, device=dev)
    Tt, qt = torch.broadcast_tensors(Tt, qt)
    t_lo, t_hi, q_lo, q_hi = _calib_range()
    Td, qd = Tt.detach(), qt.detach()
    if bool(((Td < t_lo - 1e-12) | (Td > t_hi + 1e-12)).any()):
        raise VeilError(f"T must be inside the calibrated range [{t_lo:g}, {t_hi:g}], got "
                        f"values in [{float(Td.min()):g}, {float(Td.max()):g}]")
    if bool(((qd < q_lo - 1e-12) | (qd > q_hi + 1e-12)).any()):
        raise VeilError(f"q must be inside the calibrated range [{q_lo:g}, {q_hi:g}], got "
                        f"values in [{float(qd.min()):g}, {float(qd.max()):g}]")
    pss = _Calibrated.apply(Tt, qt)
    p, sigma, S = pss[..., 0], pss[..., 1], pss[..., 2]
    A_px = _ggd_scale(p, sigma) / pa
    limit = apsf.GLOW_CONE / pa
    R = _energy_radius(p.detach().cpu().double().numpy(), A_px.detach().cpu().double().numpy(),
                       pa, float(energy), limit)
    h = _radial_kernels(p, A_px, R, pa, limit)
    if include_direct:
        direct = torch.exp(-Tt)
        w = (direct / (direct + S))[..., None, None]
        c = h.shape[-1] // 2
        delta = torch.zeros(h.shape[-2:], dtype=dt, device=dev)
        delta[c, c] = 1.0
        h = (1.0 - w) * h + w * delta
    if size is not None:
        if size % 2 == 0 or size < 1:
            raise VeilError(f"size={size!r} must be an odd integer >= 1")
        cur = h.shape[-1]
        if size > cur:
            d = (size - cur) // 2
            h = F.pad(h, (d, d, d, d))
        elif size < cur:
            d = (cur - size) // 2
            h = h[..., d:d + size, d:d + size]
    return h


# --------------------------------------------------------------------------------------------
# the glow grid: block means, FFT convolution on the coarse grid, linear interpolation back
# --------------------------------------------------------------------------------------------

def _check_scale(scale: Any, shape: tuple[int, int]) -> int:
    # the coarse-grid rule of every renderer (veil._grid)
    from . import _grid

    return _grid.check_glow_scale(scale, shape)


def _block_mean(x: torch.Tensor, s: int) -> torch.Tensor:
    """Mean over s×s blocks of the pixels present (partial blocks at the right/bottom)."""
    if s == 1:
        return x
    H, W = x.shape[-2:]
    hp, wp = -(-H // s) * s, -(-W // s) * s
    xs = F.pad(x, (0, wp - W, 0, hp - H))
    sums = xs.reshape(*x.shape[:-2], hp // s, s, wp // s, s).sum(dim=(-3, -1))
    rows = torch.full((hp // s,), float(s), dtype=x.dtype, device=x.device)
    cols = torch.full((wp // s,), float(s), dtype=x.dtype, device=x.device)
    rows[-1] = H - (hp // s - 1) * s
    cols[-1] = W - (wp // s - 1) * s
    return sums / (rows[:, None] * cols[None, :])


def _interp_matrix(n: int, nc: int, s: int, like: torch.Tensor) -> torch.Tensor:
    # linear interpolation from coarse centres (k + 0.5)·s to the n pixel centres, clamped
    pos = np.clip((np.arange(n) + 0.5) / s - 0.5, 0.0, nc - 1.0)
    lo = np.minimum(np.floor(pos).astype(int), max(nc - 2, 0))
    frac = pos - lo
    m = np.zeros((n, nc))
    m[np.arange(n), lo] += 1.0 - frac
    if nc > 1:
        m[np.arange(n), lo + 1] += frac
    else:
        m[:, 0] = 1.0
    return torch.as_tensor(m, dtype=like.dtype, device=like.device)


def _upsample(x: torch.Tensor, shape: tuple[int, int], s: int) -> torch.Tensor:
    if s == 1:
        return x
    ry = _interp_matrix(shape[0], x.shape[-2], s, x)
    rx = _interp_matrix(shape[1], x.shape[-1], s, x)
    return ry @ x @ rx.T


# --------------------------------------------------------------------------------------------
# the image formation of veil.simulate.weather / veil.simulate.medium on batches
# --------------------------------------------------------------------------------------------

def _pixel_angle(pixel_angle: float | None) -> float:
    from . import apsf

    pa = apsf.DEFAULT_PIXEL_ANGLE if pixel_angle is None else pixel_angle
    if isinstance(pa, bool) or not isinstance(pa, numbers.Real) or not (
            math.isfinite(pa) and 0 < pa <= 0.5):
        raise VeilError(f"pixel_angle={pixel_angle!r} must be in (0, 0.5] radians per pixel")
    return float(pa)


def weather(images: torch.Tensor, T: Any, q: Any, *, pixel_angle: float | None = None,
            energy: float = 0.995) -> torch.Tensor:
    """Weather without ambient light, ``g = f * h_{T,q}`` (SPEC §4 app. 1), batched.

    The torch counterpart of :func:`veil.simulate.weather`: the energy-conserving
    image-formation kernel (:func:`apsf_kernel` with ``include_direct=True``), reflect
    borders, one kernel per sample and channel.

    Parameters
    ----------
    images : torch.Tensor
        ``(B, C, H, W)`` float in [0, 1].
    T, q : float or torch.Tensor
        Scalars, ``(B,)`` per sample or ``(B, C)`` per sample and channel; differentiable.
    pixel_angle, energy
        As in :func:`veil.apsf.kernel`.

    Returns
    -------
    torch.Tensor
        ``(B, C, H, W)``.

    Raises
    ------
    VeilError
        Bad images, parameters outside the calibration.

    Warnings
    --------
    At the default 1 mrad per pixel the kernels are 1000–1400 pixels wide, so each sample
    needs FFTs of about (H + 1400) × (W + 1400): fine on a GPU, slow on a CPU for large
    images. The 40° glow cone and the calibration's limits are those of :mod:`veil.apsf`.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import weather
    >>> x = torch.rand(2, 3, 24, 24, dtype=torch.float64)
    >>> y = weather(x, torch.tensor([1.5, 3.0]), 0.9, pixel_angle=0.05)
    >>> y.shape, bool(torch.allclose(y.mean(dim=(2, 3)), x.mean(dim=(2, 3))))
    (torch.Size([2, 3, 24, 24]), True)
    """
    images = _check_images(images)
    pa = _pixel_angle(pixel_angle)
    Tt = _param(T, "T", images, low=0.0, low_open=True)
    qt = _param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)
    k = apsf_kernel(Tt, qt, pixel_angle=pa, energy=energy, include_direct=True)
    return fft_convolve(images, k)


def _depth_tensor(depth: Any, images: torch.Tensor) -> torch.Tensor:
    """Depth as ``(B, 1, H, W)`` (or ``(B, 1, 1, 1)`` for scalars); NaN → +inf (sky)."""
    B, _, H, W = images.shape
    if depth is None:
        raise VeilError("depth is required (metres: a scalar, (B,), (H, W), (B, H, W) or "
                        "(B, 1, H, W)); the medium has no constant thickness")
    d = depth if isinstance(depth, torch.Tensor) else torch.as_tensor(
        np.asarray(depth, dtype=np.float64))
    d = d.to(device=images.device, dtype=images.dtype)
    if d.ndim == 0:
        d = d.reshape(1, 1, 1, 1).expand(B, 1, 1, 1)
    elif d.ndim == 1 and d.shape[0] == B:
        d = d.reshape(B, 1, 1, 1)
    elif d.ndim == 2 and tuple(d.shape) == (H, W):
        d = d.reshape(1, 1, H, W).expand(B, 1, H, W)
    elif d.ndim == 3 and tuple(d.shape) == (B, H, W):
        d = d.reshape(B, 1, H, W)
    elif d.ndim == 4 and tuple(d.shape) in ((B, 1, H, W), (1, 1, H, W)):
        d = d.expand(B, 1, H, W)
    else:
        raise VeilError(f"depth of shape {tuple(d.shape)} does not fit images of shape "
                        f"{tuple(images.shape)}; accepted: a scalar, (B,), (H, W), (B, H, W) "
                        "or (B, 1, H, W), in metres")
    det = d.detach()
    if bool((det < 0).any()):
        raise VeilError("depth has negative values; depth is a distance in metres, >= 0 "
                        "(use inf or NaN for sky)")
    return torch.where(torch.isnan(d), torch.full_like(d, math.inf), d)


def _ray_length(z: torch.Tensor, camera: Any) -> torch.Tensor:
    if camera is None:
        return z
    try:
        fx, fy, cx, cy = (float(v) for v in camera)
    except (TypeError, ValueError):
        raise VeilError(f"camera must be (fx, fy, cx, cy) in pixels, got {camera!r}") from None
    if not (fx > 0 and fy > 0):
        raise VeilError(f"camera focal lengths must be > 0, got fx={fx}, fy={fy}")
    H, W = z.shape[-2:]
    u = (torch.arange(W, dtype=z.dtype, device=z.device) - cx) / fx
    v = (torch.arange(H, dtype=z.dtype, device=z.device) - cy) / fy
    return z * torch.sqrt(1.0 + v[:, None] ** 2 + u[None, :] ** 2)


class _LayeredGlow:
    """``Σ_k S_kc h_kc * (W_k x)`` on the coarse grid (the operator of simulate.medium)."""

    def __init__(self, ell: torch.Tensor, T_nodes: torch.Tensor, nodes: torch.Tensor,
                 q: torch.Tensor, pa: float, scale: int, shape: tuple[int, int],
                 glow_limit: torch.Tensor | None = None) -> None:
        # ell (B, 1, H, W) with inf for sky; T_nodes (B, K, C); nodes (B, K); q (B, 1)
        self.shape, self.scale = shape, scale
        B, K, C = T_nodes.shape
        finite = torch.isfinite(ell)
        if K == 1:
            w = finite.to(ell.dtype).expand(B, 1, *ell.shape[-2:])
        else:
            safe = torch.where(finite, ell, nodes[:, :1, None, None].expand_as(ell))
            w = layer_weights(safe, nodes) * finite.to(ell.dtype)
        self.weights = w                                          # (B, K, H, W)
        qb = q.reshape(B, 1, 1).expand(B, K, C)
        active = T_nodes.detach() > 1e-9                          # no scattering at T = 0
        Tk, qk = _kernel_Tq(T_nodes, qb)
        if C > 1 and not Tk.requires_grad and not qk.requires_grad and bool(
                (Tk == Tk[..., :1]).all()):
            # grey media (and no gradient wanted through the kernels): one kernel per layer,
            # broadcast over the channels (its spectrum too)
            self.kernels = apsf_kernel(Tk[..., :1], qk[..., :1], pixel_angle=pa * scale)
        else:
            self.kernels = apsf_kernel(Tk, qk, pixel_angle=pa * scale)   # (B, K, C, k, k)
        S = _scattered_extended(T_nodes, qb)
        if glow_limit is not None:   # S_eff = min(S, glow_limit · e^{-T}) (Medium.glow_limit)
            lim = glow_limit.reshape(B, 1, 1)
            capped = torch.minimum(S, torch.nan_to_num(lim, posinf=0.0) * torch.exp(-T_nodes))
            S = torch.where(torch.isinf(lim), S, capped)
        self.S = torch.where(active, S, torch.zeros_like(S))       # (B, K, C)

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, C, H, W) -> glow (B, C, H, W)."""
        K = self.weights.shape[1]
        kh = self.kernels.shape[-1]
        acc = None
        spec = None
        for k in range(K):
            src = _block_mean(self.weights[:, k:k + 1] * x, self.scale)   # (B, C, hc, wc)
            sp = _Spectrum(src, kh // 2, kh // 2, "reflect")
            # the weight S multiplies the spectrum (linear), so a kernel shared by the
            # channels is transformed once: (B, 1 or C, k, k)
            term = sp.spectrum * (sp.kernel_spectrum(self.kernels[:, k])
                                  * self.S[:, k, :, None, None])
            acc = term if acc is None else acc + term
            spec = sp
        assert spec is not None and acc is not None
        out = torch.fft.irfft2(acc, s=spec.shape)
        out = out[..., spec.rh:spec.rh + spec.H, spec.rw:spec.rw + spec.W]
        return _upsample(out, self.shape, self.scale)


def _glow_limit(value: Any, images: torch.Tensor) -> torch.Tensor | None:
    """``(B,)`` glow limits (``inf`` allowed), or None when there is no cap at all."""
    B = images.shape[0]
    if value is None:
        return None
    t = torch.as_tensor(value if isinstance(value, torch.Tensor) else
                        np.asarray(value, dtype=np.float64)).to(images.device, images.dtype)
    if t.ndim == 0:
        t = t.reshape(1).expand(B)
    if t.ndim != 1 or t.shape[0] not in (1, B):
        raise VeilError(f"glow_limit must be a scalar or (B,)=({B},), got shape "
                        f"{tuple(t.shape)}")
    t = t.expand(B)
    if bool(torch.isnan(t).any()) or bool((t < 0).any()):
        raise VeilError("glow_limit must be >= 0 (inf allowed)")
    return None if bool(torch.isinf(t).all()) else t


def medium(images: torch.Tensor, depth: Any = None, *, beta: Any = 0.0, q: Any = 0.875,
           ambient: Any = 0.8, beta_backscatter: Any = None, illumination: Any = 1.0,
           thickness: Any = None, lens: bool = False, glare: Any = 0.0,
           glow_limit: Any = 1.4, layers: int = 8, camera: Any = None,
           glow_scale: int | str = "auto", pixel_angle: float | None = None) -> torch.Tensor:
    r"""A participating medium with depth on a batch of clear images (SPEC §5), in torch.

    The model, layers, coarse glow grid and borders of :func:`veil.simulate.medium`, with
    per-sample (and per-channel) parameters, differentiable in the images, the depth and
    every medium parameter (``beta``, ``beta_backscatter``, ``q``, ``ambient``,
    ``illumination``, ``thickness``, ``glare``):

    .. math::

        I_c = ι_c t_c f_c + L_c (1 − t^B_c) + \sum_k S_{kc}\, h_{kc} * (W_k (ι_c f_c − L_c))

    with ``t_c = exp(−β_c ℓ)``, ``t^B_c = exp(−β^B_c ℓ)``, layers at distances uniform
    between the nearest and farthest finite ℓ of each sample, ``W_k`` the hat (linear)
    weights of the layers — soft, so the result is continuous and differentiable in depth —
    and ``S_kc``, ``h_kc`` the scattered fraction and glow kernel of :mod:`veil.apsf` at
    ``T = β_c · node_k`` on the coarse grid. Sky (``inf`` / NaN depth) shows ``L`` and emits
    no glow. With ``thickness`` (misty glass) the optical thickness is constant;
    with ``lens=True``: ``I = (1 − g)(w f + (1 − w) h * f) + g L``, ``w = t / (t + S)``.

    Parameters
    ----------
    images : torch.Tensor
        ``(B, C, H, W)`` float in [0, 1], on any device.
    depth : float, array_like or torch.Tensor
        z-depth in metres: a scalar, ``(B,)``, ``(H, W)``, ``(B, H, W)`` or ``(B, 1, H, W)``.
        Ignored with ``thickness``.
    beta, beta_backscatter, ambient, illumination, thickness, glare : float or tensor
        Medium fields of :class:`veil.media.Medium`, each a scalar, ``(B,)``, ``(C,)`` or
        ``(B, C)``. ``beta_backscatter=None``: equal to ``beta``. ``ambient=None`` with
        ``lens=True``: the image mean.
    glow_limit : float or tensor
        Cap of the glow weight, ``S_eff = min(S, glow_limit · e^{−T})`` (``Medium.glow_limit``,
        default 1.4; ``inf``: no cap); a scalar or ``(B,)``. Not applied to the lens.
    q : float or torch.Tensor
        Scalar or ``(B,)`` (one HG parameter per sample, as a Medium has).
    lens : bool
        The energy-conserving lens model (needs ``thickness``).
    layers : int
        Depth layers (≥ 1).
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the distance along the ray, as in :func:`veil.simulate.medium`.
    glow_scale : int or "auto"
        Coarse glow grid factor ("auto": the rule of :func:`veil.simulate.medium`).
    pixel_angle : float, optional
        Radians per pixel of the full-size image.

    Returns
    -------
    torch.Tensor
        ``(B, C, H, W)``, clipped at 0 below (as the NumPy function).

    Raises
    ------
    VeilError
        Bad shapes, negative depth or extinction, parameters outside the calibration.

    See Also
    --------
    from_media : these keyword arguments from one :class:`veil.media.Medium` per sample.

    Examples
    --------
    >>> import numpy as np, torch
    >>> from veil import media, simulate
    >>> from veil.torch import from_media, medium
    >>> img = np.random.default_rng(0).random((40, 48, 3))
    >>> depth = np.linspace(30.0, 200.0, 40)[:, None].repeat(48, axis=1)
    >>> fog = media.atmosphere("fog", visibility=60.0, pixel_angle=0.02)
    >>> ref = simulate.medium(img, fog, depth, layers=3)
    >>> x = torch.as_tensor(img.transpose(2, 0, 1)[None])
    >>> out = medium(x, torch.as_tensor(depth), layers=3, **from_media(fog, x))
    >>> float(abs(out[0].numpy().transpose(1, 2, 0) - ref).max()) < 1e-6
    True
    """
    images = _check_images(images)
    B, _, H, W = images.shape
    gl = _glow_limit(glow_limit, images)
    if isinstance(layers, bool) or not isinstance(layers, numbers.Integral) or layers < 1:
        raise VeilError(f"layers={layers!r} must be an integer >= 1")
    pa = _pixel_angle(pixel_angle)
    scale = _check_scale(glow_scale, (H, W))
    qt = _param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)
    if bool((qt.detach() != qt.detach()[:, :1]).any()):
        raise VeilError("q must be the same for every channel of a sample (one HG parameter "
                        "per medium); give a scalar or a (B,) tensor")
    qt = qt[:, :1]
    ill = _param(illumination, "illumination", images, low=0.0, high=2.0, low_open=True)
    ill4 = ill[..., None, None]
    if thickness is not None:
        Tc = _param(thickness, "thickness", images, low=0.0, high=50.0)
        t = torch.exp(-Tc)[..., None, None]
        glow = _LayeredGlow(torch.ones(B, 1, 1, 1, dtype=images.dtype, device=images.device),
                            Tc[:, None, :], torch.ones(B, 1, dtype=images.dtype,
                                                       device=images.device),
                            qt, pa, scale, (H, W), None if lens else gl)
        if lens:
            g = _param(glare, "glare", images, low=0.0, high=1.0, high_open=True)[..., None, None]
            S = glow.S[:, 0][..., None, None]
            wdir = t / (t + S)
            spread = glow.apply(images) / torch.where(S > 0, S, torch.ones_like(S))
            blurred = wdir * images + (1.0 - wdir) * spread
            amb = images.mean(dim=(-2, -1), keepdim=True) if ambient is None else _param(
                ambient, "ambient", images, low=0.0)[..., None, None]
            return (1.0 - g) * blurred + g * amb
        amb = _param(ambient, "ambient", images, low=0.0)[..., None, None]
        out = ill4 * t * images + amb * (1.0 - t) + glow.apply(ill4 * images - amb)
        return out.clamp_min(0.0)
    if lens:
        raise VeilError("lens=True needs thickness= (the lens spread as an optical thickness)")
    amb = _param(ambient, "ambient", images, low=0.0)[..., None, None]
    bt = _param(beta, "beta", images, low=0.0)
    bb = bt if beta_backscatter is None else _param(beta_backscatter, "beta_backscatter",
                                                    images, low=0.0)
    ell = _ray_length(_depth_tensor(depth, images), camera)      # (B, 1, H|1, W|1)
    ell = ell.expand(B, 1, H, W) if ell.shape[-1] == 1 and (H, W) != (1, 1) else ell
    sky = ~torch.isfinite(ell)
    ell_safe = torch.where(sky, torch.zeros_like(ell), ell)
    t = torch.exp(-bt[..., None, None] * ell_safe)               # (B, C, H, W)
    t_b = torch.exp(-bb[..., None, None] * ell_safe)
    out = ill4 * t * images + amb * (1.0 - t_b)
    out = torch.where(sky, amb.expand_as(out), out)
    if bool((bt.detach() > 0).any()) and not bool(sky.all()):
        fin = ell.detach().masked_fill(sky, math.nan).reshape(B, -1)
        lo = torch.nan_to_num(fin, nan=math.inf).amin(dim=1)
        hi = torch.nan_to_num(fin, nan=-math.inf).amax(dim=1)
        nodes = []
        for b in range(B):
            lo_b, hi_b = float(lo[b]), float(hi[b])
            if not math.isfinite(lo_b):   # an all-sky sample: no glow
                lo_b = hi_b = 0.0
            if layers == 1 or hi_b - lo_b <= 1e-9 * max(hi_b, 1.0):
                if layers == 1:
                    vals = fin[b][torch.isfinite(fin[b])].double().cpu().numpy()
                    nodes.append([float(np.median(vals)) if vals.size else 0.0])
                else:
                    nodes.append([lo_b])
            else:
                nodes.append(np.linspace(lo_b, hi_b, layers).tolist())
        K = max(len(n) for n in nodes)
        nodes = [n + [n[-1]] * (K - len(n)) for n in nodes]
        node_t = torch.as_tensor(nodes, dtype=images.dtype, device=images.device)   # (B, K)
        T_nodes = node_t[:, :, None] * bt[:, None, :]                                # (B, K, C)
        glow = _LayeredGlow(ell, T_nodes, node_t, qt, pa, scale, (H, W), gl)
        out = out + glow.apply(ill4 * images - amb)
    return out.clamp_min(0.0)


def from_media(media: Any, like: torch.Tensor | None = None) -> dict[str, Any]:
    """Keyword arguments of :func:`medium` from :class:`veil.media.Medium` objects.

    Parameters
    ----------
    media : veil.media.Medium or sequence of Medium
        One medium for the whole batch, or one per sample (same kind and channel count).
    like : torch.Tensor, optional
        Images ``(B, C, H, W)`` whose device and dtype the tensors take; a gray image
        (``C == 1``) takes the channel means of the coefficients, as
        :func:`veil.simulate.medium` does.

    Returns
    -------
    dict
        ``beta``, ``beta_backscatter``, ``q``, ``ambient``, ``illumination`` and, for constant
        media, ``thickness`` (and ``lens``, ``glare``), plus ``pixel_angle``.

    Raises
    ------
    VeilError
        Not a Medium, mixed kinds, a magnification other than 1 (a flat port is not
        implemented in torch), different pixel angles or kernel models other than
        ``"calibrated"``.

    Examples
    --------
    >>> from veil import media
    >>> from veil.torch import from_media
    >>> kw = from_media([media.atmosphere("fog", visibility=v) for v in (50.0, 100.0)])
    >>> tuple(kw["beta"].shape), round(float(kw["beta"][1, 0]), 5)
    ((2, 3), 0.03912)
    """
    from . import media as _media

    items = [media] if isinstance(media, _media.Medium) else list(media)
    if not items or not all(isinstance(m, _media.Medium) for m in items):
        raise VeilError("media must be a veil.media.Medium or a non-empty sequence of them")
    kinds = {(m.kind == "lens", m.thickness is not None) for m in items}
    if len(kinds) != 1:
        raise VeilError("media of one batch must all be depth media, all constant-thickness "
                        "media or all lenses")
    if any(m.magnification != 1.0 for m in items):
        raise VeilError("a flat-port magnification is not implemented in veil.torch; use "
                        "veil.simulate.medium or a medium with magnification=1")
    if any(m.model != "calibrated" for m in items):
        raise VeilError("veil.torch renders the 'calibrated' kernel model only")
    angles = {m.pixel_angle for m in items}
    if len(angles) != 1:
        raise VeilError("media of one batch must share one pixel_angle")
    dev = None if like is None else like.device
    dt = torch.float32 if like is None else like.dtype
    C = None if like is None else like.shape[1]

    def per(vals: Any) -> np.ndarray:
        a = np.asarray(vals, dtype=np.float64).reshape(-1)
        if C is None or a.size == C:
            return a
        if a.size == 1:
            return np.repeat(a, C)
        if C == 1:
            return np.array([a.mean()])
        raise VeilError(f"a medium has {a.size} channels but the images have {C}")

    def stack(name: str) -> torch.Tensor:
        return torch.as_tensor(np.stack([per(getattr(m, name)) for m in items]),
                               dtype=dt, device=dev)

    lens, const = next(iter(kinds))
    out: dict[str, Any] = {
        "q": torch.as_tensor([m.q for m in items], dtype=dt, device=dev),
        "illumination": stack("illumination"),
        "pixel_angle": next(iter(angles)),
    }
    limits = [float(getattr(m, "glow_limit", math.inf)) for m in items]
    out["glow_limit"] = (math.inf if all(math.isinf(v) for v in limits) else
                         torch.as_tensor(limits, dtype=dt, device=dev))
    if lens and any(m.ambient is None for m in items):
        out["ambient"] = None
    else:
        out["ambient"] = stack("ambient")
    if const:
        out["thickness"] = stack("thickness")
        if lens:
            out["lens"] = True
            out["glare"] = torch.as_tensor([m.glare for m in items], dtype=dt, device=dev)
    else:
        out["beta"] = stack("beta")
        out["beta_backscatter"] = stack("beta_backscatter")
    return out


def glow(images: torch.Tensor, T: Any, q: Any, *, threshold: Any = 0.95,
         glow_scale: int | str = "auto", pixel_angle: float | None = None) -> torch.Tensor:
    """Night glow around the light sources of a batch (SPEC §4 app. 1), differentiable.

    The model of :func:`veil.simulate.glow` — the lights ``L`` (pixels whose BT.709 luminance
    reaches ``threshold`` times the sample's maximum, mask ``M``) spread by the
    energy-conserving kernel ``w δ + (1 − w) h_glow``, ``w = e^{−T} / (e^{−T} + S)`` — with
    the wide glow part on a coarse grid, as :func:`veil.augment.fast_glow` computes it:
    ``out = f (1 − M) + w L + (1 − w) up(h_glow * blocks(L))``.

    Parameters
    ----------
    images : torch.Tensor
        ``(B, C, H, W)`` float.
    T, q : float or torch.Tensor
        Scalars or ``(B,)``, inside the calibration of :mod:`veil.apsf`.
    threshold : float or torch.Tensor
        In (0, 1], scalar or ``(B,)`` (the mask itself is not differentiated).
    glow_scale : int or "auto"
        Coarse-grid factor ("auto": the rule of :func:`veil.simulate.medium`).
    pixel_angle : float, optional
        Radians per pixel (default :data:`veil.apsf.DEFAULT_PIXEL_ANGLE`).

    Returns
    -------
    torch.Tensor

    Raises
    ------
    VeilError
        Bad images or parameters.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import glow
    >>> x = torch.full((1, 1, 40, 40), 0.1, dtype=torch.float64); x[0, 0, 20, 20] = 1.0
    >>> y = glow(x, 2.0, 0.9, threshold=0.5)
    >>> bool(y[0, 0, 20, 24] > 0.1), bool(abs(float(y.sum() - x.sum())) < 1e-6)
    (True, True)
    """
    images = _check_images(images)
    B, C, H, W = images.shape
    pa = _pixel_angle(pixel_angle)
    scale = _check_scale(glow_scale, (H, W))
    Tt = _param(T, "T", images, low=0.0, low_open=True)[:, 0]
    qt = _param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)[:, 0]
    thr = _param(threshold, "threshold", images, low=0.0, high=1.0, low_open=True)[:, 0]
    if C >= 3:
        lum = torch.einsum("bchw,c->bhw", images[:, :3],
                           torch.tensor([0.2125, 0.7154, 0.0721], dtype=images.dtype,
                                        device=images.device))
    else:
        lum = images.mean(dim=1)
    peak = lum.detach().reshape(B, -1).amax(dim=1)
    mask = ((lum.detach() >= (thr.detach() * peak)[:, None, None]) & (peak > 0)[:, None, None])
    m = mask[:, None].to(images.dtype)
    light = images * m
    pss = _Calibrated.apply(Tt, qt)
    direct = torch.exp(-Tt)
    w = (direct / (direct + pss[..., 2])).reshape(B, 1, 1, 1)
    k = apsf_kernel(Tt, qt, pixel_angle=pa * scale)                       # (B, k, k)
    src = _block_mean(light, scale)
    kh = k.shape[-1]
    spread = _upsample(_Spectrum(src, kh // 2, kh // 2, "reflect").convolve(k[:, None]),
                       (H, W), scale)
    return (images * (1.0 - m) + w * light + (1.0 - w) * spread).clamp_min(0.0)


# --------------------------------------------------------------------------------------------
# torchvision-v2-style transforms
# --------------------------------------------------------------------------------------------

def _torchvision() -> Any:
    """``(v2, tv_tensors)`` when torchvision imports, else None (any failure counts)."""
    try:
        from torchvision import tv_tensors
        from torchvision.transforms import v2
    except Exception:  # not installed, or a build that does not match this torch
        return None
    return v2, tv_tensors


_TV = _torchvision()
_Base: Any = _TV[0].Transform if _TV is not None else torch.nn.Module


def _synthetic_depth(shape: tuple[int, int], like: torch.Tensor) -> torch.Tensor:
    from .augment import synthetic_depth

    return torch.as_tensor(synthetic_depth(shape), dtype=like.dtype, device=like.device)


class _MediumTransform(_Base):
    """A veil.augment preset drawn per sample and rendered on tensors by veil.torch."""

    _preset = "Fog"

    def __init__(self, *args: Any, p: float = 0.5, seed: int | None = None,
                 glow_scale: int | str = "auto", **kwargs: Any) -> None:
        super().__init__()
        from . import augment

        # the sampler: the NumPy transform's ranges, seeding and medium construction
        self.sampler = augment._plain_class(self._preset)(*args, p=p, seed=seed, **kwargs)
        self.glow_scale = glow_scale
        self.p = self.sampler.p

    def extra_repr(self) -> str:
        args = self.sampler.get_transform_init_args()
        return ", ".join(f"{k}={v!r}" for k, v in {"p": self.p, **args}.items())

    # -- the work ----------------------------------------------------------------------------
    def _draw(self, n: int) -> list[dict[str, Any] | None]:
        s = self.sampler
        return [s.get_params() if s.should_apply() else None for _ in range(n)]

    def _render(self, x: torch.Tensor, params: list[dict[str, Any]],
                depth: torch.Tensor | None) -> torch.Tensor:
        s = self.sampler
        C = x.shape[1]
        media = [s._angled(s._medium(p, C), x.shape[-1]) for p in params]
        kw = from_media(media, x)
        if "thickness" in kw:
            return medium(x, None, glow_scale=self.glow_scale, **kw)
        if depth is None:
            if "distance" in params[0]:
                depth = torch.as_tensor([p["distance"] for p in params], dtype=x.dtype,
                                        device=x.device)
            else:
                depth = _synthetic_depth((int(x.shape[-2]), int(x.shape[-1])), x)
        return medium(x, depth, layers=s.layers, glow_scale=self.glow_scale, **kw)

    def _apply(self, img: torch.Tensor, depth: Any = None) -> torch.Tensor:
        if not isinstance(img, torch.Tensor):
            raise VeilError(f"expected an image tensor (C, H, W) or (B, C, H, W), got "
                            f"{type(img).__name__}")
        single = img.ndim == 3
        x = img[None] if single else img
        if x.ndim != 4:
            raise VeilError(f"image tensors must be (C, H, W) or (B, C, H, W), got shape "
                            f"{tuple(img.shape)}")
        integer = not x.is_floating_point()
        if integer:
            top = float(torch.iinfo(x.dtype).max)
            xf = x.to(torch.float32) / top
        else:
            xf = x
        plain = xf.as_subclass(torch.Tensor) if type(xf) is not torch.Tensor else xf
        params = self._draw(plain.shape[0])
        idx = [i for i, p in enumerate(params) if p is not None]
        if not idx:
            return img
        d = None
        if depth is not None:
            d = _depth_tensor(depth.as_subclass(torch.Tensor) if isinstance(depth, torch.Tensor)
                              else depth, plain)
            d = d[idx]
        sel = plain[idx]
        drawn: list[dict[str, Any]] = [p for p in params if p is not None]
        res = self._render(sel, drawn, d)
        out = plain.clone()
        out[idx] = res.to(out.dtype)
        if integer:
            out = (out * top).round().clamp(0, top).to(x.dtype)
        out = out[0] if single else out
        if type(img) is not torch.Tensor:   # a tv_tensors.Image stays an Image
            out = out.as_subclass(type(img))
        return out

    # -- calling conventions -----------------------------------------------------------------
    def _passes(self, inpt: Any) -> bool:
        if _TV is not None:
            tvt = _TV[1]
            if isinstance(inpt, tvt.TVTensor) and not isinstance(inpt, (tvt.Image, tvt.Video)):
                return True   # masks, boxes, keypoints: geometry is unchanged
        return not isinstance(inpt, torch.Tensor)

    if _TV is not None:
        def forward(self, *inputs: Any) -> Any:
            depth = None
            if len(inputs) == 1 and isinstance(inputs[0], dict) and "depth" in inputs[0]:
                sample = dict(inputs[0])
                depth = sample.pop("depth")
                self._depth = depth
                try:
                    out = super().forward(sample)
                finally:
                    self._depth = None
                out["depth"] = depth
                return out
            self._depth = None
            return super().forward(*inputs)

        def make_params(self, flat_inputs: list[Any]) -> dict[str, Any]:
            return {}

        def transform(self, inpt: Any, params: dict[str, Any]) -> Any:
            if self._passes(inpt):
                return inpt
            return self._apply(inpt, getattr(self, "_depth", None))

        # torchvision < 0.21 names
        _get_params = make_params
        _transform = transform
    else:
        def forward(self, *inputs: Any) -> Any:
            """``t(img)``, ``t(img, target, ...)`` or ``t({"image": ..., "depth": ..., ...})``.

            The first tensor (or the ``"image"`` entry) is transformed; everything else is
            returned unchanged (torchvision's convention for pure tensors).
            """
            if len(inputs) == 1 and isinstance(inputs[0], dict):
                sample = dict(inputs[0])
                if "image" not in sample:
                    raise VeilError("a dict sample needs an 'image' entry")
                sample["image"] = self._apply(sample["image"], sample.get("depth"))
                return sample
            if not inputs:
                raise VeilError("call the transform with an image tensor")
            first = self._apply(inputs[0])
            return first if len(inputs) == 1 else (first, *inputs[1:])


def _make(name: str, doc: str) -> type:
    cls = type(name, (_MediumTransform,), {"_preset": name, "__doc__": doc,
                                           "__module__": __name__, "__qualname__": name})
    return cls


_TDOC = """{name} on tensors: ``veil.augment.{name}``'s parameters, drawn per sample.

    Accepts the arguments of :class:`veil.augment.{name}` (ranges, ``p``, ``seed``) plus
    ``glow_scale``; renders with :func:`veil.torch.{fn}` on the input's device. Call it on a
    ``(C, H, W)`` or ``(B, C, H, W)`` tensor (uint8 or float in [0, 1]; dtype kept), a tuple
    ``(image, target, ...)`` (only the image changes) or a dict with ``"image"`` (and an
    optional ``"depth"`` in metres). In a batch each sample draws its own parameters and its
    own ``p`` decision. With torchvision installed the class is a
    ``torchvision.transforms.v2.Transform`` (``tv_tensors.Mask``, boxes and keypoints pass
    through); without it a ``torch.nn.Module`` with the same conventions.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import {name}
    >>> t = {name}(p=1.0, seed=0)
    >>> x = torch.rand(2, 3, 32, 32)
    >>> t(x).shape
    torch.Size([2, 3, 32, 32])
    """

Fog = _make("Fog", _TDOC.format(name="Fog", fn="medium"))
Haze = _make("Haze", _TDOC.format(name="Haze", fn="medium"))
Mist = _make("Mist", _TDOC.format(name="Mist", fn="medium"))
RainVeil = _make("RainVeil", _TDOC.format(name="RainVeil", fn="medium"))
Underwater = _make("Underwater", _TDOC.format(name="Underwater", fn="medium"))
MistyGlass = _make("MistyGlass", _TDOC.format(name="MistyGlass", fn="medium"))
LensBlur = _make("LensBlur", _TDOC.format(name="LensBlur", fn="medium"))


class NightGlow(_MediumTransform):
    """NightGlow on tensors: ``veil.augment.NightGlow``'s parameters, drawn per sample.

    Renders with :func:`veil.torch.glow`; otherwise as :class:`Fog` (calling conventions,
    torchvision / ``nn.Module`` base, per-sample ``p``).

    Examples
    --------
    >>> import torch
    >>> from veil.torch import NightGlow
    >>> NightGlow(p=1.0, seed=0)(torch.rand(3, 32, 32)).shape
    torch.Size([3, 32, 32])
    """

    _preset = "NightGlow"

    def _render(self, x: torch.Tensor, params: list[dict[str, Any]],
                depth: torch.Tensor | None) -> torch.Tensor:
        def col(key: str) -> torch.Tensor:
            return torch.as_tensor([p[key] for p in params], dtype=x.dtype, device=x.device)

        return glow(x, col("T"), col("q"), threshold=col("threshold"),
                    glow_scale=self.glow_scale,
                    pixel_angle=self.sampler._pixel_angle(x.shape[-1]))


TRANSFORMS = ("Fog", "Haze", "Mist", "RainVeil", "NightGlow", "Underwater", "MistyGlass",
              "LensBlur")
HAS_TORCHVISION = _TV is not None
