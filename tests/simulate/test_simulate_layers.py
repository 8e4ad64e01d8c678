"""The layered glow operator's dense layer maps against the per-pixel definition."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from veil import media, simulate
from veil.simulate import layers


def _operator(ell: np.ndarray, K: int, scale: int) -> layers.LayeredGlow:
    nodes = media.layer_nodes(ell, K)
    beta = np.array([0.05, 0.07])
    return layers.LayeredGlow(ell, ell.shape, nodes[:, None] * beta[None, :], nodes, 0.9,
                              "calibrated", 0.01, scale)


def _reference_stack(ell: np.ndarray, nodes: np.ndarray, x: np.ndarray, s: int) -> np.ndarray:
    # block means of W_k x, W_k the hat functions of the layers in ℓ (the sky: no layer)
    h, w = ell.shape
    K = len(nodes)
    finite = np.isfinite(ell)
    if K == 1:
        weights = finite[None].astype(float)
    else:
        pos = np.clip((np.where(finite, ell, nodes[0]) - nodes[0]) * (K - 1)
                      / (nodes[-1] - nodes[0]), 0, K - 1)
        weights = np.maximum(0.0, 1.0 - np.abs(pos[None] - np.arange(K)[:, None, None]))
        weights *= finite
    hc, wc = -(-h // s), -(-w // s)
    block = (np.arange(h)[:, None] // s) * wc + np.arange(w)[None, :] // s
    counts = np.bincount(block.ravel(), minlength=hc * wc)
    out = np.empty((K, hc, wc))
    for k in range(K):
        sums = np.bincount(block.ravel(), weights=(weights[k] * x).ravel(), minlength=hc * wc)
        out[k] = (sums / counts).reshape(hc, wc)
    return out


@pytest.mark.parametrize("K", [1, 3, 8])
@pytest.mark.parametrize("scale", [1, 3, 4])
def test_layer_stacks_match_the_per_pixel_definition(K, scale):
    rng = np.random.default_rng(K * 10 + scale)
    h, w = 37, 50  # partial blocks on both sides
    ell = 5.0 + 40.0 * rng.random((h, w))  # every block spans many layers
    ell[:, :20] = np.linspace(5.0, 45.0, h)[:, None]  # and a smooth part
    ell[:4, 30:] = np.inf  # sky
    x = rng.random((h, w, 2))
    G = _operator(ell, K, scale)
    stacks = G.layer_stacks(x)
    for c in range(2):
        ref = _reference_stack(ell, G.nodes, x[..., c].astype(np.float32), scale)
        np.testing.assert_allclose(stacks[c], ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(G.wbar, _reference_stack(ell, G.nodes, np.ones((h, w)), scale),
                               rtol=1e-5, atol=1e-6)


def test_thread_count_does_not_change_the_result(monkeypatch):
    rng = np.random.default_rng(3)
    img = rng.random((120, 160, 3))
    depth = 2.0 + 30.0 * rng.random((120, 160))
    depth[:10] = np.inf
    fog = media.atmosphere("fog", visibility=20.0)
    monkeypatch.setattr(layers.os, "cpu_count", lambda: 8)  # threads even on a 1-CPU runner
    monkeypatch.setattr(layers, "THREAD_PIXELS", 10 ** 12)
    one = simulate.medium(img, fog, depth, glow_scale=4)
    monkeypatch.setattr(layers, "THREAD_PIXELS", 1000)
    many = simulate.medium(img, fog, depth, glow_scale=4)
    np.testing.assert_array_equal(one, many)


def test_in_bands_covers_the_rows_once(monkeypatch):
    monkeypatch.setattr(layers.os, "cpu_count", lambda: 8)
    out = layers.in_bands(lambda a, b: (a, b), 100, 8, 10 ** 9)
    assert len(out) > 1
    assert out == sorted(out) and out[0][0] == 0 and out[-1][1] == 100
    assert all(a % 8 == 0 for a, _ in out)
    assert all(b0 == a1 for (_, b0), (a1, _) in itertools.pairwise(out))
