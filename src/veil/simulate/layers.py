"""The layered glow operator of :func:`veil.simulate.medium`, shared with restoration.

The glow of every depth layer is summed in the DCT domain (reflect borders are exact there,
see :func:`veil.simulate.dct_eigenvalues`), on a grid ``scale`` times coarser than the image:
the glow is wide and low-frequency, the sharp detail travels in the direct term at full size.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import numpy as np

from .. import _grid
from .._convolution import dct_eigenvalues
from ..media import default_pixel_angle
from .weathering import warn_large_kernel, weather_kernel

__all__ = ["STACK_SLICE", "THREAD_PIXELS", "LayeredGlow", "glow_eigenvalues", "in_bands"]

T_result = TypeVar("T_result")

#: Pixels per slice when the layer stacks are accumulated (bounds the temporary memory).
STACK_SLICE: int = 2 ** 17

#: Pixels per thread of the full-resolution passes (smaller images run in one thread).
THREAD_PIXELS: int = 2 ** 19


def in_bands(fn: Callable[[int, int], T_result], rows: int, step: int, pixels: int
             ) -> list[T_result]:
    """``fn(r0, r1)`` over consecutive row ranges covering ``0:rows``, in threads.

    The ranges start on multiples of ``step``; one per thread, a thread per
    :data:`THREAD_PIXELS` pixels up to the CPU count (NumPy releases the GIL in its loops).
    ``fn`` must write disjoint rows: the results, in row order, are the same for any number
    of threads.
    """
    n = max(1, min(os.cpu_count() or 1, pixels // THREAD_PIXELS, -(-rows // step)))
    if n == 1:
        return [fn(0, rows)]
    per = -(-rows // (n * step)) * step
    bounds = [(r0, min(rows, r0 + per)) for r0 in range(0, rows, per)]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(bounds)) as pool:
        return list(pool.map(lambda b: fn(*b), bounds))


@functools.lru_cache(maxsize=48)
def glow_eigenvalues(T: float, q: float, model: str, pixel_angle: float | None,
                     shape: tuple[int, int], include_direct: bool = False) -> np.ndarray:
    """DCT-domain eigenvalues (float32, read-only) of the glow kernel h_{T,q} on ``shape``."""
    k = weather_kernel(T, q, model=model, pixel_angle=pixel_angle,
                       include_direct=include_direct)
    lam = dct_eigenvalues(k, shape).astype(np.float32)
    lam.setflags(write=False)
    return lam


class LayeredGlow:
    """The layered glow operator ``G x = Σ_k S_k · h_k * (W_k x)`` of :func:`veil.simulate.medium`.

    Layers are distances ``nodes`` (m); per channel the optical thickness of layer k is
    ``T_kc = beta_c · nodes[k]`` (or the medium's constant thickness), ``S_kc`` the scattered
    fraction and ``h_kc`` the glow kernel of :func:`veil.apsf.kernel` at the coarse grid's
    pixel angle ``scale · pixel_angle`` (``None``: :func:`veil.media.default_pixel_angle` of
    the image width). ``W_k`` are hat functions in ℓ (each pixel split
    linearly between its two neighbouring layers); the masked images are block-averaged onto
    the coarse grid in one pass (dense block sums for the pixels of each block's nearest
    layer, ``np.bincount`` for the few others), transformed together by one DCT-II per
    channel, weighted by the kernels' DCT eigenvalues, summed over layers and transformed
    back once. The full-resolution passes run in bands of rows, over threads for large
    images (:func:`in_bands`).

    With ``surface=((fx, fy), (cx, cy), albedo)`` (depth media) the weights are those of
    :mod:`veil._surface` instead: per layer, channel and coarse pixel (the incidence of its
    surface), ``S_o`` on the sources and, per receiving pixel, ``S_d(x) · (N / D − L)`` with
    ``N`` the spread of the weighted sources and ``D`` that of ``S_d`` (sky pixels:
    ``N − L D``); ``flat=True`` takes every surface head-on (a pseudo-distance). ``S_k``
    is then the layer mean of ``S_o``, for the preconditioners that want one number.
    """

    def __init__(self, ell: np.ndarray | float, shape: tuple[int, int], T_nodes: np.ndarray,
                 nodes: np.ndarray, q: float, model: str, pixel_angle: float | None,
                 scale: int, glow_limit: float = math.inf,
                 surface: tuple[tuple[float, float], tuple[float, float], np.ndarray]
                 | None = None, flat: bool = False):
        from .. import apsf

        h, w = shape
        self.shape, self.nodes, self.scale = shape, nodes, scale
        hc, wc = -(-h // scale), -(-w // scale)
        self.coarse = (hc, wc)
        pa = default_pixel_angle(w) if pixel_angle is None else pixel_angle
        warn_large_kernel(2 * math.ceil(apsf.GLOW_CONE / pa) + 1, shape)
        K = T_nodes.shape[0]
        self.T = T_nodes  # (K, C)
        self.S = np.zeros_like(T_nodes)
        # the cached unit-weight eigenvalues of each (layer, channel); None: no scattering
        self._lam: list[list[np.ndarray | None]] = [[None] * T_nodes.shape[1]
                                                    for _ in range(K)]
        for k in range(K):
            for c in range(T_nodes.shape[1]):
                t = float(T_nodes[k, c])
                if not np.isfinite(t) or t <= 1e-9:
                    continue  # no scattering at T = 0
                # Glow weight: the APSF's scattered fraction, capped at glow_limit · e^{-T}
                # (see Medium.glow_limit).
                self.S[k, c] = min(apsf.glow_weights(t, float(q))[1], glow_limit * math.exp(-t))
                tk, qk = apsf.glow_shape_point(t, float(q))
                self._lam[k][c] = glow_eigenvalues(round(tk, 12), qk, str(model),
                                                   float(pa * scale), self.coarse)
        self.surface = False
        self._spread: np.ndarray | None = None
        # pixels per block (the last row and column of blocks may be partial)
        rows = np.minimum(scale, h - np.arange(hc) * scale)
        cols = np.minimum(scale, w - np.arange(wc) * scale)
        counts = (rows[:, None] * cols[None, :]).reshape(-1).astype(np.float32)
        self._inv_count = 1.0 / np.maximum(counts, 1.0)
        self._set_layers(np.broadcast_to(np.asarray(ell, dtype=np.float64), shape))
        if surface is not None:
            self._set_surface(ell, q, glow_limit, *surface, flat=flat)

    def _set_layers(self, ell_map: np.ndarray) -> None:
        # Layer index k0 and fraction a of every pixel (ℓ between nodes k0 and k0 + 1), kept
        # in a dense form: each block has a base layer m (the nearest of its pixels); a
        # pixel in layer m (a `main` pixel) gives 1 − a to layer m and v = a to m + 1 (v is
        # 0 elsewhere), so the block sums of the layer stacks are dense reductions. The few
        # pixels of a block in farther layers (at depth edges, and where a layer boundary
        # crosses the block) are listed apart; the sky is in neither. Built in bands of
        # whole blocks, so the temporaries stay small.
        h, w = self.shape
        s, K = self.scale, self.T.shape[0]
        hc, wc = self.coarse
        hp, wp = hc * s, wc * s
        ktype = np.int8 if K < 127 else np.int32
        self._block_col = np.arange(wp) // s  # the block column of every pixel column
        self._v = np.zeros((hp, wp), np.float32)
        self._main = np.zeros((hp, wp), bool)
        base = np.empty((hc, wc), ktype)
        wsums = np.empty((2, 1, hc, wc))
        band = max(s, STACK_SLICE // wp // s * s)

        def build(start: int, stop: int) -> tuple[bool, list[tuple[np.ndarray, ...]]]:
            any_sky = False
            extras: list[tuple[np.ndarray, ...]] = []
            for r0 in range(start, stop, band):
                r1 = min(stop, r0 + band)
                c0, c1 = r0 // s, r1 // s
                ell_rows = ell_map[r0:min(r1, h)]
                finite = np.isfinite(ell_rows)
                all_finite = bool(finite.all())
                k0: np.ndarray
                a: np.ndarray
                if K == 1:
                    k0 = np.zeros(ell_rows.shape, ktype)
                    a = np.zeros(ell_rows.shape)
                else:
                    # the nodes are uniform in ℓ (media.layer_nodes): ℓ → position is affine
                    nodes = self.nodes
                    if all_finite:
                        pos = ell_rows - nodes[0]
                    else:
                        pos = np.where(finite, ell_rows, nodes[0])
                        pos -= nodes[0]
                    pos *= (K - 1) / (nodes[-1] - nodes[0])
                    np.clip(pos, 0.0, K - 1, out=pos)
                    k0 = pos.astype(ktype)  # floor: pos >= 0
                    np.minimum(k0, K - 2, out=k0)
                    a = np.subtract(pos, k0, out=pos)  # float64, rounded to float32 in _v
                if not all_finite:
                    any_sky = True
                    k0[~finite] = K
                if k0.shape != (r1 - r0, wp):
                    k0 = np.pad(k0, ((0, r1 - r0 - k0.shape[0]), (0, wp - w)), constant_values=K)
                    a = np.pad(a, ((0, r1 - r0 - a.shape[0]), (0, wp - w)))
                # the base layer of each block: its nearest layer (K: no finite pixel)
                m = k0[0::s].copy()
                for i in range(1, s):
                    np.minimum(m, k0[i::s], out=m)
                bm = m[:, 0::s].copy()
                for j in range(1, s):
                    np.minimum(bm, m[:, j::s], out=bm)
                base[c0:c1] = bm
                # the block's layer at every column (long runs for the comparison's inner loop)
                bm_cols = np.where(bm < K, bm, -1).take(self._block_col, axis=1)
                main = self._main[r0:r1]
                np.equal(k0.reshape(c1 - c0, s, wp), bm_cols[:, None, :],
                         out=main.reshape(c1 - c0, s, wp))
                v = self._v[r0:r1]
                v[...] = a
                not_main = ~main[:finite.shape[0], :w]
                extra = np.flatnonzero(not_main if all_finite else not_main & finite)
                er, ec = extra // w, extra % w
                extras.append((er + r0, ec, k0[er, ec], v[er, ec]))
                v *= main  # v = a on the main pixels only
                # the layer weights' own block sums (layer_stack(None)), while the maps are hot
                _block_sums(np.subtract(main, v, dtype=np.float32), s, wsums[0, 0, c0:c1])
                _block_sums(v, s, wsums[1, 0, c0:c1])
            return any_sky, extras

        results = in_bands(build, hp, band, hp * wp)
        self._any_sky = any(sky for sky, _ in results)
        extras = [e for _, band_extras in results for e in band_extras]
        er, ec, ek, ea = (np.concatenate(parts) for parts in zip(*extras))
        self._base = base.reshape(-1).astype(np.intp)
        self._extra = (er, ec, ek.astype(np.intp) * (hc * wc) + (er // s) * wc + ec // s,
                       ea.astype(np.float32))
        self._wbar = self._finish_stacks(wsums, np.ones((1, er.size), np.float32))[0]

    def _set_surface(self, ell: np.ndarray | float, q: float, glow_limit: float,
                     focal: tuple[float, float], centre: tuple[float, float],
                     albedo: np.ndarray, flat: bool = False) -> None:
        # Surface weights (veil._surface): S_o on the object light and S_d on the veil it
        # withholds, per layer, channel and coarse pixel, from the incidence cosine of the
        # surfaces. The scalar S of each layer becomes the mean of S_o, for the
        # preconditioners that want one number per layer (restoration).
        from .. import _surface

        self._cw = _surface.CoarseWeights(self.wbar, self.nodes, self.T, float(q),
                                          np.asarray(albedo, np.float64), glow_limit, focal,
                                          centre, self.scale, flat=flat or np.ndim(ell) == 0)
        self.surface = True
        self.S = self._cw.layer_means().astype(np.float64)
        self._surface_spread()  # now, while the caller holds little memory

    def weights(self, c: int, which: int) -> np.ndarray:
        """Surface weights of channel ``c``: ``which`` 0 → S_o, 1 → S_d; (K, Hc, Wc) float32,
        read-only."""
        return self._cw.weights(c, which)

    def channel_eig(self, c: int, unit: bool = False) -> np.ndarray:
        """``S_kc λ_kc`` of channel ``c``: (K, Hc, Wc) float32 (built on demand).

        ``unit``: the kernels' eigenvalues ``λ_kc`` alone (surface weights apply in space).
        """
        out = np.zeros((len(self._lam), *self.coarse), np.float32)
        for k, row in enumerate(self._lam):
            lam = row[c]
            if lam is not None:
                out[k] = lam if unit else self.S[k, c] * lam
        return out

    @property
    def wbar(self) -> np.ndarray:
        """Block means of the layer weights ``W_k``: (K, Hc, Wc) float32 (built with the layer
        maps)."""
        return self._wbar

    def _surface_spread(self) -> np.ndarray:
        """``D = Σ_y h_y S_d(y)`` on the coarse grid, (Hc, Wc, C) (CoarseWeights.spread)."""
        if self._spread is None:
            keys = [tuple(self.T[:, c].tolist()) for c in range(self.T.shape[1])]
            self._spread = self._cw.spread(lambda c: self.channel_eig(c, True), keys)
        return self._spread

    #: Image rows per band of :meth:`glow_bands` (a multiple of the grid step is taken).
    BAND_PIXELS = 2 ** 16

    def band_rows(self) -> int:
        """Rows per band of :meth:`glow_bands`: about :data:`BAND_PIXELS` pixels, whole coarse
        rows."""
        rows = max(1, self.BAND_PIXELS // max(self.shape[1], 1))
        return max(self.scale, rows // self.scale * self.scale)

    def glow_bands(self, N: np.ndarray | None, ambient: np.ndarray | None
                   ) -> Iterator[tuple[int, int, list[np.ndarray]]]:
        """The surface-weighted glow at full resolution, band by band.

        ``N`` (Hc, Wc, C) the coarse glow ``Σ_y h_y S_o(y) x(y)`` of the sources (None: 0),
        ``ambient`` (C,) the L whose withheld veil is subtracted (None: 0). A pixel with a
        surface gets ``S_d(x) · (N / D − L)`` with its own ``S_d(x)`` (the layers' weights at
        its distance, the incidence of its block), a sky pixel ``N − L D``
        (CoarseWeights.spread); the coarse maps are interpolated bilinearly.

        Yields ``(r0, r1, glow)``: rows ``r0:r1`` of the image and their glow, one
        (r1 − r0, W) float32 array per channel.
        """
        terms = self.glow_terms(N, ambient)
        rows = self.band_rows()
        for r0 in range(0, self.shape[0], rows):
            r1 = min(self.shape[0], r0 + rows)
            yield r0, r1, self.band_glow(terms, r0, r1)

    def glow_terms(self, N: np.ndarray | None, ambient: np.ndarray | None) -> dict[str, Any]:
        """The coarse maps :meth:`band_glow` interpolates (see :meth:`glow_bands`)."""
        from .. import _surface

        K = self.T.shape[0]
        hc, wc = self.coarse
        nb = hc * wc
        R, Sk = _surface.glow_terms(N, self._surface_spread(), ambient)
        C = R.shape[-1]
        _er, _ec, ebins, ea = self._extra
        eb = 1.0 - ea
        ar = np.arange(nb)
        # per distinct S_d map (grey media share one): the layer m and m + 1 weights of each
        # block at every pixel column (two zero layers past the last for the sky), and the
        # weights of the extra pixels
        tables: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        same: list[int] = []
        for c in range(C):
            sd_map = self.weights(c, 1)
            j = next((j for j, t in enumerate(tables) if np.array_equal(t[0], sd_map)),
                     len(tables))
            if j == len(tables):
                tab = np.zeros((K + 2, nb), np.float32)
                tab[:K] = sd_map.reshape(K, nb)
                sd_extra = tab.reshape(-1)[ebins] * eb
                sd_extra += tab.reshape(-1)[ebins + nb] * ea
                tables.append((
                    sd_map,
                    tab[self._base, ar].reshape(hc, wc).take(self._block_col, axis=1),
                    tab[self._base + 1, ar].reshape(hc, wc).take(self._block_col, axis=1),
                    sd_extra))
            same.append(j)
        return {"R": [np.ascontiguousarray(R[..., c:c + 1]) for c in range(C)],
                "sky": [np.ascontiguousarray(Sk[..., c:c + 1]) for c in range(C)],
                "tables": tables, "same": same}

    def band_glow(self, terms: dict[str, Any], r0: int, r1: int) -> list[np.ndarray]:
        """The glow of rows ``r0:r1`` (``r0`` on a coarse row), one (r1 − r0, W) float32
        array per channel, from ``terms = glow_terms(N, ambient)``."""
        from .. import _grid

        w = self.shape[1]
        s = self.scale
        wp = self.coarse[1] * s
        er, ec = self._extra[:2]
        c0, c1 = r0 // s, -(-r1 // s)
        v = self._v[c0 * s:c1 * s].reshape(c1 - c0, s, wp)
        b = 1.0 - v
        lo, hi = np.searchsorted(er, [r0, r1])
        band = (slice(0, r1 - r0), slice(0, w))
        sds = []
        for _, t0, t1, sd_extra in terms["tables"]:
            # (1 − a) t0 + a t1 on the main pixels; the extra pixels are set apart and the
            # sky's value is replaced below
            sd = (b * t0[c0:c1, None, :]).reshape((c1 - c0) * s, wp)[band]
            sd += (v * t1[c0:c1, None, :]).reshape((c1 - c0) * s, wp)[band]
            sd[er[lo:hi] - r0, ec[lo:hi]] = sd_extra[lo:hi]
            sds.append(sd)
        sky = None
        if self._any_sky:
            sky = ~self._main[r0:r1, :w]
            sky[er[lo:hi] - r0, ec[lo:hi]] = False
            if not sky.any():
                sky = None
        glow = []
        for c, j in enumerate(terms["same"]):
            # channel by channel: contiguous maps for the per-pixel products
            g = _grid.upsample_rows(terms["R"][c], self.shape, s, r0, r1)[..., 0]
            g *= sds[j]
            if sky is not None:
                np.copyto(g, _grid.upsample_rows(terms["sky"][c], self.shape, s, r0, r1)[..., 0],
                          where=sky)
            glow.append(g)
        return glow

    def _assemble(self, out: np.ndarray, N: np.ndarray | None,
                  ambient: np.ndarray | None) -> None:
        """``out +=`` the surface-weighted glow of :meth:`glow_bands`, in place."""
        for r0, r1, glow in self.glow_bands(N, ambient):
            for c, g in enumerate(glow):
                out[r0:r1, :, c] += g

    def source(self, stack: np.ndarray, c: int, gain: float = 1.0, offset: float = 0.0
               ) -> np.ndarray:
        """The glow's source stack of channel ``c`` from ``stack = layer_stack(f)``.

        Without surface weights, ``gain · W f − offset · W`` (the weight S is in the
        eigenvalues); with them, the object's light ``gain · S_o · W f`` alone (the veil the
        surface withholds, ``offset · S_d``, is local: :meth:`glow_terms`).
        """
        if self.surface:
            out = self.weights(c, 0) * stack
            if gain != 1.0:
                out *= np.float32(gain)
            return out
        if gain == 1.0 and offset == 0.0:
            return stack
        out = gain * stack
        if offset != 0.0:
            out -= np.float32(offset) * self.wbar
        return out

    def add_ambient(self, out: np.ndarray, ambient: np.ndarray) -> None:
        """``out += G_d L``: the glow of the constant ``ambient`` (C,) (what it withholds)."""
        amb = np.asarray(ambient, np.float32)
        if self.surface:
            self._assemble(out, None, -amb)
            return
        self.add_stacks(out, [a * self.wbar for a in amb])

    @property
    def eig(self) -> np.ndarray:
        """``S λ`` of every layer and channel: (K, C, Hc, Wc) float32 (built on demand)."""
        return np.stack([self.channel_eig(c) for c in range(self.T.shape[1])], axis=1)

    def layer_stack(self, xc: np.ndarray | None, gain: float = 1.0, offset: float = 0.0
                    ) -> np.ndarray:
        """Block means of ``W_k · (gain · x − offset)`` for one channel ``x`` (H, W).

        ``xc=None`` stands for an image of ones (the layer weights themselves).

        Returns (K, Hc, Wc) float32 (see :meth:`layer_stacks`).
        """
        return self.layer_stacks(None if xc is None else xc[..., None], gain, offset)[0]

    def layer_stacks(self, x: np.ndarray | None, gain: float = 1.0, offset: float = 0.0
                     ) -> list[np.ndarray]:
        """:meth:`layer_stack` of every channel of ``x`` (H, W, C), in one pass.

        ``x=None``: one image of ones. The values are taken as float32 (after ``gain`` and
        ``offset``) and summed in float64, in bands of :data:`STACK_SLICE` pixels, so the
        memory beyond the operator's own arrays stays small. Returns C arrays (K, Hc, Wc)
        float32.
        """
        s = self.scale
        hc, wc = self.coarse
        wp = wc * s
        C = 1 if x is None else x.shape[-1]
        sums = np.empty((2, C, hc, wc))  # the base layer's and the next one's
        band = max(s, STACK_SLICE // wp // s * s)  # rows per slice, whole blocks
        er, ec = self._extra[:2]
        # the values of the extra pixels, gathered band by band (channels first)
        xe = np.ones((C, er.size), np.float32)

        def block_sums(start: int, stop: int) -> None:
            for r0 in range(start, stop, band):
                r1 = min(stop, r0 + band)
                c0, c1 = r0 // s, r1 // s
                main, v = self._main[r0:r1], self._v[r0:r1]
                if x is None:
                    _block_sums(np.subtract(main, v, dtype=np.float32), s, sums[0, 0, c0:c1])
                    _block_sums(v, s, sums[1, 0, c0:c1])
                    continue
                # x (1 − a) as x − x a, on the main pixels (0 elsewhere: v = 0 there)
                xb = self._band_values(x, r0, r1, wp, gain, offset)  # (C, rows, Wp)
                lo, hi = np.searchsorted(er, [r0, r1])
                xe[:, lo:hi] = xb[:, er[lo:hi] - r0, ec[lo:hi]]
                x0 = xb * main
                xb *= v
                x0 -= xb
                _block_sums(x0, s, sums[0, :, c0:c1])
                _block_sums(xb, s, sums[1, :, c0:c1])

        in_bands(block_sums, hc * s, band, hc * s * wp)
        return self._finish_stacks(sums, xe)

    def _finish_stacks(self, sums: np.ndarray, xe: np.ndarray) -> list[np.ndarray]:
        # The layer stacks from the block sums of the main pixels, (2, C, Hc, Wc) (their
        # base layer's and the next one's), and the values (C, E) float32 of the extra pixels.
        K = self.T.shape[0]
        hc, wc = self.coarse
        nb = hc * wc
        _er, _ec, ebins, ea = self._extra
        if ebins.size:
            # x (1 − a) to the pixel's layer, x a to the next one (one layer of nb on)
            ebins2 = np.concatenate([ebins, ebins + nb])
            ax = ea * xe
            xe = xe - ax
            extra = np.concatenate([xe, ax], axis=1).astype(np.float64)
        base = self._base * nb + np.arange(nb)  # the base layer's bins, layer-major
        out = []
        for c in range(sums.shape[1]):
            stack = np.zeros((K + 2) * nb)
            stack[base] = sums[0, c].reshape(-1)
            stack[base + nb] += sums[1, c].reshape(-1)
            if ebins.size:
                stack += np.bincount(ebins2, weights=extra[c], minlength=(K + 2) * nb)
            means = np.multiply(stack[:K * nb].reshape(K, nb), self._inv_count,
                                out=np.empty((K, nb), np.float32))
            out.append(means.reshape(K, hc, wc))
        return out

    def _band_values(self, x: np.ndarray, r0: int, r1: int, wp: int, gain: float,
                     offset: float) -> np.ndarray:
        # rows r0:r1 of x (H, W, C) as float32 after gain and offset, channels first
        # (C, rows, Wp), zero-padded to whole blocks
        h, w = self.shape
        xb = x[r0:min(r1, h)]
        if gain != 1.0 or offset != 0.0:
            xb = gain * xb - offset
        planes = (np.empty if xb.shape[:2] == (r1 - r0, wp) else np.zeros)(
            (xb.shape[-1], r1 - r0, wp), np.float32)
        planes[:, :xb.shape[0], :w] = xb.transpose(2, 0, 1)  # one pass: faster than per channel
        return planes

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``Σ_k S_k h_k * (W_k x)`` for ``x`` (H, W, C): each source spreads by its layer."""
        return self.apply_stacks(self.layer_stacks(x))

    def apply_stacks(self, stacks: list[np.ndarray]) -> np.ndarray:
        """The glow from per-channel coarse layer stacks (K, Hc, Wc) (see layer_stack)."""
        if self.surface:
            out = np.zeros((*self.shape, len(stacks)), np.float32)
            self._assemble(out, self._coarse_glow(stacks), None)
            return out
        return _grid.upsample(self._coarse_glow(stacks), self.shape, self.scale)

    def add_stacks(self, out: np.ndarray, stacks: list[np.ndarray]) -> None:
        """``out += apply_stacks(stacks)`` for ``out`` (H, W, C), without a full-size glow."""
        if self.surface:
            self._assemble(out, self._coarse_glow(stacks), None)
            return
        _grid.upsample_add(self._coarse_glow(stacks), out, self.scale)

    def channel_spectrum(self, stack: np.ndarray, c: int) -> np.ndarray:
        """The coarse glow of channel ``c`` in the DCT domain, from its layer stack: (Hc, Wc).

        Channel by channel, so only one stack is held at a time; :meth:`spectra_to_coarse`
        then transforms all channels back (:meth:`glow_terms` and :meth:`band_glow` add them
        to the image).
        """
        from scipy import fft as sfft

        spec = sfft.dctn(stack, type=2, axes=(1, 2), norm="ortho", workers=-1)
        return np.einsum("kij,kij->ij", spec, self.channel_eig(c, unit=self.surface))

    @staticmethod
    def spectra_to_coarse(spectra: np.ndarray) -> np.ndarray:
        """The coarse glow (Hc, Wc, C) from its DCT-domain spectra (:meth:`channel_spectrum`)."""
        from scipy import fft as sfft

        return sfft.idctn(spectra, type=2, axes=(0, 1), norm="ortho", workers=-1)

    def _coarse_glow(self, stacks: list[np.ndarray]) -> np.ndarray:
        from scipy import fft as sfft

        acc = np.empty((*self.coarse, len(stacks)), np.float32)
        for c, stack in enumerate(stacks):
            acc[..., c] = self.channel_spectrum(self.source(stack, c), c)
        return sfft.idctn(acc, type=2, axes=(0, 1), norm="ortho", workers=-1)


def _block_sums(x: np.ndarray, s: int, out: np.ndarray) -> None:
    """``out`` (float64) = the sums of the ``s × s`` blocks over the last two axes of ``x``
    (both multiples of s).

    Sums of strided slices: faster than a reduction over two axes of a reshape.
    """
    rows = x[..., 0::s, :].astype(np.float64)
    for i in range(1, s):
        rows += x[..., i::s, :]
    out[...] = rows[..., 0::s]
    for j in range(1, s):
        out += rows[..., j::s]
