"""The fast float32 renderer of the augmentation presets (:func:`fast_medium`, :func:`fast_glow`).

The image formation, the calibrated range, the off-grid glow weights, the kernel-shape point,
the glow-scale rule, the layer nodes and the coarse-grid interpolation are those of
:mod:`veil.simulate` (taken from :mod:`veil.apsf`, :mod:`veil._grid` and the layer rule of
:mod:`veil.simulate`); what is specific here is speed: float32, kernel shapes binned and cached,
depth maps constant along rows handled per row, OpenCV for the block means and the
interpolation when it is importable (the same arithmetic, tested equal).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import _depth, _grid, _surface, _validate
from .._errors import VeilError
from .._opencv import opencv


def _to_float32(arr: np.ndarray) -> np.ndarray:
    """An image as float32 in [0, 1] (SPEC §0), in one pass for uint8."""
    if arr.dtype == np.uint8 and arr.ndim in (2, 3) and arr.size:
        return np.multiply(arr, np.float32(1.0 / 255.0), dtype=np.float32)
    return _validate.as_float_image(arr, "image", min_ndim=2, max_ndim=3, dtype=np.float32)


# --------------------------------------------------------------------------------------------
# the fast renderer for augmentation
# --------------------------------------------------------------------------------------------

#: Resolution of the kernel-shape bins of :func:`fast_medium`: optical thickness in steps of
#: this factor (log-spaced), q in steps of ``_Q_STEP``.
_T_STEP = 0.1
_Q_STEP = 0.01
_EIG_CACHE: dict[tuple, np.ndarray] = {}
_EIG_CACHE_SIZE = 96

#: ``False``: kernels at the exact shape point (no bins), for the parity tests.
BINNED = True


def _eigenvalues(T: float, q: float, pixel_angle: float, shape: tuple[int, int]) -> np.ndarray:
    """DCT eigenvalues (float32, read-only) of the glow kernel: the cache of simulate.medium."""
    from ..simulate import layers

    return layers.glow_eigenvalues(T, q, "calibrated", pixel_angle, shape)


def _eig_bin(ti: int, qi: int, pixel_angle: float, shape: tuple[int, int]) -> np.ndarray:
    from .. import apsf

    key = (ti, qi, pixel_angle, shape)
    hit = _EIG_CACHE.pop(key, None)
    if hit is None:
        Tb, qb = apsf.glow_shape_point(math.exp(ti * _T_STEP), qi * _Q_STEP)
        hit = _eigenvalues(Tb, qb, pixel_angle, shape)
    _EIG_CACHE[key] = hit  # most recently used last
    while len(_EIG_CACHE) > _EIG_CACHE_SIZE:
        _EIG_CACHE.pop(next(iter(_EIG_CACHE)))
    return hit


def _glow_eig(T: float, q: float, pixel_angle: float, shape: tuple[int, int]) -> np.ndarray:
    """DCT eigenvalues of the glow kernel at (T, q), interpolated between cached bins.

    The kernel's shape is taken at :func:`veil.apsf.glow_shape_point` (the rule of
    :func:`veil.simulate.medium`); its eigenvalues are interpolated bilinearly between the
    neighbouring bins (log T in steps of ``_T_STEP``, q in steps of ``_Q_STEP``), whose
    kernels are built once and cached.
    """
    from .. import apsf

    Ts, qs = apsf.glow_shape_point(T, q)
    if not BINNED:
        return _eigenvalues(round(Ts, 12), qs, pixel_angle, shape)
    x = math.log(Ts) / _T_STEP
    y = qs / _Q_STEP
    t0, q0 = math.floor(x), math.floor(y)
    a, b = x - t0, y - q0
    out = np.zeros(shape, np.float32)
    for ti, wt in ((t0, 1.0 - a), (t0 + 1, a)):
        for qi, wq in ((q0, 1.0 - b), (q0 + 1, b)):
            w = wt * wq
            if w > 1e-7:
                out += np.float32(w) * _eig_bin(ti, qi, pixel_angle, shape)
    return out


def _check_column(z: np.ndarray) -> np.ndarray:
    if z.dtype.kind not in "biuf":
        raise VeilError(f"depth must be numeric (metres), got dtype {z.dtype}")
    z = z.astype(np.float64)
    if np.any(z < 0):
        raise VeilError("depth has negative values; depth is a distance in metres, >= 0 "
                        "(use inf or NaN for sky)")
    return np.where(np.isnan(z), np.inf, z)


def _block_sum_cols(x: np.ndarray, s: int) -> np.ndarray:
    H, W = x.shape[:2]
    cv2 = opencv()
    if cv2 is not None and W % s == 0 and x.ndim == 3 and x.shape[-1] <= 4 and s > 1:
        # INTER_AREA with an integer factor along x only: the mean of s columns
        return cv2.resize(x, (W // s, H), interpolation=cv2.INTER_AREA).reshape(
            H, W // s, -1) * np.float32(s)
    wp = -(-W // s) * s
    if wp != W:
        x = np.concatenate([x, np.zeros((H, wp - W, *x.shape[2:]), x.dtype)], axis=1)
    return x.reshape(H, wp // s, s, *x.shape[2:]).sum(axis=2)


def _block_sum_rows(x: np.ndarray, s: int) -> np.ndarray:
    H = x.shape[0]
    hp = -(-H // s) * s
    if hp != H:
        x = np.concatenate([x, np.zeros((hp - H, *x.shape[1:]), x.dtype)], axis=0)
    return x.reshape(hp // s, s, *x.shape[1:]).sum(axis=1)


def _block_mean(x: np.ndarray, s: int, inv: np.ndarray) -> np.ndarray:
    """Mean over s×s blocks of an (H, W, C) array (partial edge blocks: present pixels)."""
    H, W = x.shape[:2]
    if H % s == 0 and W % s == 0 and x.shape[-1] <= 4:
        cv2 = opencv()
        if cv2 is not None:   # INTER_AREA with an integer factor is the exact block mean
            return cv2.resize(x, (W // s, H // s), interpolation=cv2.INTER_AREA).reshape(
                H // s, W // s, -1)
    return _block_sum_rows(_block_sum_cols(x, s), s) * inv


def _counts(n: int, s: int) -> np.ndarray:
    c = np.full(-(-n // s), float(s), np.float32)
    c[-1] = n - (c.size - 1) * s
    return c


def _upsample(x: np.ndarray, shape: tuple[int, int], s: int) -> np.ndarray:
    """:func:`veil._grid.upsample` of a float32 grid, with its OpenCV fast path
    (:func:`veil._grid.upsample_rows` over every row)."""
    return _grid.upsample_rows(x, shape, s, 0, shape[0])


def _coarse_glow(x: np.ndarray, T: float, q: float, pixel_angle: float,
                 scale: int) -> np.ndarray:
    """``h_glow * x`` (unit-energy glow kernel) on the coarse grid, back at full size."""
    from scipy import fft as sfft

    H, W = x.shape[:2]
    hc, wc = -(-H // scale), -(-W // scale)
    inv = 1.0 / (_counts(H, scale)[:, None, None] * _counts(W, scale)[None, :, None])
    m = _block_mean(x, scale, inv)
    spec = sfft.dctn(m, type=2, axes=(0, 1), norm="ortho", workers=-1)
    spec *= _glow_eig(T, q, float(pixel_angle * scale), (hc, wc))[..., None]
    out = sfft.idctn(spec, type=2, axes=(0, 1), norm="ortho", workers=-1, overwrite_x=True)
    return _upsample(out.astype(np.float32, copy=False), (H, W), scale)


def fast_glow(image: Any, T: float, q: float, *, threshold: float = 0.95,
              glow_scale: int | str = "auto", pixel_angle: float | None = None) -> np.ndarray:
    """:func:`veil.simulate.glow` with the glow on a coarse grid (for augmentation).

    ``out = f (1 − M) + w L + (1 − w) h_glow * L`` — the lights ``L`` (pixels whose BT.709
    luminance reaches ``threshold`` times the maximum, mask ``M``) spread by the
    energy-conserving kernel ``w δ + (1 − w) h_glow``, ``w = e^{−T} / (e^{−T} + S)``. The
    sharp direct part is exact at full size; the wide glow part is computed on a grid
    ``glow_scale`` times coarser (block means, the kernel at the coarse pixel angle, binned
    shape as in :func:`fast_medium`) and interpolated back. The reference computes the glow
    at full resolution; the difference is measured in ``docs/augment.md``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
    T, q : float
        Optical thickness and HG parameter (inside the calibration of :mod:`veil.apsf`).
    threshold : float
        In (0, 1].
    glow_scale : int or "auto"
        As in :func:`veil.simulate.medium`.
    pixel_angle : float, optional
        Radians per pixel (default :func:`veil.media.default_pixel_angle` of the width:
        a 60° field of view, as :func:`veil.simulate.glow`).

    Returns
    -------
    ndarray of float32

    Raises
    ------
    VeilError
        Bad image or parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.augment import fast_glow
    >>> img = np.full((40, 40), 0.1); img[20, 20] = 1.0
    >>> out = fast_glow(img, 2.0, 0.9, threshold=0.5)
    >>> bool(out[20, 24] > 0.1), bool(abs(float(out.sum()) - img.sum()) < 1e-3)
    (True, True)
    """
    from .. import apsf, media

    arr = _to_float32(np.asarray(image))
    T = _validate.check_scalar(T, "T", low=0.0, low_open=True)
    q = _validate.check_scalar(q, "q", low=0.0, high=1.0, low_open=True, high_open=True)
    threshold = _validate.check_scalar(threshold, "threshold", low=0.0, high=1.0,
                                       low_open=True)
    f = arr[..., None] if arr.ndim == 2 else arr
    H, W, C = f.shape
    scale = _grid.check_glow_scale(glow_scale, (H, W))
    lum = f[..., :3] @ np.array([0.2125, 0.7154, 0.0721], np.float32) if C >= 3 else \
        f.mean(axis=-1)
    peak = float(lum.max())
    mask = (lum >= threshold * peak) if peak > 0 else np.zeros((H, W), bool)
    light = f * mask[..., None]
    direct, S = apsf.energy_weights(T, q)
    w = direct / (direct + S)
    out = np.where(mask[..., None], np.float32(w) * f, f)
    pa = media.default_pixel_angle(W) if pixel_angle is None else _validate.check_scalar(
        pixel_angle, "pixel_angle", low=0.0, high=0.5, low_open=True)
    out += np.float32(1.0 - w) * _coarse_glow(light, T, q, pa, scale)
    np.maximum(out, 0.0, out=out)
    return out[..., 0] if arr.ndim == 2 else out


def fast_medium(image: Any, medium: Any, depth: Any = None, *, layers: int = 4,
                glow_scale: int | str = "auto") -> np.ndarray:
    """:func:`veil.simulate.medium` for depth media, in float32 with binned kernel shapes.

    The same image formation (SPEC §5: direct term, veil, layered glow of the contrast with
    the ambient on a coarse grid, layers uniform in distance with linear weights, sky =
    ambient), computed for throughput in a training pipeline:

    - float32 throughout (the reference works in float64);
    - depth maps constant along rows (the synthetic ground plane) are handled per row;
    - the glow kernels are built on a grid of ``(T, q)`` — ``T`` in 10 % steps (log-spaced),
      ``q`` in steps of 0.01 — and their DCT eigenvalues cached and interpolated bilinearly,
      so random parameters re-use a few dozen kernels instead of building new ones every
      call; the scattered *energies* S are exact;
    - the coarse glow is interpolated back with OpenCV when available.

    The measured difference from :func:`veil.simulate.medium` is in ``docs/augment.md`` (and
    bounded in ``tests/augment/test_augment.py``).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Clear image (channels last); float in [0, 1] or an integer type.
    medium : veil.media.Medium
        A depth medium (no constant ``thickness``, magnification 1).
    depth : float, (H, W) or (H, 1) array_like
        z-depth in metres (``inf`` / NaN: sky); an ``(H, 1)`` column is a depth constant
        along rows (the synthetic road); ``None``: ``medium.distance``.
    layers : int
        Depth layers of the glow (default 4).
    glow_scale : int or "auto"
        As in :func:`veil.simulate.medium`.

    Returns
    -------
    ndarray of float32
        ``(H, W)`` or ``(H, W, C)``, clipped at 0 below (not rounded: the transforms convert).

    Raises
    ------
    VeilError
        As :func:`veil.simulate.medium`, or a medium with constant thickness / magnification.

    Examples
    --------
    >>> import numpy as np
    >>> from veil import media, simulate
    >>> from veil.augment import fast_medium
    >>> img = np.random.default_rng(1).random((64, 96, 3))
    >>> d = np.linspace(5.0, 80.0, 64)[:, None].repeat(96, axis=1)
    >>> fog = media.atmosphere("fog", visibility=50.0, pixel_angle=0.02)
    >>> a, b = fast_medium(img, fog, d), simulate.medium(img, fog, d, layers=4)
    >>> bool(np.abs(a - b).max() < 0.01)
    True
    """
    return _fast_medium(image, medium, depth, layers, glow_scale, trusted=False)


def _fast_medium(image: Any, medium: Any, depth: Any, layers: int, glow_scale: int | str, *,
                 trusted: bool) -> np.ndarray:
    # trusted: called by a transform with an already validated float32 image; the result
    # is clipped there when converting back
    from scipy import fft as sfft

    from .. import media

    if not isinstance(medium, media.Medium):
        raise VeilError(f"medium must be a veil.media.Medium, got {type(medium).__name__}")
    if medium.thickness is not None or medium.magnification != 1.0:
        raise VeilError("fast_medium renders depth media without magnification; use "
                        "veil.simulate.medium for misty glass, lenses and flat ports")
    if medium.model != "calibrated":
        raise VeilError("fast_medium renders the 'calibrated' kernel model only")
    layers = _validate.check_int(layers, "layers", minimum=1)
    raw = np.asarray(image)
    if raw.dtype == np.float32 and trusted:
        arr = raw   # from a transform: already validated and converted
    else:
        arr = _to_float32(raw)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    H, W, C = f.shape
    prm = medium.per_channel(C)
    beta, beta_b, amb, ill = (np.asarray(prm[k], dtype=np.float32)
                              for k in ("beta", "beta_b", "veil", "illum"))
    if depth is None:
        if medium.distance is None:
            raise VeilError("depth is required (metres: a scalar or an (H, W) map)")
        depth = medium.distance
    z = np.asarray(depth)
    if z.ndim == 2 and z.shape == (H, 1) and H > 1 and W > 1:
        z = _check_column(z)                            # a depth constant along rows
    else:
        z = np.asarray(_depth.check_depth(depth, (H, W)), dtype=np.float64)
    scale = _grid.check_glow_scale(glow_scale, (H, W))
    if z.ndim == 2 and z.shape[1] == 1:
        ell = z
    elif z.ndim == 2 and bool((z[:, 1:] == z[:, :1]).all()):
        ell = np.ascontiguousarray(z[:, :1])           # constant along rows: (H, 1)
    elif z.ndim == 0:
        ell = np.full((H, 1), float(z))                 # a scalar distance: constant rows
    else:
        ell = z.reshape(H, W)
    sky = ~np.isfinite(ell)
    ell0 = np.where(sky, 0.0, ell).astype(np.float32)[..., None]
    grey = bool(np.all(beta == beta[0]) and np.all(beta_b == beta_b[0])
                and np.all(ill == ill[0]))
    if grey and ell.shape[1] > 1:
        # one exp for all channels, broadcast: (H, W, 1)
        t = np.exp(-ell0 * beta[0])
        t_b = t if beta_b[0] == beta[0] else np.exp(-ell0 * beta_b[0])
        gain = t * ill[0]
    else:
        t = np.exp(-ell0 * beta)
        t_b = t if np.array_equal(beta_b, beta) else np.exp(-ell0 * beta_b)
        gain = t * ill
    veil_ = amb * (1.0 - t_b)
    if sky.any():   # infinitely far: only the ambient light
        gain = np.where(sky[..., None], np.float32(0.0), gain)
        veil_ = np.where(sky[..., None], amb, veil_)
    out = np.multiply(f, gain, dtype=np.float32)
    out += veil_
    if np.any(beta > 0) and not sky.all():
        nodes = media.layer_nodes(ell, layers)
        K = nodes.size
        if K == 1:
            wts = [np.where(sky, 0.0, 1.0).astype(np.float32)]
        else:
            pos = np.interp(np.where(sky, nodes[0], ell), nodes, np.arange(K))
            wts = [np.where(sky, 0.0, np.clip(1.0 - np.abs(pos - k), 0.0, 1.0)
                            ).astype(np.float32) for k in range(K)]
        hc, wc = -(-H // scale), -(-W // scale)
        rows_n, cols_n = _counts(H, scale), _counts(W, scale)
        inv = 1.0 / (rows_n[:, None, None] * cols_n[None, :, None])
        row_const = ell.shape[1] == 1
        # block means M(W_k f) and M(W_k); the glow's sources are ι S_o M(W_k f) and the
        # veil the surfaces withhold L S_d (veil._surface, as simulate.medium)
        stack = np.empty((K, hc, wc, C), np.float32)
        wbar = np.empty((K, hc, wc), np.float32)
        if row_const:
            cols = _block_sum_cols(f, scale)               # (H, wc, C), one pass over f
            for k in range(K):
                wk = wts[k][..., None]                      # (H, 1, 1)
                stack[k] = _block_sum_rows(wk * cols, scale) * inv
                wbar[k] = (_block_sum_rows(wk, scale) / rows_n[:, None, None])[..., 0]
        else:
            for k in range(K):
                wk = wts[k]
                stack[k] = _block_mean(np.multiply(f, wk[..., None], dtype=np.float32), scale,
                                       inv)
                wbar[k] = _block_mean(wk[..., None], scale, inv)[..., 0]
        pa = (media.default_pixel_angle(W) if medium.pixel_angle is None
              else medium.pixel_angle)
        q = float(medium.q)
        limit = float(getattr(medium, "glow_limit", math.inf))
        albedo = np.asarray(prm["albedo"], np.float64)
        T_nodes = np.asarray(nodes, np.float64)[:, None] * beta.astype(np.float64)[None, :]
        eigs: dict[float, np.ndarray] = {}

        def unit_eig(c: int) -> np.ndarray:
            b = float(beta[c])
            if b not in eigs:   # grey media: every channel has the same kernels
                eig = np.zeros((K, hc, wc), np.float32)
                for k in range(K):
                    T = float(nodes[k]) * b
                    if T > 1e-9:
                        eig[k] = _glow_eig(T, q, float(pa * scale), (hc, wc))
                eigs[b] = eig
            return eigs[b]

        weights = _surface.CoarseWeights(wbar, np.asarray(nodes, np.float64), T_nodes, q,
                                         albedo, limit, (1.0 / pa, 1.0 / pa),
                                         ((W - 1) / 2.0, (H - 1) / 2.0), scale,
                                         flat=z.ndim == 0)
        D = weights.spread(unit_eig, [float(b) for b in beta])
        acc = np.zeros((hc, wc, C), np.float32)
        for c in range(C):
            src = weights.weights(c, 0) * stack[..., c]
            src *= ill[c]
            spec = sfft.dctn(src, type=2, axes=(1, 2), norm="ortho", workers=-1,
                             overwrite_x=True)
            acc[..., c] = np.einsum("kij,kij->ij", spec, unit_eig(c))
        N = sfft.idctn(acc, type=2, axes=(0, 1), norm="ortho", workers=-1, overwrite_x=True)
        # a surface pixel gets S_d(x) (N / D − L) with its own S_d, a sky pixel N − L D (the
        # rule of simulate.medium, veil.simulate.layers.LayeredGlow._assemble)
        R, sky_src = _surface.glow_terms(N, D, amb)
        up = _upsample(R, (H, W), scale)
        rows = np.arange(H) // scale
        cols = np.arange(W) // scale
        nb = hc * wc
        sds: dict[int, np.ndarray] = {}
        gather: tuple[np.ndarray, np.ndarray] | None = None  # the same for every channel
        for c in range(C):
            sd_k = weights.weights(c, 1)                    # (K, hc, wc), shared when grey
            if id(sd_k) in sds:
                continue
            if ell.shape[1] == 1:
                # rows of constant distance: the hat weights per row, the blocks per column
                acc_r = np.zeros((H, wc), np.float32)
                for k in range(K):
                    acc_r += wts[k] * sd_k[k][rows]
                sd = np.repeat(acc_r, scale, axis=1)[:, :W]
            elif K == 1:
                sd = sd_k[0][rows][:, cols] * wts[0]
            else:
                # the pixel's two layers (hat weights) in its block: two gathers
                tab = np.append(sd_k.reshape(K, nb).T.reshape(-1), np.float32(0.0))
                if gather is None:
                    k0 = np.minimum(np.floor(pos).astype(np.int64), K - 2)
                    gather = ((rows[:, None] * wc + cols[None, :]) * K + k0,
                              (pos - k0).astype(np.float32))
                idx, frac = gather
                sd = np.take(tab, idx) * (1.0 - frac) + np.take(tab, idx + 1) * frac
                sd[sky] = 0.0
            sds[id(sd_k)] = sd
        if len(sds) == 1:   # grey: one weight map for every channel, one contiguous pass
            up *= next(iter(sds.values()))[..., None]
        else:
            for c in range(C):
                up[..., c] *= sds[id(weights.weights(c, 1))]
        if sky.any():
            if ell.shape[1] == 1:   # sky rows: interpolate just the band that holds them
                r = np.flatnonzero(sky[:, 0])
                r0, r1 = int(r[0]) // scale * scale, min(H, -(-(int(r[-1]) + 1) // scale) * scale)
                band = _grid.upsample_rows(sky_src, (H, W), scale, r0, r1)
                up[r] = band[r - r0]
            else:
                np.copyto(up, _upsample(sky_src, (H, W), scale), where=sky[..., None])
        out += up
    if not trusted:   # transforms clip when they convert back
        np.maximum(out, 0.0, out=out)
    return out[..., 0] if gray else out

