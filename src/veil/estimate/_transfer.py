"""DCT eigenvalues of the calibrated image-formation kernel from its radial profile (private).

The kernel of :func:`veil.simulate.weather_kernel` (``model="calibrated"``, ``form="radial"``)
is ``w δ + (1 − w) g`` with ``g`` the pixel-area integral of the radial glow profile, truncated
to the square that holds ``energy`` of it (and to the cone) and normalized to sum 1. Its DCT
eigenvalue at ``(k, l)`` is ``Σ h[m, n] cos(π k m / H) cos(π l n / W)``: up to the lattice
(pixel integration, the square's corners), the two-dimensional Fourier transform of a radial
function, i.e. its Hankel transform ``Λ(ν) = 2π ∫ g(r) J0(2π ν r) r dr`` at the radial frequency
``ν = hypot(k / 2H, l / 2W)`` (cycles per pixel). One profile evaluation and two small
matrix-vector products per (T, q) replace a 2-D render and its eigenvalues;
``tests/estimate`` checks the result against the rendered kernels' exact eigenvalues.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import special

from .. import apsf

#: The profile is split smoothly (raised-cosine ramps between these radii, pixels) into a
#: near part (the cusp), transformed at every frequency, and smoother parts transformed only
#: up to the frequencies where their transforms have faded (below 5e-5; tapered to zero
#: over the last quarter of the band): (ramp start, ramp end, panel width px, nodes per panel,
#: highest frequency in cycles per pixel) for each part beyond the first.
_LEVELS = ((32.0, 64.0, 2.5, 4, 0.2),)
#: Intervals of the lazily evaluated scattered-fraction table along log T and along q.
_TABLE_STEPS = 20


def _panels(lo: float, hi: float, width: float, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [lo, hi]: geometric panels from 0 (the cusp),
    then panels ``width`` pixels wide."""
    if lo == 0.0:
        inner = np.concatenate([[0.0], np.geomspace(1e-4, 1.0, 14)])
        edges = np.concatenate([inner[inner < hi], np.arange(1.0 + width, hi, width)])
    else:
        edges = np.arange(lo, hi, width)
    edges = np.unique(np.append(edges[edges < hi], hi))
    x, w = np.polynomial.legendre.leggauss(nodes)
    a, b = edges[:-1, None], edges[1:, None]
    return (0.5 * (b + a) + 0.5 * (b - a) * x).ravel(), (0.5 * (b - a) * w).ravel()


class ScatteredTable:
    """``log S(T, q)`` (:func:`veil.apsf.energy_weights`' scattered fraction), evaluated
    lazily on a fine grid (:data:`_TABLE_STEPS` intervals per axis) and interpolated by Catmull–Rom
    splines in ``(log T, q)`` (C¹, so finite-difference Jacobians stay smooth).

    Each exact value costs a few milliseconds (spline and cone interpolation); a fit asks
    for hundreds of nearby ones.
    """

    def __init__(self) -> None:
        (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
        self.x0, self.q0 = math.log(t_lo), q_lo
        self.nx = self.nq = _TABLE_STEPS
        self.dx = (math.log(t_hi) - self.x0) / self.nx
        self.dq = (q_hi - q_lo) / self.nq
        self.values: dict[tuple[int, int], float] = {}

    def _node(self, i: int, j: int) -> float:
        # Outside the grid: linear extrapolation from the two nodes inside.
        if i < 0:
            return 2.0 * self._node(0, j) - self._node(1, j)
        if i > self.nx:
            return 2.0 * self._node(self.nx, j) - self._node(self.nx - 1, j)
        if j < 0:
            return 2.0 * self._node(i, 0) - self._node(i, 1)
        if j > self.nq:
            return 2.0 * self._node(i, self.nq) - self._node(i, self.nq - 1)
        hit = self.values.get((i, j))
        if hit is None:
            T = math.exp(self.x0 + i * self.dx)
            q = self.q0 + j * self.dq
            hit = self.values[(i, j)] = math.log(max(apsf.energy_weights(T, q)[1], 1e-300))
        return hit

    def __call__(self, T: float, q: float) -> float:
        u = (math.log(T) - self.x0) / self.dx
        v = (q - self.q0) / self.dq
        i = min(max(math.floor(u), 0), self.nx - 1)
        j = min(max(math.floor(v), 0), self.nq - 1)
        wu, wv = _catmull_rom(u - i), _catmull_rom(v - j)
        total = 0.0
        for a in range(4):
            row = sum(wv[b] * self._node(i - 1 + a, j - 1 + b) for b in range(4))
            total += wu[a] * row
        return math.exp(total)


def _raised_cosine(x: np.ndarray) -> np.ndarray:
    """0 below x = 0, 1 above x = 1, a half cosine between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _catmull_rom(t: float) -> tuple[float, float, float, float]:
    t2, t3 = t * t, t * t * t
    return (0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2),
            0.5 * (-3 * t3 + 4 * t2 + t), 0.5 * (t3 - t2))


class RadialTransfer:
    """``λ(ν)`` of the calibrated image-formation kernel at fixed radial frequencies.

    Parameters
    ----------
    nu : (n,) ndarray
        Radial DCT frequencies, cycles per pixel (``hypot(k / 2H, l / 2W)``).
    pixel_angle : float
        Radians per pixel.
    energy : float
        Energy fraction the rendered kernel keeps (its truncation square).
    scattered : callable, optional
        ``(T, q) -> S``, the scattered fraction; default :class:`ScatteredTable`.
    """

    def __init__(self, nu: np.ndarray, pixel_angle: float, *, energy: float = 0.995,
                 scattered: Callable[[float, float], float] | None = None) -> None:
        self.nu = np.asarray(nu, dtype=np.float64)
        self.pixel_angle = float(pixel_angle)
        self.energy = float(energy)
        self.scattered = ScatteredTable() if scattered is None else scattered
        self.limit = apsf.GLOW_CONE / self.pixel_angle  # the cone's radius, pixels
        top = max(float(self.nu.max()) if self.nu.size else 0.0, 1e-3)
        positive = self.nu[self.nu > 0]
        lo = float(positive.min()) if positive.size else 1e-3
        # Parts: near [0, 64] at every frequency, then each level of _LEVELS.
        ramps = [(lv[0], lv[1]) for lv in _LEVELS]
        specs = [(0.0, ramps[0][1], 1.0, 5, top)] + [
            (lv[0], ramps[i + 1][1] if i + 1 < len(ramps) else math.inf, lv[2], lv[3], lv[4])
            for i, lv in enumerate(_LEVELS)]
        radii, weights, parts = [], [], []
        for k, (r_lo, r_hi, width, nodes, nu_top) in enumerate(specs):
            r_hi = min(r_hi, self.limit)
            if r_lo >= r_hi:
                break
            r, w = _panels(r_lo, r_hi, width, nodes)
            share = np.ones_like(r)
            if k > 0:  # ramps in
                share *= _raised_cosine((r - ramps[k - 1][0]) / (ramps[k - 1][1] - ramps[k - 1][0]))
            if k < len(ramps):  # ramps out
                share *= 1.0 - _raised_cosine((r - ramps[k][0]) / (ramps[k][1] - ramps[k][0]))
            nu_top = min(nu_top, top)
            # Geometric in frequency where the transform changes fastest (low frequencies),
            # linear above (the ripple of the truncation, period 1 / r_hi).
            n_lin = int(min(200, max(32, math.ceil(3.0 * r_hi * nu_top))))
            grid = np.unique(np.concatenate([
                np.geomspace(min(lo, nu_top) / 1.001, nu_top, 200),
                np.linspace(0.0, nu_top, n_lin)]))
            bessel = special.j0(2.0 * np.pi * grid[:, None] * r[None, :]).astype(np.float32)
            taper = np.ones_like(self.nu) if k == 0 else 1.0 - _raised_cosine(
                (self.nu - 0.75 * nu_top) / (0.25 * nu_top))
            radii.append(r)
            # Solid angle of the equidistant projection (sin θ / θ), as the renderer uses.
            weights.append(w * share * 2.0 * np.pi * r * np.sinc(r * self.pixel_angle / np.pi))
            parts.append((grid, bessel, taper))
        self.r = np.concatenate(radii)
        self.weight = np.concatenate(weights)
        self.bounds = np.cumsum([0] + [r.size for r in radii])
        self.parts = parts
        self.order = np.argsort(self.r, kind="stable")
        self._check_profile()

    def _profile(self, T: float, q: float) -> np.ndarray:
        # The calibrated glow in angle, exp(−(θ/A)^p) within the cone (calibrated_apsf's form).
        prm = apsf.calibrated_params(T, q)
        theta = self.r * self.pixel_angle
        return np.where(theta <= apsf.GLOW_CONE, np.exp(-((theta / prm.A) ** prm.p)), 0.0)

    def _check_profile(self) -> None:
        # The shape must be calibrated_apsf's (up to its normalization); a changed model form
        # would otherwise go unnoticed here.
        (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
        T, q = math.sqrt(t_lo * t_hi), 0.5 * (q_lo + q_hi)
        theta = self.r * self.pixel_angle
        ref = np.asarray(apsf.calibrated_apsf(np.minimum(theta, math.pi), T, q))
        mine = self._profile(T, q)
        if not np.allclose(mine * (ref[0] / mine[0]), ref, rtol=1e-6, atol=1e-12 * ref[0]):
            raise RuntimeError("veil.estimate: the calibrated APSF's profile is no longer "
                               "exp(-(θ/A)^p); update veil.estimate._transfer")

    def glow(self, T: float, q: float) -> np.ndarray:
        """``Λ(ν)`` of the glow kernel alone (normalized, ``Λ(0) = 1``)."""
        dens = self._profile(T, q) * self.weight
        # Truncation of the rendered kernel: the smallest square (half-side R + 1/2) holding
        # `energy` of the profile's energy within the cone.
        cum = np.cumsum(dens[self.order])
        rho = float(np.interp(self.energy * cum[-1], cum, self.r[self.order]))
        half = max(0, math.ceil(min(rho, self.limit) - 0.5 - 1e-9)) + 0.5
        out = self.r > half
        if np.any(out):
            dens = dens.copy()
            dens[out] *= np.clip(1.0 - (4.0 / np.pi) * np.arccos(half / self.r[out]), 0.0, 1.0)
        lam = np.zeros_like(self.nu)
        total = 0.0
        for k, (grid, bessel, taper) in enumerate(self.parts):
            part = bessel @ dens[self.bounds[k]:self.bounds[k + 1]].astype(np.float32)
            total += float(part[0])
            lam += taper * np.interp(self.nu, grid, part.astype(np.float64))
        return lam / total

    def __call__(self, T: float, q: float) -> np.ndarray:
        """``λ(ν)`` of the energy-conserving kernel ``w δ + (1 − w) g``."""
        return self._mix(math.exp(-T), self.scattered(T, q), T, q)

    def exact(self, T: float, q: float) -> np.ndarray:
        """The same with the scattered fraction computed exactly (no table: for isolated
        evaluations such as the starting grid of a fit)."""
        return self._mix(*apsf.energy_weights(T, q), T, q)

    def _mix(self, direct: float, scattered: float, T: float, q: float) -> np.ndarray:
        w = direct / (direct + scattered)
        return w + (1.0 - w) * self.glow(T, q)
