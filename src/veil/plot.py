"""Matplotlib figures for veil (imported only when plotting).

matplotlib is imported inside each function so that ``import veil.plot`` stays light.
Other areas append their plot functions to this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import apsf as _apsf
from ._errors import VeilError
from .apsf._common import integrate_sphere

__all__ = ["apsf_profiles"]

_COLORS = {"calibrated": "C0", "nn": "C1", "ggd": "C2"}
_LABELS = {
    "calibrated": "calibrated (single scattering + GGD)",
    "nn": "Narasimhan–Nayar series",
    "ggd": "thesis rule (GGD, p = kT, σ = (1−q)/q rad)",
}


def apsf_profiles(T: float, q: float, *, ax: Any = None,
                  models: Sequence[str] = ("calibrated", "nn", "ggd"),
                  oracle: _apsf.MonteCarloResult | None = None,
                  within: float = _apsf.GLOW_CONE) -> Any:
    """Plot APSF models against the Monte Carlo oracle (SPEC §4).

    Each profile (radiance per steradian against the angle from the source) is normalized to
    unit energy within ``within``, so that shapes compare on equal terms, as in the L1
    distances of ``docs/apsf.md``. The y axis is logarithmic.

    Parameters
    ----------
    T, q : float
        Optical thickness and forward-scattering parameter.
    ax : matplotlib Axes, optional
        Axes to draw into; a new figure is made when omitted.
    models : sequence of {"calibrated", "nn", "ggd"}
        Models to draw (``"nn"`` is skipped for T ≤ 1).
    oracle : MonteCarloResult, optional
        A :func:`veil.apsf.monte_carlo` result for the same (T, q), drawn as points with
        1-σ error bars.
    within : float
        Cone half-angle in radians (default 40°).

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    VeilError
        Unknown model, or an oracle for another (T, q).

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> ax = apsf_profiles(2.0, 0.9, models=("calibrated", "nn"))
    >>> ax.get_xlabel()
    'angle from the source direction θ (degrees)'
    """
    import matplotlib.pyplot as plt

    for m in models:
        if m not in _LABELS:
            raise VeilError(f"models entry {m!r} is not accepted; choose from "
                            + ", ".join(repr(k) for k in _LABELS))
    if oracle is not None and (not math.isclose(oracle.T, T) or not math.isclose(oracle.q, q)):
        raise VeilError(f"oracle is for T={oracle.T:g}, q={oracle.q:g}, not T={T:g}, q={q:g}")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    th = np.linspace(within * 1e-3, within, 800)

    def unit(fun: Any) -> np.ndarray:
        edges = np.concatenate([[0.0], np.geomspace(within * 1e-6, within, 800)])
        cum = integrate_sphere(fun, edges)
        return fun(th) / cum[-1]

    drawn: list[np.ndarray] = []
    for m in models:
        try:
            if m == "nn":
                vals = unit(lambda t: _apsf.nn_apsf(t, T, q))
            elif m == "calibrated":
                vals = unit(lambda t: _apsf.calibrated_apsf(t, T, q))
            else:
                g = _apsf.thesis_params(T, q)
                vals = unit(lambda t, g=g: np.exp(-((t / g.A) ** g.p)))
            ax.plot(np.degrees(th), vals, label=_LABELS[m], color=_COLORS[m])
            drawn.append(vals)
        except VeilError:
            continue            # outside that model's range: leave it out of the figure
    if oracle is not None:
        mk = oracle.within(within)
        e = np.sum((oracle.radiance * oracle.solid_angle)[mk])
        ax.errorbar(np.degrees(oracle.theta[mk]), oracle.radiance[mk] / e,
                    yerr=oracle.radiance_error[mk] / e, fmt="o", ms=3, color="k",
                    label=f"Monte Carlo ({oracle.photons:,} photons)")
        drawn.append(oracle.radiance[mk] / e)
    ax.set_yscale("log")
    if drawn:
        # A model far off (e.g. the thesis rule) would otherwise squash the others.
        ref = drawn[-1] if oracle is not None else np.concatenate(drawn)
        top = float(np.max(np.concatenate(drawn)))
        low = max(float(np.min(ref[ref > 0])) * 0.3, top * 1e-5)
        ax.set_ylim(low, top * 2.0)
    ax.set_xlabel("angle from the source direction θ (degrees)")
    ax.set_ylabel("scattered radiance, unit energy within "
                  f"{math.degrees(within):.0f}° (sr⁻¹)")
    ax.set_title(f"APSF, T = {T:.3g}, q = {q:.3g}")
    ax.legend(fontsize=7)
    return ax
