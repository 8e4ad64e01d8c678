"""Blind single-image estimation of a medium, and the restoration that holds off its own
estimate where it is unreliable (SPEC §5 applications).

- :func:`estimate_medium` — horizon radiance, transmission, depth (relative, or metric with a
  depth map) and their uncertainties from one image (dark channel prior, Koschmieder).
- :class:`MediumEstimate` — its result.
- :func:`restore_blind` (private to the package) — the data-driven strength used by
  :func:`veil.restore.medium` when neither a medium nor a depth is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _validate
from .._convolution import check_image
from .._depth import check_depth
from .._guided import auto_subsample, guided_filter
from ..media import WEATHER_DEFAULTS, Medium, ray_length

# Spread of the dark channel of haze-free images (He, Sun & Tang 2009, Fig. 5: ~90 % of the
# pixels of outdoor images have dark channel below 25/255): the relative error of the prior's
# transmission, ``t_est = t (1 − dark(J / L))``.
PRIOR_SPREAD = 0.1
# Transmissions below this carry too little of the scene to invert (noise gain 1 / t).
_T_FLOOR = 0.1


@dataclass(frozen=True)
class MediumEstimate:
    """Result of :func:`estimate_medium`.

    Attributes
    ----------
    medium : veil.media.Medium
        Horizon radiance ``ambient`` (per channel) and extinction ``beta``: metric (m⁻¹) when
        a depth was given, else 1 per unit of the relative depth (so ``depth`` and ``beta``
        reproduce ``transmission``). ``q`` is the fog preset's (not identifiable from one
        image).
    transmission : (H, W) ndarray
        The object-light transmission ``t`` (one map for all channels: the prior cannot
        separate per-channel extinction).
    transmission_std : (H, W) ndarray
        Its standard deviation from the prior's spread and the ambient's uncertainty.
    depth : (H, W) ndarray
        ``−ln t`` (relative optical depth) without a depth map; ``−ln t / β`` in metres
        with one (the depth from haze).
    depth_std : (H, W) ndarray
        Its standard deviation (``σ_t / t``, divided by β when metric).
    ambient_std : (C,) ndarray
        Standard deviation of the horizon radiance over the most opaque pixels.
    visibility : float or None
        Koschmieder visibility ``3.912 / β`` (m) when a depth was given.
    dark : (H, W) ndarray
        The dark channel of ``I / L`` (the prior's haze, ``t = 1 − ω · dark``).
    """

    medium: Medium
    transmission: np.ndarray
    transmission_std: np.ndarray
    depth: np.ndarray
    depth_std: np.ndarray
    ambient_std: np.ndarray
    visibility: float | None
    dark: np.ndarray


def _auto_patch(shape: tuple[int, int]) -> int:
    # the paper's 15 px; on images under 60 px a side, a quarter of the shorter side (odd)
    return int(np.clip((min(shape) // 4) | 1, 1, 15))


def _channel_min(f: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    # a reduction over slices: much faster than a strided min over the last axis
    chans = [f[..., c] if scale is None else f[..., c] / scale[c] for c in range(f.shape[-1])]
    return np.minimum.reduce(chans)


def _estimate(f: np.ndarray, patch: int, omega: float, fraction: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ambient, its std, transmission, its std and the dark channel of I / L."""
    from scipy import ndimage

    h, w, _ = f.shape
    # L is a robust statistic: on large images, search every other pixel (a quarter the work)
    step = 2 if h * w > 2 ** 18 else 1
    sub = f[::step, ::step]
    dark_sub = ndimage.minimum_filter(_channel_min(sub), size=max(1, patch // step | 1),
                                      mode="nearest")
    n = min(max(8, round(fraction * dark_sub.size)), dark_sub.size)
    idx = np.argpartition(dark_sub.reshape(-1), dark_sub.size - n)[-n:]
    opaque = sub.reshape(-1, f.shape[-1])[idx].astype(np.float64)
    # the brighter half of the most opaque pixels: robust against a single hot pixel
    bright = opaque[np.argsort(opaque.sum(axis=-1))[n // 2:]]
    amb = np.maximum(bright.mean(axis=0), 1e-3)
    amb_std = bright.std(axis=0)
    dark = ndimage.minimum_filter(_channel_min(f, amb.astype(f.dtype)), size=patch,
                                  mode="nearest")
    raw = 1.0 - omega * dark
    radius = max(4, 4 * patch)
    guide = f if f.shape[-1] == 3 else f.mean(axis=-1)
    t = guided_filter(guide, raw, radius, 1e-3, subsample=auto_subsample((h, w), radius))
    t = np.clip(t, 1e-3, 1.0)
    rel_amb = float(np.max(amb_std / amb))
    t_std = np.sqrt((PRIOR_SPREAD * t) ** 2 + (rel_amb * (1.0 - t)) ** 2)
    return amb, amb_std, t, t_std, dark


def estimate_medium(
    image: Any,
    depth: Any = None,
    *,
    camera: Any = None,
    patch: int | str = "auto",
    omega: float = 0.95,
    fraction: float = 0.001,
    channel_axis: int | None = -1,
) -> MediumEstimate:
    """Estimate the medium, transmission and depth from one hazy image.

    1. **Horizon radiance L** — the mean of the brighter half of the most opaque pixels
       (the brightest ``fraction`` of the dark channel, He, Sun & Tang 2009 §4.4); its
       spread there is ``ambient_std``.
    2. **Transmission** — the dark channel prior ``t = 1 − ω · dark(I / L)`` refined by a
       guided filter (He, Sun & Tang 2013). Its uncertainty follows the prior's spread
       (the dark channel of clear images, about 0.1 of L) and that of L:
       ``σ_t = sqrt((0.1 t)² + (σ_L / L)² (1 − t)²)``.
    3. **Depth** — without a depth map the relative optical depth ``−ln t``; with one, the
       extinction β from Koschmieder's law ``t = exp(−β ℓ)`` (the median of ``−ln t / ℓ``
       over pixels with 0.05 < t < 0.95, ℓ the distance along the ray with ``camera``),
       the visibility ``3.912 / β`` and the metric depth from haze ``−ln t / β``.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        Hazy image (uint8 / uint16 / float).
    depth : float or (H, W) array_like, optional
        z-depth in metres (inf / NaN: sky, left out of the fit).
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the distance along the ray.
    patch : int or "auto", default "auto"
        Dark channel window (``"auto"``: 15, or a quarter of the shorter side if smaller).
    omega : float, default 0.95
        Fraction of the haze the prior attributes to the medium, in (0, 1].
    fraction : float, default 0.001
        Brightest fraction of the dark channel searched for L, in (0, 1].
    channel_axis : int or None, default -1

    Returns
    -------
    MediumEstimate

    Raises
    ------
    VeilError
        Bad image, depth (shape, negative values) or parameters.

    Notes
    -----
    q (the forward-scattering asymmetry) and per-channel extinction ratios are not
    identifiable from one image with the prior: q is the fog preset's, β is grey. The
    prior over-estimates the haze on bright, colourless objects (white walls, snow).

    References
    ----------
    K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", CVPR 2009
    and TPAMI 33(12), 2011. K. He, J. Sun, X. Tang, "Guided image filtering", TPAMI 35(6),
    2013. H. Koschmieder, "Theorie der horizontalen Sichtweite", Beitr. Phys. freien Atm. 12,
    1924.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.6
    >>> clear[::2, ::2, 0] = 0.0
    >>> t = np.linspace(0.3, 0.9, 64)[None, :, None]
    >>> hazy = clear * t + 0.8 * (1 - t)
    >>> est = estimate_medium(hazy)
    >>> bool(np.allclose(est.medium.ambient, 0.8 * (1 - 0.3) + 0.3 * clear.max(), atol=0.1))
    True
    """
    arr = check_image(image, channel_axis)
    f = arr[..., None] if arr.ndim == 2 else arr
    h, w, nch = f.shape
    # float32 arithmetic above 2^20 pixels (as simulate.medium's precision="auto")
    f = np.asarray(f, dtype=np.float64 if h * w <= 2 ** 20 else np.float32)
    if isinstance(patch, str):
        _validate.check_choice(patch, "patch", ["auto"])
        patch = _auto_patch((h, w))
    patch = _validate.check_int(patch, "patch", minimum=1)
    omega = _validate.check_scalar(omega, "omega", low=0.0, high=1.0, low_open=True)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    z = None if depth is None else check_depth(depth, (h, w))
    amb, amb_std, t, t_std, dark = _estimate(f, patch, omega, fraction)
    rel_depth = -np.log(t)
    rel_std = t_std / t
    q = WEATHER_DEFAULTS["fog"].q
    if z is None:
        med = Medium(beta=(1.0,) * nch, q=q, ambient=tuple(float(a) for a in amb),
                     illumination=(1.0,) * nch,
                     name="estimated")
        return MediumEstimate(medium=med, transmission=t, transmission_std=t_std,
                              depth=rel_depth, depth_std=rel_std, ambient_std=amb_std,
                              visibility=None, dark=dark)
    ell = np.broadcast_to(np.asarray(ray_length(z, (h, w), camera), float), (h, w))
    ok = np.isfinite(ell) & (ell > 0) & (t > 0.05) & (t < 0.95)
    beta = float(np.median(rel_depth[ok] / ell[ok])) if ok.any() else 0.0
    beta = max(beta, 1e-9)
    med = Medium(beta=(beta,) * nch, q=q, ambient=tuple(float(a) for a in amb),
                 illumination=(1.0,) * nch,
                 name="estimated")
    return MediumEstimate(medium=med, transmission=t, transmission_std=t_std,
                          depth=rel_depth / beta, depth_std=rel_std / beta,
                          ambient_std=amb_std, visibility=3.912 / beta, dark=dark)


def _grey_strength(amb: np.ndarray) -> float:
    """Global strength from the greyness ``min(L) / max(L)`` of the horizon radiance.

    The prior's single transmission holds for wavelength-independent extinction (fog,
    haze: a grey or near-grey L); a strongly coloured L (water, where red is lost first)
    means per-channel extinction the prior cannot see, so the inverse is held off: full
    strength from greyness 0.9, none below 0.75.
    """
    grey = float(np.min(amb) / max(float(np.max(amb)), 1e-6))
    return float(np.clip((grey - 0.75) / 0.15, 0.0, 1.0))


def _haze_strength(t: np.ndarray) -> float:
    """Global strength from the mean estimated haze ``h = mean(1 − t)``.

    The prior's estimate ``1 − t (1 − dark(J / L))`` is biased up by the clear scene's own
    dark channel (0.1–0.2 for bright, colourful scenes): an estimated haze of that order is
    mostly bias, so the inverse is held off: none below h = 0.2, full from 0.35.
    """
    haze = float(np.mean(1.0 - t))
    return float(np.clip((haze - 0.2) / 0.15, 0.0, 1.0))


def restore_blind(f: np.ndarray, patch: int | str = 15
                  ) -> tuple[np.ndarray, MediumEstimate, np.ndarray]:
    """Blind restoration that shrinks towards the input where the estimate is unreliable.

    ``J = (I − L (1 − t̃)) / t̃`` with ``t̃ = max(t, 0.1)``, blended per pixel with the
    input, ``out = w J + (1 − w) I``, by ``w = s · t² / (t² + σ_t²)`` (a Wiener-type weight
    on the estimate's own uncertainty, tapered to 0 below ``t = 0.1`` where the noise gain
    ``1 / t`` dominates) and the global strength ``s`` (the product of
    :func:`_grey_strength` and :func:`_haze_strength`). Returns the image, the estimate and
    the weight.
    """
    h, w = f.shape[:2]
    f = np.asarray(f, dtype=np.float64 if h * w <= 2 ** 20 else np.float32)
    est = estimate_medium(f, patch=patch)
    amb = np.asarray(est.medium.ambient, dtype=f.dtype)
    t = est.transmission.astype(f.dtype, copy=False)
    weight = t ** 2 / (t ** 2 + est.transmission_std.astype(f.dtype, copy=False) ** 2)
    weight *= f.dtype.type(_grey_strength(amb) * _haze_strength(t))
    weight = np.where(t < _T_FLOOR, weight * t / _T_FLOOR, weight)
    # w J + (1 − w) I = I + w (1 / t̃ − 1) (I − L)
    gain = weight * (1.0 / np.maximum(t, _T_FLOOR) - 1.0)
    out = f + (f - amb) * gain[..., None]
    return out, est, weight
