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

__all__ = ["LayeredGlow", "glow_eigenvalues"]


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
    """

    def __init__(self, ell: np.ndarray | float, shape: tuple[int, int], T_nodes: np.ndarray,
                 nodes: np.ndarray, q: float, model: str, pixel_angle: float | None,
                 scale: int, glow_limit: float = math.inf):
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
        self.eig = np.zeros((K, T_nodes.shape[1], hc, wc), np.float32)
        for k in range(K):
            for c in range(T_nodes.shape[1]):
                t = float(T_nodes[k, c])
                if not np.isfinite(t) or t <= 1e-9:
                    continue  # no scattering at T = 0
                # Glow weight: the APSF's scattered fraction, capped at glow_limit · e^{-T}
                # (see Medium.glow_limit).
                self.S[k, c] = min(apsf.glow_weights(t, float(q))[1], glow_limit * math.exp(-t))
                tk, qk = apsf.glow_shape_point(t, float(q))
                self.eig[k, c] = self.S[k, c] * glow_eigenvalues(
                    round(tk, 12), qk, str(model), float(pa * scale), self.coarse)
        # Layer index k0 and fraction a of every pixel (ℓ between nodes k0 and k0 + 1);
        # the sky goes to a dummy layer K that is dropped.
        ell_map = np.broadcast_to(np.asarray(ell, dtype=np.float64), shape)
        finite = np.isfinite(ell_map)
        if K == 1:
            k0 = np.zeros(shape, np.int64)
            a = np.zeros(shape, np.float32)
        else:
            pos = np.interp(np.where(finite, ell_map, nodes[0]), nodes, np.arange(K))
            k0 = np.minimum(np.floor(pos).astype(np.int64), K - 2)
            a = (pos - k0).astype(np.float32)
        k0 = np.where(finite, k0, K)
        a = np.where(finite, a, 0.0).astype(np.float32)
        rows = np.arange(h) // scale
        cols = np.arange(w) // scale
        block = (rows[:, None] * wc + cols[None, :]).reshape(-1)
        nb = hc * wc
        self._i0 = (k0.reshape(-1) * nb + block)
        self._i1 = np.minimum(k0.reshape(-1) + 1, K) * nb + block
        self._a = a.reshape(-1)
        self._nbins = (K + 1) * nb
        counts = np.bincount(block, minlength=nb).astype(np.float32)
        self._inv_count = 1.0 / np.maximum(counts, 1.0)
        self.finite = finite

    def layer_stack(self, xc: np.ndarray) -> np.ndarray:
        """Block means of ``W_k · x`` for one channel ``x`` (H, W): (K, Hc, Wc)."""
        K = self.T.shape[0]
        nb = self.coarse[0] * self.coarse[1]
        x = xc.reshape(-1).astype(np.float32)
        ax = self._a * x
        acc = np.bincount(self._i0, weights=x - ax, minlength=self._nbins)
        if K > 1:
            acc += np.bincount(self._i1, weights=ax, minlength=self._nbins)
        stack = acc[: K * nb].reshape(K, nb) * self._inv_count
        return stack.reshape(K, *self.coarse).astype(np.float32)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``Σ_k S_k h_k * (W_k x)`` for ``x`` (H, W, C): each source spreads by its layer."""
        return self.apply_stacks([self.layer_stack(x[..., c]) for c in range(x.shape[-1])])

    def apply_stacks(self, stacks: list[np.ndarray]) -> np.ndarray:
        """The glow from per-channel coarse layer stacks (K, Hc, Wc) (see layer_stack)."""
        from scipy import fft as sfft

        nch = len(stacks)
        acc = np.empty((*self.coarse, nch), np.float32)
        for c in range(nch):
            spec = sfft.dctn(stacks[c], type=2, axes=(1, 2), norm="ortho", workers=-1)
            acc[..., c] = np.einsum("kij,kij->ij", spec, self.eig[:, c])
        back = sfft.idctn(acc, type=2, axes=(0, 1), norm="ortho", workers=-1)
        return _grid.upsample(back, self.shape, self.scale)
