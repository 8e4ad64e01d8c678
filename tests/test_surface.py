"""The surface weights of veil._surface, against their limits and the Mitsuba references."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from veil import _surface, media, simulate

REFS = Path(__file__).resolve().parents[1] / "benchmarks" / "references"


@given(T=st.floats(0.0, 30.0), q=st.floats(0.05, 0.97), mu=st.floats(0.0, 1.0),
       albedo=st.floats(0.05, 1.0))
@settings(max_examples=60, deadline=None)
def test_weights_are_bounded_by_the_light_a_surface_can_send(T, q, mu, albedo):
    so, sd = _surface.surface_weights(np.array(T), q, mu, albedo)
    t = np.exp(-T)
    # scattered light and withheld veil are between 0 and everything that is not direct
    assert -1e-12 <= float(so) <= float(sd) + 1e-12
    assert float(sd) <= 1.0 - t + 1e-9


@given(q=st.floats(0.05, 0.97), mu=st.floats(0.01, 1.0))
@settings(max_examples=30, deadline=None)
def test_limits_clear_air_and_opaque_medium(q, mu):
    # (at μ = 0 exactly the ray runs in the surface's plane: its shadow never fades)
    so, sd = _surface.surface_weights(np.array([0.0, 1e5]), q, mu)
    np.testing.assert_allclose(so, 0.0, atol=1e-5)
    np.testing.assert_allclose(sd, 0.0, atol=1e-5)
    # and between the limits the surface does scatter and withhold light
    mid_o, mid_d = _surface.surface_weights(np.array(1.0), q, mu)
    assert float(mid_o) > 1e-3 and float(mid_d) > 1e-3


def test_conservative_medium_withholds_what_it_sends():
    T = np.geomspace(1e-3, 20, 50)
    for mu in (0.05, 0.5, 1.0):
        so, sd = _surface.surface_weights(T, 0.88, mu, 1.0)
        np.testing.assert_allclose(so, sd, rtol=1e-12)
    # absorption lowers the object's scattered light
    so_a, _ = _surface.surface_weights(T, 0.88, 0.5, 0.6)
    assert np.all(so_a <= _surface.surface_weights(T, 0.88, 0.5, 1.0)[0] + 1e-15)


def test_grazing_surfaces_shadow_less_than_head_on_ones_in_thin_media():
    # the forward lobe meets a head-on surface more fully: more of the veil is withheld
    T = np.array([0.1, 0.5, 1.0])
    sd_grazing = _surface.surface_weights(T, 0.88, 0.05)[1]
    sd_head_on = _surface.surface_weights(T, 0.88, 1.0)[1]
    assert np.all(sd_head_on > sd_grazing)


def test_q_integral_matches_brute_force_quadrature():
    # Q(T*) = ∫_0^T* e^{-(T*-u)} H(u) du with H from a Fibonacci sphere (independent nodes)
    q, mu, Ts = 0.8, 0.3, 1.7
    g = q / (1 + q)
    n = 20000
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    m = np.array([np.sqrt(1 - mu * mu), 0.0, mu])
    c = d @ m
    p = (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * c) ** 1.5) * 4 * np.pi / n
    hit = d[:, 2] > 1e-9
    u = np.linspace(0, Ts, 2001)
    H = np.array([np.sum(p[hit] * np.exp(-x * mu / d[hit, 2])) for x in u])
    ref = np.trapezoid(np.exp(-(Ts - u)) * H, u)
    got = float(_surface._q_integral(np.array(Ts), q, mu, np))
    assert abs(got - ref) < 2e-3 * ref


def test_incidence_of_a_ground_plane_is_height_over_distance():
    # a camera 2 m above a plane, looking down 15°: the ray length to the ground
    h, w, f = 60, 80, 100.0
    pitch = np.radians(15.0)
    v = (np.arange(h) - (h - 1) / 2) / f
    u = (np.arange(w) - (w - 1) / 2) / f
    # ray direction in world (x right, y up, z forward) for pixel (row, col)
    dy = -np.sin(pitch) - v[:, None] * np.cos(pitch) + 0 * u[None, :]
    norm = np.sqrt(1 + u[None, :] ** 2 + v[:, None] ** 2)
    down = -dy / norm  # cosine with the downward vertical
    ell = np.where(down > 1e-3, 2.0 / np.maximum(down, 1e-3), np.inf)
    mu = _surface.incidence_cosine(ell, (f, f), ((w - 1) / 2, (h - 1) / 2))
    finite = np.isfinite(ell)
    np.testing.assert_allclose(mu[finite], (2.0 / ell)[finite], atol=2e-3)
    assert np.all(mu[~finite] == 1.0)


def test_incidence_at_a_depth_edge_keeps_each_side_flat():
    # a fronto-parallel wall at 10 m with a nearer one at 4 m in its middle columns
    z = np.full((20, 30), 10.0)
    z[:, 10:20] = 4.0
    f = 50.0
    c = ((30 - 1) / 2, (20 - 1) / 2)
    u = (np.arange(30) - c[0]) / f
    v = (np.arange(20) - c[1]) / f
    ell = z * np.sqrt(1 + u[None, :] ** 2 + v[:, None] ** 2)
    mu = _surface.incidence_cosine(ell, (f, f), c)
    cos_ray = 1 / np.sqrt(1 + u[None, :] ** 2 + v[:, None] ** 2)  # |n · v| of a z-plane
    np.testing.assert_allclose(mu, np.broadcast_to(cos_ray, mu.shape), atol=1e-4)


def _load(name):
    with np.load(REFS / f"{name}.npz") as d:
        arrays = {k: d[k] for k in d.files if k != "scene"}
        desc = json.loads(str(d["scene"]))
    return {k: v.astype(np.float64) for k, v in arrays.items()}, desc


def _medium(desc, ambient):
    return media.Medium(beta=tuple(desc["sigma_t"]), q=float(desc["g"]),
                        albedo=tuple(desc["albedo"]), ambient=tuple(ambient),
                        pixel_angle=float(desc["pixel_angle"]))


@pytest.mark.parametrize("name", ["haze", "fog", "dense_fog", "objects_sky"])
def test_black_scene_veil_and_glow_gain_match_the_renders(name):
    # Independent physics (Mitsuba 3, all orders): the veil in front of the black ground
    # and the object light that reaches the camera, with the physics given, nothing fitted.
    ref, desc = _load(name)
    ell = ref["distance"]
    finite = np.isfinite(ell)
    t = np.exp(-np.where(finite, ell, 0.0)[..., None] * np.asarray(desc["sigma_t"]))
    L = ref["horizon"].mean(axis=(0, 1))
    path = np.asarray(simulate.medium(np.zeros_like(ref["clear"]), _medium(desc, L), ell))
    koschmieder = (L * (1 - t))[finite].mean()
    ratio_veil = path[finite].mean() / koschmieder
    ratio_render = ref["path"][finite].mean() / koschmieder
    assert abs(ratio_veil - ratio_render) < 0.05  # measured 0.00–0.04
    obj = np.asarray(simulate.medium(ref["object_clear"], _medium(desc, (0.0,) * 3), ell))
    direct = (ref["object_clear"] * t)[finite].mean()
    gain_veil = obj[finite].mean() / direct
    gain_render = ref["object"][finite].mean() / direct
    assert abs(gain_veil / gain_render - 1) < 0.05  # measured within 2 %


@pytest.mark.parametrize("name", ["fog", "dense_fog"])
def test_horizon_radiance_given_fits_the_render_within_three_noise_levels(name):
    # the fidelity issue's fit (b): L = L∞ of the render, only ι fitted (linear, per channel)
    ref, desc = _load(name)
    ell, hazy = ref["distance"], ref["hazy"]
    L = ref["horizon"].mean(axis=(0, 1))
    one = _medium(desc, L).replace(illumination=(1.0, 1.0, 1.0))
    a = np.asarray(simulate.medium(ref["clear"], one.replace(ambient=(0.0,) * 3), ell))
    b = np.asarray(simulate.medium(np.zeros_like(ref["clear"]), one, ell))
    ill = np.sum(a * (hazy - b), axis=(0, 1)) / np.sum(a * a, axis=(0, 1))
    pred = ill * a + b
    rho = np.sqrt(np.mean((pred - hazy) ** 2) / np.mean(np.maximum(ref["hazy_stderr"],
                                                                    1e-4) ** 2))
    assert rho <= 3.0  # measured 1.5 (fog) and 1.4 (dense fog); Koschmieder 18.7 / 26.7
