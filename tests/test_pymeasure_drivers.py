"""The drivers under PyMeasure: ``pymeasure.test.expected_protocol`` byte for byte (the
exchanges of tests/test_drivers_ild1420.py, tests/test_drivers_ild2300.py and
tests/test_drivers_launcher.py), the adapter shim on its own, the instruments on
PyMeasure's ``SerialAdapter`` against the simulated rig, and the base install's fallback
(``drivers.testing.ExpectedPort``) against PyMeasure's rules. Tests marked
``needs_pymeasure`` are skipped without the extra (``pip install 'labqc[pymeasure]'``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.errors import DeviceCommandError, DriverError, ProtocolError
from drivers.frameworks.adapters import AdapterPort, as_port
from drivers.launcher import Launcher
from drivers.optoncdt.codec import encode_blocks
from drivers.optoncdt.ild1420 import ILD1420
from drivers.sensor import Sensor, missing_members
from drivers.testing import ExpectedPort
from tests.test_drivers_ild1420 import INFO
from tests.test_drivers_ild2300 import FRAMES as FRAMES_2300
from tests.test_drivers_ild2300 import INFO as INFO_2300

try:
    from pymeasure.adapters import ProtocolAdapter, SerialAdapter
    from pymeasure.instruments import Instrument
    from pymeasure.test import expected_protocol

    from drivers.frameworks.pymeasure import (
        ILD1420Instrument,
        ILD2300Instrument,
        LauncherInstrument,
    )
except ImportError:
    HAVE_PYMEASURE = False
else:
    HAVE_PYMEASURE = True

needs_pymeasure = pytest.mark.skipif(not HAVE_PYMEASURE, reason="needs the pymeasure extra "
                                     "(pip install 'labqc[pymeasure]')")

CRLF = b"\r\n"
FAST = "realtime=0&contact=hertz"
HIGHSPEED = Path(__file__).resolve().parent.parent / "calibration" / "rig-highspeed.toml"


def _blocks(counter0, n, dist=30000):
    """n blocks DIST1 COUNTER TIMESTAMP(lo, hi) with counters from counter0."""
    c = (np.arange(n) + counter0) % (1 << 18)
    ts = (np.arange(n) + counter0) * 83
    return encode_blocks([np.full(n, dist), c, ts & 0xFFFF, ts >> 16])


# ------------------------------------------------------------------ the classes
@needs_pymeasure
def test_the_instruments_are_drivers_and_pymeasure_instruments():
    assert issubclass(ILD1420Instrument, ILD1420) and issubclass(ILD1420Instrument, Instrument)
    assert issubclass(LauncherInstrument, Launcher)
    assert issubclass(LauncherInstrument, Instrument)
    assert missing_members(ILD1420Instrument) == []
    with expected_protocol(ILD1420Instrument, []) as s:
        assert isinstance(s, Sensor) and s.name == "optoNCDT ILD1420"
        assert isinstance(s.port, AdapterPort) and isinstance(s.adapter, ProtocolAdapter)


# ------------------------------------------------------------------ ILD1420, byte for byte
@needs_pymeasure
def test_ild1420_identify_byte_exact():
    with expected_protocol(ILD1420Instrument, [(b"ECHO OFF" + CRLF, b"->"),
                                               (b"OUTPUT NONE" + CRLF, b"->"),
                                               (b"GETINFO" + CRLF, INFO)],
                           reply_timeout=0.2) as s:
        info = s.identify()
    assert (info.model, info.serial) == ("ILD1420-50", "15030002")
    assert info.measuring_range == pytest.approx(0.05, rel=1e-12)
    assert info.fields["Boot-version"] == "001.000"


@needs_pymeasure
@pytest.mark.parametrize("attr,value,sent", [
    ("measrate", 250.0, b"MEASRATE 0.25"),
    ("measrate", 4000.0, b"MEASRATE 4"),
    ("output", "none", b"OUTPUT NONE"),
    ("outadd", [], b"OUTADD_RS422 NONE"),
    ("trigger", "SOFTWARE", b"TRIGGER SOFTWARE"),
    ("triggercount", 16383, b"TRIGGERCOUNT 16383"),
    ("echo", True, b"ECHO ON"),
])
def test_ild1420_settings_set_byte_exact(attr, value, sent):
    with expected_protocol(ILD1420Instrument, [(sent + CRLF, b"->")], reply_timeout=0.2) as s:
        setattr(s, attr, value)


@needs_pymeasure
@pytest.mark.parametrize("attr,reply,value", [
    ("measrate", b"MEASRATE 4.000\r\n->", 4000.0),
    ("outadd", b"OUTADD_RS422 COUNTER TIMESTAMP\r\n->", ["COUNTER", "TIMESTAMP"]),
    ("triggercount", b"TRIGGERCOUNT 16383\r\n->", 16383),
    ("measrate", b"MEASRATE\r\nMEASRATE 2.000\r\n->", 2000.0),  # with ECHO ON
])
def test_ild1420_settings_queried_byte_exact(attr, reply, value):
    name = {"measrate": b"MEASRATE", "outadd": b"OUTADD_RS422",
            "triggercount": b"TRIGGERCOUNT"}[attr]
    with expected_protocol(ILD1420Instrument, [(name + CRLF, reply)], reply_timeout=0.2) as s:
        assert getattr(s, attr) == value


@needs_pymeasure
def test_ild1420_refusal_warning_and_baudrate():
    with expected_protocol(
            ILD1420Instrument,
            [(b"MEASRATE 1.2" + CRLF, b"E211 Value out of range\r\n->"),
             (b"OUTPUT RS422" + CRLF, b"W100 Setting will be active after restart\r\n->"),
             (b"BAUDRATE 115200" + CRLF, b"->")], reply_timeout=0.2) as s:
        with pytest.raises(DeviceCommandError, match=r"E211.*measures at 250, 500, 1000, "
                                                     r"2000, 4000 Hz") as exc:
            s.configure(rate_hz=1200.0, outputs=())
        assert exc.value.code == "E211"
        s.output = "RS422"
        assert s.warnings == ["OUTPUT RS422: W100 Setting will be active after restart"]
        s.set_baudrate(115200)
        assert s.port.baudrate == 115200


@needs_pymeasure
def test_ild1420_reply_inside_the_binary_stream():
    """Values before, inside and after a reply: all samples, the reply as a line."""
    before, after = _blocks(0, 7), _blocks(7, 5)
    with expected_protocol(
            ILD1420Instrument,
            [(b"MEASRATE 2" + CRLF, b"->"),
             (b"OUTADD_RS422 COUNTER TIMESTAMP" + CRLF, b"->"),
             (b"GETOUTINFO_RS422" + CRLF, b"GETOUTINFO_RS422 DIST1 COUNTER TIMESTAMP\r\n->"),
             (b"MEASRATE" + CRLF, before + b"MEASRATE 2.000\r\n->" + after)],
            reply_timeout=0.2) as s:
        assert s.configure(rate_hz=2000.0) == ["DIST1", "COUNTER", "TIMESTAMP"]
        assert s.measrate == 2000.0
        got = s.read_samples(timeout=0.05)
    np.testing.assert_array_equal(got.counter, np.arange(12))
    np.testing.assert_array_equal(got.timestamp, np.arange(12) * 83)
    np.testing.assert_array_equal(got.counts, np.full(12, 30000))
    assert got.discarded_bytes == 0 and got.resyncs == 0


@needs_pymeasure
def test_ild1420_stream_start_stale_values_and_device_initiated_data():
    """The software-trigger sequence; values sent before the trigger are dropped; values the
    sensor sends on its own are (None, data) pairs of the protocol list. (The prompt's ``>``
    is released by the next read, which here already brings the first such pair.)"""
    with expected_protocol(
            ILD1420Instrument,
            [(b"TRIGGER SOFTWARE" + CRLF, _blocks(100, 3) + b"->"),
             (b"TRIGGERCOUNT 16383" + CRLF, b"->"), (b"OUTPUT RS422" + CRLF, b"->"),
             (b"TRIGGERSW" + CRLF, _blocks(0, 2) + b"->"),
             (None, _blocks(2, 4)), (None, _blocks(6, 3)),
             (b"TRIGGERCOUNT 0" + CRLF, _blocks(9, 1) + b"->")], reply_timeout=0.2) as s:
        s.set_layout(["COUNTER", "TIMESTAMP"])
        s.start_stream("software")
        np.testing.assert_array_equal(s.read_samples(timeout=0.05).counter, np.arange(6))
        np.testing.assert_array_equal(s.read_samples(timeout=0.05).counter, [6, 7, 8])
        s.stop_stream()
        np.testing.assert_array_equal(s.read_samples(timeout=0.0).counter, [9])


@needs_pymeasure
def test_ild1420_no_prompt_times_out():
    with expected_protocol(ILD1420Instrument, [(b"GETINFO" + CRLF, b"Name: ILD1420-50\r\n")],
                           reply_timeout=0.2) as s:
        with pytest.raises(ProtocolError, match="did not answer 'GETINFO' within 0.2 s"):
            s.get_info()


@needs_pymeasure
def test_a_wrong_command_is_caught_by_pymeasure():
    """The oracle can fail: a driver sending other bytes than the list says fails at once
    (not as a missing reply), and an exchange left over fails at the end."""
    with pytest.raises(AssertionError, match=r"Written bytes 'b'MEASRATE 1\\r\\n'' do not "
                                             r"match expected 'b'MEASRATE 2\\r\\n''"):
        with expected_protocol(ILD1420Instrument, [(b"MEASRATE 2" + CRLF, b"->")],
                               reply_timeout=0.2) as s:
            s.measrate = 1000.0
    with pytest.raises(AssertionError, match="Unprocessed protocol definitions"):
        with expected_protocol(ILD1420Instrument, [(b"RESETCNT" + CRLF, b"->"),
                                                   (b"TRIGGERSW" + CRLF, b"->")],
                               reply_timeout=0.2) as s:
            s.reset_counter()


# ------------------------------------------------------------------ ILD2300, byte for byte
LINE = {"baudrate": 921600}  # the line speed the ILD2300 driver sizes its blocks by


@needs_pymeasure
def test_ild2300_identify_byte_exact():
    with expected_protocol(ILD2300Instrument, [(b"ECHO OFF" + CRLF, b"->"),
                                               (b"TRIGGER SOFTWARE" + CRLF, b"->"),
                                               (b"GETINFO" + CRLF, INFO_2300)],
                           connection_attributes=LINE, reply_timeout=0.2) as s:
        info = s.identify()
    assert (info.model, info.serial, info.measuring_range) == ("ILD2300-50", "11110001", 0.05)


@needs_pymeasure
@pytest.mark.parametrize("value,frame", FRAMES_2300)
def test_ild2300_manual_frames_as_device_messages(value, frame):
    with expected_protocol(ILD2300Instrument, [(None, frame)], connection_attributes=LINE,
                           reply_timeout=0.2) as s:
        assert s.read_samples(timeout=0.05).counts.tolist() == [value]


@needs_pymeasure
def test_ild2300_configure_keeps_what_fits_the_line():
    """BR > 33 * rate * values: at 10 kHz on 921.6 kBd the timestamp is left out."""
    with expected_protocol(
            ILD2300Instrument,
            [(b"MEASRATE 10" + CRLF, b"->"), (b"OUTADD_RS422 COUNTER" + CRLF, b"->"),
             (b"GETOUTINFO_RS422" + CRLF, b"GETOUTINFO_RS422 DIST1 COUNTER\r\n->")],
            connection_attributes=LINE, reply_timeout=0.2) as s:
        assert s.configure(rate_hz=10000.0, outputs=("COUNTER", "TIMESTAMP")) == [
            "DIST1", "COUNTER"]
    assert any("TIMESTAMP" in w for w in s.warnings)


@needs_pymeasure
def test_ild2300_settings_replies_and_stream_sequence():
    with expected_protocol(
            ILD2300Instrument,
            [(b"MEASRATE 49" + CRLF, b"->"), (b"MEASRATE" + CRLF, b"MEASRATE 49\r\n->"),
             (b"MEASRATE 10" + CRLF, b"E32 Timeout\r\n->"),
             (b"TRIGGER" + CRLF, b"TRIGGER ok\r\nTRIGGER SOFTWARE\r\n->"),
             (b"TRIGGER SOFTWARE" + CRLF, b"->"), (b"TRIGGERCOUNT 16383" + CRLF, b"->"),
             (b"OUTPUT RS422" + CRLF, b"W12 some warning\r\n->"), (b"TRIGGERSW" + CRLF, b"->"),
             (b"TRIGGERCOUNT 0" + CRLF, b"->")],
            connection_attributes=LINE, reply_timeout=0.2) as s:
        s.measrate = 49140.0
        assert s.measrate == 49140.0
        with pytest.raises(DeviceCommandError) as exc:
            s.measrate = 10000.0
        assert exc.value.code == "E32"
        assert s.trigger == "SOFTWARE", "echo 'TRIGGER ok' stripped"
        s.start_stream("software")
        s.stop_stream()
    assert s.warnings == ["OUTPUT RS422: W12 some warning"]


# ------------------------------------------------------------------ launcher, byte for byte
@needs_pymeasure
def test_launcher_identify_status_arm_fire_safe():
    with expected_protocol(
            LauncherInstrument,
            [(b"*IDN?\n", b"OK LABQC-LAUNCHER,RIG1,0042,1.3\n"),
             (b"STATUS?\n", b"! DISARMED TIMEOUT\nOK STATE=ARMED PRESSURE_KPA=412.5 "
                            b"VALVE=CLOSED INTERLOCK=CLOSED PULSE_MS=50 SHOTS=7\r\n"),
             (b"ARM\n", b"OK ARMED\n"), (b"FIRE\n", b"OK FIRED T_US=123456789\n"),
             (b"SAFE\n", b"OK SAFE\n")], reply_timeout=0.2) as ln:
        assert ln.identify() == {"maker": "LABQC-LAUNCHER", "model": "RIG1", "serial": "0042",
                                 "firmware": "1.3"}
        st = ln.status()
        assert (st.state, st.pressure_kpa, st.valve_open, st.interlock_closed, st.pulse_ms,
                st.shots) == ("ARMED", 412.5, False, True, 50, 7)
        assert ln.events == ["DISARMED TIMEOUT"]
        ln.arm()
        assert ln.fire() == 123456789
        ln.safe()


@needs_pymeasure
def test_launcher_pulse_refusal_id_and_shutdown_is_safe():
    with expected_protocol(
            LauncherInstrument,
            [(b"PULSE 80\n", b"OK PULSE_MS=80\n"), (b"PULSE?\n", b"OK PULSE_MS=80\n"),
             (b"FIRE\n", b"ERR 3 NOT ARMED\n"),
             (b"*IDN?\n", b"OK LABQC-LAUNCHER,RIG1,0042,1.3\n"),
             (b"SAFE\n", b"OK SAFE\n")], reply_timeout=0.2) as ln:
        ln.pulse_ms = 80
        assert ln.pulse_ms == 80
        with pytest.raises(DeviceCommandError, match="refused 'FIRE': ERR 3 NOT ARMED"):
            ln.fire()
        assert ln.id == "LABQC-LAUNCHER,RIG1,0042,1.3"
        ln.shutdown()
        assert ln.isShutdown


@needs_pymeasure
def test_launcher_no_reply_times_out():
    with expected_protocol(LauncherInstrument, [(b"ARM\n", b"")], reply_timeout=0.2) as ln:
        with pytest.raises(ProtocolError, match="did not answer 'ARM' within 0.2 s"):
            ln.arm()


@needs_pymeasure
def test_what_the_adapter_argument_takes():
    import serial

    import drivers.sim  # noqa: F401

    conn = serial.serial_for_url(f"sim://launcher?{FAST}&id=pm-arg", timeout=0.01)
    with LauncherInstrument(conn) as ln:  # an open pyserial port
        assert isinstance(ln.adapter, SerialAdapter) and ln.adapter.connection is conn
        assert ln.pulse_ms == 50
    assert not conn.is_open
    with pytest.raises(DriverError, match=r"cannot open the port 'sim://laser\?v=99'.*v='99' "
                                          r"outside the allowed range"):
        ILD1420Instrument("sim://laser?v=99")
    with pytest.raises(DriverError, match="adapter must be a PyMeasure adapter, a pyserial "
                                          "port, or a device path / pyserial URL; got int"):
        LauncherInstrument(42)


@needs_pymeasure
def test_plain_drivers_take_a_protocol_adapter():
    """The issue's failure ('ProtocolAdapter' object has no attribute 'in_waiting'): the
    drivers themselves accept an adapter."""
    adapter = ProtocolAdapter([(b"*IDN?\n", b"OK A,B,C,D\n")])
    assert Launcher(adapter, reply_timeout=0.2).identify()["firmware"] == "D"
    assert adapter._index == 1
    adapter = ProtocolAdapter([(b"RESETCNT" + CRLF, b"->")])
    ILD1420(adapter, reply_timeout=0.2).reset_counter()
    assert adapter._index == 1


# ------------------------------------------------------------------ the shim
@needs_pymeasure
def test_adapter_port_reads_what_a_protocol_adapter_holds():
    adapter = ProtocolAdapter([(b"X", b"abcdef"), (None, b"gh")])
    port = as_port(adapter)
    assert isinstance(port, AdapterPort) and as_port(port) is port
    assert port.write(b"X") == 1 and port.in_waiting == 0
    assert port.read(2) == b"ab" and port.in_waiting == 4
    assert port.read(10) == b"cdef"
    assert port.read(10) == b"gh", "device-initiated message"
    assert port.read(10) == b"", "nothing left: a quiet line"
    with pytest.raises(AttributeError):
        port.sim_truth  # noqa: B018 - the mock connection is never asked
    assert port.baudrate is None, "no line speed known"
    port.baudrate = 115200
    assert port.baudrate == 115200 == adapter.connection.baudrate
    given = ProtocolAdapter([], connection_attributes={"baudrate": 691200})
    assert AdapterPort(given).baudrate == 691200


@needs_pymeasure
def test_adapter_port_on_a_serial_adapter_is_the_serial_port():
    import serial

    import drivers.sim  # noqa: F401

    conn = serial.serial_for_url(f"sim://launcher?{FAST}&id=pm-shim", timeout=0.01)
    port = AdapterPort(SerialAdapter(conn))
    port.write(b"PULSE?\n")
    line = b""
    while not line.endswith(b"\n"):
        line += port.read(max(1, port.in_waiting))
    assert line == b"OK PULSE_MS=50\n"
    assert port.timeout == 0.01, "unknown attributes come from the serial port"
    port.baudrate = 57600
    assert conn.baudrate == 57600
    port.close()
    assert not conn.is_open


# ------------------------------------------------------------------ on the simulated rig
@needs_pymeasure
def test_instruments_on_a_serial_adapter_record_from_the_simulated_rig():
    rig = f"{FAST}&id=pm-rig&seed=3"
    with LauncherInstrument(f"sim://launcher?{rig}") as ln, \
            ILD1420Instrument(f"sim://laser?{rig}") as s:
        assert isinstance(s.adapter, SerialAdapter)
        info = s.identify()
        assert info.model == "ILD1420-50" and s.measuring_range == pytest.approx(0.05)
        assert s.configure(rate_hz=2000.0) == ["DIST1", "COUNTER", "TIMESTAMP"]
        s.start_stream("software")
        got = s.read_samples(timeout=0.5)
        while got.n < 50:
            more = s.read_samples(timeout=0.5)
            assert more.n, "the simulated sensor stopped streaming"
            got = more if got.n == 0 else type(got)(
                counts=np.concatenate((got.counts, more.counts)),
                counter=np.concatenate((got.counter, more.counter)))
        s.stop_stream()
        # consecutive counters (no lost sample) and a position inside the 50 mm range
        np.testing.assert_array_equal(np.diff(got.counter.astype(np.int64)), 1)
        x = s.counts_to_m(got.counts)
        assert np.all((x > 0.0) & (x < 0.05)), x[:5]
        assert ln.status().state == "SAFE"
        ln.arm()
        assert ln.fire() >= 0
        assert ln.status().shots == 1


@needs_pymeasure
def test_ild2300_instrument_streams_10_khz_from_its_simulated_twin():
    with ILD2300Instrument(f"sim://laser?{FAST}&id=pm-2300&calib={HIGHSPEED}") as s:
        assert s.identify().model == "ILD2300-50"
        assert s.configure(rate_hz=10000.0) == ["DIST1", "COUNTER"]
        assert s.warnings == ["left out TIMESTAMP: 3 values at 10000 Hz do not fit 921.6 kBd"]
        s.start_stream("software")
        got = s.read_samples(timeout=0.5)
        s.stop_stream()
    assert got.n > 10
    np.testing.assert_array_equal(np.diff(got.counter.astype(np.int64)), 1)
    with pytest.raises(DriverError, match="691200 or 921600 Bd"):
        ILD2300Instrument(f"sim://laser?{FAST}&calib={HIGHSPEED}", baudrate=115200)


# ------------------------------------------------------------------ the base install's fallback
STREAM_PAIRS = [(b"TRIGGERSW" + CRLF, b"->"), (None, _blocks(0, 3)),
                (b"TRIGGERCOUNT 0" + CRLF, b"->")]


def _stream_through(s):
    s.set_layout(["COUNTER", "TIMESTAMP"])
    s.trigger_sw()
    got = s.read_samples(timeout=0.05).counter.tolist()
    s.triggercount = 0
    return got


def test_expected_port_delivers_device_messages_and_checks_unread_replies():
    port = ExpectedPort(list(STREAM_PAIRS))
    assert _stream_through(ILD1420(port, reply_timeout=0.2)) == [0, 1, 2]
    port.assert_done()
    assert port.read(10) == b"", "nothing left: a quiet line"
    port = ExpectedPort([(b"X", b"ok"), (None, b"later")])
    port.write(b"X")
    assert port.read(2) == b"ok"
    with pytest.raises(AssertionError, match="1 expected exchange.*next: None"):
        port.assert_done()
    port = ExpectedPort([(b"X", b"reply")])
    port.write(b"X")
    with pytest.raises(AssertionError, match=r"5 reply byte\(s\) not read: b'reply'"):
        port.assert_done()
    port = ExpectedPort([(None, b"first")])
    with pytest.raises(AssertionError, match="while the device was to send b'first'"):
        port.write(b"X")


@needs_pymeasure
def test_the_fallback_and_pymeasure_agree_on_one_exchange_list():
    port = ExpectedPort(list(STREAM_PAIRS))
    by_fallback = _stream_through(ILD1420(port, reply_timeout=0.2))
    port.assert_done()
    with expected_protocol(ILD1420Instrument, list(STREAM_PAIRS), reply_timeout=0.2) as s:
        by_pymeasure = _stream_through(s)
    assert by_fallback == by_pymeasure == [0, 1, 2]
