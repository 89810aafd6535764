"""The master-curve tables' solver error against their stated tolerance (issue 15).

A table's node values were computed at the table's tolerance ``tol`` (half-space 1e-5, FE
1e-3), and the lookup states ``tol × |value|`` as their error (plus the interpolation
estimate). This measures what the nodes' error really is: at ``--nodes`` random nodes of
each table the builder's own point evaluation (``evaluate_point``, the generation's physics)
at the table's tol is compared with the same at a tighter reference tolerance (half-space
1e-7, FE tol/10), per response, as a multiple of ``tol × |value|``. The table gives the
median, the 95th percentile and the largest ratio; the factors printed below it are the
largest ratios rounded up (what a constant per-table factor on the tolerance term would need
to cover every sampled node; the 95th percentiles are 10-100x the medians for several
tables, so such a factor would over-state most of the table: not applied, see
benchmarks/README.md).

Usage: ``python benchmarks/library_solver_error.py [--nodes 30] [--workers 2]
[--tables halfspace/LOG,...]``; writes ``benchmarks/results/library_solver_error.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))
from _machine import machine  # noqa: E402


def _node(args):
    from labqc.library.builder import BuildSettings, evaluate_point

    model, kind, shape, chi, nu, pi, tol, ref_tol = args
    s = BuildSettings()
    st_a, a, _, _ = evaluate_point(model, kind, shape, chi, nu, pi, tol, s)
    if st_a != 0:
        return None
    st_b, b, _, _ = evaluate_point(model, kind, shape, chi, nu, pi, ref_tol, s)
    if st_b != 0:
        return None
    return [abs(x - y) / (tol * abs(y)) if y != 0 else math.nan for x, y in zip(a, b, strict=True)]


def main() -> None:
    from labqc.library import load_library
    from labqc.library.groups import RESPONSES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tables", default="")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", default=str(_HERE / "results" / "library_solver_error.md"))
    args = ap.parse_args()
    lib = load_library()
    tids = [t for t in (args.tables.split(",") if args.tables else lib.table_ids)]
    rng = np.random.default_rng(args.seed)
    jobs, owner = [], []
    for tid in tids:
        t = lib.file.tables[tid]
        spec = t.spec
        ok = np.flatnonzero(t.status.ravel() == 0)
        pick = rng.choice(ok, size=min(args.nodes, ok.size), replace=False)
        ref_tol = 1e-7 if spec.kind == "halfspace" else spec.tol / 10
        for flat in pick:
            idx = np.unravel_index(int(flat), spec.shape)
            v = {a.name: a.values[i] for a, i in zip(spec.axes, idx, strict=True)}
            jobs.append((spec.model, spec.kind, v.get("shape"), v.get("chi", 0.0),
                         v.get("nu", 0.0), v["Pi_tau_theta"], spec.tol, ref_tol))
            owner.append(tid)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        res = list(pool.map(_node, jobs, chunksize=1))
    lines = ["# The master-curve tables' solver error against their tolerance", "",
             machine("scipy", "numba"), "",
             f"{args.nodes} random nodes per table (seed {args.seed}), node value at the "
             "table's tol against the builder's evaluation at a tighter tolerance (half-space "
             "1e-7, FE tol/10); |difference| / (tol·|value|): median / 95th percentile / "
             f"largest. {time.perf_counter() - t0:.0f} s.", "",
             "| table | tol | nodes | " + " | ".join(RESPONSES) + " |",
             "|---|---|---|" + "---|" * len(RESPONSES)]
    factors = {}
    for tid in tids:
        rows = np.array([r for r, o in zip(res, owner, strict=True) if o == tid and r is not None])
        if rows.size == 0:
            continue
        cells = []
        fac = {}
        for j, r in enumerate(RESPONSES):
            x = rows[:, j][np.isfinite(rows[:, j])]
            cells.append(f"{np.median(x):.2f} / {np.quantile(x, 0.95):.2f} / {x.max():.2f}")
            fac[r] = float(max(1.0, math.ceil(x.max() * 2) / 2))
        factors[tid] = fac
        lines.append(f"| {tid} | {lib.file.tables[tid].spec.tol:g} | {rows.shape[0]} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Factors (largest ratio rounded up to 0.5, at least 1):", "", "```text"]
    lines += [f"{tid}: " + ", ".join(f"{k} {v:g}" for k, v in f.items())
              for tid, f in factors.items()]
    lines += ["```"]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
