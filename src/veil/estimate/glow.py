"""Weather from one night image: (T, q) from the glow around point lights (SPEC §4)."""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .. import _validate
from .._convolution import check_image
from .._errors import VeilError
from ..apsf import GLOW_CONE, calibrated_range
from ..media import default_pixel_angle
from ..restore import estimate_noise
from ..simulate import glow as render_glow

#: Most lights found automatically (the brightest ones).
MAX_LIGHTS = 8


@dataclass(frozen=True)
class GlowEstimate:
    """Weather parameters from the glow around point lights (:func:`from_glow`).

    Attributes
    ----------
    T, q : float
        Optical thickness and forward-scattering parameter.
    T_se, q_se : float
        Standard errors from the Jacobian (``inf`` when undetermined).
    lights : (n, 2) ndarray
        (row, col) of the lights used.
    intensities : (n,) ndarray
        Their fitted intensities (total flux before scattering).
    background : float
        The fitted constant background around the lights.
    residual : float
        RMS of the residuals in noise units (about 1 when the model explains the glow).
    determined : bool
        Whether the fit determines both parameters.
    reason : str
        Why not (empty when determined).
    """

    T: float
    q: float
    T_se: float
    q_se: float
    lights: np.ndarray
    intensities: np.ndarray
    background: float
    residual: float
    determined: bool
    reason: str

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (arrays as lists, for JSON)."""
        out = dict(asdict(self))
        out["lights"] = np.asarray(self.lights).tolist()
        out["intensities"] = np.asarray(self.intensities).tolist()
        return out


def find_lights(gray: np.ndarray, threshold: float = 0.95,
                max_lights: int = MAX_LIGHTS) -> np.ndarray:
    """(row, col) of point lights: the brightest pixel of each connected region at or
    above ``threshold`` × the image's peak, brightest first, at most ``max_lights``.

    Examples
    --------
    >>> import numpy as np
    >>> night = np.zeros((32, 32)); night[8, 9] = 1.0; night[20, 25] = 0.99
    >>> find_lights(night).tolist()
    [[8, 9], [20, 25]]
    """
    from scipy import ndimage

    gray = _validate.as_float_image(gray, "gray", min_ndim=2, max_ndim=2)
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0,
                                       low_open=True)
    max_lights = _validate.check_int(max_lights, "max_lights", minimum=1)
    peak = float(gray.max())
    if peak <= 0:
        return np.zeros((0, 2), dtype=np.intp)
    labels, n = ndimage.label(gray >= threshold * peak)
    if n == 0:
        return np.zeros((0, 2), dtype=np.intp)
    pos = ndimage.maximum_position(gray, labels, index=np.arange(1, n + 1))
    vals = np.array([gray[p] for p in pos])
    order = np.argsort(-vals, kind="stable")[:max_lights]
    return np.array([pos[i] for i in order], dtype=np.intp).reshape(-1, 2)


def _signal_noise(resid: np.ndarray, glow_part: np.ndarray, near: np.ndarray,
                  sigma: float) -> np.ndarray | None:
    """Per-pixel noise ``sqrt(σ² + k s)`` where the residual's roughness grows with the glow.

    The noise is read off the residual's pixel-to-pixel roughness (the residual minus the
    mean of its four neighbours: a smooth misfit of the model cancels there, noise does not;
    variance ``1.25 σ²`` for white noise) in eight bins of the fitted glow ``s``, as robust
    (MAD) standard deviations, and a Poisson–Gaussian variance ``σ² + k s`` (k ≥ 0) is fitted
    to the bins. ``None`` where the noise does not grow with the glow (σ at the brightest
    bin below 1.5 × the background's σ): the constant σ stands.
    """
    h, w = near.shape
    img = np.full((h, w), np.nan)
    img[near] = resid
    pad = np.pad(img, 1, constant_values=np.nan)
    nb = (pad[:-2, 1:-1] + pad[2:, 1:-1] + pad[1:-1, :-2] + pad[1:-1, 2:]) / 4.0
    rough = (img - nb)[near]
    ok = np.isfinite(rough)
    if ok.sum() < 200:
        return None
    s = np.maximum(glow_part, 0.0)
    edges = np.quantile(s[ok], np.linspace(0.0, 1.0, 9))
    level, var = [], []
    for a, b in itertools.pairwise(edges):
        m = ok & (s >= a) & (s <= b)
        if m.sum() < 20:
            continue
        mad = np.median(np.abs(rough[m] - np.median(rough[m])))
        level.append(float(np.mean(s[m])))
        var.append((1.4826 * mad) ** 2 / 1.25)
    if len(level) < 3:
        return None
    lv, vv = np.asarray(level), np.asarray(var)
    # least squares of var = σ0² + k·s with σ0² ≥ σ², k ≥ 0 (the image's σ stays the floor)
    k = max(float(np.sum((lv - lv.mean()) * (vv - vv.mean()))
                  / max(np.sum((lv - lv.mean()) ** 2), 1e-300)), 0.0)
    s0 = max(float(vv.mean() - k * lv.mean()), sigma * sigma)
    if s0 + k * lv.max() < (1.5 * sigma) ** 2:
        return None
    return np.sqrt(s0 + k * s)


def from_glow(
    image: Any,
    lights: Any = None,
    *,
    model: str = "calibrated",
    pixel_angle: float | None = None,
    radius: int | None = None,
    threshold: float = 0.95,
    T_range: tuple[float, float] | None = None,
    q_range: tuple[float, float] | None = None,
    noise: float | None = None,
    borders: str = "cut",
    channel_axis: int | None = -1,
) -> GlowEstimate:
    """Estimate the weather (T, q) from the glow around point lights in one night image.

    Narasimhan & Nayar's use of the APSF: a point light seen through a scattering medium
    keeps the unscattered fraction ``e^{−T}`` in its own pixel and spreads the scattered
    light as the glow ``S(T, q) h_{T,q}``; the ratio of the two fixes T and the glow's
    shape fixes q. The image is modelled, within ``radius`` pixels of every light, as
    ``b + Σ_i I_i (h_{T,q} * δ_i)`` (b off the lights' own pixels) — the operator of
    :func:`veil.simulate.glow` (coarse glow grid and all), with the glow cut off at the
    frame as in a camera (``borders="cut"``) or mirrored at it as :func:`veil.simulate.glow`
    renders it (``borders="reflect"``) — with the background ``b`` and the intensities
    ``I_i`` solved linearly for every trial (T, q), and (T, q) fitted by
    :func:`scipy.optimize.least_squares` from the three best points of a coarse grid
    (geometric in T and in 1 − q).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        The night image (colour: the channels' mean is used; the glow is the same in each).
    lights : (n, 2) array_like, optional
        (row, col) of the lights; ``None``: found automatically (:func:`find_lights`: the
        brightest pixel of each region above ``threshold`` × the peak, at most
        :data:`MAX_LIGHTS`).
    model : str
        Kernel model (as in :func:`veil.simulate.glow`).
    pixel_angle : float, optional
        Radians per pixel; ``None``: :func:`veil.media.default_pixel_angle` of the width.
    radius : int, optional
        Pixels around each light used in the fit; default half the smaller side (at most
        128): broad halos need the room (against Monte Carlo glow, 21 of 23 cases within
        10 % in T and 0.03 in q with it, docs/weather.md; 13 of 23 with a quarter of the
        side, against a noisier oracle).
    threshold : float
        Light detection threshold (fraction of the peak), in (0, 1].
    T_range, q_range : (float, float), optional
        Search ranges; default the calibrated range of :mod:`veil.apsf`.
    noise : float, optional
        Noise σ (float units), the same at every pixel. ``None``: read off the image
        (:func:`veil.restore.estimate_noise`), and where the fit's residual shows noise that
        grows with the glow — a camera's shot noise, a renderer's sampling noise near a
        lamp — a Poisson–Gaussian ``σ_i² = σ² + k s_i`` of the fitted glow ``s_i`` (k from
        the residual's pixel-to-pixel roughness, in which a smooth misfit cancels), then
        one more fit weighted by it; the standard errors and ``residual`` follow it.
    borders : {"cut", "reflect"}
        ``"cut"`` (default): the frame cuts the glow off, as in a camera image (the model's
        glow is rendered on a padded canvas so that no mirrored glow reaches the fitted
        pixels). ``"reflect"``: the glow is mirrored at the image's borders, as
        :func:`veil.simulate.glow` renders it — for images made by veil.
    channel_axis : int or None

    Returns
    -------
    GlowEstimate

    Raises
    ------
    VeilError
        Bad image or parameters, no light found, lights outside the image.

    Notes
    -----
    Weak points: the background is taken as constant near the lights (a textured scene
    under the glow biases q); saturated lights (8-bit images) lose the direct fraction,
    which biases T high; the lights must be points (a lamp wider than a pixel reads as a
    glow).

    Measured on Mitsuba 3 renders of a small lamp in an unbounded medium
    (``benchmarks/glow_validation.py``, docs/weather.md), with the defaults: |ΔT|/T
    0.7–2.4 %, |Δq| ≤ 0.009 for T = 0.5–4, g = 0.8–0.95; a broad halo (T = 2, g = 0.7)
    misses q by 0.039 (ΔT 9 %).

    References
    ----------
    S. G. Narasimhan and S. K. Nayar, "Shedding light on the weather", CVPR 2003.

    Examples
    --------
    >>> import numpy as np
    >>> from veil import simulate
    >>> night = np.full((96, 96), 0.02); night[40, 50] = 1.0
    >>> foggy = simulate.glow(night, 2.5, 0.85, lights=[(40, 50)], precision="double")
    >>> est = from_glow(foggy, lights=[(40, 50)], noise=1e-4, borders="reflect")
    >>> round(est.T, 2), round(est.q, 3)
    (2.5, 0.85)
    """
    from scipy.optimize import least_squares

    arr = check_image(image, channel_axis, dtype=np.float64)
    gray = arr if arr.ndim == 2 else arr.mean(axis=-1)
    h, w = gray.shape
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0, low_open=True)
    borders = _validate.check_choice(borders, "borders", ("cut", "reflect"))
    (dt_lo, dt_hi), (dq_lo, dq_hi) = calibrated_range()
    T_range = (dt_lo, dt_hi) if T_range is None else T_range
    q_range = (dq_lo, dq_hi) if q_range is None else q_range
    t_lo = _validate.check_scalar(T_range[0], "T_range[0]", low=0.0, low_open=True)
    t_hi = _validate.check_scalar(T_range[1], "T_range[1]", low=t_lo, low_open=True)
    q_lo = _validate.check_scalar(q_range[0], "q_range[0]", low=0.0, high=1.0, low_open=True)
    q_hi = _validate.check_scalar(q_range[1], "q_range[1]", low=q_lo, high=1.0,
                                  low_open=True, high_open=True)
    pa = default_pixel_angle(w) if pixel_angle is None else _validate.check_scalar(
        pixel_angle, "pixel_angle", low=0.0, low_open=True)
    rad = min(128, max(4, min(h, w) // 2)) if radius is None else _validate.check_int(
        radius, "radius", minimum=1)
    if lights is None:
        pts = find_lights(gray, threshold)
        if pts.shape[0] == 0:
            raise VeilError("no light found in the image (no pixel above threshold × peak); "
                            "pass lights=[(row, col), ...]")
    else:
        pts = np.asarray(lights, dtype=float)
        if pts.ndim == 1 and pts.size == 2:
            pts = pts[None]
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
            raise VeilError(f"lights must be an (n, 2) array of (row, col), got shape "
                            f"{pts.shape}")
        _validate.check_finite(pts, "lights")
        pts = np.rint(pts).astype(np.intp)
        if np.any((pts[:, 0] < 0) | (pts[:, 0] >= h) | (pts[:, 1] < 0) | (pts[:, 1] >= w)):
            raise VeilError(f"lights must lie inside the image (rows 0..{h - 1}, cols "
                            f"0..{w - 1})")
    if noise is None:
        sigma = max(float(estimate_noise(gray, channel_axis=None)), 1e-6 * float(np.ptp(gray))
                    + 1e-12)
    else:
        sigma = max(_validate.check_scalar(noise, "noise", low=0.0), 1e-12)
    rows, cols = np.mgrid[0:h, 0:w]
    near = np.zeros((h, w), bool)
    for r, c in pts:
        near |= (rows - r) ** 2 + (cols - c) ** 2 <= rad * rad
    data = gray[near]

    # A camera's frame cuts the glow off; simulate.glow reflects it at the borders. For
    # borders="cut" the glow is rendered on the image padded so that every light is at least
    # `margin` pixels from the canvas's edge: a mirrored light is then farther than the
    # kernel's reach from every fitted pixel (each within `rad` of a light), so no mirrored
    # glow enters the fit.
    reach = math.ceil(GLOW_CONE / pa)
    margin = (reach + rad) // 2 + 1 if borders == "cut" else 0
    top = max(0, margin - int(pts[:, 0].min()))
    left = max(0, margin - int(pts[:, 1].min()))
    bottom = max(0, margin - (h - 1 - int(pts[:, 0].max())))
    right = max(0, margin - (w - 1 - int(pts[:, 1].max())))
    unit = np.zeros((h + top + bottom, w + left + right))
    frame = (slice(top, top + h), slice(left, left + w))

    # The background term: constant, but not at the lights' own pixels (simulate.glow
    # replaces them by the light; a light's pixel is light, not scene).
    flat = np.ones((h, w))
    flat[pts[:, 0], pts[:, 1]] = 0.0
    background = flat[near]

    def basis(T: float, q: float) -> np.ndarray:
        cols_ = [background]
        for r, c in pts:
            at = (int(r) + top, int(c) + left)
            unit[at] = 1.0
            spread = render_glow(unit, T, q, lights=[at], model=model, pixel_angle=pa,
                                 precision="double")
            unit[at] = 0.0
            cols_.append(spread[frame][near])
        return np.stack(cols_, axis=1)

    # Per-pixel noise σ_i: the image's noise (read off its background) at first; where the
    # fit's residual shows noise that grows with the glow (a camera's shot noise, a render's
    # sampling noise near a lamp), a Poisson–Gaussian model σ_i² = σ² + k·s_i of the fitted
    # glow s_i, and one more fit with those weights (_signal_noise).
    scale = np.full(data.shape, sigma)

    def solve(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        A = basis(float(x[0]), float(x[1])) / scale[:, None]
        coef = np.linalg.lstsq(A, data / scale, rcond=None)[0]
        return A @ coef - data / scale, coef

    lo, hi = np.array([t_lo, q_lo]), np.array([t_hi, q_hi])
    # The start grid is geometric in T and in 1 − q (the glow's shape changes fastest as
    # q → 1); the fit starts from the three best grid points and keeps the best optimum, so
    # a grid point in a neighbouring basin does not decide the result.
    grid = [(t, q) for t in np.geomspace(t_lo, t_hi, 7)
            for q in 1.0 - np.geomspace(1.0 - q_lo, 1.0 - q_hi, 6)]
    costs = [float(np.sum(solve(np.array(g))[0] ** 2)) for g in grid]
    fits = []
    for start in np.argsort(costs, kind="stable")[:3]:
        x0 = np.clip(np.array(grid[int(start)]), lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
        fits.append(least_squares(lambda x: solve(x)[0], x0, bounds=(lo, hi),
                                  x_scale=np.array([1.0, 0.05]), diff_step=1e-4, max_nfev=60))
    res = min(fits, key=lambda fit: float(fit.cost))
    resid, coef = solve(res.x)
    if noise is None:
        # the fitted glow: the model (data + residual) less its background
        glow_part = data + resid * sigma - coef[0] * background
        per_pixel = _signal_noise(resid * sigma, glow_part, near, sigma)
        if per_pixel is not None:
            scale = per_pixel
            x0 = np.clip(res.x, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
            res = least_squares(lambda x: solve(x)[0], x0, bounds=(lo, hi),
                                x_scale=np.array([1.0, 0.05]), diff_step=1e-4, max_nfev=60)
            resid, coef = solve(res.x)
    m = resid.size
    s = float(np.sqrt(np.sum(resid**2) / max(m - 2 - coef.size, 1)))
    jac = np.asarray(res.jac)
    ok, reason = True, ""
    try:
        cov = np.linalg.inv(jac.T @ jac) * max(s, 1.0) ** 2
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(2, np.inf)
        ok, reason = False, "the glow does not determine (T, q) (singular Jacobian)"
    edge = np.isclose(res.x, lo, rtol=0, atol=1e-3 * (hi - lo)) | np.isclose(
        res.x, hi, rtol=0, atol=1e-3 * (hi - lo))
    if ok and np.any(edge):
        ok, reason = False, ("the optimum is at the edge of the search range (T_range, "
                             "q_range)")
    if ok and s > 3.0:
        ok, reason = False, (f"poor fit (RMS residual {s:.3g} noise units): the lights may "
                             "be saturated or not points, or the background not constant")
    if ok and (se[0] > 0.25 * res.x[0] or se[1] > 0.05):
        ok, reason = False, f"weakly determined: T ±{se[0]:.2g}, q ±{se[1]:.2g}"
    return GlowEstimate(T=float(res.x[0]), q=float(res.x[1]), T_se=float(se[0]),
                        q_se=float(se[1]), lights=pts.copy(), intensities=coef[1:].copy(),
                        background=float(coef[0]), residual=s, determined=ok, reason=reason)
