"""The Sensor protocol: the ILD1420 driver provides it, the registry picks drivers by model,
the protocol's conversions agree with the codec's closed forms, acquisition knows no ILD1420
fact (read from its source), and a second sensor family records a shot through it."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

import labqc.acquisition
from drivers import registry
from drivers.errors import DeviceCommandError, DriverError
from drivers.optoncdt import codec
from drivers.optoncdt.ild1420 import ILD1420
from drivers.sensor import Samples, Sensor, SensorInfo, missing_members
from drivers.testing import ExpectedPort
from labqc.acquisition import AcquisitionError, acquire
from labqc.calibration import load_rig, reference_rig_path
from labqc.io import read_record_h5

CRLF = b"\r\n"
INFO = (b"Name: ILD1420-50\r\nSerial: 15030002\r\nMeasuring range: 50.00mm\r\n"
        b"Version: 001.010\r\n->")


def test_ild1420_is_a_sensor():
    assert missing_members(ILD1420) == []
    assert isinstance(ILD1420(ExpectedPort([])), Sensor)
    assert ILD1420.counter_modulus == 1 << 18
    assert ILD1420.error_codes[262076] == "no peak available"
    assert ILD1420.allowed_rates_hz == (250.0, 500.0, 1000.0, 2000.0, 4000.0)


def test_missing_members_names_what_a_class_lacks():
    class Half:
        counter_modulus = 1 << 16

        def close(self):
            pass

    missing = missing_members(Half)
    assert "counter_modulus" not in missing and "close" not in missing
    assert {"open", "identify", "configure", "read_samples", "counts_to_m", "is_error",
            "out_of_range", "error_codes", "allowed_rates_hz", "scaling"} <= set(missing)


def test_identify_quiets_the_line_then_reads_getinfo_byte_exact():
    port = ExpectedPort([(b"ECHO OFF" + CRLF, b"->"), (b"OUTPUT NONE" + CRLF, b"->"),
                         (b"GETINFO" + CRLF, INFO)])
    info = ILD1420(port, reply_timeout=0.2).identify()
    port.assert_done()
    assert isinstance(info, SensorInfo)
    assert (info.model, info.serial) == ("ILD1420-50", "15030002")
    assert info.measuring_range == pytest.approx(0.05, rel=1e-12)
    assert "Measuring range: 50.00mm" in info.text and info.fields["Version"] == "001.010"


def test_configure_sets_rate_and_outputs_and_returns_the_block_layout():
    port = ExpectedPort([(b"MEASRATE 2" + CRLF, b"->"),
                         (b"OUTADD_RS422 COUNTER TIMESTAMP" + CRLF, b"->"),
                         (b"GETOUTINFO_RS422" + CRLF,
                          b"GETOUTINFO_RS422 DIST1 COUNTER TIMESTAMP\r\n->")])
    s = ILD1420(port, reply_timeout=0.2)
    assert s.configure(rate_hz=2000.0, outputs=("COUNTER", "TIMESTAMP")) == [
        "DIST1", "COUNTER", "TIMESTAMP"]
    port.assert_done()


def test_a_refused_rate_names_the_sensors_rates():
    port = ExpectedPort([(b"MEASRATE 1.2" + CRLF, b"E211 Value out of range\r\n->")])
    s = ILD1420(port, reply_timeout=0.2)
    with pytest.raises(DeviceCommandError, match=r"E211.*measures at 250, 500, 1000, 2000, "
                                                 r"4000 Hz") as exc:
        s.configure(rate_hz=1200.0, outputs=())
    assert exc.value.code == "E211"


def test_conversions_agree_with_the_manuals_formula():
    """d = (1.02 x / 65520 - 0.01) MR, evaluated by hand at three counts; error values NaN."""
    s = ILD1420(ExpectedPort([]), measuring_range=0.05)
    x = np.array([643, 32760, 64877, 262076, 262077, 262078])
    d = s.counts_to_m(x)
    hand = [(1.02 * 643 / 65520 - 0.01) * 0.05, (1.02 * 0.5 - 0.01) * 0.05,
            (1.02 * 64877 / 65520 - 0.01) * 0.05]
    np.testing.assert_allclose(d[:3], hand, rtol=1e-12, err_msg="counts -> m (rtol 1e-12)")
    assert np.all(np.isnan(d[3:]))
    np.testing.assert_array_equal(s.is_error(x), [False, False, False, True, True, True])
    np.testing.assert_array_equal(s.out_of_range(x), [0, 0, 0, 0, -1, 1])
    assert s.out_of_range(x).dtype == np.int8


def test_registry_picks_the_driver_by_model_pattern():
    assert registry.driver_for("ILD1420-50") is ILD1420
    assert registry.driver_for("ild1420-25") is ILD1420, "model names are case-insensitive"
    with pytest.raises(DriverError, match=r"no driver for sensor model 'XYZ-9'; drivers exist "
                                          r"for ILD1420-\*"):
        registry.driver_for("XYZ-9")


def test_registry_register_checks_the_protocol_and_latest_wins():
    class NotASensor:
        pass

    with pytest.raises(DriverError, match="lacks the Sensor member"):
        registry.register("NOPE-*", NotASensor)
    assert "NOPE-*" not in registry.known_models()

    class Special(ILD1420):
        pass

    registry.register("ILD1420-50", Special)
    try:
        assert registry.driver_for("ILD1420-50") is Special
        assert registry.driver_for("ILD1420-25") is ILD1420
    finally:
        registry.unregister("ILD1420-50")
    assert registry.driver_for("ILD1420-50") is ILD1420
    with pytest.raises(DriverError, match="non-empty string"):
        registry.register("", ILD1420)


def test_codec_names_the_values_the_driver_declares():
    assert codec.range_side([codec.BEFORE_RANGE, codec.AFTER_RANGE, 100]).tolist() == [-1, 1, 0]
    assert codec.ERROR_CODES[codec.BEFORE_RANGE] == "peak before the measuring range"
    assert codec.ERROR_CODES[codec.AFTER_RANGE] == "peak after the measuring range"


# ------------------------------------------------------------- acquisition uses the protocol

ACQ = Path(labqc.acquisition.__file__).parent
#: facts of the ILD1420 that acquisition must not know: its error values, count limits,
#: counter modulus and model name
ILD_INTS = set(codec.ERROR_CODES) | {codec.RAW_MAX, codec.RAW_RANGE_START, codec.RAW_RANGE_END,
                                     codec.COUNTER_MODULUS}


def test_acquisition_is_a_package_of_small_modules():
    mods = sorted(p.name for p in ACQ.glob("*.py"))
    assert {"__init__.py", "shot.py", "stop.py", "convert.py", "quicklook.py"} <= set(mods)
    assert not (ACQ.parent / "acquisition.py").exists()
    for p in ACQ.glob("*.py"):
        assert len(p.read_text().splitlines()) <= 300, f"{p.name} is over 300 lines"


@pytest.mark.parametrize("path", sorted(ACQ.glob("*.py")), ids=lambda p: p.name)
def test_acquisition_knows_no_ild1420_constant(path):
    """Read the source: no import from drivers.optoncdt, no ILD1420 number or name, no
    18-bit shift; only drivers.sensor, drivers.registry, drivers.errors, drivers.launcher."""
    src = path.read_text()
    assert "ILD1420" not in src.upper() and "optoncdt" not in src.lower()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("drivers"):
            assert node.module in ("drivers.sensor", "drivers.registry", "drivers.errors",
                                   "drivers.launcher"), node.module
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("drivers.optoncdt") for a in node.names)
        if isinstance(node, ast.Constant) and type(node.value) is int:
            assert node.value not in ILD_INTS, f"{path.name}:{node.lineno}: {node.value}"
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.LShift):
            assert not (isinstance(node.right, ast.Constant) and node.right.value == 18)


def test_deprecated_counter_mod_comes_from_the_driver():
    with pytest.warns(DeprecationWarning, match="counter_modulus"):
        assert labqc.acquisition.COUNTER_MOD == ILD1420.counter_modulus == 1 << 18


class FakeLaser:
    """A second sensor family, in-process: 16-bit counts with d = counts·MR/60000, a 10-bit
    counter, its own error values; the sled follows a closed-form trajectory (rest, run at
    V, half-sine elastic contact, run back out of the range)."""

    counter_modulus = 1 << 10
    error_codes = {65533: "target too near", 65534: "target too far", 65535: "no target"}
    allowed_rates_hz = (500.0, 1000.0, 1200.0, 2000.0)
    scaling = "d = counts*MR/60000"
    FULL = 60000
    C0 = 1000  # counter at the first measurement: it wraps within the first samples
    LOST = frozenset({400, 401, 402, 450})  # measurements lost on the line
    DROPOUTS = frozenset({330, 331, 470})  # measurements without a target
    MR, REST, SURFACE, V, T = 0.1, 0.03, 0.06, 0.6, 0.02  # m, m, m, m/s, s
    T_GO = 0.25  # s after the stream starts: the sled sets off (after the pre-trigger)
    opened: list[FakeLaser] = []

    def __init__(self, url: str):
        self.url, self.port = url, object()
        self.measuring_range: float | None = None
        self.bytes_read = 0
        self.rate = 0.0
        self.streaming, self.closed = False, False
        self.k = 0
        self.sent: list[int] = []

    @classmethod
    def open(cls, url, *, baudrate):
        cls.opened.append(cls(url))
        return cls.opened[-1]

    def close(self):
        self.closed = True

    def identify(self):
        self.measuring_range = self.MR
        return SensorInfo("LDX-100", "7", self.MR, "Model: LDX-100\nRange: 100 mm",
                          {"Model": "LDX-100", "Range": "100 mm"})

    def configure(self, *, rate_hz, outputs):
        if rate_hz not in self.allowed_rates_hz:
            raise DriverError(f"LDX rates are {self.allowed_rates_hz}; got {rate_hz}")
        self.rate = rate_hz
        return ["DIST"] + [o for o in outputs if o == "COUNTER"]  # no timestamp output

    def start_stream(self, mode="software"):
        self.streaming = True

    def stop_stream(self):
        self.streaming = False

    @classmethod
    def reading(cls, t):
        """The closed-form sensor reading [m] at stream time t [s]."""
        t = np.asarray(t, float)
        tc = cls.T_GO + (cls.SURFACE - cls.REST) / cls.V
        amp = cls.V * cls.T / np.pi  # velocity continuous at touch and separation
        r = np.where(t < cls.T_GO, cls.REST, cls.REST + cls.V * (t - cls.T_GO))
        r = np.where((t >= tc) & (t < tc + cls.T),
                     cls.SURFACE + amp * np.sin(np.pi * (t - tc) / cls.T), r)
        return np.where(t >= tc + cls.T, cls.SURFACE - cls.V * (t - tc - cls.T), r)

    def read_samples(self, timeout=0.05):
        if not self.streaming:
            return Samples(np.empty(0, np.uint32))
        k = np.arange(self.k, self.k + 37)
        self.k += 37
        k = k[~np.isin(k, list(self.LOST))]
        self.sent += k.tolist()
        r = self.reading(k / self.rate)
        counts = np.rint(r / self.MR * self.FULL)
        counts = np.where(r < 0, 65533, counts)
        counts = np.where(np.isin(k, list(self.DROPOUTS)), 65535, counts)
        return Samples(counts=counts.astype(np.uint32),
                       counter=((k + self.C0) % self.counter_modulus).astype(np.uint32))

    def counts_to_m(self, counts):
        c = np.asarray(counts, float)
        return np.where(self.is_error(counts), np.nan, c * self.measuring_range / self.FULL)

    def is_error(self, counts):
        return np.asarray(counts) > self.FULL

    def out_of_range(self, counts):
        c = np.asarray(counts)
        return (c == 65534).astype(np.int8) - (c == 65533).astype(np.int8)


@pytest.fixture
def fake_rig(tmp_path):
    text = reference_rig_path().read_text()
    text = re.sub(r'model = "[^"]*"', 'model = "LDX-100"', text)
    text = re.sub(r"measuring_range_m = [0-9.]+", "measuring_range_m = 0.1", text)
    text = re.sub(r"surface_position_m = [0-9.]+", "surface_position_m = 0.06", text)
    (tmp_path / "ldx.toml").write_text(text)
    registry.register("LDX-*", FakeLaser)
    FakeLaser.opened.clear()
    yield load_rig(tmp_path / "ldx.toml")
    registry.unregister("LDX-*")


def test_a_second_sensor_records_a_shot_through_acquisition(tmp_path, fake_rig):
    """The fake sensor, registered in one line, records a complete shot: positions equal
    its closed-form trajectory to its quantisation, lost samples are counted with its 10-bit
    counter, its error values become NaN gaps named with its texts."""
    res = acquire("fake://bench", fake_rig, tmp_path / "ldx.h5", launcher=None, figure=False)
    sensor = FakeLaser.opened[-1]
    rec = read_record_h5(res.path)
    rate, n, n_pre = fake_rig.sensor.sample_rate, rec.time.size, res.fire_index
    assert sensor.closed and res.status == "complete" and res.end_reason == "rebound settled"
    assert n_pre == round(0.2 * rate) and rec.time[n_pre] == 0.0
    # which measurements were written: the run of the sent ones whose counters match
    sent = np.asarray(sensor.sent)
    i0 = [i for i in range(sent.size - n + 1)
          if np.array_equal((sent[i:i + n] + FakeLaser.C0) % 1024, rec.raw["counter"])]
    assert len(i0) == 1
    k = sent[i0[0]:i0[0] + n]
    assert res.n_lost == 4 == rec.attrs["n_lost"] == int(np.sum(np.diff(k) - 1))
    np.testing.assert_allclose(rec.time, (k - k[n_pre]) / rate, rtol=0, atol=1e-12,
                               err_msg="time base from the 10-bit counter across gaps")
    truth = FakeLaser.reading(k / rate)
    bad = np.isin(k, list(FakeLaser.DROPOUTS)) | (truth < 0)
    np.testing.assert_array_equal(~rec.valid, bad)
    assert bad[-1] and np.all(np.isnan(rec.position[bad]))
    half_count = 0.5 * FakeLaser.MR / FakeLaser.FULL  # 0.83 um
    np.testing.assert_allclose(rec.position[~bad], truth[~bad], rtol=0,
                               atol=half_count * (1 + 1e-9),
                               err_msg="position = closed-form reading to half a count")
    texts = " ".join(f["detail"] for f in rec.faults if f["kind"] == "error_value")
    assert "(no target)" in texts and "(target too near)" in texts
    assert sum(int(f["detail"].split()[0]) for f in rec.faults if f["kind"] == "lost") == 4
    # the rebound: 5 mm behind the furthest reading, reached (5 mm - amp)/V after separation
    t_sep = FakeLaser.T_GO + (FakeLaser.SURFACE - FakeLaser.REST) / FakeLaser.V + FakeLaser.T
    amp = FakeLaser.V * FakeLaser.T / np.pi
    t_reb = t_sep + (0.005 - amp) / FakeLaser.V - k[n_pre] / rate
    reb = [e for e in rec.events if e["name"] == "rebound"][0]["t"]
    assert 0 <= reb - t_reb <= 1 / rate + 1e-12, "rebound event within one sample"
    assert abs(rec.time[-1] - (reb + 0.15)) <= 1 / rate + 1e-12, "stops 0.15 s after it"
    g = rec.groups["sensor"]
    assert (g["model"], g["driver"], g["scaling"]) == ("LDX-100", __name__, FakeLaser.scaling)
    assert g["outputs"] == ["DIST", "COUNTER"] and sorted(rec.raw) == ["counter", "distance"]
    assert res.sensor == {"Model": "LDX-100", "Range": "100 mm"}


def test_no_driver_for_the_rigs_sensor_is_refused_before_opening(tmp_path):
    text = re.sub(r'model = "[^"]*"', 'model = "XYZ-50"', reference_rig_path().read_text())
    (tmp_path / "xyz.toml").write_text(text)
    with pytest.raises(AcquisitionError, match=r"no driver for sensor model 'XYZ-50'"):
        acquire("fake://none", tmp_path / "xyz.toml", tmp_path / "x.h5", launcher=None)
    assert not (tmp_path / "x.h5").exists()


def test_a_rate_the_driver_refuses_stops_before_any_file(tmp_path, fake_rig):
    rig = tmp_path / "ldx1500.toml"
    rig.write_text(re.sub(r"sample_rate_Hz = [0-9.]+", "sample_rate_Hz = 1500.0",
                          (tmp_path / "ldx.toml").read_text()))
    with pytest.raises(AcquisitionError, match=r"rig not ready: LDX rates are"):
        acquire("fake://bench", rig, tmp_path / "r.h5", launcher=None)
    assert FakeLaser.opened[-1].closed and not (tmp_path / "r.h5").exists()
