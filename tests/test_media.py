"""Tests for veil.media: Medium, the constructors and the presets (SPEC §5, §5.1)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from veil import VeilError, apsf, media

# SPEC §5.1, Jerlov 1976 Table XXVII, listed there as B / G / R (475 / 525 / 600 nm).
SPEC_KD_BGR = {
    "I": (0.018, 0.043, 0.235), "IA": (0.025, 0.048, 0.240), "IB": (0.033, 0.054, 0.245),
    "II": (0.062, 0.076, 0.260), "III": (0.116, 0.116, 0.295), "1C": (0.17, 0.13, 0.30),
    "3C": (0.29, 0.20, 0.33), "5C": (0.43, 0.31, 0.40), "7C": (0.71, 0.49, 0.48),
    "9C": (1.23, 0.78, 0.60),
}


@pytest.mark.parametrize("jerlov", sorted(SPEC_KD_BGR))
def test_water_coefficients_are_the_spec_table_in_rgb_order(jerlov):
    m = media.water(jerlov)
    assert m.beta == tuple(reversed(SPEC_KD_BGR[jerlov]))
    assert m.beta_backscatter == m.beta  # classical model unless told otherwise


@pytest.mark.parametrize("jerlov", ["I", "IA", "IB", "II", "III"])
def test_open_ocean_loses_red_first(jerlov):
    r, g, b = media.water(jerlov).transmission(5.0)
    assert r < g <= b


def test_turbid_coastal_water_loses_blue_first():
    r, g, b = media.water("9C").transmission(3.0)
    assert b < g < r


def test_water_options():
    assert media.water("II", flat_port=True).magnification == pytest.approx(1.333)
    assert media.water("II").magnification == 1.0
    m = media.water("II", backscatter=2.0)
    assert m.beta_backscatter == pytest.approx(tuple(2 * b for b in m.beta))
    m = media.water("II", backscatter=(0.3, 0.2, 0.1))
    assert m.beta_backscatter == (0.3, 0.2, 0.1)
    deep = media.water("II", scene_depth=10.0)
    assert deep.illumination == pytest.approx(tuple(math.exp(-10 * k) for k in deep.beta))
    assert media.water("II").illumination == (1.0, 1.0, 1.0)
    assert media.water("II", depth_of_view=4.0).distance == 4.0
    # default veiling light ∝ 1 / K (b / c with flat b): bluest in open ocean
    amb = media.water("II").ambient
    assert amb[2] > amb[1] > amb[0]


@given(v=st.floats(1.0, 1e5), eps=st.floats(0.001, 0.5))
@settings(max_examples=40, deadline=None)
def test_koschmieder_contrast_at_the_visibility_is_epsilon(v, eps):
    # V = ln(1/ε) / β: the transmission over V is exactly ε (at 550 nm, γ = 0 here).
    m = media.atmosphere("fog", visibility=v, epsilon=eps, wavelength_exponent=0.0)
    assert m.transmission(v)[0] == pytest.approx(eps, rel=1e-9)


def test_koschmieder_constants():
    assert media.atmosphere("fog", visibility=1000.0).beta[1] == pytest.approx(3.912e-3,
                                                                               rel=1e-3)
    assert media.atmosphere("fog", visibility=1000.0, epsilon=0.05).beta[1] == pytest.approx(
        2.996e-3, rel=1e-3)


@given(gamma=st.floats(0.1, 4.0))
@settings(max_examples=20, deadline=None)
def test_wavelength_exponent_scales_as_power_law(gamma):
    m = media.atmosphere("haze", visibility=5000.0, wavelength_exponent=gamma)
    r, g, b = m.beta
    assert b > g > r
    assert r / b == pytest.approx((600 / 475) ** (-gamma), rel=1e-9)


def test_fog_is_grey_and_clear_air_is_rayleigh():
    assert len(set(media.atmosphere("fog").beta)) == 1
    clear = media.atmosphere("clear")
    assert clear.beta[2] / clear.beta[0] == pytest.approx((475 / 600) ** -4, rel=1e-9)
    # SPEC §5.1: β ≈ 0.012 km⁻¹ at 550 nm for clear air
    mid = media.atmosphere("clear", wavelengths=(550e-9,) * 3).beta[0]
    assert mid == pytest.approx(1.2e-5, rel=1e-3)


@pytest.mark.parametrize("weather", ["air", "aerosol", "haze", "mist", "fog", "rain"])
def test_default_q_lies_in_the_apsf_weather_class(weather):
    lo, hi = apsf.WEATHER[weather].q_range
    assert lo <= media.atmosphere(weather).q <= hi


def test_illumination_is_relative_one_in_every_preset():
    for name, med in media.PRESETS.items():
        assert med.illumination == (1.0,) * med.channels, name
    assert media.atmosphere("fog", illumination=0.6).illumination == (0.6, 0.6, 0.6)


def test_misty_glass_and_lens():
    g = media.misty_glass(2.0)
    assert g.thickness == (2.0, 2.0, 2.0) and g.kind == "misty_glass"
    lens = media.lens(0.5, glare=0.05)
    assert lens.kind == "lens" and lens.glare == 0.05 and lens.ambient is None


def test_presets_and_overrides():
    for name in ("fog", "haze", "mist", "rain", "clear", "underwater", "misty_glass", "lens",
                 "underwater_9C", "underwater_coastal"):
        assert isinstance(media.PRESETS[name], media.Medium)
    fog30 = media.preset("fog", visibility=30.0)
    assert fog30.beta[0] == pytest.approx(3.912 / 30.0, rel=1e-3)
    assert media.preset("underwater_III") == media.water("III")
    with pytest.raises(TypeError):
        media.PRESETS["x"] = None  # read-only mapping


def test_unknown_names_list_the_known_ones():
    with pytest.raises(VeilError, match="'fog'"):
        media.preset("smog")
    with pytest.raises(VeilError, match="'II'"):
        media.water("2C")
    with pytest.raises(VeilError, match="'haze'"):
        media.atmosphere("smoke")
    with pytest.raises(VeilError, match="does not accept"):
        media.preset("fog", jerlov="II")


@pytest.mark.parametrize("kwargs", [
    {"visibility": 0.0}, {"visibility": -5.0}, {"epsilon": 1.0}, {"q": 1.0},
    {"illumination": 0.0}, {"wavelength_exponent": 5.0}, {"ambient": -0.1},
    {"visibility": float("inf")},
])
def test_out_of_range_atmosphere(kwargs):
    with pytest.raises(VeilError):
        media.atmosphere("fog", **kwargs)


def test_medium_validation_and_frozen():
    m = media.Medium(beta=0.1)
    assert m.beta == (0.1, 0.1, 0.1) and m.channels == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.q = 0.5
    with pytest.raises(VeilError, match="same number of channels"):
        media.Medium(beta=(0.1, 0.2), ambient=(0.5, 0.5, 0.5))
    with pytest.raises(VeilError):
        media.Medium(beta=(-0.1, 0.1, 0.1))
    with pytest.raises(VeilError):
        media.Medium(beta=0.1, ambient=None)  # only lenses take the image mean
    with pytest.raises(VeilError):
        media.Medium(beta=0.1, kind="plasma")
    with pytest.raises(VeilError):
        media.Medium(beta=0.1, magnification=0.5)
    assert m.replace(q=0.8).q == 0.8
    with pytest.raises(VeilError, match="unknown Medium field"):
        m.replace(colour=1)
    np.testing.assert_allclose(media.Medium(beta=(0.1, 0.2, 0.3)).optical_thickness(10.0),
                               (1.0, 2.0, 3.0))


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan"), (0.9, 0.8)])
def test_albedo_out_of_range_or_of_another_channel_count_is_rejected(bad):
    with pytest.raises(VeilError, match=r"albedo|channels"):
        media.Medium(beta=(0.1, 0.1, 0.1), albedo=bad)


def test_albedo_is_per_channel_and_lowers_the_glow_of_a_bright_scene():
    m = media.Medium(beta=(0.1, 0.1, 0.1), albedo=0.8)
    assert m.albedo == (0.8, 0.8, 0.8)
    assert media.Medium(beta=0.1, albedo=0.7).albedo == (0.7, 0.7, 0.7)
    from veil import simulate

    img = np.ones((24, 24, 3))
    dark = media.Medium(beta=(0.1, 0.1, 0.1), ambient=(0.0, 0.0, 0.0), pixel_angle=0.02)
    full = simulate.medium(img, dark, 20.0)
    absorbing = simulate.medium(img, dark.replace(albedo=(0.5, 0.7, 0.9)), 20.0)
    # the direct light is the same; the scattered light falls with the albedo
    r, g, b = absorbing.mean(axis=(0, 1))
    assert r < g < b < full.mean()
