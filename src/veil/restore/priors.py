"""Single-image priors for dehazing, the baselines veil's restoration is compared with: the
dark channel prior (He, Sun & Tang; SPEC §5.1), the color attenuation prior (Zhu, Mai &
Shao) and haze-lines (Berman, Treibitz & Avidan); for water, with a depth map, Sea-thru
(Akkaynak & Treibitz)."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from .. import _grid, _validate
from .._convolution import check_image
from .._dark import airlight
from .._dark import dark_channel as dark_channel_map
from .._depth import check_depth
from .._errors import VeilError
from .._guided import guided_filter
from .._opencv import minimum_filter
from ..media import Medium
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
        # the dark channel prior's rule, on the depth map: the brightest of the deepest pixels
        amb = airlight(f, depth, fraction).astype(np.float64)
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


#: Haze-lines with fewer pixels than this get a proportionally lower data weight: too few
#: pixels to contain a haze-free one (the authors' released code; 50 there).
HAZE_LINE_MIN_PIXELS = 50

#: Largest number of pixels the weighted least squares of :func:`haze_lines` is solved on
#: exactly (a sparse direct solve); larger images are solved on a coarser grid first.
HAZE_LINES_DIRECT_PIXELS = 2 ** 16

#: Conjugate-gradient iterations (Jacobi preconditioner) at full resolution after the coarse
#: solve (twice as many on each coarser level): the coarse solution fixes the smooth part,
#: these restore the edges.
HAZE_LINES_CG_ITERATIONS = 20

#: Added to ``||I(x) − I(y)||²`` in the smoothness weight (intensities in [0, 1]), against
#: division by zero on flat regions (1e-5 in the authors' code).
_WLS_EPS = 1e-5


@functools.lru_cache(maxsize=8)
def _fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors (the Fibonacci lattice), shape (n, 3), read-only."""
    k = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * k / n)
    azimuth = np.pi * (1.0 + 5.0 ** 0.5) * k
    pts = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar),
                    np.cos(polar)], axis=-1)
    pts.setflags(write=False)
    return pts


def _squared_norm(x: np.ndarray) -> np.ndarray:
    """``Σ_c x_c²`` over the last axis (faster than a reduction over a short axis)."""
    return np.einsum("...c,...c->...", x, x)


def _wls_matrix(guide: np.ndarray, weight: np.ndarray, lam: float,
                dtype: type = np.float64) -> Any:
    """The matrix of the haze-lines weighted least squares (Berman et al. eq. 15), CSR.

    ``diag(w) + λ L`` with L the 4-neighbour Laplacian whose edge (x, y) has the weight
    ``1 / (||I(x) − I(y)||² + ε)``; the right-hand side is ``w · t̃``.
    """
    from scipy import sparse

    h, w = weight.shape
    across = np.zeros((h, w))           # edge between (i, j) and (i, j + 1)
    across[:, :-1] = lam / (_squared_norm(np.diff(guide, axis=1)) + _WLS_EPS)
    down = (lam / (_squared_norm(np.diff(guide, axis=0)) + _WLS_EPS)).ravel()
    across = across.ravel()[:-1]        # edge between k and k + 1 (zero across rows)
    diag = weight.ravel().astype(np.float64)
    diag[:-1] += across
    diag[1:] += across
    diag[:-w] += down
    diag[w:] += down
    return sparse.diags([diag, -across, -across, -down, -down], [0, 1, -1, w, -w],
                        format="csr", dtype=dtype)


def _wls_solve(guide: np.ndarray, t_est: np.ndarray, weight: np.ndarray, lam: float,
               iterations: int) -> np.ndarray:
    """Minimize eq. (15): exactly (sparse LU) up to :data:`HAZE_LINES_DIRECT_PIXELS`, else
    coarse to fine: solve on a grid twice coarser (block means; the data term of a block is
    the sum of its pixels'), interpolate back and refine by ``iterations`` conjugate-gradient
    steps (twice as many on each coarser level, where they are four times cheaper)."""
    from scipy import sparse
    from scipy.sparse import linalg

    h, w = t_est.shape
    if h * w <= HAZE_LINES_DIRECT_PIXELS or min(h, w) < 4:
        a = _wls_matrix(guide, weight, lam).tocsc()
        return np.asarray(linalg.spsolve(a, (weight * t_est).ravel())).reshape(h, w)
    stack = _grid.downsample(np.stack([weight, weight * t_est], axis=-1), 2)
    coarse_w = stack[..., 0]
    coarse_t = stack[..., 1] / np.maximum(coarse_w, 1e-12)
    coarse = _wls_solve(_grid.downsample(guide, 2), coarse_t, coarse_w, lam, 2 * iterations)
    # float32 on the iterative levels: half the memory traffic, ample for a t in [0, 1]
    start = _grid.upsample(coarse[..., None], (h, w), 2)[..., 0].astype(np.float32)
    a = _wls_matrix(guide, weight, lam, np.float32)
    b = (weight * t_est).ravel().astype(np.float32)
    # A fixed number of Jacobi-preconditioned conjugate-gradient steps (no tolerance stop)
    jacobi = sparse.diags(1.0 / a.diagonal())
    x, _ = linalg.cg(a, b, x0=start.ravel(), M=jacobi, rtol=0.0, atol=0.0, maxiter=iterations)
    return np.asarray(x).reshape(h, w).astype(np.float64)


def haze_lines(
    image: Any,
    *,
    ambient: Any = None,
    n_lines: int = 1000,
    t_min: float = 0.1,
    lam: float = 0.1,
    patch: int = 15,
    fraction: float = 0.001,
    return_estimates: bool = False,
    channel_axis: int | None = -1,
) -> Any:
    """Dehaze with haze-lines, the non-local prior (Berman, Treibitz & Avidan 2016, 2020).

    The colours of a haze-free image form a few hundred tight clusters; haze moves each
    cluster's pixels along a line through the airlight A, a *haze-line*, to a distance from
    A proportional to their transmission. With ``I_A = I − A`` (eq. 3) and the radius
    ``r = ||I_A||`` (eq. 5), the pixels are
    grouped by the direction of ``I_A`` (nearest of ``n_lines`` directions spread uniformly
    on the sphere, a Fibonacci lattice); in each haze-line the largest radius
    ``r_max = max r`` is taken as the haze-free one (eq. 11) and the transmission is
    ``t̃ = r / r_max`` (eq. 12), kept within ``[t_min, 1]`` and above the lower bound
    ``t_LB = 1 − min_c(I_c / A_c)`` (eqs. 13–14). It is regularized by the weighted least
    squares (eq. 15)

    ``Σ_x w(x) (t(x) − t̃(x))² + λ Σ_x Σ_{y ∈ N4(x)} (t(x) − t(y))² / ||I(x) − I(y)||²``

    and ``J = (I − (1 − t) A) / t`` with ``t`` clipped to ``[t_min, 1]`` (eq. 16).

    Parameters
    ----------
    image : (H, W, 3) array_like
        Hazy RGB image; uint8 / uint16 / float (dtype kept). Gray images are refused: the
        prior is about colour clusters.
    ambient : float or sequence, optional
        The airlight A, if known. Otherwise it is estimated as :func:`dark_channel` does
        (the brightest pixel among the brightest ``fraction`` of the dark channel); the
        authors' own haze-lines airlight estimator (Berman et al., ICCP 2017) is not
        implemented.
    n_lines : int, default 1000
        Number of haze-line directions (1 to 10⁶; 1000 in the paper).
    t_min : float, default 0.1
        Lower bound of t in (0, 1], against noise amplification (0.1 in the authors' code).
    lam : float, default 0.1
        λ ≥ 0, the weight of the smoothness term (0.1 in the authors' code; 0: no
        regularization, t = t̃).
    patch, fraction
        Dark-channel window (≥ 1) and brightest fraction in (0, 1] of the airlight
        estimate, as in :func:`dark_channel` (unused when ``ambient`` is given).
    return_estimates : bool, default False
        Return a :class:`MediumRestoration` (image, ambient, transmission; ``dark`` holds the
        unregularized transmission ``max(t̃, t_LB)``) instead of the image.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray or MediumRestoration

    Raises
    ------
    VeilError
        Bad image (gray or not 3 channels) or parameters.

    Notes
    -----
    The data weight ``w`` follows the authors' released code rather than the ``1 / σ²`` of
    eq. (15): it grows with the spread ``σ`` of t̃ in the haze-line (a line whose pixels
    span many distances is likely to reach a haze-free one), ``min(1, 3 max(0.001,
    σ / max σ − 0.1))``, times ``min(1, n / 50)`` for a line of n pixels
    (:data:`HAZE_LINE_MIN_PIXELS`). The smoothness weight uses the colour difference (the
    code uses gray). Not implemented from the code: its boundary condition on the top row,
    its ``leave_haze`` factor 1.06 and gamma correction. Up to
    :data:`HAZE_LINES_DIRECT_PIXELS` pixels the least squares is solved exactly (sparse LU);
    larger images coarse to fine: the problem is halved in each direction until it fits,
    solved exactly there, and each finer level starts from the interpolated coarser solution
    and takes :data:`HAZE_LINES_CG_ITERATIONS` Jacobi-preconditioned conjugate-gradient steps
    (twice as many per coarser level): close to, not equal to, the exact solution (the
    difference is largest at edges and in haze-lines of low weight).

    Weak points: the airlight must be right (every haze-line passes through it), and the
    dark-channel estimate used here fails on bright scenes; a haze-line with no haze-free
    pixel (a colour seen only far away, e.g. the sky) gets t ≈ 1 there, left for the
    regularization to correct; colours close to A have an ill-defined direction; noise in
    dense haze scatters the lines; single scattering only (the glow of dense fog stays).

    References
    ----------
    D. Berman, T. Treibitz, S. Avidan, "Non-local image dehazing", CVPR 2016, 1674–1682.
    D. Berman, T. Treibitz, S. Avidan, "Single image dehazing using haze-lines", IEEE TPAMI
    42(3), 720–734, 2020. D. Berman, T. Treibitz, S. Avidan, "Air-light estimation using
    haze-lines", ICCP 2017.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.5
    >>> t = np.linspace(0.3, 0.9, 64)[:, None, None]
    >>> hazy = clear * t + 0.8 * (1 - t)
    >>> out = haze_lines(hazy, ambient=0.8)
    >>> bool(np.abs(out - clear).mean() < np.abs(hazy - clear).mean())
    True
    """
    from scipy.spatial import cKDTree

    arr = check_image(image, channel_axis)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise VeilError(f"haze_lines needs an RGB image (H, W, 3), got shape {arr.shape}: "
                        "haze-lines are lines in colour space, gray images are refused")
    return_estimates = _validate.check_bool(return_estimates, "return_estimates")
    n_lines = _validate.check_int(n_lines, "n_lines", minimum=1, maximum=10 ** 6)
    t_min = _validate.check_scalar(t_min, "t_min", low=0.0, high=1.0, low_open=True)
    lam = _validate.check_scalar(lam, "lam", low=0.0)
    patch = _validate.check_int(patch, "patch", minimum=1)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    f = arr
    if ambient is None:
        amb = airlight(f, dark_channel_map(f, patch), fraction).astype(np.float64)
    else:
        amb = check_ambient(ambient, 3)
    scale = max(1.0, float(f.max()))
    h, w = f.shape[:2]
    dist = (f - amb).reshape(-1, 3)
    radius = np.sqrt(_squared_norm(dist))
    direction = dist / np.maximum(radius, 1e-12)[:, None]
    _, line = cKDTree(_fibonacci_sphere(n_lines)).query(direction)
    count = np.bincount(line, minlength=n_lines)
    r_max = np.zeros(n_lines)
    np.maximum.at(r_max, line, radius)
    t_tilde = radius / np.maximum(r_max[line], 1e-12)
    mean = np.bincount(line, t_tilde, n_lines) / np.maximum(count, 1)
    spread = np.sqrt(np.maximum(
        np.bincount(line, t_tilde ** 2, n_lines) / np.maximum(count, 1) - mean ** 2, 0.0))
    spread /= max(float(spread.max()), 1e-12)
    reliability = (np.minimum(1.0, 3.0 * np.maximum(0.001, spread - 0.1))
                   * np.minimum(1.0, count / HAZE_LINE_MIN_PIXELS))
    weight = reliability[line] / max(float(reliability.max()), 1e-12)
    ratio = f / np.maximum(amb, 1e-6)
    t_lb = 1.0 - np.minimum(np.minimum(ratio[..., 0], ratio[..., 1]), ratio[..., 2])
    t_est = np.maximum(np.clip(t_tilde.reshape(h, w), t_min, 1.0), t_lb)
    if lam > 0.0:
        guide = (f / scale).astype(np.float32)   # only its differences are used
        t = _wls_solve(guide, t_est, weight.reshape(h, w).astype(np.float32), lam,
                       HAZE_LINES_CG_ITERATIONS)
    else:
        t = t_est
    t = np.clip(t, t_min, 1.0)
    out = np.clip((f - (1.0 - t[..., None]) * amb) / t[..., None], 0.0, scale)
    res = restore_output(out, image, channel_axis)
    if not return_estimates:
        return res
    return MediumRestoration(image=res, ambient=amb,
                             transmission=np.repeat(t[..., None], 3, axis=-1),
                             medium=None, distance=None, dark=t_est, method="haze_lines")


#: Sea-thru backscatter bounds (Akkaynak & Treibitz 2019, §4.2): B∞ and J' in [0, 1]
#: (intensities scaled to [0, 1]), the coefficients β^B, β^D' in [0, 5] 1/m.
SEA_THRU_BOUNDS = ((0.0, 0.0, 0.0, 0.0), (1.0, 5.0, 1.0, 5.0))

#: Percentile of the direct signal in each depth bin that :func:`sea_thru` follows with depth
#: to estimate β^D (the scene's bright end taken as constant across depth).
SEA_THRU_PERCENTILE = 90.0

#: Most backscatter pixels the fit of eq. (10) is run on (an even subset beyond).
SEA_THRU_FIT_POINTS = 4096


def _backscatter_model(z: np.ndarray, b_inf: float, beta_b: float, j_prime: float,
                       beta_d: float) -> np.ndarray:
    # Sea-thru eq. (10): the veiling light plus the residual direct signal of the darkest
    # pixels, which are never exactly black.
    return b_inf * (1.0 - np.exp(-beta_b * z)) + j_prime * np.exp(-beta_d * z)


def _veiling_model(z: np.ndarray, b_inf: float, beta_b: float) -> np.ndarray:
    return b_inf * (1.0 - np.exp(-beta_b * z))


def _fit_backscatter(z: np.ndarray, values: np.ndarray) -> tuple[float, float, float, float]:
    """``(B∞, β^B, J', β^D')`` of eq. (10) fitted to the darkest pixels of one channel.

    Falls back to ``B∞ (1 − exp(−β^B z))`` (J' = 0) when there are too few points for the
    four parameters or the bounded fit does not converge; to no backscatter at all when even
    that fails.
    """
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    lo, hi = SEA_THRU_BOUNDS
    top = float(np.clip(values.max(), 0.0, 1.0))
    if z.size >= 4 and np.ptp(z) > 0:
        best: tuple[float, tuple[float, float, float, float]] | None = None
        # A few starts (the paper restarts from random points): the model is not convex.
        for beta_start in (0.1, 1.0):
            start = (top, beta_start, float(np.clip(values.min(), 0.0, 1.0)), beta_start)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", OptimizeWarning)
                    p, _ = curve_fit(_backscatter_model, z, values, p0=start, bounds=(lo, hi),
                                     maxfev=2000)
            except (RuntimeError, ValueError):
                continue
            err = float(np.sum((_backscatter_model(z, *p) - values) ** 2))
            if np.all(np.isfinite(p)) and (best is None or err < best[0]):
                best = (err, (float(p[0]), float(p[1]), float(p[2]), float(p[3])))
        if best is not None:
            return best[1]
    if z.size >= 2 and np.ptp(z) > 0:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OptimizeWarning)
                p, _ = curve_fit(_veiling_model, z, values, p0=(top, 0.5),
                                 bounds=(lo[:2], hi[:2]), maxfev=2000)
            if np.all(np.isfinite(p)):
                return float(p[0]), float(p[1]), 0.0, 0.0
        except (RuntimeError, ValueError):
            pass
    return 0.0, 0.0, 0.0, 0.0


def sea_thru(
    image: Any,
    depth: Any,
    *,
    bins: int = 10,
    fraction: float = 0.01,
    white_balance: bool = True,
    return_estimates: bool = False,
    channel_axis: int | None = -1,
) -> Any:
    """Remove water with a simplified Sea-thru (Akkaynak & Treibitz 2019) and a depth map.

    The revised underwater model ``I_c = J_c e^{−β^D_c z} + B∞_c (1 − e^{−β^B_c z})``
    (Akkaynak & Treibitz 2018; Sea-thru eq. 2) with distinct coefficients for the direct
    signal and the backscatter, inverted in three steps:

    1. Backscatter (§4.2): the depth range is split into ``bins`` equal bins; in each, the
       darkest ``fraction`` of pixels (by the sum over channels) are taken as the
       backscatter plus a small residual direct signal, and per channel
       ``B_c(z) = B∞_c (1 − e^{−β^B_c z}) + J'_c e^{−β^{D'}_c z}`` (eq. 10) is fitted to
       them with bounds (B∞, J' in [0, 1] of the intensity range; β^B, β^{D'} in [0, 5]
       1/m); too few points or a failed fit fall back to ``B∞ (1 − e^{−β^B z})``.
    2. Direct signal ``D_c = max(I_c − B_c(z), 0)``.
    3. Attenuation: the wideband ``β^D_c`` is the slope of ``log E_c(z) = log E0_c −
       β^D_c z`` fitted (weighted by the pixel counts) to the 90th percentile of ``D_c`` in
       each depth bin (:data:`SEA_THRU_PERCENTILE`), kept in [0, 5] 1/m;
       ``J_c = D_c e^{β^D_c z}``, then optionally a gray-world white balance.

    Parameters
    ----------
    image : (H, W, 3) array_like
        Underwater RGB image; uint8 / uint16 / float (dtype kept). Gray images are refused:
        the method separates the channels' attenuation.
    depth : (H, W) array_like
        Range to the scene, metres (≥ 0; NaN or inf: open water or sky, returned as the
        input). A map: the fits need a spread of depths.
    bins : int, default 10
        Number of equal depth bins (2 to 1000; 10 in the paper).
    fraction : float, default 0.01
        Darkest fraction of each bin taken as backscatter, in (0, 1] (the paper's bottom
        1 %).
    white_balance : bool, default True
        Scale the channels to a common gray-world mean after the attenuation is removed (the
        paper white-balances the result; False: the raw ``J``).
    return_estimates : bool, default False
        Return a :class:`MediumRestoration`: ``ambient`` holds B∞ (input units),
        ``transmission`` ``e^{−β^D_c z}`` (0 on the sky), ``medium`` a ``kind="water"``
        :class:`veil.media.Medium` with ``beta`` = β^D and ``beta_backscatter`` = β^B,
        ``distance`` the depth and ``dark`` the backscatter-pixel mask.
    channel_axis : int or None, default -1

    Returns
    -------
    ndarray or MediumRestoration
        The restored image (dtype of the input), or the full result.

    Raises
    ------
    VeilError
        Bad image, depth or parameters; a gray image; a depth with no finite value.

    Notes
    -----
    Simplified from the paper: β^D is one constant per channel, from the assumption that the
    scene's bright end (the 90th percentile of its reflectance) does not change with depth,
    instead of the paper's depth-dependent ``β^D_c(z)`` (a sum of two exponentials) from
    the local space-average colour (§4.3) and its refinement with the known range; two
    starting points for the backscatter fit instead of random restarts; the white balance
    is the gray-world mean. The forward-scattering ``q`` of the returned medium is not
    estimated (the default), and no glow is modelled (single scattering).

    Weak points: a scene whose brightness or colour changes with depth (a dark seabed near,
    a bright wall far) biases β^D; without truly dark pixels in a bin, the backscatter is
    over-estimated there; an error in the depth map is amplified by ``e^{β^D z}`` in the far
    field (the output is clipped); a narrow depth range makes B∞ and β^B hard to separate.

    References
    ----------
    D. Akkaynak, T. Treibitz, "Sea-thru: A method for removing water from underwater
    images", CVPR 2019, 1682–1691. D. Akkaynak, T. Treibitz, "A revised underwater image
    formation model", CVPR 2018, 6723–6732.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> clear = rng.random((64, 64, 3)) * 0.8
    >>> z = np.linspace(1.0, 10.0, 64)[:, None] * np.ones((1, 64))
    >>> td = np.exp(-np.array([0.33, 0.20, 0.29]) * z[..., None])
    >>> tb = np.exp(-np.array([0.25, 0.18, 0.22]) * z[..., None])
    >>> water = clear * td + np.array([0.10, 0.35, 0.40]) * (1 - tb)
    >>> out = sea_thru(water, z, white_balance=False)
    >>> bool(np.abs(out - clear).mean() < np.abs(water - clear).mean())
    True
    """
    arr = check_image(image, channel_axis)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise VeilError(f"sea_thru needs an RGB image (H, W, 3), got shape {arr.shape}: the "
                        "water's attenuation differs per channel, gray images are refused")
    bins = _validate.check_int(bins, "bins", minimum=2, maximum=1000)
    fraction = _validate.check_scalar(fraction, "fraction", low=0.0, high=1.0, low_open=True)
    white_balance = _validate.check_bool(white_balance, "white_balance")
    return_estimates = _validate.check_bool(return_estimates, "return_estimates")
    z = check_depth(depth, arr.shape[:2])
    if not isinstance(z, np.ndarray):
        raise VeilError(f"sea_thru needs a depth map of shape {arr.shape[:2]}, got the scalar "
                        f"{depth!r}: the fits need a spread of depths")
    finite = np.isfinite(z)
    if not finite.any():
        raise VeilError("depth is infinite (or NaN) everywhere: sea_thru needs scene depths")
    f = arr
    scale = max(1.0, float(f.max()))   # the bounds are for intensities in [0, 1]
    z_fin = z[finite]
    pix = f[finite] / scale
    edges = np.linspace(float(z_fin.min()), float(z_fin.max()), bins + 1)
    which = np.clip(np.searchsorted(edges, z_fin, side="right") - 1, 0, bins - 1)
    brightness = pix.sum(axis=-1)
    chosen = []
    for bin_index in range(bins):
        members = np.flatnonzero(which == bin_index)
        if members.size == 0:
            continue
        n = max(1, round(fraction * members.size))
        chosen.append(members[np.argpartition(brightness[members], n - 1)[:n]])
    dark_idx = np.concatenate(chosen)
    # An even subset (every bin keeps its share) when there are many points: the fit's cost
    # grows with them, its result hardly does.
    fit_idx = dark_idx[np.unique(np.linspace(0, dark_idx.size - 1,
                                             min(dark_idx.size, SEA_THRU_FIT_POINTS)).astype(int))]
    params = np.array([_fit_backscatter(z_fin[fit_idx], pix[fit_idx, c]) for c in range(3)])
    b_inf, beta_b = params[:, 0], params[:, 1]
    z_safe = np.where(finite, z, 0.0)
    backscatter = _backscatter_model(z_safe[..., None], *params.T)
    direct = np.maximum(f / scale - backscatter, 0.0)
    # Wideband attenuation from a high percentile of the direct signal in each depth bin
    # (log-linear in z): the bright end of a bin depends less on what the bin shows than
    # its mean does.
    counts = np.bincount(which, minlength=bins).astype(np.float64)
    z_mean = np.bincount(which, z_fin, bins) / np.maximum(counts, 1.0)
    d_fin = direct[finite]
    level = np.zeros((bins, 3))
    for occupied in np.flatnonzero(counts):
        level[occupied] = np.percentile(d_fin[which == occupied], SEA_THRU_PERCENTILE, axis=0)
    beta_d = np.zeros(3)
    for c in range(3):
        ok = (counts > 0) & (level[:, c] > 0)
        if np.count_nonzero(ok) >= 2 and np.ptp(z_mean[ok]) > 0:
            slope = np.polyfit(z_mean[ok], np.log(level[ok, c]), 1, w=np.sqrt(counts[ok]))[0]
            beta_d[c] = float(np.clip(-slope, 0.0, 5.0))
    t = np.where(finite[..., None], np.exp(-beta_d * z_safe[..., None]), 0.0)
    out = direct * np.exp(beta_d * z_safe[..., None])
    if white_balance:
        means = out[finite].mean(axis=0)
        out = out * (means.mean() / np.maximum(means, 1e-12))
    out = np.clip(out * scale, 0.0, scale)
    out[~finite] = f[~finite]
    res = restore_output(out, image, channel_axis)
    if not return_estimates:
        return res
    water = Medium(beta=tuple(float(v) for v in beta_d),
                   beta_backscatter=tuple(float(v) for v in beta_b),
                   ambient=tuple(float(v) for v in b_inf * scale), kind="water")
    mask = np.zeros(f.shape[:2], dtype=bool)
    mask.reshape(-1)[np.flatnonzero(finite)[dark_idx]] = True
    return MediumRestoration(image=res, ambient=b_inf * scale, transmission=t, medium=water,
                             distance=z, dark=mask, method="sea_thru")
