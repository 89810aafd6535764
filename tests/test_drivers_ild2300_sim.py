"""The ILD2300 twin in ``sim://``: replies byte for byte, frames at the real baud rates, the
same fault options as the ILD1420 twin, speed, and the driver's command latency."""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numpy as np
import pytest
import serial

import drivers.sim  # noqa: F401
from drivers.errors import DeviceDisconnected
from drivers.optoncdt.codec import StreamDecoder
from drivers.optoncdt.ild2300 import ILD2300
from drivers.sim.ild2300 import ILD2300Emulator
from tests.test_drivers_sim import _ask  # a command and its reply up to the prompt, raw

RIG = Path(__file__).resolve().parents[1] / "calibration" / "rig-highspeed.toml"
FAST = f"realtime=0&contact=hertz&foam=ELASTIC&E=165e3&calib={RIG}"


def _port(q: str, timeout: float = 0.01):
    return serial.serial_for_url(f"sim://laser?{FAST}&{q}", timeout=timeout)


def test_the_rig_files_model_picks_the_ild2300_twin():
    with _port("id=t0") as p:
        assert isinstance(p.rig.sensor, ILD2300Emulator)
        assert p.rig.source.rate == 10000.0 and p.rig.sensor.baudrate == 921600


def test_replies_byte_exact_and_strict_rates():
    with _port("id=t1") as p:
        assert _ask(p, b"TRIGGER SOFTWARE").endswith(b"->")  # quiet line from here on
        assert _ask(p, b"MEASRATE") == b"MEASRATE 10\r\n->"
        assert _ask(p, b"MEASRATE 1.2") == b"E211 Value out of range, allowed " \
            b"1.5 | 2.5 | 5 | 10 | 20 | 30 | 49\r\n->"
        assert _ask(p, b"MEASRATE 49") == b"->"
        assert p.rig.source.rate == 49140.0
        assert _ask(p, b"MEASRATE") == b"MEASRATE 49\r\n->"
        assert _ask(p, b"BAUDRATE 115200").startswith(b"E211 Value out of range, allowed "
                                                      b"691200 | 921600")
        assert _ask(p, b"BAUDRATE 691200") == b"->" and p.rig.sensor.baudrate == 691200
        assert _ask(p, b"OUTADD_RS422 TIMESTAMP COUNTER TEMP") == b"->"
        assert _ask(p, b"GETOUTINFO_RS422") == \
            b"GETOUTINFO_RS422 DIST1 TEMP COUNTER TIMESTAMP\r\n->"
        assert _ask(p, b"OUTPUT ANALOG").startswith(b"E210")
        assert _ask(p, b"ECHO ON") == b"ECHO ON ok\r\n->"
        assert _ask(p, b"TRIGGER") == b"TRIGGER ok\r\nTRIGGER SOFTWARE\r\n->"


def test_strict_0_accepts_other_rates():
    with _port("id=t2&strict=0") as p:
        _ask(p, b"TRIGGER SOFTWARE")
        assert _ask(p, b"MEASRATE 12") == b"->" and p.rig.source.rate == 12000.0


def _stream(q: str, n: int, outputs=("COUNTER",), rate=10000.0, baud=921600, fire=False):
    port = _port(q)
    port.baudrate = baud
    s = ILD2300(port)
    s.identify()
    s.configure(rate_hz=rate, outputs=outputs)
    if fire:
        port.rig._fire()
    s.start_stream()
    got = []
    while sum(g.n for g in got) < n:
        got.append(s.read_samples(timeout=0.5))
    port.close()
    return got, port.rig


def test_frames_decode_with_counter_and_timestamp_bits_8_to_25():
    got, rig = _stream("id=t3&noise=0", 3000, outputs=("COUNTER", "TIMESTAMP"), rate=5000.0)
    c = np.concatenate([g.counter for g in got]).astype(np.int64)
    ts = np.concatenate([g.timestamp for g in got]).astype(np.int64)
    assert np.all(np.diff(c) == 1), "no block lost at 5 kHz, 3 values, 921.6 kBd"
    # 5 kHz = 200 us per measurement; the timestamp counts 256 us ticks, in 10 us units 25.6
    step = np.diff(ts) / 25.6
    assert set(np.round(step).astype(int)) <= {0, 1}
    np.testing.assert_allclose(np.sum(step), (c[-1] - c[0]) * 200e-6 / 256e-6, atol=1.01,
                               err_msg="timestamp advances 200/256 ticks per sample (±1)")


def test_the_line_carries_what_the_manual_says_at_the_real_baud_rates():
    """33 bits per value: at 49.14 kHz, distance + counter on 921.6 kBd, a block of
    2 x 33 bits, 13964 blocks/s get through; the first one after each gap says 262075."""
    port = _port("id=t4")
    port.baudrate = 921600
    s = ILD2300(port)
    s.identify()
    s.command("MEASRATE 49")
    s.configure_outputs(["COUNTER"])
    s.start_stream()
    got = []
    while sum(g.n for g in got) < 20000:
        got.append(s.read_samples(timeout=0.5))
    port.close()
    counts = np.concatenate([g.counts for g in got])
    c = np.concatenate([g.counter for g in got]).astype(np.int64)
    sent_per_measurement = counts.size / (c[-1] - c[0] + 1)
    np.testing.assert_allclose(sent_per_measurement, 921600 / 66 / 49140, rtol=2e-3,
                               err_msg="blocks per measurement = baud / (2 x 33) / rate")
    gap = np.diff(c) % (1 << 18) > 1
    assert np.all(counts[1:][gap] == 262075) and np.all(counts[1:][~gap] != 262075)


@pytest.mark.parametrize("q,check", [
    ("dropout=0.05&seed=3", "dropout"), ("garbage=0.05&seed=4", "garbage"),
    ("lose=0.05&seed=5", "lose"), ("dropout=0.05&error_code=262082&seed=6", "laser off")])
def test_fault_options_as_for_the_ild1420(q, check):
    got, rig = _stream(f"id=f{check}&{q}", 4000)
    counts = np.concatenate([g.counts for g in got])
    c = np.concatenate([g.counter for g in got]).astype(np.int64)
    if check == "dropout":
        frac = np.mean(counts == 262076)
        assert 0.02 < frac < 0.09, f"about 5 % no-peak values, got {frac:.3f}"
    elif check == "laser off":
        assert np.any(counts == 262082) and not np.any(counts == 262076)
    elif check == "garbage":
        assert sum(g.discarded_bytes for g in got) > 0 and sum(g.resyncs for g in got) > 0
        assert np.all(counts <= 65519), "garbage never becomes a value"
    else:
        gaps = int(np.sum(np.diff(c) % (1 << 18) - 1))
        assert 0 < gaps <= rig.sensor.blocks_lost, "the counter shows the lost blocks"
        assert 0.02 < gaps / (c[-1] - c[0]) < 0.09, "about 5 % lost"


def test_disconnect_after_fire():
    port = _port("id=dc&disconnect=0.05")
    port.baudrate = 921600
    s = ILD2300(port)
    s.identify()
    s.configure(rate_hz=10000.0, outputs=("COUNTER",))
    port.rig._fire()
    s.start_stream()
    n = 0
    with pytest.raises(DeviceDisconnected):
        for _ in range(10000):
            n += s.read_samples(timeout=0.05).n
    assert n <= math.ceil(0.05 * 10000) + 1, "nothing after the line died"


def test_twin_is_faster_than_49_khz():
    """The twin simulates and encodes, in fast mode, more measurements per wall second than
    the sensor makes at 49.14 kHz (distance only on a 4 MBd line, strict=0)."""
    port = _port("id=speed&strict=0&baud=4000000")
    port.baudrate = 4000000
    s = ILD2300(port)
    s.identify()
    s.command("MEASRATE 49")
    s.configure_outputs([])
    s.start_stream()
    t0 = time.perf_counter()
    n = 0
    while n < 100_000:
        n += s.read_samples().n
    dt = time.perf_counter() - t0
    port.close()
    assert n / dt > 49140, f"{n / dt:.0f} samples/s < 49140"


def test_command_latency_is_the_twins_not_the_port_timeout():
    """On the real-pace twin at 10 kHz the GETINFO round trip is the twin's reply delay
    (0.5 ms) plus polling: median well under the 20 ms port timeout a fixed-size read waited
    out (benchmarks/sensor_drivers.py measures it: ~0.9 ms)."""
    port = serial.serial_for_url(f"sim://laser?{FAST.replace('realtime=0', 'realtime=1')}"
                                 f"&id=lat", timeout=0.02)
    s = ILD2300(port)
    s.command("GETINFO")
    ts = []
    for _ in range(15):
        t0 = time.perf_counter()
        s.command("GETINFO")
        ts.append(time.perf_counter() - t0)
    port.close()
    assert statistics.median(ts) < 0.01, f"median {1e3 * statistics.median(ts):.2f} ms"


def test_decoder_sees_whole_blocks_only():
    """The twin's bytes for 2-value blocks decode back to the same counts (byte-exact
    round trip through the codec the driver uses)."""
    with _port("id=rt&noise=0") as p:
        emu = p.rig.sensor
        _ask(p, b"TRIGGER SOFTWARE")
        _ask(p, b"OUTADD_RS422 COUNTER")
        vals = {"dist": np.array([0, 643, 32760, 64876, 65519, 262076])}
        cols = emu._columns(vals, np.arange(6))
        from drivers.optoncdt.codec import encode_blocks

        data = encode_blocks(cols)
        dec = StreamDecoder(2).feed(data)
        assert dec.values[:, 0].tolist() == vals["dist"].tolist()
        assert data[:3] == b"\x00\x40\x80" and data[4] >> 6 == 1 and data[5] >> 6 == 3


def test_acquisition_at_10_khz_counts_the_twins_faults(tmp_path):
    """The shot through acquisition: lost blocks found by the counter, error values and
    garbage flagged, an open interlock refused before anything is fired."""
    from labqc.acquisition import AcquisitionError, acquire
    from labqc.io import read_record_h5

    res = acquire(f"sim://laser?{FAST}&seed=8&id=acqf&lose=0.01&dropout=0.01&garbage=0.01",
                  RIG, tmp_path / "f.h5", figure=False)
    rec = read_record_h5(res.path)
    c = rec.raw["counter"].astype(np.int64)
    gaps = int(np.sum(np.diff(c) % (1 << 18) - 1))
    assert gaps > 0 and res.n_lost == gaps == rec.attrs["n_lost"]
    assert res.n_invalid > 0 and res.resyncs > 0 and res.discarded_bytes > 0
    np.testing.assert_allclose(np.diff(rec.time)[np.diff(c) == 1], 1e-4, rtol=1e-9)
    with pytest.raises(AcquisitionError, match="INTERLOCK"):
        acquire(f"sim://laser?{FAST}&id=acqi&interlock=open", RIG, tmp_path / "i.h5",
                figure=False)
    assert not (tmp_path / "i.h5").exists()
