"""Command latency of the laser drivers on the simulated sensors (``sim://``, real pace).

``python benchmarks/command_latency.py [--n 50] [--sensor ild1420|ild2300|both]``: median and
max wall time of a ``GETINFO`` round trip (command written -> reply with its ``->`` prompt
decoded) while the sensor streams at its rig file's rate (ILD1420: rig-reference.toml;
ILD2300: rig-highspeed.toml, 10 kHz). The simulated sensor answers a few measurement cycles
after the command (ILD1420 twin: 2 ms; ILD2300 twin: 0.5 ms, an assumption), which sets the
floor.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import serial  # noqa: E402

import drivers.sim  # noqa: E402,F401  (registers sim://)
from drivers.optoncdt.ild1420 import ILD1420  # noqa: E402
from drivers.optoncdt.ild2300 import ILD2300  # noqa: E402

from _machine import machine as _machine  # noqa: E402

# benchmarks/ (sys.path[0] for a script) holds scripts whose names may shadow packages that
# are imported later (a benchmarks/coverage.py hid coverage from numba): drop it now
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]

#: sensor -> (driver, rig file simulated)
SENSORS = {"ild1420": (ILD1420, ROOT / "calibration" / "rig-reference.toml"),
           "ild2300": (ILD2300, ROOT / "calibration" / "rig-highspeed.toml")}


def latency(sensor: str, n: int = 50) -> tuple[float, float, float]:
    """(median, max [s], streaming rate [Hz]) of ``n`` GETINFO round trips while the
    simulated ``sensor`` streams."""
    cls, rig = SENSORS[sensor]
    port = serial.serial_for_url(f"sim://laser?realtime=1&id=latency-{sensor}&calib={rig}",
                                 timeout=0.02)
    dev = cls(port)
    dev.command("GETINFO")  # warm
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        dev.command("GETINFO")
        ts.append(time.perf_counter() - t0)
    rate = port.rig.source.rate
    port.close()
    return statistics.median(ts), max(ts), rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--sensor", choices=(*SENSORS, "both"), default="both")
    args = ap.parse_args()
    print(_machine())
    for name in SENSORS if args.sensor == "both" else (args.sensor,):
        med, worst, rate = latency(name, args.n)
        print(f"{name}: GETINFO round trip on sim:// streaming at {rate:g} Hz ({args.n} "
              f"repeats): median {1e3 * med:.2f} ms, max {1e3 * worst:.2f} ms")


if __name__ == "__main__":
    main()
