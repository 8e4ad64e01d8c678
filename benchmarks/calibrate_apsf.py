"""Calibrate the APSF against the photon Monte Carlo oracle (SPEC §4).

Two steps, both resumable:

``run``
    Runs :func:`veil.apsf.monte_carlo` over the (T, q) grid and the hold-out points, in
    passes: a first run per point, then further runs (new seeds) for the points whose noise
    floor is still above ``--floor`` until ``--deadline``. Every finished run is appended to
    ``benchmarks/out/apsf_mc_runs.jsonl`` at once, so a killed job loses at most the runs in
    flight. The once-scattered light is left out of the tallies (``skip_single=True``) and
    added exactly from :func:`veil.apsf.single_scattering` (a control variate). Estimator:
    ``backward`` for thin, weakly forward media (T < 0.5 and q ≤ 0.6), ``forward`` with the
    diffusion tail elsewhere (lower noise; see ``docs/apsf.md``).
``fit``
    Merges the runs of each point, fits the calibrated model (single scattering, exact, plus a
    generalized Gaussian for the multiply scattered light with share ``f``) to each grid node,
    smooths the node values over the grid, and writes ``src/veil/_resources/
    apsf_calibration.json``, ``benchmarks/out/apsf_runs.json`` (for ``apsf_report.py``) and
    the compact hold-out profiles ``tests/data/apsf_holdout.json``.

Usage::

    nice -n 10 python benchmarks/calibrate_apsf.py run --deadline 02:05   # UTC, background
    python benchmarks/calibrate_apsf.py fit
    python benchmarks/calibrate_apsf.py reference      # tests/data/mc_reference.json
    python benchmarks/calibrate_apsf.py single         # the single-scattering shape table

``single`` tabulates the exact single-scattering shape over the calibrated box (written to
``src/veil/_resources/apsf_single_scattering.npz``; see ``veil.apsf._single``), about half a
minute; run it after ``fit`` whenever the calibrated box changes.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

import veil
from veil import apsf

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
RUNS = OUT / "apsf_mc_runs.jsonl"

T_GRID = [0.02, 0.05, 0.12, 0.3, 0.6, 1.0, 1.7, 2.8, 4.5, 7.5, 12.0, 20.0]
Q_GRID = [0.02, 0.25, 0.5, 0.7, 0.8, 0.87, 0.92, 0.95, 0.98]
HOLDOUT = [(0.03, 0.6), (0.08, 0.96), (0.2, 0.35), (0.45, 0.83), (0.8, 0.65), (1.3, 0.965),
           (1.8, 0.95), (3.5, 0.1), (5.5, 0.9), (9.0, 0.45), (14.0, 0.97), (17.0, 0.3)]
SEED = 20261218
HOLDOUT_SEED = 777_000


def method_for(T: float, q: float) -> str:
    return "backward" if (T < 0.5 and q <= 0.6) else "forward"


def cost_per_photon(T: float, q: float) -> float:
    """Rough idle-core seconds per photon (mean path length times the cost of a step)."""
    if method_for(T, q) == "forward":
        K = T + 36.0
        return 0.45e-6 * K * (1.0 + K * (1.0 - q) / 2.0)
    K = T + 4.0 * max(3.0, 1.0 / (1.0 - q))
    return 1.2e-6 * K * (1.0 + K * (1.0 - q) / 2.0)


def point_id(T: float, q: float) -> str:
    return f"{T:.6g}_{q:.6g}"


def run_one(job: tuple[float, float, int, int, str]) -> dict[str, Any]:
    T, q, photons, seed, kind = job
    method = method_for(T, q)
    t0 = time.time()
    res = apsf.monte_carlo(T, q, photons=photons, seed=seed, method=method,
                           forward_tail=method == "forward", skip_single=True)
    d = res.to_dict()
    d.update(kind=kind, method=method, seconds=time.time() - t0, skip_single=True,
             forward_tail=method == "forward")
    return d


def load_runs() -> list[dict[str, Any]]:
    if not RUNS.exists():
        return []
    out = []
    for line in RUNS.read_text().splitlines():
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:   # a line cut by a kill
                continue
    return out


def merge(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Photon-weighted mean of independent runs of one point (same bins)."""
    n = np.array([r["photons"] for r in runs], float)
    w = n / n.sum()
    rad = sum(wi * np.asarray(r["radiance"]) for wi, r in zip(w, runs))
    err = np.sqrt(sum((wi * np.asarray(r["radiance_error"])) ** 2 for wi, r in zip(w, runs)))
    un = float(sum(wi * r["unscattered_fraction"] for wi, r in zip(w, runs)))
    base = dict(runs[0])
    base.update(photons=int(n.sum()), radiance=rad.tolist(), radiance_error=err.tolist(),
                unscattered_fraction=un, seeds=[r["seed"] for r in runs],
                seconds=float(sum(r["seconds"] for r in runs)))
    return base


def total_profile(run: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(edges, total radiance = exact single scattering + MC rest, its error, solid angle)."""
    edges = np.asarray(run["edges"])
    ss = apsf.bin_average(lambda t: apsf.single_scattering(t, run["T"], run["q"]), edges)
    return (edges, np.asarray(run["radiance"]) + ss, np.asarray(run["radiance_error"]),
            np.asarray(run["solid_angle"]))


def noise_floor(run: dict[str, Any]) -> float:
    edges, rad, err, omega = total_profile(run)
    m = edges[1:] <= apsf.GLOW_CONE * (1 + 1e-12)
    E = float(np.sum(rad[m] * omega[m]))
    return float(np.sum(err[m] * omega[m]) * math.sqrt(2 / math.pi) / E)


def points() -> list[tuple[float, float, str]]:
    return ([(T, q, "grid") for T in T_GRID for q in Q_GRID]
            + [(T, q, "holdout") for T, q in HOLDOUT])


def cmd_run(ns: argparse.Namespace) -> int:
    OUT.mkdir(exist_ok=True)
    deadline = None
    if ns.deadline:
        hh, mm = (int(v) for v in ns.deadline.split(":"))
        now = _dt.datetime.now(_dt.UTC)
        deadline = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
        if deadline < now:
            deadline += _dt.timedelta(days=1)
    pts = points()
    done: dict[str, list[dict[str, Any]]] = {}
    for r in load_runs():
        done.setdefault(point_id(r["T"], r["q"]), []).append(r)

    def next_jobs() -> list[tuple[float, float, int, int, str]]:
        jobs = []
        for i, (T, q, kind) in enumerate(pts):
            have = done.get(point_id(T, q), [])
            base = SEED if kind == "grid" else HOLDOUT_SEED
            seed = base + 1000 * i + 100_000 * len(have)
            c = cost_per_photon(T, q)
            if not have:
                photons = int(min(max(ns.first_seconds / c, 4000), 60_000))
                jobs.append((ns.first_seconds, (T, q, photons, seed, kind)))
                continue
            fl = noise_floor(merge(have))
            if fl > ns.floor and sum(r["photons"] for r in have) < ns.max_photons:
                n_have = sum(r["photons"] for r in have)
                # photons for the floor to reach the target (floor ~ 1/sqrt(N)), capped
                need = n_have * ((fl / ns.floor) ** 2 - 1.0)
                photons = int(min(max(need, 4000), n_have * 3, ns.step_seconds / c))
                jobs.append((fl / ns.floor, (T, q, max(photons, 4000), seed, kind)))
        # first runs in grid order, then the worst floors first
        jobs.sort(key=lambda j: -j[0])
        return [j for _, j in jobs]

    with ProcessPoolExecutor(max_workers=ns.workers) as ex:
        while True:
            queue = next_jobs()
            if not queue:
                print("all points at the target floor", flush=True)
                break
            running = {}
            for job in queue:
                if deadline and _dt.datetime.now(_dt.UTC) > deadline:
                    break
                while len(running) >= ns.workers:
                    fin, _ = wait(running, return_when=FIRST_COMPLETED)
                    for f in fin:
                        _record(f.result(), done)
                        running.pop(f)
                running[ex.submit(run_one, job)] = job
            for f in running:
                _record(f.result(), done)
            if deadline and _dt.datetime.now(_dt.UTC) > deadline:
                print("deadline reached", flush=True)
                break
    return 0


def _record(d: dict[str, Any], done: dict[str, list[dict[str, Any]]]) -> None:
    with RUNS.open("a") as fh:
        fh.write(json.dumps(d) + "\n")
    runs = done.setdefault(point_id(d["T"], d["q"]), [])
    runs.append(d)
    print(f"{d['kind']:7s} T={d['T']:.3g} q={d['q']:.3g} {d['method']:8s} "
          f"{d['photons']:7d} ph {d['seconds']:5.1f}s floor {noise_floor(merge(runs)):.4f} "
          f"({len(runs)} runs)", flush=True)


REFERENCE = {"T": 2.0, "q": 0.85, "photons": 400_000, "seed": 1,
             "edges_deg": [0, 2, 5, 10, 20, 40, 90, 180]}


def cmd_reference(_: argparse.Namespace) -> int:
    """The stored "larger run" the unit test compares a quick oracle run with."""
    ref = REFERENCE
    t0 = time.time()
    res = apsf.monte_carlo(ref["T"], ref["q"], photons=ref["photons"], seed=ref["seed"],
                           bins=np.radians(ref["edges_deg"]))
    d = res.to_dict()
    d.update(veil_version=veil.__version__, seconds=time.time() - t0,
             date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"))
    path = ROOT / "tests" / "data" / "mc_reference.json"
    path.write_text(json.dumps(d, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {path} ({d['seconds']:.0f}s)")
    return 0


def cmd_single(_: argparse.Namespace) -> int:
    """The single-scattering shape table over the calibrated box (``veil.apsf._single``)."""
    from veil.apsf import _single

    t0 = time.time()
    (t_lo, t_hi), (q_lo, q_hi) = apsf.calibrated_range()
    arrays = _single.build_table((t_lo, t_hi), (q_lo, q_hi))
    np.savez_compressed(_single.SINGLE_FILE, **arrays)
    print(f"wrote {_single.SINGLE_FILE} ({time.time() - t0:.0f}s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="Monte Carlo runs (resumable)")
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--deadline", default=None, help="UTC HH:MM after which no run starts")
    r.add_argument("--floor", type=float, default=0.012, help="target noise floor (L1)")
    r.add_argument("--first-seconds", type=float, default=4.0,
                   help="idle-core seconds of a point's first run")
    r.add_argument("--step-seconds", type=float, default=12.0,
                   help="idle-core seconds of a further run at most")
    r.add_argument("--max-photons", type=int, default=2_000_000)
    fp = sub.add_parser("fit", help="fit and write the table")
    fp.add_argument("--runs", default=None, help="runs file (default: the checkpoint)")
    fp.add_argument("--workers", type=int, default=2)
    fp.add_argument("--lam", type=float, nargs=5,
                    default=[0.003, 0.001, 0.001, 0.0003, 0.0003],
                    help="roughness weights of log p, log sigma, log ratio, logit f, logit w")
    ev = sub.add_parser("evaluate", help="L1 of the shipped table; tests/data/apsf_holdout.json")
    ev.add_argument("--runs", default=None)
    sub.add_parser("reference", help="write tests/data/mc_reference.json")
    sub.add_parser("single", help="write the single-scattering shape table")
    ns = ap.parse_args(argv)
    if ns.cmd == "single":
        return cmd_single(ns)
    if ns.cmd == "run":
        return cmd_run(ns)
    if ns.cmd == "reference":
        return cmd_reference(ns)
    if ns.cmd == "evaluate":
        return cmd_evaluate(ns)
    return cmd_fit(ns)


CONES_DEG = [5, 10, 20, 30, 40, 60, 90, 120, 180]


class Node:
    """One point's merged runs, ready for fitting: bins within 40° and the exact parts."""

    def __init__(self, run: dict[str, Any]):
        self.run = run
        self.T, self.q = float(run["T"]), float(run["q"])
        edges, rad, err, omega = total_profile(run)
        m = edges[1:] <= apsf.GLOW_CONE * (1 + 1e-12)
        self.edges_all, self.rad_all, self.omega_all = edges, rad, omega
        self.edges = edges[: m.sum() + 1]
        self.w = omega[m]
        self.ref = rad[m]
        self.err = err[m]
        ss = apsf.bin_average(lambda t: apsf.single_scattering(t, self.T, self.q), self.edges)
        self.ss_unit = ss / float(np.sum(ss * self.w))
        self.ref_unit = self.ref / float(np.sum(self.ref * self.w))
        self.floor = float(np.sum(self.err * self.w) * math.sqrt(2 / math.pi)
                           / np.sum(self.ref * self.w))
        # Gauss–Legendre nodes of each bin, the quadrature of apsf.bin_average, precomputed:
        # bin energy = Σ_k g(t_k) · wts_k (2π sin t · weight · half-width).
        gx, gw = np.polynomial.legendre.leggauss(8)
        lo, hi = self.edges[:-1, None], self.edges[1:, None]
        self._t = 0.5 * (hi + lo) + 0.5 * (hi - lo) * gx
        self._wts = 2.0 * np.pi * np.sin(self._t) * gw * 0.5 * (hi - lo)

    def _ggd(self, p: float, sigma: float) -> np.ndarray:
        """Unit-energy bins of exp(−(θ/A)^p) within 40°."""
        A = apsf.GGDParams(p, sigma).A
        e = np.sum(np.exp(-((self._t / A) ** p)) * self._wts, axis=1)   # bin energies
        tot = float(np.sum(e))
        if not (tot > 0 and math.isfinite(tot)):
            return np.full(self.w.shape, 1.0 / float(np.sum(self.w)))
        return e / self.w / tot

    def model(self, x: np.ndarray) -> np.ndarray:
        """Unit-energy bins at x = (log p, log σ, log σ_wide/σ, logit f, logit w)."""
        p, sigma, ratio = math.exp(x[0]), math.exp(x[1]), math.exp(x[2])
        f, w = 1.0 / (1.0 + math.exp(-x[3])), 1.0 / (1.0 + math.exp(-x[4]))
        return ((1.0 - f) * self.ss_unit
                + f * ((1.0 - w) * self._ggd(p, sigma) + w * self._ggd(p, sigma * ratio)))

    def l1(self, x: np.ndarray, smooth: float = 0.0) -> float:
        d = self.model(x) - self.ref_unit
        if smooth:
            return float(np.sum(np.sqrt(d * d + smooth * smooth) * self.w))
        return float(np.sum(np.abs(d) * self.w))

    def fractions(self) -> list[float]:
        cum = np.concatenate([[0.0], np.cumsum(self.rad_all * self.omega_all)])
        return [float(np.interp(math.radians(c), self.edges_all, cum)) for c in CONES_DEG]


# log p, log σ, log σ_wide/σ, logit f, logit w
BOUNDS = [(-3.0, 1.5), (-8.0, 5.0), (0.0, 8.0), (-12.0, 12.0), (-12.0, 12.0)]
NPAR = len(BOUNDS)


def free_fit(node: Node, extra: list[np.ndarray] | None = None) -> tuple[np.ndarray, float]:
    """Best (log p, log σ, logit f) for one node: Nelder–Mead from a few starts."""
    from scipy import optimize

    def obj(x: np.ndarray) -> float:
        if any(not lo <= v <= hi for v, (lo, hi) in zip(x, BOUNDS)):
            return 10.0
        return node.l1(x)

    starts = [np.array([math.log(p0), math.log(s0), math.log(r0), f0, w0])
              for p0, s0, r0, f0, w0 in ((0.3, 0.02, 15, 0.0, -1.0), (0.4, 0.05, 20, 1.0, 0.0),
                                         (0.6, 0.01, 10, 0.0, 0.0), (0.3, 0.3, 10, 2.0, -2.0),
                                         (0.5, 3.0, 3, 3.0, -3.0), (1.0, 0.1, 30, -2.0, -1.0))]
    starts += list(extra or [])
    best = None
    for x0 in starts:
        r = optimize.minimize(obj, x0, method="Nelder-Mead",
                              options={"xatol": 1e-3, "fatol": 1e-5, "maxiter": 800})
        if best is None or r.fun < best.fun:
            best = r
    assert best is not None
    r = optimize.minimize(obj, best.x, method="Nelder-Mead",
                          options={"xatol": 1e-4, "fatol": 1e-7, "maxiter": 3000})
    return r.x, float(r.fun)


def second_diff(X: np.ndarray) -> tuple[float, np.ndarray]:
    """Sum of squared second differences along both grid axes, and its gradient."""
    val = 0.0
    grad = np.zeros_like(X)
    for ax in (0, 1):
        if X.shape[ax] < 3:
            continue
        a = np.moveaxis(X, ax, 0)
        d = a[2:] - 2 * a[1:-1] + a[:-2]
        val += float(np.sum(d * d))
        g = np.zeros_like(a)
        g[2:] += 2 * d
        g[1:-1] -= 4 * d
        g[:-2] += 2 * d
        grad += np.moveaxis(g, 0, ax)
    return val, grad


def smooth_fit(nodes: list[list[Node]], X0: np.ndarray, lam: np.ndarray,
               eps: float = 1e-4) -> np.ndarray:
    """Node values minimizing Σ L1 + Σ_k lam_k · roughness_k (L-BFGS-B, smoothed |·|)."""
    from scipy import optimize

    nT, nq = len(nodes), len(nodes[0])
    h = 1e-5

    def fun(v: np.ndarray) -> tuple[float, np.ndarray]:
        X = v.reshape(nT, nq, NPAR)
        tot = 0.0
        grad = np.zeros_like(X)
        for i in range(nT):
            for j in range(nq):
                x = X[i, j]
                f0 = nodes[i][j].l1(x, eps)
                tot += f0
                for k in range(NPAR):
                    xp = x.copy()
                    xp[k] += h
                    grad[i, j, k] = (nodes[i][j].l1(xp, eps) - f0) / h
        for k in range(NPAR):
            r, g = second_diff(X[:, :, k])
            tot += lam[k] * r
            grad[:, :, k] += lam[k] * g
        return tot, grad.ravel()

    bounds = [b for _ in range(nT * nq) for b in BOUNDS]
    res = optimize.minimize(fun, X0.ravel(), jac=True, method="L-BFGS-B", bounds=bounds,
                            options={"maxiter": 300})
    print(f"smooth fit: {res.nit} iterations, objective {res.fun:.4f} ({res.message})",
          flush=True)
    return res.x.reshape(nT, nq, NPAR)


def cmd_fit(ns: argparse.Namespace) -> int:
    runs = load_runs() if ns.runs is None else _read_jsonl(Path(ns.runs))
    by: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by.setdefault(point_id(r["T"], r["q"]), []).append(r)
    missing = [(T, q) for T in T_GRID for q in Q_GRID if point_id(T, q) not in by]
    if missing:
        print(f"missing grid points: {missing}")
        return 1
    t0 = time.time()
    nodes = [[Node(merge(by[point_id(T, q)])) for q in Q_GRID] for T in T_GRID]
    X0 = np.zeros((len(T_GRID), len(Q_GRID), NPAR))
    L_free = np.zeros(X0.shape[:2])
    with ProcessPoolExecutor(max_workers=ns.workers) as ex:
        fits = {(i, j): ex.submit(free_fit, nd) for i, row in enumerate(nodes)
                for j, nd in enumerate(row)}
        for (i, j), fut in fits.items():
            X0[i, j], L_free[i, j] = fut.result()
            nd = nodes[i][j]
            print(f"free T={nd.T:.3g} q={nd.q:.3g} x={np.round(X0[i, j], 3)} "
                  f"L1={L_free[i, j]:.4f} floor={nd.floor:.4f}", flush=True)
    np.save(OUT / "apsf_free_fits.npy", X0)
    lam = np.array(ns.lam)
    X = smooth_fit(nodes, X0, lam)
    L_s = np.array([[nodes[i][j].l1(X[i, j]) for j in range(len(Q_GRID))]
                    for i in range(len(T_GRID))])
    print(f"L1 free: median {np.median(L_free):.4f} max {L_free.max():.4f}; smooth: median "
          f"{np.median(L_s):.4f} max {L_s.max():.4f} ({time.time() - t0:.0f}s)", flush=True)
    write_table(nodes, X, X0, L_s, L_free, lam, by)
    return 0


def _sig(v: float, n: int = 6) -> float:
    return float(f"{v:.{n}g}")


def evaluate_node(nd: Node, kind: str) -> dict[str, Any]:
    """L1 within 40° of the shipped model and the references against one merged point."""
    T, q = nd.T, nd.q

    def l1_of(fun: Any) -> float | None:
        try:
            return apsf.profile_l1(apsf.bin_average(fun, nd.edges), nd.ref, nd.w)
        except veil.VeilError:
            return None

    th = apsf.thesis_params(T, q)
    out: dict[str, Any] = {
        "kind": kind, "T": T, "q": q, "photons": nd.run["photons"],
        "method": nd.run["method"], "seeds": nd.run["seeds"], "noise_floor": nd.floor,
        "l1_calibrated": l1_of(lambda t: apsf.calibrated_apsf(t, T, q)),
        "l1_single": l1_of(lambda t: apsf.single_scattering(t, T, q)),
        "l1_thesis": l1_of(lambda t: np.exp(-((t / th.A) ** th.p))),
        "l1_nn": l1_of(lambda t: apsf.nn_apsf(t, T, q)) if T > 1 else None,
        "fraction_40_oracle": float(np.sum(nd.ref * nd.w)),
        "fraction_40_error": float(np.sqrt(np.sum((nd.err * nd.w) ** 2))),
        "fraction_40_model": apsf.scattered_fraction(T, q),
    }
    cum = np.concatenate([[0.0], np.cumsum(nd.ref * nd.w)])
    out["half_oracle_deg"] = math.degrees(float(np.interp(0.5 * cum[-1], cum, nd.edges)))
    out["half_calibrated_deg"] = math.degrees(
        apsf.half_energy_angle(lambda t: apsf.calibrated_apsf(t, T, q)))
    if T > 1:
        out["half_nn_deg"] = math.degrees(apsf.half_energy_angle(lambda t: apsf.nn_apsf(t, T, q)))
    return out


def cmd_evaluate(ns: argparse.Namespace) -> int:
    """L1 of the shipped table at every point; the compact hold-out file for the tests."""
    runs = load_runs() if ns.runs is None else _read_jsonl(Path(ns.runs))
    by: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by.setdefault(point_id(r["T"], r["q"]), []).append(r)
    tab = apsf.calibration_table()
    rows = []
    hold = []
    for T, q, kind in points():
        key = point_id(T, q)
        if key not in by:
            continue
        nd = Node(merge(by[key]))
        row = evaluate_node(nd, kind)
        if kind == "grid":
            i, j = T_GRID.index(T), Q_GRID.index(q)
            row["l1_free"] = tab["l1_free"][i][j]
        else:
            row["l1_free"] = free_fit(nd)[1]
            hold.append({
                "T": T, "q": q, "photons": nd.run["photons"], "seeds": nd.run["seeds"],
                "method": nd.run["method"],
                "edges_deg": [_sig(math.degrees(e), 8) for e in nd.edges],
                "radiance": [_sig(v) for v in nd.ref],
                "radiance_error": [_sig(v, 3) for v in nd.err],
                "noise_floor": round(nd.floor, 5),
                "fraction_40": _sig(row["fraction_40_oracle"]),
                "fraction_40_error": _sig(row["fraction_40_error"], 3),
                "l1_calibrated": round(row["l1_calibrated"], 5),
            })
        rows.append(row)
        print(f"{kind:7s} T={T:.3g} q={q:.3g} L1 calibrated {row['l1_calibrated']:.4f} "
              f"free {row['l1_free']:.4f} floor {row['noise_floor']:.4f} single "
              f"{row['l1_single']:.4f}", flush=True)
    (OUT / "apsf_eval.json").write_text(json.dumps({"rows": rows, "table": tab}) + "\n")
    ref = {"description": "Monte Carlo profiles at hold-out points (not used for fitting; "
                          "seeds differ from the grid's): total scattered radiance per bin "
                          "within 40 deg = veil.apsf.single_scattering (exact) + "
                          "monte_carlo(skip_single=True), relative to the clear-air "
                          "irradiance; written by benchmarks/calibrate_apsf.py evaluate",
           "veil_version": veil.__version__,
           "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "points": hold}
    path = ROOT / "tests" / "data" / "apsf_holdout.json"
    path.write_text(json.dumps(ref) + "\n", encoding="utf-8")
    print(f"wrote {path} and {OUT / 'apsf_eval.json'}")
    return 0


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def write_table(nodes: list[list[Node]], X: np.ndarray, X0: np.ndarray, L_s: np.ndarray,
                L_free: np.ndarray, lam: np.ndarray, by: dict[str, list[dict[str, Any]]]
                ) -> None:
    def grid(fun: Any) -> list[list[Any]]:
        return [[fun(i, j) for j in range(len(Q_GRID))] for i in range(len(T_GRID))]

    def sig(x: float) -> float:
        return 1.0 / (1.0 + math.exp(-x))

    data = {
        "description": "Calibrated APSF: exact single scattering plus two radial generalized "
                       "Gaussians in angle (shape p, widths sigma <= sigma_wide in radians, "
                       "the wide one with share w) carrying the share f of the glow energy "
                       "within 40 deg that is multiply scattered, fitted to the "
                       "photon Monte Carlo oracle veil.apsf.monte_carlo; scattered fraction "
                       "within each cone (cone_deg) relative to the clear-air irradiance "
                       "1/(4 pi d^2). Interpolated bicubically in (log T, q): log p, "
                       "log sigma, log(sigma_wide/sigma), logit f, logit w, log fraction.",
        "format": 2,
        "veil_version": veil.__version__,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "oracle": "veil.apsf.monte_carlo(skip_single=True) + veil.apsf.single_scattering; "
                  "method 'backward' for T < 0.5 and q <= 0.6, else 'forward' with "
                  "forward_tail=True",
        "fit": "per node: free fit of (log p, log sigma, log sigma_wide/sigma, logit f, logit w) "
               "minimizing the normalized L1 "
               "within 40 deg (Nelder-Mead; free_fit, l1_free); table: the node values "
               "minimizing the summed L1 plus lambda times the squared second differences "
               "over the grid (L-BFGS-B), lambda = " + json.dumps(lam.tolist()),
        "T": T_GRID, "q": Q_GRID,
        "f": grid(lambda i, j: sig(X[i, j, 3])),
        "w": grid(lambda i, j: sig(X[i, j, 4])),
        "p": grid(lambda i, j: math.exp(X[i, j, 0])),
        "sigma": grid(lambda i, j: math.exp(X[i, j, 1])),
        "sigma_wide": grid(lambda i, j: math.exp(X[i, j, 1] + X[i, j, 2])),
        "cone_deg": CONES_DEG,
        "fraction": grid(lambda i, j: nodes[i][j].fractions()),
        "l1": grid(lambda i, j: round(float(L_s[i, j]), 5)),
        "noise_floor": grid(lambda i, j: round(nodes[i][j].floor, 5)),
        "l1_free": grid(lambda i, j: round(float(L_free[i, j]), 5)),
        "free_fit": grid(lambda i, j: [round(float(v), 5) for v in X0[i, j]]),
        "photons": grid(lambda i, j: nodes[i][j].run["photons"]),
        "seeds": grid(lambda i, j: nodes[i][j].run["seeds"]),
        "method": grid(lambda i, j: nodes[i][j].run["method"]),
        "seconds_total": float(sum(r["seconds"] for rs in by.values() for r in rs)),
    }
    path = Path(apsf.CALIBRATION_FILE)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
