"""Half-space impact solver: run time against error, with two peers in the same process.

For each model (at Π_τθ = 1 and a mid shape parameter) and several ``tol``:
- labqc fast path (Dirichlet series, numba, adaptive steps);
- the O(n²) reference path (exact convolution with closed-form ∫J, same steps);
- the smooth fitting mode (``labqc.solvers.smooth``) planned at τ 10 % off;
- a straightforward vectorised-numpy implementation (``numpy_peer.py``: Prony elements,
  fixed step), swept over its step count.
Error = max over u_max, a_max, t_contact (relative) and v_final (relative to V) against a
converged run (fast path, tol = 1e-7). Times: median of repeats, warm (numba compiled).

Usage: ``python benchmarks/solver.py [--quick]``; writes ``benchmarks/results/solver.md``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from numpy_peer import simulate_numpy  # noqa: E402

from labqc.materials import material  # noqa: E402
from labqc.solvers import Impactor, hertz_scales, simulate  # noqa: E402
from labqc.solvers.smooth import simulate_smooth, smooth_plan  # noqa: E402

R, M, V, E = 0.025, 6.28, 0.285, 165e3
IMP = Impactor(R=R, M=M, V=V)
THETA = hertz_scales(R, M, V, E).theta
MODELS = {
    "MX": dict(E=E, tau=THETA),
    "SLS": dict(E0=E, alpha=0.9, tau=THETA),
    "PL": dict(E0=E, beta=0.5, tau=THETA),
    "SRKV": dict(E_inf=E, gamma=0.9, tau=THETA),
    "LOG": dict(E0=E, lam=5.0, tau=THETA),
}


from _machine import machine as _machine  # noqa: E402  (benchmarks/ is on sys.path)


def machine() -> str:
    """Date, CPU, versions (benchmarks/_machine.py)."""
    return _machine('scipy', 'numba')


def timed(fn, repeats):
    fn()  # warm
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def err(vals, ref):
    u, a, vf, tc = vals
    return max(abs(u / ref[0] - 1), abs(a / ref[1] - 1), abs(vf - ref[2]) / V,
               abs(tc / ref[3] - 1))


def feats(r):
    return (r.u_max, r.a_max, r.v_final, r.t_contact)


def main(quick=False):
    tols = [1e-2, 1e-3, 1e-4] if quick else [1e-2, 1e-3, 1e-4, 1e-5]
    peer_steps = [50, 100, 200] if quick else [50, 100, 200, 400, 800]
    reps = 5 if quick else 15
    lines = [f"Machine: {machine()}", "",
             "| model | solver | setting | error | time [ms] | steps |",
             "|---|---|---|---|---|---|"]
    summary = []
    for name, params in MODELS.items():
        mat = material(name, **params)
        ref = feats(simulate(mat, IMP, tol=1e-7))
        peer = []
        for n in peer_steps:
            tp, out = timed(lambda n=n, mat=mat: simulate_numpy(mat, R, M, V, n_steps_per_theta=n,
                                                       nodes_per_radius=max(20, n // 5)), 3)
            peer.append((err(out, ref), tp))
            lines.append(f"| {name} | numpy peer | {n} steps/θ | {peer[-1][0]:.2e} | "
                         f"{tp * 1e3:.2f} | {n} per θ |")
        for tol in tols:
            tf, rf = timed(lambda tol=tol, mat=mat: simulate(mat, IMP, tol=tol), reps)
            tr, rr = timed(lambda tol=tol, mat=mat: simulate(mat, IMP, tol=tol,
                                                             method="convolution"),
                           max(3, reps // 5))
            ef, er = err(feats(rf), ref), err(feats(rr), ref)
            lines.append(f"| {name} | labqc fast | tol={tol:.0e} | {ef:.2e} | {tf * 1e3:.3f} | "
                         f"{rf.settings['n_steps']} |")
            lines.append(f"| {name} | O(n²) reference | tol={tol:.0e} | {er:.2e} | "
                         f"{tr * 1e3:.3f} | {rr.settings['n_steps']} |")
            # smooth fitting mode, planned at tau 10 % off (a fit's situation)
            plan = smooth_plan(material(name, **{**params, "tau": 0.9 * params["tau"]}), IMP,
                               tol=tol)
            ts_, rs_ = timed(lambda mat=mat, plan=plan: simulate_smooth(mat, IMP, plan), reps)
            lines.append(f"| {name} | labqc smooth (plan at 0.9 τ) | tol={tol:.0e} | "
                         f"{err(feats(rs_), ref):.2e} | {ts_ * 1e3:.3f} | "
                         f"{rs_.settings['n_steps']} |")
            # numpy peer time at the same error: log-log interpolation over its sweep
            pe = np.array([p[0] for p in peer])
            pt = np.array([p[1] for p in peer])
            order = np.argsort(pe)
            if pe.min() <= ef <= pe.max():
                tpeer = float(np.exp(np.interp(np.log(ef), np.log(pe[order]),
                                               np.log(pt[order]))))
                peer_txt = f"{tpeer / tf:.0f}x"
            elif ef < pe.min():
                peer_txt = f">{pt.max() / tf:.0f}x (peer never reaches this error)"
            else:
                peer_txt = f"<{pt.min() / tf:.0f}x"
            summary.append(f"| {name} | {tol:.0e} | {ef:.1e} | {tf * 1e3:.3f} | "
                           f"{tr / tf:.1f}x | {peer_txt} |")
    out = "\n".join(lines)
    out += ("\n\nSummary (speed-up of the fast path over each peer at the same accuracy):\n\n"
            "| model | tol | error | fast [ms] | vs O(n²) | vs numpy |\n|---|---|---|---|---|---|\n"
            + "\n".join(summary) + "\n")
    print(out)
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "solver.md").write_text(out)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
