"""The photon Monte Carlo oracle of the APSF geometry (SPEC §4): :func:`monte_carlo`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_bool, check_choice, check_int, check_scalar
from ._common import GLOW_CONE, angles, check_q, check_T, hg_mu

__all__ = ["MonteCarloResult", "monte_carlo"]


def _default_bins() -> np.ndarray:
    deg = [0, 0.25, 0.5, 1, 1.5, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11.5, 13, 14.5, 16, 18, 20, 22.5,
           25, 27.5, 30, 32.5, 35, 37.5, 40, 50, 60, 75, 90, 120, 150, 180]
    return np.radians(np.asarray(deg, dtype=float))


@dataclass(frozen=True)
class MonteCarloResult:
    """Result of :func:`monte_carlo`.

    Radiances are per steradian relative to the clear-air irradiance ``1/(4π d²)``: the
    unscattered light is ``exp(−T)`` and ``Σ radiance · solid_angle`` is the scattered fraction.

    Attributes
    ----------
    T, q, photons, seed :
        The inputs.
    edges : ndarray
        Bin edges in radians (angle from the source direction).
    radiance, radiance_error : ndarray
        Bin-averaged scattered radiance and its standard error (1 σ).
    solid_angle : ndarray
        Solid angle of each bin (sr).
    scattered_fraction, scattered_fraction_error : float
        Scattered light over all bins (the whole sphere by default) and its error.
    unscattered_fraction, unscattered_error : float
        Fraction of rays whose first free path exceeds T (must equal ``exp(−T)``).
    max_orders, orders_mean : int, float
        Cap on scattering orders, mean number of simulated collisions per photon.
    """

    T: float
    q: float
    photons: int
    seed: int | None
    edges: np.ndarray = field(repr=False)
    radiance: np.ndarray = field(repr=False)
    radiance_error: np.ndarray = field(repr=False)
    solid_angle: np.ndarray = field(repr=False)
    scattered_fraction: float
    scattered_fraction_error: float
    unscattered_fraction: float
    unscattered_error: float
    max_orders: int
    orders_mean: float

    @property
    def theta(self) -> np.ndarray:
        """Bin centres, radians."""
        return 0.5 * (self.edges[:-1] + self.edges[1:])

    def within(self, angle: float = GLOW_CONE) -> np.ndarray:
        """Boolean mask of the bins inside the cone ``angle`` (radians)."""
        return self.edges[1:] <= angle * (1 + 1e-12)

    def fraction_within(self, angle: float = GLOW_CONE) -> tuple[float, float]:
        """Scattered fraction (and its error) from bins inside the cone ``angle``."""
        m = self.within(angle)
        e = self.radiance * self.solid_angle
        err = self.radiance_error * self.solid_angle
        return float(e[m].sum()), float(np.sqrt(np.sum(err[m] ** 2)))

    def half_energy_angle(self, within: float = GLOW_CONE) -> float:
        """Angle (radians) enclosing half of the scattered energy within ``within``."""
        m = self.within(within)
        cum = np.concatenate([[0.0], np.cumsum((self.radiance * self.solid_angle)[m])])
        return float(np.interp(0.5 * cum[-1], cum, self.edges[: m.sum() + 1]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dictionary (lists of floats)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


# Softening length (mean free paths) of the source for orders >= 2: without it the estimator's
# variance diverges logarithmically (rays grazing the point source); the bias it introduces is
# of the order of the light scattered within 0.01 mean free paths of the source.
_SOFT = 0.01


def _ray_nee(x: np.ndarray, y: np.ndarray, z: np.ndarray, dx: np.ndarray, dy: np.ndarray,
             dz: np.ndarray, T: float, q: float, rng: np.random.Generator, soft: float = 0.0
             ) -> np.ndarray:
    """Expected once-more-scattered light from the source along a ray (one sample).

    Estimates ``∫₀^∞ e^{−s} P(cos γ) e^{−r} / (4π r²) ds`` along the ray ``x + s d`` (source at
    ``(0, 0, T)``, r the distance to it, γ the scattering angle) by sampling the angle φ seen
    from the source (equiangular sampling: cancels ``1/r²``) mixed with a sampling that follows
    the Henyey–Greenstein peak in γ (cancels the forward peak). ``soft`` replaces ``1/r²`` by
    ``1/(r² + soft²)``, which bounds the estimate for rays grazing the source.
    """
    rx, ry, rz = x, y, z - T
    s0 = -(rx * dx + ry * dy + rz * dz)               # foot of the perpendicular
    # b² = |r × d|²: the cross product keeps b accurate for rays aimed almost at the source,
    # where r² − s0² would cancel to 0 (and 1/b blow up).
    cx, cy, cz = ry * dz - rz * dy, rz * dx - rx * dz, rx * dy - ry * dx
    b2 = cx * cx + cy * cy + cz * cz
    # Equiangular variable φ for the (softened) kernel 1/(b² + (s − s0)² + soft²):
    # s − s0 = b_eff tan φ and ds / (r² + soft²) = dφ / b_eff.
    b_eff = np.sqrt(np.maximum(b2 + soft * soft, 1e-300))
    smax = 40.0                                        # e^{-40}: the rest is negligible
    pa = np.arctan2(-s0, b_eff)
    pb = np.arctan2(smax - s0, b_eff)
    ga, gb = pa + np.pi / 2, pb + np.pi / 2            # ≈ the scattering angle γ along the ray
    a = (1.0 - q) / math.sqrt(q)                       # HG ≈ (a² + γ²)^{-3/2} near γ = 0
    Ga, Gb = ga / np.sqrt(a * a + ga * ga), gb / np.sqrt(a * a + gb * gb)
    n = x.size
    u = rng.random(n)
    pick = rng.random(n) < 0.5
    uu = Ga + (Gb - Ga) * u
    g_peak = a * uu / np.sqrt(np.maximum(1.0 - uu * uu, 1e-300))
    ph = np.clip(np.where(pick, pa + (pb - pa) * u, g_peak - np.pi / 2), pa, pb)
    gam = ph + np.pi / 2
    dens = 0.5 / (pb - pa) + 0.5 * a * a / (a * a + gam * gam) ** 1.5 / np.maximum(Gb - Ga,
                                                                                     1e-300)
    ds = b_eff * np.tan(ph)                            # s − s0
    s = s0 + ds
    r = np.sqrt(b2 + ds * ds)
    mu = np.where(r > 0, -ds / np.maximum(r, 1e-300), 1.0)   # cos γ
    return np.exp(-s - r) * hg_mu(mu, q) / (4.0 * np.pi * b_eff * dens)


def _hg_scatter(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, q: float,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New directions scattered by Henyey–Greenstein about (dx, dy, dz)."""
    n = dx.size
    t = (1.0 - q * q) / (1.0 - q + 2.0 * q * rng.random(n))
    mu = np.clip((1.0 + q * q - t * t) / (2.0 * q), -1.0, 1.0)
    phi = 2.0 * np.pi * rng.random(n)
    st = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    cp, sp = np.cos(phi), np.sin(phi)
    den = np.sqrt(np.maximum(1.0 - dz * dz, 1e-300))
    a = st / den
    nx = a * (dx * dz * cp - dy * sp) + dx * mu
    ny = a * (dy * dz * cp + dx * sp) + dy * mu
    nz = -st * cp * den + dz * mu
    polar = den < 1e-6
    if np.any(polar):
        sg = np.sign(dz[polar])
        nx[polar], ny[polar], nz[polar] = st[polar] * cp[polar], st[polar] * sp[polar], \
            sg * mu[polar]
    # Renormalize: rounding in the rotation would otherwise accumulate over many orders.
    inv = 1.0 / np.sqrt(nx * nx + ny * ny + nz * nz)
    return nx * inv, ny * inv, nz * inv


def _len_in_ball(px: np.ndarray, py: np.ndarray, pz: np.ndarray, dx: np.ndarray,
                 dy: np.ndarray, dz: np.ndarray, s: np.ndarray, R: float) -> np.ndarray:
    """Length of the segments ``p + t d``, ``t ∈ [0, s]``, inside the ball ``|x| < R``."""
    b = px * dx + py * dy + pz * dz
    c = px * px + py * py + pz * pz - R * R
    disc = b * b - c
    ok = disc > 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    return np.where(ok, np.clip(-b + sq, 0, s) - np.clip(-b - sq, 0, s), 0.0)


def _forward_shell(T: float, q: float, n_total: int, rng: np.random.Generator,
                   edges: np.ndarray, kill: float, max_orders: int, chunk: int,
                   tail: bool, skip_single: bool) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Forward photons from the source; track-length tally in the shell r = T(1 ± 0.05).

    By spherical symmetry the radiance on the sphere r = T is the radiance at the observer;
    the tally is binned by the angle between the photon direction and the outward radius
    where the track crosses r = T (the angle from the source direction seen there).

    With ``tail``, a stopped path adds the light it would still have brought back: the
    diffusion fluence ``3(1 − q)/(4π r)`` of a point source at ``r`` (its position moved one
    transport mean free path along its direction) averaged over the sphere r = T is the same
    function of ``r`` (Newton's shell theorem), and its net flux through the sphere is zero
    (Gauss), so the returned radiance is isotropic: ``3(1 − q) T² / (4π r)`` per steradian
    relative to the clear-air irradiance.
    """
    R1, R2 = 0.95 * T, 1.05 * T
    vol = 4.0 / 3.0 * math.pi * (R2 ** 3 - R1 ** 3)
    nb = edges.size - 1
    omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    norm = 4.0 * math.pi * T * T / (vol * omega)          # tally -> radiance, per photon
    lstar = 1.0 / (1.0 - q)
    tail_c = 3.0 * (1.0 - q) * T * T / (4.0 * math.pi) / norm    # in tally units, per bin

    def add_tail(tally: np.ndarray, who: np.ndarray, px: np.ndarray, py: np.ndarray,
                 pz: np.ndarray, ux: np.ndarray, uy: np.ndarray, uz: np.ndarray) -> None:
        r = np.sqrt((px + lstar * ux) ** 2 + (py + lstar * uy) ** 2 + (pz + lstar * uz) ** 2)
        tally.reshape(-1, nb)[who] += tail_c[None, :] / r[:, None]
    s1 = np.zeros(nb)
    s2 = np.zeros(nb)
    unscat = 0
    steps = 0
    for start in range(0, n_total, chunk):
        n = min(chunk, n_total - start)
        mu = 2.0 * rng.random(n) - 1.0
        ph = 2.0 * math.pi * rng.random(n)
        st = np.sqrt(1.0 - mu * mu)
        dx, dy, dz = st * np.cos(ph), st * np.sin(ph), mu
        x, y, z = np.zeros(n), np.zeros(n), np.zeros(n)
        idx = np.arange(n)
        tally = np.zeros(n * nb)
        for order in range(max_orders + 1):
            s = rng.exponential(size=idx.size)
            if order == 0:
                unscat += int(np.count_nonzero(s > T))
            elif order > 1 or not skip_single:      # scattered light only
                L = (_len_in_ball(x, y, z, dx, dy, dz, s, R2)
                     - _len_in_ball(x, y, z, dx, dy, dz, s, R1))
                hit = np.nonzero(L > 0)[0]
                if hit.size:
                    hx, hy, hz = x[hit], y[hit], z[hit]
                    ex, ey, ez = dx[hit], dy[hit], dz[hit]
                    bq = hx * ex + hy * ey + hz * ez
                    disc = np.maximum(bq * bq - (hx * hx + hy * hy + hz * hz) + T * T, 0.0)
                    tm = np.clip(-bq + np.sqrt(disc), 0.0, s[hit])
                    mx, my, mz = hx + tm * ex, hy + tm * ey, hz + tm * ez
                    rn = np.maximum(np.sqrt(mx * mx + my * my + mz * mz), 1e-300)
                    th = np.arccos(np.clip((mx * ex + my * ey + mz * ez) / rn, -1.0, 1.0))
                    b = np.clip(np.searchsorted(edges, th, side="right") - 1, 0, nb - 1)
                    np.add.at(tally, idx[hit] * nb + b, L[hit])
            x, y, z = x + s * dx, y + s * dy, z + s * dz
            steps += idx.size
            dx, dy, dz = _hg_scatter(dx, dy, dz, q, rng)
            keep = (x * x + y * y + z * z) < kill * kill
            if tail and order == max_orders:
                keep[:] = False
            if not keep.all():
                if tail:
                    gone = ~keep
                    add_tail(tally, idx[gone], x[gone], y[gone], z[gone], dx[gone], dy[gone],
                             dz[gone])
                idx = idx[keep]
                x, y, z, dx, dy, dz = x[keep], y[keep], z[keep], dx[keep], dy[keep], dz[keep]
            if idx.size == 0:
                break
        t2 = tally.reshape(n, nb)
        s1 += t2.sum(axis=0)
        s2 += (t2 * t2).sum(axis=0)
    mean = s1 / n_total
    var = np.maximum(s2 / n_total - mean * mean, 0.0)
    return mean * norm, np.sqrt(var / (n_total - 1)) * norm, unscat, steps / n_total


def monte_carlo(T: float, q: float, photons: int = 200_000, seed: int | None = 0, *,
                bins: Any = None, max_orders: int = 2000, kill_distance: float | None = None,
                chunk: int = 65_536, method: str = "backward",
                forward_tail: bool = False, skip_single: bool = False) -> MonteCarloResult:
    """Photon Monte Carlo oracle of the APSF geometry (SPEC §4).

    An isotropic point source in an infinite homogeneous medium (extinction 1 per unit length,
    albedo 1, Henyey–Greenstein phase ``q``); the observer at optical distance ``T``. Paths are
    traced *backwards* from the observer (reciprocity): each photon starts in a view direction
    at angle θ from the source direction (stratified over the bins, uniform in θ within a bin
    and weighted by ``sin θ`` so the bin average is over solid angle), collides at exponential
    free paths, and scatters by HG. At every segment the light the source sends to the ray by
    one more scattering is estimated with one equiangular / HG-peak sample along the whole ray
    (a ray next-event estimator, bounded where a point estimator has a ``1/r²`` singularity);
    the first segment gives the single scattering.

    The medium is infinite and non-absorbing, so a path never ends by itself: when it is farther
    than ``kill_distance`` from the source (default ``T + 4 max(3, 1/(1 − q))``, four transport
    mean free paths) or reaches ``max_orders`` collisions, its expected remaining contribution
    is added from the diffusion Green's function, ``3(1 − q)/(16π² r)`` at the point displaced
    by one transport mean free path along its direction, and the path stops. For orders ≥ 2 the
    source is softened over 0.01 mean free paths (``1/r² → 1/(r² + 0.01²)``) to bound the
    variance of rays grazing it.

    Parameters
    ----------
    T : float
        Optical distance source–observer, > 0.
    q : float
        HG parameter in (0, 1).
    photons : int
        Number of backward paths (≥ 1000).
    seed : int or None
        Seed of :func:`numpy.random.default_rng`; results are reproducible for a given seed,
        photon count and ``chunk``.
    bins : array_like, optional
        Increasing bin edges in radians from 0 to at most π. Default: 0–40° in 0.25°–2.5°
        steps and 40°–180° in 7 wide bins. 80 % of the photons go to the bins within 40°, in
        proportion to their width in θ; the rest equally to the outer bins.
    max_orders : int
        Cap on collisions per path.
    kill_distance : float, optional
        Distance from the source beyond which the diffusion tail replaces the path.
    chunk : int
        Photons simulated at once (memory ~ 100 bytes × chunk).
    method : {"backward", "forward"}
        ``"backward"`` (default): the estimator above. ``"forward"``: photons leave the source
        and a track-length tally in the shell ``r = T(1 ± 0.05)`` estimates the radiance at
        distance T (spherical symmetry), binned by the angle between photon direction and
        radius; no next-event estimation and no diffusion tail (paths stop at
        ``kill_distance``, default ``T + 36``). An independent check (reciprocity) with much
        smaller error bars; its shell averages the field over ±5 % in distance.
    forward_tail : bool
        ``method="forward"`` only: a stopped path adds the light it would still have brought
        back, from the diffusion Green's function (isotropic at the shell, see the Warnings).
        Off by default (the stopped paths' light is then missing, a deficit of about
        ``T / (T + 36)`` of the diffuse light for small q).
    skip_single : bool
        Leave the once-scattered light out of the tallies (both methods): its exact value is
        :func:`single_scattering`, so adding that to the rest gives the whole profile with the
        noise of the multiply scattered light only (a control variate; the noise falls most
        where single scattering dominates, thin media).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    VeilError
        Bad parameters or bins.

    Warnings
    --------
    The diffusion tail is an approximation; it matters most for small q and large T
    (``docs/apsf.md`` compares two kill distances at T = 8, q = 0.7). The estimator's variance
    has a heavy tail — paths that pass close to the source with their direction lined up with it
    carry large weights, increasingly so as q → 1 — so at equal photon counts the error bars at
    q ≥ 0.9 and large T are several times those at q = 0.7, and rare outliers occur.

    References
    ----------
    Veach, E. (1997). Robust Monte Carlo methods for light transport simulation (next-event
    estimation, reciprocity). Kulla, C. & Fajardo, M. (2012). Importance sampling techniques
    for path tracing in participating media (equiangular sampling). EGSR.

    Examples
    --------
    >>> r = monte_carlo(2.0, 0.9, photons=4000, seed=1)
    >>> bool(abs(r.unscattered_fraction - np.exp(-2.0)) < 4 * r.unscattered_error)
    True
    """
    T = check_T(T)
    q = check_q(q)
    photons = check_int(photons, "photons", minimum=1000)
    max_orders = check_int(max_orders, "max_orders", minimum=1)
    chunk = check_int(chunk, "chunk", minimum=1024)
    if seed is not None:
        seed = check_int(seed, "seed", minimum=0)
    edges = _default_bins() if bins is None else angles(bins, "bins")
    if edges.ndim != 1 or edges.size < 2 or edges[0] != 0.0 or edges[-1] > math.pi + 1e-12 \
            or np.any(np.diff(edges) <= 0):
        raise VeilError("bins must be increasing edges in radians starting at 0 and ending at "
                        "most at pi, with at least one bin")
    method = check_choice(method, "method", ("backward", "forward"))
    forward_tail = check_bool(forward_tail, "forward_tail")
    skip_single = check_bool(skip_single, "skip_single")
    lstar = 1.0 / (1.0 - q)
    if kill_distance is not None:
        kill = check_scalar(kill_distance, "kill_distance", low=1.05 * T, low_open=True)
    elif method == "forward":
        kill = T + 36.0
    else:
        kill = T + 4.0 * max(3.0, lstar)
    nb = edges.size - 1
    if method == "forward":
        rng = np.random.default_rng(seed)
        rad, err, unscat_n, mean_steps = _forward_shell(T, q, photons, rng, edges, kill,
                                                        max_orders, chunk, forward_tail,
                                                        skip_single)
        omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        p_un = unscat_n / photons
        return MonteCarloResult(
            T=T, q=q, photons=photons, seed=seed, edges=edges, radiance=rad,
            radiance_error=err, solid_angle=omega,
            scattered_fraction=float(np.sum(rad * omega)),
            scattered_fraction_error=float(np.sqrt(np.sum((err * omega) ** 2))),
            unscattered_fraction=float(p_un),
            unscattered_error=float(math.sqrt(max(p_un * (1 - p_un), 1.0 / photons) / photons)),
            max_orders=max_orders, orders_mean=float(mean_steps))
    inner = edges[1:] <= GLOW_CONE * (1 + 1e-12)
    # Within the cone photons go in proportion to the bin width in θ: the energy of a bin of
    # a glow with a 1/θ cusp is about proportional to it (the L1 measure weighs bins by energy).
    width = np.diff(edges)
    if inner.all() or (~inner).all():
        share = width / width.sum()
    else:
        share = np.where(inner, 0.8 * width / width[inner].sum(), 0.2 / (~inner).sum())
    counts = np.maximum(2, np.floor(share * photons).astype(np.int64))
    bin_of = np.repeat(np.arange(nb), counts)
    rng = np.random.default_rng(seed)
    est = np.empty(bin_of.size)
    unscat = 0
    steps = 0
    tail_c = 3.0 * (1.0 - q) / (16.0 * np.pi ** 2)
    for start in range(0, bin_of.size, chunk):
        bsel = bin_of[start:start + chunk]
        n = bsel.size
        lo, hi = edges[bsel], edges[bsel + 1]
        th = lo + (hi - lo) * rng.random(n)
        wt = np.sin(th) * (hi - lo) / (np.cos(lo) - np.cos(hi))
        vx, vz = np.sin(th), np.cos(th)
        zero = np.zeros(n)
        if skip_single:
            acc = np.zeros(n)
        else:
            acc = _ray_nee(zero, zero, zero, vx, zero, vz, T, q, rng)   # single scattering
        s1 = rng.exponential(size=n)
        unscat += int(np.count_nonzero(s1 > T))
        x, y, z = s1 * vx, zero.copy(), s1 * vz
        dx, dy, dz = vx.copy(), zero.copy(), vz.copy()
        idx = np.arange(n)
        for order in range(2, max_orders + 2):
            # Next-event ray in a direction ω drawn from the mixture ½ HG(about d) +
            # ½ HG(about the source direction ŝ) (multiple importance sampling): the light from
            # the source is concentrated in rays aimed at it, which HG about d alone finds
            # only rarely for strongly forward q.
            sx, sy, sz = -x, -y, T - z
            sn = np.sqrt(sx * sx + sy * sy + sz * sz)
            sx, sy, sz = sx / sn, sy / sn, sz / sn
            to_src = rng.random(idx.size) < 0.5
            ax_, ay_, az_ = (np.where(to_src, sx, dx), np.where(to_src, sy, dy),
                             np.where(to_src, sz, dz))
            wx, wy, wz = _hg_scatter(ax_, ay_, az_, q, rng)
            p_d = hg_mu(np.clip(wx * dx + wy * dy + wz * dz, -1.0, 1.0), q)
            p_s = hg_mu(np.clip(wx * sx + wy * sy + wz * sz, -1.0, 1.0), q)
            c = _ray_nee(x, y, z, wx, wy, wz, T, q, rng, soft=_SOFT) * (p_d / (0.5 * (p_d + p_s)))
            dx, dy, dz = _hg_scatter(dx, dy, dz, q, rng)
            step = rng.exponential(size=idx.size)
            x += step * dx
            y += step * dy
            z += step * dz
            steps += idx.size
            r = np.sqrt(x * x + y * y + (z - T) ** 2)
            stop = r > kill
            if order == max_orders + 1:
                stop[:] = True
            if np.any(stop):
                ex = x[stop] + lstar * dx[stop]
                ey = y[stop] + lstar * dy[stop]
                ez = z[stop] - T + lstar * dz[stop]
                c[stop] += tail_c / np.sqrt(ex * ex + ey * ey + ez * ez)
            acc[idx] += c
            keep = ~stop
            if not keep.all():
                idx = idx[keep]
                x, y, z, dx, dy, dz = x[keep], y[keep], z[keep], dx[keep], dy[keep], dz[keep]
            if idx.size == 0:
                break
        est[start:start + n] = acc * wt * (4.0 * np.pi * T * T)
    rad = np.bincount(bin_of, est, nb) / counts
    second = np.bincount(bin_of, est * est, nb) / counts
    err = np.sqrt(np.maximum(second - rad * rad, 0.0) / (counts - 1))
    omega = 2.0 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    n_tot = bin_of.size
    p_un = unscat / n_tot
    return MonteCarloResult(
        T=T, q=q, photons=int(n_tot), seed=seed, edges=edges, radiance=rad,
        radiance_error=err, solid_angle=omega,
        scattered_fraction=float(np.sum(rad * omega)),
        scattered_fraction_error=float(np.sqrt(np.sum((err * omega) ** 2))),
        unscattered_fraction=float(p_un),
        unscattered_error=float(math.sqrt(max(p_un * (1 - p_un), 1.0 / n_tot) / n_tot)),
        max_orders=max_orders, orders_mean=float(steps / n_tot + 1))
