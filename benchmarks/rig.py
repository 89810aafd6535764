"""labqc rig at the simulated reference rig: verdict latency per shot, and cold start-ups.

``python benchmarks/rig.py [--specimens 3] [--shots 3] [--cold 5] [--quick]``

1. **Latency** (issue 18): a :class:`labqc.station.RigSession` fires a lot on ``sim://`` at the
   real pace (``realtime=1``: the CPU is idle while the sled moves, as at the rig) on the
   reference rig file (100 mm block) with the repository's spec, once library-only (the
   spec's ``refine = false``) and once with refinement (``--refine``: in a background process).
   ``latency_s`` is end of recording (the last data block read) -> verdict printed, by
   ``time.perf_counter``; for refinement also end of recording -> refined record. Median
   over the shots after the first, and the max.
2. **Cold start-up**: separate processes, interleaved (bare, analyse, identify, qc --help),
   ``--cold`` rounds; median and the ratio to the bare ``python -c "import numpy, scipy,
   h5py, numba"`` of the same run.
"""

from __future__ import annotations

import argparse
import io
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _machine import machine as _machine  # noqa: E402

RIG = ROOT / "calibration" / "rig-reference.toml"
SPEC = ROOT / "calibration" / "specs" / "sylomer-sr110d.toml"


def session_latency(lot_dir: Path, specimens: int, shots: int, refine: bool) -> dict:
    from labqc.station import Plan, RigSession, SessionConfig
    from labqc.station.console import Console

    plan = Plan(lot="BENCH", operator="benchmark", specimens=tuple(
        f"S{k + 1}" for k in range(specimens)), shots_per_specimen=shots)
    out = Console(quiet=True, stdout=io.StringIO())  # keeps the records, prints nothing
    t0 = time.perf_counter()
    s = RigSession(SessionConfig(port="sim://laser?realtime=1", rig=RIG, spec=SPEC,
                                 lot_dir=lot_dir, plan=plan, refine=refine or None), out)
    s.run()
    wall = time.perf_counter() - t0
    shots_ = [r for r in out.records if r["type"] == "shot"]
    ref = [r for r in out.records if r["type"] == "refinement"]
    lot = out.records[-1]
    lat = [r["latency_s"] for r in shots_]
    return {"latency": lat, "refined": [r["latency_s"] for r in ref],
            "verdicts": [r["verdict"] for r in shots_], "lot": lot["verdict"],
            "lot_reasons": lot["reasons"],
            "lot_s": lot["time_s"], "wall": wall}


def _cmd(args: list[str]) -> list[str]:
    exe = shutil.which("labqc")
    return [exe, *args] if exe else [sys.executable, "-m", "labqc.cli", *args]


def cold_startups(trace: Path, rounds: int) -> dict[str, list[float]]:
    cases = {
        "bare import numpy, scipy, h5py, numba": [sys.executable, "-c",
                                                  "import numpy, scipy, h5py, numba"],
        "labqc analyse TRACE": _cmd(["analyse", str(trace)]),
        "labqc identify TRACE": _cmd(["identify", str(trace), "--model", "SRKV", "--Y",
                                      "165e3"]),
        "labqc qc --help": _cmd(["qc", "--help"]),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for k, c in cases.items():
            t0 = time.perf_counter()
            subprocess.run(c, check=True, capture_output=True)
            times[k].append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specimens", type=int, default=3)
    ap.add_argument("--shots", type=int, default=3)
    ap.add_argument("--cold", type=int, default=5, help="cold start-up rounds (>= 5)")
    ap.add_argument("--quick", action="store_true", help="2 x 2 shots, 3 cold rounds")
    a = ap.parse_args()
    if a.quick:
        a.specimens, a.shots, a.cold = 2, 2, 3
    print(_machine("scipy", "numba", "h5py"))
    with tempfile.TemporaryDirectory(prefix="labqc-bench-rig-") as tmp:
        tmp = Path(tmp)
        for refine in (False, True):
            r = session_latency(tmp / f"lot-{refine}", a.specimens, a.shots, refine)
            after = r["latency"][1:] or r["latency"]
            name = "with refinement (background)" if refine else "library only"
            print(f"\nlatency, {name}: {len(r['latency'])} shots "
                  f"({a.specimens} x {a.shots}, sim:// real pace, reference rig, 100 mm block)")
            print(f"  end of recording -> verdict: first {r['latency'][0]:.3f} s, after the first "
                  f"median {statistics.median(after):.3f} s, max {max(after):.3f} s")
            if r["refined"]:
                print(f"  end of recording -> refined record: median "
                      f"{statistics.median(r['refined']):.2f} s, max {max(r['refined']):.2f} s "
                      f"({len(r['refined'])} records)")
            print(f"  verdicts {' '.join(r['verdicts'])}; lot {r['lot']} (judged in "
                  f"{r['lot_s']:.2f} s); session wall {r['wall']:.1f} s incl. warm-up")
            for why in r["lot_reasons"]:
                print(f"  lot reason: {why}")
        trace = next((tmp / "lot-False").glob("S1_1.h5"))
        t = cold_startups(trace, a.cold)
    base = statistics.median(t["bare import numpy, scipy, h5py, numba"])
    print(f"\ncold start-up, median of {a.cold} processes each (interleaved):")
    for k, v in t.items():
        print(f"  {k:<40} median {statistics.median(v):.2f} s (min {min(v):.2f}, max "
              f"{max(v):.2f})  {statistics.median(v) / base:.2f} x bare")


if __name__ == "__main__":
    main()
