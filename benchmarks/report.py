"""Cost of the PDF lot report against the rest of ``labqc qc``: the demo lot and a synthetic
300-trace lot (100 specimens x 3 impacts), report drawn in 1 and 2 processes.

Demo lot: ``labqc demo``'s 9 shots through the simulated rig; timed: :func:`labqc.qc.run_qc`
without the PDF (analysis, identification + verification, JSON, CSV) and
:func:`labqc.report.write_report` with ``workers=1`` and ``workers=2``, medians of
``--repeats`` warm runs. The 300-trace lot: the Sylomer-like SRKV foam on 100 mm blocks with a
few per cent of scatter between specimens (:mod:`labqc.qc.synthetic`), the example spec with
``specimens = 100``; timed: one ``run_qc`` with identification, verification and the PDF (2
workers) after a warm-up run on the demo lot, and the report alone in 1 and 2 processes.

The command ``labqc qc`` is timed too, with ``--no-pdf`` and with the PDF (process start and
imports included), in ``--cli-pairs`` alternating pairs: the report's cost relative to the
rest is the median of the pairs' ratios (a slow spell of a shared machine hits both runs of a
pair). Run: ``python benchmarks/report.py [--repeats 3] [--specimens 100]``
(about 5 minutes on an idle 2-core machine).
Results: printed and ``benchmarks/results/report.md``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "benchmarks"))  # after the packages (a module there must not shadow one)

from _machine import machine  # noqa: E402

from labqc.qc import parse_spec, run_qc  # noqa: E402
from labqc.qc.demo import DEMO_SPEC_TOML, run_demo  # noqa: E402
from labqc.qc.synthetic import write_synthetic_lot  # noqa: E402
from labqc.report import write_report  # noqa: E402


def _cpu() -> float:
    """CPU seconds of this process and its finished children (worker processes)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _median(fn, repeats: int) -> tuple[float, float, float, float]:
    """(median, min, max) wall time [s] and median CPU time [s] of ``repeats`` runs (CPU time
    hardly depends on what else the machine runs; wall time does)."""
    ts, cs = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), _cpu()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(_cpu() - c0)
    return statistics.median(ts), min(ts), max(ts), statistics.median(cs)


def _pages(pdf: Path) -> int:
    from pypdf import PdfReader

    return len(PdfReader(str(pdf)).pages)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cli-pairs", type=int, default=10,
                    help="alternating runs of labqc qc without / with the PDF")
    ap.add_argument("--specimens", type=int, default=100)
    ap.add_argument("--lot", help="folder of the large lot (written once, reused after)")
    args = ap.parse_args()
    info = machine("scipy", "numba", "matplotlib", "pypdf")
    print(info)
    tmp = Path(tempfile.mkdtemp(prefix="labqc-bench-report-"))
    lines = ["# Report cost (benchmarks/report.py)", "", info, ""]

    # ---- demo lot
    d = run_demo(tmp / "demo", workers=2)  # also warms numba caches and the FE matrices
    spec = parse_spec(DEMO_SPEC_TOML, source="sylomer-sr110d.toml")

    def qc_rest():
        return run_qc(d.lot, spec, rig=d.rig, out=tmp / "demo" / "q.pdf", pdf=False,
                      register=None, workers=2)

    res = qc_rest()
    rest = _median(qc_rest, args.repeats)
    rep = {w: _median(lambda w=w: write_report(res, tmp / "demo" / f"r{w}.pdf", workers=w),
                      args.repeats) for w in (1, 2)}
    n_pages = _pages(tmp / "demo" / "r2.pdf")
    # the command as a user runs it: labqc qc with and without the PDF (process start and
    # imports included, as in issue 17's measurement)
    cmd = [sys.executable, "-m", "labqc.cli", "qc", str(d.lot), "--spec", str(d.spec), "--rig",
           str(d.rig), "--register", "none", "--quiet", "--out", str(tmp / "demo" / "c.pdf")]

    def cli(extra):
        subprocess.run(cmd + extra, check=True, capture_output=True, timeout=600)

    # alternating pairs (without, with the PDF): a slow spell of the machine then hits both
    # runs of a pair, not all runs of one kind; the ratio is the median of the pairs' ratios
    runs_no, runs_pdf, pair_ratios = [], [], []
    for _ in range(args.cli_pairs):
        runs_no.append(_median(lambda: cli(["--no-pdf"]), 1))
        runs_pdf.append(_median(lambda: cli([]), 1))
        pair_ratios.append((runs_pdf[-1][0] - runs_no[-1][0]) / runs_no[-1][0])

    def summary(runs):
        w = [r[0] for r in runs]
        return statistics.median(w), min(w), max(w), statistics.median(r[3] for r in runs)

    cli_no, cli_pdf = summary(runs_no), summary(runs_pdf)
    cli_ratio = statistics.median(pair_ratios)
    print(f"labqc qc (command, {args.cli_pairs} alternating pairs): {cli_no[0]:.2f} s without "
          f"PDF, {cli_pdf[0]:.2f} s with (medians); report cost / rest: median of the pairs "
          f"{cli_ratio:.2f} (pairs {min(pair_ratios):.2f}-{max(pair_ratios):.2f})")
    print(f"demo lot (9 traces, {n_pages} pages): qc without PDF {rest[0]:.2f} s "
          f"(CPU {rest[3]:.2f} s); report 1 process {rep[1][0]:.2f} s (CPU {rep[1][3]:.2f} s), "
          f"2 processes {rep[2][0]:.2f} s (CPU {rep[2][3]:.2f} s); wall ratio report/rest "
          f"{rep[1][0] / rest[0]:.2f} (1 process), {rep[2][0] / rest[0]:.2f} (2)")
    load = os.getloadavg()[0]
    lines += ["## Demo lot (9 traces)", "",
              f"Median of {args.repeats} warm runs (min–max).", "",
              f"Load average at the start: {load:.1f} on {os.cpu_count()} cores.", "",
              "| step | wall [s] | min–max [s] | CPU [s] |", "|---|---|---|---|",
              f"| run_qc without PDF (2 workers) | {rest[0]:.2f} | {rest[1]:.2f}–{rest[2]:.2f} | "
              f"{rest[3]:.2f} |",
              f"| write_report, 1 process ({n_pages} pages) | {rep[1][0]:.2f} | "
              f"{rep[1][1]:.2f}–{rep[1][2]:.2f} | {rep[1][3]:.2f} |",
              f"| write_report, 2 processes | {rep[2][0]:.2f} | {rep[2][1]:.2f}–{rep[2][2]:.2f} | "
              f"{rep[2][3]:.2f} |",
              f"| `labqc qc --no-pdf` (command, 2 workers) | {cli_no[0]:.2f} | "
              f"{cli_no[1]:.2f}–{cli_no[2]:.2f} | {cli_no[3]:.2f} |",
              f"| `labqc qc` with the PDF (command) | {cli_pdf[0]:.2f} | "
              f"{cli_pdf[1]:.2f}–{cli_pdf[2]:.2f} | {cli_pdf[3]:.2f} |",
              "", f"In process: report / rest of qc = {rep[1][0] / rest[0]:.2f} (1 process), "
                  f"{rep[2][0] / rest[0]:.2f} (2 processes); CPU: {rep[1][3] / rest[3]:.2f}. "
                  f"Command ({args.cli_pairs} alternating pairs): report cost / rest of "
                  f"`labqc qc` = {cli_ratio:.2f} (median of the pairs, "
                  f"{min(pair_ratios):.2f}-{max(pair_ratios):.2f}; CPU: "
                  f"{(cli_pdf[3] - cli_no[3]) / cli_no[3]:.2f}). "
                  f"Report CPU per page: {rep[1][3] / n_pages:.3f} s (1 process), "
                  f"{rep[2][3] / n_pages:.3f} s (2 processes).",
              ""]

    # ---- 300-trace lot
    foams = {}
    for k in range(args.specimens):  # a few per cent of scatter between specimens
        foams[f"S{k + 1}"] = {"E_inf": 165e3 * (1 + 0.01 * ((k % 3) - 1)),
                              "gamma": 0.97 + 0.001 * ((k % 5) - 2),
                              "tau": 0.76 * (1 + 0.03 * ((k % 4) - 1.5))}
    big_dir = Path(args.lot) if args.lot else tmp / "big"
    t0 = time.perf_counter()
    files = sorted(big_dir.glob("*.h5"))
    if len(files) != 3 * args.specimens:
        files = write_synthetic_lot(big_dir, foams, thickness=0.1, lot_id="BIG-300")
    t_write = time.perf_counter() - t0
    big_spec = parse_spec(DEMO_SPEC_TOML.replace("specimens = 3", f"specimens = "
                                                                  f"{args.specimens}", 1),
                          source="sylomer-sr110d.toml, specimens = 100")
    t0, c0 = time.perf_counter(), _cpu()
    big = run_qc(big_dir, big_spec, out=tmp / "big-out" / "big.pdf", register=None,
                 workers=2)
    total, total_cpu = time.perf_counter() - t0, _cpu() - c0
    t = dict(big.provenance["timing"])  # a copy: the next write_report overwrites report_s
    pages = _pages(Path(big.outputs["pdf"]))
    size = Path(big.outputs["pdf"]).stat().st_size / 1e6
    rep1 = _median(lambda: write_report(big, tmp / "big-out" / "r1.pdf", workers=1), 1)
    rep2 = _median(lambda: write_report(big, tmp / "big-out" / "r2.pdf", workers=2), 1)
    print(f"{len(files)}-trace lot written in {t_write:.1f} s; run_qc with identification, "
          f"verification and PDF (2 workers): {total:.1f} s (evaluation "
          f"{t.get('total_s', float('nan')):.1f} s, report {t.get('report_s', float('nan')):.1f}"
          f" s, {pages} pages, {size:.1f} MB), CPU {total_cpu:.1f} s; report alone: 1 process "
          f"{rep1[0]:.1f} s (CPU {rep1[3]:.1f} s), 2 processes {rep2[0]:.1f} s (CPU "
          f"{rep2[3]:.1f} s); verdict {big.verdict}")
    lines += [f"## {len(files)}-trace lot ({args.specimens} specimens × 3 impacts)", "",
              f"Load average before this lot: {os.getloadavg()[0]:.1f}.", "",
              "| step | wall [s] | CPU [s] |", "|---|---|---|",
              f"| run_qc: identification + verification + PDF, 2 workers (total) | {total:.1f} | "
              f"{total_cpu:.1f} |",
              f"| of which evaluation (analysis, identification, verification) | "
              f"{t.get('total_s', float('nan')):.1f} | |",
              f"| of which the report, 2 processes ({pages} pages, {size:.1f} MB) | "
              f"{t.get('report_s', float('nan')):.1f} | |",
              f"| the report alone, 1 process | {rep1[0]:.1f} | {rep1[3]:.1f} |",
              f"| the report alone, 2 processes | {rep2[0]:.1f} | {rep2[3]:.1f} |", "",
              f"Verdict {big.verdict}. Report CPU per page: {rep1[3] / pages:.3f} s (1 process), "
              f"{rep2[3] / pages:.3f} s (2 processes). Writing the synthetic lot (not timed "
              f"above): {t_write:.0f} s."]
    out = ROOT / "benchmarks" / "results" / "report.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
