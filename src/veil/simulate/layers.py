"""The layered glow operator of :func:`veil.simulate.medium`, shared with restoration.

The glow of every depth layer is summed in the DCT domain (reflect borders are exact there,
see :func:`veil.simulate.dct_eigenvalues`), on a grid ``scale`` times coarser than the image:
the glow is wide and low-frequency, the sharp detail travels in the direct term at full size.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .. import _grid
from .._convolution import dct_eigenvalues
from ..media import default_pixel_angle
from .weathering import warn_large_kernel, weather_kernel

__all__ = ["STACK_SLICE", "LayeredGlow", "glow_eigenvalues"]

#: Pixels per slice when the layer stacks are accumulated (bounds the temporary memory).
STACK_SLICE: int = 2 ** 14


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
    the coarse grid in one pass (``np.bincount``), transformed together by one DCT-II per
    channel, weighted by the kernels' DCT eigenvalues, summed over layers and transformed
    back once.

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
        self._wbar: np.ndarray | None = None
        self._spread: np.ndarray | None = None
        # Layer index k0 and fraction a of every pixel (ℓ between nodes k0 and k0 + 1);
        # the sky goes to a dummy layer K that is dropped.
        ell_map = np.broadcast_to(np.asarray(ell, dtype=np.float64), shape)
        finite = np.isfinite(ell_map)
        if K == 1:
            k0 = np.zeros(shape, np.int64)
            a = np.zeros(shape, np.float32)
        else:
            # the nodes are uniform in ℓ (media.layer_nodes): the position is affine in ℓ
            pos = np.where(finite, ell_map, nodes[0])
            pos = pos - nodes[0]
            pos *= (K - 1) / (nodes[-1] - nodes[0])
            np.clip(pos, 0.0, K - 1, out=pos)
            k0 = np.minimum(np.floor(pos).astype(np.int64), K - 2)
            a = (pos - k0).astype(np.float32)
        k0 = np.where(finite, k0, K)
        a = np.where(finite, a, 0.0).astype(np.float32)
        rows = np.arange(h) // scale
        cols = np.arange(w) // scale
        block = (rows[:, None] * wc + cols[None, :]).reshape(-1)
        nb = hc * wc
        # One bin index per pixel, block-major (block, layer k0): a band of rows touches a
        # contiguous range of bins, and the share a of layer k0 + 1 lands in the next bin
        # (see layer_stack), so no second index array is kept.
        index = block * (K + 1) + k0.reshape(-1)
        self._index = index.astype(np.int32) if (K + 1) * nb < 2 ** 31 else index
        del index
        self._a = a.reshape(-1)
        self._nbins = (K + 1) * nb
        counts = np.bincount(block, minlength=nb).astype(np.float32)
        self._inv_count = 1.0 / np.maximum(counts, 1.0)
        self.finite = finite
        if surface is not None:
            # the full-size temporaries go first: the surface set-up runs on the coarse grid
            del ell_map, finite, k0, a, rows, cols, block, counts
            if K > 1:
                del pos
            self._set_surface(ell, q, glow_limit, *surface, flat=flat)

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
        """Block means of the layer weights ``W_k``: (K, Hc, Wc) float32 (cached)."""
        if self._wbar is None:
            self._wbar = self.layer_stack(None)
        return self._wbar

    def _surface_spread(self) -> np.ndarray:
        """``D = Σ_y h_y S_d(y)`` on the coarse grid, (Hc, Wc, C) (CoarseWeights.spread)."""
        if self._spread is None:
            keys = [tuple(self.T[:, c].tolist()) for c in range(self.T.shape[1])]
            self._spread = self._cw.spread(lambda c: self.channel_eig(c, True), keys)[1]
        return self._spread

    def _assemble(self, out: np.ndarray, N: np.ndarray | None,
                  ambient: np.ndarray | None) -> None:
        """``out +=`` the surface-weighted glow, at full resolution (in place).

        ``N`` (Hc, Wc, C) the coarse glow ``Σ_y h_y S_o(y) x(y)`` of the sources (None: 0),
        ``ambient`` (C,) the L whose withheld veil is subtracted (None: 0). A pixel with a
        surface gets ``S_d(x) · (N / D − L)`` with its own ``S_d(x)`` (the layers' weights at
        its distance, the incidence of its block), a sky pixel ``N − L D``
        (CoarseWeights.spread); the coarse maps are interpolated bilinearly, band by band.
        """
        from .. import _grid, _surface

        h, w = self.shape
        C = out.shape[-1]
        K = self.T.shape[0]
        nb = self.coarse[0] * self.coarse[1]
        R, Sk = _surface.glow_terms(N, self._surface_spread(), ambient)
        any_sky = not bool(self.finite.all())
        tabs: list[np.ndarray] = []
        same: list[int] = []  # channels with the same veil weights share them (grey media)
        for c in range(C):
            tab = np.zeros((nb, K + 1), np.float32)
            tab[:, :K] = self.weights(c, 1).reshape(K, nb).T
            flat = np.append(tab.reshape(-1), np.float32(0.0))
            j = next((j for j, t in enumerate(tabs) if np.array_equal(t, flat)), len(tabs))
            if j == len(tabs):
                tabs.append(flat)
            same.append(j)
        rows = max(1, 2 ** 16 // max(w, 1))
        rows = max(self.scale, rows // self.scale * self.scale)  # bands on coarse rows
        for r0 in range(0, h, rows):
            r1 = min(h, r0 + rows)
            part = slice(r0 * w, r1 * w)
            idx = self._index[part]
            a = self._a[part]
            up = _grid.upsample_rows(R, self.shape, self.scale, r0, r1)
            sky = ~self.finite[r0:r1]
            up_sky = _grid.upsample_rows(Sk, self.shape, self.scale, r0, r1) if (
                any_sky and sky.any()) else None
            b = 1.0 - a
            sds = []
            for tab in tabs:
                sd = np.take(tab, idx)
                sd *= b
                sd += np.take(tab, idx + 1) * a
                sds.append(sd.reshape(r1 - r0, w))
            for c in range(C):
                g = up[..., c] * sds[same[c]]
                if up_sky is not None:
                    g = np.where(sky, up_sky[..., c], g)
                out[r0:r1, :, c] += g

    def source(self, stack: np.ndarray, c: int, gain: float = 1.0, offset: float = 0.0
               ) -> np.ndarray:
        """The glow's source stack of channel ``c`` from ``stack = layer_stack(f)``.

        Without surface weights, ``gain · W f − offset · W`` (the weight S is in the
        eigenvalues); with them, the object's light ``gain · S_o · W f`` alone (the veil the
        surface withholds, ``offset · S_d``, is local: :meth:`add_spectra`).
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

        Returns (K, Hc, Wc) float32. Computed in slices of :data:`STACK_SLICE` pixels, so
        the memory beyond the operator's own arrays stays small.
        """
        K = self.T.shape[0]
        h, w = self.shape
        hc, wc = self.coarse
        nb = hc * wc
        flat = None if xc is None else xc.reshape(-1)
        stack = np.empty((nb, K), np.float32)  # block-major; each band fills its own blocks
        band = max(self.scale, STACK_SLICE // w // self.scale * self.scale)  # rows per slice
        for r0 in range(0, h, band):
            r1 = min(h, r0 + band)
            part = slice(r0 * w, r1 * w)
            b0, b1 = (r0 // self.scale) * wc, -(-r1 // self.scale) * wc
            lo, n = b0 * (K + 1), (b1 - b0) * (K + 1)
            x = np.ones(part.stop - part.start, np.float32) if flat is None else flat[part]
            if gain != 1.0 or offset != 0.0:
                x = gain * x - offset
            x = x.astype(np.float32)
            ax = self._a[part] * x
            x -= ax
            bins = self._index[part] - lo
            sums = np.bincount(bins, weights=x, minlength=n)
            if K > 1:
                # a pixel between layers k0 and k0 + 1 gives the share a to layer k0 + 1,
                # the next bin (the sky, in the dummy layer K, has a = 0)
                sums[1:] += np.bincount(bins, weights=ax, minlength=n)[:-1]
            means = sums.reshape(b1 - b0, K + 1)[:, :K] * self._inv_count[b0:b1, None]
            stack[b0:b1] = means
        return np.ascontiguousarray(stack.T).reshape(K, hc, wc)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``Σ_k S_k h_k * (W_k x)`` for ``x`` (H, W, C): each source spreads by its layer."""
        return self.apply_stacks([self.layer_stack(x[..., c]) for c in range(x.shape[-1])])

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

        Channel by channel, so only one stack is held at a time; :meth:`add_spectra` then
        transforms all channels back and adds them to the image.
        """
        from scipy import fft as sfft

        spec = sfft.dctn(stack, type=2, axes=(1, 2), norm="ortho", workers=-1)
        return np.einsum("kij,kij->ij", spec, self.channel_eig(c, unit=self.surface))

    def add_spectra(self, out: np.ndarray, spectra: np.ndarray,
                    ambient: np.ndarray | None = None) -> None:
        """``out += upsample(IDCT(spectra))`` for coarse spectra (Hc, Wc, C) (in place).

        With surface weights the glow is normalized to each pixel's own weight and the veil
        the surfaces withhold, ``ambient · S_d``, is subtracted (:meth:`_assemble`).
        """
        from scipy import fft as sfft

        coarse = sfft.idctn(spectra, type=2, axes=(0, 1), norm="ortho", workers=-1)
        if self.surface:
            self._assemble(out, coarse, ambient)
            return
        _grid.upsample_add(coarse, out, self.scale)

    def _coarse_glow(self, stacks: list[np.ndarray]) -> np.ndarray:
        from scipy import fft as sfft

        acc = np.empty((*self.coarse, len(stacks)), np.float32)
        for c, stack in enumerate(stacks):
            acc[..., c] = self.channel_spectrum(self.source(stack, c), c)
        return sfft.idctn(acc, type=2, axes=(0, 1), norm="ortho", workers=-1)
