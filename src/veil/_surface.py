"""How much of the medium's light a scene surface shadows (SPEC §5): the weights of the glow.

A private leaf (NumPy and SciPy only; the arithmetic also runs on torch tensors through
``xp``): :func:`veil.simulate.medium`, the augment and torch renderers and the informed
restoration all take their glow weights from here (docs/media.md describes the model).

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

Measured against the Mitsuba 3 references (``docs/fidelity.md``, nothing fitted): the veil
before the black ground is 0.13–0.21 of Koschmieder's where the renders give 0.13–0.17
(conservative media; row by row 0.8–1.9× the render's, too high at steep incidence, where
multiple scattering of the shadow is ignored; 0.30–0.43 against 0.18–0.26 in the absorbing
smog and coastal water); the object light reaching the camera is within 2 % of the
renders' on every scene but lamps (points, not surfaces). Weak: surfaces are planes (a
finite object's medium is lit round its edges), and at μ = 0 exactly the shadow never fades.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["MU_NODES", "CoarseWeights", "coarse_incidence", "glow_terms", "incidence_cosine",
           "interpolate", "mu_position", "surface_weights", "weight_tables"]

#: Incidence cosines at which the weights are tabulated per depth layer (the renderers
#: interpolate linearly between them): uniform in √μ, finer near grazing incidence, where
#: the weights change fastest (at μ = 0 the ray runs in the surface's plane and the shadow
#: never fades).
MU_NODES: np.ndarray = np.linspace(0.0, 1.0, 11) ** 2
_N_THETA, _N_PHI = 24, 36


@functools.lru_cache(maxsize=64)
def _hemisphere(mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes of the hit hemisphere: cos θ' (J,), their weights (J,) and cos γ (J, Φ)."""
    c, wc = np.polynomial.legendre.leggauss(_N_THETA)
    c, wc = 0.5 * (c + 1.0), 0.5 * wc  # cos θ' on (0, 1)
    phi = (np.arange(_N_PHI) + 0.5) * (np.pi / _N_PHI)  # (0, π), symmetric in φ
    s = np.sqrt(1.0 - c * c)
    cos_gamma = (s[:, None] * np.cos(phi)[None, :] * np.sqrt(max(1.0 - mu * mu, 0.0))
                 + c[:, None] * mu)
    return c, wc * (2.0 * np.pi / _N_PHI), cos_gamma


def _phase_weights(q: Any, mu: float, xp: Any) -> Any:
    # the δ-scaled HG phase p*(cos γ), g* = q / (1 + q), summed over φ: (..., J)
    _, wc, cos_gamma = _hemisphere(mu)
    g = q / (1.0 + q)
    if xp is np:
        g = np.asarray(g, np.float64)[..., None, None]
        cg, wcj = cos_gamma, wc
    else:
        g = g[..., None, None]
        cg = xp.as_tensor(cos_gamma, dtype=g.dtype, device=g.device)
        wcj = xp.as_tensor(wc, dtype=g.dtype, device=g.device)
    p = (1.0 - g * g) / (4.0 * np.pi * (1.0 + g * g - 2.0 * g * cg) ** 1.5)
    return p.sum(-1) * wcj


@functools.lru_cache(maxsize=256)
def _direction_weights(q: float, mu: float) -> np.ndarray:
    """``∫ p* dφ d cos θ'`` per θ' node (J,), for a float q (cached)."""
    return _phase_weights(np.float64(q), mu, np)


def _q_integral(Ts: Any, q: Any, mu: float, xp: Any) -> Any:
    # Q(T*) = Σ_j w_j (e^{−a_j T*} − e^{−T*}) / (1 − a_j), a_j = μ / cos θ'_j
    mu = round(float(mu), 9)
    c = _hemisphere(mu)[0]
    if isinstance(q, float):
        w = _direction_weights(round(q, 9), mu)
    else:
        w = _phase_weights(q, mu, xp)  # (..., J), broadcasting with Ts
    out = xp.zeros_like(Ts)
    e = xp.exp(-Ts)
    for j, aj in enumerate((mu / c).tolist()):
        wj = w[..., j]
        if abs(1.0 - aj) < 1e-6:
            out = out + wj * Ts * e
        else:
            out = out + wj * (xp.exp(-aj * Ts) - e) / (1.0 - aj)
    return out


def surface_weights(T: Any, q: Any, mu: float, albedo: Any = 1.0, xp: Any = np
                    ) -> tuple[Any, Any]:
    """``(S_o, S_d)``: the object's scattered light and the veil it withholds (module doc).

    ``T`` an array (or tensor, with ``xp=torch``) of optical thicknesses ≥ 0, ``mu`` a
    float, ``q`` and ``albedo`` floats or arrays / tensors broadcasting with ``T``. Both weights
    are 0 at ``T = 0`` and tend to 0 as ``T → ∞``.
    """
    if isinstance(q, (int, np.floating)):
        q = float(q)
    f = q * q
    Ts = (1.0 - albedo * f) * T
    w_star = albedo * (1.0 - f) / (1.0 - albedo * f)
    Q = _q_integral(Ts, q, mu, xp)
    base = xp.exp(-Ts) - xp.exp(-T)
    return base + w_star * Q, base + Q


def weight_tables(T_nodes: np.ndarray, q: float, albedo: np.ndarray,
                  limit: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """``(S_o, S_d)`` at :data:`MU_NODES` for every layer and channel: (M, K, C) float32.

    ``T_nodes`` (K, C) the layers' optical thicknesses, ``albedo`` (C,); ``limit`` caps both
    weights at ``limit · e^{−T}`` (Medium.glow_limit). 0 where ``T ≤ 1e-9``.
    """
    T = np.where(np.isfinite(T_nodes), np.maximum(T_nodes, 0.0), 0.0)
    tab_o = np.empty((len(MU_NODES), *T.shape))
    tab_d = np.empty_like(tab_o)
    alb = np.asarray(albedo, np.float64)[None, :]
    for m, mu_m in enumerate(MU_NODES.tolist()):
        tab_o[m], tab_d[m] = surface_weights(T, q, mu_m, alb)
    if np.isfinite(limit):
        cap = limit * np.exp(-T)
        tab_o, tab_d = np.minimum(tab_o, cap), np.minimum(tab_d, cap)
    tab_o[:, T <= 1e-9] = 0.0
    tab_d[:, T <= 1e-9] = 0.0
    return tab_o.astype(np.float32), tab_d.astype(np.float32)


def mu_position(mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index ``i0`` and fraction ``a`` (float32) of each μ between :data:`MU_NODES`."""
    m = np.clip(np.asarray(mu, np.float64), 0.0, 1.0)
    i0 = np.minimum((np.sqrt(m) * (len(MU_NODES) - 1)).astype(np.int64), len(MU_NODES) - 2)
    lo, hi = MU_NODES[i0], MU_NODES[i0 + 1]
    return i0.astype(np.uint8), ((m - lo) / (hi - lo)).astype(np.float32)


def interpolate(tab: np.ndarray, i0: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(K, H, W) float32 map of one channel's table ``tab`` (M, K) at positions (i0, a)."""
    lo = tab[i0].transpose(2, 0, 1)  # (K, H, W)
    hi = tab[i0 + 1].transpose(2, 0, 1)
    hi -= lo
    hi *= a
    hi += lo
    return hi


class CoarseWeights:
    """The surface weights of a layered glow on its coarse grid (one home for every renderer).

    ``wbar`` (K, H, W) the block means of the layer weights, ``nodes`` (K,) their distances,
    ``T_nodes`` (K, C) their optical thicknesses; the incidence comes from the coarse
    distance ``Σ_k ℓ_k W̄_k / Σ_k W̄_k`` (the hat weights reproduce ℓ) through the pinhole
    ``focal`` / ``centre`` (image pixels, ``step`` per grid pixel); ``flat=True`` (a scalar
    distance: a sphere about the camera) is seen head-on.
    """

    def __init__(self, wbar: np.ndarray, nodes: np.ndarray, T_nodes: np.ndarray, q: float,
                 albedo: np.ndarray, limit: float, focal: tuple[float, float],
                 centre: tuple[float, float], step: int, flat: bool = False) -> None:
        self.wbar = wbar
        mu = coarse_incidence(wbar, nodes, focal, centre, step, flat)
        self._tabs = weight_tables(np.asarray(T_nodes, np.float64), float(q),
                                   np.asarray(albedo, np.float64), limit)
        self._pos = mu_position(mu)
        # channels with the same tables (grey media) share one map, built once
        C = self._tabs[0].shape[2]
        self._same = [next(j for j in range(C) if np.array_equal(self._tabs[0][:, :, j],
                                                                 self._tabs[0][:, :, c])
                           and np.array_equal(self._tabs[1][:, :, j], self._tabs[1][:, :, c]))
                      for c in range(C)]
        self._maps: dict[tuple[int, int], np.ndarray] = {}

    def weights(self, c: int, which: int) -> np.ndarray:
        """Channel ``c``: ``which`` 0 → S_o, 1 → S_d; (K, H, W) float32, read-only (cached)."""
        key = (self._same[c], which)
        if key not in self._maps:
            m = interpolate(self._tabs[which][:, :, key[0]], *self._pos)
            m.setflags(write=False)
            self._maps[key] = m
        return self._maps[key]

    def layer_means(self) -> np.ndarray:
        """Mean S_o per layer and channel: (K, C)."""
        C = self._tabs[0].shape[2]
        return np.stack([self.weights(c, 0).mean(axis=(1, 2)) for c in range(C)], axis=1)

    def spread(self, eig: Any, keys: Any = None) -> np.ndarray:
        """``D = Σ_y h_y S_d(y)``, (H, W, C) float32: the spread of the veil weight
        (``eig(c)`` the kernels' unit DCT eigenvalues (K, H, W)).

        ``keys[c]``: channels with equal keys have the same kernels (grey media), computed
        once.
        """
        from scipy import fft as sfft

        C = self._tabs[0].shape[2]
        spread = np.empty((*self.wbar.shape[1:], C), np.float32)
        done: dict[Any, int] = {}
        for c in range(C):
            key = (self._same[c], None if keys is None else keys[c])
            if keys is not None and key in done:
                spread[..., c] = spread[..., done[key]]
                continue
            done[key] = c
            sd = self.weights(c, 1) * self.wbar
            spec = sfft.dctn(sd, type=2, axes=(1, 2), norm="ortho", workers=-1)
            spread[..., c] = np.einsum("kij,kij->ij", spec, eig(c))
        return sfft.idctn(spread, type=2, axes=(0, 1), norm="ortho", workers=-1)


#: Spread veil weight ``D`` below which a grid pixel has no surface to normalize by (its
#: surface glow is 0).
D_FLOOR = 1e-7


def glow_terms(N: Any, D: Any, ambient: Any = None, xp: Any = np) -> tuple[Any, Any]:
    """``(N / D − L, N − L D)`` on the coarse grid: the glow a surface pixel gets per unit of
    its own ``S_d`` and the one a sky pixel gets (``N`` None: 0, ``ambient`` None: 0).

    NumPy: float32 arrays. ``xp=torch``: tensors (``ambient`` broadcasting with them), for the
    differentiable renderer.
    """
    if xp is not np:
        R = xp.where(D > D_FLOOR, N / xp.clamp(D, min=D_FLOOR), xp.zeros_like(N)) - ambient
        return R, N - ambient * D
    R = np.zeros(D.shape, np.float32)
    sky = np.zeros_like(R)
    if N is not None:
        np.divide(N, D, out=R, where=D > np.float32(D_FLOOR))
        sky += N
    if ambient is not None:
        amb = np.asarray(ambient, np.float32)
        R -= amb
        sky -= amb * D
    return R, sky


def coarse_incidence(wbar: np.ndarray, nodes: np.ndarray, focal: tuple[float, float],
                     centre: tuple[float, float], step: int, flat: bool = False) -> np.ndarray:
    """Incidence cosine per grid pixel from the layers' block weights ``wbar`` (K, H, W).

    The coarse distance is ``Σ_k ℓ_k W̄_k / Σ_k W̄_k`` (the hat weights reproduce ℓ; no
    weight: sky), then :func:`incidence_cosine`; ``flat``: every surface head-on (1).
    """
    if flat:
        return np.ones(wbar.shape[1:])
    wb = np.asarray(wbar, np.float64)
    tot = wb.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ell = np.where(tot > 1e-6, np.einsum("k,kij->ij", np.asarray(nodes, np.float64), wb)
                       / tot, np.inf)
    return incidence_cosine(ell, focal, centre, step=step)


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
    finite = np.isfinite(ell)
    if h < 2 or w < 2 or not finite.any():
        return np.ones((h, w))
    fx, fy = focal
    cx, cy = centre
    u = ((np.arange(w) * step + (step - 1) / 2.0 - cx) / fx).astype(np.float32)
    v = ((np.arange(h) * step + (step - 1) / 2.0 - cy) / fy).astype(np.float32)
    inv = 1.0 / np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)
    d = np.stack(np.broadcast_arrays(u[None, :] * inv, v[:, None] * inv, inv), -1)
    le = np.where(finite, ell, np.nan).astype(np.float32)
    P = le[..., None] * d  # back-projected points (NaN: sky)

    def tangent(axis: int) -> np.ndarray:
        # the central difference; at a depth edge the one-sided difference towards the
        # closer neighbour
        n = P.shape[axis]

        def sl(start: int, stop: int, nd: int = 3) -> tuple[slice, ...]:
            idx = [slice(None)] * nd
            idx[axis] = slice(start, stop)
            return tuple(idx)

        diff = P[sl(1, n)] - P[sl(0, n - 1)]  # (n-1) differences along the axis
        jump = np.abs(np.diff(le, axis=axis))
        jump[np.isnan(jump)] = np.inf
        fwd = np.empty_like(P)
        bwd = np.empty_like(P)
        fwd[sl(0, n - 1)] = diff
        fwd[sl(n - 1, n)] = diff[sl(n - 2, n - 1)]
        bwd[sl(1, n)] = diff
        bwd[sl(0, 1)] = diff[sl(0, 1)]
        jf = np.full(le.shape, np.inf, np.float32)
        jb = np.full(le.shape, np.inf, np.float32)
        jf[sl(0, n - 1, 2)] = jump
        jb[sl(1, n, 2)] = jump
        # blend continuously (no switch that a rounding could flip): central where the two
        # jumps are alike, one-sided from a jump twice the other's on
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.log2(np.maximum(jb, 1e-30) / np.maximum(jf, 1e-30))
        ratio = np.nan_to_num(ratio, nan=0.0, posinf=1.0, neginf=-1.0)
        w_f = np.clip(ratio, 0.0, 1.0)[..., None]  # forward jump smaller: lean forward
        w_b = np.clip(-ratio, 0.0, 1.0)[..., None]
        fwd = np.nan_to_num(fwd)  # a sky neighbour (NaN) gets weight 0: no 0 · NaN
        bwd = np.nan_to_num(bwd)
        t = 0.5 * (fwd + bwd) * (1.0 - w_f - w_b) + fwd * w_f + bwd * w_b
        return t

    n = np.cross(tangent(1), tangent(0))
    norm = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.abs(np.einsum("ijk,ijk->ij", n, d)) / norm
    return np.where(np.isfinite(mu), np.clip(mu, 0.0, 1.0), 1.0)
