"""Calibrate the generalized-Gaussian APSF against the photon Monte Carlo oracle (SPEC §4).

Runs :func:`veil.apsf.monte_carlo` over a grid of (T, q), fits a radial generalized Gaussian in
angle (p, σ in radians) to each scattered-radiance profile within 40° by minimizing the
normalized L1 distance, records the scattered fraction within several cones, and writes
``src/veil/_resources/apsf_calibration.json``. Hold-out points between the grid nodes (not used for
fitting) validate the interpolation. The raw profiles go to ``benchmarks/out/apsf_runs.json``
for ``benchmarks/apsf_report.py``, which writes ``docs/apsf.md`` and the figure.

Usage::

    python benchmarks/calibrate_apsf.py                   # full grid, ~15 min on 2 cores
    python benchmarks/calibrate_apsf.py --quick           # provisional 3x3 grid, ~1 min
    python benchmarks/calibrate_apsf.py --reference       # tests/data/mc_reference.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import optimize

import veil
from veil import VeilError, apsf

ROOT = Path(__file__).resolve().parents[1]
CONES_DEG = [5, 10, 20, 30, 40, 60, 90, 120, 180]
HOLDOUT = [(1.25, 0.725), (2.8, 0.825), (4.3, 0.875), (6.5, 0.925), (1.8, 0.93), (3.9, 0.74)]



def _safe_l1(profile, edges, ref, w) -> float:
    """L1 of a trial GGD; 2 (disjoint) when it underflows to zero energy in the cone."""
    try:
        return apsf.profile_l1(apsf.bin_average(profile, edges), ref, w)
    except VeilError:
        return 2.0

def ggd_shape(p: float, A: float):
    return lambda t: np.exp(-((t / A) ** p))


def fit_ggd(res: apsf.MonteCarloResult) -> tuple[float, float, float]:
    """(p, σ, L1) minimizing the normalized L1 distance within 40°."""
    m = res.within()
    e = res.edges[: m.sum() + 1]
    w = res.solid_angle[m]
    ref = res.radiance[m]

    def l1(x: np.ndarray) -> float:
        p, s = math.exp(x[0]), math.exp(x[1])
        if not (0.02 < p < 20 and 1e-7 < s < 50):
            return 10.0
        A = apsf.GGDParams(p, s).A
        return _safe_l1(ggd_shape(p, A), e, ref, w)

    best = None
    for p0 in (0.2, 0.35, 0.6, 1.0):
        for s0 in (0.05, 0.2, 1.0):
            r = optimize.minimize(l1, [math.log(p0), math.log(s0)], method="Nelder-Mead",
                                  options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 600})
            if best is None or r.fun < best.fun:
                best = r
    return math.exp(best.x[0]), math.exp(best.x[1]), float(best.fun)


METHOD = {"name": "forward"}


def run_point(args: tuple[float, float, int, int, str]) -> dict:
    T, q, photons, seed, method = args
    t0 = time.time()
    res = apsf.monte_carlo(T, q, photons=photons, seed=seed, method=method)
    p, s, l1 = fit_ggd(res)
    fr = [res.fraction_within(math.radians(c)) for c in CONES_DEG]
    out = {"T": T, "q": q, "photons": photons, "seed": seed, "p": p, "sigma": s, "l1_fit": l1,
           "fraction": [f for f, _ in fr], "fraction_error": [e for _, e in fr],
           "seconds": time.time() - t0, "result": res.to_dict()}
    print(f"T={T:.3f} q={q:.3f} p={p:.3f} sigma={s:.4f} L1={l1:.4f} "
          f"sf40={fr[4][0]:.3f} {out['seconds']:.0f}s", flush=True)
    return out


REFERENCE = {"T": 2.0, "q": 0.85, "photons": 400_000, "seed": 1,
             "edges_deg": [0, 2, 5, 10, 20, 40, 90, 180]}


def write_reference() -> None:
    """The stored "larger run" the unit test compares a quick oracle run with."""
    ref = REFERENCE
    t0 = time.time()
    res = apsf.monte_carlo(ref["T"], ref["q"], photons=ref["photons"], seed=ref["seed"],
                           bins=np.radians(ref["edges_deg"]))
    d = res.to_dict()
    d.update(veil_version=veil.__version__, seconds=time.time() - t0,
             date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"))
    path = ROOT / "tests" / "data" / "mc_reference.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(d, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {path} ({d['seconds']:.0f}s)")


def _design(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    x, y = np.log(T), (q - 0.825) / 0.125
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


def smooth_refit(grid: list[dict]) -> np.ndarray:
    """Joint fit of log p and log σ as quadratics in (log T, q) minimizing the summed L1.

    The per-node fits are noisy (the oracle's heavy-tailed noise, and p/σ are nearly
    degenerate where the 40° profile is flat), so the table stores this smooth surface.
    """
    res = [apsf.MonteCarloResult(**{k: (np.asarray(v) if isinstance(v, list) else v)
                                    for k, v in r["result"].items()}) for r in grid]
    T = np.array([r.T for r in res])
    q = np.array([r.q for r in res])
    X = _design(T, q)
    data = []
    for r in res:
        m = r.within()
        data.append((r.edges[: m.sum() + 1], r.solid_angle[m], r.radiance[m]))

    def total(c: np.ndarray) -> float:
        lp, ls = X @ c[:6], X @ c[6:]
        out = 0.0
        for (e, w, ref), a, b in zip(data, lp, ls):
            p, s = math.exp(np.clip(a, -4, 3)), math.exp(np.clip(b, -8, 4))
            A = apsf.GGDParams(p, s).A
            out += _safe_l1(ggd_shape(p, A), e, ref, w)
        return out

    # start: least squares on the free fits (σ clipped where it ran to its bound)
    lp0 = np.log([g["p"] for g in grid])
    ls0 = np.log(np.clip([g["sigma"] for g in grid], 1e-3, 5.0))
    c0 = np.concatenate([np.linalg.lstsq(X, lp0, rcond=None)[0],
                         np.linalg.lstsq(X, ls0, rcond=None)[0]])
    best = optimize.minimize(total, c0, method="Powell",
                             options={"maxiter": 20_000, "xtol": 1e-4, "ftol": 1e-7})
    print(f"smooth refit: summed L1 {total(c0):.3f} -> {best.fun:.3f}", flush=True)
    return best.x


def write_table(grid: list[dict], hold: list[dict], Tg: list[float], qg: list[float],
                photons: int, seed: int, provisional: bool, seconds: float,
                smooth: bool) -> None:
    """Write the package table (and the raw runs for the report)."""
    def table(key: str):
        return [[grid[i * len(qg) + j][key] for j in range(len(qg))] for i in range(len(Tg))]

    frac = [[grid[i * len(qg) + j]["fraction"] for j in range(len(qg))] for i in range(len(Tg))]
    p_tab, s_tab = table("p"), table("sigma")
    method = "free fit per node: minimize normalized L1 within 40 deg, Nelder-Mead"
    coef = None
    if smooth:
        coef = smooth_refit(grid)
        TT, QQ = np.meshgrid(np.asarray(Tg), np.asarray(qg), indexing="ij")
        X = _design(TT, QQ)
        p_tab = np.exp(X @ coef[:6]).tolist()
        s_tab = np.exp(X @ coef[6:]).tolist()
        method = ("smooth surface: log p and log sigma quadratic in (log T, (q - 0.825)/0.125) "
                  "(terms 1, x, y, x^2, xy, y^2), minimizing the L1 summed over the grid "
                  "(Powell); p_free/sigma_free/l1_free are the per-node fits")
    data = {
        "description": "Generalized-Gaussian fits (radial, in angle) to the photon Monte Carlo "
                       "oracle veil.apsf.monte_carlo; p and sigma (radians) per (T, q); "
                       "scattered fraction within each cone relative to the clear-air "
                       "irradiance 1/(4 pi d^2). Interpolated bicubically in (log T, q).",
        "provisional": provisional,
        "veil_version": veil.__version__,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "photons": photons, "seed": seed, "fit": method,
        "oracle": f"veil.apsf.monte_carlo(method={METHOD['name']!r})",
        "smooth_coefficients": None if coef is None else {"log_p": coef[:6].tolist(),
                                                          "log_sigma": coef[6:].tolist()},
        "T": Tg, "q": qg, "p": p_tab, "sigma": s_tab,
        "p_free": table("p"), "sigma_free": table("sigma"), "l1_free": table("l1_fit"),
        "cone_deg": CONES_DEG, "fraction": frac,
        "seconds_total": seconds,
    }
    path = Path(apsf.CALIBRATION_FILE)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    out = ROOT / "benchmarks" / "out"
    out.mkdir(exist_ok=True)
    (out / "apsf_runs.json").write_text(json.dumps({"grid": grid, "holdout": hold,
                                                    "calibration": data}) + "\n")
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="provisional 3x3 grid, few photons")
    ap.add_argument("--photons", type=int, default=None)
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--method", choices=["forward", "backward"], default="forward",
                    help="oracle estimator (monte_carlo(method=...))")
    ap.add_argument("--reference", action="store_true",
                    help="only write tests/data/mc_reference.json")
    ap.add_argument("--refit", action="store_true",
                    help="only redo the smooth fit from benchmarks/out/apsf_runs.json")
    ns = ap.parse_args(argv)
    if ns.reference:
        write_reference()
        return 0
    if ns.refit:
        runs = json.loads((ROOT / "benchmarks" / "out" / "apsf_runs.json").read_text())
        write_table(runs["grid"], runs["holdout"], runs["calibration"]["T"],
                    runs["calibration"]["q"], runs["calibration"]["photons"],
                    runs["calibration"]["seed"], runs["calibration"]["provisional"],
                    runs["calibration"].get("seconds_total", 0.0), smooth=True)
        return 0
    if ns.quick:
        Tg = [1.0, 2.8, 8.0]
        qg = [0.7, 0.85, 0.95]
        photons = ns.photons or 20_000
        holdout: list[tuple[float, float]] = []
    else:
        Tg = [float(round(v, 4)) for v in np.geomspace(1.0, 8.0, 6)]
        qg = [0.7, 0.75, 0.8, 0.85, 0.9, 0.95]
        photons = ns.photons or 150_000
        holdout = HOLDOUT
    jobs = [(T, q, photons, ns.seed + 1000 * i + j, ns.method) for i, T in enumerate(Tg)
            for j, q in enumerate(qg)]
    jobs += [(T, q, photons, ns.seed + 99_000 + i, ns.method)
             for i, (T, q) in enumerate(holdout)]
    METHOD["name"] = ns.method
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=ns.workers) as ex:
        runs = list(ex.map(run_point, jobs))
    grid = runs[: len(Tg) * len(qg)]
    hold = runs[len(Tg) * len(qg):]
    write_table(grid, hold, Tg, qg, photons, ns.seed, bool(ns.quick), time.time() - t0,
                smooth=not ns.quick)
    print(f"done ({time.time() - t0:.0f}s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
