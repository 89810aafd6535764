"""Coverage of every stated uncertainty: held-out round trips through analysis and identification.

Each round trip draws a random foam of one of the five master-curve laws (SRKV, LOG, MX, SLS,
PL) and an impact velocity in [0.25, 0.45] m/s, simulates the impact of the reference rig's
hemispherical impactor on a half-space (exact MDR solver) or on the reference rig's 100 mm
bonded block (FE), samples it like the laser (1.2 or 5 kHz, 2 um white noise, 16-bit
quantisation of a 50 mm range, rail friction, random phase), analyses the trace with or
without the calibrated surface reference, and identifies the law from it (library; with
``--refine`` also the full-trace refinement), with the auxiliary datum each law needs given
with a 2 % uncertainty and perturbed by it (what a real test delivers).

Measured per round trip: z = (estimate - truth) / stated standard uncertainty of the features
u_max, t_u, v_final, a_max, t_contact (truth: the solver at tol 1e-6 half-space / 1e-5 FE)
and of every identified parameter (inside the stated 95 % interval or not). The table gives,
per feature and per model, the fraction inside the 95 % interval (target 90-98 %), the
largest |z| (target < 5) and the rms z.

Usage: ``python benchmarks/uncertainty_coverage.py [--n 5] [--refine] [--workers 2] [--quick]``
(``--n`` seeds per configuration; 5 models x 2 specimens x 2 rates x 2 surface references x
n round trips); writes ``benchmarks/results/uncertainty_coverage.md`` and a JSON-lines file of every
round trip beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

# (Not named coverage.py: a benchmarks/coverage.py would shadow the ``coverage`` package,
# which numba imports when it is installed, in every benchmark script.)
_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))
from _machine import machine  # noqa: E402


RESULTS = _HERE / "results"
MODELS = ("SRKV", "LOG", "MX", "SLS", "PL")
FEATURES = ("u_max", "t_u", "v_final", "a_max", "t_contact")
RATES = (1200.0, 5000.0)
NOISE = 2e-6
AUX_REL = 0.02
#: The library's model-error floor for these round trips. LibrarySettings.model_error (0.2 %)
#: is meant for a real foam (how well a creep law describes it); these traces come from the
#: law itself, so what is left for the floor is the part of the library's prediction error
#: that no stated uncertainty covers: the analysis' impact velocity and rail friction are
#: off by more than their stated uncertainties (benchmarks/prediction_error.py: MX set 5,
#: V rms z up to 5.5 at 5 kHz with a surface reference, friction +0.0010 m/s² against a
#: stated 0.0006), which moves u_max and v_final by 0.01-0.08 %. Measured on tuning sets 5
#: and 6 (MX, LOG, library results inside the 95 % intervals): floor 0 -> MX 82-84 %
#: (|z| to 12.9); 0.0002 -> 94-95 %; 0.0003 -> 95-96 % (LOG 96-97 %); 0.0005 -> MX 99-100 %;
#: 0.002 (the library's default) -> MX 100 %, rms z 0.33-0.40.
BENCH_MODEL_ERROR = 0.0003


def random_foam(model: str, rng: np.random.Generator):
    """A foam of ``model`` in the range the library covers, scaled to the impact's Hertz time."""
    from labqc.materials import material
    from labqc.solvers.hertz import hertz_scales
    from labqc.rig import reference_rig

    rig = reference_rig()
    V = float(rng.uniform(0.25, 0.45))
    E = float(10 ** rng.uniform(5.0, 5.6))
    th = hertz_scales(rig.impactor.R, rig.impactor.M, V, E).theta
    x = float(10 ** rng.uniform(math.log10(0.5), math.log10(20.0)))  # tau / theta
    if model == "SRKV":
        p = dict(E_inf=E, gamma=float(rng.uniform(0.6, 0.97)), tau=x * th)
    elif model == "LOG":
        E0 = float(10 ** rng.uniform(6.0, 7.0))
        th = hertz_scales(rig.impactor.R, rig.impactor.M, V, E0).theta
        p = dict(E0=E0, lam=float(10 ** rng.uniform(math.log10(0.5), math.log10(5.0))),
                 tau=float(10 ** rng.uniform(math.log10(0.3), math.log10(5.0))) * th)
    elif model == "MX":
        p = dict(E=E, tau=float(10 ** rng.uniform(math.log10(2.0), math.log10(50.0))) * th)
    elif model == "SLS":  # E_inf = (1 - alpha) E0 in the SRKV range: u_max < 15 mm
        alpha = float(rng.uniform(0.2, 0.7))
        p = dict(E0=E / (1.0 - alpha), alpha=alpha, tau=x * th)
    else:  # PL: J(t) grows without bound; stiffer and shorter-lived so u_max < 15 mm
        E0 = float(10 ** rng.uniform(5.3, 5.9))
        th = hertz_scales(rig.impactor.R, rig.impactor.M, V, E0).theta
        p = dict(E0=E0, beta=float(rng.uniform(0.1, 0.4)),
                 tau=float(10 ** rng.uniform(0.0, math.log10(20.0))) * th)
    return material(model, **p), V


def aux_prior(mat, rng):
    """The auxiliary datum the law's registry entry names first (Y_eq, lambda_over_E0,
    beta), from the registry's own formula, perturbed by its stated 2 % uncertainty."""
    from labqc.identify import Prior
    from labqc.materials.registry import model_info

    info = model_info(mat.name)
    if not info.aux:
        return []
    key, formula = next(iter(info.aux.items()))
    shape = mat.params[info.shape] if info.shape else None
    v = float(formula(mat.params[info.modulus], shape))
    if key == "Y_eq":
        v /= 1.0 - mat.params.get("nu", 0.0) ** 2
    return [Prior(key, v * (1.0 + AUX_REL * rng.standard_normal()), AUX_REL * abs(v))]


def round_trip(job: dict) -> dict:
    """One held-out round trip (runs in a worker process)."""
    warnings.simplefilter("ignore")
    from labqc.identify import ImpactData, RigSetup, identify_library, refine
    from labqc.identify.workflow import accept_refinement
    from labqc.rig import reference_rig
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace
    from labqc.solvers import simulate

    rng = np.random.default_rng(job["seed"])
    mat, V = random_foam(job["model"], rng)
    rig = reference_rig()
    setup = RigSetup.from_rig(rig)
    if job["specimen"] == "half-space":
        setup = RigSetup.from_rig(rig, thickness=math.inf, radius=math.inf)
    out = {**job, "material": mat.params, "V": V}
    t0 = time.perf_counter()
    try:
        tol = 1e-6 if job["specimen"] == "half-space" else 1e-5
        r = simulate(mat, setup.impactor(V), setup.specimen(), tol=tol)
        ch = ContactHistory.from_result(r)
        tr, truth = synthetic_trace(ch, V, setup.friction_force / setup.M, fs=job["fs"],
                                    noise=NOISE, seed=job["seed"])
        surface = 0.03 if job["surface"] else None
        kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R,
                                           friction_force=setup.friction_force,
                                           surface_position=surface, profile=setup.shape))
        out["features"] = {q: [float(getattr(kin, q)), float(truth[q]),
                               float(kin.uncertainty.get(q) or math.nan)] for q in FEATURES}
        if job.get("features_only"):
            out["seconds"] = time.perf_counter() - t0
            return out
        imp = ImpactData.from_kinematics(kin, tr)
        pri = aux_prior(mat, rng)
        kw = {}
        if job.get("model_error") is not None:
            from labqc.identify import LibrarySettings

            kw["settings"] = LibrarySettings(model_error=job["model_error"])
        lid = identify_library([imp], job["model"], setup, priors=pri, **kw)
        out["library"] = _params(lid, mat)
        out["library_diag"] = _diag(lid)
        if job["refine"]:
            # as a user gets it: the workflow's check rejects a refinement that misses the
            # trace (labqc.identify.identify applies the same function to the same lid)
            rid = accept_refinement(lid, refine([imp], job["model"], lid, setup, priors=pri))
            out["refined"] = _params(rid, mat)
            rej = rid.provenance.get("refinement_rejected")
            out["refined_chi2_red"] = float(rej["chi2_red"] if rej
                                            else rid.refinement["chi2_red"])
            out["refinement_rejected"] = bool(rej)
    except Exception as exc:  # noqa: BLE001 - counted and shown, never hidden
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["seconds"] = time.perf_counter() - t0
    return out


def _diag(lid) -> dict:
    """What a miss may depend on: the library fit's misfit, where the solution lies in the
    table (Pi_tau_theta, shape, chi against the table's range), the auxiliary datum's pull."""
    from labqc.identify.curves import default_curves
    from labqc.identify.models import model_spec

    spec = model_spec(lid.model)
    layered = bool(lid.provenance.get("layer_table"))
    rng = default_curves(None).ranges(spec.name, layered, "bonded")
    out = {"chi2": float(lid.chi2), "dof": int(lid.dof), "layered": layered,
           "Pi_tau_theta": float(lid.pi["Pi_tau_theta"]), "chi": float(lid.pi.get("chi", 0.0)),
           "range": {k: list(v) for k, v in rng.items()}, "residuals":
           dict(lid.provenance.get("residuals", {})),
           "prior_pull": [p.get("pull") for p in lid.priors],
           "condition_number": float(lid.condition_number)}
    if spec.shape_key is not None:
        out["shape"] = float(lid.parameters[spec.shape_key])
    return out


def _params(idn, mat) -> dict:
    res = {}
    for k, v in idn.parameters.items():
        if k not in mat.params or k == "nu":
            continue
        lo, hi = idn.intervals.get(k, (math.nan, math.nan))
        res[k] = [float(v), float(mat.params[k]), float(idn.confidence.get(k, math.nan)),
                  float(lo), float(hi)]
    return res


def jobs(n: int, refine: bool, models=MODELS, features_only: bool = False,
         seed_offset: int = 0) -> list[dict]:
    out = []
    for model in models:
        for specimen in ("half-space", "100 mm block"):
            for fs in RATES:
                for surface in (True, False):
                    for k in range(n):
                        seed = (1000 * MODELS.index(model) + 100 * (specimen != "half-space")
                                + 10 * RATES.index(fs) + 5 * (not surface) + k) * 7919 + 11
                        seed += 1_000_003 * seed_offset
                        out.append(dict(model=model, specimen=specimen, fs=fs,
                                        surface=surface, refine=refine, seed=seed, k=k,
                                        features_only=features_only))
    return out


def select(todo: list[dict], only: str) -> list[dict]:
    """Jobs matching every ``key=value`` of ``only`` (comma-separated; keys specimen
    (half-space / block), fs (Hz), surface (yes / no), k (index within the configuration))."""
    if not only:
        return todo
    conds = [c.split("=", 1) for c in only.split(",") if c.strip()]
    out = []
    for j in todo:
        keep = True
        for key, val in conds:
            key, val = key.strip(), val.strip()
            if key == "specimen":
                keep &= val in j["specimen"]
            elif key == "fs":
                keep &= float(val) == j["fs"]
            elif key == "surface":
                keep &= j["surface"] == (val.lower() in ("yes", "true", "1"))
            elif key == "k":
                keep &= j["k"] == int(val)
            else:
                raise SystemExit(f"--only: unknown key {key!r} (specimen, fs, surface, k)")
        if keep:
            out.append(j)
    return out


def dump(rows: list[dict]) -> list[str]:
    """One line per identified parameter of every round trip: z of the library and the
    refined result, where the solution lies in the library's table, the misfits."""
    lines = ["| model | specimen | kHz | surf | seed | param | truth | z lib | z ref | "
             "in lib/ref | shape | Pi_tau_theta | chi | chi2/dof lib | chi2/dof ref | "
             "ref accepted | prior pull |",
             "|" + "---|" * 17]
    for r in rows:
        if "error" in r or "library" not in r:
            continue
        dg = r.get("library_diag", {})
        for k, (v, t, s, lo, hi) in r["library"].items():
            zl = (v - t) / s if s > 0 else math.nan
            ref = r.get("refined", {}).get(k)
            zr = (ref[0] - t) / ref[2] if ref and ref[2] > 0 else math.nan
            inl = "y" if lo <= t <= hi else "N"
            inr = "" if not ref else ("y" if ref[3] <= t <= ref[4] else "N")
            pulls = ",".join(f"{p:+.1f}" for p in dg.get("prior_pull", []) if p is not None)
            lines.append(
                f"| {r['model']} | {r['specimen']} | {r['fs'] / 1e3:g} | "
                f"{'y' if r['surface'] else 'n'} | {r['seed']} | {k} | {t:.4g} | {zl:+.2f} | "
                f"{zr:+.2f} | {inl}/{inr} | {dg.get('shape', math.nan):.3f} | "
                f"{dg.get('Pi_tau_theta', math.nan):.3g} | {dg.get('chi', math.nan):.3f} | "
                f"{dg.get('chi2', math.nan) / max(dg.get('dof', 1), 1):.2f} | "
                f"{r.get('refined_chi2_red', math.nan):.2f} | "
                f"{'n' if r.get('refinement_rejected') else 'y'} | {pulls} |")
    return lines


def _cover(z: np.ndarray) -> str:
    z = z[np.isfinite(z)]
    if not z.size:
        return "n/a"
    return (f"{100 * np.mean(np.abs(z) <= 1.96):.0f} % | {np.abs(z).max():.1f} | "
            f"{math.sqrt(np.mean(z ** 2)):.2f} | {z.size}")


def summarise(rows: list[dict]) -> list[str]:
    ok = [r for r in rows if "error" not in r]
    lines = ["| quantity | inside 95 % | max abs z | rms z | n |", "|---|---|---|---|---|"]
    for q in FEATURES:
        z = np.array([(r["features"][q][0] - r["features"][q][1]) / r["features"][q][2]
                      for r in ok])
        lines.append(f"| {q} | {_cover(z)} |")
    for stage in ("library", "refined"):
        if not any(stage in r for r in ok):
            continue
        for model in MODELS:
            sel = [r for r in ok if r["model"] == model and stage in r]
            inside, zs = [], []
            for r in sel:
                for k, (v, t, s, lo, hi) in r[stage].items():
                    inside.append(lo <= t <= hi)
                    zs.append((v - t) / s if s > 0 else math.nan)
            if not sel:
                continue
            zs = np.array(zs)
            fin = zs[np.isfinite(zs)]
            lines.append(f"| {model} parameters ({stage}) | {100 * np.mean(inside):.0f} % | "
                         f"{np.abs(fin).max() if fin.size else math.nan:.1f} | "
                         f"{math.sqrt(np.mean(fin ** 2)) if fin.size else math.nan:.2f} | "
                         f"{len(inside)} |")
    return lines


def breakdown(rows: list[dict]) -> list[str]:
    """Coverage of the features by configuration (specimen, rate, surface reference)."""
    ok = [r for r in rows if "error" not in r]
    lines = ["| specimen | rate | surface ref | " + " | ".join(FEATURES) + " |",
             "|---|---|---|" + "---|" * len(FEATURES)]
    for specimen in ("half-space", "100 mm block"):
        for fs in RATES:
            for surface in (True, False):
                sel = [r for r in ok if r["specimen"] == specimen and r["fs"] == fs
                       and r["surface"] == surface]
                if not sel:
                    continue
                cells = []
                for q in FEATURES:
                    z = np.array([(r["features"][q][0] - r["features"][q][1])
                                  / r["features"][q][2] for r in sel])
                    cells.append(f"{100 * np.mean(np.abs(z) <= 1.96):.0f} % "
                                 f"(max {np.nanmax(np.abs(z)):.1f})")
                lines.append(f"| {specimen} | {fs / 1e3:g} kHz | {'yes' if surface else 'no'} | "
                             + " | ".join(cells) + " |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5, help="round trips per configuration")
    ap.add_argument("--refine", action="store_true", help="also the full-trace refinement")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--quick", action="store_true", help="n = 1")
    ap.add_argument("--seed-offset", type=int, default=0,
                    help="another set of round trips (sets 0-6 were used to tune the "
                         "analysis, the refinement and the library's weighting; 7 and 8, "
                         "then 9 and 10 were held out for the final checks: run 11 or more "
                         "for new held-out figures)")
    ap.add_argument("--features-only", action="store_true",
                    help="the trace analysis only (no identification)")
    ap.add_argument("--only", default="",
                    help="a subset: comma-separated key=value (specimen=block, fs=5000, "
                         "surface=no, k=0)")
    ap.add_argument("--dump", action="store_true",
                    help="also one line per identified parameter of every round trip")
    ap.add_argument("--model-error", type=float, default=BENCH_MODEL_ERROR,
                    help="the library's relative model-error floor (LibrarySettings."
                         f"model_error) for these synthetic traces (default "
                         f"{BENCH_MODEL_ERROR:g}; see BENCH_MODEL_ERROR; a negative value: "
                         "the library's own default, meant for real foams)")
    ap.add_argument("--out", default=str(RESULTS / "uncertainty_coverage.md"))
    args = ap.parse_args()
    n = 1 if args.quick else args.n
    todo = jobs(n, args.refine, tuple(args.models.split(",")), args.features_only,
                args.seed_offset)
    todo = select(todo, args.only)
    for j in todo:
        j["model_error"] = None if args.model_error < 0 else args.model_error
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        for k, row in enumerate(pool.map(round_trip, todo, chunksize=1)):
            rows.append(row)
            if (k + 1) % 20 == 0:
                print(f"{k + 1}/{len(todo)} round trips ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)
    errors = [r for r in rows if "error" in r]
    rejected = sum(bool(r.get("refinement_rejected")) for r in rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".jsonl"), "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    lines = ["# Coverage of the stated uncertainties", "", machine("scipy", "numba"), "",
             f"{len(rows)} round trips ({len(errors)} failed), {n} per configuration "
             f"(models x half-space/100 mm block x 1.2/5 kHz x with/without surface "
             f"reference), 2 um noise, auxiliary datum +-2 %, seed set {args.seed_offset} "
             f"({'held out' if args.seed_offset >= 7 else 'a tuning set'}"
             f"); library model-error floor "
             f"{'default' if args.model_error < 0 else f'{args.model_error:g}'}"
             f"; {time.perf_counter() - t0:.0f} s "
             f"on {args.workers} worker(s).", ""]
    if args.refine:
        lines += [f"Refinements rejected by the workflow (chi2/dof above its limit; the library "
                  f"result reported): {rejected}.", ""]
    lines += summarise(rows) + ["", "Features by configuration (inside 95 %, largest |z|):",
                                ""] + breakdown(rows)
    if args.dump:
        lines += ["", "Every identified parameter (z = (estimate - truth) / stated std):",
                  ""] + dump(rows)
    if errors:
        lines += ["", "Failed round trips:", ""] + [
            f"- {r['model']} {r['specimen']} {r['fs']:g} Hz surface={r['surface']}: "
            f"{r['error']}" for r in errors]
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
