"""Restoration through a participating medium with depth (SPEC §5 applications).

- :func:`medium` — invert the model of :func:`veil.simulate.medium` (ambient, transmission,
  layered glow).
- :class:`MediumRestoration` — its result (also returned by :func:`veil.restore.dark_channel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _validate
from .._convolution import check_image
from .._dark import airlight
from .._dark import dark_channel as dark_channel_map
from .._depth import check_depth
from .._errors import VeilError
from .._grid import check_glow_scale, downsample, glow_scale, upsample_add
from ..apsf import glow_weights
from ..media import (
    WEATHER_DEFAULTS,
    Medium,
    as_medium,
    default_pixel_angle,
    layer_nodes,
    ray_length,
)
from ..simulate.depth_media import pinhole
from ..simulate.layers import LayeredGlow
from ._common import check_ambient, dcp_transmission, guided_subsample, restore_output
from .blind import restore_blind
from .deconvolution import estimate_noise


@dataclass(frozen=True)
class MediumRestoration:
    """Result of :func:`medium` and :func:`dark_channel` (``return_estimates=True``).

    Attributes
    ----------
    image : ndarray
        The restored image (same shape and dtype family as the input).
    ambient : (C,) ndarray
        The ambient colour used (given, from the medium, or estimated).
    transmission : (H, W, C) ndarray
        Direct transmission ``t_c = exp(−T_c)`` used (0 on the sky). For the dark channel
        prior: its refined transmission, repeated over the channels.
    medium : veil.media.Medium or None
        The medium used (None for the plain dark channel prior).
    distance : (H, W) ndarray or None
        Distance along the ray (m) when depth was given; for a prior-based estimate the
        optical thickness per unit extinction (pseudo-distance ``T / mean(β)``).
    dark : (H, W) ndarray or None
        The dark channel of the input, when the prior was used.
    method : str
        ``"depth"`` (depth and medium), ``"constant"`` (a thin layer of known thickness),
        ``"dark_channel"`` / ``"color_attenuation"`` / ``"haze_lines"`` / ``"sea_thru"``
        (transmission from the prior; ``dark`` holds the color attenuation prior's relative
        depth, the haze-lines' unregularized transmission, or the pixels of Sea-thru's
        backscatter fit), ``"blind"`` (no medium, no depth:
        :func:`veil.restore.estimate_medium` and a data-driven strength).
    multiple_scattering : float
        Weight κ of the multiple-scattering terms that were inverted (1: veil's model, 0:
        single scattering; see :func:`medium`), fitted to the image when ``medium`` was
        given ``multiple_scattering="auto"`` (the default) and a depth map.
    """

    image: np.ndarray
    ambient: np.ndarray
    transmission: np.ndarray
    medium: Any = None
    distance: np.ndarray | None = None
    dark: np.ndarray | None = None
    method: str = "depth"
    multiple_scattering: float = 1.0



#: Glow cap of the dark-channel path (no depth): its transmission τ cannot tell the glow
#: from the veil, and with the surface weights (where most of a surface's light arrives as
#: glow) the inversion for T is flat and unstable, so that path keeps the point-source glow
#: capped at 1.4 e^{−T} that it was tuned with.
DARK_CHANNEL_GLOW_LIMIT: float = 1.4


def _tau_to_T(tau: np.ndarray, q: float, glow_limit: float) -> np.ndarray:
    """Invert the object-light transmission ``τ(T) = e^{−T} + S_eff(T, q)`` for T.

    ``S_eff = min(S, glow_limit · e^{−T})`` with the point-source S of
    :func:`veil.apsf.glow_weights`; τ is made monotone (non-increasing) before the
    inversion, so a flat stretch (where the glow replaces the veil) maps to its smallest T.
    """
    grid = np.geomspace(1e-3, 30.0, 160)
    vals = np.array([math.exp(-T) + min(glow_weights(float(T), q)[1],
                                        glow_limit * math.exp(-T)) for T in grid])
    vals = np.minimum.accumulate(np.minimum(vals, 1.0))
    xs = np.concatenate([[0.0], grid])
    ys = np.concatenate([[1.0], vals])
    # np.interp needs increasing abscissae: T as a function of τ, reversed.
    return np.interp(tau, ys[::-1], xs[::-1])


def _invert_medium(I: np.ndarray, ell: np.ndarray, beta: np.ndarray, beta_b: np.ndarray,
                   amb: np.ndarray, ill: np.ndarray, q: float, model: str,
                   pixel_angle: float | None, layers: int, scale: int, t0: float,
                   iterations: int, glow: bool, glow_limit: float,
                   geometry: Any = None, albedo: Any = None, gain: float = 1.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``I = ι (t f + κ G f) + L (1 − t_B) − κ G L`` for f (κ = ``gain``; 1: the
    model of simulate.medium, 0: single scattering, solved in closed form).

    Preconditioned Richardson iteration ``f ← f + P (y − t f − G f)``: ``P`` divides by the
    per-pixel ``t`` (floored at ``t0``) and subtracts, per depth layer, the exact inverse of
    that layer's low-frequency glow ``−S λ / (t (t + S λ))`` in the DCT basis, blended with
    the layers' (coarse) weights.
    """
    from scipy import fft as sfft

    h, w, nch = I.shape
    # float32 arithmetic above 2^20 pixels (as simulate.medium's precision="auto")
    work: type[np.floating[Any]] = np.float64 if h * w <= 2 ** 20 else np.float32
    I = I.astype(work, copy=False)
    sky = ~np.isfinite(ell)
    ell0: np.ndarray = ell.astype(work)
    ell0[sky] = 0.0
    ell0 = ell0[..., None]

    def transmission(coef: np.ndarray) -> np.ndarray:
        # (H, W, 1) when every channel has the same coefficient (grey media): the
        # exponential once, broadcast in the products below
        c = np.asarray(coef, dtype=work)
        out = np.exp(ell0 * (-c[:1] if np.all(c == c[0]) else -c))
        out[sky] = 0.0
        return out

    t = transmission(beta)
    t_b = t if np.array_equal(beta, beta_b) else transmission(beta_b)  # read only below
    tp = np.maximum(t, work(t0))
    # y = I − L (1 − t_B), in the working precision
    y = np.multiply(1.0 - t_b, np.asarray(amb, dtype=work))
    np.subtract(I, y, out=y)
    if not glow or gain == 0.0 or not np.any(beta > 0) or np.all(sky):
        f = y / (ill * tp)
        _fill_opaque(f, t, t0, sky, I)
        f[sky] = I[sky]
        return f, t
    nodes = layer_nodes(ell, layers)
    # the surface weights of simulate.medium: the pinhole `geometry` of a depth map, or
    # (None) surfaces seen head-on, for a pseudo-distance from the dark channel
    surface = None if albedo is None else (
        *(geometry if geometry is not None else ((1.0, 1.0), (0.0, 0.0))), albedo)
    G = LayeredGlow(ell, (h, w), nodes[:, None] * beta[None, :], nodes, q, model, pixel_angle,
                    scale, glow_limit, surface=surface, flat=geometry is None)
    wbar = G.wbar  # coarse layer weights (K, Hc, Wc)
    # G_d applied to the constant ambient (no full-size pass)
    G.add_ambient(y, np.asarray(amb, np.float64) * gain)  # linear in the ambient: + κ G_d L
    if np.any(ill != 1.0):
        y /= ill
    tk = np.maximum(np.exp(-nodes[:, None] * beta[None, :]), t0)[:, :, None, None]  # (K,C,1,1)
    E = G.eig  # (K, C, Hc, Wc) = S λ
    if gain != 1.0:
        E *= np.float32(gain)
    mu = -E / (tk * np.maximum(tk + E, 0.5 * tk))

    def precondition(r: np.ndarray, inplace: bool = False) -> np.ndarray:
        corr = np.empty((*G.coarse, nch), np.float32)
        spec = sfft.dctn(downsample(r, scale).astype(np.float32), type=2, axes=(0, 1),
                         norm="ortho", workers=-1)
        for c in range(nch):
            layers_c = sfft.idctn(mu[:, c] * spec[None, ..., c], type=2, axes=(1, 2),
                                  norm="ortho", workers=-1)
            corr[..., c] = np.einsum("kij,kij->ij", layers_c, wbar)
        out = np.divide(r, tp, out=r if inplace else None)
        upsample_add(corr, out, scale)
        return out

    f = precondition(y)
    for _ in range(iterations):
        r = t * f
        np.subtract(y, r, out=r)
        # − G f added in place (the glow is linear in its sources): no full-size glow image
        G.add_stacks(r, [G.layer_stack(f[..., c]) * np.float32(-gain) for c in range(nch)])
        f += precondition(r, inplace=True)
    # the object's light arrives as direct light and as glow: τ = t + κ S at the pixel's
    # distance (S interpolated between the layers)
    if np.any((t < t0) & ~sky[..., None]):
        S = np.asarray(G.S)
        if t.shape[-1] == 1 and np.all(S == S[:, :1]):
            # grey: one interpolation over the image for every channel
            tau = t + (gain * np.interp(ell0[..., 0], nodes, S[:, 0]).astype(work))[..., None]
        else:
            tau = np.broadcast_to(t, f.shape).copy()
            for c in range(nch):
                tau[..., c] += gain * np.interp(ell0[..., 0], nodes, S[:, c]).astype(work)
        _fill_opaque(f, tau, t0, sky, I)
    f[sky] = I[sky]
    return f, t


def _fill_opaque(f: np.ndarray, t: np.ndarray, t0: float, sky: np.ndarray,
                 observed: np.ndarray) -> None:
    """Where the object's light transmission ``t < t0`` (``t``: direct plus glow) the
    division by the floor ``t0`` leaves ``f t / t0``, which fades to black as the medium
    leaves no signal; add ``(1 − t / t0) μ``, μ the channel's mean over the pixels restored
    in full, so such pixels fade to the scene's mean colour instead (the estimate under a
    prior of the scene's own statistics; continuous at ``t0``; μ within the range the result
    is clipped to, ``[0, max(1, observed.max())]``). In place."""
    upper: float | None = None
    for c in range(f.shape[-1]):
        tc = t[..., min(c, t.shape[-1] - 1)]  # t may be one channel for all
        low = (tc < t0) & ~sky
        if not low.any():
            continue
        full = (tc >= t0) & ~sky
        if not full.any():
            continue
        if upper is None:
            upper = max(1.0, float(observed.max()))
        mu = min(max(float(np.mean(f[..., c][full])), 0.0), upper)
        f[..., c][low] += (1.0 - tc[low] / t0) * mu


#: Most pixels of the reduced image on which :func:`_fit_multiple_scattering` works.
_FIT_PIXELS = 2 ** 15
#: Depth bins (equal pixel counts) and the percentile of each bin's dark channel it compares.
_FIT_BINS = 16
#: Fewest pixels (with t > 0.05) per bin: a smaller image keeps the model (κ = 1).
_FIT_BIN_PIXELS = 400
_FIT_MIN_BINS = 8
#: Most pixels per bin that the fit compares (evenly spread over the bin).
_FIT_SAMPLES = 1024
_FIT_PERCENTILE = 1.0
#: Weight of "the dark floor is zero" against "the dark floor is the same at every depth".
_FIT_ZERO_WEIGHT = 0.1
#: Range searched for κ (beyond it the data contradict both models).
_FIT_RANGE = (0.0, 2.0)
#: Box (pixels of the reduced image) averaged before the dark floor is taken, by the noise
#: of the restored image relative to the image range (σ / median t): (box, below this).
_FIT_SMOOTH = ((1, 0.05), (3, 0.1), (5, math.inf))


def _fit_multiple_scattering(I: np.ndarray, ell: np.ndarray, beta: np.ndarray,
                             beta_b: np.ndarray, amb: np.ndarray, ill: np.ndarray, q: float,
                             model: str, pixel_angle: float | None, layers: int, t0: float,
                             iterations: int, glow_limit: float,
                             geometry: tuple[tuple[float, float], tuple[float, float]],
                             albedo: Any) -> float:
    """Weight κ of the multiple-scattering terms that the image itself supports.

    The data decide between veil's model (κ = 1: the scene's glow and the veil its surfaces
    withhold) and single scattering (κ = 0: Koschmieder's ``I = J t + L (1 − t)``, or
    Akkaynak–Treibitz under water), or a mixture: a wrong κ leaves (or removes too much)
    veil, ``(κ − κ_true) · (glow − withheld veil) / t``, which grows with distance. So κ is
    the value at which the restored image's dark floor (the 1 % point of its dark
    channel, per depth bin of equal pixel count) is the same at every depth (as Sea-thru's
    backscatter fit and the dark channel prior assume: dark pixels at every distance), with
    a small pull towards a floor of zero (He et al.) where the depths are too alike to tell.
    The restoration is nearly linear in κ, so ``f_κ = f_0 + κ (f_1 − f_0)`` from the two
    inversions on a reduced image (block means, at most :data:`_FIT_PIXELS` pixels) stands in
    for every trial κ. Returns 1 where there is too little to go on (fewer than
    :data:`_FIT_MIN_BINS` bins of :data:`_FIT_BIN_PIXELS` pixels with ``t > 0.05``, or a
    single depth).
    """
    from scipy import ndimage

    h, w, _ = I.shape
    s = max(1, math.ceil(math.sqrt(h * w / _FIT_PIXELS)))
    sky = ~np.isfinite(ell)
    if s > 1:
        small = downsample(I, s)
        # NaN marks the sky: a block with any sky pixel is sky
        ell_s = downsample(np.where(sky, np.nan, ell).astype(np.float32)[..., None], s)[..., 0]
        sky_s = ~np.isfinite(ell_s)
        ell_s = np.where(sky_s, np.inf, ell_s).astype(np.float64)
        (fx, fy), (cx, cy) = geometry
        geometry = ((fx / s, fy / s), ((cx + 0.5) / s - 0.5, (cy + 0.5) / s - 0.5))
        pixel_angle = (default_pixel_angle(w) if pixel_angle is None else pixel_angle) * s
    else:
        small, sky_s, ell_s = I, sky, ell
    hs, ws = small.shape[:2]
    # The glow on a grid twice as coarse where that keeps 64 nodes a side (it is smooth, and
    # the fit needs its level, not its detail).
    scale_s = max(glow_scale((hs, ws)), 2 if min(hs, ws) >= 128 else 1)
    args = (ell_s, beta, beta_b, amb, ill, q, model, pixel_angle, layers,
            scale_s, t0, iterations, True, glow_limit, geometry, albedo)
    f1, t = _invert_medium(small, *args, gain=1.0)
    f0, _ = _invert_medium(small, *args, gain=0.0)
    ok = ~sky_s & (t.mean(axis=-1) > 0.05)
    n_bins = min(_FIT_BINS, int(ok.sum()) // _FIT_BIN_PIXELS)
    if n_bins < _FIT_MIN_BINS:
        return 1.0
    e = ell_s[ok]
    edges = np.quantile(e, np.linspace(0.0, 1.0, n_bins + 1))
    if edges[-1] - edges[0] <= 1e-6 * max(edges[-1], 1e-12):
        return 1.0
    which = np.clip(np.searchsorted(edges, e, side="right") - 1, 0, n_bins - 1)
    order = np.argsort(which, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(which, minlength=n_bins))[:-1])
    groups = [g for g in groups if g.size >= _FIT_BIN_PIXELS // 2]
    if len(groups) < _FIT_MIN_BINS:
        return 1.0
    # Equal samples per bin, spread over each bin's pixels (raster order): one vectorized
    # percentile per trial κ.
    m = min(min(g.size for g in groups), _FIT_SAMPLES)
    take = np.stack([g[np.linspace(0, g.size - 1, m).astype(np.intp)] for g in groups])
    # Noise, amplified by 1 / t, reads as a dark floor that falls with distance: local means
    # over a box as wide as the noise needs (wider boxes raise the floor of far, finely
    # textured surfaces, a bias of their own).
    ratio = float(estimate_noise(small, channel_axis=-1)) / float(np.median(
        t.mean(axis=-1)[ok]))
    box = next((k for k, top in _FIT_SMOOTH if ratio < top), _FIT_SMOOTH[-1][0])
    if box > 1:
        f0 = ndimage.uniform_filter(f0, (box, box, 1), mode="nearest")
        f1 = ndimage.uniform_filter(f1, (box, box, 1), mode="nearest")
    sel = np.flatnonzero(ok.ravel())[take]  # (bins, m) pixel indices
    base = np.moveaxis(f0.reshape(-1, f0.shape[-1])[sel], -1, 0)  # (C, bins, m)
    step = np.moveaxis(f1.reshape(-1, f1.shape[-1])[sel], -1, 0) - base

    def floors(kappas: np.ndarray) -> np.ndarray:
        # (len(kappas), bins): the dark floor of every bin for every trial κ at once
        trial = base[None] + np.asarray(kappas, dtype=np.float64)[:, None, None, None] * step
        dark = trial[:, 0] if trial.shape[1] == 1 else np.minimum.reduce(trial, axis=1)
        return np.percentile(dark, _FIT_PERCENTILE, axis=-1)

    def objective(kappas: np.ndarray) -> np.ndarray:
        floor = floors(kappas)
        return np.var(floor, axis=1) + _FIT_ZERO_WEIGHT * np.mean(floor, axis=1) ** 2

    # A coarse grid, a fine one around its best, a parabola through the fine grid's best three.
    grid = np.linspace(*_FIT_RANGE, 11)
    k0 = float(grid[int(np.argmin(objective(grid)))])
    fine = np.clip(np.linspace(k0 - 0.2, k0 + 0.2, 21), *_FIT_RANGE)
    values = objective(fine)
    i = int(np.clip(np.argmin(values), 1, fine.size - 2))
    y0, y1, y2 = values[i - 1:i + 2]
    curve = y0 - 2.0 * y1 + y2
    kappa = float(fine[int(np.argmin(values))])
    if curve > 0 and fine[i + 1] > fine[i - 1]:
        vertex = fine[i] + 0.5 * (fine[i + 1] - fine[i]) * (y0 - y2) / curve
        kappa = float(np.clip(vertex, fine[i - 1], fine[i + 1]))
    # Its standard error, taking the floors' scatter about the fit as noise (a regression
    # of the floors on their slope in κ): a value within 2 of them of a model (1, then
    # single scattering, 0) is that model, which the data do not contradict.
    below, scatter, above = floors(np.array([kappa - 0.05, kappa, kappa + 0.05]))
    slope = (above - below) / 0.1
    spread = float(np.sum((slope - slope.mean()) ** 2))
    se = math.sqrt(float(np.sum((scatter - scatter.mean()) ** 2)) / max(len(groups) - 2, 1)
                   / max(spread, 1e-300))
    for model_kappa in (1.0, 0.0):
        if abs(kappa - model_kappa) <= 2.0 * se:
            return model_kappa
    return kappa


def medium(
    image: Any,
    medium: Any = None,
    depth: Any = None,
    *,
    camera: Any = None,
    ambient: Any = None,
    layers: int = 8,
    iterations: int = 1,
    t0: float = 0.05,
    deconvolve: bool = True,
    patch: int = 15,
    omega: float = 0.95,
    radius: int = 60,
    eps: float = 1e-3,
    glow_scale: int | str = "auto",
    multiple_scattering: float | str = "auto",
    channel_axis: int | None = -1,
) -> MediumRestoration:
    """Restore a clear image through a participating medium (SPEC §5 applications).

    Inverts the model of :func:`veil.simulate.medium`
    ``I = ι (t f + κ G f) + L (1 − t^B) − κ G L`` (``G`` the layered glow; ``κ = 1`` is
    veil's model, ``κ = 0`` single scattering, Koschmieder's ``I = f t + L (1 − t)``):

    1. **Ambient L** (the veil's radiance in the image) — ``ambient`` if given; else the
       medium's, ``illumination × ambient`` (:func:`veil.media.veil_radiance`); else, with a
       depth map that has sky (inf / NaN), the median colour of the sky pixels; else the
       most opaque pixels: the brightest input pixel among the brightest 0.1 % of the dark
       channel (He et al.).
    2. **Transmission** — from ``depth`` and the medium (``t_c = exp(−β_c ℓ)``, ℓ along the
       ray with ``camera``), or the medium's constant thickness (misty glass); otherwise the
       dark channel prior refined by a guided filter. The prior measures the *object-light*
       transmission ``τ = t + S`` (direct plus forward-scattered light, the veil is
       ``L (1 − τ)``), which is inverted for T through ``τ(T) = exp(−T) + S(T, q)``; the
       channels' T follow the medium's β ratios.
    3. **Ambient term** removed, then **the spread deconvolved**: the glow is low-frequency
       and depth-dependent, so instead of one average kernel the operator is inverted per
       depth layer in the DCT basis (each layer's exact inverse ``1/(t + Sλ)``), blended
       between layers and corrected by ``iterations`` preconditioned Richardson steps
       against the full forward model (so depth edges are handled consistently with the
       simulation).
    4. **How much multiple scattering** — with a depth map, ``multiple_scattering="auto"``
       lets the image decide the weight κ of the glow and of the veil that surfaces
       withhold: a wrong κ leaves a veil that grows (or falls) with distance, so κ is where
       the restored image's dark floor (1 % point of its dark channel per depth bin) is the
       same at every depth, with a weak pull towards zero (the assumptions of He et al.'s
       dark channel prior and of Sea-thru's backscatter fit). Within two standard errors of
       1 (veil's model) or of 0 (single scattering) it is that value. Measured
       (``docs/restoration.md``): 0 on Koschmieder fog and Akkaynak–Treibitz water, 1 on
       veil's own fog on the motorcycle (also with 1–2 % noise) and 0.89–1.09 on five
       bundled images, 0.94–1.28 on the Mitsuba renders (2 on coastal water, where little
       signal is left). On textures without dark pixels (uniform random noise) it has been
       off by 0.1–0.2, which costs veil's own data most of its exact inversion: pass
       ``multiple_scattering=1`` for data known to follow veil's model.

    **Blind** (no medium, no depth, no ambient): the medium is estimated by
    :func:`veil.restore.estimate_medium` and the single-scattering inverse is blended with
    the input, ``out = w J + (1 − w) I``, ``w`` smaller where t is small or uncertain and
    held off globally where the prior does not apply (a coloured horizon radiance, as under
    water) or the estimated haze is of the order of the prior's own bias; the noise gain is
    bounded by 10 (t floored at 0.1). ``layers``, ``iterations``, ``t0``, ``deconvolve``,
    ``omega``, ``radius``, ``eps`` and ``glow_scale`` are not used there.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        Degraded image (dtype kept).
    medium : veil.media.Medium or str, optional
        The medium (or a preset name). ``None``: the blind path above (with ``ambient``
        given: fog-like defaults, q of fog, ι = 1, grey, with the transmission from the
        prior).
    depth : float or (H, W) array_like, optional
        z-depth in metres (inf / NaN = sky: those pixels are returned as observed). Needs a
        medium.
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the distance along the ray.
    ambient : float, sequence or "estimate", optional
        The veil's radiance as it shows in the image (the sky seen through the medium),
        used as given; "estimate" ignores the medium's.
    layers : int, default 8
        Depth layers of the glow operator (as in :func:`veil.simulate.medium`).
    iterations : int, default 1
        Richardson refinement steps (0: the layered inverse only). Noiseless, on the
        motorcycle crop of the tests: 57 dB with 0, 97 dB with 1, 127 dB with 2.
    t0 : float, default 0.05
        Floor of t in the division (noise amplification ≤ 1/t0); pixels whose object light
        (direct plus κ × glow) is below t0 are only partly restored: ``f t / t0`` plus
        ``(1 − t / t0)`` times the channel's mean over the fully restored pixels, so they fade
        to the scene's mean colour rather than to black.
    deconvolve : bool, default True
        Invert the glow; False removes the ambient term only (``(I − L(1 − t^B)) / (ι t)``,
        with the fill of ``t0`` where t is below it).
    patch, omega, radius, eps
        Dark channel prior settings (see :func:`dark_channel`), used without depth.
    glow_scale : int or "auto"
        Coarse-grid factor of the glow (see :func:`veil.simulate.medium`).
    multiple_scattering : float in [0, 2] or "auto", default "auto"
        Weight κ of the multiple-scattering terms (step 4): 1 inverts veil's model exactly
        (what :func:`veil.simulate.medium` renders), 0 is the single-scattering inverse
        ``(I − L (1 − t^B)) / (ι t)`` (with the fill of ``t0``). ``"auto"`` fits it with a
        depth map on images with at least ~3 200 pixels of ``t > 0.05``, and is 1 otherwise
        (smaller images, no depth: the prior's transmission was derived with the model). A
        number is used on every path, also without depth, where the prior's transmission
        still assumes κ = 1. The value used is :attr:`MediumRestoration.multiple_scattering`
        (0 for the blind path, a single-scattering inverse).
    channel_axis : int or None, default -1

    Returns
    -------
    MediumRestoration

    Raises
    ------
    VeilError
        Bad image, depth (shape, negative values), medium or parameters; ``depth`` without a
        medium.

    Notes
    -----
    Weak points: with noise, ``1/t`` amplifies it in the far field (``t0`` bounds it); the
    illumination factor ι is taken from the medium — a wrong ι scales the result; without
    depth the prior's errors (bright objects read as haze) pass into T and the glow inverse.
    The fitted κ assumes dark pixels at every distance: a scene whose far part is uniformly
    bright (snow, a white wall) reads as residual veil and pulls κ towards 0; pass
    ``multiple_scattering=1`` when the data are known to follow veil's model.

    References
    ----------
    K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", TPAMI 2011.
    D. Akkaynak, T. Treibitz, "A revised underwater image formation model", CVPR 2018.
    D. Akkaynak, T. Treibitz, "Sea-thru: a method for removing water from underwater
    images", CVPR 2019 (backscatter from the darkest pixels per depth bin).

    Examples
    --------
    >>> import numpy as np
    >>> from veil.media import Medium
    >>> from veil import simulate
    >>> rng = np.random.default_rng(1)
    >>> clear = rng.random((48, 48, 3))
    >>> fog = Medium(beta=(0.05, 0.05, 0.05), q=0.875, ambient=(0.8, 0.8, 0.8),
    ...              pixel_angle=0.02)
    >>> hazy = simulate.medium(clear, fog, 20.0)
    >>> res = medium(hazy, fog, 20.0)
    >>> bool(np.abs(res.image - clear).max() < 1e-3)
    True
    """
    arr = check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    layers = _validate.check_int(layers, "layers", minimum=1)
    deconvolve = _validate.check_bool(deconvolve, "deconvolve")
    iterations = _validate.check_int(iterations, "iterations", minimum=0)
    t0 = _validate.check_scalar(t0, "t0", low=0.0, high=1.0, low_open=True)
    patch = _validate.check_int(patch, "patch", minimum=1)
    omega = _validate.check_scalar(omega, "omega", low=0.0, high=1.0, low_open=True)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    scale = check_glow_scale(glow_scale, (h, w))
    if isinstance(multiple_scattering, str):
        _validate.check_choice(multiple_scattering, "multiple_scattering", ["auto"])
        kappa: float | None = None
    else:
        kappa = _validate.check_scalar(multiple_scattering, "multiple_scattering", low=0.0,
                                       high=_FIT_RANGE[1])
    if medium is None:
        if depth is not None:
            raise VeilError("depth needs a medium (its extinction β turns depth into "
                            "transmission); pass medium=, e.g. veil.media.preset('fog')")
        med = Medium(beta=(1.0,) * nch, q=WEATHER_DEFAULTS["fog"].q, ambient=(0.8,) * nch,
                     illumination=(1.0,) * nch, name="unknown")
        known_ambient = False
    else:
        med = as_medium(medium)
        known_ambient = med.ambient is not None
    p: dict[str, Any] = med.per_channel(nch)  # None only where the medium has no value
    if med.kind == "lens":
        raise VeilError("restoring a lens blur: use veil.restore.unweather / deconvolve with "
                        "its kernel (restore.medium inverts media with airlight)")

    if medium is None and (ambient is None or (isinstance(ambient, str)
                                               and ambient == "estimate")):
        # blind: strength set from the data (shrinks towards the input where unreliable)
        del layers, iterations, t0, deconvolve, omega, radius, eps, scale
        out, est, _ = restore_blind(f, patch)
        out = np.clip(out, 0.0, max(1.0, float(f.max())))
        res = restore_output(out[..., 0] if gray else out, image, channel_axis)
        return MediumRestoration(
            image=res, ambient=np.asarray(est.medium.ambient, dtype=np.float64),
            transmission=np.repeat(est.transmission[..., None], nch, axis=-1),
            medium=est.medium, distance=est.depth, dark=est.dark, method="blind",
            multiple_scattering=0.0)  # the blind inverse is single scattering
    z = None if depth is None else check_depth(depth, (h, w))
    # 1. Ambient.
    dark = None
    if isinstance(ambient, str):
        _validate.check_choice(ambient, "ambient", ["estimate"])
        known_ambient = False
        ambient = None
    if ambient is not None:
        amb = check_ambient(ambient, nch)
    elif known_ambient:
        amb = p["veil"]  # the veil's radiance: ambient × illumination (media.veil_radiance)
    else:
        sky = None if z is None else ~np.isfinite(np.broadcast_to(z, (h, w)))
        if sky is not None and sky.any():
            amb = np.median(f[sky], axis=0)
        else:
            dark = dark_channel_map(f, patch)
            amb = airlight(f, dark, 0.001)
    # 2. Transmission (as a distance map ℓ and per-channel extinction).
    if p["thickness"] is not None:
        T = p["thickness"]
        ell = np.ones((h, w))
        beta, beta_b, method = T, T, "constant"
        geometry = None
    elif z is not None:
        geometry = pinhole((h, w), med.pixel_angle, camera)
        ell = np.broadcast_to(np.asarray(ray_length(z, (h, w), camera), float), (h, w))
        beta, beta_b, method = p["beta"], p["beta_b"], "depth"
    else:
        sub = guided_subsample("auto", (h, w), radius)
        if dark is None:
            dark = dark_channel_map(f, patch)
        tau = dcp_transmission(f, amb, patch, omega, True, radius, eps, sub)
        tau = np.clip(tau, 1e-3, 1.0)
        bmean = float(np.mean(p["beta"])) if np.any(p["beta"] > 0) else 1.0
        ratio = p["beta"] / bmean if np.any(p["beta"] > 0) else np.ones(nch)
        limit = min(med.glow_limit, DARK_CHANNEL_GLOW_LIMIT)
        Tref = _tau_to_T(tau, med.q, limit) if deconvolve else -np.log(tau)
        ell = Tref  # pseudo-distance: optical thickness per unit of mean extinction
        beta = ratio
        beta_b = p["beta_b"] / bmean if np.any(p["beta"] > 0) else ratio
        method = "dark_channel"
        geometry = None
    glow_limit = limit if method == "dark_channel" else med.glow_limit
    ell = np.asarray(ell, dtype=np.float64)
    beta, beta_b = np.asarray(beta, float), np.asarray(beta_b, float)
    albedo = p["albedo"] if method == "depth" else None
    if kappa is None:
        # "auto": fitted where a depth map gives the distances to compare; the model (1)
        # elsewhere (the prior's transmission was derived with it).
        kappa = 1.0
        if method == "depth" and deconvolve and np.any(beta > 0) and geometry is not None:
            kappa = _fit_multiple_scattering(
                np.asarray(f, dtype=np.float64), np.broadcast_to(ell, (h, w)), beta, beta_b, amb,
                p["illum"], med.q, med.model, med.pixel_angle, layers, t0, iterations,
                glow_limit, geometry, albedo)
    out, t = _invert_medium(f, ell, beta, beta_b, amb, p["illum"], med.q, med.model,
                            med.pixel_angle, layers, scale, t0, iterations, deconvolve,
                            glow_limit, geometry, albedo, gain=kappa)
    np.clip(out, 0.0, max(1.0, float(f.max())), out=out)
    res = out[..., 0] if gray else out
    res = restore_output(res, image, channel_axis)
    if t.shape[-1] != nch:
        t = np.broadcast_to(t, (h, w, nch)).copy()
    return MediumRestoration(image=res, ambient=np.asarray(amb, dtype=np.float64),
                             transmission=t, medium=med,
                             distance=None if method == "constant" else np.asarray(ell),
                             dark=dark, method=method,
                             multiple_scattering=kappa if deconvolve else 0.0)

