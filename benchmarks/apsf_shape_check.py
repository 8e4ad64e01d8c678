"""Why does the calibrated GGD miss L1 ≤ 0.04 at q ≥ 0.9? Checks behind docs/apsf.md (SPEC §4).

Three questions, each measured:

1. *Noise or shape?* At the worst grid points the oracle is rerun with 10× the photons (forward
   estimator) and with the independent backward estimator; a GGD is fitted to each run. If the
   misses were noise, the best-GGD L1 would fall with the noise floor.
2. *Bin averaging near the cusp.* The fit compares bin averages of the model (8-node
   Gauss–Legendre per bin, :func:`veil.apsf.bin_average`) with the oracle's bin tallies; here
   the quadrature is checked against adaptive quadrature for the fitted GGD at every grid point.
3. *Could another shape do it?* A two-component mixture of generalized Gaussians (shared p,
   free widths and weight: four parameters) fitted per point to the stored calibration runs —
   evidence about the shape, not a shipped model.

Writes ``benchmarks/out/apsf_shape.json`` (read by ``apsf_report.py``). About 4 min on 2 cores.

Usage::

    python benchmarks/apsf_shape_check.py
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import integrate, optimize, special

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_apsf import fit_ggd, ggd_shape
from veil import VeilError, apsf

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
POINTS = [(1.0, 0.95), (2.2974, 0.95)]
RUNS = [("forward", 150_000, 11), ("forward", 1_500_000, 12), ("backward", 300_000, 13)]


def result_from(d: dict) -> apsf.MonteCarloResult:
    kw = dict(d)
    for k in ("edges", "radiance", "radiance_error", "solid_angle"):
        kw[k] = np.asarray(kw[k])
    return apsf.MonteCarloResult(**kw)


def noise_floor(r: apsf.MonteCarloResult) -> float:
    m = r.within()
    w = r.solid_angle[m]
    return float(np.sum(r.radiance_error[m] * w) * math.sqrt(2 / math.pi)
                 / np.sum(r.radiance[m] * w))


def noise_check() -> list[dict]:
    rows = []
    for T, q in POINTS:
        runs = {}
        for method, n, seed in RUNS:
            t0 = time.time()
            r = apsf.monte_carlo(T, q, photons=n, seed=seed, method=method)
            p, s, l1 = fit_ggd(r)
            runs[(method, n)] = r
            rows.append({"T": T, "q": q, "method": method, "photons": n, "seed": seed, "p": p,
                         "sigma": s, "l1_best_ggd": l1, "floor": noise_floor(r),
                         "seconds": time.time() - t0})
            print(f"T={T} q={q} {method} {n} best GGD L1 {l1:.4f} floor "
                  f"{rows[-1]['floor']:.4f}", flush=True)
        big = runs[("forward", 1_500_000)]
        m = big.within()
        for key, name in ((("forward", 150_000), "forward 150k"),
                          (("backward", 300_000), "backward 300k")):
            r = runs[key]
            rows.append({"T": T, "q": q, "compare": f"{name} vs forward 1.5M",
                         "l1_between": apsf.profile_l1(r.radiance[m], big.radiance[m],
                                                       big.solid_angle[m]),
                         "floor_pair": math.hypot(noise_floor(r), noise_floor(big))})
    return rows


def quadrature_check(grid: list[dict]) -> float:
    """Largest relative error of bin_average against adaptive quadrature (fitted GGDs)."""
    worst = 0.0
    for g in grid:
        r = result_from(g["result"])
        e = r.edges[: r.within().sum() + 1]
        A = apsf.GGDParams(g["p"], g["sigma"]).A
        f = ggd_shape(g["p"], A)
        got = apsf.bin_average(f, e)
        ref = np.array([integrate.quad(lambda t, f=f: f(t) * np.sin(t), e[i], e[i + 1], limit=400,
                                       epsabs=0, epsrel=1e-11)[0]
                        / (math.cos(e[i]) - math.cos(e[i + 1])) for i in range(e.size - 1)])
        worst = max(worst, float(np.max(np.abs(got / ref - 1))))
    return worst


def mixture_fit(r: apsf.MonteCarloResult) -> tuple[float, list[float]]:
    """Best L1 of w·GGD(A1, p) + (1 − w)·GGD(A2, p) (each normalized on the plane)."""
    m = r.within()
    e = r.edges[: m.sum() + 1]
    w = r.solid_angle[m]
    ref = r.radiance[m]

    def prof(x):
        A1, A2, p = math.exp(x[0]), math.exp(x[1]), math.exp(x[2])
        wt = 1.0 / (1.0 + math.exp(-x[3]))
        lg = special.gammaln(2 / p) - math.log(p)
        n1, n2 = A1 * A1 * math.exp(lg), A2 * A2 * math.exp(lg)
        return lambda t: (wt * np.exp(-((t / A1) ** p)) / n1
                          + (1 - wt) * np.exp(-((t / A2) ** p)) / n2)

    def l1(x):
        if not (0.05 < math.exp(x[2]) < 10 and -8 < x[3] < 8 and -14 < x[0] < 2
                and -14 < x[1] < 2):
            return 10.0
        try:
            return apsf.profile_l1(apsf.bin_average(prof(x), e), ref, w)
        except VeilError:  # the profile underflowed to zero energy: worst possible
            return 2.0

    best = None
    for a1 in (1e-4, 1e-3, 1e-2):
        for lw in (-1.0, 1.0):
            for p0 in (0.4, 1.0):
                x0 = np.array([math.log(a1), math.log(30 * a1), math.log(p0), lw])
                sim = np.vstack([x0] + [x0 + 0.7 * np.eye(4)[i] for i in range(4)])
                res = optimize.minimize(l1, x0, method="Nelder-Mead",
                                        options={"initial_simplex": sim, "xatol": 1e-5,
                                                 "fatol": 1e-7, "maxiter": 4000})
                if best is None or res.fun < best.fun:
                    best = res
    x = best.x
    return float(best.fun), [math.exp(x[0]), math.exp(x[1]), math.exp(x[2]),
                             1.0 / (1.0 + math.exp(-x[3]))]


def main() -> int:
    runs = json.loads((OUT / "apsf_runs.json").read_text())
    t0 = time.time()
    out: dict = {"noise": noise_check()}
    out["quadrature_max_rel_error"] = quadrature_check(runs["grid"])
    print(f"bin_average max rel error {out['quadrature_max_rel_error']:.2e}", flush=True)
    mix = []
    for g in runs["grid"] + runs["holdout"]:
        l1, prm = mixture_fit(result_from(g["result"]))
        mix.append({"T": g["T"], "q": g["q"], "l1_ggd": g["l1_fit"], "l1_mixture": l1,
                    "A1": prm[0], "A2": prm[1], "p": prm[2], "w": prm[3]})
        print(f"T={g['T']:.2f} q={g['q']:.3f} GGD {g['l1_fit']:.3f} mixture {l1:.3f}",
              flush=True)
    out["mixture"] = mix
    out["n_grid"] = len(runs["grid"])
    out["seconds"] = time.time() - t0
    (OUT / "apsf_shape.json").write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {OUT / 'apsf_shape.json'} ({out['seconds']:.0f}s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
