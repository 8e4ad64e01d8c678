"""The single-scattering baseline of Foggy Cityscapes (Sakaridis et al. 2018), implemented
from the paper (SPEC §5.1)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _validate
from .._convolution import channel_values, check_image, finish_output
from .._dark import airlight, dark_channel
from .._errors import VeilError
from ..media import ray_length

__all__ = ["single_scattering"]


def single_scattering(
    image: Any,
    depth: Any,
    beta: Any,
    ambient: Any = None,
    *,
    camera: Any = None,
    guided: bool = True,
    radius: int = 20,
    eps: float = 1e-3,
    patch: int = 15,
    channel_axis: int | None = -1,
) -> np.ndarray:
    """Single-scattering fog, the Foggy Cityscapes baseline (Sakaridis et al. 2018).

    ``I = R t + L (1 − t)``, ``t = exp(−β ℓ)`` (their eqs. 1–2), with ℓ the distance along
    the ray from the depth and the camera (SPEC §5.1); the transmission map is refined by a
    guided filter guided by the clear image ``R`` (their §3, to align the depth's edges with
    the image's), and L is estimated, when not given, as in He, Sun & Tang: the brightest
    0.1 % of the clear image's dark channel. Implemented from the paper.

    Parameters
    ----------
    image : (H, W, C) or (H, W) array_like
        The clear image R; dtype kept.
    depth : float or (H, W) array_like
        z-depth in metres (≥ 0; inf / NaN = sky: t = 0, the pixel becomes L).
    beta : float or sequence
        Attenuation coefficient in m⁻¹ (≥ 0); Foggy Cityscapes uses 0.005, 0.01, 0.02
        (visibility 600, 300, 150 m with ε = 0.05). A sequence gives one per channel.
    ambient : float or sequence, optional
        Atmospheric light L; default estimated from the clear image.
    camera : (fx, fy, cx, cy), optional
        Intrinsics for the ray length; without them ℓ = depth.
    guided : bool, default True
        Refine t with a guided filter (colour guide R; the fast, subsampled variant above
        2^17 pixels).
    radius : int, default 20
        Guided-filter radius in pixels (our default; the paper works at 2048×1024).
    eps : float, default 1e-3
        Guided-filter regularization.
    patch : int, default 15
        Dark-channel patch for the L estimate.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray
        The foggy image, same shape and dtype family as ``image``.

    Raises
    ------
    VeilError
        Bad image, depth or parameters.

    Notes
    -----
    Weak points (why veil offers :func:`medium`): no multiple scattering — distant detail
    fades but never blurs, and the scene is not dimmed by the fog's illumination; a single
    L; ``t`` after guided filtering can leave halos where depth and image edges disagree.
    Against the Mitsuba 3 references (``docs/fidelity.md``) its residual is 1.4–4.1× the
    render noise with ι and L fitted, 4.0–26.6× with L the horizon radiance (veil's medium:
    1.1–4.5 and 1.1–4.5; 1.1–2.4 and 1.1–3.0 off depth edges).

    References
    ----------
    C. Sakaridis, D. Dai, L. Van Gool, "Semantic foggy scene understanding with synthetic
    data", IJCV 126(9), 2018. K. He, J. Sun, X. Tang, "Single image haze removal using dark
    channel prior", IEEE TPAMI 33(12), 2011.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((16, 16, 3), 0.2)
    >>> out = single_scattering(img, 100.0, 0.01, ambient=0.9)
    >>> round(float(out[0, 0, 0]), 4)   # 0.2 e^-1 + 0.9 (1 - e^-1)
    0.6425
    """
    from .._guided import auto_subsample, guided_filter

    arr = check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    b = channel_values(beta, "beta")
    if b.size not in (1, nch):
        raise VeilError(f"beta must be a scalar or one value per channel ({nch}), got {beta!r}")
    for v in b:
        _validate.check_scalar(v, "beta", low=0.0)
    radius = _validate.check_int(radius, "radius", minimum=1)
    eps = _validate.check_scalar(eps, "eps", low=0.0, low_open=True)
    patch = _validate.check_int(patch, "patch", minimum=1)
    ell = np.broadcast_to(np.asarray(ray_length(depth, (h, w), camera), float), (h, w))
    if ambient is None:
        amb = airlight(f, dark_channel(f, patch))
    else:
        amb = channel_values(ambient, "ambient")
        if amb.size not in (1, nch):
            raise VeilError(f"ambient must be a scalar or one value per channel ({nch})")
        for v in amb:
            _validate.check_scalar(v, "ambient", low=0.0)
        amb = np.broadcast_to(amb, (nch,))
    with np.errstate(over="ignore", invalid="ignore"):
        t = np.exp(-ell[..., None] * b)
    t = np.where(np.isfinite(ell)[..., None], t, 0.0)
    if _validate.check_bool(guided, "guided") and np.ptp(t) > 0:
        guide = f if nch == 3 else f.mean(axis=-1)
        sub = auto_subsample((h, w), radius)
        t = np.stack([guided_filter(guide, t[..., c], radius, eps, subsample=sub)
                      for c in range(t.shape[-1])], axis=-1)
        t = np.clip(t, 0.0, 1.0)
    out = f * t + amb * (1.0 - t)
    if gray:
        out = out[..., 0]
    return finish_output(out, image, channel_axis, owned=True)
