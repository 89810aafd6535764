"""Batch-QC throughput: traces per second of ``labqc qc`` with and without identification and
full-trace refinement, in this process and in local worker processes.

The lot: ``--specimens`` specimens x 3 impacts (0.280/0.285/0.290 m/s) of the Sylomer-like
SRKV foam on 100 mm blocks (finite-element specimen, as in ``labqc demo``), sampled like the
rig (1.2 kHz, 2 µm noise, 16-bit) into labqc trace files (:mod:`labqc.qc.synthetic`). Specs:
the example ``calibration/specs/sylomer-sr110d.toml`` without its ``[identification]`` table
(measured quantities only), as it is (library identification + verification by
re-simulation), and with refinement. Timed: :func:`labqc.qc.evaluate_lot` (analysis,
identification, checks; no files), median of ``--repeats`` warm runs (refinement: fewer);
then one :func:`labqc.qc.run_qc` with the PDF report for the cost of the outputs.

Run: ``python benchmarks/qc.py [--specimens 6] [--repeats 3] [--refine-repeats 1]``
(about 3 minutes with refinement). Results: printed and ``benchmarks/results/qc.md``.

``python benchmarks/qc.py --scale [--repeats 3] [--big-specimens 100]`` (about 15 minutes):
``labqc qc`` at production scale (issue 17). Lots: the demo lot (``labqc demo``'s 9 shots
through the simulated rig) and a synthetic 300-trace lot (100 specimens x 3 impacts, SRKV on
100 mm blocks with a few per cent of scatter, :mod:`labqc.qc.synthetic`), both with the
example spec (identification + verification; ``specimens`` set to the lot's). Backends: in
this process (1 worker), 2 local worker processes, and a 2-worker Dask cluster (processes,
one thread each) that the script starts on 127.0.0.1. Timed: :func:`labqc.qc.run_qc` wall
time without and with the PDF report (register off), after one warm-up run per backend;
demo lot: median of ``--repeats``; 300-trace lot: one run each. Results: printed and
``benchmarks/results/qc-scale.md``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "benchmarks"))  # after the packages (a module there must not shadow one)

from _machine import machine  # noqa: E402

from labqc.qc import evaluate_lot, load_spec, parse_spec, run_qc  # noqa: E402
from labqc.qc.synthetic import write_synthetic_lot  # noqa: E402


def _specs():
    full = load_spec(ROOT / "calibration" / "specs" / "sylomer-sr110d.toml")
    text = full.text.split("[identification]")[0]
    measured = parse_spec(text, source="sylomer-sr110d.toml without [identification]")
    return measured, full


def _time(fn, repeats: int):
    """(median, min, max) wall time of warm runs and the result of the median run."""
    fn()  # warm: numba caches, FE matrices, worker start-up paths
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn()
        runs.append((time.perf_counter() - t0, res))
    runs.sort(key=lambda r: r[0])
    ts = [t for t, _ in runs]
    return statistics.median(ts), ts[0], ts[-1], runs[(len(runs) - 1) // 2][1]


def _bench_foams(n: int) -> dict[str, dict[str, float]]:
    """``n`` specimens of the SRKV foam with a few per cent of scatter between them."""
    return {f"S{k + 1}": {"E_inf": 165e3 * (1 + 0.01 * ((k % 3) - 1)),
                          "gamma": 0.97 + 0.001 * ((k % 5) - 2),
                          "tau": 0.76 * (1 + 0.03 * ((k % 4) - 1.5))} for k in range(n)}


def scale(args) -> None:
    """The production-scale matrix: lots x backends x with/without PDF (module docstring)."""
    from distributed import LocalCluster

    from labqc.qc.demo import DEMO_SPEC_TOML, run_demo

    info = machine("scipy", "numba", "h5py", "matplotlib", "distributed")
    print(info)
    tmp = Path(tempfile.mkdtemp(prefix="labqc-bench-qc-scale-"))
    t0 = time.perf_counter()
    demo = run_demo(tmp / "demo", workers=2)  # also warms numba caches and the FE matrices
    print(f"demo lot made in {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    files = write_synthetic_lot(tmp / "big", _bench_foams(args.big_specimens), thickness=0.1,
                                lot_id="BIG")
    t_write = time.perf_counter() - t0
    print(f"{len(files)}-trace lot written in {t_write:.1f} s")
    lots = [("demo", demo.lot, parse_spec(DEMO_SPEC_TOML, source="sylomer-sr110d.toml"),
             len(demo.traces), args.repeats),
            (f"synthetic {len(files)}", tmp / "big", parse_spec(
                DEMO_SPEC_TOML.replace("specimens = 3", f"specimens = {args.big_specimens}", 1),
                source=f"sylomer-sr110d.toml, specimens = {args.big_specimens}"), len(files), 1)]
    rows = []

    def run_backend(bname, opts):
        run_qc(demo.lot, lots[0][2], out=tmp / "warm" / "w.pdf", register=None, pdf=False,
               **opts)  # warm-up: worker start-up, imports, caches
        for lname, lot, spec, n, reps in lots:
            runs = {False: [], True: []}  # (wall, report_s, result) of every run
            for pdf in (False, True):
                for _ in range(reps):
                    t0 = time.perf_counter()
                    res = run_qc(lot, spec, out=tmp / "out" / f"{lname[:4]}.pdf",
                                 register=None, pdf=pdf, **opts)
                    wall = time.perf_counter() - t0
                    rep = res.provenance.get("timing", {}).get("report_s", 0.0)
                    runs[pdf].append((wall, rep, res))
            wall0 = statistics.median(w for w, _, _ in runs[False])
            wall1 = statistics.median(w for w, _, _ in runs[True])
            rep = statistics.median(r for _, r, _ in runs[True])
            rest = statistics.median(w - r for w, r, _ in runs[True])  # same runs
            res0 = runs[False][-1][2]
            rows.append((lname, n, bname, res0.provenance.get("workers"), wall0, wall1, rep,
                         rep / rest, n / wall0, res0.verdict))
            print(f"{lname:<14} {bname:<30} without PDF {wall0:7.2f} s, with PDF "
                  f"{wall1:7.2f} s (report {rep:6.2f} s = {rep / rest:.2f} x the rest of "
                  f"that run); {n / wall0:.1f} traces/s; verdict {res0.verdict}",
                  flush=True)

    # the local backends first, with no cluster running: a LocalCluster keeps threads in this
    # process, and a process with threads draws the report in one process (no fork), which
    # is not what `labqc qc --workers N` does
    for bname, opts in (("in this process", {"workers": 1}),
                        ("2 local processes", {"workers": 2})):
        run_backend(bname, opts)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        run_backend("Dask, 2 workers on 127.0.0.1", {"scheduler": cluster.scheduler_address})
    lines = ["# labqc qc at production scale (benchmarks/qc.py --scale)", "", info, "",
             f"run_qc wall time, register off; after one warm-up run per backend; demo lot: "
             f"median of {args.repeats}, {lots[1][0]}: one run. 'report' is "
             "provenance.timing.report_s of the runs with the PDF, 'report / rest' its ratio to "
             "the rest of the same run. Writing the synthetic lot (not timed): "
             f"{t_write:.0f} s.", "",
             "| lot | traces | backend | workers | without PDF [s] | with PDF [s] | "
             "report [s] | report / rest | traces/s (no PDF) | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.2f} | {r[5]:.2f} | "
                     f"{r[6]:.2f} | {r[7]:.2f} | {r[8]:.1f} | {r[9]} |")
    path = ROOT / "benchmarks" / "results" / "qc-scale.md"
    path.parent.mkdir(exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specimens", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--refine-repeats", type=int, default=1)
    ap.add_argument("--no-refine", action="store_true", help="skip the refinement runs")
    ap.add_argument("--scale", action="store_true",
                    help="the production-scale matrix instead (demo and 300-trace lots, local "
                         "1/2 workers and a 2-worker Dask cluster, with and without PDF)")
    ap.add_argument("--big-specimens", type=int, default=100,
                    help="specimens of the large synthetic lot (--scale; 3 impacts each)")
    args = ap.parse_args()
    if args.scale:
        scale(args)
        return
    print(machine("scipy", "numba", "h5py", "matplotlib"))
    tmp = Path(tempfile.mkdtemp(prefix="labqc-bench-qc-"))
    lot = tmp / "lot"
    t0 = time.perf_counter()
    files = write_synthetic_lot(lot, _bench_foams(args.specimens), thickness=0.1,
                                lot_id="BENCH")
    print(f"lot: {len(files)} traces ({args.specimens} specimens x 3), written in "
          f"{time.perf_counter() - t0:.1f} s")
    measured, full = _specs()
    n = len(files)
    rows = []
    configs = [("measured quantities only", measured, None, args.repeats),
               ("identification (library) + verification", full, False, args.repeats)]
    if not args.no_refine:
        configs.append(("identification + refinement + verification", full, True,
                        args.refine_repeats))
    for label, spec, refine, reps in configs:
        for workers in (1, 2):
            med, lo, hi, res = _time(lambda s=spec, r=refine, w=workers: evaluate_lot(
                lot, s, workers=w, refine=r), reps)
            t = res.provenance["timing"]
            rows.append((label, workers, med, lo, hi, n / med, t.get("analysis_s", 0.0),
                         t.get("identification_s", 0.0), res.verdict))
            print(f"{label:<45} workers={workers}: {med:7.2f} s (min {lo:.2f}, max {hi:.2f}) "
                  f"= {n / med:6.2f} traces/s; analysis {t.get('analysis_s', 0):.2f} s, "
                  f"identification {t.get('identification_s', 0):.2f} s; verdict {res.verdict}")
    t0 = time.perf_counter()
    res = run_qc(lot, full, out=tmp / "out" / "bench.pdf", register=None, workers=2)
    t_pdf = time.perf_counter() - t0
    print(f"run_qc with PDF, JSON, CSV (identification, 2 workers): {t_pdf:.2f} s, "
          f"{Path(res.outputs['pdf']).stat().st_size / 1e6:.2f} MB PDF")
    out = ROOT / "benchmarks" / "results" / "qc.md"
    out.parent.mkdir(exist_ok=True)
    lines = ["# QC throughput (benchmarks/qc.py)", "", machine("scipy", "numba", "h5py",
                                                              "matplotlib"), "",
             f"Lot: {n} traces ({args.specimens} specimens x 3 impacts), SRKV on 100 mm "
             "blocks (FE), 1.2 kHz. Time of evaluate_lot (no files), median of warm runs.", "",
             "| spec | workers | median [s] | min–max [s] | traces/s | analysis [s] | "
             "identification [s] | verdict |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.2f} | {r[3]:.2f}–{r[4]:.2f} | {r[5]:.2f} | "
                     f"{r[6]:.2f} | {r[7]:.2f} | {r[8]} |")
    lines += ["", f"run_qc with the PDF report, JSON and CSV (identification, 2 workers): "
                  f"{t_pdf:.2f} s."]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
