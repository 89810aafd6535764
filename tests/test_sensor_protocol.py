"""The Sensor protocol: the ILD1420 driver provides it, the registry picks drivers by model,
and what the protocol's conversions say agrees with the codec's closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import registry
from drivers.errors import DeviceCommandError, DriverError
from drivers.optoncdt import codec
from drivers.optoncdt.ild1420 import ILD1420
from drivers.sensor import Sensor, SensorInfo, missing_members
from drivers.testing import ExpectedPort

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
