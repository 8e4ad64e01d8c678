"""Write docs/apsf.md and docs/img/apsf_profiles.png from the calibration runs (SPEC §4).

Reads ``benchmarks/out/apsf_runs.json`` (written by ``calibrate_apsf.py``): for every grid point
and hold-out point, the normalized L1 distance to the oracle within 40° and the half-energy
angle, for the Narasimhan–Nayar series, the thesis rule and the calibrated GGD. The benchmark
table between the ``<!-- bench -->`` markers is kept (``bench_apsf.py`` fills it).

Usage::

    python benchmarks/apsf_report.py                  # reuses benchmarks/out/apsf_checks.json
    python benchmarks/apsf_report.py --rerun-checks   # re-measures the oracle checks
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

from veil import VeilError, apsf
from veil.apsf.oracle import _hg_scatter

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "apsf.md"
IMG = ROOT / "docs" / "img" / "apsf_profiles.png"
BENCH_START, BENCH_END = "<!-- bench:start -->", "<!-- bench:end -->"


def result_from(d: dict) -> apsf.MonteCarloResult:
    kw = dict(d)
    for k in ("edges", "radiance", "radiance_error", "solid_angle"):
        kw[k] = np.asarray(kw[k])
    return apsf.MonteCarloResult(**kw)


def ggd_fun(g: apsf.GGDParams):
    return lambda t: np.exp(-((t / g.A) ** g.p))


def evaluate(res: apsf.MonteCarloResult) -> dict:
    """L1 within 40° and half-energy angles of each model against one oracle run."""
    m = res.within()
    e = res.edges[: m.sum() + 1]
    w = res.solid_angle[m]
    ref = res.radiance[m]
    err = res.radiance_error[m]
    E = float(np.sum(ref * w))
    # Expected L1 of the statistical noise alone: E|N(0, err)| = err sqrt(2/π).
    floor = float(np.sum(err * w) * math.sqrt(2 / math.pi) / E)
    out = {"T": res.T, "q": res.q, "photons": res.photons, "noise_floor": floor,
           "half_oracle": math.degrees(res.half_energy_angle())}
    models = {"thesis": ggd_fun(apsf.thesis_params(res.T, res.q))}
    if res.T > 1:
        models["nn"] = lambda t: apsf.nn_apsf(t, res.T, res.q)
    try:
        models["calibrated"] = ggd_fun(apsf.calibrated_params(res.T, res.q))
    except VeilError:
        pass
    for name, fun in models.items():
        out[f"l1_{name}"] = apsf.profile_l1(apsf.bin_average(fun, e), ref, w)
        out[f"half_{name}"] = math.degrees(apsf.half_energy_angle(fun))
    return out


def _len_in_ball(px, py, pz, dx, dy, dz, s, R):
    # length of segment p + t d, t in [0, s], inside the ball |x| < R
    b = px * dx + py * dy + pz * dz
    c = px * px + py * py + pz * pz - R * R
    disc = b * b - c
    ok = disc > 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    t0 = np.clip(-b - sq, 0, s)
    t1 = np.clip(-b + sq, 0, s)
    return np.where(ok, t1 - t0, 0.0)


def forward_shell(T, q, photons, seed, edges, rel_width=0.05, kill=None, max_orders=3000):
    """Independent forward estimator for the reciprocity check (not the library's oracle).

    Photons leave the source isotropically and scatter (HG); by spherical symmetry the
    radiance at the observer equals the radiance averaged over the sphere of radius T, which a
    track-length tally in the shell T(1 ± rel_width) estimates, binned by the angle between the
    photon direction and the outward radius where the track crosses r = T. No next-event
    estimation, no diffusion tail (paths stop at r = kill, default T + 36).
    """
    rng = np.random.default_rng(seed)
    R1, R2 = T * (1 - rel_width), T * (1 + rel_width)
    vol = 4 / 3 * math.pi * (R2 ** 3 - R1 ** 3)
    kill = T + 36.0 if kill is None else kill
    nb = edges.size - 1
    acc = np.zeros(nb)
    acc2 = np.zeros(nb)
    chunk = 65536
    for start in range(0, photons, chunk):
        n = min(chunk, photons - start)
        mu = 2 * rng.random(n) - 1
        ph = 2 * math.pi * rng.random(n)
        st = np.sqrt(1 - mu * mu)
        dx, dy, dz = st * np.cos(ph), st * np.sin(ph), mu
        x, y, z = np.zeros(n), np.zeros(n), np.zeros(n)
        idx = np.arange(n)
        tally = np.zeros((n, nb))
        for order in range(max_orders):
            s = rng.exponential(size=idx.size)
            if order > 0:   # scattered light only (order 0 = unscattered)
                L = (_len_in_ball(x, y, z, dx, dy, dz, s, R2)
                     - _len_in_ball(x, y, z, dx, dy, dz, s, R1))
                hit = L > 0
                if np.any(hit):
                    # direction relative to the outward radial direction at the shell
                    bq = x * dx + y * dy + z * dz
                    disc = np.maximum(bq * bq - (x * x + y * y + z * z) + T * T, 0)
                    tm = np.clip(-bq + np.sqrt(disc), 0, s)
                    mx, my, mz = x + tm * dx, y + tm * dy, z + tm * dz
                    rn = np.sqrt(mx * mx + my * my + mz * mz)
                    cth = np.clip((mx * dx + my * dy + mz * dz) / np.maximum(rn, 1e-300), -1, 1)
                    th = np.arccos(cth)
                    b = np.clip(np.searchsorted(edges, th, side="right") - 1, 0, nb - 1)
                    np.add.at(tally, (idx[hit], b[hit]), L[hit])
            x, y, z = x + s * dx, y + s * dy, z + s * dz
            dx, dy, dz = _hg_scatter(dx, dy, dz, q, rng)
            r = np.sqrt(x * x + y * y + z * z)
            keep = r < kill
            idx = idx[keep]
            x, y, z, dx, dy, dz = x[keep], y[keep], z[keep], dx[keep], dy[keep], dz[keep]
            if idx.size == 0:
                break
        acc += tally.sum(0)
        acc2 += (tally ** 2).sum(0)
    omega = 2 * math.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    # fluence per solid angle × 4πT² (relative to clear-air irradiance)
    norm = 4 * math.pi * T * T / (vol * photons * omega)
    rad = acc * norm
    err = np.sqrt(np.maximum(acc2 / photons - (acc / photons) ** 2, 0) / photons) * photons * norm
    return rad, err, omega


def reciprocity_table(grid_runs: list[dict]) -> list[str]:
    """Backward oracle against the independent forward shell estimator, per bin."""
    out = ["| T | q | bin (deg) | oracle (backward) | forward shell | difference / σ |",
           "|---|---|---|---|---|---|"]
    summary = []
    ref = json.loads((ROOT / "tests" / "data" / "mc_reference.json").read_text())
    cases = [(result_from({k: ref[k] for k in apsf.MonteCarloResult.__dataclass_fields__}),
              "stored reference, 400,000 photons")]
    for r in grid_runs:
        if abs(r["T"] - 3.4822) < 1e-3 and abs(r["q"] - 0.9) < 1e-9:
            cases.append((result_from(r["result"]), "calibration run"))
    n_fw = 200_000
    for res, what in cases:
        e = res.edges
        if e.size > 12:                       # merge the fine default bins for a readable table
            e = np.radians([0, 1, 2, 4, 6, 10, 16, 25, 40, 90, 180])
        rad, err, om = forward_shell(res.T, res.q, n_fw, 11, e)
        # re-bin the oracle onto e (energies add)
        idx = np.searchsorted(res.edges, e)
        en = np.add.reduceat(res.radiance * res.solid_angle, idx[:-1])
        ee = np.sqrt(np.add.reduceat((res.radiance_error * res.solid_angle) ** 2, idx[:-1]))
        ob, obe = en / om, ee / om
        for i in range(e.size - 1):
            z = (rad[i] - ob[i]) / math.hypot(err[i], obe[i])
            out.append(f"| {res.T:.2f} | {res.q:.2f} | {math.degrees(e[i]):.0f}–"
                       f"{math.degrees(e[i + 1]):.0f} | {ob[i]:.4g} ± {obe[i]:.2g} | "
                       f"{rad[i]:.4g} ± {err[i]:.2g} | {z:+.1f} |")
        m = e[1:] <= apsf.GLOW_CONE + 1e-9
        l1 = apsf.profile_l1(rad[m], ob[m], om[m])
        summary.append(f"T = {res.T:.2f}, q = {res.q:.2f} ({what}; forward {n_fw:,} photons): "
                       f"L1 within 40° between the two = {l1:.3f}; scattered fraction within "
                       f"40°: {np.sum((ob * om)[m]):.3f} (backward) vs "
                       f"{np.sum((rad * om)[m]):.3f} (forward)")
    return out + [""] + ["- " + t for t in summary]


def oracle_checks(grid_runs: list[dict]) -> list[str]:
    """Measured checks of the oracle: kill distance (diffusion tail), diffusion limit, e^-T."""
    lines = []
    T, q, n = 8.0, 0.7, 40_000
    a = apsf.monte_carlo(T, q, photons=n, seed=5)
    b = apsf.monte_carlo(T, q, photons=n, seed=5, kill_distance=T + 36.0)
    m = a.within()
    l1 = apsf.profile_l1(a.radiance[m], b.radiance[m], a.solid_angle[m])
    fa, ea = a.fraction_within()
    fb, eb = b.fraction_within()
    lines.append(
        f"- Diffusion tail: at T = {T:g}, q = {q:g} ({n:,} photons, same seed) stopping paths at "
        f"T + 12 (default) or T + 36 mean free paths gives scattered fractions within 40° of "
        f"{fa:.3f} ± {ea:.3f} and {fb:.3f} ± {eb:.3f}, half-energy angles "
        f"{math.degrees(a.half_energy_angle()):.1f}° and {math.degrees(b.half_energy_angle()):.1f}°"
        f", and an L1 of {l1:.3f} between the two 40° profiles.")
    lines.append(
        f"- Diffusion limit: the scattered light over the whole sphere, "
        f"{a.scattered_fraction:.2f} ± {a.scattered_fraction_error:.2f} (default) and "
        f"{b.scattered_fraction:.2f} ± {b.scattered_fraction_error:.2f} (T + 36), against the "
        f"diffusion asymptote 3(1 − q)T = {3 * (1 - q) * T:.2f} of an infinite conservative "
        "medium.")
    z = [(r["result"]["unscattered_fraction"] - math.exp(-r["T"]))
         / r["result"]["unscattered_error"] for r in grid_runs]
    lines.append(f"- Unscattered fraction against exp(−T) over the {len(z)} grid runs: largest "
                 f"|z| = {max(abs(v) for v in z):.2f} standard errors.")
    return lines


def shape_section(runs: dict) -> list[str]:
    """Why the GGD misses at q ≥ 0.9: the measured checks of ``apsf_shape_check.py``."""
    path = ROOT / "benchmarks" / "out" / "apsf_shape.json"
    out = ["## Why the target is missed at q ≥ 0.9 (`benchmarks/apsf_shape_check.py`)", ""]
    if not path.exists():
        return [*out, "(run `python benchmarks/apsf_shape_check.py`)", ""]
    sh = json.loads(path.read_text())
    out.append("**What the L1 measures, and what the fit minimizes.** With bin energies "
               "`E_i = ∫_bin L(θ) dΩ` (the angular energy distribution `2π sin θ L(θ)` "
               "integrated over each bin), `L1 = Σ_i |E_i^model / ΣE^model − E_i^oracle / "
               "ΣE^oracle|` over the bins within 40°: radiance per steradian weighted by the "
               "bin solid angle is the same number. The fit (`calibrate_apsf.fit_ggd`, and the "
               "smooth surface) minimizes exactly this quantity, through the same functions "
               "(`apsf.bin_average` of the model on the oracle's own bins, `apsf.profile_l1`), "
               "so there is no mismatch between objective and report; bins are weighted by "
               "their energy, not by their count.")
    out.append("")
    out.append(f"**Bin averages at the cusp.** The model is averaged over each bin (8-node "
               f"Gauss–Legendre on `L(θ) sin θ`), as the oracle tallies it, not sampled at the "
               f"bin centre. Against adaptive quadrature for the fitted GGD at all "
               f"{sh['n_grid']} grid points the largest relative error of a bin average is "
               f"{sh['quadrature_max_rel_error']:.1e}: negligible for the L1.")
    out.append("")
    out.append("**Noise or shape?** The worst points rerun with 10× the photons and with the "
               "other estimator; *best GGD* is a GGD fitted to that run alone; *floor* the L1 "
               "its own noise alone would give.")
    out.append("")
    out.append("| T | q | estimator | photons | best GGD L1 | floor |")
    out.append("|---|---|---|---|---|---|")
    for r in sh["noise"]:
        if "method" in r:
            out.append(f"| {r['T']:.2f} | {r['q']:.2f} | {r['method']} | {r['photons']:,} | "
                       f"{r['l1_best_ggd']:.3f} | {r['floor']:.4f} |")
    out.append("")
    for r in sh["noise"]:
        if "compare" in r:
            out.append(f"- T = {r['T']:.2f}, q = {r['q']:.2f}: L1 {r['compare']} = "
                       f"{r['l1_between']:.3f} (the two floors combined: {r['floor_pair']:.3f})")
    fw = [r for r in sh["noise"] if r.get("method") == "forward"]
    bw = [r for r in sh["noise"] if r.get("method") == "backward"]
    big = fw[1::2]                                   # the 1.5M-photon runs
    out.append("")
    out.append(f"Reading: with 10× the photons the forward floor falls to "
               f"{min(r['floor'] for r in big):.4f}–{max(r['floor'] for r in big):.4f} while "
               f"the best-GGD L1 stays at {min(r['l1_best_ggd'] for r in fw):.3f}–"
               f"{max(r['l1_best_ggd'] for r in fw):.3f}, and the 150k run differs from the "
               "1.5M run by its floor: the misses are not noise. The backward estimator's floor "
               f"at q = 0.95 is {min(r['floor'] for r in bw):.3f}–"
               f"{max(r['floor'] for r in bw):.3f} at 300k photons (its heavy-tailed weights); it "
               "agrees with the forward run to about that level, so it confirms the profile but "
               "cannot resolve shape at the 0.04 level there — one reason the calibration uses "
               "the forward estimator.")
    out.append("")
    # Where the best GGD puts its energy wrong, at the worst grid point.
    cal = runs["calibration"]
    lf = np.array(cal["l1_free"])
    iw = int(np.argmax(lf))
    g = runs["grid"][iw]
    res = result_from(g["result"])
    m = res.within()
    e = res.edges[: m.sum() + 1]
    w = res.solid_angle[m]
    A = apsf.GGDParams(g["p"], g["sigma"]).A
    mod = apsf.bin_average(ggd_fun(apsf.GGDParams(g["p"], g["sigma"])), e) * w
    ora = res.radiance[m] * w
    mod, ora = mod / mod.sum(), ora / ora.sum()
    groups = [0, 0.25, 0.5, 1, 2, 4, 6, 16, 22.5, 40]
    cells, over, under = [], [], []
    for a, b in itertools.pairwise(groups):
        sel = (np.degrees(e[:-1]) >= a - 1e-9) & (np.degrees(e[1:]) <= b + 1e-9)
        o, g_ = ora[sel].sum(), mod[sel].sum()
        cells.append(f"{a:g}–{b:g}°: {o:.3f} vs {g_:.3f}")
        (over if g_ > o else under).append(f"{a:g}–{b:g}°")
    out.append(f"Energy shares at the worst node (T = {g['T']:g}, q = {g['q']:g}, best GGD "
               f"p = {g['p']:.3f}, A = {A:.2e} rad, L1 {g['l1_fit']:.3f}), oracle vs GGD: "
               + "; ".join(cells) + f". The oracle's bins 0–0.25° and 0.25–0.5° hold "
               f"{ora[0]:.4f} and {ora[1]:.4f} of the energy (ratio {ora[1] / ora[0]:.2f}: 1 for "
               "a `1/θ` cusp, 3 for a flat radiance), the GGD "
               f"{mod[0]:.4f} and {mod[1]:.4f} (ratio {mod[1] / mod[0]:.2f}). The glow has a `1/θ` "
               "cusp (SPEC §4) and, from multiple scattering, a broad pedestal; one GGD cannot "
               "follow both: here it puts too much light at "
               + ", ".join(over) + " and too little at " + ", ".join(under) + ".")
    out.append("")
    mix = sh["mixture"]
    ng = sh["n_grid"]
    mg = np.array([r["l1_mixture"] for r in mix[:ng]])
    gg = np.array([r["l1_ggd"] for r in mix[:ng]])
    mh = np.array([r["l1_mixture"] for r in mix[ng:]])
    hi_q = np.array([r["q"] >= 0.9 for r in mix[:ng]])
    out.append(f"**Could another shape do it?** A mixture `w·GGD(A₁, p) + (1 − w)·GGD(A₂, p)` "
               f"(four parameters) fitted per run to the same stored runs reaches L1 median "
               f"{np.median(mg):.3f}, at most {mg.max():.3f} over the grid "
               f"({int(np.sum(mg <= 0.04))} of {ng} ≤ 0.04; at q ≥ 0.9 at most "
               f"{mg[hi_q].max():.3f} against "
               f"{gg[hi_q].max():.3f} for the best single GGD) and at most {mh.max():.3f} at the "
               f"hold-out runs. So the misses are the single GGD's shape, not the oracle's noise "
               "or the fit. The mixture is not shipped: at q ≤ 0.85 its per-run parameters are "
               "degenerate (w → 0 or 1, one component vanishing), so they cannot be interpolated "
               "as they stand; a calibrated mixture needs a smooth joint surface fit and its own "
               "hold-out validation.")
    out.append("")
    return out


def fmt(v: float | None, spec: str = ".3f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def figure(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from veil import plot

    pick = [(1.0, 0.8), (2.2974, 0.9), (3.4822, 0.7), (3.4822, 0.85), (8.0, 0.75), (8.0, 0.95)]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, (T, q) in zip(axes.ravel(), pick):
        cand = [r for r in runs if abs(r["T"] - T) < 1e-3 and abs(r["q"] - q) < 1e-9]
        if not cand:
            ax.set_visible(False)
            continue
        res = result_from(cand[0]["result"])
        plot.apsf_profiles(res.T, res.q, ax=ax, oracle=res)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> int:
    runs = json.loads((ROOT / "benchmarks" / "out" / "apsf_runs.json").read_text())
    cal = runs["calibration"]
    grid = [evaluate(result_from(r["result"])) for r in runs["grid"]]
    hold = [evaluate(result_from(r["result"])) for r in runs["holdout"]]
    for h, r in zip(hold, runs["holdout"]):
        h["l1_fit_here"] = r["l1_fit"]
    figure(runs["grid"], IMG)

    lines: list[str] = []
    add = lines.append
    add("# Atmospheric point spread functions: models against the photon oracle")
    add("")
    add("*Written by `benchmarks/calibrate_apsf.py` + `benchmarks/apsf_report.py` "
        f"(veil {cal['veil_version']}, {cal['date']}, {cal['photons']:,} photons per point, "
        f"seed {cal['seed']}). Every number below was measured by these scripts; the machine was "
        "shared by several developers (2 cores), so timings are noisy.*")
    add("")
    add("SPEC §4. The glow of a point source seen through fog: optical thickness `T = βd`, "
        "Henyey–Greenstein parameter `q`. Profiles are the *scattered* light as a function of "
        "the angle θ from the source; the unscattered `exp(−T)` is a separate delta.")
    add("")
    add("## The oracle (`veil.apsf.monte_carlo`)")
    add("")
    add("Isotropic point source in an infinite homogeneous HG medium, albedo 1, observer at "
        "optical distance T. Two independent estimators:")
    add("")
    add("- `method=\"backward\"` (default): paths traced from the observer (reciprocity), one "
        "view direction per path, stratified over the angle bins. At each segment a *ray* "
        "next-event estimate adds the light the source sends into the ray by one more "
        "scattering (equiangular sampling about the source mixed with sampling of the HG peak; "
        "ray direction from ½ HG about the path + ½ HG about the source direction, multiple "
        "importance sampling); the first segment gives the single scattering. Paths beyond four "
        "transport mean free paths from the source stop and add the diffusion Green's-function "
        "tail `3(1−q)/(16π² r)`; for orders ≥ 2 the source is softened over 0.01 mean free "
        "paths. Weakness: a heavy-tailed variance for q ≥ 0.9 (paths lined up with the source "
        "carry large weights), and an isotropic tail that misplaces light beyond 40°.")
    add("- `method=\"forward\"`: photons from the source; by spherical symmetry the radiance "
        "at distance T is the radiance on the sphere r = T, estimated by a track-length tally in "
        "the shell r = T(1 ± 0.05), binned by the angle between photon direction and radius. No "
        "next-event estimation, no diffusion tail (paths stop 36 mean free paths out, so light "
        "that would return from farther is missing — visible beyond 90°). Several times smaller "
        "error bars. **The calibration below uses this estimator** "
        f"(`{cal.get('oracle', 'backward')}`).")
    add("")
    add("Tests (tests/test_apsf.py): the unscattered fraction equals `exp(−T)` within its "
        "error; the thin-medium limit of the scattered fraction is `π² T / 4`; a quick backward "
        "run agrees with a stored 400 000-photon backward run within error bars, and a quick "
        "forward run agrees with it bin by bin within 40°; runs are reproducible by seed. It "
        "has not been cross-checked against an independent renderer here.")
    add("")
    add("Measured checks of the backward oracle (by this script; the last line on a first, "
        "backward calibration run of the same grid):")
    add("")
    checks = ROOT / "benchmarks" / "out" / "apsf_checks.json"  # backward-oracle checks
    if checks.exists() and "--rerun-checks" not in sys.argv:
        check_lines = json.loads(checks.read_text())
    else:
        check_lines = oracle_checks(runs["grid"])
        checks.write_text(json.dumps(check_lines))
    for line in check_lines:
        add(line)
    add("")
    add("**Reciprocity check.** An independent *forward* estimator (in this script, not in "
        "the library): photons from the source, a track-length tally in the shell "
        "r = T(1 ± 0.05) around it (by spherical symmetry the radiance there is the radiance at "
        "the observer), binned by the angle between the photon direction and the radius — no "
        "next-event estimation, no diffusion tail (paths stop 36 mean free paths out).")
    add("")
    rec = ROOT / "benchmarks" / "out" / "apsf_reciprocity.json"
    if rec.exists() and "--rerun-checks" not in sys.argv:
        rec_lines = json.loads(rec.read_text())
    else:
        rec_lines = reciprocity_table(runs["grid"])
        rec.write_text(json.dumps(rec_lines))
    for line in rec_lines:
        add(line)
    add("")
    add("Reading: within 40° — the range the kernels use — the two independent estimators "
        "agree to a few per cent (L1 and fractions above; most bins within 2σ). Beyond 40° the "
        "backward oracle puts too little light at 40–90° and too much at 90–180°: its diffusion "
        "tail is isotropic, while the real diffuse light flows outward from the source. The "
        "forward shell estimator also has error bars several times smaller at half the photons "
        "(it uses the whole shell as detector), which is why the calibration uses it.")
    add("")
    add("## Fidelity at the calibration grid")
    add("")
    add("Normalized L1 distance `Σ|m̂ − ô| ΔΩ` within 40° (both profiles scaled to unit energy "
        "within 40°, range 0–2) and the angle enclosing half of the scattered energy within 40° "
        "(θ½, degrees). *floor*: the L1 expected from the oracle's own noise (from its error "
        "bars). *p, σ calibrated*: the shipped table — the smooth surface over the grid, not "
        "the free fit at the node; *best GGD*: the L1 of the free per-node fit (`l1_free` in "
        "the table file), what any single GGD can reach on that run. The series is undefined "
        "for T ≤ 1.")
    add("")
    add("| T | q | p calibrated | σ calibrated (rad) | L1 calibrated | best GGD | L1 series | "
        "L1 thesis rule | floor | θ½ oracle | θ½ calibrated | θ½ series | θ½ thesis | "
        "scattered fraction ≤40° |")
    add("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    nq = len(cal["q"])
    for k, g in enumerate(grid):
        i, j = divmod(k, nq)
        add(f"| {g['T']:.2f} | {g['q']:.2f} | {cal['p'][i][j]:.3f} | {cal['sigma'][i][j]:.4f} | "
            f"{fmt(g.get('l1_calibrated'))} | {cal['l1_free'][i][j]:.3f} | "
            f"{fmt(g.get('l1_nn'))} | {fmt(g['l1_thesis'])} | "
            f"{g['noise_floor']:.3f} | {g['half_oracle']:.1f} | "
            f"{fmt(g.get('half_calibrated'), '.1f')} | {fmt(g.get('half_nn'), '.1f')} | "
            f"{g['half_thesis']:.1f} | {cal['fraction'][i][j][4]:.3f} |")
    add("")

    def summary(rows: list[dict], key: str) -> str:
        v = np.array([r[key] for r in rows if key in r])
        return f"median {np.median(v):.3f}, range {v.min():.3f}–{v.max():.3f} ({v.size} points)"

    add(f"- calibrated GGD: L1 {summary(grid, 'l1_calibrated')}")
    lfree = np.array(cal["l1_free"])
    qv = np.array(cal["q"])
    add(f"- best GGD per node (free fit): L1 median {np.median(lfree):.3f}, range "
        f"{lfree.min():.3f}–{lfree.max():.3f}; at q ≤ 0.85 median "
        f"{np.median(lfree[:, qv <= 0.85]):.3f} (max {lfree[:, qv <= 0.85].max():.3f}), at "
        f"q ≥ 0.9 median {np.median(lfree[:, qv >= 0.9]):.3f} (max "
        f"{lfree[:, qv >= 0.9].max():.3f}). SPEC §4's \"L1 ≈ 0.02 at a floor ≈ 0.01\" is "
        "reproduced for haze to fog (q ≤ 0.85); SPEC does not say at which q it was measured, "
        "and at q ≥ 0.9 (rain) it does not hold for any single GGD here.")
    add(f"- Narasimhan–Nayar series: L1 {summary(grid, 'l1_nn')}")
    add(f"- thesis rule: L1 {summary(grid, 'l1_thesis')}")
    add(f"- oracle noise floor: {summary(grid, 'noise_floor')}")
    for g in grid + hold:
        if "l1_calibrated" in g:
            g["excess"] = g["l1_calibrated"] - g["noise_floor"]
    add(f"- calibrated L1 minus the noise floor: {summary(grid, 'excess')}; at the hold-out "
        f"points: {summary(hold, 'excess')}.")
    add(f"- half-energy angle, oracle: {summary(grid, 'half_oracle')} degrees; series: "
        f"{summary(grid, 'half_nn')} degrees")
    add("")
    add("## Hold-out points (not used for fitting)")
    add("")
    add("The calibrated model interpolated between grid nodes (bicubic spline in (log T, q) "
        "of log p, log σ) against fresh oracle runs. *best GGD*: the L1 of a GGD fitted to "
        "that run itself (what any GGD can do there).")
    add("")
    add("| T | q | L1 calibrated (interpolated) | best GGD | floor | L1 series | L1 thesis | "
        "θ½ oracle | θ½ calibrated |")
    add("|---|---|---|---|---|---|---|---|---|")
    for h in hold:
        add(f"| {h['T']:.2f} | {h['q']:.3f} | {fmt(h.get('l1_calibrated'))} | "
            f"{h['l1_fit_here']:.3f} | {h['noise_floor']:.3f} | {fmt(h.get('l1_nn'))} | "
            f"{h['l1_thesis']:.3f} | {h['half_oracle']:.1f} | "
            f"{fmt(h.get('half_calibrated'), '.1f')} |")
    add("")
    add("![APSF profiles](img/apsf_profiles.png)")
    add("")
    add("*Figure: oracle (points, 1σ) against the calibrated GGD, the series and the thesis "
        "rule, each normalized to unit energy within 40°.*")
    add("")
    for line in shape_section(runs):
        add(line)
    target = 0.04
    bad = [g for g in grid if g.get("l1_calibrated", 1) > target]
    bad_h = [h for h in hold if h.get("l1_calibrated", 1) > target]
    add("## What holds and what does not")
    add("")
    add(f"- Target L1 ≤ {target} within 40°: met at {len(grid) - len(bad)} of {len(grid)} grid "
        f"points and {len(hold) - len(bad_h)} of {len(hold)} hold-out points."
        + (" Where it is missed, compare with the noise floor: "
           + ", ".join(f"T={g['T']:.2f} q={g['q']:.2f}: L1 {g['l1_calibrated']:.3f} "
                       f"(floor {g['noise_floor']:.3f})" for g in (bad + bad_h)[:12])
           if bad or bad_h else ""))
    lf = np.array(cal["l1_free"])
    iw = int(np.argmax(lf))
    cost = np.array([g["l1_calibrated"] for g in grid]) - lf.ravel()
    add(f"- Where the target is missed the noise floor is far below the L1 (and 10× the "
        "photons do not lower the best-GGD L1, see above), so it is the GGD's "
        f"shape: even the best GGD per node (free fit) reaches L1 {lf.max():.3f} "
        f"(T = {cal['T'][iw // lf.shape[1]]:g}, q = {cal['q'][iw % lf.shape[1]]:g}); strongly "
        "forward scattering (q ≥ 0.9) has a sharper cusp and a broader pedestal than one "
        "generalized Gaussian follows. The smooth surface costs "
        f"{np.median(cost):.3f} (median; at most {cost.max():.3f}) over the free fits at the "
        "grid nodes, and the interpolation at the hold-outs costs what the table there shows "
        "(interpolated vs best GGD).")
    pv = np.array(cal["p"])
    Tv = np.array(cal["T"])
    small = pv[Tv <= 3.5]
    add(f"- The generalized Gaussian in angle fits the oracle with small shapes: p from "
        f"{pv.min():.2f} to {pv.max():.2f} over the grid ({small.min():.2f}–{small.max():.2f} "
        "for T ≤ 3.5; SPEC §4 reports 0.2–0.4), growing with T and q. The thesis rule "
        "p = kT, σ = (1−q)/q is far from both the oracle and the series.")
    add("- The Narasimhan–Nayar series is broader than the oracle (larger θ½) and undefined "
        "for T ≤ 1; it is kept for reproduction.")
    add("- The calibrated model is valid inside the grid only: T ∈ "
        f"[{cal['T'][0]:g}, {cal['T'][-1]:g}], q ∈ [{cal['q'][0]:g}, {cal['q'][-1]:g}]; outside "
        "it raises `VeilError` (no extrapolation). Air and aerosol (q < 0.7) and thin media "
        "(T < 1) are not calibrated.")
    add("- Beyond 40° nothing is validated; the kernel is cut at the 40° cone.")
    add("- The GGD has a finite peak where the true glow has a 1/θ cusp; the effect on kernels "
        "(integrated over pixels) was not measured separately.")
    add("")
    old = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
    if BENCH_START in old and BENCH_END in old:
        bench = old[old.index(BENCH_START): old.index(BENCH_END) + len(BENCH_END)]
    else:
        bench = f"{BENCH_START}\n(run `python benchmarks/bench_apsf.py`)\n{BENCH_END}"
    add("## Speed (`benchmarks/bench_apsf.py`)")
    add("")
    add(bench)
    add("")
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {DOC} and {IMG}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
