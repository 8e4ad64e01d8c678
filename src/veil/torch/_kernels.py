"""The calibrated APSF of :mod:`veil.apsf` in torch, differentiable in ``T`` and ``q``.

The kernels are :func:`veil.apsf.kernel` itself, rendered on the host per sample (cached), so
the torch kernels equal the NumPy ones and a rule changed there changes here; their
derivatives in ``T`` and ``q`` are central differences of those same renders (in ``log T``
and ``q``), contracted with the incoming gradient. Only the ``(T, q)`` tensors (a few numbers
per sample) and the kernels cross to the host, never an image.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .._errors import VeilError

#: Central-difference step in ``log T`` and in ``q`` for the kernels' derivatives: the
#: calibrated splines are smooth, so the truncation error (~step²) and the rounding error of
#: the float64 renders (~1e-16 / step) are both far below float32 resolution. A step that
#: changes a kernel's truncation square (integer, renormalized) gives a spurious jump; at
#: this step that happens only for ``(T, q)`` within ~1e-5 of such a change.
FD_STEP: float = 1e-5

#: ``q`` stays this far inside (0, 1) when it is stepped for a difference.
_Q_MARGIN: float = 1e-9


@functools.lru_cache(maxsize=4096)
def _scattered_scalar(T: float, q: float) -> float:
    from .. import apsf

    return apsf.glow_weights(T, q)[1]


def _scattered_numpy(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.zeros(T.shape)
    for idx in np.ndindex(T.shape):
        out[idx] = _scattered_scalar(float(T[idx]), float(q[idx]))
    return out


def _steps(Tn: np.ndarray, qn: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(T_up, T_down, q_up, q_down)``: the central-difference points of every sample."""
    T_up, T_dn = Tn * math.exp(FD_STEP), Tn * math.exp(-FD_STEP)
    q_up = np.minimum(qn + FD_STEP, 1.0 - _Q_MARGIN)
    q_dn = np.maximum(qn - FD_STEP, _Q_MARGIN)
    return T_up, T_dn, q_up, q_dn


def _as_numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().double().numpy()


class Scattered(torch.autograd.Function):
    """``S(T, q)``, the scattered energy of :func:`veil.apsf.glow_weights`, for ``T > 0``.

    The forward values are that function's; the derivatives central differences of it.
    """

    @staticmethod
    def forward(ctx: Any, T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(T, q)
        return torch.as_tensor(_scattered_numpy(_as_numpy(T), _as_numpy(q)), dtype=T.dtype,
                               device=T.device)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        T, q = ctx.saved_tensors
        Tn, qn = _as_numpy(T), _as_numpy(q)
        T_up, T_dn, q_up, q_dn = _steps(Tn, qn)
        dT = (_scattered_numpy(T_up, qn) - _scattered_numpy(T_dn, qn)) / (T_up - T_dn)
        dq = (_scattered_numpy(Tn, q_up) - _scattered_numpy(Tn, q_dn)) / (q_up - q_dn)
        g = _as_numpy(grad)
        return (torch.as_tensor(g * dT, dtype=T.dtype, device=T.device),
                torch.as_tensor(g * dq, dtype=q.dtype, device=q.device))


def scattered(T: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Scattered energy ``S`` of :func:`veil.apsf.glow_weights`; ``T <= 0`` gives ``S = 0``."""
    positive = T > 0
    safe = torch.where(positive, T, torch.ones_like(T))
    out = Scattered.apply(safe, q)
    return torch.where(positive, out, torch.zeros_like(out))


# as many kernels as veil.apsf.kernel keeps (wide kernels are megabytes each)
@functools.lru_cache(maxsize=64)
def _glow_scalar(T: float, q: float, pa: float, energy: float) -> np.ndarray:
    """The glow kernel of :func:`veil.apsf.kernel` (shape at its glow shape point)."""
    from .. import apsf

    return np.asarray(apsf.kernel(T, q, pixel_angle=pa, energy=energy, include_direct=False),
                      dtype=np.float64)


def _pad_to(h: np.ndarray, size: int) -> np.ndarray:
    d = (size - h.shape[-1]) // 2
    return np.pad(h, ((d, d), (d, d))) if d else h


def _glow_numpy(T: np.ndarray, q: np.ndarray, pa: float, energy: float) -> list[np.ndarray]:
    return [_glow_scalar(float(T[idx]), float(q[idx]), pa, energy) for idx in np.ndindex(T.shape)]


def _difference(up: list[np.ndarray], down: list[np.ndarray], step: np.ndarray,
                size: int) -> np.ndarray:
    """Central differences of the kernels on the common odd side ``size`` (cropped beyond).

    A difference kernel wider than ``size`` (a step that grew the truncation square) is
    cropped: the forward kernel is zero there, so the gradient cannot reach those pixels.
    """
    out = np.zeros((len(up), size, size))
    for i, (a, b) in enumerate(zip(up, down)):
        side = max(a.shape[-1], b.shape[-1], size)
        diff = (_pad_to(a, side) - _pad_to(b, side)) / step[i]
        d = (side - size) // 2
        out[i] = diff[d:d + size, d:d + size]
    return out


class GlowKernels(torch.autograd.Function):
    """Glow kernels of :func:`veil.apsf.kernel` at each ``(T, q)`` (``T > 0``), on one size.

    Returns ``(*T.shape, k, k)``: each sample's kernel zero-padded about the centre to the
    largest side ``k``. Backward: central differences of the same renders in ``log T`` and
    ``q`` (two extra renders per sample and parameter, cached), contracted with the
    incoming gradient.
    """

    @staticmethod
    def forward(ctx: Any, T: torch.Tensor, q: torch.Tensor, pa: float,
                energy: float) -> torch.Tensor:
        Tn, qn = _as_numpy(T), _as_numpy(q)
        kernels = _glow_numpy(Tn, qn, pa, energy)
        size = max((k.shape[-1] for k in kernels), default=1)
        stack = np.stack([_pad_to(k, size) for k in kernels]) if kernels else \
            np.zeros((0, 1, 1))
        ctx.save_for_backward(T, q)
        ctx.pa, ctx.energy, ctx.size = pa, energy, size
        return torch.as_tensor(stack.reshape(*Tn.shape, size, size), dtype=T.dtype,
                               device=T.device)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor
                 ) -> tuple[torch.Tensor | None, torch.Tensor | None, None, None]:
        T, q = ctx.saved_tensors
        Tn, qn = _as_numpy(T), _as_numpy(q)
        T_up, T_dn, q_up, q_dn = _steps(Tn, qn)
        g = _as_numpy(grad).reshape(-1, ctx.size, ctx.size)
        gT = gq = None
        if ctx.needs_input_grad[0]:
            dT = _difference(_glow_numpy(T_up, qn, ctx.pa, ctx.energy),
                             _glow_numpy(T_dn, qn, ctx.pa, ctx.energy),
                             (T_up - T_dn).reshape(-1), ctx.size)
            gT = torch.as_tensor((g * dT).sum(axis=(-2, -1)).reshape(Tn.shape),
                                 dtype=T.dtype, device=T.device)
        if ctx.needs_input_grad[1]:
            dq = _difference(_glow_numpy(Tn, q_up, ctx.pa, ctx.energy),
                             _glow_numpy(Tn, q_dn, ctx.pa, ctx.energy),
                             (q_up - q_dn).reshape(-1), ctx.size)
            gq = torch.as_tensor((g * dq).sum(axis=(-2, -1)).reshape(qn.shape),
                                 dtype=q.dtype, device=q.device)
        return gT, gq, None, None


def apsf_kernel(T: Any, q: Any, *, pixel_angle: float | None = None, energy: float = 0.995,
                include_direct: bool = False, size: int | None = None,
                device: Any = None, dtype: Any = None) -> torch.Tensor:
    """The calibrated APSF kernel of :func:`veil.apsf.kernel`, in torch, differentiable.

    The kernels are those of :func:`veil.apsf.kernel` (radial form, rendered on the host
    and cached), so they equal the NumPy ones to rounding — but ``T`` and ``q`` may be
    tensors that require gradients, of any shape. The derivatives in ``T`` and ``q`` are
    central differences of the same renders (step :data:`FD_STEP` in ``log T`` and ``q``).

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
                 include_direct: bool = False, S: torch.Tensor | None = None) -> torch.Tensor:
    """The kernels of :func:`apsf_kernel` for any ``T > 0`` (shape at the glow shape point).

    ``T <= 0`` (no scattering) gets the thinnest calibrated shape, with no derivative.
    ``S``: :func:`scattered` at ``(T, q)`` when the caller has it already (``include_direct``).
    """
    from .. import apsf

    (t_lo, _), _ = apsf.calibrated_range()
    safe = torch.where(T > 0, T, torch.full_like(T, t_lo))
    h = GlowKernels.apply(safe, q, float(pa), float(energy))
    if include_direct:
        if S is None:
            S = scattered(T, q)
        direct = torch.exp(-T)
        w = (direct / (direct + S))[..., None, None]
        c = h.shape[-1] // 2
        delta = torch.zeros(h.shape[-2:], dtype=h.dtype, device=h.device)
        delta[c, c] = 1.0
        h = (1.0 - w) * h + w * delta
    return h
