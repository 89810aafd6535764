"""Command latency of the laser driver on the simulated sensor (``sim://``, real pace).

``python benchmarks/command_latency.py [--n 50]``: median and max wall time of a ``GETINFO``
round trip (command written -> reply with its ``->`` prompt decoded) while the sensor
streams at the rig file's rate. The simulated sensor answers a few measurement cycles after
the command, like the real one, which sets the floor.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import serial  # noqa: E402

import drivers.sim  # noqa: E402,F401  (registers sim://)
from drivers.optoncdt.ild1420 import ILD1420  # noqa: E402

from _machine import machine as _machine  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    args = ap.parse_args()
    port = serial.serial_for_url("sim://laser?realtime=1&id=latency", timeout=0.02)
    dev = ILD1420(port)
    dev.command("GETINFO")  # warm
    ts = []
    for _ in range(args.n):
        t0 = time.perf_counter()
        dev.command("GETINFO")
        ts.append(time.perf_counter() - t0)
    port.close()
    print(_machine())
    print(f"GETINFO round trip on sim:// ({args.n} repeats): median "
          f"{1e3 * statistics.median(ts):.2f} ms, max {1e3 * max(ts):.2f} ms")


if __name__ == "__main__":
    main()
