"""Identification benchmark: round-trip statistics and run time against parameter error.

Run: ``python benchmarks/identify.py [--n 12] [--quick] [--out benchmarks/results/identify.md]``.

Every case is a random material whose synthetic rig trace (impact solver at tol 1e-5, 2 µm
white noise, ILD 16-bit quantisation over 50 mm, rail friction 0.42 N, random sampling
phase, 1.2 kHz, the reference rig R = 25 mm, M = 6.28 kg) is analysed by
``labqc.signal.analyse_impact`` like a measured trace, then identified:

* **library**: ``identify_library`` with the bundled master curves (features u_max, t_u,
  v_final; friction corrected by simulation);
* **refine**: ``refine`` (full trace, tol 1e-4) started from the library estimate.

Scenarios (issue 6 thresholds: library SRKV gamma 0.02, tau 15 %; LOG lam 15 %, E0 15 %,
tau 20 %; refine "at least twice as close": half of them):

A. auxiliary data exact with a stated 1 % uncertainty (Y for SRKV, lam/E0 for LOG);
B. auxiliary data perturbed by their stated 1 % uncertainty (what a real test delivers);
C. no auxiliary data, two impacts (0.25 and 0.45 m/s) fitted jointly;
D. LOG with lam in [10, 50] and E0 in [10, 60] MPa (the thesis' Sylomer regime), auxiliary
   as in A: lam and E0 are only weakly determined there; the point is whether the reported
   uncertainty says so.

Timing: medians of warm repeats of the library identification (half-space and the 100 mm
bonded specimen with the layer tables), of the refinement per impact (half-space MDR), and of
the refinement with the FE model (100 mm specimen, traces from the FE model).
``--library-timing``: only the library identification, all five models (MX, SLS, PL, SRKV,
LOG), wall and CPU medians of ``--repeats`` (default 20).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from labqc.identify import (  # noqa: E402
    ImpactData,
    Prior,
    RefineSettings,
    RigSetup,
    identify_library,
    refine,
)
from labqc.materials import SLS, SRKV, LogCreep, Maxwell, PowerLaw  # noqa: E402
from labqc.solvers import simulate  # noqa: E402
from labqc.solvers.hertz import hertz_scales  # noqa: E402

FRICTION = 0.42076
THRESH = {"SRKV": {"gamma": 0.02, "tau": 0.15}, "LOG": {"lam": 0.15, "E0": 0.15, "tau": 0.20}}


from _machine import machine as _machine  # noqa: E402  (benchmarks/ is on sys.path)


def machine() -> str:
    """Date, CPU, versions (benchmarks/_machine.py)."""
    return _machine("scipy", "numba")


def synthetic(mat, V, seed, setup: RigSetup, tol=1e-5):
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace

    r = simulate(mat, setup.impactor(V), setup.specimen(), tol=tol)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, setup.friction_force / setup.M,
                            seed=seed)
    kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R, surface_position=0.03))
    return ImpactData.from_kinematics(kin, tr, label=f"seed {seed}")


def random_material(model, rng, lam_range=(0.5, 5.0), E_range=(6.0, 7.0)):
    if model == "SRKV":
        V = rng.uniform(0.25, 0.45)
        E = 10 ** rng.uniform(5.0, 5.6)
        th = hertz_scales(0.025, 6.28, V, E).theta
        return SRKV(E_inf=E, gamma=rng.uniform(0.6, 0.97),
                    tau=10 ** rng.uniform(math.log10(0.5), math.log10(30.0)) * th), V
    V = rng.uniform(0.3, 0.5)
    E = 10 ** rng.uniform(*E_range)
    th = hertz_scales(0.025, 6.28, V, E).theta
    return LogCreep(E0=E, lam=10 ** rng.uniform(*np.log10(lam_range)),
                    tau=10 ** rng.uniform(math.log10(0.3), math.log10(5.0)) * th), V


def aux(mat, rng=None, rel=0.01):
    if mat.name == "SRKV":
        v = mat.Y_ref
        name = "Y_eq"
    elif mat.name == "SLS":  # the relaxation plateau (1 - alpha) E0
        v = (1.0 - mat.params["alpha"]) * mat.params["E0"]
        name = "Y_eq"
    else:
        v = mat.lam / mat.E0
        name = "lambda_over_E0"
    val = v * (1.0 + rel * rng.standard_normal()) if rng is not None else v
    return [Prior(name, val, rel * v)]


def errors(idn, mat):
    out, z = {}, {}
    for k, v in idn.parameters.items():
        t = mat.params[k]
        out[k] = v - t if k == "gamma" else v / t - 1.0
        s = idn.confidence[k]
        z[k] = (v - t) / s if s > 0 and math.isfinite(s) else 0.0
    return out, z


#: refinement settings of the round trips (``--adaptive``: the behaviour before issue 15)
REFINE_SETTINGS: dict = {}


def run_scenario(model, scenario, n, rng, setup, quick):
    rows = []
    for k in range(n):
        if scenario == "D":  # the Sylomer regime: stiff (E0 ~ 10-60 MPa), lam >> 1
            mat, V = random_material(model, rng, (10.0, 50.0), (7.0, 7.8))
        else:
            mat, V = random_material(model, rng)
        try:
            if scenario == "C":
                imps = [synthetic(mat, v, 1000 + 2 * k + i, setup) for i, v in
                        enumerate((0.25, 0.45))]
                pri = []
            else:
                imps = [synthetic(mat, V, 1000 + k, setup)]
                pri = aux(mat, rng if scenario == "B" else None)
            t0 = time.perf_counter()
            lid = identify_library(imps, model, setup, priors=pri)
            t1 = time.perf_counter()
            rid = refine(imps, model, lid, setup, priors=pri,
                         settings=RefineSettings(**REFINE_SETTINGS))
            t2 = time.perf_counter()
        except Exception as exc:  # report, do not hide
            rows.append({"error": f"{type(exc).__name__}: {exc}", "material": mat.params})
            continue
        el, zl = errors(lid, mat)
        er, zr = errors(rid, mat)
        rows.append({"material": mat.params, "V": V, "lib": el, "ref": er, "z_lib": zl,
                     "ref_status": rid.refinement["status"], "ref_nfev": rid.refinement["nfev"],
                     "ref_warnings": list(rid.warnings),
                     "z_ref": zr, "t_lib": t1 - t0, "t_ref": (t2 - t1) / len(imps),
                     "rel_unc_lib": lid.relative_uncertainty,
                     "rel_unc_ref": rid.relative_uncertainty, "chi2_red": rid.refinement[
                         "chi2_red"]})
    return rows


def _fmt_params(d):
    return "{" + ", ".join(f"{k} {v:.4g}" for k, v in d.items() if k != "nu") + "}"


def summarise(model, scenario, rows):
    ok = [r for r in rows if "error" not in r]
    names = list(ok[0]["lib"]) if ok else []
    lines = []
    for p in names:
        el = np.array([abs(r["lib"][p]) for r in ok])
        er = np.array([abs(r["ref"][p]) for r in ok])
        zl = np.array([abs(r["z_lib"][p]) for r in ok])
        zr = np.array([abs(r["z_ref"][p]) for r in ok])
        th = THRESH[model].get(p)
        unit = "" if p == "gamma" else " %"
        f = 1.0 if p == "gamma" else 100.0

        def fmt(v, f=f, unit=unit):
            return f"{f * v:.3g}{unit}"

        lines.append({
            "param": p, "n": len(ok), "lib_max": fmt(el.max()), "lib_rms": fmt(
                math.sqrt((el ** 2).mean())), "ref_max": fmt(er.max()),
            "ref_rms": fmt(math.sqrt((er ** 2).mean())),
            "ratio_rms": math.sqrt((el ** 2).mean()) / max(math.sqrt((er ** 2).mean()), 1e-300),
            "cov_lib": float(np.mean(zl <= 2.0)), "cov_ref": float(np.mean(zr <= 2.0)),
            "thr": "" if th is None else fmt(th),
            "thr_ref": "" if th is None else fmt(th / 2),
            "pass_lib": "" if th is None else ("yes" if el.max() <= th else "NO"),
            "pass_ref": "" if th is None else ("yes" if er.max() <= th / 2 else "NO"),
            "rel_unc_lib": f"{100 * np.median([r['rel_unc_lib'][p] for r in ok]):.3g} %",
            "rel_unc_ref": f"{100 * np.median([r['rel_unc_ref'][p] for r in ok]):.3g} %",
        })
    return lines


#: library timing cases: model, material, V [m/s], auxiliary data (PL and MX: none; PL's
#: three features then leave one combination weakly determined, a curved chi2 valley)
LIBRARY_CASES = {
    "SRKV": (lambda: SRKV(E_inf=165e3, gamma=0.97, tau=0.76), 0.285, True),
    "LOG": (lambda: LogCreep(E0=3e6, lam=2.0, tau=5e-3), 0.4, True),
    "PL": (lambda: PowerLaw(E0=3e5, beta=0.4, tau=0.05), 0.3, False),
    "MX": (lambda: Maxwell(E=2e6, tau=0.03), 0.3, False),
    "SLS": (lambda: SLS(E0=1e6, alpha=0.6, tau=0.02), 0.3, True),
}


def library_timing(setup_hs, setup_fe, repeats, models=("SRKV", "LOG")):
    """``identify_library`` on exact features (solver at tol 1e-4; FE on the block) with the
    layer tables or the half-space tables: warm medians of wall and CPU time
    (``time.process_time``) over ``repeats`` runs, the look-up batches of the polish and
    the load average around each case (other jobs on the machine inflate CPU times too)."""
    import os

    out = []
    for model in models:
        make, V, with_aux = LIBRARY_CASES[model]
        mat = make()
        for label, setup in (("half-space", setup_hs), ("100 mm bonded (layer tables)",
                                                         setup_fe)):
            r = simulate(mat, setup.impactor(V), setup.specimen(), tol=1e-4)
            imp = ImpactData(V=V, u_max=r.u_max, t_u=r.t_u, v_final=r.v_final,
                             uncertainty={"u_max": 1.3e-6, "t_u": 9e-5, "v_final": 1.5e-4},
                             friction_decel=FRICTION / 6.28)
            pri = aux(mat) if with_aux else []
            identify_library(imp, model, setup, priors=pri)  # warm
            load0 = os.getloadavg()[0]
            ts, cpu = [], []
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                idn = identify_library(imp, model, setup, priors=pri)
                ts.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            e, _ = errors(idn, mat)
            out.append({"method": "library", "model": model, "specimen": label,
                        "tol": "tables", "time": statistics.median(ts),
                        "cpu": statistics.median(cpu),
                        "err": max(abs(v) for v in e.values()),
                        "batches": idn.provenance["curve_calls_polish"],
                        "load": (load0, os.getloadavg()[0]),
                        "sims": f"{2 * idn.provenance['corrections']['evaluations']} "
                                "(friction correction)"})
    return out


def timing(setup_hs, setup_fe, repeats, quick):
    out = library_timing(setup_hs, setup_fe, repeats)
    out += refine_timing(setup_hs, setup_fe, max(3, repeats // 5))
    return out


#: refinement before issue 15 (adaptive solver, tol 1e-4, secant covariance) and now
REFINE_MODES = (("adaptive (before)", dict(smooth=False, tol=1e-4, diff_step=1e-3)),
                ("smooth (now)", {}))


def refine_timing(setup_hs, setup_fe, repeats):
    """Refinement per impact, both modes alternately on the same traces (warm medians)."""
    out = []
    cases = [("SRKV", SRKV(E_inf=165e3, gamma=0.97, tau=0.76), 0.285),
             ("LOG", LogCreep(E0=3e6, lam=2.0, tau=5e-3), 0.4),
             ("PL", PowerLaw(E0=3e5, beta=0.4, tau=0.05), 0.3)]
    for model, mat, V in cases:
        for label, setup in (("half-space", setup_hs), ("100 mm bonded, FE", setup_fe)):
            imp = synthetic(mat, V, 7, setup, tol=1e-5 if setup.is_halfspace else 1e-4)
            pri = aux(mat) if model != "PL" else []
            lid = identify_library(imp, model, setup, priors=pri)
            runs = {name: [] for name, _ in REFINE_MODES}
            cpu = {name: [] for name, _ in REFINE_MODES}
            res = {}
            for rep in range(repeats + 1):  # the first round warms the caches
                for name, kw in REFINE_MODES:
                    t0, c0 = time.perf_counter(), time.process_time()
                    res[name] = refine(imp, model, lid, setup, priors=pri,
                                       settings=RefineSettings(**kw))
                    if rep:
                        runs[name].append(time.perf_counter() - t0)
                        cpu[name].append(time.process_time() - c0)
            for name, _ in REFINE_MODES:
                r = res[name]
                e, z = errors(r, mat)
                out.append({"method": f"refine, {name}", "model": model, "specimen": label,
                            "tol": f"{r.refinement['tol']:.2g}",
                            "time": statistics.median(runs[name]),
                            "cpu": statistics.median(cpu[name]),
                            "err": max(abs(v) for v in e.values()),
                            "z": max(abs(v) for v in z.values()),
                            "sims": str(r.refinement["n_simulations"])})
    return out


def _table(head, rows, fmt):
    """Print a timing table: machine, ``head`` lines, one formatted line per row."""
    lines = [f"Machine: {machine()}", ""] + head + [fmt(r) for r in rows]
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=12, help="random materials per model and scenario")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "identify.md"))
    ap.add_argument("--only", default=None, help="e.g. SRKV:C (one model and scenario)")
    ap.add_argument("--refine-timing", action="store_true",
                    help="only the refinement timing, both solver modes (issue 15)")
    ap.add_argument("--library-timing", action="store_true",
                    help="only the library identification timing, all five models (wall "
                         "and CPU medians of --repeats)")
    ap.add_argument("--adaptive", action="store_true",
                    help="round trips with the refinement before issue 15 (adaptive solver)")
    a = ap.parse_args()
    if a.adaptive:
        REFINE_SETTINGS.update(REFINE_MODES[0][1])
    setup_hs = RigSetup(friction_force=FRICTION)
    setup_fe = RigSetup(friction_force=FRICTION, thickness=0.1, radius=0.4)
    if a.library_timing:
        _table([f"Median of {a.repeats} warm runs.", "",
                "| model | specimen | wall | CPU | look-up batches | largest error | "
                "load average |", "|---|---|---|---|---|---|---|"],
               library_timing(setup_hs, setup_fe, a.repeats, tuple(LIBRARY_CASES)),
               lambda r: (f"| {r['model']} | {r['specimen']} | {1e3 * r['time']:.1f} ms | "
                          f"{1e3 * r['cpu']:.1f} ms | {r['batches']} | {r['err']:.2g} | "
                          f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |"))
        return
    if a.refine_timing:
        _table(["| method | model | specimen | tol | wall | CPU | largest error | largest z | "
                "simulations |", "|---|---|---|---|---|---|---|---|---|"],
               refine_timing(setup_hs, setup_fe, a.repeats),
               lambda r: (f"| {r['method']} | {r['model']} | {r['specimen']} | {r['tol']} | "
                          f"{r['time']:.2f} s | {r['cpu']:.2f} s | {r['err']:.2g} | "
                          f"{r['z']:.2f} | {r['sims']} |"))
        return
    n = 4 if a.quick else a.n
    from labqc.library import load_library

    lib = load_library()
    lines = ["# Identification benchmark", "", f"Machine: {machine()}", "",
             f"Library: {lib.path} (grid {lib.provenance.get('grid_name')}, built "
             f"{lib.provenance.get('created_utc')})", ""]
    rng = np.random.default_rng(20261212)
    lines += ["## Round trips", "",
              "Errors: gamma absolute, the others relative. `cov` = fraction of cases whose "
              "error is within 2 reported standard uncertainties. Thresholds: issue 6 "
              "(library) and half of them (refine, 'at least twice as close'). "
              "`ratio` = RMS error library / RMS error refine.", "",
              "| model | scenario | param | n | library max | library rms | refine max | "
              "refine rms | ratio | thr (lib) | pass | thr (ref) | pass | cov lib | cov ref | "
              "median unc lib | median unc ref |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    t_lib, t_ref, failures = [], [], []
    worst_lines = []
    for model in ("SRKV", "LOG"):
        for scen in ("A", "B", "C") + (("D",) if model == "LOG" else ()):
            if a.only and a.only != f"{model}:{scen}":
                continue
            rows = run_scenario(model, scen, n, rng, setup_hs, a.quick)
            good = [r for r in rows if "error" not in r]
            if good:
                w = max(good, key=lambda r: max(abs(v) for v in r["ref"].values()))
                worst_lines.append(
                    f"- {model} {scen}: material {_fmt_params(w['material'])}, V = {w['V']:.3g} "
                    f"m/s: library {_fmt_params(w['lib'])}, refine {_fmt_params(w['ref'])} "
                    f"(z {_fmt_params(w['z_ref'])}; {w['ref_nfev']} evaluations; "
                    f"{w['ref_status']})")
            failures += [r for r in rows if "error" in r]
            t_lib += [r["t_lib"] for r in rows if "error" not in r]
            t_ref += [r["t_ref"] for r in rows if "error" not in r]
            for s in summarise(model, scen, rows):
                lines.append(f"| {model} | {scen} | {s['param']} | {s['n']} | {s['lib_max']} | "
                             f"{s['lib_rms']} | {s['ref_max']} | {s['ref_rms']} | "
                             f"{s['ratio_rms']:.2g} | {s['thr']} | {s['pass_lib']} | "
                             f"{s['thr_ref']} | {s['pass_ref']} | {s['cov_lib']:.2f} | "
                             f"{s['cov_ref']:.2f} | {s['rel_unc_lib']} | {s['rel_unc_ref']} |")
            print("\n".join(lines[-4:]), flush=True)
    lines += ["", f"Round-trip run times: library median {1e3 * statistics.median(t_lib):.1f} ms, "
              f"refine median {statistics.median(t_ref):.2f} s per impact "
              f"(max {max(t_ref):.2f} s).", ""]
    lines += ["Worst refined case of each scenario:", ""] + worst_lines + [""]
    if failures:
        lines += ["Failures:", ""] + [f"- {f['material']}: {f['error']}" for f in failures]
        lines.append("")
    lines += ["## Run time against parameter error", "",
              f"Median of {a.repeats} warm repeats (library) or {max(1, a.repeats // 10)} "
              "(refine); error = largest parameter error (gamma absolute, others relative).", "",
              "| method | model | specimen | tol | time | largest error | simulations |",
              "|---|---|---|---|---|---|---|"]
    for r in ([] if a.only else timing(setup_hs, setup_fe, a.repeats, a.quick)):
        t = f"{1e3 * r['time']:.1f} ms" if r["time"] < 1 else f"{r['time']:.2f} s"
        r["method"] += f" (z {r['z']:.2f})" if "z" in r else ""
        lines.append(f"| {r['method']} | {r['model']} | {r['specimen']} | {r['tol']} | {t} | "
                     f"{r['err']:.2g} | {r['sims']} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
