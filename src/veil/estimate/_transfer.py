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
from .._errors import VeilError

#: The profile is split smoothly (raised-cosine ramps between these radii, pixels) into a
#: near part (the cusp), transformed at every frequency, and smoother parts transformed only
#: up to the frequencies where their transforms have faded (below 5e-5; tapered to zero
#: over the last quarter of the band): (ramp start, ramp end, panel width px, nodes per panel,
#: highest frequency in cycles per pixel) for each part beyond the first.
_LEVELS = ((32.0, 64.0, 2.5, 4, 0.2),)
#: Intervals per axis of the lazily evaluated tables of the scattered fraction and of the
#: glow's shape (p, A) over the calibrated range (the calibration grid has 5): the tables
#: follow the exact values within 2e-3 (S) and 1e-4 (p, A), relative.
_SCATTERED_STEPS = 10
#: Absolute accuracy assumed for the eigenvalues (measured: ~1e-4 at low frequencies, where
#: the pair's information is, 4e-4 at most; tests/estimate checks it).
_ACCURACY = 2e-4
#: Highest frequency (cycles per pixel) of the square truncation's corner harmonics.
_CORNER_BAND = 0.05
_SHAPE_STEPS = 20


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


class NodeTable:
    """A smooth function of ``(T, q)`` over the calibrated range, evaluated lazily at the
    nodes of a regular grid in ``(log T, q)`` (``steps`` intervals per axis) and
    interpolated between them by Catmull–Rom splines (C¹, so the fit's finite-difference
    Jacobians stay smooth; exact for quadratics).

    The calibrated APSF's scattered fraction and shape cost about a millisecond or more each
    (bicubic splines, cone interpolation); a fit asks for hundreds of nearby values.
    """

    def __init__(self, fn: Callable[[float, float], np.ndarray], steps: int) -> None:
        (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
        self.fn = fn
        self.x0, self.q0 = math.log(t_lo), q_lo
        self.n = steps
        self.dx = (math.log(t_hi) - self.x0) / steps
        self.dq = (q_hi - q_lo) / steps
        self.values: dict[tuple[int, int], np.ndarray] = {}

    def _node(self, i: int, j: int) -> np.ndarray:
        # Outside the grid: linear extrapolation from the two nodes inside.
        n = self.n
        if i < 0 or i > n:
            edge = 0 if i < 0 else n
            return 2.0 * self._node(edge, j) - self._node(edge + (1 if i < 0 else -1), j)
        if j < 0 or j > n:
            edge = 0 if j < 0 else n
            return 2.0 * self._node(i, edge) - self._node(i, edge + (1 if j < 0 else -1))
        hit = self.values.get((i, j))
        if hit is None:
            T = math.exp(self.x0 + i * self.dx)
            hit = self.values[(i, j)] = np.asarray(self.fn(T, self.q0 + j * self.dq),
                                                   dtype=np.float64)
        return hit

    def __call__(self, T: float, q: float) -> np.ndarray:
        u = (math.log(T) - self.x0) / self.dx
        v = (q - self.q0) / self.dq
        i = min(max(math.floor(u), 0), self.n - 1)
        j = min(max(math.floor(v), 0), self.n - 1)
        nodes = np.array([[self._node(i - 1 + a, j - 1 + b) for b in range(4)]
                          for a in range(4)])
        return np.einsum("a,b,abk->k", _catmull_rom(u - i), _catmull_rom(v - j), nodes)


def _log_scattered(T: float, q: float) -> np.ndarray:
    return np.array([math.log(max(apsf.energy_weights(T, q)[1], 1e-300))])


def _log_shape(T: float, q: float) -> np.ndarray:
    prm = apsf.calibrated_params(T, q)
    return np.array([math.log(prm.p), math.log(prm.A)])


def _raised_cosine(x: np.ndarray) -> np.ndarray:
    """0 below x = 0, 1 above x = 1, a half cosine between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _catmull_rom(t: float) -> np.ndarray:
    t2, t3 = t * t, t * t * t
    return np.array([0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2),
                     0.5 * (-3 * t3 + 4 * t2 + t), 0.5 * (t3 - t2)])


def profile_is_ggd(theta: np.ndarray | None = None) -> bool:
    """Whether the calibrated glow's shape is one generalized Gaussian ``exp(−(θ/A)^p)``
    with :func:`veil.apsf.calibrated_params` (the form :class:`RadialTransfer` tabulates),
    checked against :func:`veil.apsf.calibrated_apsf` at the middle of the calibrated range."""
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    T, q = math.sqrt(t_lo * t_hi), 0.5 * (q_lo + q_hi)
    th = np.linspace(1e-4, apsf.GLOW_CONE, 64) if theta is None else np.asarray(theta)
    try:
        prm = apsf.calibrated_params(T, q)
    except (VeilError, AttributeError):
        return False
    ref = np.asarray(apsf.calibrated_apsf(th, T, q), dtype=np.float64)
    mine = np.where(th <= apsf.GLOW_CONE, np.exp(-((th / prm.A) ** prm.p)), 0.0)
    return bool(ref[0] > 0 and np.allclose(mine * (ref[0] / mine[0]), ref, rtol=1e-6,
                                           atol=1e-12 * ref[0]))


class RadialTransfer:
    """``λ(ν)`` of the calibrated image-formation kernel at fixed radial frequencies.

    Against the rendered kernels' exact eigenvalues (1–4 mrad per pixel, the calibrated
    range): about 1e-4 at low frequencies, at most 4e-4 (the pixel lattice); :attr:`accuracy`
    is what the fit assumes.

    Parameters
    ----------
    nu : (n,) ndarray
        Radial DCT frequencies, cycles per pixel (``hypot(k / 2H, l / 2W)``).
    pixel_angle : float
        Radians per pixel.
    energy : float
        Energy fraction the rendered kernel keeps (its truncation square).
    """

    def __init__(self, nu: np.ndarray, pixel_angle: float, *, energy: float = 0.995,
                 harmonics: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.nu = np.asarray(nu, dtype=np.float64)
        #: Absolute accuracy of the eigenvalues (the fit's model-error term).
        self.accuracy = _ACCURACY
        # Mean cos(4ψ), cos(8ψ) of the frequency angle ψ at each frequency (the square
        # truncation's angular harmonics); None: radial only.
        self.harmonics = harmonics
        self.pixel_angle = float(pixel_angle)
        self.energy = float(energy)
        self.scattered = NodeTable(_log_scattered, _SCATTERED_STEPS)
        self.shape = NodeTable(_log_shape, _SHAPE_STEPS)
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
        self.sorted_r = self.r[self.order]
        # The renderer's energy quadrature (veil.apsf.kernel: 1500 geometric intervals, 8
        # Gauss–Legendre nodes each), so the truncation square is the same integer size —
        # a one-pixel difference moves the low-frequency eigenvalues by ~4e-4.
        edges = np.concatenate([[0.0], np.geomspace(self.limit * 1e-7, self.limit, 1500)])
        x8, w8 = np.polynomial.legendre.leggauss(8)
        a8, b8 = edges[:-1, None], edges[1:, None]
        self.energy_edges = edges
        self.energy_r = 0.5 * (b8 + a8) + 0.5 * (b8 - a8) * x8
        self.energy_w = (0.5 * (b8[:, 0] - a8[:, 0]))[:, None] * w8[None, :] \
            * 2.0 * np.pi * self.energy_r * np.sinc(self.energy_r * self.pixel_angle / np.pi)
        # The square's corners (radii between its half-side and sqrt(2) times it): angular
        # harmonics 4 and 8 of the square's indicator, transformed with J4 and J8 at the
        # low frequencies where they matter (tapered to zero by _CORNER_BAND).
        corner_top = min(_CORNER_BAND, top)
        self.corner_grid = np.unique(np.concatenate([
            np.geomspace(min(lo, corner_top) / 1.001, corner_top, 120),
            np.linspace(0.0, corner_top, int(min(150, max(32, 3 * self.limit * corner_top))))]))
        arg = 2.0 * np.pi * self.corner_grid[:, None] * self.sorted_r[None, :]
        self.corner_bessel = (special.jv(4, arg).astype(np.float32),
                              special.jv(8, arg).astype(np.float32))
        self.corner_taper = 1.0 - _raised_cosine((self.nu - 0.75 * corner_top)
                                                 / (0.25 * corner_top))
        if not profile_is_ggd(self.r * self.pixel_angle):
            raise VeilError("the calibrated APSF's profile is no longer a single "
                            "exp(-(θ/A)^p); RadialTransfer does not apply (render the kernels)")

    def _profile(self, T: float, q: float, exact: bool = False,
                 r: np.ndarray | None = None) -> np.ndarray:
        # The calibrated glow in angle, exp(−(θ/A)^p) within the cone (calibrated_apsf's form).
        log_p, log_a = _log_shape(T, q) if exact else self.shape(T, q)
        theta = (self.r if r is None else r) * self.pixel_angle
        return np.where(theta <= apsf.GLOW_CONE,
                        np.exp(-((theta / math.exp(log_a)) ** math.exp(log_p))), 0.0)

    def glow(self, T: float, q: float, exact: bool = False) -> np.ndarray:
        """``Λ(ν)`` of the glow kernel alone (normalized, ``Λ(0) = 1``); ``exact``: the
        calibrated shape itself rather than its table."""
        dens = self._profile(T, q, exact) * self.weight
        # Truncation of the rendered kernel: the smallest square (half-side R + 1/2) holding
        # `energy` of the profile's energy within the cone.
        sorted_dens = dens[self.order]
        ring = (self._profile(T, q, exact, self.energy_r) * self.energy_w).sum(axis=1)
        cum = np.concatenate([[0.0], np.cumsum(ring)])
        rho = float(np.interp(self.energy * cum[-1], cum, self.energy_edges))
        half = max(0, math.ceil(min(rho, self.limit) - 0.5 - 1e-9)) + 0.5
        out = self.r > half
        corner = np.zeros_like(self.nu)
        if np.any(out):
            # Beyond the half-side h the square covers the angles [α, π/2 − α] of each
            # quadrant, α = arccos(h / r): harmonics c0 = 1 − 4α/π, c4 = −(2/π) sin 4α,
            # c8 = −(1/π) sin 8α of its indicator.
            dens = dens.copy()
            dens[out] *= np.clip(1.0 - (4.0 / np.pi) * np.arccos(half / self.r[out]), 0.0, 1.0)
            if self.harmonics is not None:
                start = int(np.searchsorted(self.sorted_r, half, side="right"))
                alpha = np.arccos(half / self.sorted_r[start:])
                d = sorted_dens[start:]
                for (j_m, cos_m), c_m in zip(
                        zip(self.corner_bessel, self.harmonics),
                        (-(2.0 / np.pi) * np.sin(4 * alpha), -(1.0 / np.pi) * np.sin(8 * alpha))):
                    part = j_m[:, start:] @ (d * c_m).astype(np.float32)
                    corner += cos_m * np.interp(self.nu, self.corner_grid,
                                                part.astype(np.float64))
                corner *= self.corner_taper
        lam = corner
        total = 0.0
        for k, (grid, bessel, taper) in enumerate(self.parts):
            part = bessel @ dens[self.bounds[k]:self.bounds[k + 1]].astype(np.float32)
            total += float(part[0])
            lam += taper * np.interp(self.nu, grid, part.astype(np.float64))
        return lam / total

    def __call__(self, T: float, q: float) -> np.ndarray:
        """``λ(ν)`` of the energy-conserving kernel ``w δ + (1 − w) g``."""
        direct, scattered = math.exp(-T), math.exp(float(self.scattered(T, q)[0]))
        w = direct / (direct + scattered)
        return w + (1.0 - w) * self.glow(T, q)

    def exact(self, T: float, q: float) -> np.ndarray:
        """The same from the calibrated APSF itself, without the tables (for isolated
        evaluations such as the starting grid of a fit)."""
        direct, scattered = apsf.energy_weights(T, q)
        w = direct / (direct + scattered)
        return w + (1.0 - w) * self.glow(T, q, exact=True)
