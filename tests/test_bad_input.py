"""Systematic bad-input sweep over the public API (standards: "Bad input").

Every public function listed in a module's ``__all__`` (or, for ``simulate`` / ``restore`` /
``estimate``, its public functions) gets each image argument replaced by a NaN image, an Inf
image, an empty ``(0, 5)`` array, a 1-D and a 5-D array, object / str / complex data and
``None``, and each scalar parameter replaced by NaN, ±inf, out-of-range values and a string.
Each call must raise :class:`veil.VeilError` -- not a ``TypeError``/``IndexError``/NumPy error,
not a warning (warnings are turned into errors here), not a silent NaN result.

Cases that fail in modules whose owners are editing them right now are marked
``xfail(strict=True, reason="owner: <module>")``: once the owner fixes them the XPASS turns
into a failure and the mark must be removed.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import veil
from veil import (
    VeilError,
    apsf,
    augment,
    batch,
    data,
    degrade,
    estimate,
    experiments,
    invariants,
    io,
    matching,
    media,
    moments,
    restore,
    simulate,
)

RNG = np.random.default_rng(0)
IMG = RNG.random((16, 16))
IMG2 = RNG.random((16, 16))
RGB = RNG.random((16, 16, 3))
DEPTH = np.full((16, 16), 10.0)
_RAMP = np.linspace(1.0, 10.0, 16)[:, None] * np.ones((1, 16))   # a spread of depths
K3 = np.full((3, 3), 1.0 / 9.0)
PA = 0.05            # large pixel angle: kernels of a few pixels
NAN, INF = float("nan"), float("inf")

# Modules other developers are editing while this sweep was written (see the report).
OWNER_MODULES = {"moments", "invariants", "apsf", "estimate"}

# ids (without the module prefix) of cases that fail in owner modules; strict xfail.
# Empty: the veil.apsf and veil.invariants cases listed here were fixed in the library.
OWNER_XFAIL: set[str] = set()


def bad_images(template: np.ndarray, *, allow_5d: bool = False) -> list[tuple[str, Any]]:
    """The bad stand-ins for an image argument shaped like ``template``."""
    nan = template.copy()
    nan.flat[0] = np.nan
    inf = template.copy()
    inf.flat[0] = np.inf
    out: list[tuple[str, Any]] = [
        ("nan", nan), ("inf", inf),
        ("empty", np.zeros((0, 5, *template.shape[2:]))),
        ("1d", np.ones(16)),
        ("object", template.astype(object)),
        ("str", "image.png"),
        ("complex", template.astype(complex)),
        ("none", None),
    ]
    if not allow_5d:
        out.append(("5d", np.ones((2, 2, 2, 4, 4))))
    return out


def bad_arrays(template: np.ndarray) -> list[tuple[str, Any]]:
    """Bad stand-ins for a non-image array argument (angles, features, orders ...)."""
    nan = np.array(template, dtype=float, copy=True)
    nan.flat[0] = np.nan
    return [("nan", nan), ("str", "abc"), ("none", None),
            ("complex", np.asarray(template).astype(complex)),
            ("object", np.asarray(template).astype(object))]


POSITIVE = [NAN, INF, -1.0, 0.0, "1"]
NONNEG = [NAN, INF, -1.0, "1"]
FINITE = [NAN, INF, -INF, "1"]
Q_BAD = [NAN, INF, 0.0, 1.0, 1.5, -0.5, "0.9"]
T_BAD = [NAN, INF, 0.0, -1.0, "1"]
UNIT = [NAN, -0.1, 1.5, "0.5"]
POS_INT = [0, -1, 2.5, NAN, "3"]

CASES: list[Any] = []
#: ``(module, fname, func, base)`` of every registration: the valid calls that
#: tests/test_golden.py replays to pin the public API's outputs.
BASE_CALLS: list[tuple[str, str, Callable[..., Any], dict[str, Any]]] = []


def add(module: str, fname: str, base: dict[str, Any], *,
        fn: Callable[..., Any] | None = None,
        images: dict[str, np.ndarray] | None = None, allow_5d: bool = False,
        arrays: dict[str, np.ndarray] | None = None,
        scalars: dict[str, list[Any]] | None = None,
        extra: dict[str, dict[str, Any]] | None = None, skip: tuple[str, ...] = ()) -> None:
    """Register bad-input cases for ``veil.<module>.<fname>`` called as ``fn(**base)``.

    ``skip`` names generated labels (``"depth=nan"``) that are valid input for this function.
    """
    func = fn if fn is not None else getattr(getattr(veil, module), fname)
    BASE_CALLS.append((module, fname, func, base))
    cases: list[tuple[str, dict[str, Any]]] = []
    for arg, tmpl in (images or {}).items():
        cases += [(f"{arg}={lab}", {arg: val}) for lab, val in bad_images(tmpl, allow_5d=allow_5d)]
    for arg, tmpl in (arrays or {}).items():
        cases += [(f"{arg}={lab}", {arg: val}) for lab, val in bad_arrays(tmpl)]
    for arg, values in (scalars or {}).items():
        cases += [(f"{arg}={v!r}", {arg: v}) for v in values]
    cases += list((extra or {}).items())
    for label, override in cases:
        if label in skip:
            continue
        cid = f"{fname}[{label}]"
        marks = []
        if module in OWNER_MODULES and cid in OWNER_XFAIL:
            marks = [pytest.mark.xfail(strict=True, reason=f"owner: veil.{module}")]
        CASES.append(pytest.param(func, {**base, **override}, id=f"{module}.{cid}", marks=marks))


# ----------------------------------------------------------------------------- moments
for _f in ("geometric_moments", "central_moments", "complex_moments"):
    add("moments", _f, {"image": IMG}, images={"image": IMG}, allow_5d=True,
        scalars={"order": [-1, 2.5, NAN, "3", None], "channel_axis": [5, "x", 1.5]},
        extra={"normalized=str": {"normalized": "yes"}})
add("moments", "mellin_transform", {"image": IMG, "s": 2.0, "v": 1.0}, images={"image": IMG},
    allow_5d=True, scalars={"s": [NAN, INF, "2", None], "v": [NAN, INF, "1", None],
                            "channel_axis": [5]})

# -------------------------------------------------------------------------- invariants
_ORDERS_BAD = {"orders=empty": {"orders": []}, "orders=str": {"orders": "abc"},
               "orders=triple": {"orders": [(1, 2, 3)]}, "orders=nan": {"orders": [(NAN, 1)]},
               "orders=negative": {"orders": [(-1, 2)]}}
for _f in ("mellin_invariant", "central_invariant", "blur_invariants", "blur_ratio_invariant"):
    add("invariants", _f, {"image": IMG}, images={"image": IMG}, allow_5d=True,
        scalars={"channel_axis": [5]}, extra=_ORDERS_BAD,
        # real Mellin orders may be negative: pixel centres are at x, y >= 0.5
        skip=("orders=negative",) if _f == "mellin_invariant" else ())
for _f in ("combined_invariant", "complex_invariant", "blur_combined_invariant"):
    add("invariants", _f, {"image": IMG}, images={"image": IMG}, allow_5d=True,
        scalars={"n": POS_INT, "channel_axis": [5]}, extra=_ORDERS_BAD)
# Images where an invariant is undefined: a zero image has no mass, and a constant (hence
# symmetric) image has vanishing odd central moments, so ratio invariants are 0/0. (Hu, the
# blur invariants and the Mellin invariant stay finite on a constant image: not listed.)
_ZERO = {"image=zero": {"image": np.zeros((16, 16))}}
_CONST = {"image=constant": {"image": np.full((16, 16), 0.5)}}
for _f in ("mellin_invariant", "central_invariant", "combined_invariant", "complex_invariant",
           "hu_invariants", "blur_invariants", "blur_ratio_invariant",
           "blur_combined_invariant", "all_invariants"):
    add("invariants", _f, {"image": IMG}, extra=_ZERO)
for _f in ("central_invariant", "combined_invariant", "complex_invariant",
           "blur_ratio_invariant", "blur_combined_invariant"):
    add("invariants", _f, {"image": IMG}, extra=_CONST)
add("invariants", "hu_invariants", {"image": IMG}, images={"image": IMG}, allow_5d=True,
    scalars={"channel_axis": [5]})
add("invariants", "all_invariants", {"image": IMG, "max_order": 4}, images={"image": IMG},
    allow_5d=True, scalars={"max_order": [-1, 2.5, "4"], "n": POS_INT})
add("invariants", "blur_invariants", {"image": IMG}, scalars={"normalize": ["bogus", 3]})

# ------------------------------------------------------------------------------ degrade
_PAD_ORDER = {"pad": ["bogus", -1, 2.5], "order": [-1, 6, "1"]}
add("degrade", "add_noise", {"image": IMG, "sigma": 0.1}, images={"image": IMG},
    scalars={"sigma": NONNEG, "seed": ["x", -1, 2.5]},
    extra={"snr_db=nan": {"sigma": None, "snr_db": NAN},
           "snr_db=str": {"sigma": None, "snr_db": "x"},
           "sigma_and_snr": {"sigma": 0.1, "snr_db": 10.0},
           "where=wrong_shape": {"where": np.ones((3, 3), bool)}})
add("degrade", "anisotropic_scale", {"image": IMG, "r": 1.2, "t": 0.8}, images={"image": IMG},
    scalars={"r": POSITIVE, "t": POSITIVE, **_PAD_ORDER,
             "center": [(NAN, 1.0), "x", (1.0,)]})
for _f in ("scale", "stretch"):
    add("degrade", _f, {"image": IMG, "r": 1.2}, images={"image": IMG},
        scalars={"r": POSITIVE, **_PAD_ORDER, "center": [(NAN, 1.0), "x"]})
add("degrade", "rotate", {"image": IMG, "angle": 0.3}, images={"image": IMG},
    scalars={"angle": FINITE, **_PAD_ORDER, "center": [(NAN, 1.0), "x"]})
add("degrade", "translate", {"image": IMG, "dy": 1.0, "dx": 2.0}, images={"image": IMG},
    scalars={"dy": FINITE, "dx": FINITE, **_PAD_ORDER})
add("degrade", "blur", {"image": IMG, "kernel": K3}, images={"image": IMG, "kernel": K3},
    scalars={"pad": ["bogus", -1]})       # a zero-sum kernel is valid: used as given
add("degrade", "gaussian_blur", {"image": IMG, "sigma": 1.0}, images={"image": IMG},
    scalars={"sigma": NONNEG, "truncate": POSITIVE, "pad": ["bogus"]})
add("degrade", "pillbox_blur", {"image": IMG, "radius": 1.5}, images={"image": IMG},
    scalars={"radius": NONNEG, "pad": ["bogus"]})
add("degrade", "pillbox_kernel", {"radius": 1.5},
    scalars={"radius": NONNEG, "oversample": POS_INT})
add("degrade", "contrast", {"image": IMG, "eta": 1.3}, images={"image": IMG},
    scalars={"eta": POSITIVE})
add("degrade", "embed", {"image": IMG, "pad": 4}, images={"image": IMG},
    scalars={"pad": [-1, 2.5, "4", NAN]},
    extra={"shape=too_small": {"pad": None, "shape": (4, 4)},
           "shape=str": {"pad": None, "shape": "x"},
           "shape=negative": {"pad": None, "shape": (-20, 20)}})
add("degrade", "compose", {"image": IMG, "steps": [("contrast", {"eta": 2.0})]},
    images={"image": IMG},
    extra={"steps=unknown": {"steps": [("bogus", {})]},
           "steps=str": {"steps": "contrast"},
           "steps=bad_kwargs": {"steps": [("contrast", {"eta": NAN})]},
           "steps=not_pair": {"steps": [("contrast",)]},
           "seed=str": {"seed": "x"}})

# ----------------------------------------------------------------------------- matching
_FEAT = RNG.random((4, 3))
add("matching", "Descriptor", {"family": "central"}, fn=matching.Descriptor,
    scalars={"family": ["bogus", 3, None], "n": POS_INT},
    extra={"orders=empty": {"orders": []}, "orders=str": {"orders": "abc"}})
add("matching", "describe", {"images": [IMG, IMG2], "descriptor": "central"},
    extra={**{f"images=[{lab}]": {"images": [IMG, v]} for lab, v in bad_images(IMG)},
           "images=empty_list": {"images": []}, "images=none": {"images": None},
           "images=str": {"images": "abc"}, "descriptor=bogus": {"descriptor": "bogus"},
           "descriptor=int": {"descriptor": 3}})
add("matching", "match", {"query": _FEAT[:2], "database": _FEAT}, arrays={
    "query": _FEAT[:2], "database": _FEAT},
    scalars={"k": [0, -1, 2.5, "1", 99], "log_floor": POSITIVE, "block": [0, -1, "x"]},
    extra={"query=wrong_width": {"query": RNG.random((2, 5))},
           "database=empty": {"database": np.zeros((0, 3))},
           "query=3d": {"query": RNG.random((2, 3, 1))}})
add("matching", "signed_log", {"x": _FEAT}, arrays={"x": _FEAT},
    scalars={"floor": POSITIVE})
add("matching", "standardize", {"query": _FEAT[:2], "database": _FEAT},
    arrays={"query": _FEAT[:2], "database": _FEAT}, scalars={"log_floor": POSITIVE},
    extra={"query=wrong_width": {"query": RNG.random((2, 5))}})
add("matching", "variance_ratio", {"features": _FEAT, "labels": [0, 0, 1, 1]},
    arrays={"features": _FEAT},
    extra={"labels=wrong_length": {"labels": [0, 1]}, "labels=none": {"labels": None},
           "labels=one_class": {"labels": [0, 0, 0, 0]}})

# -------------------------------------------------------------------------- experiments
add("experiments", "bundled_images", {"names": ["camera"], "size": 16},
    scalars={"size": [0, -1, 2.5, "16"]},
    extra={"names=unknown": {"names": ["bogus"]}, "names=str_int": {"names": [3]}})
add("experiments", "common_canvas", {"images": {"a": IMG, "b": IMG2}},
    scalars={"growth": [NAN, INF, 0.5, 0.0, "1.2"]},
    extra={**{f"images[{lab}]": {"images": {"a": IMG, "b": v}} for lab, v in bad_images(IMG)},
           "images=empty": {"images": {}}, "images=none": {"images": None}})
add("experiments", "invariance_report",
    {"images": {"a": IMG, "b": IMG2}, "families": ["hu"], "degradations": ["rotation"],
     "repeats": 1},
    scalars={"repeats": [0, -1, 101, "1"], "growth": [NAN, 0.5], "seed": ["x"]},
    extra={"families=bogus": {"families": ["bogus"]},
           "degradations=bogus": {"degradations": ["bogus"]},
           "strengths=nan": {"strengths": {"rotation": [NAN]}},
           "images=one": {"images": {"a": IMG}}})
add("experiments", "k_vs_c_timing", {"image": IMG, "repeats": 1}, images={"image": IMG},
    scalars={"repeats": [0, -1, "1"]}, skip=("image=none",))   # None: the default image
add("experiments", "register_degradation",
    {"name": "sweep_test", "apply": lambda im, s, rng: im, "strengths": [1.0]},
    extra={"name=empty": {"name": ""}, "name=int": {"name": 3},
           "apply=not_callable": {"apply": 3}, "strengths=empty": {"strengths": []},
           "strengths=nan": {"strengths": [NAN]}, "strengths=str": {"strengths": "abc"},
           "name=existing": {"name": "rotation"}})
for _f in ("thesis_combined", "thesis_complex", "thesis_flusser_comparison",
           "thesis_table_1_1", "thesis_table_1_4", "thesis_table_1_5"):
    add("experiments", _f, {}, scalars={"size": [0, -1, "160"], "eta": [NAN, 0.0, -1.0, "1"]})

# --------------------------------------------------------------------------------- apsf
_TH = np.linspace(0.0, 1.0, 5)
for _f in ("calibrated_apsf", "ggd_apsf", "nn_apsf"):
    add("apsf", _f, {"theta": _TH, "T": 1.0, "q": 0.9}, arrays={"theta": _TH},
        scalars={"T": T_BAD, "q": Q_BAD})
add("apsf", "nn_apsf", {"theta": _TH, "T": 1.0, "q": 0.9}, scalars={"terms": POS_INT},
    extra={"tol=nan": {"tol": NAN}, "tol=zero": {"tol": 0.0}})
add("apsf", "hg_phase", {"theta": _TH, "q": 0.9}, arrays={"theta": _TH}, scalars={"q": Q_BAD})
for _f in ("calibrated_params", "energy_weights", "thesis_params", "nn_terms",
           "scattered_fraction"):
    add("apsf", _f, {"T": 1.0, "q": 0.9}, scalars={"T": T_BAD, "q": Q_BAD})
add("apsf", "scattered_fraction", {"T": 1.0, "q": 0.9}, scalars={"within": POSITIVE})
_NIGHT = np.zeros((24, 24))
_NIGHT[12, 12] = 1.0
add("estimate", "find_lights", {"gray": _NIGHT}, images={"gray": _NIGHT},
    scalars={"threshold": [NAN, 0.0, 1.5, "0.9"], "max_lights": POS_INT})
add("estimate", "from_glow", {"image": _NIGHT, "pixel_angle": PA}, images={"image": _NIGHT},
    scalars={"pixel_angle": POSITIVE, "threshold": [NAN, 0.0, 1.5, "0.9"]})
for _f in ("glow_weights", "glow_shape_point"):
    add("apsf", _f, {"T": 1.0, "q": 0.9}, scalars={"T": [NAN, -1.0, "1", None], "q": Q_BAD})
add("apsf", "thesis_params", {"T": 1.0, "q": 0.9}, scalars={"k": POSITIVE})
add("apsf", "calibrated_shape", {"T": 1.0, "q": 0.9}, scalars={"T": T_BAD, "q": Q_BAD})
add("apsf", "single_scattering", {"theta": _TH, "T": 1.0, "q": 0.9}, arrays={"theta": _TH},
    scalars={"T": T_BAD, "q": Q_BAD})
add("apsf", "ggd", {"x": _TH, "p": 1.5, "sigma": 0.3}, arrays={"x": _TH},
    scalars={"p": POSITIVE, "sigma": POSITIVE, "form": ["bogus", 3]})
add("apsf", "ggd_mellin", {"s": 2.0, "p": 1.5, "sigma": 0.3},
    scalars={"s": [NAN, "2", None], "p": POSITIVE, "sigma": POSITIVE})
add("apsf", "kernel", {"T": 1.0, "q": 0.9, "pixel_angle": PA},
    scalars={"T": T_BAD, "q": Q_BAD, "model": ["bogus", 3], "pixel_angle": POSITIVE,
             "pixel_scale": POSITIVE, "form": ["bogus"], "energy": [NAN, 0.0, 1.5, "1"],
             "max_size": [0, -1, 2.5, "9"], "include_direct": ["yes"]})
add("apsf", "monte_carlo", {"T": 1.0, "q": 0.9, "photons": 100},
    scalars={"T": T_BAD, "q": Q_BAD, "photons": POS_INT, "seed": ["x", -1],
             "method": ["bogus"], "max_orders": POS_INT})
add("apsf", "half_energy_angle", {"profile": lambda t: np.exp(-t)},
    scalars={"profile": [3, None], "within": POSITIVE})
add("apsf", "bin_average", {"profile": lambda t: np.exp(-t), "edges": _TH},
    arrays={"edges": _TH}, extra={"profile=int": {"profile": 3},
                                  "edges=decreasing": {"edges": _TH[::-1]},
                                  "edges=one": {"edges": np.array([0.1])}})
add("apsf", "profile_l1", {"model": _TH, "reference": _TH, "solid_angle": np.ones(5)},
    arrays={"model": _TH, "reference": _TH, "solid_angle": np.ones(5)},
    extra={"reference=wrong_length": {"reference": _TH[:3]}})

# ----------------------------------------------------------------------------- simulate
_SIM_KW = {"T": 1.0, "q": 0.9, "pixel_angle": PA}
_COMMON = {"method": ["bogus", 3], "precision": ["bogus"], "channel_axis": [5, "x"],
           "workers": ["x", 2.5]}
add("simulate", "convolve", {"image": IMG, "kernel": K3}, images={"image": IMG, "kernel": K3},
    scalars={"mode": ["bogus", 3], **_COMMON},
    extra={"kernel=zero_sum": {"kernel": np.zeros((3, 3))}})
add("simulate", "dct_eigenvalues", {"kernel": K3, "shape": (16, 16)},
    images={"kernel": K3},
    extra={"shape=empty": {"shape": (0, 16)}, "shape=negative": {"shape": (-4, 16)},
           "shape=str": {"shape": "x"}, "shape=1d": {"shape": (16,)},
           "shape=none": {"shape": None}, "shape=float": {"shape": (16.5, 16)}})
add("simulate", "weather_kernel", _SIM_KW,
    scalars={"T": T_BAD, "q": Q_BAD, "model": ["bogus"], "pixel_angle": POSITIVE,
             "energy": [NAN, 0.0, 1.5], "max_size": [0, -1, "9"], "form": ["bogus"]})
add("simulate", "weather_eigenvalues", {"shape": (16, 16), **_SIM_KW},
    scalars={"T": T_BAD, "q": Q_BAD, "pixel_angle": POSITIVE, "shape": [(16,), "x", (0, 4)],
             "glow_scale": [0, -1, "bogus"], "precision": ["bogus"]})
add("simulate", "weather", {"image": IMG, **_SIM_KW}, images={"image": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "model": ["bogus"], "pixel_angle": POSITIVE,
             "pixel_scale": POSITIVE, "energy": [NAN, 0.0, 1.5], "max_size": [0, -1],
             **_COMMON})
add("simulate", "glow", {"image": IMG, **_SIM_KW}, images={"image": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "threshold": [NAN, -0.1, 1.5, "x"],
             "gain": [NAN, INF, -1.0, "x"], "pixel_angle": POSITIVE, **_COMMON},
    extra={**{f"lights={lab}": {"lights": v} for lab, v in bad_images(IMG)},
           "lights=wrong_shape": {"lights": np.ones((4, 4))}},
    skip=("lights=none",))                # None: lights found by threshold
_MED = media.preset("fog", pixel_angle=PA)
_SKY = ("depth=nan", "depth=inf")         # NaN / inf depth: sky, infinitely far (documented)
add("simulate", "medium", {"image": RGB, "medium": _MED, "depth": DEPTH},
    images={"image": RGB, "depth": DEPTH},
    scalars={"medium": ["bogus", 3, None], "layers": POS_INT, "glow_scale": [0, -1, "bogus"],
             "precision": ["bogus"], "channel_axis": [5]},
    extra={"depth=negative": {"depth": -DEPTH}, "depth=wrong_shape": {"depth": np.ones((4, 4))}},
    skip=_SKY)
add("simulate", "single_scattering",
    {"image": RGB, "depth": DEPTH, "beta": 0.05, "ambient": 0.8, "guided": False},
    images={"image": RGB, "depth": DEPTH},
    scalars={"beta": NONNEG, "ambient": [NAN, INF, "x"], "radius": [0, -1, "x"],
             "eps": POSITIVE, "patch": [0, -1, "x"], "channel_axis": [5]},
    extra={"depth=negative": {"depth": -DEPTH}, "depth=wrong_shape": {"depth": np.ones((4, 4))},
           "beta=wrong_length": {"beta": (0.1, 0.2)}}, skip=_SKY)

# ------------------------------------------------------------------------------ restore
add("restore", "estimate_noise", {"image": IMG}, images={"image": IMG},
    scalars={"channel_axis": [5, "x"], "average": ["yes"]})
add("restore", "deconvolve", {"image": IMG, "kernel": K3}, images={"image": IMG, "kernel": K3},
    scalars={"balance": NONNEG, "noise": NONNEG, "iterations": POS_INT, **_COMMON},
    extra={"kernel=zero_sum": {"kernel": np.zeros((3, 3))},
           "method=rl+iterations": {"method": "richardson_lucy", "iterations": 0}})
add("restore", "unweather", {"image": IMG, **_SIM_KW}, images={"image": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "pixel_angle": POSITIVE, "balance": NONNEG,
             "noise": NONNEG, "iterations": POS_INT, "model": ["bogus"], **_COMMON})
add("restore", "dark_channel", {"image": RGB, "radius": 4, "patch": 3}, images={"image": RGB},
    scalars={"patch": [0, -1, 2.5, "x"], "omega": [NAN, 0.0, 1.5, "x"],
             "t0": [NAN, 0.0, 1.5, "x"], "radius": [0, -1, "x"], "eps": POSITIVE,
             "fraction": [NAN, 0.0, 1.5, "x"], "ambient": [NAN, "x", (NAN, 1.0, 1.0)],
             "subsample": [0, -1, "bogus"], "channel_axis": [5]})
add("restore", "color_attenuation", {"image": RGB, "radius": 4, "patch": 3},
    images={"image": RGB},
    scalars={"beta": [NAN, 0.0, -1.0, "x"], "patch": [0, -1, 2.5, "x"],
             "t_range": [(0.0, 0.9), (0.5, 0.2), (NAN, 0.9), "x"], "radius": [0, -1, "x"],
             "eps": POSITIVE, "fraction": [NAN, 0.0, 1.5, "x"],
             "ambient": [NAN, "x", (NAN, 1.0, 1.0)], "subsample": [0, -1, "bogus"],
             "channel_axis": [5]})
add("restore", "haze_lines", {"image": RGB, "patch": 3},
    images={"image": RGB},
    scalars={"n_lines": [0, -1, 2.5, "x"], "t_min": [NAN, 0.0, 1.5, "x"],
             "lam": [NAN, -1.0, INF, "x"], "patch": [0, -1, 2.5, "x"],
             "fraction": [NAN, 0.0, 1.5, "x"], "ambient": [NAN, "x", (NAN, 1.0, 1.0)],
             "channel_axis": [5]},
    extra={"image=gray": {"image": IMG}})
add("restore", "sea_thru", {"image": RGB, "depth": _RAMP},
    images={"image": RGB, "depth": _RAMP},
    scalars={"bins": [0, 1, -1, 2.5, "x"], "fraction": [NAN, 0.0, 1.5, "x"],
             "channel_axis": [5]},
    extra={"image=gray": {"image": IMG}, "depth=negative": {"depth": -_RAMP},
           "depth=wrong_shape": {"depth": np.ones((4, 4))}, "depth=scalar": {"depth": 10.0}},
    skip=_SKY)
add("restore", "medium", {"image": RGB, "medium": _MED, "depth": DEPTH},
    images={"image": RGB, "depth": DEPTH},
    scalars={"medium": ["bogus", 3], "layers": POS_INT, "iterations": [-1, 2.5, "1"],
             "t0": [NAN, 0.0, 1.5, "x"], "ambient": [NAN, "x"], "channel_axis": [5],
             "glow_scale": [0, "bogus"], "multiple_scattering": [NAN, -0.5, 3.0, "bogus"]},
    extra={"depth=negative": {"depth": -DEPTH}, "depth=wrong_shape": {"depth": np.ones((4, 4))}},
    skip=(*_SKY, "depth=none"))          # None: depth estimated from the image

# ----------------------------------------------------------------------------- estimate
add("estimate", "from_pair", {"g1": IMG, "g2": IMG2, "pixel_angle": PA},
    images={"g1": IMG, "g2": IMG2},
    scalars={"model": ["bogus", 3], "method": ["bogus"], "pixel_angle": POSITIVE,
             "min_ncc": [NAN, 1.5, "x"], "channel_axis": [5],
             "T_range": [(2.0, 1.0), (NAN, 1.0), (-1.0, 1.0), "x"],
             "q_range": [(0.9, 0.1), (0.0, 1.5), "x"], "noise": [(-1.0, 0.0), (NAN, 0.0), "x"]},
    extra={"g2=wrong_shape": {"g2": RNG.random((8, 8))}})

# -------------------------------------------------------------------------------- media
add("media", "atmosphere", {"weather": "fog", "visibility": 100.0},
    scalars={"weather": ["bogus", 3], "visibility": POSITIVE,
             "wavelength_exponent": [NAN, INF, "x"], "epsilon": [NAN, 0.0, 1.0, 1.5, "x"],
             "q": Q_BAD, "model": ["bogus"], "pixel_angle": POSITIVE,
             "ambient": [NAN, "x", (1.0, 1.0), (NAN, 1.0, 1.0), -1.0],
             "illumination": [NAN, -1.0, "x"]},
    extra={"wavelengths=empty": {"wavelengths": ()},
           "wavelengths=negative": {"wavelengths": (-1e-7, 5e-7, 4e-7)}})
add("media", "lens", {}, scalars={"blur": NONNEG, "q": Q_BAD, "glare": [NAN, -1.0, "x"],
                                  "pixel_angle": POSITIVE, "model": ["bogus"]})
add("media", "misty_glass", {}, scalars={"density": NONNEG, "q": Q_BAD,
                                         "ambient": [NAN, "x"], "pixel_angle": POSITIVE})
add("media", "water", {}, scalars={"jerlov": ["bogus", 3], "depth_of_view": NONNEG,
                                   "q": Q_BAD, "scene_depth": [NAN, -1.0, "x"],
                                   "pixel_angle": POSITIVE, "backscatter": [NAN, -1.0, "x"]})
add("media", "as_medium", {"medium": "fog"},
    extra={"medium=bogus": {"medium": "bogus"}, "medium=int": {"medium": 3}})
add("media", "default_pixel_angle", {"width": 64},
    scalars={"width": POS_INT, "fov": [NAN, INF, 0.0, -1.0, 4.0, "x"]})
add("media", "veil_radiance", {"ambient": (0.8, 0.8, 0.8), "illumination": 0.7},
    scalars={"ambient": [NAN, -1.0, "x", (INF, 1.0, 1.0)],
             "illumination": [NAN, 0.0, -1.0, 2.5, "x", (1.0, 1.0)]})
add("media", "layer_nodes", {"ell": DEPTH, "layers": 3}, scalars={"layers": POS_INT})
add("media", "ray_length", {"depth": DEPTH, "shape": (16, 16), "camera": (20, 20, 8, 8)},
    scalars={"depth": [-1.0, "x", None, np.ones((3, 3))],
             "camera": ["x", (1.0, 2.0), (0.0, 1.0, 1.0, 1.0), (NAN, 1.0, 1.0, 1.0)],
             "magnification": [NAN, 0.5, "x"]})
add("media", "preset", {"name": "fog"},
    extra={"name=bogus": {"name": "bogus"}, "name=int": {"name": 3},
           "override=unknown": {"bogus": 1.0}, "override=nan_q": {"q": NAN}})
add("media", "Medium", {"beta": (0.1, 0.1, 0.1), "beta_backscatter": (0.1, 0.1, 0.1),
                        "q": 0.9, "ambient": (0.8, 0.8, 0.8), "illumination": (1, 1, 1)},
    fn=media.Medium,
    scalars={"q": Q_BAD, "beta": [(NAN, 0.1, 0.1), (-1.0, 0.1, 0.1), "x"],
             "ambient": [(NAN, 0.8, 0.8), "x"], "model": ["bogus"],
             "pixel_angle": POSITIVE})

# --------------------------------------------------------------------------------- data
add("data", "camera_intrinsics", {}, scalars={"name": ["bogus", 3]})
add("data", "ground_plane_depth", {"shape": (16, 16)},
    scalars={"shape": [(0, 16), (16,), "x", None, (-4, 4), (16.5, 16)],
             "horizon": [NAN, -0.5, 1.5, "x"], "camera_height": POSITIVE,
             "vertical_fov": [NAN, 0.0, -1.0, 4.0, "x"], "max_depth": [NAN, 0.0, -1.0, "x"]})
add("data", "ramp_depth", {"shape": (16, 16), "near": 1.0, "far": 10.0},
    scalars={"shape": [(0, 16), (16,), "x", None], "near": [NAN, INF, -1.0, 0.0, "x"],
             "far": [NAN, INF, -1.0, "x"], "axis": [2, -3, "x"]})   # far < near: flipped ramp
add("data", "images", {}, extra={"names=bogus": {"names": ["bogus"]},
                                 "names=int": {"names": 3}})
add("data", "motorcycle", {}, scalars={"as_float": ["yes"], "fill_invalid": ["yes"]})

# ----------------------------------------------------------------------------------- io
add("io", "to_gray", {"image": RGB}, images={"image": RGB},
    extra={"image=4_channels": {"image": RNG.random((16, 16, 4, 2))}})
add("io", "write_image", {"path": "unused.png", "image": IMG}, images={"image": IMG},
    extra={"path=none": {"path": None}, "path=int": {"path": 3}})
add("io", "read_image", {"path": "missing.png"},
    scalars={"max_pixels": [0, -1, "x"], "max_bytes": [0, -1, "x"], "page": [-1, 1.5, "0"]},
    extra={"path=none": {"path": None}, "path=int": {"path": 3}})
add("io", "convert_for", {"path": "out.jpg", "image": IMG}, images={"image": IMG},
    extra={"path=none": {"path": None}, "path=int": {"path": 3}})

# ------------------------------------------------------------------------------ augment
add("augment", "fast_glow", {"image": RGB, "T": 1.0, "q": 0.9, "pixel_angle": PA},
    images={"image": RGB},
    scalars={"T": T_BAD, "q": Q_BAD, "threshold": [NAN, -0.1, 1.5, "x"],
             "glow_scale": [0, -1, "bogus", 2.5], "pixel_angle": POSITIVE})
add("augment", "fast_medium", {"image": RGB, "medium": _MED, "depth": DEPTH},
    images={"image": RGB, "depth": DEPTH},
    scalars={"medium": ["bogus", 3, None], "layers": POS_INT, "glow_scale": [0, "bogus"]},
    extra={"depth=negative": {"depth": -DEPTH}, "depth=wrong_shape": {"depth": np.ones((4, 4))}},
    skip=_SKY)
add("augment", "sample_range", {"rng": np.random.default_rng(0), "bounds": (0.1, 1.0)},
    scalars={"bounds": [(1.0, 0.1), (NAN, 1.0), (0.1, INF), "x", (1.0,), None]},
    extra={"rng=int": {"rng": 3}})       # log with lo <= 0 falls back to uniform
_RANGE_BAD = [(-1.0, 5.0), (5.0, 1.0), (NAN, 1.0), "x", None]
for _cls, _kw in (("Fog", {"visibility": _RANGE_BAD, "q": [(0.5, 1.5), 1.0, NAN],
                          "ambient": [(NAN, 0.5), "x"], "layers": POS_INT}),
                  ("Haze", {"visibility": _RANGE_BAD, "wavelength_exponent": [(NAN, 1.0), "x"]}),
                  ("Mist", {"visibility": _RANGE_BAD, "illumination": [(-1.0, 0.5), "x"]}),
                  ("RainVeil", {"visibility": _RANGE_BAD, "distance": [(-1.0, 5.0), "x"]}),
                  ("NightGlow", {"T": _RANGE_BAD, "q": [(0.5, 1.5)],
                                 "threshold": [(NAN, 0.9), (-0.5, 0.9), "x"]}),
                  ("Underwater", {"jerlov": ["bogus", ("I", "bogus"), 3, ()],
                                  "distance": _RANGE_BAD, "backscatter": [NAN, -1.0, "x"]}),
                  ("MistyGlass", {"density": _RANGE_BAD, "q": [(0.5, 1.5)]}),
                  ("LensBlur", {"blur": _RANGE_BAD, "glare": [(0.0, 2.0), (NAN, 0.1), "x"]})):
    add("augment", _cls, {}, fn=getattr(augment, _cls),
        scalars={**_kw, "p": [NAN, -0.1, 1.5, "x"], "fov": [NAN, 0.0, -1.0, 4.0, "x"],
                 "seed": ["x", 2.5]})
add("augment", "synthetic_depth", {"shape": (16, 16)},
    scalars={"shape": [(0, 16), (16,), "x", None, (-4, 4)]})

# -------------------------------------------------------------------------------- batch
add("batch", "describe_images", {"images": [IMG, IMG2]},
    extra={**{f"images=[{lab}]": {"images": [IMG, v]} for lab, v in bad_images(IMG)},
           "images=empty": {"images": []}, "family=bogus": {"family": "bogus"},
           "n=0": {"n": 0}, "orders=str": {"orders": "abc"}})
add("batch", "simulate_image", {"image": IMG, **_SIM_KW}, images={"image": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "pixel_angle": POSITIVE},
    extra={"param=unknown": {"bogus": 1.0}})
add("batch", "restore_image", {"image": IMG, **_SIM_KW}, images={"image": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "pixel_angle": POSITIVE},
    extra={"param=unknown": {"bogus": 1.0}})
add("batch", "kernel_radius", {"T": 1.0, "q": 0.9, "pixel_angle": PA},
    scalars={"T": T_BAD, "q": Q_BAD, "pixel_angle": POSITIVE})
add("batch", "simulate_chunked", {"src": IMG, "dst": None, "chunks": 16, **_SIM_KW},
    images={"src": IMG}, scalars={"T": T_BAD, "q": Q_BAD, "chunks": [0, -1, "x"]})
add("batch", "restore_chunked", {"src": IMG, "dst": None, "chunks": 16, **_SIM_KW},
    images={"src": IMG},
    scalars={"T": T_BAD, "q": Q_BAD, "chunks": [0, -1, "x"], "balance": NONNEG,
             "depth": [-1, "x"]})
add("batch", "map_chunked", {"src": IMG, "dst": None, "func": lambda a: a, "radius": 2,
                             "chunks": 16},
    images={"src": IMG},
    scalars={"radius": [-1, 2.5, "x"], "chunks": [0, -1, "x"], "boundary": ["bogus", 3],
             "tile": [0, -1, "x"], "func": [3, None]})
add("batch", "image_params", {"params": {"T": 1.0}, "seed": 0, "relpath": "a.png"},
    scalars={"seed": ["x", 2.5, -1, None], "params": ["x", 3]})
add("batch", "image_seed", {"seed": 0, "relpath": "a.png"},
    scalars={"seed": ["x", 2.5, -1, None], "relpath": [3, None]})
add("batch", "Uniform", {"low": 0.1, "high": 1.0}, fn=batch.Uniform,
    scalars={"low": [NAN, INF, "x"], "high": [NAN, 0.0, "x"]})
add("batch", "LogUniform", {"low": 0.1, "high": 1.0}, fn=batch.LogUniform,
    scalars={"low": [NAN, 0.0, -1.0, "x"], "high": [NAN, 0.01, "x"]})
add("batch", "Choice", {"values": (1.0, 2.0)}, fn=batch.Choice,
    scalars={"values": [(), "x", None, 3]})
add("batch", "register_job", {"name": "sweep_job", "func": lambda a: a},
    scalars={"name": ["", 3, None], "func": [3, None, "no_colon"],   # 'mod:attr' resolves late
             "kind": ["bogus"], "chunk_size": [0, -1, "x"]},
    extra={"name=builtin": {"name": "simulate"}})

# ----------------------------------------------------------------- flags given a non-bool
add("restore", "estimate_medium", {"image": RGB, "depth": DEPTH},
    images={"image": RGB, "depth": DEPTH},
    scalars={"patch": [0, -1, 2.5, "bogus"], "omega": [NAN, 0.0, 1.5, "x"],
             "fraction": [NAN, 0.0, 1.5, "x"], "channel_axis": [5]},
    extra={"depth=negative": {"depth": -DEPTH}, "depth=wrong_shape": {"depth": np.ones((4, 4))}},
    skip=(*_SKY, "depth=none"))          # None: relative depth from the image
_FLAG = ["yes", 2]
add("degrade", "anisotropic_scale", {"image": IMG, "r": 1.2, "t": 0.8},
    scalars={"preserve_mass": _FLAG})
add("degrade", "add_noise", {"image": IMG, "sigma": 0.1}, scalars={"clip": _FLAG})
add("restore", "dark_channel", {"image": RGB, "radius": 4, "patch": 3},
    scalars={"refine": _FLAG, "return_estimates": _FLAG})
add("restore", "color_attenuation", {"image": RGB, "radius": 4, "patch": 3},
    scalars={"refine": _FLAG, "return_estimates": _FLAG})
add("restore", "haze_lines", {"image": RGB, "patch": 3}, scalars={"return_estimates": _FLAG})
add("restore", "sea_thru", {"image": RGB, "depth": _RAMP},
    scalars={"white_balance": _FLAG, "return_estimates": _FLAG})
add("restore", "medium", {"image": RGB, "medium": _MED, "depth": DEPTH},
    scalars={"deconvolve": _FLAG})
add("simulate", "single_scattering", {"image": RGB, "depth": DEPTH, "beta": 0.05,
                                      "ambient": 0.8}, scalars={"guided": _FLAG})
add("media", "water", {}, scalars={"flat_port": _FLAG})
add("io", "write_image", {"path": "flag.png", "image": (IMG * 255).astype(np.uint8)},
    scalars={"overwrite": _FLAG})
add("estimate", "from_pair", {"g1": IMG, "g2": IMG2, "pixel_angle": PA},
    scalars={"fit_noise": _FLAG})
add("invariants", "complex_invariant", {"image": IMG}, scalars={"phase": _FLAG})
add("moments", "geometric_moments", {"image": IMG}, scalars={"normalized": [2]})
add("matching", "standardize", {"query": _FEAT[:2], "database": _FEAT}, scalars={"log": _FLAG})
add("matching", "match", {"query": _FEAT[:2], "database": _FEAT}, scalars={"log": _FLAG})
add("experiments", "register_degradation",
    {"name": "rotation", "apply": lambda im, s, rng: im, "strengths": [1.0]},
    scalars={"overwrite": _FLAG})
add("batch", "register_job", {"name": "sweep_flag_job", "func": lambda a: a},
    scalars={"as_gray": _FLAG, "seeded": _FLAG, "replace": _FLAG})
add("batch", "map_chunked", {"src": IMG, "dst": None, "func": lambda a: a, "radius": 2,
                             "chunks": 16}, scalars={"overwrite": _FLAG})


def _call(func: Callable[..., Any], kwargs: dict[str, Any]) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # a warning is not an answer to bad input
        return func(**kwargs)


@pytest.fixture(scope="module", autouse=True)
def _in_scratch_folder(tmp_path_factory: pytest.TempPathFactory) -> Any:
    # io cases name relative paths: a bug that writes must not litter the checkout. (Module
    # scope: a per-test tmp_path would cost more than the ~1800 calls themselves.)
    old = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("bad_input"))
    yield
    os.chdir(old)


@pytest.mark.parametrize(("func", "kwargs"), CASES)
def test_bad_input_raises_veil_error(func: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    with pytest.raises(VeilError) as info:
        _call(func, kwargs)
    msg = str(info.value)
    assert msg and "\n" not in msg.strip()


# ------------------------------------------------------------- file-path arguments
def _paths(tmp_path: Any) -> dict[str, Any]:
    text = tmp_path / "notes.txt"
    text.write_text("not an image\n")
    fake = tmp_path / "fake.png"
    fake.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    folder = tmp_path / "folder"
    folder.mkdir()
    return {"missing": tmp_path / "missing.png", "text": text, "fake": fake,
            "empty": empty, "directory": folder}


_PATH_FUNCS: dict[str, Callable[[Any], Any]] = {
    "io.read_image": lambda p: io.read_image(p),
    "batch.sha256_file": lambda p: batch.sha256_file(p),
    "batch.read_manifest": lambda p: batch.read_manifest(p),
    "batch.collect_inputs": lambda p: batch.collect_inputs(p),
    "batch.simulate_chunked": lambda p: batch.simulate_chunked(p, None, T=1.0, q=0.9,
                                                               pixel_angle=PA, chunks=16),
    "batch.run": lambda p: batch.run("simulate", p, p.parent / "out", progress=False,
                                     params={"T": 1.0, "q": 0.9, "pixel_angle": PA}),
}
# which path kinds are legitimately accepted by each function
# (a list file, a path listed for the batch to read and report, a missing manifest = none yet)
_PATH_OK = {"batch.sha256_file": {"text", "fake", "empty"},
            "batch.collect_inputs": {"directory", "text", "fake", "empty"},
            "batch.read_manifest": {"missing", "directory", "empty", "text"},
            "batch.run": {"directory", "text", "fake", "empty"}}


@pytest.mark.parametrize("kind", ["missing", "text", "fake", "empty", "directory"])
@pytest.mark.parametrize("fname", sorted(_PATH_FUNCS))
def test_bad_path_raises_veil_error(fname: str, kind: str, tmp_path: Any) -> None:
    if kind in _PATH_OK.get(fname, set()):
        pytest.skip(f"{fname} accepts a {kind} path")
    path = _paths(tmp_path)[kind]
    with pytest.raises(VeilError):
        _call(_PATH_FUNCS[fname], {"p": path})


def test_read_image_oversized(tmp_path: Any) -> None:
    p = io.write_image(tmp_path / "a.png", np.zeros((32, 32), np.uint8))
    with pytest.raises(VeilError, match="pixels"):
        io.read_image(p, max_pixels=100)


def test_write_image_no_overwrite(tmp_path: Any) -> None:
    p = tmp_path / "a.png"
    p.write_bytes(b"keep")
    with pytest.raises(VeilError):
        io.write_image(p, IMG)
    assert p.read_bytes() == b"keep"


def test_atomic_write_bad_writer(tmp_path: Any) -> None:
    p = tmp_path / "a.txt"
    with pytest.raises(VeilError):
        io.atomic_write(p, 3)
    assert not p.exists()


def test_sweep_covers_every_public_function() -> None:
    """A new public function must get a row in this sweep (or an explicit exemption)."""
    covered = {p.id.split("[")[0] for p in CASES}
    covered |= {k for k in _PATH_FUNCS}
    exempt = {"io.atomic_write", "batch.run", "batch.jobs", "batch.BatchResult", "batch.Job",
              "data.Camera", "experiments.DegradationType", "experiments.ThesisTable",
              "degrade.Degradation", "apsf.GGDParams", "apsf.MonteCarloResult",
              "apsf.Weather", "apsf.calibration_table", "apsf.calibrated_range", "apsf.GlowShape",
              "estimate.GlowEstimate",
              "restore.MediumRestoration", "restore.MediumEstimate",
              "estimate.PairEstimate"}
    missing = []
    for mod in (moments, invariants, degrade, matching, experiments, apsf, simulate, restore,
                estimate, media, data, io, augment, batch):
        short = mod.__name__.split(".")[-1]
        names = getattr(mod, "__all__", None) or [
            n for n, o in vars(mod).items() if not n.startswith("_") and callable(o)
            and getattr(o, "__module__", "") == mod.__name__]
        for n in names:
            obj = getattr(mod, n)
            if not callable(obj):
                continue      # constants
            key = f"{short}.{n}"
            if key not in covered and key not in exempt:
                missing.append(key)
    assert not missing, f"public functions without bad-input cases: {missing}"


# ------------------------------------------------ constant images (veil.invariants notes)
_RATIO_FAMILIES = [invariants.central_invariant, invariants.combined_invariant,
                   invariants.complex_invariant, invariants.blur_ratio_invariant,
                   invariants.blur_combined_invariant]


@pytest.mark.parametrize("func", _RATIO_FAMILIES)
def test_constant_image_in_batch_names_its_index(func: Callable[..., Any]) -> None:
    batch_ = np.stack([IMG, IMG2, np.full((16, 16), 0.25)]).reshape(3, 1, 16, 16)
    with pytest.raises(VeilError, match=r"batch index \(2, 0\) is a constant image.*odd order"):
        _call(func, {"image": batch_})
    # the same call without the constant image is valid and unchanged per image
    good = _call(func, {"image": batch_[:2]})
    np.testing.assert_array_equal(good[1, 0], _call(func, {"image": IMG2}))


def test_constant_image_keeps_defined_orders_and_the_nan_convention() -> None:
    const = np.full((8, 12), 2.0)
    # P(s, v) with s, v even is a ratio of non-zero moments of a constant rectangle
    x, y = np.arange(12) + 0.5 - 6.0, np.arange(8) + 0.5 - 4.0
    mu24, mu42 = np.sum(x**2) * np.sum(y**4), np.sum(x**4) * np.sum(y**2)
    got = _call(invariants.central_invariant, {"image": const, "orders": [(2, 4)]})
    np.testing.assert_allclose(got, [mu24 / mu42], rtol=1e-12)
    # a constant rectangle on a zero background is not a constant image: NaN, no error
    sym = np.zeros((21, 21))
    sym[5:16, 4:17] = 1.0
    assert np.isnan(_call(invariants.central_invariant, {"image": sym, "orders": [(3, 2)]})[0])
    # families defined on a constant image stay defined
    assert np.all(np.isfinite(_call(invariants.mellin_invariant, {"image": const})))
    assert np.all(_call(invariants.blur_invariants, {"image": const}) == 0)


def test_constant_channel_is_rejected_with_channel_axis() -> None:
    rgb = RGB.copy()
    rgb[..., 1] = 0.3
    with pytest.raises(VeilError, match=r"batch index \(1,\) \(channel index last\)"):
        _call(invariants.central_invariant, {"image": rgb, "channel_axis": -1})


def test_mellin_zero_image_in_batch_names_its_index() -> None:
    with pytest.raises(VeilError, match=r"batch index \(1,\) has no mass"):
        _call(invariants.mellin_invariant, {"image": np.stack([IMG, np.zeros((16, 16))])})


# ------------------------------------------------------ apsf: valid input still accepted
def test_apsf_accepts_real_lists_ints_and_bools() -> None:
    np.testing.assert_allclose(apsf.hg_phase([0, 1], 0.5),
                               apsf.hg_phase(np.array([0.0, 1.0]), 0.5))
    assert apsf.ggd_mellin(2, 1.5, 0.3) == apsf.ggd_mellin(2.0, 1.5, 0.3)
    e = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(apsf.bin_average(lambda t: 1.0, e), [1.0, 1.0])
    assert apsf.profile_l1([1, 1], [2, 2], [0.5, 0.5]) == 0.0
    h = apsf.kernel(1.0, 0.9, pixel_angle=PA, include_direct=np.bool_(True))
    np.testing.assert_array_equal(h, apsf.kernel(1.0, 0.9, pixel_angle=PA,
                                                 include_direct=True))


@pytest.mark.parametrize(("func", "kwargs", "match"), [
    (apsf.bin_average, {"profile": lambda t: np.full_like(t, np.nan), "edges": [0.0, 0.5]},
     "non-finite"),
    (apsf.bin_average, {"profile": lambda t: t.astype(complex), "edges": [0.0, 0.5]}, "real"),
    (apsf.bin_average, {"profile": lambda t: np.ones(3), "edges": [0.0, 0.5]}, "shaped"),
    (apsf.bin_average, {"profile": np.exp, "edges": [-0.1, 0.5]}, r"\[0, pi\]"),
    (apsf.bin_average, {"profile": np.exp, "edges": [0.0, 4.0]}, r"\[0, pi\]"),
    (apsf.half_energy_angle, {"profile": lambda t: np.zeros_like(t)}, "positive energy"),
    (apsf.profile_l1, {"model": [0.0, 0.0], "reference": [1.0, 1.0],
                       "solid_angle": [1.0, 1.0]}, "positive"),
    (apsf.profile_l1, {"model": [1.0, 1.0], "reference": [1.0, 1.0],
                       "solid_angle": [1.0, -1.0]}, "non-negative"),
    (apsf.profile_l1, {"model": [], "reference": [], "solid_angle": []}, "non-empty"),
])
def test_apsf_profile_helpers_reject(func: Callable[..., Any], kwargs: dict[str, Any],
                                     match: str) -> None:
    with pytest.raises(VeilError, match=match):
        _call(func, kwargs)
