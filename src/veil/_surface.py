"""How much of the medium's light a scene surface shadows (SPEC §5): the weights of the glow.

A private leaf (NumPy only; the arithmetic also runs on torch tensors through ``xp``). The
public face is :func:`veil.media.surface_weights`; :func:`veil.simulate.medium`, the augment
and torch renderers and the informed restoration all take their glow weights from here.

The model, for a camera ray that ends on a surface at optical thickness ``T = β ℓ`` seen at
incidence cosine ``μ`` (``|n · v|``), Henyey–Greenstein ``q`` and single-scattering albedo
``ω``:

1. **Similarity (δ-Eddington) scaling** (Joseph, Wiscombe & Weinman 1976): the forward peak
   ``f = q²`` of the phase function is treated as unscattered, so the surface's light and its
   shadow travel with ``T* = (1 − ω f) T`` and scatter with ``ω* = ω (1 − f) / (1 − ω f)``
   and the asymmetry ``g* = q / (1 + q)``.
2. **Single scattering of the surface's deficit**: a point at optical distance ``u`` in
   front of the surface receives, from each direction that meets the surface (plane of
   normal n, at distance ``u μ / cos θ'`` along a direction at ``θ'`` from n), the surface's
   radiance instead of the horizon radiance, attenuated by ``e^{−u μ / cos θ'}``. Its share
   of the light scattered towards the camera is ``H(u) = ∫_{n·ω > 0} p*(ω · v') e^{−u μ /
   cos θ'} dω``; integrated along the ray, ``Q = ∫_0^{T*} e^{−(T* − u)} H(u) du``, in closed
   form over the quadrature nodes of the hemisphere.

The camera then sees ``I = ι (t J + S_o h * J) + L∞ (1 − t) − S_d h * L∞`` with the direct
transmission ``t = e^{−T}``, the object's scattered light ``S_o = e^{−T*} − t + ω* Q`` and
the veil the surface withholds ``S_d = e^{−T*} − t + Q``: for ``ω = 1`` both are the same,
so a scene as bright as the horizon stays the horizon (a dark surface shadows the medium in
front of it: the veil before it is ``L∞ (1 − e^{−T*} − Q)``, below Koschmieder's ``L∞ (1 − t)``).

Measured (``docs/fidelity.md``) against the black-ground path radiance of the Mitsuba 3
references: within 0.8–1.9× of the render's veil ratio over μ = 0.05–0.55 and T = 0.06–3.7
(too high at steep incidence, where multiple scattering of the shadow is ignored).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["MU_NODES", "incidence_cosine", "surface_weights", "weight_maps"]

#: Incidence cosines at which the weights are tabulated per depth layer (the renderers
#: interpolate linearly in μ between them).
MU_NODES: np.ndarray = np.linspace(0.0, 1.0, 11)
_N_THETA, _N_PHI = 24, 36


@functools.lru_cache(maxsize=256)
def _direction_weights(q: float, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature of the hit hemisphere: (weights ∫ p* dφ d cosθ', cos θ') per θ' node."""
    g = q / (1.0 + q)
    c, wc = np.polynomial.legendre.leggauss(_N_THETA)
    c, wc = 0.5 * (c + 1.0), 0.5 * wc  # cos θ' on (0, 1)
    phi = (np.arange(_N_PHI) + 0.5) * (np.pi / _N_PHI)  # (0, π), symmetric in φ
    s = np.sqrt(1.0 - c * c)
    cos_gamma = (s[:, None] * np.cos(phi)[None, :] * np.sqrt(max(1.0 - mu * mu, 0.0))
                 + c[:, None] * mu)
    p = (1.0 - g * g) / (4.0 * np.pi * (1.0 + g * g - 2.0 * g * cos_gamma) ** 1.5)
    w = p.sum(1) * (2.0 * np.pi / _N_PHI) * wc
    return w, c


def _q_integral(Ts: Any, q: float, mu: float, xp: Any) -> Any:
    # Q(T*) = Σ_j w_j (e^{−a_j T*} − e^{−T*}) / (1 − a_j), a_j = μ / cos θ'_j
    w, c = _direction_weights(round(float(q), 9), round(float(mu), 9))
    a = mu / c
    out = xp.zeros_like(Ts)
    e = xp.exp(-Ts)
    for wj, aj in zip(w.tolist(), a.tolist()):
        if abs(1.0 - aj) < 1e-6:
            out = out + wj * Ts * e
        else:
            out = out + wj * (xp.exp(-aj * Ts) - e) / (1.0 - aj)
    return out


def surface_weights(T: Any, q: float, mu: float, albedo: Any = 1.0, xp: Any = np
                    ) -> tuple[Any, Any]:
    """``(S_o, S_d)``: the object's scattered light and the veil it withholds (module doc).

    ``T`` an array (or tensor, with ``xp=torch``) of optical thicknesses ≥ 0, ``q`` and
    ``mu`` floats, ``albedo`` a float or an array broadcasting with ``T``. Both weights are
    0 at ``T = 0`` and tend to 0 as ``T → ∞``.
    """
    f = q * q
    Ts = (1.0 - albedo * f) * T
    w_star = albedo * (1.0 - f) / (1.0 - albedo * f)
    Q = _q_integral(Ts, q, mu, xp)
    base = xp.exp(-Ts) - xp.exp(-T)
    return base + w_star * Q, base + Q


def weight_maps(T_nodes: np.ndarray, q: float, mu: np.ndarray, albedo: np.ndarray,
                limit: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """``(S_o, S_d)`` per layer, channel and grid pixel: (K, C, H, W) float32.

    ``T_nodes`` (K, C) the layers' optical thicknesses, ``mu`` (H, W) the incidence cosine
    of each grid pixel, ``albedo`` (C,). Tabulated at :data:`MU_NODES` and interpolated
    linearly in μ; ``limit`` caps both weights at ``limit · e^{−T}`` (Medium.glow_limit).
    """
    K, C = T_nodes.shape
    T = np.where(np.isfinite(T_nodes), np.maximum(T_nodes, 0.0), 0.0)
    tab_o = np.empty((len(MU_NODES), K, C))
    tab_d = np.empty_like(tab_o)
    for m, mu_m in enumerate(MU_NODES.tolist()):
        tab_o[m], tab_d[m] = surface_weights(T, q, mu_m, np.asarray(albedo)[None, :])
    if np.isfinite(limit):
        cap = limit * np.exp(-T)
        tab_o, tab_d = np.minimum(tab_o, cap), np.minimum(tab_d, cap)
    tab_o[:, T <= 1e-9] = 0.0
    tab_d[:, T <= 1e-9] = 0.0
    pos = np.clip(np.asarray(mu, np.float64), 0.0, 1.0) * (len(MU_NODES) - 1)
    i0 = np.minimum(pos.astype(np.int64), len(MU_NODES) - 2)
    a = (pos - i0).astype(np.float32)[None, None]
    out = []
    for tab in (tab_o.astype(np.float32), tab_d.astype(np.float32)):
        lo = np.moveaxis(tab[i0], (0, 1), (-2, -1))  # (K, C, H, W)
        hi = np.moveaxis(tab[i0 + 1], (0, 1), (-2, -1))
        out.append(lo + a * (hi - lo))
    return out[0], out[1]


def incidence_cosine(ell: np.ndarray, focal: tuple[float, float],
                     centre: tuple[float, float], step: int = 1) -> np.ndarray:
    """``|n · v|`` per pixel from a map of distances along the ray (inf: sky → 1).

    The points ``ℓ · v(u, v)`` are back-projected through a pinhole (``focal`` (fx, fy) and
    ``centre`` (cx, cy) in pixels of the grid, ``step`` image pixels per grid pixel); the
    normal is the cross product of the tangents, each the one-sided difference towards the
    neighbour of closer distance (so a depth edge does not tilt the surface on either side).
    """
    ell = np.asarray(ell, np.float64)
    h, w = ell.shape
    fx, fy = focal
    cx, cy = centre
    u = (np.arange(w) * step + (step - 1) / 2.0 - cx) / fx
    v = (np.arange(h) * step + (step - 1) / 2.0 - cy) / fy
    d = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((h, w))), -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    finite = np.isfinite(ell)
    if h < 2 or w < 2 or not finite.any():
        return np.ones((h, w))
    P = np.where(finite[..., None], ell[..., None], np.nan) * d

    def tangent(axis: int) -> np.ndarray:
        fwd = np.diff(P, axis=axis)
        pad = [(0, 0)] * 3
        pad[axis] = (0, 1)
        f_ = np.pad(fwd, pad, constant_values=np.nan)
        pad[axis] = (1, 0)
        b_ = np.pad(fwd, pad, constant_values=np.nan)
        le = np.where(finite, ell, np.nan)
        dl_f = np.abs(np.diff(le, axis=axis))
        pad2 = [(0, 0)] * 2
        pad2[axis] = (0, 1)
        df = np.pad(dl_f, pad2, constant_values=np.inf)
        pad2[axis] = (1, 0)
        db = np.pad(dl_f, pad2, constant_values=np.inf)
        df = np.where(np.isnan(df), np.inf, df)
        db = np.where(np.isnan(db), np.inf, db)
        return np.where((df <= db)[..., None], f_, b_)

    n = np.cross(tangent(1), tangent(0))
    norm = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.abs(np.sum(n * d, axis=-1)) / norm
    return np.where(np.isfinite(mu), np.clip(mu, 0.0, 1.0), 1.0)
