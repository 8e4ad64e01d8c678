"""The image formation of :mod:`veil.simulate` (weather, medium, glow) on tensor batches."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .. import _grid, _surface
from .._errors import VeilError
from ..media import veil_radiance
from ._convolution import Spectrum, check_images, fft_convolve, float32_for_half, param
from ._kernels import apsf_kernel, glow_kernels, scattered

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
# the glow grid: block means, FFT convolution on the coarse grid, linear interpolation back
# --------------------------------------------------------------------------------------------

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
    """``(n, nc)`` matrix of the linear interpolation of :func:`veil._grid.interp_taps`."""
    lo, hi, frac = _grid.interp_taps(n, nc, s)
    m = np.zeros((n, nc))
    rows = np.arange(n)
    np.add.at(m, (rows, lo), 1.0 - frac.astype(np.float64))
    np.add.at(m, (rows, hi), frac.astype(np.float64))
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

def _pixel_angle(pixel_angle: float | None, width: int) -> float:
    # None: the camera-aware default of every renderer, a 60° field of view over the width
    from .. import media

    pa = media.default_pixel_angle(width) if pixel_angle is None else pixel_angle
    if isinstance(pa, bool) or not isinstance(pa, numbers.Real) or not (
            math.isfinite(pa) and 0 < pa <= 0.5):
        raise VeilError(f"pixel_angle={pixel_angle!r} must be in (0, 0.5] radians per pixel")
    return float(pa)


@float32_for_half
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
        As in :func:`veil.apsf.kernel`; ``pixel_angle=None`` is
        :func:`veil.media.default_pixel_angle` of the width (a 60° field of view).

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
    The kernels span the 40° glow cone, about 1.3 image widths at the default pixel angle,
    and are applied at full resolution (:func:`veil.simulate.weather` splits them into a
    near part and a coarse tail on large images), so each sample needs FFTs of about
    (H + 1.3 W) × (2.3 W): fine on a GPU, slow on a CPU for large images. The calibration's
    limits are those of :mod:`veil.apsf`.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import weather
    >>> x = torch.rand(2, 3, 24, 24, dtype=torch.float64)
    >>> y = weather(x, torch.tensor([1.5, 3.0]), 0.9, pixel_angle=0.05)
    >>> y.shape, bool(torch.allclose(y.mean(dim=(2, 3)), x.mean(dim=(2, 3))))
    (torch.Size([2, 3, 24, 24]), True)
    """
    images = check_images(images)
    pa = _pixel_angle(pixel_angle, int(images.shape[-1]))
    Tt = param(T, "T", images, low=0.0, low_open=True)
    qt = param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)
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


def _ray_length(z: torch.Tensor, camera: Any, shape: tuple[int, int]) -> torch.Tensor:
    """Distance along the rays: ``z`` times the factor of :func:`veil.media.ray_length`."""
    if camera is None:
        return z
    from .. import media

    H, W = shape
    factor = media.ray_length(np.ones((H, W)), (H, W), camera)
    return z * torch.as_tensor(factor, dtype=z.dtype, device=z.device)


def _layer_nodes(ell: torch.Tensor, sky: torch.Tensor, layers: int) -> list[list[float]]:
    """Per-sample layer distances by the rule of :func:`veil.simulate.medium`, padded to K.

    The rule needs only the nearest and farthest finite distances (the median for one
    layer), so those few numbers per sample go to the host, not the depth map.
    """
    from .. import media

    B = ell.shape[0]
    flat = ell.reshape(B, -1)
    if layers == 1:
        summary = [flat[b][~sky.reshape(B, -1)[b]].double().cpu().numpy() for b in range(B)]
    else:
        lo = flat.masked_fill(sky.reshape(B, -1), math.inf).amin(dim=1)
        hi = flat.masked_fill(sky.reshape(B, -1), -math.inf).amax(dim=1)
        both = torch.stack([lo, hi], dim=1).double().cpu().numpy()
        summary = [row[np.isfinite(row)] for row in both]
    nodes = []
    for values in summary:
        n = media.layer_nodes(values, layers).tolist()
        nodes.append(n or [0.0])          # an all-sky sample: no glow
    K = max(len(n) for n in nodes)
    return [n + [n[-1]] * (K - len(n)) for n in nodes]


class _LayeredGlow:
    """``Σ_k S_kc h_kc * (W_k x)`` on the coarse grid (the operator of simulate.medium)."""

    def __init__(self, ell: torch.Tensor, T_nodes: torch.Tensor, nodes: torch.Tensor,
                 q: torch.Tensor, pa: float, scale: int, shape: tuple[int, int],
                 glow_limit: torch.Tensor | None = None, surface: Any = None) -> None:
        # ell (B, 1, H, W) with inf for sky; T_nodes (B, K, C); nodes (B, K); q (B, 1)
        self.shape, self.scale = shape, scale
        B, K, C = T_nodes.shape
        finite = torch.isfinite(ell)
        self.finite = finite
        if K == 1:
            w = finite.to(ell.dtype).expand(B, 1, *ell.shape[-2:])
        else:
            safe = torch.where(finite, ell, nodes[:, :1, None, None].expand_as(ell))
            w = layer_weights(safe, nodes) * finite.to(ell.dtype)
        self.weights = w                                          # (B, K, H, W)
        qb = q.reshape(B, 1, 1).expand(B, K, C)
        active = T_nodes.detach() > 1e-9                          # no scattering at T = 0
        if C > 1 and not T_nodes.requires_grad and not qb.requires_grad and bool(
                (T_nodes == T_nodes[..., :1]).all()):
            # grey media (and no gradient wanted through the kernels): one kernel per layer,
            # broadcast over the channels (its spectrum too)
            self.kernels = glow_kernels(T_nodes[..., :1], qb[..., :1], pa * scale)
            S = scattered(T_nodes[..., :1], qb[..., :1]).expand(B, K, C)
        else:
            self.kernels = glow_kernels(T_nodes, qb, pa * scale)   # (B, K, C, k, k)
            S = scattered(T_nodes, qb)
        if glow_limit is not None:   # S_eff = min(S, glow_limit · e^{-T}) (Medium.glow_limit)
            lim = glow_limit.reshape(B, 1, 1)
            capped = torch.minimum(S, torch.nan_to_num(lim, posinf=0.0) * torch.exp(-T_nodes))
            S = torch.where(torch.isinf(lim), S, capped)
        self.S = torch.where(active, S, torch.zeros_like(S))       # (B, K, C)
        self.surface: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        if surface is not None:
            self._set_surface(T_nodes, nodes, q, glow_limit, *surface)

    def _set_surface(self, T_nodes: torch.Tensor, nodes: torch.Tensor, q: torch.Tensor,
                     glow_limit: torch.Tensor | None, focal: tuple[float, float],
                     centre: tuple[float, float], albedo: torch.Tensor) -> None:
        """The surface weights of veil._surface (the rule of simulate.medium), in torch.

        The tables in (T, q, albedo) keep their gradients; the incidence cosine comes from
        the coarse distance through NumPy (geometry, not differentiated).
        """

        B, _, C = T_nodes.shape
        wbar = _block_mean(self.weights, self.scale)                     # (B, K, hc, wc)
        wb = wbar.detach().double().cpu().numpy()
        nd = nodes.detach().double().cpu().numpy()
        qb = q.reshape(B, 1, 1)
        alb = albedo.reshape(B, 1, C)
        Tpos = torch.clamp(T_nodes, min=0.0)
        tabs_o, tabs_d = [], []
        for mu_m in _surface.MU_NODES.tolist():
            o, d = _surface.surface_weights(Tpos, qb, mu_m, alb, xp=torch)
            tabs_o.append(o)
            tabs_d.append(d)
        tab_o, tab_d = torch.stack(tabs_o), torch.stack(tabs_d)         # (M, B, K, C)
        if glow_limit is not None:
            lim = torch.nan_to_num(glow_limit.reshape(1, B, 1, 1), posinf=0.0)
            cap = lim * torch.exp(-Tpos)[None]
            finite = ~torch.isinf(glow_limit.reshape(1, B, 1, 1))
            tab_o = torch.where(finite, torch.minimum(tab_o, cap), tab_o)
            tab_d = torch.where(finite, torch.minimum(tab_d, cap), tab_d)
        on = (T_nodes.detach() > 1e-9)[None]
        tab_o = torch.where(on, tab_o, torch.zeros_like(tab_o))
        tab_d = torch.where(on, tab_d, torch.zeros_like(tab_d))
        So, Sd = [], []
        for b in range(B):
            mu = _surface.coarse_incidence(wb[b], nd[b], focal, centre, self.scale)
            i0, a = _surface.mu_position(mu)
            i0t = torch.as_tensor(i0.astype(np.int64), device=wbar.device)
            at = torch.as_tensor(a, dtype=wbar.dtype, device=wbar.device)
            maps = []
            for tab in (tab_o[:, b], tab_d[:, b]):                       # (M, K, C)
                lo = tab[i0t].permute(2, 3, 0, 1)                        # (K, C, hc, wc)
                hi = tab[i0t + 1].permute(2, 3, 0, 1)
                maps.append(lo + at * (hi - lo))
            So.append(maps[0])
            Sd.append(maps[1])
        so, sd = torch.stack(So), torch.stack(Sd)                        # (B, K, C, hc, wc)
        self.surface = (so, sd, self._spread(sd * wbar[:, :, None]))   # D: (B, C, hc, wc)

    def _spread(self, src: torch.Tensor) -> torch.Tensor:
        """``Σ_k h_k * src_k`` for coarse sources ``src`` (B, K, C, hc, wc), unit kernels."""
        K = src.shape[1]
        kh = self.kernels.shape[-1]
        acc = None
        spec = None
        for k in range(K):
            sp = Spectrum(src[:, k], kh // 2, kh // 2, "reflect")
            term = sp.spectrum * sp.kernel_spectrum(self.kernels[:, k])
            acc = term if acc is None else acc + term
            spec = sp
        assert spec is not None and acc is not None
        out = torch.fft.irfft2(acc, s=spec.shape)
        return out[..., spec.rh:spec.rh + spec.H, spec.rw:spec.rw + spec.W]

    def apply_surface(self, x: torch.Tensor, ambient: torch.Tensor) -> torch.Tensor:
        """The glow with surface weights (veil.simulate.layers.LayeredGlow._assemble).

        ``N = Σ_k h_k * (S_o M(W_k x))``; a surface pixel gets ``S_d(x) (N / D − L)`` with
        its own ``S_d(x) = Σ_k W_k(x) S_d,k`` (its block's incidence), a sky pixel
        ``N − L D``.
        """
        assert self.surface is not None
        so, sd, D = self.surface
        K = self.weights.shape[1]
        H, W = self.shape
        s = self.scale
        src = torch.stack([so[:, k] * _block_mean(self.weights[:, k:k + 1] * x, s)
                           for k in range(K)], dim=1)
        N = self._spread(src)
        R, sky_glow = _surface.glow_terms(N, D, ambient, xp=torch)
        sd_px = None
        for k in range(K):
            m = sd[:, k]
            if s > 1:
                m = m.repeat_interleave(s, dim=-2).repeat_interleave(s, dim=-1)[..., :H, :W]
            term = self.weights[:, k:k + 1] * m
            sd_px = term if sd_px is None else sd_px + term
        assert sd_px is not None
        out = sd_px * _upsample(R, self.shape, s)
        if not bool(self.finite.all()):
            sky = _upsample(sky_glow, self.shape, s)
            out = torch.where(self.finite, out, sky)
        return out

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, C, H, W) -> glow (B, C, H, W)."""
        K = self.weights.shape[1]
        kh = self.kernels.shape[-1]
        acc = None
        spec = None
        for k in range(K):
            src = _block_mean(self.weights[:, k:k + 1] * x, self.scale)   # (B, C, hc, wc)
            sp = Spectrum(src, kh // 2, kh // 2, "reflect")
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


@float32_for_half
def medium(images: torch.Tensor, depth: Any = None, *, beta: Any = 0.0, q: Any = 0.875,
           ambient: Any = 0.8, beta_backscatter: Any = None, illumination: Any = 1.0,
           thickness: Any = None, lens: bool = False, glare: Any = 0.0,
           glow_limit: Any = math.inf, layers: int = 8, camera: Any = None,
           glow_scale: int | str = "auto", pixel_angle: float | None = None,
           albedo: Any = 1.0) -> torch.Tensor:
    r"""A participating medium with depth on a batch of clear images (SPEC §5), in torch.

    The model, layers, coarse glow grid and borders of :func:`veil.simulate.medium`, with
    per-sample (and per-channel) parameters, differentiable in the images, the depth and
    every medium parameter (``beta``, ``beta_backscatter``, ``q``, ``ambient``,
    ``illumination``, ``thickness``, ``glare``):

    .. math::

        I_c = ι_c t_c f_c + L_c (1 − t^B_c)
              + S^d_c(x) \Big[\frac{\sum_k h_{kc} * (S^o_{kc} W_k ι_c f_c)}
                                 {\sum_k h_{kc} * (S^d_{kc} W_k)} − L_c\Big]

    with ``t_c = exp(−β_c ℓ)``, ``t^B_c = exp(−β^B_c ℓ)``, layers at distances uniform
    between the nearest and farthest finite ℓ of each sample, ``W_k`` the hat (linear)
    weights of the layers — soft, so the result is continuous and differentiable in depth —
    ``h_kc`` the unit glow kernel of :mod:`veil.apsf` at ``T = β_c · node_k`` on the coarse
    grid, and ``S^o``, ``S^d`` the surface weights of :func:`veil.simulate.medium` (the
    shadow a surface casts on the medium in front of it; differentiable in β, q and the
    albedo, the incidence from the depth map is not). Sky (``inf`` / NaN depth) shows ``L``
    plus its neighbours' scattered contrast and emits no glow. With ``thickness`` (misty
    glass) the optical thickness is constant; with ``lens=True``:
    ``I = (1 − g)(w f + (1 − w) h * f) + g L``, ``w = t / (t + S)``.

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
        Optional cap of the glow weights, ``min(S, glow_limit · e^{−T})``
        (``Medium.glow_limit``; default ``inf``: no cap); a scalar or ``(B,)``. Not applied
        to the lens.
    albedo : float or torch.Tensor
        Single-scattering albedo in (0, 1] (``Medium.albedo``): a scalar, ``(B,)`` or
        ``(B, C)``; default 1.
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
        Radians per pixel of the full-size image (default
        :func:`veil.media.default_pixel_angle` of the width: a 60° field of view).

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
    images = check_images(images)
    B, _, H, W = images.shape
    gl = _glow_limit(glow_limit, images)
    if isinstance(layers, bool) or not isinstance(layers, numbers.Integral) or layers < 1:
        raise VeilError(f"layers={layers!r} must be an integer >= 1")
    pa = _pixel_angle(pixel_angle, int(images.shape[-1]))
    scale = _grid.check_glow_scale(glow_scale, (H, W))
    qt = param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)
    if bool((qt.detach() != qt.detach()[:, :1]).any()):
        raise VeilError("q must be the same for every channel of a sample (one HG parameter "
                        "per medium); give a scalar or a (B,) tensor")
    qt = qt[:, :1]
    ill = param(illumination, "illumination", images, low=0.0, high=2.0, low_open=True)
    ill4 = ill[..., None, None]
    if thickness is not None:
        Tc = param(thickness, "thickness", images, low=0.0, high=50.0)
        t = torch.exp(-Tc)[..., None, None]
        glow = _LayeredGlow(torch.ones(B, 1, 1, 1, dtype=images.dtype, device=images.device),
                            Tc[:, None, :], torch.ones(B, 1, dtype=images.dtype,
                                                       device=images.device),
                            qt, pa, scale, (H, W), None if lens else gl)
        if lens:
            g = param(glare, "glare", images, low=0.0, high=1.0, high_open=True)[..., None, None]
            S = glow.S[:, 0][..., None, None]
            wdir = t / (t + S)
            spread = glow.apply(images) / torch.where(S > 0, S, torch.ones_like(S))
            blurred = wdir * images + (1.0 - wdir) * spread
            amb = images.mean(dim=(-2, -1), keepdim=True) if ambient is None else param(
                ambient, "ambient", images, low=0.0)[..., None, None]
            return (1.0 - g) * blurred + g * amb
        amb = param(ambient, "ambient", images, low=0.0)[..., None, None]
        out = ill4 * t * images + amb * (1.0 - t) + glow.apply(ill4 * images - amb)
        return out.clamp_min(0.0)
    if lens:
        raise VeilError("lens=True needs thickness= (the lens spread as an optical thickness)")
    # the medium's own light is lit as the scene is (veil.media.veil_radiance)
    amb = veil_radiance(param(ambient, "ambient", images, low=0.0)[..., None, None], ill4)
    bt = param(beta, "beta", images, low=0.0)
    bb = bt if beta_backscatter is None else param(beta_backscatter, "beta_backscatter",
                                                    images, low=0.0)
    ell = _ray_length(_depth_tensor(depth, images), camera, (H, W))   # (B, 1, H|1, W|1)
    ell = ell.expand(B, 1, H, W) if ell.shape[-1] == 1 and (H, W) != (1, 1) else ell
    sky = ~torch.isfinite(ell)
    ell_safe = torch.where(sky, torch.zeros_like(ell), ell)
    t = torch.exp(-bt[..., None, None] * ell_safe)               # (B, C, H, W)
    t_b = torch.exp(-bb[..., None, None] * ell_safe)
    out = ill4 * t * images + amb * (1.0 - t_b)
    out = torch.where(sky, amb.expand_as(out), out)
    if bool((bt.detach() > 0).any()) and not bool(sky.all()):
        nodes = _layer_nodes(ell.detach(), sky, layers)
        node_t = torch.as_tensor(nodes, dtype=images.dtype, device=images.device)   # (B, K)
        T_nodes = node_t[:, :, None] * bt[:, None, :]                                # (B, K, C)
        if camera is not None:
            from .._depth import check_camera

            fx, fy, cx, cy = check_camera(camera)
            geometry = ((fx, fy), (cx, cy))
        else:
            geometry = ((1.0 / pa, 1.0 / pa), ((W - 1) / 2.0, (H - 1) / 2.0))
        alb = param(albedo, "albedo", images, low=0.0, high=1.0, low_open=True)
        glow = _LayeredGlow(ell, T_nodes, node_t, qt, pa, scale, (H, W), gl,
                            surface=(*geometry, alb))
        out = out + glow.apply_surface(ill4 * images, amb)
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
    from .. import media as _media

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
    # half-precision images are rendered in float32 (float32_for_half): so are the fields
    dt = (torch.float32 if like is None or like.dtype in (torch.float16, torch.bfloat16)
          else like.dtype)
    # per-channel fields broadcast to the images' channels by the NumPy rule (gray: the mean)
    C = int(like.shape[1]) if like is not None else max(np.size(m.beta) for m in items)
    fields = [m.per_channel(C) for m in items]

    def stack(name: str) -> torch.Tensor:
        rows = [np.asarray(f[name], dtype=np.float64) for f in fields]
        return torch.as_tensor(np.stack(rows), dtype=dt, device=dev)

    lens, const = next(iter(kinds))
    out: dict[str, Any] = {
        "q": torch.as_tensor([m.q for m in items], dtype=dt, device=dev),
        "illumination": stack("illum"),
        "pixel_angle": next(iter(angles)),
    }
    limits = [float(getattr(m, "glow_limit", math.inf)) for m in items]
    out["glow_limit"] = (math.inf if all(math.isinf(v) for v in limits) else
                         torch.as_tensor(limits, dtype=dt, device=dev))
    if lens and any(f["ambient"] is None for f in fields):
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
        out["beta_backscatter"] = stack("beta_b")
        out["albedo"] = stack("albedo")
    return out


@float32_for_half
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
        Radians per pixel (default :func:`veil.media.default_pixel_angle` of the width).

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
    images = check_images(images)
    B, C, H, W = images.shape
    pa = _pixel_angle(pixel_angle, int(images.shape[-1]))
    scale = _grid.check_glow_scale(glow_scale, (H, W))
    Tt = param(T, "T", images, low=0.0, low_open=True)[:, 0]
    qt = param(q, "q", images, low=0.0, high=1.0, low_open=True, high_open=True)[:, 0]
    thr = param(threshold, "threshold", images, low=0.0, high=1.0, low_open=True)[:, 0]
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
    S = scattered(Tt, qt)
    direct = torch.exp(-Tt)
    w = (direct / (direct + S)).reshape(B, 1, 1, 1)
    k = apsf_kernel(Tt, qt, pixel_angle=pa * scale)                       # (B, k, k)
    src = _block_mean(light, scale)
    kh = k.shape[-1]
    spread = _upsample(Spectrum(src, kh // 2, kh // 2, "reflect").convolve(k[:, None]),
                       (H, W), scale)
    return (images * (1.0 - m) + w * light + (1.0 - w) * spread).clamp_min(0.0)

