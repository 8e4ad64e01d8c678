"""The calibrated APSF of :mod:`veil.apsf` in torch, differentiable in ``T`` and ``q``."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .._errors import VeilError


@functools.lru_cache(maxsize=4096)
def _calib_scalar(T: float, q: float) -> tuple[float, float, float]:
    # (p, A, S): the kernel shape at apsf.glow_shape_point and the scattered energy of
    # apsf.glow_weights — the rules of every renderer, for any T > 0
    from .. import apsf

    g = apsf.calibrated_params(*apsf.glow_shape_point(T, q))
    return (g.p, g.A, apsf.glow_weights(T, q)[1])


def _calib_numpy(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(p, A, S) at each (T, q) (float64, shape (..., 3))."""
    T = np.asarray(T, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    out = np.zeros((*T.shape, 3))
    for idx in np.ndindex(T.shape):
        out[idx] = _calib_scalar(float(T[idx]), float(q[idx]))
    return out


class Calibrated(torch.autograd.Function):
    """``(p, A, S)(T, q)`` of :mod:`veil.apsf` with derivatives, for any ``T > 0``.

    ``p`` and ``A`` (the GGD shape and scale, radians) of the kernel shape at
    :func:`veil.apsf.glow_shape_point` and ``S`` the scattered energy of
    :func:`veil.apsf.glow_weights`: the forward values are those functions themselves (so the
    torch kernels equal the NumPy ones and a rule changed there changes here); the
    derivatives are central differences of those smooth interpolants (bicubic splines in
    ``(log T, q)``). Outside the calibrated grid the shape is constant (zero derivative) and
    ``S`` follows the off-grid rule.

    The values are computed on the host (NumPy, cached per scalar): one transfer of the
    ``(T, q)`` tensors (a few numbers per sample) per call, not of any image.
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
            ctx.jac = Calibrated._jacobian(T, q)
        dT, dq = ctx.jac
        g = grad.detach().cpu().double().numpy()
        gT = torch.as_tensor((g * dT).sum(-1), dtype=T.dtype, device=T.device)
        gq = torch.as_tensor((g * dq).sum(-1), dtype=q.dtype, device=q.device)
        return gT, gq

    @staticmethod
    def _jacobian(T: torch.Tensor, q: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        Tn = T.detach().cpu().double().numpy()
        qn = q.detach().cpu().double().numpy()
        h = 1e-6
        lt = np.log(Tn)
        up_q = np.minimum(qn + h, 1.0 - 1e-12)
        dn_q = np.maximum(qn - h, 1e-12)
        dT = (_calib_numpy(np.exp(lt + h), qn) - _calib_numpy(np.exp(lt - h), qn)) / (
            2 * h * Tn[..., None])                                  # d/dT = d/dlogT / T
        dq = (_calib_numpy(Tn, up_q) - _calib_numpy(Tn, dn_q)) / (up_q - dn_q)[..., None]
        return dT, dq


def calibrated(T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` tensor of ``(p, A, S)``; ``T <= 0`` gives ``S = 0`` (no scattering)."""
    positive = T > 0
    safe = torch.where(positive, T, torch.full_like(T, 1e-9))   # the shape of the thinnest
    out = Calibrated.apply(safe, q)
    keep = torch.stack([torch.ones_like(positive), torch.ones_like(positive), positive], -1)
    return torch.where(keep, out, torch.zeros_like(out))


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
    from .. import apsf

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
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    Td, qd = Tt.detach(), qt.detach()
    if bool(((Td < t_lo - 1e-12) | (Td > t_hi + 1e-12)).any()):
        raise VeilError(f"T must be inside the calibrated range [{t_lo:g}, {t_hi:g}], got "
                        f"values in [{float(Td.min()):g}, {float(Td.max()):g}]")
    if bool(((qd < q_lo - 1e-12) | (qd > q_hi + 1e-12)).any()):
        raise VeilError(f"q must be inside the calibrated range [{q_lo:g}, {q_hi:g}], got "
                        f"values in [{float(qd.min()):g}, {float(qd.max()):g}]")
    h = glow_kernels(Tt, qt, pa, float(energy), include_direct=include_direct)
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


def glow_kernels(T: torch.Tensor, q: torch.Tensor, pa: float, energy: float = 0.995, *,
                 include_direct: bool = False,
                 pAS: torch.Tensor | None = None) -> torch.Tensor:
    """The kernels of :func:`apsf_kernel` for any ``T > 0`` (shape at the glow shape point).

    ``pAS``: :func:`calibrated` at ``(T, q)`` when the caller has it already.
    """
    from .. import apsf

    if pAS is None:
        pAS = calibrated(T, q)
    p, A_px, S = pAS[..., 0], pAS[..., 1] / pa, pAS[..., 2]
    limit = apsf.GLOW_CONE / pa
    R = _energy_radius(p.detach().cpu().double().numpy(), A_px.detach().cpu().double().numpy(),
                       pa, energy, limit)
    h = _radial_kernels(p, A_px, R, pa, limit)
    if include_direct:
        direct = torch.exp(-T)
        w = (direct / (direct + S))[..., None, None]
        c = h.shape[-1] // 2
        delta = torch.zeros(h.shape[-2:], dtype=h.dtype, device=h.device)
        delta[c, c] = 1.0
        h = (1.0 - w) * h + w * delta
    return h
