"""Where the library's prediction at the true material is off, part by part (issue 15).

For the round trips of ``uncertainty_coverage.py`` (same seeds, same foams, same synthetic
traces and analysis) the library identification's prediction of u_max, t_u and v_final *at
the true material* is compared with the truth (the simulated test: sphere, rail friction,
half-space or the 100 mm block, solver at tol 1e-6 / 1e-5), and the difference split into:

* ``curves``: the master curves (interpolation, the table's solver tolerance) against a direct
  simulation of their own reference conditions (paraboloid, no friction, half-space or the
  specimen) at the true velocity — what the lookup's ``error`` states;
* ``V``: the master curves at the analysis' velocity V instead of the true one (the
  prediction scales with V: u_el ~ V^0.8, theta ~ V^-0.2, v_final = Pi_rest·V), against the
  same at V + its stated uncertainty;
* ``corrections``: the rest (the friction/sphere corrections as identification computes them,
  with the analysis' friction, at the correction tolerance; on the block also the layer
  table's ideal layer against the real block).

Each part is given in % of the feature and in units of the feature's measurement
uncertainty (z). Usage: ``python benchmarks/prediction_error.py --models MX --seed-offset 5
[--only specimen=half,fs=5000,surface=yes] [--n 5] [--workers 2]``; writes
``benchmarks/results/prediction_error.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))
import uncertainty_coverage as uc  # noqa: E402
from _machine import machine  # noqa: E402

FEATS = ("u_max", "t_u", "v_final")


def one(job: dict) -> dict:
    """The parts of the prediction error of one round trip (runs in a worker)."""
    warnings.simplefilter("ignore")
    from dataclasses import replace

    from labqc.identify import ImpactData, RigSetup
    from labqc.identify.curves import default_curves
    from labqc.identify.library_id import _corrections, _Problem
    from labqc.identify.models import model_spec
    from labqc.rig import reference_rig
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace
    from labqc.solvers import Impactor, simulate

    rng = np.random.default_rng(job["seed"])
    mat, V = uc.random_foam(job["model"], rng)
    rig = reference_rig()
    setup = RigSetup.from_rig(rig)
    if job["specimen"] == "half-space":
        setup = RigSetup.from_rig(rig, thickness=math.inf, radius=math.inf)
    out = {**job, "V": V}
    try:
        tol = 1e-6 if job["specimen"] == "half-space" else 1e-5
        r = simulate(mat, setup.impactor(V), setup.specimen(), tol=tol)
        ch = ContactHistory.from_result(r)
        tr, truth = synthetic_trace(ch, V, setup.friction_force / setup.M, fs=job["fs"],
                                    noise=uc.NOISE, seed=job["seed"])
        kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R,
                                           friction_force=setup.friction_force,
                                           surface_position=0.03 if job["surface"] else None,
                                           profile=setup.shape))
        imp = ImpactData.from_kinematics(kin, tr)
        spec = model_spec(job["model"])
        q = spec.q_from_params(mat.params)
        curves = default_curves(None)

        def problem(i):
            return _Problem(spec, [i], setup, curves, FEATS, (), 0.0)

        true_imp = replace(imp, V=V)
        p_true = problem(true_imp).predict(q)
        p_meas = problem(imp).predict(q)
        sV = imp.std("V")
        p_hi = problem(replace(imp, V=imp.V + sV)).predict(q)
        pb = problem(imp)
        corr, _, _ = _corrections(pb, q, 1e-3)
        pb.corr = corr
        p_full = pb.predict(q)["pred"][0, 0]
        ref = simulate(mat, Impactor(R=setup.R, M=setup.M, V=V), setup.specimen(), tol=tol)
        T = np.array([float(getattr(r, f)) for f in FEATS])
        D0 = np.array([float(getattr(ref, f)) for f in FEATS])
        meas_sig = np.array([imp.std(f) for f in FEATS])
        out["V_err"] = (imp.V - V) / V
        out["V_z"] = (imp.V - V) / sV
        out["friction"] = [float(kin.friction_decel), float(truth["friction_decel"]),
                           float(kin.uncertainty.get("friction_decel") or math.nan)]
        out["layered"] = bool(pb.layered)
        parts = {
            "curves": p_true["pred"][0, 0] - D0,
            "V": p_meas["pred"][0, 0] - p_true["pred"][0, 0],
            "corrections": p_full - p_meas["pred"][0, 0] - (T - D0),
            "total": p_full - T,
        }
        stated = {"curves": p_true["err"][0, 0],
                  "V": np.abs(p_hi["pred"][0, 0] - p_meas["pred"][0, 0]),
                  "measurement": meas_sig, "floor 0.2 %": 0.002 * T}
        out["parts"] = {k: (v / T).tolist() for k, v in parts.items()}
        out["z"] = {k: (v / meas_sig).tolist() for k, v in parts.items()}
        out["stated"] = {k: (v / T).tolist() for k, v in stated.items()}
    except Exception as exc:  # noqa: BLE001 - shown, never hidden
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


def _rms(a) -> float:
    a = np.asarray(a, float)
    return math.sqrt(float(np.mean(a * a))) if a.size else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--models", default="MX")
    ap.add_argument("--seed-offset", type=int, default=5)
    ap.add_argument("--only", default="")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(_HERE / "results" / "prediction_error.md"))
    args = ap.parse_args()
    todo = uc.select(uc.jobs(args.n, False, tuple(args.models.split(",")),
                             seed_offset=args.seed_offset), args.only)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        rows = list(pool.map(one, todo, chunksize=1))
    ok = [r for r in rows if "error" not in r]
    lines = ["# Where the library's prediction at the true material is off", "",
             machine("scipy", "numba"), "",
             f"{len(rows)} round trips of `uncertainty_coverage.py` (seed set "
             f"{args.seed_offset}, models {args.models}{', ' + args.only if args.only else ''}"
             f"; {len(rows) - len(ok)} failed), {time.perf_counter() - t0:.0f} s. Parts of "
             "(prediction at the true material − truth), rms over the round trips, in % of the "
             "feature and (after the bar) in units of the feature's measurement uncertainty; "
             "`stated` = median of what identification states (or would state) for that part.",
             "", "| specimen | rate | surface | n | V error % (rms) / rms z(V) | part | "
             + " | ".join(FEATS) + " |", "|---|---|---|---|---|---|" + "---|" * len(FEATS)]
    for specimen in ("half-space", "100 mm block"):
        for fs in uc.RATES:
            for surface in (True, False):
                sel = [r for r in ok if r["specimen"] == specimen and r["fs"] == fs
                       and r["surface"] == surface]
                if not sel:
                    continue
                head = (f"| {specimen} | {fs / 1e3:g} kHz | {'yes' if surface else 'no'} | "
                        f"{len(sel)} | {100 * _rms([r['V_err'] for r in sel]):.3f} / "
                        f"{_rms([r['V_z'] for r in sel]):.1f} |")
                for part in ("curves", "V", "corrections", "total"):
                    cells = []
                    for j in range(len(FEATS)):
                        pc = [r["parts"][part][j] for r in sel]
                        z = [r["z"][part][j] for r in sel]
                        cells.append(f"{100 * _rms(pc):.4f} % \\| {_rms(z):.1f}")
                    lines.append(f"{head} {part} | " + " | ".join(cells) + " |")
                    head = "| | | | | |"
                for part in ("curves", "V", "measurement", "floor 0.2 %"):
                    cells = [f"{100 * float(np.median([r['stated'][part][j] for r in sel])):.4f} %"
                             for j in range(len(FEATS))]
                    lines.append(f"{head} stated: {part} | " + " | ".join(cells) + " |")
    fr = [r["friction"] for r in ok]
    if fr:
        e = np.array([(a - b) for a, b, _ in fr])
        s = np.array([c for _, _, c in fr])
        lines += ["", f"Rail friction (deceleration) from the analysis: mean error "
                  f"{np.mean(e):+.4f} m/s² (rms {_rms(e):.4f}; stated median "
                  f"{np.nanmedian(s):.4f}; true {fr[0][1]:.4f} m/s²)."]
    bad = [r for r in rows if "error" in r]
    if bad:
        lines += ["", "Failed:", ""] + [f"- {r['model']} {r['specimen']} {r['fs']:g} Hz "
                                        f"surface={r['surface']}: {r['error']}" for r in bad]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
