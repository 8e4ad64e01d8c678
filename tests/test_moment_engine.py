"""Tests of veil._moment_engine: the vectorized expansions and blocked products of the engine."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import comb

from veil._moment_engine import central_pass, complex_from_central, prepare_stack
from veil.moments import complex_moments


def _image(seed: int, h: int, w: int) -> np.ndarray:
    return np.random.default_rng(seed).random((h, w))


def _brute_central(img, order):
    y, x = np.indices(img.shape) + 0.5
    m00 = img.sum()
    X, Y = x - (x * img).sum() / m00, y - (y * img).sum() / m00
    return np.array([[(X ** p * Y ** q * img).sum() for q in range(order + 1)]
                     for p in range(order + 1)])


def test_vectorized_complex_expansion_matches_textbook_loop():
    # the one-gather, one-product expansion against the double sum over binomials, per (p, q)
    order = 6
    mu = np.random.default_rng(11).standard_normal((2, 2 * order + 3, 2 * order + 3))
    ref = np.zeros((2, order + 1, order + 1), dtype=complex)
    for p in range(order + 1):
        for q in range(order + 1):
            for k in range(p + 1):
                for m in range(q + 1):
                    coef = comb(p, k) * comb(q, m) * 1j ** (p - k) * (-1j) ** (q - m)
                    ref[:, p, q] += coef * mu[:, k + m, p + q - k - m]
    np.testing.assert_allclose(complex_from_central(mu, order), ref, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("total", [None, 20, 34])
def test_blocked_triangle_product_equals_one_full_product(total):
    # W = 2000 makes the second product run in row blocks; `total` skips the far corner
    img = _image(5, 6, 2000)
    F, _ = prepare_stack(img, None)
    c = central_pass(F, 34, total)
    full = np.einsum("qi,ij,pj->pq", _powers_np(c.w[0], 34), F[0], _powers_np(c.u[0], 34))
    full[[1, 0], [0, 1]] = 0.0  # μ10 = μ01 = 0 are stored exactly
    p, q = np.indices(full.shape)
    inside = p + q <= (68 if total is None else total)
    np.testing.assert_allclose(c.mu[0][inside], full[inside], rtol=1e-12,
                               atol=1e-15 * np.abs(full).max())
    L = 2000.0
    np.testing.assert_allclose(c.mu[0, :7, :7] * L ** (p + q)[:7, :7], _brute_central(img, 6),
                               rtol=1e-9, atol=1e-9 * img.sum())


def _powers_np(base, order):
    return base[None, :] ** np.arange(order + 1)[:, None]


def test_blas_thread_setting_is_restored_after_concurrent_calls():
    # the one-thread limit of the pixel products is process-wide; it must come back as it was
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_info

    def blas_threads():
        return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]

    before = blas_threads()
    img = _image(3, 64, 64)
    ref = complex_moments(img, 4)
    with ThreadPoolExecutor(4) as pool:
        outs = list(pool.map(lambda _: complex_moments(img, 4), range(16)))
    assert blas_threads() == before
    for out in outs:
        np.testing.assert_array_equal(out, ref)


