"""Write docs/apsf.md and docs/img/apsf_profiles.png from the calibration (SPEC §4).

Reads ``benchmarks/out/apsf_eval.json`` (written by ``calibrate_apsf.py evaluate``): for every
grid node and hold-out point, the normalized L1 distance within 40° between the oracle and the
calibrated model, the exact single scattering alone, the Narasimhan–Nayar series and the thesis
rule. The blocks of the existing page between ``<!-- oracle-checks:start/end -->`` and
``<!-- bench:start/end -->`` are kept (measured by earlier runs of the oracle checks and by
``bench_apsf.py``).

Usage::

    python benchmarks/apsf_report.py
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_apsf import Node, load_runs, merge, point_id
from veil import apsf

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "apsf.md"
IMG = ROOT / "docs" / "img" / "apsf_profiles.png"
BLOCKS = ("oracle-checks", "bench")


def fmt(v: float | None, spec: str = ".3f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def kept_blocks(text: str) -> dict[str, str]:
    out = {}
    for name in BLOCKS:
        m = re.search(rf"<!-- {name}:start -->.*?<!-- {name}:end -->", text, re.S)
        out[name] = m.group(0) if m else f"<!-- {name}:start -->\n<!-- {name}:end -->"
    return out


def summary(vals: list[float]) -> str:
    v = np.asarray([x for x in vals if x is not None], float)
    if v.size == 0:
        return "n/a"
    return f"median {np.median(v):.3f}, range {v.min():.3f}–{v.max():.3f} ({v.size} points)"


def far_out(r: dict[str, Any]) -> bool:
    return r["T"] >= 10 or r["q"] <= 0.4


def target(r: dict[str, Any]) -> float:
    return 0.05 if far_out(r) else 0.04


def figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from veil import plot

    by: dict[str, list[dict[str, Any]]] = {}
    for r in load_runs():
        by.setdefault(point_id(r["T"], r["q"]), []).append(r)
    pick = [(0.05, 0.95), (0.3, 0.5), (1.0, 0.87), (1.7, 0.98), (4.5, 0.7), (20.0, 0.92)]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, (T, q) in zip(axes.ravel(), pick):
        runs = by.get(point_id(T, q))
        if not runs:
            ax.set_visible(False)
            continue
        nd = Node(merge(runs))
        d = dict(nd.run)
        d["radiance"] = nd.rad_all
        for k in ("edges", "radiance_error", "solid_angle"):
            d[k] = np.asarray(d[k])
        keep = {k: d[k] for k in apsf.MonteCarloResult.__dataclass_fields__}
        res = apsf.MonteCarloResult(**keep)
        plot.apsf_profiles(T, q, ax=ax, oracle=res)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> int:
    ev = json.loads((ROOT / "benchmarks" / "out" / "apsf_eval.json").read_text())
    rows, tab = ev["rows"], ev["table"]
    grid = [r for r in rows if r["kind"] == "grid"]
    hold = [r for r in rows if r["kind"] == "holdout"]
    old = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    blocks = kept_blocks(old)
    if "--no-figure" not in sys.argv:
        figure(IMG)
    Tg, qg = tab["T"], tab["q"]
    photons = np.asarray(tab["photons"])
    lines: list[str] = []
    add = lines.append
    add("# Atmospheric point spread functions: models against the photon oracle")
    add("")
    add(f"*Written by `benchmarks/calibrate_apsf.py` (run, fit, evaluate) + "
        f"`benchmarks/apsf_report.py` (veil {tab['veil_version']}, table of {tab['date']}; "
        f"{photons.min():,}–{photons.max():,} photons per grid node, "
        f"{tab['seconds_total'] / 60:.0f} CPU-minutes of oracle runs). Every number below was "
        "measured by these scripts on a 2-core machine shared by several developers.*")
    add("")
    add("SPEC §4. The glow of a point source seen through a scattering medium: optical "
        "thickness `T = βd`, Henyey–Greenstein parameter `q`. Profiles are the *scattered* "
        "light as a function of the angle θ from the source; the unscattered `exp(−T)` is a "
        "separate delta.")
    add("")
    add("## The calibrated model (`model=\"calibrated\"`, the default)")
    add("")
    add("`L(θ) = S · [(1 − f) ĝ_ss(θ) + f ((1 − w) ĝ(θ; p, σ) + w ĝ(θ; p, σ_wide))]` for "
        "θ ≤ 40°, each part scaled to unit energy within the cone:")
    add("")
    add("- `ĝ_ss` — the **exact single scattering** (`apsf.single_scattering`): "
        "`L_ss(θ) = (T / sin θ) ∫_θ^π exp(−T (cos θ + sin θ tan(γ/2))) P(γ) dγ`, "
        "the once-scattered light of the point source (γ the scattering angle, P the HG phase "
        "function). It carries the `1/θ` cusp of the glow and is the whole glow as T → 0 "
        "(multiple scattering is O(T² log 1/T)).")
    add("- two generalized Gaussians in angle, `ĝ(θ; p, σ) ∝ exp(−(θ/A)^p)` with a shared "
        "shape p and widths σ ≤ σ_wide, for the multiply scattered light, with share `f` of "
        "the energy within 40° (`apsf.calibrated_shape`); `w` is the wide one's share of it. "
        "The parametrization is not degenerate where a part carries no light: f → 0 smoothly "
        "as T → 0 (the Gaussians' shapes then do not matter), w → 0 or σ_wide → σ where one "
        "Gaussian suffices; f → 1 in the diffusion regime, where single scattering (∝ e^{−T}) "
        "vanishes. One generalized Gaussian for the multiply scattered light (three "
        "parameters) was tried first: it missed 0.04 at q ≥ 0.95 for T ≥ 1 (L1 0.039 at "
        "T = 1, q = 0.95 against 0.017 with two, 0.05–0.07 at T = 2.8, q = 0.95–0.98); the "
        "multiply scattered light of strongly forward media has its own sharp core (small-angle "
        "multiple scattering) on a broad pedestal.")
    add("- `S` — the scattered fraction within 40° relative to the clear-air irradiance, from "
        "the oracle (`apsf.scattered_fraction`, any cone).")
    add("")
    add(f"Table: a {len(Tg)} × {len(qg)} grid, T ∈ {{{', '.join(f'{t:g}' for t in Tg)}}}, "
        f"q ∈ {{{', '.join(f'{q:g}' for q in qg)}}}. Per node the five parameters were "
        "fitted to the oracle (minimizing the L1 below), then smoothed jointly over the grid "
        "(the summed L1 plus a penalty on second differences of log p, log σ, log σ_wide/σ, "
        "logit f and logit w); "
        "between nodes they are bicubic splines in (log T, q) — C², no jumps between cells "
        "(tested: `tests/apsf/test_apsf_calibrated.py`). Energies: bicubic in (log T, q) of "
        "log S per cone, monotone (PCHIP) in the cone angle.")
    add("")
    add("Outside the grid (any T > 0, q ∈ (0, 1) works; `VeilError` only for T ≤ 0 or q ∉ "
        "(0, 1)): the **shape** is taken at the nearest grid point (`glow_shape_point`: T "
        f"clamped to [{Tg[0]:g}, {Tg[-1]:g}], q to [{qg[0]:g}, {qg[-1]:g}]); the **energy** "
        "follows `glow_weights`: q clamped; below the smallest T, `S ∝ 1 − e^{−T}` from the "
        "first node (single scattering; within 1 % of the exact limit there); above T = "
        f"{Tg[-1]:g} log-linear in T with the last slope, never growing. As T → 0 the "
        "image-formation kernel `w δ + (1 − w) h`, `w = e^{−T}/(e^{−T} + S)`, tends to the "
        "identity.")
    add("")
    add("**Energy bookkeeping.** The kernel sums to 1 (direct share `w` at the centre pixel, "
        "the rest spread as the glow). `e^{−T} + S` is *not* bounded by 1 in this geometry: "
        "the medium is infinite and conservative and the source isotropic, so light emitted "
        "away from the observer is scattered back — the total over the sphere approaches the "
        "diffusion value `3(1 − q)T`, and within 40° `S` exceeds 1 for thick, weakly forward "
        "media (table below). Thin media: `S` is the single-scattering value (≈ 2.5 T over the "
        "sphere for isotropic scattering), and `e^{−T} + S < 1` there.")
    add("")
    add("## The oracle (`veil.apsf.monte_carlo`)")
    add("")
    add("Isotropic point source in an infinite homogeneous HG medium, albedo 1, observer at "
        "optical distance T. Two estimators: `method=\"backward\"` (from the observer, ray "
        "next-event estimation, diffusion tail for paths beyond four transport mean free "
        "paths) and `method=\"forward\"` (photons from the source, track-length tally in the "
        "shell r = T(1 ± 0.05)). The calibration runs:")
    add("")
    add("- `skip_single=True`: the once-scattered light is left out of the tallies and its "
        "exact value (`single_scattering`, bin-averaged) added — a control variate: at "
        "T = 0.05, q = 0.98 the noise floor of a 30 000-photon forward run falls from 0.079 to "
        "0.011, at T = 0.05, q = 0.5 (backward) from 0.014 to 0.003.")
    add("- `forward_tail=True` for the forward estimator: a path stopped 36 mean free paths "
        "out adds the light it would still bring back, from the diffusion Green's function "
        "(by Newton's shell theorem and Gauss's law isotropic at the shell, "
        "`3(1 − q)T²/(4π r)` per steradian). Without it the forward estimator misses "
        "`≈ T/(T + 36)` of the diffuse light: at T = 10, q = 0.2 the fraction within 40° is "
        "2.55 ± 0.02 without, 3.18 ± 0.02 with it, against 3.18 ± 0.21 from the backward "
        "estimator (whose own diffusion tail is independent of this one).")
    add("- estimator per node: backward for T < 0.5 and q ≤ 0.6 (lowest noise there), "
        "forward elsewhere (the backward estimator's weights are heavy-tailed for q ≥ 0.9 and "
        "thick low-q media: noise floor 0.065 at T = 0.35, q = 0.98 with 20 000 photons and "
        "0.16 at T = 10, q = 0.2 with 8 000, against 0.029 forward at T = 0.35, q = 0.98 "
        "with 40 000 in a tenth of the time, and 0.015–0.018 forward at T = 7.5–12, q = 0.25 "
        "with 10 000–15 000).")
    add("- runs in passes with new seeds until each node's noise floor is ≤ 0.012 or the "
        "time budget ends; the runs of a node are merged (photon-weighted).")
    add("")
    add("Earlier measured checks of the oracle (kept from the previous calibration's report; "
        "the estimators are unchanged):")
    add("")
    add(blocks["oracle-checks"])
    add("")
    add("## Fidelity at the grid nodes")
    add("")
    add("Normalized L1 distance `Σ|m̂ − ô| ΔΩ` within 40° (both profiles scaled to unit "
        "energy within 40°, range 0–2), on the oracle's bins (0.25° near the centre to 2.5° "
        "at 40°). Target: ≤ 0.04, ≤ 0.05 far out (T ≥ 10 or q ≤ 0.4). Rows T, columns q.")
    add("")
    for title, key in (("calibrated (shipped table)", "l1_calibrated"),
                       ("oracle noise floor (the L1 its own noise alone gives)", "noise_floor")):
        add(f"**{title}**")
        add("")
        add("| T \\ q | " + " | ".join(f"{q:g}" for q in qg) + " |")
        add("|---" * (len(qg) + 1) + "|")
        for T in Tg:
            cells = []
            for q in qg:
                r = next(x for x in grid if math.isclose(x["T"], T) and math.isclose(x["q"], q))
                v = r[key]
                mark = " ✗" if key == "l1_calibrated" and v > target(r) else ""
                cells.append(f"{v:.3f}{mark}")
            add(f"| {T:g} | " + " | ".join(cells) + " |")
        add("")
    miss = [r for r in grid if r["l1_calibrated"] > target(r)]
    add(f"- calibrated: {summary([r['l1_calibrated'] for r in grid])}; "
        f"{len(grid) - len(miss)} of {len(grid)} nodes meet their target"
        + ("" if not miss else "; missed at " + ", ".join(
            f"T={r['T']:g} q={r['q']:g} ({r['l1_calibrated']:.3f}, floor "
            f"{r['noise_floor']:.3f})" for r in miss)) + ".")
    add(f"- best fit of the same form at each node alone (before smoothing): "
        f"{summary([r['l1_free'] for r in grid])}.")
    add(f"- exact single scattering alone: {summary([r['l1_single'] for r in grid])} "
        f"(T ≤ 0.05: {summary([r['l1_single'] for r in grid if r['T'] <= 0.05])}).")
    add(f"- Narasimhan–Nayar series (T > 1 only): {summary([r['l1_nn'] for r in grid])}.")
    add(f"- thesis rule (p = kT, σ = (1 − q)/q in radians): "
        f"{summary([r['l1_thesis'] for r in grid])}.")
    add(f"- oracle noise floor: {summary([r['noise_floor'] for r in grid])}.")
    add("")
    add("Scattered fraction within 40° (`S`, table) and half-energy angle within 40° "
        "(θ½ oracle / calibrated, degrees) at a few nodes:")
    add("")
    add("| T | q | S oracle | S model | θ½ oracle | θ½ calibrated | θ½ series |")
    add("|---|---|---|---|---|---|---|")
    for r in grid:
        if r["q"] in (0.02, 0.7, 0.92, 0.98) and r["T"] in (0.05, 0.3, 1.0, 2.8, 7.5, 20.0):
            add(f"| {r['T']:g} | {r['q']:g} | {r['fraction_40_oracle']:.4g} ± "
                f"{r['fraction_40_error']:.2g} | {r['fraction_40_model']:.4g} | "
                f"{r['half_oracle_deg']:.2f} | {r['half_calibrated_deg']:.2f} | "
                f"{fmt(r.get('half_nn_deg'), '.1f')} |")
    add("")
    add("## Hold-out points (not used for fitting, other seeds)")
    add("")
    add("The shipped model, interpolated between nodes, against fresh oracle runs "
        "(stored compactly in `tests/data/apsf_holdout.json`; the tests recompute the L1). "
        "*best form*: the same form fitted to that run alone.")
    add("")
    add("| T | q | photons | L1 calibrated | target | best form | floor | L1 single | "
        "L1 series | L1 thesis | θ½ oracle | θ½ calibrated |")
    add("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in hold:
        add(f"| {r['T']:g} | {r['q']:g} | {r['photons']:,} | {r['l1_calibrated']:.3f} | "
            f"{target(r):.2f} | {r['l1_free']:.3f} | {r['noise_floor']:.3f} | "
            f"{r['l1_single']:.3f} | {fmt(r['l1_nn'])} | {r['l1_thesis']:.3f} | "
            f"{r['half_oracle_deg']:.2f} | {r['half_calibrated_deg']:.2f} |")
    add("")
    hmiss = [r for r in hold if r["l1_calibrated"] > target(r)]
    add(f"- calibrated at the hold-out points: {summary([r['l1_calibrated'] for r in hold])}; "
        f"{len(hold) - len(hmiss)} of {len(hold)} meet their target"
        + ("" if not hmiss else "; missed at " + ", ".join(
            f"T={r['T']:g} q={r['q']:g} ({r['l1_calibrated']:.3f})" for r in hmiss)) + ".")
    add("")
    add("![APSF profiles](img/apsf_profiles.png)")
    add("")
    add("*Figure: oracle (points, 1σ; exact single scattering plus the Monte Carlo rest) "
        "against the calibrated model, the series and the thesis rule, each normalized to "
        "unit energy within 40°.*")
    add("")
    add("## What holds and what does not")
    add("")
    add(f"- L1 ≤ 0.04 (≤ 0.05 far out): {len(grid) - len(miss)} of {len(grid)} grid nodes, "
        f"{len(hold) - len(hmiss)} of {len(hold)} hold-out points. Where a value is close to "
        "the target, compare it with the noise floor: part of every L1 here is the oracle's "
        "own noise.")
    hi_q = [r["l1_calibrated"] for r in grid if r["q"] >= 0.9]
    worst = max(grid, key=lambda r: r["noise_floor"])
    h18 = [r["l1_calibrated"] for r in hold if math.isclose(r["T"], 1.8)]
    add("- q ≥ 0.9, where the previous single-GGD calibration missed (L1 0.045–0.070 at "
        "q = 0.95 over T = 1–8, 0.060 at a hold-out T = 1.8, q = 0.95): now at most "
        f"{max(hi_q):.3f} over the nodes with q ≥ 0.9"
        + (f", {h18[0]:.3f} at the hold-out T = 1.8, q = 0.95" if h18 else "") + ".")
    add("- Many nodes sit at the oracle's noise floor (the two tables above): there the L1 "
        "measures the oracle's noise more than the model; the floor was driven to about "
        "0.012 where the time allowed (largest: "
        f"{worst['noise_floor']:.3f} at T = {worst['T']:g}, q = {worst['q']:g}).")
    add("- The series and the thesis rule stay as independent references (their L1 above): "
        "far from the oracle except in the diffuse regime (thick, weakly forward media), "
        "where every broad, nearly flat profile is close.")
    add("- Beyond 40° nothing is validated; the kernel is cut at the 40° cone. Beyond the "
        "grid (T > 20, q > 0.98, q < 0.02) the shape is the nearest node's, not validated.")
    add("- Cross-checked against an independent physically based renderer: Mitsuba 3 renders "
        "of a small lamp in an unbounded medium (T = 0.5–4, g = 0.7–0.95; "
        "`benchmarks/render_glow.py`, table in docs/weather.md) agree with the calibrated "
        "kernel within 2–6 % ring by ring from 0.6° to 11° (8 % in one ring at g = 0.7, "
        "within that render's noise), the first ring (the eight "
        "neighbours) 4–9 % low for T ≤ 2 (3 % high at T = 4).")
    add("")
    add("## Speed (`benchmarks/bench_apsf.py`)")
    add("")
    add(blocks["bench"])
    add("")
    DOC.write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
