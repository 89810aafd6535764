"""Pipeline accuracy against cost: trace analysis + identification, all five models.

Run: ``python benchmarks/pipeline.py [--quick] [--seeds N] [--out benchmarks/results/pipeline.md]``
(full: about 13 min on the shared 2-core VM; ``--quick``: about 2 min).

Synthetic impacts as in ``benchmarks/identify.py`` (impact solver at tol 1e-5 for the
half-space, FE at tol 1e-5 for the bonded blocks; white position noise; ILD 16-bit output over
50 mm; rail friction 0.42 N; random sampling phase; R = 25 mm, M = 6.28 kg), one material per
model (Pi_tau_theta 0.26-12, all rebound), auxiliary data perturbed by their stated 1 %
(SLS, SRKV: Y_eq; PL: beta ± 0.01; LOG: lam/E0; MX: none).

Conditions (one factor at a time around the reference 1.2 kHz, 2 µm, 100 mm bonded block, plus
two corners): sampling rate 0.5 / 1.2 / 5 / 50 kHz; noise 0.5 / 2 / 10 µm; specimen
half-space / 100 mm / 50 mm bonded block (lateral radius 4H); corners "worst" (0.5 kHz,
10 µm, 50 mm) and "fast-noisy" (50 kHz, 10 µm, 100 mm).

Settings (every trace):

* ``lib``: ``identify_library`` with the true specimen (layer tables for the blocks);
* ``lib-hs``: ``identify_library`` ignoring the finite size (half-space tables);
* ``lib-fixwin``: ``lib`` on the analysis with a fixed 10.8 ms window instead of the
  automatic one;
* ``ref-hs-1e-3``, ``ref-hs-1e-4``: ``refine`` on the half-space model (MDR), started from
  ``lib-hs`` (what a fast user would do), ``RefineSettings(tol=...)``;
* ``ref-fe-1e-3``, ``ref-fe-1e-4``: ``refine`` with the finite ``RigSetup`` (FE), started
  from ``lib`` (only for the blocks; on the half-space ``ref-hs`` is the exact model).

At 50 kHz the automatic window is not run: it costs minutes per trace (see the README
section); the 10.8 ms fixed window is used for every setting there (marked in the tables).

Measured per setting: analysis time and identification time (refine includes the library
start it needs), each parameter's error (gamma absolute, the others relative; RMS and max over
the seeds) and the coverage (fraction of seeds with |error| <= 2 reported standard
uncertainties). Pareto front per model over (sampling rate × setting) at 2 µm on the 100 mm
block: time (median) against the largest parameter RMS error.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import machine as _machine  # noqa: E402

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
M, R = 6.28, 0.025
FIXED_WINDOW_S = 0.0108  # the automatic choice at the reference (k = 13 at 1.2 kHz)
AUTO_WINDOW_MAX_FS = 10e3  # above this the automatic window is too slow to run per trace

MATERIALS = {
    "MX": (Maxwell(E=2e6, tau=0.03), 0.30),
    "SLS": (SLS(E0=1e6, alpha=0.6, tau=0.02), 0.30),
    "PL": (PowerLaw(E0=1e6, beta=0.5, tau=0.05), 0.30),
    "SRKV": (SRKV(E_inf=165e3, gamma=0.97, tau=0.76), 0.285),
    "LOG": (LogCreep(E0=3e6, lam=2.0, tau=5e-3), 0.40),
}

REF = (1200.0, 2e-6, 0.1)
CONDITIONS = [  # label, fs [Hz], noise [m], thickness [m]
    ("reference", *REF),
    ("fs 0.5 kHz", 500.0, 2e-6, 0.1),
    ("fs 5 kHz", 5000.0, 2e-6, 0.1),
    ("fs 50 kHz", 50000.0, 2e-6, 0.1),
    ("noise 0.5 µm", 1200.0, 0.5e-6, 0.1),
    ("noise 10 µm", 1200.0, 10e-6, 0.1),
    ("half-space", 1200.0, 2e-6, math.inf),
    ("50 mm block", 1200.0, 2e-6, 0.05),
    ("worst: 0.5 kHz, 10 µm, 50 mm", 500.0, 10e-6, 0.05),
    ("fast-noisy: 50 kHz, 10 µm, 100 mm", 50000.0, 10e-6, 0.1),
]
QUICK_CONDITIONS = ("reference", "fs 0.5 kHz", "fs 5 kHz", "half-space", "noise 10 µm")

SETTINGS = ("lib", "lib-hs", "lib-fixwin", "ref-hs-1e-3", "ref-hs-1e-4", "ref-fe-1e-3",
            "ref-fe-1e-4")


def machine() -> str:
    return _machine("scipy", "numba")


def setup_for(H: float) -> RigSetup:
    if math.isinf(H):
        return RigSetup(R=R, M=M, friction_force=FRICTION)
    return RigSetup(R=R, M=M, friction_force=FRICTION, thickness=H, radius=4 * H,
                    base="bonded")


def priors(mat, rng) -> list[Prior]:
    """Auxiliary data perturbed by their stated uncertainty (what a real test delivers)."""
    if mat.name in ("SRKV", "SLS"):
        v = mat.params["E_inf"] if mat.name == "SRKV" else (1 - mat.params["alpha"]) * \
            mat.params["E0"]
        return [Prior("Y_eq", v * (1 + 0.01 * rng.standard_normal()), 0.01 * v)]
    if mat.name == "LOG":
        v = mat.params["lam"] / mat.params["E0"]
        return [Prior("lambda_over_E0", v * (1 + 0.01 * rng.standard_normal()), 0.01 * v)]
    if mat.name == "PL":
        return [Prior("beta", mat.params["beta"] + 0.01 * rng.standard_normal(), 0.01)]
    return []


def errors(idn, mat):
    e, z = {}, {}
    for k, v in idn.parameters.items():
        t = mat.params[k]
        e[k] = v - t if k == "gamma" else v / t - 1.0
        s = idn.confidence[k]
        z[k] = abs(v - t) / s if s > 0 and math.isfinite(s) else math.inf
    return e, z


def fixed_window(fs: float) -> int:
    k = max(5, int(round(FIXED_WINDOW_S * fs)))
    return k if k % 2 else k + 1


class Cases:
    """Contact histories (one simulation per model and specimen), traces per seed."""

    def __init__(self):
        self._hist = {}

    def history(self, model, H):
        from labqc.signal.synthetic import ContactHistory

        key = (model, H)
        if key not in self._hist:
            mat, V = MATERIALS[model]
            s = setup_for(H)
            r = simulate(mat, s.impactor(V), s.specimen(), tol=1e-5)
            self._hist[key] = ContactHistory.from_result(r)
        return self._hist[key]

    def trace(self, model, fs, noise, H, seed):
        from labqc.signal.synthetic import synthetic_trace

        mat, V = MATERIALS[model]
        tr, _ = synthetic_trace(self.history(model, H), V, FRICTION / M, fs=fs, noise=noise,
                                seed=seed)
        return tr


def analyse(tr, window):
    from labqc.signal import RigParams, analyse_impact

    t0 = time.perf_counter()
    kin = analyse_impact(tr, RigParams(M=M, R=R, surface_position=0.03), window=window)
    return ImpactData.from_kinematics(kin, tr), time.perf_counter() - t0


def run_trace(cases, model, fs, noise, H, seed):
    """All settings on one trace: {setting: row} (row has 'error' on failure)."""
    mat, _ = MATERIALS[model]
    rng = np.random.default_rng(seed + 7919)
    pri = priors(mat, rng)
    tr = cases.trace(model, fs, noise, H, seed)
    finite = not math.isinf(H)
    s_true, s_hs = setup_for(H), setup_for(math.inf)
    auto_ok = fs <= AUTO_WINDOW_MAX_FS
    out = {}

    def rec(name, idn, t_an, t_id, extra=None):
        e, z = errors(idn, mat)
        row = {"err": e, "z": z, "t_an": t_an, "t_id": t_id, "warn": len(idn.warnings)}
        row.update(extra or {})
        out[name] = row

    def fail(name, exc):
        out[name] = {"error": f"{type(exc).__name__}: {exc}".splitlines()[0][:300]}

    try:
        imp, t_an = analyse(tr, None if auto_ok else fixed_window(fs))
    except Exception as exc:  # record, do not hide
        for s in SETTINGS:
            fail(s, exc)
        return out
    try:
        imp_fix, t_an_fix = (imp, t_an) if not auto_ok else analyse(tr, fixed_window(fs))
    except Exception as exc:
        imp_fix, t_an_fix = None, exc
    lids = {}
    for name, setup, im, ta in (("lib", s_true, imp, t_an), ("lib-hs", s_hs, imp, t_an),
                                ("lib-fixwin", s_true, imp_fix, t_an_fix)):
        if name == "lib-hs" and not finite:
            continue
        if im is None:
            fail(name, ta)
            continue
        try:
            t0 = time.perf_counter()
            lid = identify_library(im, model, setup, priors=pri)
            rec(name, lid, ta, time.perf_counter() - t0)
            lids[name] = lid
        except Exception as exc:
            fail(name, exc)
    if not finite:
        lids["lib-hs"] = lids.get("lib")
        if "lib" in out:
            out["lib-hs"] = dict(out["lib"], same_as="lib")
    for name, setup, start0 in (("ref-hs", s_hs, "lib-hs"), ("ref-fe", s_true, "lib")):
        if name == "ref-fe" and not finite:
            continue
        for tol in (1e-3, 1e-4):
            key = f"{name}-{tol:.0e}".replace("e-0", "e-")
            start, extra = start0, {}
            if lids.get(start) is None and name == "ref-fe" and lids.get("lib-hs") is not None:
                start, extra = "lib-hs", {"start": "lib-hs"}  # lib failed: start from lib-hs
            if lids.get(start) is None:
                out[key] = {"error": f"no start ({start} failed)"}
                continue
            try:
                t0 = time.perf_counter()
                rid = refine(imp, model, lids[start], setup, priors=pri,
                             settings=RefineSettings(tol=tol))
                t_ref = time.perf_counter() - t0
                p0 = lids[start].parameters
                step = max(abs(v - p0[k]) if k == "gamma" else abs(v / p0[k] - 1.0)
                           for k, v in rid.parameters.items())
                rec(key, rid, t_an, out[start]["t_id"] + t_ref,
                    {"nfev": rid.refinement["nfev"], "nsim": rid.refinement["n_simulations"],
                     "chi2": rid.refinement["chi2_red"], "step": step, **extra})
            except Exception as exc:
                fail(key, exc)
    if not finite:
        for tol in ("1e-3", "1e-4"):
            if f"ref-hs-{tol}" in out:
                out[f"ref-fe-{tol}"] = dict(out[f"ref-hs-{tol}"], same_as=f"ref-hs-{tol}")
    return out


def summarise(rows_by_seed, setting):
    ok = [r[setting] for r in rows_by_seed if setting in r and "error" not in r[setting]]
    bad = [r[setting]["error"] for r in rows_by_seed if setting in r and "error" in r[setting]]
    if not ok:
        return {"n": 0, "fail": len(bad), "fail_msg": bad[0] if bad else ""}
    params = list(ok[0]["err"])
    rms = {p: math.sqrt(np.mean([r["err"][p] ** 2 for r in ok])) for p in params}
    mx = {p: max(abs(r["err"][p]) for r in ok) for p in params}
    cov = {p: float(np.mean([r["z"][p] <= 2.0 for r in ok])) for p in params}
    return {"n": len(ok), "fail": len(bad), "fail_msg": bad[0] if bad else "",
            "rms": rms, "max": mx, "cov": cov,
            "worst_rms": max(rms.values()), "worst_p": max(rms, key=rms.get),
            "t_an": statistics.median(r["t_an"] for r in ok),
            "t_id": statistics.median(r["t_id"] for r in ok),
            "same_as": ok[0].get("same_as"), "start": ok[0].get("start"),
            "nfev": statistics.median(r["nfev"] for r in ok) if "nfev" in ok[0] else None,
            "chi2": statistics.median(r["chi2"] for r in ok) if "chi2" in ok[0] else None,
            "step": statistics.median(r["step"] for r in ok) if "step" in ok[0] else None}


def pareto(points):
    """Indices of the non-dominated (time, error) points (both minimised)."""
    front = []
    for i, (t, e) in enumerate(points):
        if not all(math.isfinite(v) for v in (t, e)):
            continue
        dominated = any((t2 <= t and e2 <= e) and (t2 < t or e2 < e)
                        for j, (t2, e2) in enumerate(points) if j != i and
                        all(math.isfinite(v) for v in (t2, e2)))
        if not dominated:
            front.append(i)
    return front


def fmt_t(t):
    return f"{1e3 * t:.0f} ms" if t < 1 else f"{t:.2f} s"


def fmt_e(p, v):
    return f"{v:.2g}" if p == "gamma" else f"{100 * v:.2g} %"


def plot(fronts, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = list(fronts)
    fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 4), squeeze=False)
    markers = {500.0: "v", 1200.0: "o", 5000.0: "s", 50000.0: "D"}
    colors = {s: f"C{i}" for i, s in enumerate(SETTINGS)}
    for ax, model in zip(axes[0], models, strict=True):
        pts, front = fronts[model]
        for (fs, s, t, e) in pts:
            ax.scatter(t, e, marker=markers[fs], color=colors[s], s=30, alpha=0.8)
        fp = sorted((pts[i][2], pts[i][3]) for i in front)
        if fp:
            ax.step([p[0] for p in fp], [p[1] for p in fp], where="post", color="k", lw=1)
            ax.scatter([p[0] for p in fp], [p[1] for p in fp], facecolors="none",
                       edgecolors="k", s=90, lw=1.2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{model} (2 µm, 100 mm block)")
        ax.set_xlabel("analysis + identification time [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("largest parameter RMS error")
    from matplotlib.lines import Line2D

    h = [Line2D([], [], color=colors[s], marker="o", ls="", label=s) for s in SETTINGS]
    h += [Line2D([], [], color="gray", marker=m, ls="", label=f"{fs / 1e3:g} kHz")
          for fs, m in markers.items()]
    h.append(Line2D([], [], color="k", marker="o", mfc="none", label="Pareto front"))
    fig.legend(handles=h, loc="lower center", ncol=min(len(h), 6), fontsize=8)
    fig.tight_layout(rect=(0, 0.16 if len(models) < 3 else 0.1, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=None, help="traces per model and condition")
    ap.add_argument("--models", default=",".join(MATERIALS))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "pipeline.md"))
    a = ap.parse_args()
    n_seeds = a.seeds or (2 if a.quick else 6)
    models = [m.strip().upper() for m in a.models.split(",") if m.strip()]
    conds = [c for c in CONDITIONS if not a.quick or c[0] in QUICK_CONDITIONS]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    png = out.with_name(out.stem + "_pareto.png")
    t_start = time.perf_counter()
    cases = Cases()
    lines = ["# Pipeline accuracy against cost", "", f"Machine: {machine()}", "",
             f"{n_seeds} seeds per model and condition ({max(2, n_seeds // 2)} at 50 kHz); "
             f"{'quick' if a.quick else 'full'} run. "
             "Errors: gamma absolute, the others relative; `rms`/`max` over the seeds; `cov` = "
             "fraction within 2 reported standard uncertainties; `step` = median largest "
             "change of a parameter from the refinement's start (same units). Times: median "
             "over the seeds (warm: every path is run once before timing). `t_an` = trace "
             "analysis, `t_id` = "
             "identification (refine includes its library start). `*` = fixed 10.8 ms window "
             "(50 kHz: the automatic window is not run).", ""]
    materials_lines = ["## Materials", "", "| model | material | V [m/s] | Pi_tau_theta |",
                       "|---|---|---|---|"]
    for model in models:
        mat, V = MATERIALS[model]
        th = hertz_scales(R, M, V, mat.E_ref / (1 - mat.nu ** 2)).theta
        materials_lines.append(f"| {model} | {mat.params} | {V} | {mat.tau / th:.3g} |")
    lines += materials_lines + [""]
    summary = {}  # (model, cond label) -> {setting: summary}
    failures = []
    for model in models:
        # warm-up: compile kernels, build/cached FE matrices, load library tables
        for H in sorted({c[3] for c in conds}):
            try:
                run_trace(cases, model, 1200.0, 2e-6, H, 999)
            except Exception:
                traceback.print_exc()
        for label, fs, noise, H in conds:
            rows = []
            n_here = n_seeds if fs <= AUTO_WINDOW_MAX_FS else max(2, n_seeds // 2)
            for k in range(n_here):
                seed = 1000 + k
                r = run_trace(cases, model, fs, noise, H, seed)
                rows.append(r)
                for s, row in r.items():
                    if "error" in row:
                        failures.append((model, label, fs, noise, H, seed, s, row["error"]))
            summary[(model, label)] = {s: summarise(rows, s) for s in SETTINGS}
            ref = summary[(model, label)]
            print(f"[{time.perf_counter() - t_start:6.0f} s] {model:4s} {label:34s} " + "  ".join(
                f"{s}:{v['worst_rms']:.2g}/{fmt_t(v['t_an'] + v['t_id'])}"
                for s, v in ref.items() if v["n"]), flush=True)

    # ---- full tables
    lines += ["## Every model, condition and setting", "",
              "| model | condition | setting | n | fail | t_an | t_id | worst rms (param) | "
              "per parameter: rms / max / cov | refine nfev | chi2/dof | step |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (model, label), res in summary.items():
        fs = next(c[1] for c in CONDITIONS if c[0] == label)
        star = "*" if fs > AUTO_WINDOW_MAX_FS else ""
        for s in SETTINGS:
            v = res[s]
            if not v["n"]:
                if v["fail"]:
                    lines.append(f"| {model} | {label} | {s} | 0 | {v['fail']} | | | FAILED: "
                                 f"{v['fail_msg']} | | | | |")
                continue
            if v["same_as"]:
                lines.append(f"| {model} | {label} | {s} | {v['n']} | {v['fail']} | | | = "
                             f"{v['same_as']} (half-space) | | | | |")
                continue
            nfev = "" if v["nfev"] is None else f"{v['nfev']:.0f}"
            chi2 = "" if v["chi2"] is None else f"{v['chi2']:.2f}"
            step = "" if v["step"] is None else f"{v['step']:.2g}"
            per = "; ".join(f"{p} {fmt_e(p, v['rms'][p])} / {fmt_e(p, v['max'][p])} / "
                            f"{v['cov'][p]:.2f}" for p in v["rms"])
            s_lab = s + (f" (start {v['start']})" if v["start"] else "")
            lines.append(
                f"| {model} | {label} | {s_lab} | {v['n']} | {v['fail']} | "
                f"{fmt_t(v['t_an'])}{star} "
                f"| {fmt_t(v['t_id'])} | {fmt_e(v['worst_p'], v['worst_rms'])} "
                f"({v['worst_p']}) | {per} | "
                f"{nfev} | {chi2} | {step} |")
    lines.append("")

    # ---- Pareto: per model over (fs x setting) at 2 µm, 100 mm block
    lines += ["## Pareto fronts", "",
              "Per model, over sampling rate × setting at 2 µm noise on the 100 mm block: time "
              "= median t_an + t_id, error = largest parameter RMS error (gamma absolute). "
              "`front` marks the non-dominated settings.", "",
              "| model | fs | setting | time | worst rms | front |", "|---|---|---|---|---|---|"]
    fronts = {}
    fs_labels = {500.0: "fs 0.5 kHz", 1200.0: "reference", 5000.0: "fs 5 kHz",
                 50000.0: "fs 50 kHz"}
    for model in models:
        pts = []
        for fs, label in fs_labels.items():
            res = summary.get((model, label))
            if not res:
                continue
            for s in SETTINGS:
                v = res[s]
                if v["n"] and not v["same_as"]:
                    pts.append((fs, s, v["t_an"] + v["t_id"], v["worst_rms"]))
        front = pareto([(p[2], p[3]) for p in pts])
        fronts[model] = (pts, front)
        for i, (fs, s, t, e) in sorted(enumerate(pts), key=lambda x: x[1][2]):
            lines.append(f"| {model} | {fs / 1e3:g} kHz | {s} | {fmt_t(t)} | {e:.2g} | "
                         f"{'**front**' if i in front else ''} |")
    lines.append("")
    lines += ["## Front per condition (settings only)", "",
              "Non-dominated settings of each model and condition (time, worst RMS error).", "",
              "| model | condition | front (fastest first) |", "|---|---|---|"]
    for (model, label), res in summary.items():
        names = [s for s in SETTINGS if res[s]["n"] and not res[s]["same_as"]]
        pts = [(res[s]["t_an"] + res[s]["t_id"], res[s]["worst_rms"]) for s in names]
        fr = sorted(pareto(pts), key=lambda i: pts[i][0])
        lines.append(f"| {model} | {label} | " + ", ".join(
            f"{names[i]} ({fmt_t(pts[i][0])}, {pts[i][1]:.2g})" for i in fr) + " |")
    lines.append("")
    if failures:
        groups = {}
        for f in failures:
            groups.setdefault((f[0], f[6], f[7]), []).append(f)
        lines += ["## Failures", "",
                  "Grouped by model, setting and message; reproduce one with "
                  "`run_trace(Cases(), model, fs, noise, H, seed)` from this script.", "",
                  "| model | setting | error | traces | conditions | first (fs, noise, H, seed) |",
                  "|---|---|---|---|---|---|"]
        for (model, s, msg), fl in groups.items():
            conds_f = sorted({f[1] for f in fl})
            f0 = fl[0]
            lines.append(f"| {model} | {s} | {msg} | {len(fl)} | {len(conds_f)}: "
                         f"{', '.join(conds_f)} | {f0[2]:g}, {f0[3]:g}, {f0[4]:g}, {f0[5]} |")
        lines.append("")
    lines.append(f"Total run time {time.perf_counter() - t_start:.0f} s.")
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    try:
        plot(fronts, png)
        print(f"wrote {out} and {png}")
    except Exception:
        traceback.print_exc()
        print(f"wrote {out} (plot failed)")


if __name__ == "__main__":
    main()
