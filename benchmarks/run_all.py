"""Regenerate every benchmark table and figure of labqc into ``benchmarks/results/``.

Usage::

    python benchmarks/run_all.py [--quick] [--only NAME[,NAME...]] [--skip NAME[,NAME...]]
                                 [--list]

Each benchmark is its own script (runnable alone, see ``benchmarks/README.md``) and runs here
in its own interpreter, one after the other (never two at once: timings on a shared
2-core machine are compared within one script's run, not across scripts). A script that
writes its own Markdown file (``results/<name>.md``) keeps doing so; what a script prints
goes to ``results/logs/<name>.log``. ``results/run_all.md`` records, for the run, the
machine, the versions, the date, and per script the command, its wall time and exit status.
A failing script is reported and the others still run; the exit status is non-zero if any
failed. None of this is part of the test suite.

``--quick`` passes each script its quick settings (a few minutes instead of ~20) for a
smoke run; the published tables come from full runs, so a quick run moves what the scripts
wrote into ``results/quick/`` and puts the published files back.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))

from _machine import machine  # noqa: E402

#: name -> (full arguments, quick arguments, what it regenerates, full wall time measured on
#: the quiet 2-core VM, 2026-12-12: 21 min in all)
BENCHMARKS: dict[str, tuple[list[str], list[str], str, str]] = {
    "solver": ([], ["--quick"], "results/solver.md", "40 s"),
    "materials": (["--out", "results/materials.md"],
                  ["--repeats", "3", "--out", "results/materials.md"],
                  "results/materials.md", "2 s"),
    "signal_analysis": ([], ["--quick"], "results/signal.md, results/signal_window.png",
                        "1 min"),
    "acquisition": ([], ["--seconds", "2", "--repeats", "2"], "logs/acquisition.log", "16 s"),
    "fe": (["--out", "results/fe.md"], ["--repeats", "2", "--out", "results/fe.md"],
           "results/fe.md", "16 s"),
    "library": ([], ["--points", "60", "--layer-points", "20", "--no-scaling"],
                "results/library.md", "3 min"),
    "identify": ([], ["--quick", "--n", "3", "--repeats", "5"], "results/identify.md",
                 "35 s"),
    "qc": ([], ["--specimens", "3", "--repeats", "1", "--no-refine"], "results/qc.md",
           "2 min"),
    "pipeline": ([], ["--quick"], "results/pipeline.md, results/pipeline_pareto.png",
                 "9 min"),
    "stress": ([], [], "results/stress.md", "30 s"),
    "profile_pipeline": ([], ["--quick"], "results/profile.md", "3 min"),
    # added 2026-12-17: times measured by the scripts that day, "~" an estimate
    "command_latency": ([], ["--n", "10"], "logs/command_latency.log", "~20 s"),
    "sensor_drivers": ([], ["--samples", "100000", "--repeats", "2", "--n", "10"],
                       "logs/sensor_drivers.log", "~1 min"),
    "trace_file": ([], [], "logs/trace_file.log", "~10 s"),
    "rig": ([], ["--quick"], "logs/rig.log", "2.5 min"),
    "window_accuracy": ([], ["--quick", "--rates", "1200,5000"], "results/window_accuracy.md",
                        "18 min"),
    "uncertainty_coverage": (["--refine", "--seed-offset", "2", "--workers", "2"],
                             ["--quick", "--features-only"],
                             "results/uncertainty_coverage.md", "2 min"),
    "report": ([], ["--repeats", "1"], "results/report.md", "~10 min"),
}


def _names(arg: str | None) -> list[str]:
    if not arg:
        return []
    out = [a.strip() for a in arg.split(",") if a.strip()]
    bad = [a for a in out if a not in BENCHMARKS]
    if bad:
        raise SystemExit(f"unknown benchmark(s) {', '.join(bad)}; known: "
                         f"{', '.join(BENCHMARKS)}")
    return out


def _keep_published(published: dict[Path, bytes]) -> None:
    """Move files a quick run wrote into results/ to results/quick/ and restore the
    published ones."""
    quick = RESULTS / "quick"
    for p in RESULTS.iterdir():
        if not p.is_file() or published.get(p) == p.read_bytes():
            continue
        quick.mkdir(exist_ok=True)
        p.replace(quick / p.name)
        if p in published:
            p.write_bytes(published[p])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="each script's quick settings")
    ap.add_argument("--only", default=None, help="comma-separated names to run")
    ap.add_argument("--skip", default=None, help="comma-separated names to leave out")
    ap.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    a = ap.parse_args(argv)
    if a.list:
        for name, (_, _, what, typ) in BENCHMARKS.items():
            print(f"{name:18s} {typ:>7s}  -> {what}")
        return 0
    names = _names(a.only) or list(BENCHMARKS)
    skip = set(_names(a.skip))
    names = [n for n in names if n not in skip]
    (RESULTS / "logs").mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), env.get("PYTHONPATH", "")])
    head = machine("scipy", "numba", "h5py")
    print(head, flush=True)
    rows = []
    t_all = time.perf_counter()
    published = {p: p.read_bytes() for p in RESULTS.iterdir() if p.is_file()}
    for name in names:
        full, quick, what, _ = BENCHMARKS[name]
        args = quick if a.quick else full
        cmd = [sys.executable, str(HERE / f"{name}.py"), *args]
        log = RESULTS / "logs" / f"{name}.log"
        print(f"-> {name} {' '.join(args)}", flush=True)
        t0 = time.perf_counter()
        with open(log, "w") as fh:
            rc = subprocess.call(cmd, cwd=HERE, env=env, stdout=fh, stderr=subprocess.STDOUT)
        dt = time.perf_counter() - t0
        if a.quick:
            _keep_published(published)
        status = "ok" if rc == 0 else f"FAILED (exit {rc}; see logs/{name}.log)"
        print(f"   {status} in {dt:.0f} s", flush=True)
        rows.append((name, " ".join(args) or "(defaults)", what, dt, status))
    total = time.perf_counter() - t_all
    lines = ["# Benchmark run (`benchmarks/run_all.py" + (" --quick" if a.quick else "") + "`)",
             "", f"Machine: {head}", "",
             f"Total wall time: {total / 60:.1f} min" + (" (quick settings: smoke run, not "
                                                        "the published figures)"
                                                        if a.quick else ""), "",
             "| benchmark | arguments | regenerates | wall time | status |",
             "|---|---|---|---|---|"]
    for name, args, what, dt, status in rows:
        lines.append(f"| `{name}.py` | `{args}` | {what} | {dt:.0f} s | {status} |")
    out = RESULTS / ("run_all_quick.md" if a.quick else "run_all.md")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    return 0 if all(r[4] == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
