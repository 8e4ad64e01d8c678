"""APSF models rendered as convolution kernels on the pixel grid (SPEC §4): :func:`kernel`."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import special

from .._errors import VeilError
from .._validate import check_bool, check_choice, check_int, check_scalar
from ._common import (
    DEFAULT_PIXEL_ANGLE,
    GL_W,
    GL_X,
    GLOW_CONE,
    MAX_KERNEL_SIZE,
    THESIS_PIXEL_SCALE,
    check_nn_T,
    check_q,
    check_T,
)
from .calibrated import energy_weights, glow_parts, glow_profile
from .models import FORMS, nn_apsf, thesis_params

__all__ = ["KERNEL_MODELS", "kernel"]

#: The models :func:`kernel` renders (its ``model`` argument).
KERNEL_MODELS = ("calibrated", "ggd", "thesis", "nn")

def kernel(T: float, q: float, *, model: str = "calibrated",
           pixel_angle: float = DEFAULT_PIXEL_ANGLE, pixel_scale: float | None = None,
           form: str = "radial", energy: float = 0.995, include_direct: bool = False,
           max_size: int = MAX_KERNEL_SIZE, k: float = 0.5, cone: float = GLOW_CONE
           ) -> np.ndarray:
    """Render an APSF model as a 2-D convolution kernel on the pixel grid (SPEC §4).

    The kernel is integrated over each pixel's area (exactly for the separable GGD through the
    regularized incomplete gamma function; by supersampling near the cusp for radial
    profiles), truncated at the smallest odd square that holds ``energy`` of the model's
    energy, normalized to sum 1 and symmetrized exactly about both diagonals.

    Parameters
    ----------
    T, q : float
        Optical thickness (> 0; > 1 for ``"nn"``) and forward-scattering parameter in (0, 1).
    model : {"calibrated", "ggd", "thesis", "nn"}
        ``"calibrated"`` (:func:`calibrated_apsf`): exact single scattering plus two GGDs
        fitted to the photon simulation for the multiply scattered light (angle); any ``T > 0`` and
        ``q`` in (0, 1), the shape taken at :func:`glow_shape_point`. ``"ggd"``: the thesis
        rule ``p = kT``, ``σ = (1 − q)/q`` read in radians. ``"thesis"``: the same rule on the
        thesis's unit-less grid (``pixel_scale`` pixels per unit, default
        :data:`THESIS_PIXEL_SCALE`, the thesis's 101-sample grid over [−6, 6]). ``"nn"``: the
        Narasimhan–Nayar series (angle, radial only).
    pixel_angle : float
        Radians per pixel (equidistant projection); default :data:`DEFAULT_PIXEL_ANGLE`.
    pixel_scale : float, optional
        Pixels per unit of the model's coordinate (per radian for angle models, per grid unit
        for ``"thesis"``); when given it replaces ``pixel_angle`` (``pixel_angle = 1/scale``).
    form : {"radial", "separable"}
        Radial profile or the thesis's separable product (GGD models only; for
        ``"calibrated"`` the GGD parts are separable and the single scattering stays radial).
    energy : float
        Fraction of the model's energy the truncated kernel keeps, in (0, 1].
    include_direct : bool
        False: the glow (scattered light) only. True: the energy-conserving image-formation
        kernel ``w δ + (1 − w) h_glow`` with ``w = exp(−T)/(exp(−T) + scattered_fraction)``,
        the delta added to the centre pixel (energies of :func:`energy_weights`; the kernel
        tends to the identity as ``T → 0``).
    max_size : int
        Largest accepted side; default :data:`MAX_KERNEL_SIZE`.
    k : float
        Conversion constant of the thesis rule (``"ggd"``, ``"thesis"``).
    cone : float
        Angular models are limited to this half-angle (radians, default 40°, where they are
        calibrated and validated) — with a 1/θ-like cusp and heavy tails the glow has no
        natural end.

    Returns
    -------
    ndarray
        Odd-sized square float64 kernel summing to 1 (a fresh copy; results are cached).

    Raises
    ------
    VeilError
        Bad parameters (``T ≤ 0``, ``q`` outside (0, 1), ...), ``T ≤ 1`` for ``"nn"``, or a
        kernel side above ``max_size``.

    Warnings
    --------
    Physical glow is wide: at the default 1 mrad per pixel the 40° cone spans 1397 pixels, and
    the calibrated glow of all but strongly forward-scattering thin media needs most of it;
    convolve with an FFT. The ``"ggd"``,
    ``"thesis"`` and ``"nn"`` models are kept for comparison and are not physically accurate
    (``docs/apsf.md``).

    Examples
    --------
    >>> h = kernel(2.0, 0.9, pixel_angle=0.01)
    >>> h.shape[0] % 2 == 1, round(float(h.sum()), 12), bool(np.array_equal(h, h.T))
    (True, 1.0, True)
    """
    T = check_T(T)
    q = check_q(q)
    model = check_choice(model, "model", KERNEL_MODELS)
    form = check_choice(form, "form", FORMS)
    energy = check_scalar(energy, "energy", low=0.0, high=1.0, low_open=True)
    max_size = check_int(max_size, "max_size", minimum=1)
    include_direct = check_bool(include_direct, "include_direct")
    k = check_scalar(k, "k", low=0.0, low_open=True)
    cone = check_scalar(cone, "cone", low=0.0, high=math.pi / 2, low_open=True)
    if pixel_scale is not None:
        scale = check_scalar(pixel_scale, "pixel_scale", low=0.0, low_open=True)
    elif model == "thesis":
        scale = THESIS_PIXEL_SCALE
    else:
        scale = 1.0 / check_scalar(pixel_angle, "pixel_angle", low=0.0, low_open=True)
    if model == "nn":
        check_nn_T(T)
        if form != "radial":
            raise VeilError("model='nn' is a radial profile; use form='radial'")
    out = _kernel_cached(T, q, model, float(scale), form, float(energy), bool(include_direct),
                         int(max_size), float(k), float(cone))
    return out.copy()


@functools.lru_cache(maxsize=64)
def _kernel_cached(T: float, q: float, model: str, scale: float, form: str, energy: float,
                   include_direct: bool, max_size: int, k: float, cone: float) -> np.ndarray:
    pa = 1.0 / scale                               # model units per pixel
    if model == "calibrated":
        limit = cone / pa
        if form == "separable":
            g, single = glow_parts(T, q)
            h = (1.0 - g.f) * _radial_kernel(lambda r: single(r * pa), energy, limit, max_size,
                                             sin_factor=pa)
            for share, prm in ((1.0 - g.w, g.narrow), (g.w, g.wide)):
                part = _separable_kernel(prm.p, prm.A / pa, energy, limit, max_size)
                h = _add_centred(h, g.f * share * part)
            h = _symmetrize(h)
        else:
            prof = glow_profile(T, q)
            h = _radial_kernel(lambda r: prof(r * pa), energy, limit, max_size, sin_factor=pa)
    elif model in ("ggd", "thesis"):
        prm = thesis_params(T, q, k=k)
        limit = math.inf if model == "thesis" else cone / pa      # in pixels
        if form == "separable":
            h = _separable_kernel(prm.p, prm.A / pa, energy, limit, max_size)
        else:
            A_px = prm.A / pa
            p = prm.p
            solid = model != "thesis"
            h = _radial_kernel(lambda r: np.exp(-((r / A_px) ** p)), energy, limit, max_size,
                               sin_factor=pa if solid else 0.0, ggd=(p, A_px))
    else:
        # The series is smooth in θ: tabulate it once (steps of ≤ 0.1 px) and interpolate,
        # instead of summing tens of Legendre terms at every sample.
        r_tab = np.linspace(0.0, cone / pa, max(2, int(10 * cone / pa)) + 1)
        v_tab = nn_apsf(r_tab * pa, T, q)
        h = _radial_kernel(lambda r: np.interp(r, r_tab, v_tab), energy, cone / pa, max_size,
                           sin_factor=pa)
    if include_direct:
        direct, scat = energy_weights(T, q)
        w = direct / (direct + scat)
        h = (1.0 - w) * h
        c0 = h.shape[0] // 2
        h[c0, c0] += w
        h = _symmetrize(h)
    h.setflags(write=False)
    return h


def _add_centred(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum of two odd square kernels, the smaller one zero-padded about the centre."""
    if a.shape[0] < b.shape[0]:
        a, b = b, a
    out = a.copy()
    d = (a.shape[0] - b.shape[0]) // 2
    out[d:d + b.shape[0], d:d + b.shape[0]] += b
    return out


def _symmetrize(h: np.ndarray) -> np.ndarray:
    # (h + hᵀ)/2 is exactly symmetric; adding its 180° rotation then makes it exactly
    # anti-diagonal- and centro-symmetric as well (IEEE addition is commutative).
    h = 0.5 * (h + h.T)
    h = 0.5 * (h + h[::-1, ::-1])
    return h / h.sum()


def _size_check(R: int, max_size: int, what: str) -> None:
    size = 2 * R + 1
    if size > max_size:
        raise VeilError(f"the {what} kernel would be {size}×{size} pixels, more than "
                        f"max_size={max_size}; use a larger pixel_angle (or smaller "
                        "pixel_scale), a lower energy, a smaller cone, or raise max_size")


def _separable_kernel(p: float, A_px: float, energy: float, limit: float, max_size: int
                      ) -> np.ndarray:
    """Exact pixel integrals of the separable GGD through the incomplete gamma function."""
    def cdf0(x: Any) -> np.ndarray:   # P(|X| < x) for x ≥ 0
        return special.gammainc(1.0 / p, (np.asarray(x) / A_px) ** p)

    tot1 = float(cdf0(limit)) if math.isfinite(limit) else 1.0
    # Square energy (F(R+.5) − F(−R−.5))² ≥ energy · tot1².
    target = math.sqrt(energy) * tot1
    if target >= 1.0:
        half = limit
    else:
        half = A_px * float(special.gammaincinv(1.0 / p, target)) ** (1.0 / p)
    half = min(half, limit)
    R = max(0, math.ceil(half - 0.5 - 1e-9))
    _size_check(R, max_size, "separable")
    e = np.minimum(np.arange(R + 1) + 0.5, limit)
    c = cdf0(e)
    f_pos = np.diff(np.concatenate([[0.0], c]))
    f_pos[0] = c[0]                      # centre pixel: both halves (|x| < 0.5)
    f = np.concatenate([f_pos[:0:-1] / 2.0, [f_pos[0]], f_pos[1:] / 2.0])
    f = 0.5 * (f + f[::-1])
    return _symmetrize(np.outer(f, f))


def _radial_kernel(fun: Callable[[np.ndarray], np.ndarray], energy: float, limit: float,
                   max_size: int, *, sin_factor: float = 0.0,
                   ggd: tuple[float, float] | None = None) -> np.ndarray:
    """Pixel-integrated kernel of a radial profile ``fun(ρ)`` (ρ in pixels) up to ``limit``.

    ``sin_factor`` (radians per pixel) multiplies by ``sin θ / θ`` — the solid angle of an
    equidistant projection. The enclosed energy comes from a 1-D quadrature (exact gammainc
    for a plain GGD without cone).
    """
    def prof(r: np.ndarray) -> np.ndarray:
        v = fun(r)
        if sin_factor:
            v = v * np.sinc(r * sin_factor / np.pi)
        if math.isfinite(limit):
            v = np.where(r <= limit, v, 0.0)
        return v

    if ggd is not None and not math.isfinite(limit):
        p, A = ggd
        rho = A * float(special.gammaincinv(2.0 / p, energy)) ** (1.0 / p) if energy < 1 else \
            math.inf
    else:
        top = limit if math.isfinite(limit) else 1e6
        edges = np.concatenate([[0.0], np.geomspace(top * 1e-7, top, 1500)])
        lo, hi = edges[:-1, None], edges[1:, None]
        t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * GL_X
        cum = np.cumsum(0.5 * (hi[:, 0] - lo[:, 0]) * ((prof(t) * 2 * np.pi * t) @ GL_W))
        rho = float(np.interp(energy * cum[-1], np.concatenate([[0.0], cum]), edges))
    if not math.isfinite(rho):
        raise VeilError("energy=1 with an unbounded profile has no finite kernel; "
                        "use energy < 1")
    R = max(0, math.ceil(min(rho, limit) - 0.5 - 1e-9))
    _size_check(R, max_size, "radial")
    # Quadrant (i, j ≥ 0) by pixel-centre sampling, then supersample the pixels near the cusp.
    ax = np.arange(R + 1, dtype=np.float64)
    quad = prof(np.sqrt(ax[:, None] ** 2 + ax[None, :] ** 2))
    ns = min(R + 1, 6)                               # supersampled zone, pixels
    n_sub = 16
    sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    cx = ax[:ns, None] + sub[None, :]                # (ns, n_sub)
    X = cx[:, None, :, None]
    Y = cx[None, :, None, :]
    quad[:ns, :ns] = prof(np.sqrt(X ** 2 + Y ** 2)).mean(axis=(2, 3))
    # Centre pixel: a finer grid (the cusp), by symmetry one quarter of it.
    n_c = 64
    s = (np.arange(n_c) + 0.5) / (2 * n_c)
    quad[0, 0] = prof(np.sqrt(s[:, None] ** 2 + s[None, :] ** 2)).mean()
    full = np.empty((2 * R + 1, 2 * R + 1))
    full[R:, R:] = quad
    full[R:, :R] = quad[:, :0:-1]
    full[:R, :] = full[:R:-1, :] if R else full[:0, :]
    if not np.any(full > 0):
        full[R, R] = 1.0
    return _symmetrize(full)
