"""DCT eigenvalues of the calibrated image-formation kernel from its radial profile (private).

The kernel of :func:`veil.simulate.weather_kernel` (``model="calibrated"``, ``form="radial"``)
is ``w δ + (1 − w) g`` with ``g`` the pixel-area integral of the radial glow profile, truncated
to the square that holds ``energy`` of it (and to the cone) and normalized to sum 1. Its DCT
eigenvalue at ``(k, l)`` is ``Σ h[m, n] cos(π k m / H) cos(π l n / W)``: up to the lattice
(pixel integration, the square's corners), the two-dimensional Fourier transform of a radial
function, i.e. its Hankel transform ``Λ(ν) = 2π ∫ g(r) J0(2π ν r) r dr`` at the radial frequency
``ν = hypot(k / 2H, l / 2W)`` (cycles per pixel). One evaluation of the calibrated glow's
radial profile (:func:`veil.apsf.calibrated.glow_profiles`: single scattering plus two
generalized Gaussians) and a few small matrix-vector products per (T, q) replace a 2-D render
and its eigenvalues; ``tests/estimate`` checks the result against the rendered kernels' exact
eigenvalues. Many (T, q) are evaluated together (:meth:`RadialTransfer.many`: the nodes of
:class:`GridSurrogate`, the spline the fit's starts run on, and the polish's finite
differences): the profiles and the rest as array operations over all of them, each row as it
would be alone (to ~1e-16).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import sparse, special
from scipy.interpolate import make_interp_spline

from .. import apsf
from ..apsf._bspline import basis, cubic_with_derivative
from ..apsf.calibrated import glow_profiles

#: The profile is split smoothly (raised-cosine ramps between these radii, pixels) into a
#: near part (the cusp), transformed at every frequency, and smoother parts transformed only
#: up to the frequencies where their transforms have faded (below 5e-5; tapered to zero
#: over the last quarter of the band): (ramp start, ramp end, panel width px, nodes per panel,
#: highest frequency in cycles per pixel) for each part beyond the first.
_LEVELS = ((32.0, 64.0, 2.5, 4, 0.2),)
#: Absolute accuracy assumed for the eigenvalues (measured: rms ~1e-4, at most 2.6e-4, below
#: 0.02 cycles/px, where the pair's information is; tests/estimate checks it).
_ACCURACY = 2e-4
#: Highest frequency (cycles per pixel) of the square truncation's corner harmonics.
_CORNER_BAND = 0.05
#: The renderer's supersampled zone (veil.apsf.kernel: pixels with |m|, |n| < 6, 16 × 16
#: samples each; the centre pixel 128 × 128) and the window (pixels) over which the radial
#: transform hands the profile to it: the transform sees ``f (1 − window)``, smooth and zero
#: at the cusp; the zone's pixels are added exactly as the renderer averages them.
_ZONE = 6
_ZONE_SUB = 16
_CENTRE_SUB = 64
_WINDOW = (2.0, 5.5)
#: Log-spaced radii (pixels) at which ``r f(r)`` is sampled for the zone's pixel averages
#: (linear in log r between them: the cusp ``f ~ 1/r`` is exact).
_ZONE_RADII = np.geomspace(2e-3, 8.0, 320)
#: Most starting-grid surrogates (:class:`GridSurrogate`) a transfer keeps.
_SURROGATES = 2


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


def _raised_cosine(x: np.ndarray) -> np.ndarray:
    """0 below x = 0, 1 above x = 1, a half cosine between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _window(r: np.ndarray) -> np.ndarray:
    """1 inside the renderer's zone's core, 0 from _WINDOW[1] px on (a raised cosine)."""
    return 1.0 - _raised_cosine((r - _WINDOW[0]) / (_WINDOW[1] - _WINDOW[0]))


class _Zone:
    """The renderer's supersampled pixels near the centre, exactly, on the lattice.

    Near the cusp the rendered kernel is the pixel average of the profile (by 16 × 16
    samples; the centre pixel by 128 × 128), not the continuous transform's point values,
    and a glow a few pixels wide aliases; the continuous transform is given the windowed
    profile ``f (1 − window)`` and this adds, for each of the zone's 21 distinct quadrant
    pixels ``(m, n)``, ``renderer's average − f (1 − window)`` at the centre times its
    cosines ``c_m c_n cos(π k m / H) cos(π l n / W)`` averaged over every cell's
    coefficients.
    """

    def __init__(self, labels: np.ndarray, shape: tuple[int, int], n_cells: int,
                 pixel_angle: float) -> None:
        h, w = shape
        pairs = [(i, j) for i in range(_ZONE) for j in range(i, _ZONE)]
        self.pairs = np.array(pairs)
        self.reach = self.pairs.max(axis=1)  # the square half-side a pixel needs
        counts = np.bincount(labels, minlength=n_cells).astype(np.float64)
        ck = np.cos(np.pi * np.outer(np.arange(h), np.arange(_ZONE)) / h)
        cl = np.cos(np.pi * np.outer(np.arange(w), np.arange(_ZONE)) / w)
        mult = np.where(np.arange(_ZONE) == 0, 1.0, 2.0)
        cos_cells = np.empty((n_cells, len(pairs)))
        at_zero = np.empty(len(pairs))
        for p, (i, j) in enumerate(pairs):
            both = np.outer(ck[:, i], cl[:, j])
            if i != j:
                both = both + np.outer(ck[:, j], cl[:, i])
            scale = mult[i] * mult[j]
            cos_cells[:, p] = scale * np.bincount(labels, weights=both.ravel(),
                                                  minlength=n_cells) / np.maximum(counts, 1)
            at_zero[p] = scale * (1.0 if i == j else 2.0)
        self.cos_cells = np.ascontiguousarray(cos_cells.T)  # (pixel, cell)
        self.at_zero = at_zero
        # Pixel averages as a linear map of r f(r) at _ZONE_RADII (linear in log r).
        sub = (np.arange(_ZONE_SUB) + 0.5) / _ZONE_SUB - 0.5
        centre = (np.arange(_CENTRE_SUB) + 0.5) / (2 * _CENTRE_SUB)
        log_nodes = np.log(_ZONE_RADII)
        average = np.zeros((len(pairs), _ZONE_RADII.size))
        for p, (i, j) in enumerate(pairs):
            if i == j == 0:
                r = np.hypot(centre[:, None], centre[None, :]).ravel()
            else:
                r = np.hypot(i + sub[:, None], j + sub[None, :]).ravel()
            x = np.clip(np.log(r), log_nodes[0], log_nodes[-1])
            k = np.clip(np.searchsorted(log_nodes, x) - 1, 0, log_nodes.size - 2)
            t = (x - log_nodes[k]) / (log_nodes[k + 1] - log_nodes[k])
            np.add.at(average[p], k, (1.0 - t) / r)
            np.add.at(average[p], k + 1, t / r)
            average[p] /= r.size
        self.average = average
        # r f(r) with the solid angle sin θ / θ, as rendered
        self.sample_weight = _ZONE_RADII * np.sinc(_ZONE_RADII * pixel_angle / np.pi)
        self.centres = np.hypot(self.pairs[:, 0], self.pairs[:, 1]).astype(np.float64)
        # The transform's point values f (1 − window) at the pixel centres: nothing at the
        # centre, where the window is 1.
        self.centre_weight = np.sinc(self.centres * pixel_angle / np.pi) * (
            1.0 - _window(self.centres))
        self.centre_weight[0] = 0.0

    def radii(self) -> np.ndarray:
        """Where :meth:`transfer` needs the profile (pixels): its sample radii, then the
        zone's pixel centres."""
        return np.concatenate([_ZONE_RADII, self.centres])

    def transfer(self, values: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The zone's correction at every cell and at frequency 0, one row per kernel, for
        kernels whose truncation squares have half-sides ``half`` (n,); ``values``: the
        profiles at :meth:`radii` (n, ·)."""
        n = _ZONE_RADII.size
        rendered = (values[:, :n] * self.sample_weight) @ self.average.T
        diff = np.where(self.reach <= half[:, None] - 0.5,
                        rendered - values[:, n:] * self.centre_weight, 0.0)
        return diff @ self.cos_cells, diff @ self.at_zero


def _interpolation(x: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Rows, columns and weights of linear interpolation from ``grid`` to ``x`` (as
    ``np.interp``: held at the end values outside the grid)."""
    k = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, grid.size - 2)
    t = np.clip((x - grid[k]) / (grid[k + 1] - grid[k]), 0.0, 1.0)
    rows = np.arange(x.size)
    return np.concatenate([rows, rows]), np.concatenate([k, k + 1]), np.concatenate([1 - t, t])


def _by_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` one row at a time: every row rounds (float32) as it does alone, so a kernel
    evaluated in a batch equals the same kernel evaluated alone to ~1e-16, not to float32's
    1e-7 (finite differences take differences of the two)."""
    return np.stack([row @ b for row in a])


def _bessel_4_8(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J4(x)``, ``J8(x)`` for ``x ≥ 0``: the upward recurrence from ``J0``, ``J1`` from
    ``x = 4`` on (stable enough there: ≤ 6e-15 against ``scipy.special.jv``), the power
    series (14 terms, ≤ 3e-14) below — ``jv`` itself was the bulk of the transfer's set-up."""
    small = x < _SERIES_BELOW
    safe = np.where(small, _SERIES_BELOW, x)
    prev, cur = special.j0(safe), special.j1(safe)
    out = []
    for n in range(1, 8):
        prev, cur = cur, (2.0 * n / safe) * cur - prev
        if n + 1 in (4, 8):
            part = cur.copy()
            part[small] = _bessel_series(x[small], n + 1)
            out.append(part)
    return out[0], out[1]


#: Below this argument :func:`_bessel_4_8` sums the power series.
_SERIES_BELOW = 4.0


def _bessel_series(x: np.ndarray, n: int, terms: int = 14) -> np.ndarray:
    """``J_n(x) = Σ_k (−1)^k (x/2)^(2k+n) / (k! (k+n)!)`` (DLMF 10.2.2), for small ``x``."""
    half = 0.5 * x
    term = half**n / math.factorial(n)
    out = term.copy()
    for k in range(1, terms):
        term = term * (-(half * half)) / (k * (k + n))
        out += term
    return out


class RadialTransfer:
    """``λ(ν)`` of the calibrated image-formation kernel at fixed radial frequencies.

    Against the rendered kernels' exact eigenvalues (2.5–4 mrad per pixel, T 0.05–15,
    q 0.4–0.95): rms ≤ 3e-4 over all coefficients and ≤ 2.6e-4 below 0.02 cycles/px; at most
    2.3e-3 at high frequencies for glows a few pixels wide (q ≥ 0.95); :attr:`accuracy` is
    what the fit assumes. ``from_pair`` corrects the remaining error at its solution against
    the exact operator.

    Parameters
    ----------
    nu : (n,) ndarray
        Radial DCT frequencies, cycles per pixel (``hypot(k / 2H, l / 2W)``).
    pixel_angle : float
        Radians per pixel.
    energy : float
        Energy fraction the rendered kernel keeps (its truncation square).
    harmonics : (cos4, cos8), optional
        Mean ``cos 4ψ``, ``cos 8ψ`` of the frequency angle at each frequency (the square's
        corners); None: radial only.
    lattice : (labels, shape), optional
        The cell of every DCT coefficient and the image shape: the renderer's supersampled
        pixels near the cusp are then added exactly on the lattice (see :class:`_Zone`).
    """

    def __init__(self, nu: np.ndarray, pixel_angle: float, *, energy: float = 0.995,
                 harmonics: tuple[np.ndarray, np.ndarray] | None = None,
                 lattice: tuple[np.ndarray, tuple[int, int]] | None = None) -> None:
        self.nu = np.asarray(nu, dtype=np.float64)
        #: Absolute accuracy of the eigenvalues (the fit's model-error term).
        self.accuracy = _ACCURACY
        # Mean cos(4ψ), cos(8ψ) of the frequency angle ψ at each frequency (the square
        # truncation's angular harmonics); None: radial only.
        self.harmonics = harmonics
        self.pixel_angle = float(pixel_angle)
        self.energy = float(energy)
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
        # Each part's transform on its own grid, float32 (frequency, radius), then linear
        # interpolation to every cell with the part's taper: one sparse map from all parts'
        # (and the corners') grid values to the cells.
        self.parts = [bessel for _, bessel, _ in parts]
        self.order = np.argsort(self.r, kind="stable")
        self.sorted_r = self.r[self.order]
        # The renderer's energy quadrature (veil.apsf.kernel: 1500 geometric intervals, 8
        # Gauss–Legendre nodes each, then linear interpolation of the cumulative energy), so
        # the truncation square is the same integer size — a one-pixel difference moves the
        # low-frequency eigenvalues by ~4e-4. The total and the crossing interval come from
        # every 5th interval with 4 nodes (the same integral to ~1e-10); only the crossing
        # interval's fine intervals are evaluated, as the renderer does.
        fine = np.concatenate([[0.0], np.geomspace(self.limit * 1e-7, self.limit, 1500)])
        self.energy_edges = fine
        self.coarse_index = np.unique(np.append(np.arange(0, fine.size, 5), fine.size - 1))
        self.energy_r, self.energy_w = self._ring_nodes(fine[self.coarse_index], 4)
        self.fine_r, self.fine_w = self._ring_nodes(fine, 8)
        # The square's corners (radii between its half-side and sqrt(2) times it): angular
        # harmonics 4 and 8 of the square's indicator, transformed with J4 and J8 at the
        # low frequencies where they matter (tapered to zero by _CORNER_BAND); stored
        # (radius, frequency), sorted by radius, so the radii beyond a half-side are rows.
        corner_top = min(_CORNER_BAND, top)
        corner_grid = np.unique(np.concatenate([
            np.geomspace(min(lo, corner_top) / 1.001, corner_top, 120),
            np.linspace(0.0, corner_top, int(min(150, max(32, 3 * self.limit * corner_top))))]))
        j4, j8 = _bessel_4_8(2.0 * np.pi * self.sorted_r[:, None] * corner_grid[None, :])
        self.corner_bessel = (j4.astype(np.float32), j8.astype(np.float32))
        corner_taper = 1.0 - _raised_cosine((self.nu - 0.75 * corner_top) / (0.25 * corner_top))
        rows, cols, vals, offset = [], [], [], 0
        blocks = [(grid, taper) for grid, _, taper in parts]
        if harmonics is not None:
            blocks += [(corner_grid, harmonics[0] * corner_taper),
                       (corner_grid, harmonics[1] * corner_taper)]
        for grid, taper in blocks:
            r_i, c_i, v_i = _interpolation(self.nu, grid)
            rows.append(r_i)
            cols.append(c_i + offset)
            vals.append(v_i * taper[r_i])
            offset += grid.size
        self.to_cells = sparse.csr_array((np.concatenate(vals),
                                          (np.concatenate(rows), np.concatenate(cols))),
                                         shape=(self.nu.size, offset))
        self.window_r = 1.0 - _window(self.r)
        self.zone = None if lattice is None else _Zone(lattice[0], lattice[1], self.nu.size,
                                                       self.pixel_angle)
        # Every angle a trial kernel needs the profile at but the truncation's crossing
        # interval, in one evaluation: the radial nodes, the energy rings, the zone; then
        # the fine nodes of the last crossing interval (the next kernel's, most often).
        pieces = [self.r, self.energy_r.ravel()] + ([] if self.zone is None
                                                    else [self.zone.radii()])
        self.split = np.cumsum([0] + [p.size for p in pieces])
        self.theta = np.concatenate(pieces) * self.pixel_angle
        self.crossing = self.energy_r.shape[0] // 2
        self._surrogates: dict[tuple[tuple[float, ...], tuple[float, ...]], GridSurrogate] = {}

    def _ring_nodes(self, edges: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre radii and weights (with 2πr and the solid angle's sin θ / θ) of
        the rings between ``edges``, one row per ring."""
        x, w = np.polynomial.legendre.leggauss(nodes)
        a, b = edges[:-1, None], edges[1:, None]
        r = 0.5 * (b + a) + 0.5 * (b - a) * x
        return r, 0.5 * (b - a) * w * 2.0 * np.pi * r * np.sinc(r * self.pixel_angle / np.pi)

    def _fine_theta(self, crossing: int) -> np.ndarray:
        lo, hi = self.coarse_index[crossing], self.coarse_index[crossing + 1]
        return self.fine_r[lo:hi].ravel() * self.pixel_angle

    def _crossing(self, ring: np.ndarray) -> tuple[np.ndarray, float, int]:
        """``(cumulative energy, target, i)``: the coarse ring ``i`` in which the profile's
        energy within the cone reaches ``energy`` of it; ``ring``: the rings' energies."""
        cum = np.concatenate([[0.0], np.cumsum(ring)])
        target = self.energy * cum[-1]
        i = min(max(int(np.searchsorted(cum, target, side="right")) - 1, 0), ring.size - 1)
        return cum, target, i

    def _half_side(self, cum: np.ndarray, target: float, i: int, fine: np.ndarray) -> float:
        """Half-side (pixels, ``R + 1/2``) of the smallest square holding ``energy`` of the
        profile's energy within the cone (:meth:`_crossing`); ``fine``: the profile at the
        fine nodes of the crossing ring."""
        lo, hi = self.coarse_index[i], self.coarse_index[i + 1]
        sub = (fine.reshape(hi - lo, -1) * self.fine_w[lo:hi]).sum(axis=1)
        rho = float(np.interp(target, cum[i] + np.concatenate([[0.0], np.cumsum(sub)]),
                              self.energy_edges[lo:hi + 1]))
        return max(0, math.ceil(min(rho, self.limit) - 0.5 - 1e-9)) + 0.5

    def glow_many(self, points: Sequence[tuple[float, float]]) -> np.ndarray:
        """``Λ(ν)`` of the glow kernel alone (normalized, ``Λ(0) = 1``), one row per
        ``(T, q)`` of ``points``: the profiles in one evaluation, the transforms as matrix
        products over all of them."""
        n = len(points)
        Ts = np.array([T for T, _ in points], dtype=np.float64)
        qs = np.array([q for _, q in points], dtype=np.float64)
        # One call for every angle but the crossing ring's, whose nodes are appended from
        # the last kernel's; the kernels crossing in another ring evaluated there after.
        guess = self.crossing  # read once: the transfer may be shared between threads
        both = glow_profiles(Ts, qs, np.concatenate([self.theta, self._fine_theta(guess)]))
        values = both[:, :self.theta.size]
        s = self.split
        crossings = [self._crossing((row[s[1]:s[2]].reshape(self.energy_r.shape)
                                     * self.energy_w).sum(axis=1)) for row in values]
        half = np.empty(n)
        for i in dict.fromkeys(c[2] for c in crossings):
            ks = [k for k, c in enumerate(crossings) if c[2] == i]
            fine = (both[ks, self.theta.size:] if i == guess
                    else glow_profiles(Ts[ks], qs[ks], self._fine_theta(i)))
            for k, row in zip(ks, fine):
                half[k] = self._half_side(*crossings[k], row)
        self.crossing = crossings[-1][2]
        dens = values[:, s[0]:s[1]] * self.weight
        if self.zone is not None:
            dens *= self.window_r
        # Truncation of the rendered kernel: the square of half-side h covers, beyond h, the
        # angles [α, π/2 − α] of each quadrant, α = arccos(h / r): harmonics
        # c0 = 1 − 4α/π, c4 = −(2/π) sin 4α, c8 = −(1/π) sin 8α of its indicator.
        blocks = []
        if self.harmonics is not None:
            sorted_dens = dens[:, self.order]
            start = int(np.searchsorted(self.sorted_r, half.min(), side="right"))
            r_out = self.sorted_r[start:]
            alpha = np.arccos(np.minimum(half[:, None] / r_out, 1.0))
            beyond = np.where(r_out > half[:, None], sorted_dens[:, start:], 0.0)
            for j_m, c_m in zip(self.corner_bessel,
                                (-(2.0 / np.pi) * np.sin(4 * alpha),
                                 -(1.0 / np.pi) * np.sin(8 * alpha))):
                blocks.append(_by_rows((beyond * c_m).astype(np.float32), j_m[start:]))
        alpha = np.arccos(np.minimum(half[:, None] / self.r, 1.0))
        dens = np.where(self.r > half[:, None],
                        dens * np.clip(1.0 - (4.0 / np.pi) * alpha, 0.0, 1.0), dens)
        total = np.zeros(n)
        for k, bessel in enumerate(self.parts):
            part = _by_rows(dens[:, self.bounds[k]:self.bounds[k + 1]].astype(np.float32),
                            bessel.T)
            total += part[:, 0]
            blocks.insert(k, part)
        lam = (self.to_cells @ np.concatenate(blocks, axis=1).astype(np.float64).T).T
        if self.zone is not None:
            near, near_total = self.zone.transfer(values[:, s[2]:s[3]], half)
            lam += near
            total += near_total
        return lam / total[:, None]

    def glow(self, T: float, q: float) -> np.ndarray:
        """``Λ(ν)`` of the glow kernel alone (normalized, ``Λ(0) = 1``)."""
        return self.glow_many([(T, q)])[0]

    def many(self, points: Sequence[tuple[float, float]]) -> np.ndarray:
        """:meth:`__call__` at every ``(T, q)`` of ``points``, one row each."""
        w = np.array([_direct_share(T, q) for T, q in points])[:, None]
        return w + (1.0 - w) * self.glow_many(points)

    def __call__(self, T: float, q: float) -> np.ndarray:
        """``λ(ν)`` of the energy-conserving kernel ``w δ + (1 − w) g``."""
        return self.many([(T, q)])[0]

    def surrogate(self, Ts: Sequence[float], qs: Sequence[float]) -> GridSurrogate:
        """The spline :class:`GridSurrogate` of this transfer over the grid ``Ts × qs``,
        kept for the next pair of the same size."""
        key = (tuple(float(t) for t in Ts), tuple(float(q) for q in qs))
        hit = self._surrogates.get(key)
        if hit is None:
            if len(self._surrogates) >= _SURROGATES:
                self._surrogates.clear()
            hit = self._surrogates[key] = GridSurrogate(self, key[0], key[1])
        return hit


class GridSurrogate:
    """A cubic spline of a transfer over ``(ln T, −ln(1 − q))``, for the fit's starts.

    The transfer's rows on a grid ``Ts × qs`` (one batch of :meth:`RadialTransfer.many`)
    are interpolated per cell by a not-a-knot tensor-product cubic (de Boor, *A Practical
    Guide to Splines*, 2001); an evaluation contracts the 4 × 4 coefficient block around
    ``(T, q)``, ~0.1 ms against ~2 ms for the transfer, and :meth:`value_grad` adds the
    derivatives for an analytic Jacobian. In ``−ln(1 − q)`` the glow's width (∝ 1 − q near
    1) changes evenly along the axis. On a 16 × 14 grid over T ∈ [0.02, 20], q ∈ [0.02,
    0.98] (256², default pixel angle) it differs from the transfer by ~1e-4 rms, at most
    ~3e-3 — the transfer's own accuracy against the rendered operator.

    Weak point: that error can move or erase a shallow local minimum of the pair's flat
    valley, so ``from_pair`` only starts its fits here; the solution is refitted on the
    transfer corrected to the exact operator (the polish).
    """

    def __init__(self, transfer: RadialTransfer, Ts: Sequence[float],
                 qs: Sequence[float]) -> None:
        t_nodes = np.asarray(Ts, dtype=np.float64)
        q_nodes = np.asarray(qs, dtype=np.float64)
        cube = transfer.many([(t, q) for t in t_nodes for q in q_nodes]).reshape(
            t_nodes.size, q_nodes.size, -1)
        along_t = make_interp_spline(np.log(t_nodes), cube, k=3, axis=0)
        both = make_interp_spline(-np.log1p(-q_nodes), along_t.c, k=3, axis=1)
        # BSpline keeps its interpolation axis first: (q, T, cell) -> (T, q, cell)
        self.coef = np.ascontiguousarray(np.swapaxes(both.c, 0, 1))
        self.knots_t, self.knots_q = list(along_t.t), list(both.t)

    def __call__(self, T: float, q: float) -> np.ndarray:
        """The interpolated eigenvalue of every cell at ``(T, q)``."""
        i, bt = basis(self.knots_t, 3, math.log(T))
        j, bq = basis(self.knots_q, 3, -math.log1p(-q))
        return np.asarray(bt) @ np.matmul(np.asarray(bq), self.coef[i:i + 4, j:j + 4])

    def value_grad(self, T: float, q: float) -> tuple[np.ndarray, np.ndarray]:
        """The value at every cell and its derivatives ``(∂/∂T, ∂/∂q)``, ``(2, cells)``."""
        i, bt, dt = cubic_with_derivative(self.knots_t, math.log(T))
        j, bq, dq = cubic_with_derivative(self.knots_q, -math.log1p(-q))
        weights = np.stack([np.outer(bt, bq), np.outer(dt, bq), np.outer(bt, dq)])
        value, d_x, d_u = weights.reshape(3, 16) @ self.coef[i:i + 4, j:j + 4].reshape(16, -1)
        return value, np.stack([d_x / T, d_u / (1.0 - q)])

    def many(self, points: Sequence[tuple[float, float]]) -> np.ndarray:
        """:meth:`__call__` at every ``(T, q)`` of ``points``, one row each."""
        return np.array([self(T, q) for T, q in points])

    def subset(self, cells: np.ndarray) -> GridSurrogate:
        """The same spline at the given cells only (a copy of their coefficients)."""
        out = object.__new__(GridSurrogate)
        out.coef = np.ascontiguousarray(self.coef[:, :, cells])
        out.knots_t, out.knots_q = self.knots_t, self.knots_q
        return out


def _direct_share(T: float, q: float) -> float:
    """``w``: the direct light's share of the kernel's energy."""
    direct, scattered = apsf.energy_weights(T, q)
    return direct / (direct + scattered)
