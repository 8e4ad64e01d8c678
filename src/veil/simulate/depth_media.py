"""Participating media with depth (SPEC §5, thesis ch. 3): attenuation, veiling light and the
depth-layered multiple-scattering glow of :class:`veil.simulate.layers.LayeredGlow`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import _grid, _validate, apsf
from .. import media as _media
from .._convolution import check_image, finish_output
from .._depth import check_camera
from .._errors import VeilError
from .._memory import check_memory, image_bytes
from .layers import LayeredGlow, in_bands

__all__ = ["MEMORY_FACTOR", "medium"]

#: Planned working memory of :func:`medium` beyond its input, in units of the image as
#: float64 (the guard of veil._memory; the measured peak is in docs/media.md).
MEMORY_FACTOR: float = 3.2


def _zoom_about(arr: np.ndarray, m: float, centre: tuple[float, float],
                order: int) -> np.ndarray:
    # Apparent magnification m about `centre` (row, col): out(p) = in(c + (p - c) / m).
    from scipy import ndimage

    h, w = arr.shape[:2]
    rows = centre[0] + (np.arange(h) - centre[0]) / m
    cols = centre[1] + (np.arange(w) - centre[1]) / m
    coords = np.meshgrid(rows, cols, indexing="ij")
    if arr.ndim == 2:
        return ndimage.map_coordinates(arr, coords, order=order, mode="nearest")
    return np.stack([ndimage.map_coordinates(arr[..., c], coords, order=order, mode="nearest")
                     for c in range(arr.shape[-1])], axis=-1)


def medium(
    image: Any,
    medium: Any,
    depth: Any = None,
    *,
    layers: int = 8,
    camera: Any = None,
    glow_scale: int | str = "auto",
    precision: str = "auto",
    channel_axis: int | None = -1,
) -> np.ndarray:
    r"""Render a participating medium with depth on a clear image (SPEC §5, thesis ch. 3).

    Per colour channel c, with ℓ the distance along the ray (metres), the direct optical
    thickness ``T_c = β_c ℓ``, ``t_c = exp(−T_c)``, the backscatter transmission
    ``t^B_c = exp(−β^B_c ℓ)``, the glow kernel ``h_{T_c, q}`` of :mod:`veil.apsf` (unit
    energy), illumination ``ι_c``, the veil's radiance ``L_c = ι_c L∞_c``
    (:func:`veil.media.veil_radiance`; ``L∞`` is ``medium.ambient``, the horizon radiance of
    the medium alone — the medium around the scene is lit as the scene is) and the *surface
    weights* ``S^o_c, S^d_c`` of each pixel's surface (below):

    .. math::

        I_c(x) = ι_c t_c f_c + L_c (1 − t^B_c)
                 + S^d_c(x) \left[ \frac{\sum_y h_{T_c(y)}(x − y)\, S^o_c(y)\, ι_c f_c(y)}
                 {\sum_y h_{T_c(y)}(x − y)\, S^d_c(y)} − L_c \right]

    - ``ι_c t_c f_c`` — the direct signal: fine detail attenuated by ``exp(−β ℓ)``, the
      scene lit through the medium (``ι``, relative to clear air: 1 in every preset, so
      depth 0 returns the input; the physical loss, 0.74–0.83 for haze / fog in the Mitsuba
      references, is a parameter);
    - ``L_c (1 − t^B_c)`` — Koschmieder's veiling light (airlight; Akkaynak & Treibitz's
      backscatter term under water);
    - the bracket — the multiple-scattered light. A surface sends its light through the
      medium as a wide glow of weight ``S^o``, and it *shadows* the medium in front of it:
      the veil before it is only ``L (1 − t − S^d)``, not Koschmieder's ``L (1 − t)``
      (the black-ground path radiance of the Mitsuba references is 13–26 % of it). The
      weights come from :mod:`veil._surface`: δ-Eddington similarity (Joseph, Wiscombe &
      Weinman 1976) and single scattering of the surface's deficit over the hemisphere it
      fills, for the surface's incidence cosine ``|n · v|`` taken from the depth map (the
      camera's intrinsics, or a pinhole of focal ``1 / pixel_angle`` at the image centre)
      and the medium's single-scattering ``albedo`` (``S^o = S^d`` for albedo 1). The glow
      reaching a pixel is normalized to its own surface's weight (the weights already hold
      the spread over the surface around it), so a scene of radiance ``L`` stays ``L``.

    The lens (``medium.kind == "lens"``) conserves energy instead:
    ``I = (1 − g) · (w f + (1 − w) h * f) + g L`` with ``w = t / (t + S)`` and glare ``g``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Clear image (scene radiance), uint8 / uint16 / float; the output keeps the dtype.
        A gray image uses the channel mean of the medium's coefficients.
    medium : veil.media.Medium or str
        The medium, or a preset name (:data:`veil.media.PRESETS`).
    depth : float or (H, W) array_like, optional
        z-depth in metres (≥ 0), or a scalar distance. ``+inf`` and NaN mean infinitely far
        (sky, or no measurement): such pixels show the ambient colour ``L`` and emit no glow.
        ``None``: ``medium.distance``; not needed for a medium with constant ``thickness``
        (misty glass, lens), which ignores it.
    layers : int, default 8
        Number of depth layers (≥ 1) for the depth-varying glow. The direct and veil terms
        are exact per pixel; only the glow kernel is interpolated linearly between layers
        placed uniformly in ℓ. More layers: more accurate, proportionally slower (the error
        against a per-pixel reference is measured in ``tests/simulate/test_simulate_medium.py``).
    camera : (fx, fy, cx, cy) or veil.data.Camera, optional
        Intrinsics in pixels: the distance along the ray is
        ``ℓ = z · sqrt(1 + ((u − c_x)/f_x)² + ((v − c_y)/f_y)²)`` (SPEC §5.1). Without it
        ``ℓ = depth``.
    glow_scale : int or "auto", default "auto"
        The glow is computed on a grid this many times coarser (block means, kernels at the
        coarse pixel angle) and interpolated back: "auto" keeps images up to 2^15 pixels at
        full resolution and uses 4 for 741×500, 8 for 1080p (measured error in
        docs/media.md: mean 5e-4, max 4e-3 at 8), coarser where the glow kernel would
        exceed :data:`veil.apsf.MAX_KERNEL_SIZE` on the coarse grid. The pixel angle is the
        medium's, or :func:`veil.media.default_pixel_angle` of the width (a 60° lens).
    precision : {"auto", "single", "double"}, default "auto"
        Arithmetic of the per-pixel terms: "auto" is float64 up to 2^20 pixels and float32
        above (relative error ~1e-7, twice less memory traffic). The glow is always float32.
    channel_axis : int or None, default -1
        Colour axis of a 3-D image.

    Returns
    -------
    ndarray
        The degraded image, same shape and dtype family as ``image`` (float output clipped
        at 0 below; integers clipped and rounded).

    Raises
    ------
    VeilError
        Bad image; depth negative, of another shape, or missing; bad camera; a medium whose
        channel count differs from the image's; ``layers < 1``.

    Notes
    -----
    Halos at depth edges: each source pixel spreads with the kernel of its *own* distance
    (scatter, not gather), so a bright near object glows over the farther background next
    to it — as scattered light in the medium in front of it does — and a distant one spreads
    its wider glow over the near object. The masks are not renormalized (no dark or bright
    seams from normalization); the occlusion of scattered background light by a near object
    is not modelled. Weak points: the kernel's *shape* ignores the albedo (only its weight
    follows it); the surfaces are taken as planes (finite objects, whose medium is lit
    round their edges, get too dark a veil: the far wall of the Mitsuba "objects" scene);
    the medium's light is taken as uniform, ``ι L∞`` (it recovers towards ``L∞`` with
    height above a dark ground; the renders' veil in front of the ground lies between the
    two); ι and L are constant over the image; the
    flat-port magnification zooms about the principal point without modelling refraction's
    distortion.

    Measured against nine Mitsuba 3 references (``docs/fidelity.md``; ρ = residual RMS over
    the render's noise, 1 is perfect): with ι and L fitted per channel ρ = 1.1–1.4 on haze,
    fog, dense fog, smog and two waters (Koschmieder 1.2–2.8), 2.7 on objects before a far
    wall with open sky, 4.5 on the night lamps (1.2 off the depth edges, where lamps cover
    part of pixels whose centre ray sees the sky); with L set to the horizon radiance and
    only ι fitted, 1.2–2.3 on the first six (Koschmieder 8.1–26.7), 3.3 on the objects and
    sky (7.7 before the veil followed ι) and 4.5 (1.2 off edges) on the lamps.

    References
    ----------
    The thesis, chapter 3; S. G. Narasimhan and S. K. Nayar, "Vision and the atmosphere",
    IJCV 48(3), 2002; D. Akkaynak and T. Treibitz, "A revised underwater image formation
    model", CVPR 2018; J. H. Joseph, W. J. Wiscombe and J. A. Weinman, "The delta-Eddington
    approximation for radiative flux transfer", J. Atmos. Sci. 33, 1976.

    Examples
    --------
    >>> import numpy as np
    >>> from veil.media import Medium
    >>> img = np.full((32, 32, 3), 0.5)
    >>> clear = Medium(beta=(0.0, 0.0, 0.0))
    >>> bool(np.allclose(medium(img, clear, 10.0), img))
    True
    >>> fog = Medium(beta=(0.1, 0.1, 0.1), q=0.9, ambient=(0.8, 0.8, 0.8))
    >>> out = medium(img, fog, np.full((32, 32), np.inf))
    >>> bool(np.allclose(out, 0.8))
    True
    """
    med = _media.as_medium(medium)
    # Working memory, measured (tests/simulate/test_simulate_memory.py, 600x800): 2.92x the
    # float64 image besides the input, plus the float64 copy of a non-float64 input; checked
    # before any allocation.
    img64, is64 = image_bytes(image)
    check_memory(img64 * (MEMORY_FACTOR + (0.0 if is64 else 1.0)), "simulate.medium")
    arr = check_image(image, channel_axis)
    gray = arr.ndim == 2
    f = arr[..., None] if gray else arr
    h, w, nch = f.shape
    layers = _validate.check_int(layers, "layers", minimum=1)
    _validate.check_choice(precision, "precision", ("auto", "single", "double"))
    p = med.per_channel(nch)
    if glow_scale is None or (isinstance(glow_scale, str) and glow_scale == "auto"):
        # The coarse-grid rule, coarser still where the kernel would exceed apsf's limit.
        pa = med.pixel_angle if med.pixel_angle is not None else _media.default_pixel_angle(w)
        scale = min(_grid.kernel_scale((h, w), apsf.GLOW_CONE / pa, apsf.MAX_KERNEL_SIZE),
                    max(1, min(h, w)))
    else:
        scale = _grid.check_glow_scale(glow_scale, (h, w))
    if med.magnification != 1.0:
        if camera is not None:
            _fx, _fy, cx, cy = check_camera(camera)
            centre = (cy, cx)
        else:
            centre = ((h - 1) / 2.0, (w - 1) / 2.0)
        f = _zoom_about(f, med.magnification, centre, order=1)

    if p["thickness"] is not None:
        out = _medium_constant(f, med, p, scale)
    else:
        if depth is None:
            if med.distance is None:
                raise VeilError(f"depth is required for medium {med.name!r} (a distance in "
                                "metres or an (H, W) depth map); or give the medium a "
                                "distance")
            depth = med.distance
        if med.magnification != 1.0:
            depth = _media.ray_length(depth, (h, w))  # the checked z, before resampling
            if np.ndim(depth) == 2:
                depth = _zoom_about(np.asarray(depth), med.magnification, centre, order=0)
        ell = _media.ray_length(depth, (h, w), camera, magnification=med.magnification)
        work = np.float64 if (precision == "double" or (
            precision == "auto" and h * w <= 2 ** 20)) else np.float32
        geometry = pinhole((h, w), med.pixel_angle, camera, med.magnification)
        # the output is written in the input's float type (integers: the working type, scaled
        # in place by finish_output)
        like = np.asarray(image).dtype
        out = _medium_depth(f, med, p, ell, layers, scale, work, geometry,
                            like if like.kind == "f" else None)
    if p["thickness"] is not None:
        np.maximum(out, 0.0, out=out)
    if gray:
        out = out[..., 0]
    return finish_output(out, image, channel_axis, owned=True)


def pinhole(shape: tuple[int, int], pixel_angle: float | None, camera: Any = None,
            magnification: float = 1.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """``((fx, fy), (cx, cy))`` in pixels: the camera's, or a pinhole of focal length
    ``1 / pixel_angle`` centred on the image (the geometry of the surface weights)."""
    h, w = shape
    if camera is not None:
        fx, fy, cx, cy = check_camera(camera)
        return (fx * magnification, fy * magnification), (cx, cy)
    pa = pixel_angle if pixel_angle is not None else _media.default_pixel_angle(w)
    return (1.0 / pa, 1.0 / pa), ((w - 1) / 2.0, (h - 1) / 2.0)


def _medium_depth(f: np.ndarray, med: Any, p: dict[str, Any], ell: np.ndarray | float,
                  layers: int, scale: int, work: type = np.float64,
                  geometry: tuple[tuple[float, float], tuple[float, float]] | None = None,
                  out_dtype: Any = None) -> np.ndarray:
    # The coarse glow first (the layer stacks of every channel in one pass), then one pass
    # over bands of rows: direct + veil + glow, clipped at 0, written into the output (of
    # out_dtype, default `work`). Memory: besides the output, the glow operator's per-pixel
    # maps and one band's temporaries.
    h, w, nch = f.shape
    beta, beta_b, amb, ill = p["beta"], p["beta_b"], p["veil"], p["illum"]
    ell_map = np.broadcast_to(np.asarray(ell, dtype=np.float64), (h, w))
    sky = ~np.isfinite(ell_map)
    any_sky = bool(sky.any())
    glow_op = None
    if np.any(beta > 0) and not np.all(sky):
        e = ell_map if np.ndim(ell) else float(ell)
        nodes = _media.layer_nodes(e, layers)
        if geometry is None:
            geometry = pinhole((h, w), med.pixel_angle)
        glow_op = LayeredGlow(e, (h, w), nodes[:, None] * beta[None, :], nodes, med.q,
                              med.model, med.pixel_angle, scale, med.glow_limit,
                              surface=(*geometry, p["albedo"]))
        del e
    out: np.ndarray = np.empty((h, w, nch), work if out_dtype is None else out_dtype)
    if glow_op is not None:
        # the glow of the contrast with the ambient; the sky emits none (weights 0)
        spectra = np.empty((*glow_op.coarse, nch), np.float32)
        for c, stack in enumerate(glow_op.layer_stacks(f)):
            spectra[..., c] = glow_op.channel_spectrum(
                glow_op.source(stack, c, ill[c], amb[c]), c)
        terms = glow_op.glow_terms(glow_op.spectra_to_coarse(spectra), amb)
        rows = glow_op.band_rows()
    else:
        terms = None
        rows = max(1, LayeredGlow.BAND_PIXELS // max(w, 1))
    direct_type = np.result_type(ill.dtype, work)  # ι t is formed in the wider of the two

    def render(start: int, stop: int) -> None:
        # Bands of rows start:stop. Band-sized scratch arrays are reused from band to band
        # (fresh ones of this size cost more than the arithmetic); channels of equal
        # coefficients (grey media) share their transmission and veil.
        scratch: dict[Any, np.ndarray] = {}

        def buffer(key: Any, dtype: Any, n: int, lead: tuple[int, ...] = ()) -> np.ndarray:
            if key not in scratch:
                scratch[key] = np.empty((*lead, rows, w), dtype)
            return scratch[key][..., :n, :]

        mixed: np.ndarray = np.empty((rows, w, nch), work)  # a band's result, channels interleaved
        for r0 in range(start, stop, rows):
            r1 = min(stop, r0 + rows)
            n = r1 - r0
            glow = None if glow_op is None or terms is None else glow_op.band_glow(
                terms, r0, r1)
            sky_rows = sky[r0:r1] if any_sky else None
            ell_safe = buffer("ell", work, n)
            np.copyto(ell_safe, ell_map[r0:r1], casting="same_kind")
            if sky_rows is not None:
                ell_safe[sky_rows] = 0.0
            # the channels as contiguous planes, in one pass (faster than channel by channel)
            planes = buffer("planes", work, n, (nch,))
            planes[...] = f[r0:r1].transpose(2, 0, 1)
            trans: dict[float, np.ndarray] = {}
            lit: dict[tuple[float, float], np.ndarray] = {}
            veils: dict[tuple[float, float, bool], np.ndarray] = {}
            for c in range(nch):
                if float(beta[c]) not in trans:
                    # direct transmission
                    t = buffer(("t", len(trans)), work, n)
                    np.multiply(ell_safe, work(-beta[c]), out=t)
                    trans[float(beta[c])] = np.exp(t, out=t)
                t = trans[float(beta[c])]
                if (float(beta[c]), float(ill[c])) not in lit:
                    lit[float(beta[c]), float(ill[c])] = np.multiply(
                        ill[c], t, out=buffer(("lit", len(lit)), direct_type, n))
                direct = np.multiply(lit[float(beta[c]), float(ill[c])], planes[c],
                                     out=buffer("direct", direct_type, n))
                key = (float(beta_b[c]), float(amb[c]), bool(beta_b[c] == beta[c]))
                if key not in veils:
                    if beta_b[c] == beta[c]:
                        t_b = t
                    else:
                        t_b = np.multiply(ell_safe, -beta_b[c], out=buffer(
                            ("t_b", len(veils)), np.result_type(work, beta_b.dtype), n))
                        np.exp(t_b, out=t_b)
                    veil = np.subtract(1.0, t_b, out=buffer(("veil", len(veils)), t_b.dtype, n))
                    veil *= amb[c]
                    veils[key] = veil
                band = np.add(direct, veils[key], out=buffer("band", work, n))
                if sky_rows is not None:
                    band[sky_rows] = amb[c]  # infinitely far: only the ambient light
                if glow is not None:
                    band += glow[c]
                np.maximum(band, 0.0, out=band)
                mixed[:n, :, c] = band
            out[r0:r1] = mixed[:n]  # one contiguous pass over the output's rows

    in_bands(render, h, rows, h * w)
    return out


def _medium_constant(f: np.ndarray, med: Any, p: dict[str, Any], scale: int) -> np.ndarray:
    # Thin layer of constant optical thickness (misty glass) or a lens.
    h, w, _ = f.shape
    T = p["thickness"]
    t = np.exp(-T)
    glow_op = LayeredGlow(1.0, (h, w), T[None, :], np.array([1.0]), med.q, med.model,
                          med.pixel_angle, scale,
                          math.inf if med.kind == "lens" else med.glow_limit)
    if med.kind == "lens":
        S = np.array([apsf.glow_weights(float(x), float(med.q))[1] for x in T])
        wdir = t / (t + S)
        spread = glow_op.apply(f) / np.where(S > 0, S, 1.0)  # h * f (unit-weight glow)
        blurred = wdir * f + (1.0 - wdir) * spread
        glare = med.glare
        amb = p["ambient"] if p["ambient"] is not None else f.mean(axis=(0, 1))
        return (1.0 - glare) * blurred + glare * amb
    amb, ill = p["ambient"], p["illum"]
    t_b = np.exp(-T)
    return ill * t * f + amb * (1.0 - t_b) + glow_op.apply(ill * f - amb)
