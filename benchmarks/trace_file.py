"""Trace file size per shot and write time: the format-1 writer against the format-2 writer.

One simulated shot (``labqc acquire --port sim://`` on the reference rig: its samples, raw
counts, attributes and groups) is written again by

- the format-1 writer (``labqc/io/h5.py`` of git revision ``--before``, loaded from git),
- the format-2 writer without its final repack (``compress=False``: the file as it is while
  recording, and as a kill leaves it),
- the format-2 writer as used (repacked with one deflate chunk per dataset when finished),

appending the samples in blocks of ``--block`` samples, as the acquisition does, each writer
``--repeats`` times; plus a longer synthetic shot at a high rate (``--rate``, ``--seconds``).
Prints a Markdown table: file size, size per sample, median write time (create, appends,
finish; the repack included).

Run: ``python benchmarks/trace_file.py [--before 0e96257] [--block 40] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _machine import machine  # noqa: E402  (benchmarks/ is on sys.path)

from labqc.acquisition import acquire  # noqa: E402
from labqc.io import read_record_h5  # noqa: E402
from labqc.io import h5 as new_h5  # noqa: E402


def old_writer(rev: str):
    """``TraceWriter`` of ``labqc/io/h5.py`` at git revision ``rev`` (None without git)."""
    try:
        src = subprocess.run(["git", "show", f"{rev}:labqc/io/h5.py"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "h5_v1.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("labqc_io_h5_v1", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod.TraceWriter if getattr(mod, "FORMAT_VERSION", None) == 1 else None


def simulated_shot(folder: Path):
    """The record of one simulated acquisition on the reference rig."""
    out = folder / "shot.h5"
    acquire(port="sim://", rig=str(ROOT / "calibration" / "rig-reference.toml"), out=out,
            figure=False)
    return read_record_h5(out), out


def synthetic(rate: float, seconds: float):
    """A longer shot at ``rate`` [Hz]: smooth motion plus sensor noise, raw counts."""
    n = int(rate * seconds)
    rng = np.random.default_rng(0)
    t = np.arange(n) / rate - 0.2
    x = 0.02 + 0.005 * np.sin(2 * np.pi * 2 * t) + 2e-7 * rng.standard_normal(n)
    raw = {"distance": np.round(x / 0.05 * 65520).astype(np.uint32),
           "counter": (np.arange(n) % 262144).astype(np.uint32),
           "timestamp": (np.arange(n) * (1e5 / rate)).astype(np.uint32)}
    return t, x, np.ones(n, np.uint8), raw


def write_once(cls, path: Path, rec_like, block: int, **kw) -> float:
    t, x, valid, raw, rate, attrs, groups = rec_like
    t0 = time.perf_counter()
    w = cls(path, sample_rate=rate, raw=tuple(raw), attrs=attrs, groups=groups,
            final={"resyncs": 0, "discarded_bytes": 0, "bytes_read": 0,
                   "quicklook_contact": {}}, **kw)
    for k in range(0, t.size, block):
        w.append(time=t[k:k + block], position=x[k:k + block], valid=valid[k:k + block],
                 **{n: a[k:k + block] for n, a in raw.items()})
    w.finish("complete", "benchmark", attrs={"resyncs": 0, "discarded_bytes": 0,
                                             "quicklook_contact": {"t_start": 0.13},
                                             "events": [{"t": 0.0, "name": "fire"}]})
    return time.perf_counter() - t0


def measure(cls, folder: Path, name: str, rec_like, block: int, repeats: int, **kw):
    times, size = [], 0
    for k in range(repeats):
        p = folder / f"{name}-{k}.h5"
        times.append(write_once(cls, p, rec_like, block, **kw))
        size = os.path.getsize(p)
    return size, statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="0e96257", help="git revision of the format-1 writer")
    ap.add_argument("--block", type=int, default=40, help="samples per append")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rate", type=float, default=20000.0, help="long shot's rate [Hz]")
    ap.add_argument("--seconds", type=float, default=1.0, help="long shot's length [s]")
    args = ap.parse_args()
    print(machine("h5py"))
    old = old_writer(args.before)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rec, acquired = simulated_shot(folder)
        shot = (rec.time, rec.position, rec.valid.astype(np.uint8), rec.raw,
                float(rec.attrs["sample_rate_Hz"]),
                {k: rec.attrs[k] for k in ("specimen_id", "lot_id", "operator", "port",
                                           "settings", "acquisition_id") if k in rec.attrs},
                rec.groups)
        t, x, v, raw = synthetic(args.rate, args.seconds)
        long = (t, x, v, raw, args.rate, {"settings": rec.attrs["settings"]},
                {k: g for k, g in rec.groups.items() if k != "simulation"})
        n_bytes = {"shot": rec.time.size * (17 + 4 * len(rec.raw)),
                   "long": t.size * (17 + 4 * len(raw))}
        print(f"\n`labqc acquire --port sim://` (reference rig): {rec.time.size} samples, "
              f"{os.path.getsize(acquired)} bytes on disk\n")
        print("| shot | writer | file [bytes] | bytes/sample | samples' own bytes | "
              "write time [ms] |")
        print("|---|---|---|---|---|---|")
        for label, like, key in ((f"reference shot, {rec.time.size} samples", shot, "shot"),
                                 (f"{args.rate:g} Hz x {args.seconds:g} s, {t.size} samples",
                                  long, "long")):
            n = like[0].size
            rows = []
            if old is not None:
                rows.append((f"format 1 ({args.before})", old, {}))
            rows += [("format 2, not repacked (while recording)", new_h5.TraceWriter,
                      {"compress": False}),
                     ("format 2, finished (repacked)", new_h5.TraceWriter, {})]
            for wname, cls, kw in rows:
                size, dt = measure(cls, folder, f"{key}-{len(wname)}", like, args.block,
                                   args.repeats, **kw)
                print(f"| {label} | {wname} | {size} | {size / n:.1f} | {n_bytes[key]} | "
                      f"{1e3 * dt:.1f} |")


if __name__ == "__main__":
    main()
