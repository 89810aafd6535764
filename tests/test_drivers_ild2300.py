"""ILD2300 driver, byte for byte: the commands it sends, the frames it decodes.

The frames are written out by hand from the manual's value format (optoNCDT 2300 manual
9.1 p. 94: raw distances 0 ... 65519, 643 the start and 64876 the end of the measuring range;
p. 86: an 18-bit counter, the timestamp as bits 8 ... 25 of a 1 us clock), in the L, M, H
layout of drivers/README.md -- not produced by the encoder under test.
"""

from __future__ import annotations

import numpy as np
import pytest

from drivers.errors import DeviceCommandError, DriverError
from drivers.optoncdt.ild2300 import BAUD_RATES, RATES_HZ, ILD2300, fits_line
from drivers.registry import driver_for
from drivers.sensor import missing_members
from drivers.testing import ExpectedPort

CRLF = b"\r\n"
INFO = (b"Name: ILD2300-50\r\nSerial: 11110001\r\nMeasuring range: 50.00mm\r\n"
        b"Version: 001.002\r\n->")

# (raw value, its three bytes L, M, H as the sensor sends them; first value of a block)
FRAMES = [
    (0, b"\x00\x40\x80"),          # reserve before the range, its first count
    (643, b"\x03\x4a\x80"),        # start of the measuring range
    (32760, b"\x38\x7f\x87"),      # mid-range
    (64876, b"\x2c\x75\x8f"),      # end of the measuring range
    (65519, b"\x2f\x7f\x8f"),      # end of the reserve after the range
    (262076, b"\x3c\x7e\xbf"),     # an error value (D16, D17 set)
]
COUNTER_MAX = b"\x3f\x7f\xff"      # 262143 as an additional value (F = 1)


def drv(pairs, baud=921600, **kw):
    port = ExpectedPort(pairs)
    port.baudrate = baud
    return ILD2300(port, reply_timeout=0.2, **kw), port


def test_registry_serves_ild2300_models_with_a_complete_driver():
    assert driver_for("ILD2300-50") is ILD2300 and driver_for("ild2300-10") is ILD2300
    assert missing_members(ILD2300) == []
    assert ILD2300.allowed_rates_hz == (1500.0, 2500.0, 5000.0, 10000.0, 20000.0, 30000.0,
                                        49140.0)


@pytest.mark.parametrize("value,frame", FRAMES)
def test_manual_frames_decode_byte_exact(value, frame):
    s, port = drv([])
    port.feed(frame)
    got = s.read_samples(timeout=0.05)
    assert got.counts.tolist() == [value]


def test_frames_scale_to_the_manuals_distances():
    """d = (1.02 x / 65520 - 0.01) MR: 643 -> ~0 (start of range), 64876 -> ~MR (end)."""
    s, port = drv([])
    s.measuring_range = 0.05
    port.feed(b"".join(f for _, f in FRAMES))
    got = s.read_samples(timeout=0.05)
    d = s.counts_to_m(got.counts)
    mr = 0.05
    want = [(1.02 * x / 65520 - 0.01) * mr for x, _ in FRAMES[:-1]]
    np.testing.assert_allclose(d[:-1], want, rtol=0, atol=1e-15)
    count = 1.02 * mr / 65520  # one count [m]
    assert abs(d[1]) < count and abs(d[3] - mr) < 2 * count, "range ends within 2 counts"
    assert d[0] == pytest.approx(-0.01 * mr, abs=1e-15) and np.isnan(d[-1])
    assert s.is_error(got.counts).tolist() == [False] * 5 + [True]
    assert s.is_error([65520]).tolist() == [True], "65520 is beyond the ILD2300's 0..65519"


def test_block_with_counter_and_timestamp_and_reply_between_blocks():
    """A block: distance (F = 0), counter, timestamp (F = 1), in GETOUTINFO_RS422 order; a
    reply interleaved between blocks is read as text, the values kept."""
    s, port = drv([(b"GETINFO" + CRLF, INFO)])
    s.set_layout(["COUNTER", "TIMESTAMP"])
    ts_1000 = b"\x28\x4f\xc0"  # 1000 = 0x3E8 (256 us ticks) as an additional value
    block = FRAMES[2][1] + COUNTER_MAX + ts_1000
    port.feed(block)
    s.get_info()
    port.feed(block)
    a = s.read_samples(timeout=0.05)  # the block that came before the reply
    b = s.read_samples(timeout=0.05)
    assert a.counts.tolist() == b.counts.tolist() == [32760]
    assert a.counter.tolist() == b.counter.tolist() == [262143]
    # 1000 ticks of 256 us = 256 ms = 25600 ticks of 10 us (the unit of Samples.timestamp)
    assert a.timestamp.tolist() == b.timestamp.tolist() == [25600]
    assert s.info["Name"] == "ILD2300-50"


@pytest.mark.parametrize("attr,value,sent", [
    ("measrate", 1500.0, b"MEASRATE 1.5"),
    ("measrate", 10000.0, b"MEASRATE 10"),
    ("measrate", 49140.0, b"MEASRATE 49"),
    ("outadd", ["COUNTER", "TIMESTAMP"], b"OUTADD_RS422 COUNTER TIMESTAMP"),
    ("outadd", [], b"OUTADD_RS422 NONE"),
    ("output", "rs422", b"OUTPUT RS422"),
    ("trigger", "SOFTWARE", b"TRIGGER SOFTWARE"),
    ("triggercount", 0, b"TRIGGERCOUNT 0"),
])
def test_set_commands_byte_exact(attr, value, sent):
    s, port = drv([(sent + CRLF, b"->")])
    setattr(s, attr, value)
    port.assert_done()


@pytest.mark.parametrize("reply,hz", [(b"MEASRATE 49\r\n->", 49140.0),
                                      (b"MEASRATE 2.5\r\n->", 2500.0)])
def test_measrate_query(reply, hz):
    s, port = drv([(b"MEASRATE" + CRLF, reply)])
    assert s.measrate == hz


@pytest.mark.parametrize("bad", [1200.0, 1000.0, 4000.0, 49020.0, 50000.0])
def test_only_the_manuals_rates_are_sent(bad):
    s, port = drv([])  # nothing may be written
    with pytest.raises(DriverError, match="1500, 2500, 5000, 10000, 20000, 30000, 49140 Hz"):
        s.configure(rate_hz=bad, outputs=("COUNTER",))
    with pytest.raises(DriverError):
        s.measrate = bad
    assert port.sent == []


def test_only_the_known_baud_rates():
    with pytest.raises(DriverError, match="691200 or 921600 Bd"):
        ILD2300.open("sim://laser?id=b", baudrate=115200)
    s, port = drv([])
    with pytest.raises(DriverError):
        s.set_baudrate(3_000_000)
    assert port.sent == [] and BAUD_RATES == (691200, 921600)


def test_identify_quiets_the_line_by_trigger_and_reads_getinfo():
    s, port = drv([(b"ECHO OFF" + CRLF, b"->"), (b"TRIGGER SOFTWARE" + CRLF, b"->"),
                   (b"GETINFO" + CRLF, INFO)])
    info = s.identify()
    port.assert_done()
    assert (info.model, info.serial, info.measuring_range) == ("ILD2300-50", "11110001", 0.05)


def test_measuring_range_from_the_model_name_when_getinfo_has_none():
    s, port = drv([(b"GETINFO" + CRLF, b"Name: ILD2300-20\r\nSerial: 7\r\n->")])
    s.get_info()
    assert s.measuring_range == pytest.approx(0.02, rel=1e-12)


def test_configure_keeps_what_fits_the_line():
    """BR > 33 * rate * values (manual Fig. 32): at 10 kHz on 921.6 kBd 2 values fit
    (660 kBd) and 3 do not (990 kBd), so the timestamp is left out and said so."""
    assert fits_line(10000, 2, 921600) and not fits_line(10000, 3, 921600)
    s, port = drv([(b"MEASRATE 10" + CRLF, b"->"), (b"OUTADD_RS422 COUNTER" + CRLF, b"->"),
                   (b"GETOUTINFO_RS422" + CRLF, b"GETOUTINFO_RS422 DIST1 COUNTER\r\n->")])
    assert s.configure(rate_hz=10000.0, outputs=("COUNTER", "TIMESTAMP")) == ["DIST1",
                                                                                "COUNTER"]
    port.assert_done()
    assert any("TIMESTAMP" in w for w in s.warnings)


def test_configure_at_5_khz_keeps_counter_and_timestamp_in_the_outinfo_order():
    s, port = drv([(b"MEASRATE 5" + CRLF, b"->"),
                   (b"OUTADD_RS422 COUNTER TIMESTAMP" + CRLF, b"->"),
                   (b"GETOUTINFO_RS422" + CRLF,
                    b"GETOUTINFO_RS422 DIST1 COUNTER TIMESTAMP\r\n->")])
    assert s.configure(rate_hz=5000.0) == ["DIST1", "COUNTER", "TIMESTAMP"]
    assert s.warnings == []


def test_configure_refuses_a_rate_the_line_cannot_carry():
    s, port = drv([], baud=691200)
    with pytest.raises(DriverError, match="needs more than 3243.24 kBd"):
        s.configure(rate_hz=49140.0, outputs=("COUNTER",))
    assert port.sent == []


def test_two_digit_error_and_warning_replies():
    s, port = drv([(b"MEASRATE 10" + CRLF, b"E32 Timeout\r\n->"),
                   (b"TRIGGER SOFTWARE" + CRLF, b"W12 some warning\r\n->")])
    with pytest.raises(DeviceCommandError) as exc:
        s.measrate = 10000.0
    assert exc.value.code == "E32"
    s.trigger = "SOFTWARE"
    assert s.warnings == ["TRIGGER SOFTWARE: W12 some warning"]


def test_echo_on_reply_command_ok_is_stripped():
    s, port = drv([(b"TRIGGER" + CRLF, b"TRIGGER ok\r\nTRIGGER SOFTWARE\r\n->")])
    assert s.trigger == "SOFTWARE"


def test_start_and_stop_stream_sequences():
    s, port = drv([(b"TRIGGER SOFTWARE" + CRLF, b"->"), (b"TRIGGERCOUNT 16383" + CRLF, b"->"),
                   (b"OUTPUT RS422" + CRLF, b"->"), (b"TRIGGERSW" + CRLF, b"->"),
                   (b"TRIGGERCOUNT 0" + CRLF, b"->")])
    s.start_stream("software")
    s.stop_stream()
    port.assert_done()
    s, port = drv([(b"TRIGGER NONE" + CRLF, b"->"), (b"OUTPUT RS422" + CRLF, b"->"),
                   (b"TRIGGER SOFTWARE" + CRLF, b"->")])
    s.start_stream("continuous")
    s.stop_stream()
    port.assert_done()


def test_rates_fit_the_line_as_the_manual_dimensions_it():
    """Every rate with the distance alone at 921.6 kBd except 30 and 49.14 kHz (33 bits per
    value: 990 and 1621.6 kBd)."""
    fit = [r for r in RATES_HZ if fits_line(r, 1, 921600)]
    assert fit == [1500.0, 2500.0, 5000.0, 10000.0, 20000.0]
