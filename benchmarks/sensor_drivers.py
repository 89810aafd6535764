"""Sensor driver benchmarks: decode throughput of both sensor families, command latency.

1. Decoding through each driver's own path (``read_samples``: frames -> blocks -> counts,
   counter, timestamp) from an in-memory port, in samples/s, median of ``--repeats`` warm
   runs: the ILD1420 block (distance, counter, two timestamp words: 12 bytes), the ILD2300
   blocks (distance + counter: 6 bytes, what rig-highspeed.toml records; distance + counter
   + timestamp: 9 bytes) and distance only (3 bytes).
2. The ILD2300 twin's speed: measurements simulated and encoded per wall second in fast mode
   (``realtime=0``), against the 49.14 kHz the sensor can measure.
3. Command latency on ``sim://`` for both drivers (``benchmarks/command_latency.py``).

Run: ``python benchmarks/sensor_drivers.py [--samples 1000000] [--repeats 5] [--n 50]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _machine import machine as _machine  # noqa: E402
from command_latency import SENSORS, latency  # noqa: E402

from drivers.optoncdt.codec import encode_blocks  # noqa: E402
from drivers.optoncdt.ild1420 import ILD1420  # noqa: E402
from drivers.optoncdt.ild2300 import ILD2300  # noqa: E402
from drivers.testing import ExpectedPort  # noqa: E402

# benchmarks/ (sys.path[0] for a script) holds scripts whose names may shadow packages that
# are imported later (a benchmarks/coverage.py hid coverage from numba): drop it now
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]

#: name -> (driver, additional outputs in block order, 3-byte values per additional output)
STREAMS = {
    "ILD1420 distance+counter+timestamp (12 B)": (ILD1420, ["COUNTER", "TIMESTAMP"], [1, 2]),
    "ILD2300 distance+counter (6 B)": (ILD2300, ["COUNTER"], [1]),
    "ILD2300 distance+counter+timestamp (9 B)": (ILD2300, ["COUNTER", "TIMESTAMP"], [1, 1]),
    "ILD1420 distance only (3 B)": (ILD1420, [], []),
    "ILD2300 distance only (3 B)": (ILD2300, [], []),
}


def decode_rate(cls, layout, words, n: int, repeats: int, chunk: int = 1 << 20) -> float:
    """Samples/s through ``cls.read_samples`` (median of ``repeats`` warm runs)."""
    rng = np.random.default_rng(0)
    cols = [rng.integers(0, 65520, n)]
    for name, w in zip(layout, words, strict=True):
        cols += [np.arange(n) % (1 << 18)] if name == "COUNTER" else \
            [rng.integers(0, 1 << 16, n) for _ in range(w)]
    data = encode_blocks(cols)
    times = []
    for _ in range(repeats + 1):  # the first run warms caches and is not counted
        port = ExpectedPort([])
        dev = cls(port)
        dev.set_layout(layout)
        t0 = time.perf_counter()
        got = 0
        for i in range(0, len(data), chunk):
            port.feed(data[i:i + chunk])
            got += dev.read_samples(timeout=0.0).n
        times.append(time.perf_counter() - t0)
        assert got == n, (got, n)
    return n / statistics.median(times[1:])


def twin_rate(seconds: float = 1.0) -> tuple[float, float]:
    """(measurements simulated per wall second, samples read per wall second) of the
    ILD2300 twin in fast mode at 49.14 kHz, distance only, on a 4 MBd line (strict=0: the
    real 921.6 kBd line carries 27.9 k values/s, and would hide the twin's own speed)."""
    import serial

    import drivers.sim  # noqa: F401

    rig = SENSORS["ild2300"][1]
    port = serial.serial_for_url(f"sim://laser?calib={rig}&realtime=0&strict=0&baud=4000000"
                                 f"&id=twin-rate", timeout=0.02)
    dev = ILD2300(port)
    dev.identify()
    dev.command("MEASRATE 49")
    dev.configure_outputs([])
    dev.start_stream()
    emu = port.rig.sensor
    k0, n = emu.k, 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        n += dev.read_samples().n
    dt = time.perf_counter() - t0
    port.close()
    return (emu.k - k0) / dt, n / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=50, help="command round trips per driver")
    args = ap.parse_args()
    print(_machine("serial"))
    print(f"decode throughput, {args.samples} samples fed in 1 MiB chunks, median of "
          f"{args.repeats}:")
    for name, (cls, layout, words) in STREAMS.items():
        rate = decode_rate(cls, layout, words, args.samples, args.repeats)
        print(f"  {name}: {rate / 1e6:.2f} M samples/s")
    sim, read = twin_rate()
    print(f"ILD2300 twin, fast mode, 49.14 kHz: {sim / 1e6:.2f} M measurements/s simulated, "
          f"{read / 1e6:.2f} M samples/s read ({sim / 49140:.0f}x real time)")
    for name in SENSORS:
        med, worst, rate = latency(name, args.n)
        print(f"{name}: GETINFO round trip on sim:// streaming at {rate:g} Hz: median "
              f"{1e3 * med:.2f} ms, max {1e3 * worst:.2f} ms ({args.n} repeats)")


if __name__ == "__main__":
    main()
