"""Single-image priors for dehazing, the baselines veil's restoration is compared with: the
dark channel prior (He, Sun & Tang; SPEC §5.1) and the color attenuation prior (Zhu, Mai &
Shao)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _validate
from .._convolution import check_image
from .._dark import airlight
from .._dark import dark_channel as dark_channel_map
from .._errors import VeilError
from .._guided import guided_filter
from .._opencv import minimum_filter
from ._common import check_ambient, dcp_transmission, guided_subsample, restore_output
from .medium_restoration import MediumRestoration


def dark_channel(
    image: Any,
    *,
    patch: int = 15,
    omega: float = 0.95,
    t0: float = 0.1,
    radius: int = 60,
    eps: float = 1e-3,
    fraction: float = 0.001,
    ambient: Any = None,
    refine: bool = True,
    subsample: int | str = "auto",
    return_estimates: bool = False,
    channel_axis: int | None = -1,
) -> Any:
    """Dehaze with the dark channel prior (He, Sun & Tang), guided-filter refinement.

    ``dark(I) = min_{y ∈ Ω(x)} min_c I_c(y)`` (a ``patch × patch`` window); the airlight A
    is the brightest input pixel among the brightest ``fraction`` of the dark channel; the
    transmission ``t = 1 − ω · dark(I / A)`` is refined with a guided filter (guide: the
    input) and the scene radiance is ``J = (I − A) / max(t, t0) + A`` (He et al. 2011,
    eqs. 5, 12, 22; SPEC §5.1). The restoration anchor veil is measured against.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        Hazy image; uint8 / uint16 / float (dtype kept). Gray images work (the prior is weaker).
    patch : int, default 15
        Side of the minimum-filter window, pixels (≥ 1).
    omega : float, default 0.95
        In (0, 1]: the fraction of the haze removed (keeping a little helps depth perception).
    t0 : float, default 0.1
        Lower bound of t in (0, 1], against noise amplification.
    radius : int, default 60
        Guided-filter radius (≥ 1).
    eps : float, default 1e-3
        Guided-filter regularization (> 0); 1e-3 to 1e-4 in the paper.
    fraction : float, default 0.001
        Brightest fraction of the dark channel searched for the airlight, in (0, 1].
    ambient : float or sequence, optional
        The airlight A, if known (skips the estimate).
    refine : bool, default True
        Refine t with the guided filter (False: the raw, blocky transmission).
    subsample : int or "auto"
        Fast guided filter (He & Sun 2015) factor: "auto" is 1 up to 2^17 pixels
        (≈ 362×362) and ``min(4, radius // 8)`` above.
    return_estimates : bool, default False
        Return a :class:`MediumRestoration` (image, ambient, transmission, dark channel)
        instead of the image.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray or MediumRestoration
        The dehazed image (dtype of the input), or the full result.

    Raises
    ------
    VeilError
        Bad image or parameters.

    Notes
    -----
    Weak points: the prior fails on scene objects that resemble the airlight (white walls,
    snow, the sky: their haze is over-estimated, they turn dark); a single A; it models single
    scattering only, so the multiple-scattering blur of dense fog stays; t0 clips the far
    field.

    References
    ----------
    K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", IEEE TPAMI
    33(12), 2341–2353, 2011. K. He, J. Sun, X. Tang, "Guided image filtering", IEEE TPAMI
    35(6), 2013.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.5
    >>> hazy = clear * 0.6 + 0.8 * 0.4
    >>> out = dark_channel(hazy, ambient=0.8)
    >>> bool(np.abs(out - clear).mean() < np.abs(hazy - clear).mean())
    True
    """
    arr = check_image(image, channel_axis)
    refine = _validate.check_bool(refine, "refine")
    return_estimates = _validate.check_bool(return_estimates, "return_estimates")
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    patch = _validate.check_int(patch, "patch", minimum=1)
    omega = _validate.check_scalar(omega, "omega", low=0.0, high=1.0, low_open=True)
    t0 = _validate.check_scalar(t0, "t0", low=0.0, high=1.0, low_open=True)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    sub = guided_subsample(subsample, f.shape[:2], radius)
    dark = dark_channel_map(f, patch)
    amb = airlight(f, dark, fraction) if ambient is None else check_ambient(ambient,
                                                                               f.shape[-1])
    t = dcp_transmission(f, amb, patch, omega, refine, radius, eps, sub)
    out = (f - amb) / np.maximum(t, t0)[..., None] + amb
    out = np.clip(out, 0.0, max(1.0, float(f.max())))
    res = out[..., 0] if gray else out
    res = restore_output(res, image, channel_axis)
    if not return_estimates:
        return res
    return MediumRestoration(image=res, ambient=amb,
                             transmission=np.repeat(t[..., None], f.shape[-1], axis=-1),
                             medium=None, distance=None, dark=dark, method="dark_channel")




#: Zhu, Mai & Shao (2015), eq. (8): the linear depth model's coefficients, learned from
#: 500 synthetic hazy images (θ0, θ1 on brightness, θ2 on saturation).
CAP_COEFFICIENTS = (0.121779, 0.959710, -0.780245)


def color_attenuation(
    image: Any,
    *,
    beta: float = 1.0,
    patch: int = 15,
    t_range: tuple[float, float] = (0.1, 0.9),
    radius: int = 60,
    eps: float = 1e-3,
    fraction: float = 0.001,
    ambient: Any = None,
    refine: bool = True,
    subsample: int | str = "auto",
    return_estimates: bool = False,
    channel_axis: int | None = -1,
) -> Any:
    """Dehaze with the color attenuation prior (Zhu, Mai & Shao 2015).

    Haze raises brightness and lowers saturation together, the more the deeper: the relative
    depth is linear in the HSV value ``v`` and saturation ``s``,
    ``d = θ0 + θ1 v + θ2 s`` (eq. 8, :data:`CAP_COEFFICIENTS`), taken as the minimum over a
    ``patch × patch`` window (eq. 10, against white objects) and refined with a guided
    filter (guide: the input); the airlight A is the brightest input pixel among the
    ``fraction`` deepest pixels (§V.A), the transmission ``t = exp(−β d)`` kept within
    ``t_range`` (eq. 13) and ``J = (I − A) / t + A`` (eq. 14). A baseline for
    :func:`veil.restore.medium`, as :func:`dark_channel` is.

    Parameters
    ----------
    image : (H, W, 3) array_like
        Hazy RGB image; uint8 / uint16 / float (dtype kept). Gray images work, with ``s = 0``
        (the prior then reads depth from brightness alone).
    beta : float, default 1.0
        Scattering coefficient in units of the relative depth (> 0; 1 in the paper).
    patch : int, default 15
        Side of the minimum-filter window, pixels (≥ 1).
    t_range : (float, float), default (0.1, 0.9)
        Bounds of the transmission, ``0 < low ≤ high ≤ 1`` (the paper's 0.1 and 0.9).
    radius, eps, subsample
        Guided-filter radius (≥ 1), regularization (> 0) and fast-filter factor, as in
        :func:`dark_channel`.
    fraction : float, default 0.001
        Deepest fraction of the depth map searched for the airlight, in (0, 1].
    ambient : float or sequence, optional
        The airlight A, if known (skips the estimate).
    refine : bool, default True
        Refine the depth with the guided filter.
    return_estimates : bool, default False
        Return a :class:`MediumRestoration` (image, ambient, transmission; ``dark`` holds the
        relative depth map) instead of the image.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray or MediumRestoration

    Raises
    ------
    VeilError
        Bad image or parameters.

    Notes
    -----
    Weak points: the coefficients were learned on synthetic haze over natural images; the
    depth is relative and ``beta`` sets the strength (too large darkens the far field);
    bright, unsaturated objects read as deep; single scattering only (the glow of dense fog
    stays).

    References
    ----------
    Q. Zhu, J. Mai, L. Shao, "A fast single image haze removal algorithm using color
    attenuation prior", IEEE Trans. Image Processing 24(11), 3522–3533, 2015.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.5
    >>> hazy = clear * 0.6 + 0.8 * 0.4
    >>> out = color_attenuation(hazy, ambient=0.8)
    >>> bool(np.abs(out - clear).mean() < np.abs(hazy - clear).mean())
    True
    """
    arr = check_image(image, channel_axis)
    refine = _validate.check_bool(refine, "refine")
    return_estimates = _validate.check_bool(return_estimates, "return_estimates")
    beta = _validate.check_scalar(beta, "beta", low=0.0, low_open=True)
    patch = _validate.check_int(patch, "patch", minimum=1)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    if not isinstance(t_range, (tuple, list)) or len(t_range) != 2:
        raise VeilError(f"t_range must be a (low, high) pair, got {t_range!r}")
    t_lo = _validate.check_scalar(t_range[0], "t_range[0]", low=0.0, high=1.0, low_open=True)
    t_hi = _validate.check_scalar(t_range[1], "t_range[1]", low=t_lo, high=1.0)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    scale = max(1.0, float(f.max()))  # the coefficients are for intensities in [0, 1]
    v = f.max(axis=-1) / scale
    s = np.where(v > 0, 1.0 - f.min(axis=-1) / scale / np.maximum(v, 1e-12), 0.0)
    th0, th1, th2 = CAP_COEFFICIENTS
    depth = minimum_filter(th0 + th1 * v + th2 * s, patch)
    if refine:
        sub = guided_subsample(subsample, f.shape[:2], radius)
        guide = f / scale if f.shape[-1] == 3 else f.mean(axis=-1) / scale
        depth = guided_filter(guide, depth, radius, eps, subsample=sub)
    if ambient is None:
        n = max(1, round(fraction * depth.size))
        idx = np.argpartition(depth.reshape(-1), depth.size - n)[-n:]
        flat = f.reshape(-1, f.shape[-1])[idx]
        amb = flat[np.argmax(flat.sum(axis=-1))].astype(np.float64)
    else:
        amb = check_ambient(ambient, f.shape[-1])
    t = np.clip(np.exp(-beta * depth), t_lo, t_hi)
    out = np.clip((f - amb) / t[..., None] + amb, 0.0, scale)
    res = restore_output(out[..., 0] if gray else out, image, channel_axis)
    if not return_estimates:
        return res
    return MediumRestoration(image=res, ambient=amb,
                             transmission=np.repeat(t[..., None], f.shape[-1], axis=-1),
                             medium=None, distance=None, dark=depth,
                             method="color_attenuation")
