"""Rig and sensor calibration files: loading, validation messages, the calibration formula."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from labqc.calibration import (
    SensorCalibration,
    load_rig,
    load_sensor,
    reference_rig_path,
)
from labqc.errors import LabqcError

GOOD = """
[rig]
name = "test"
M_kg = 2.0
R_m = 0.01
friction_N = 0.1

[sensor]
model = "ILD1420-25"
measuring_range_m = 0.025
sign = -1
offset_m = 0.04
scale = 1.01
sample_rate_Hz = 2000

[specimen]
thickness_m = inf
radius_m = 0.15
nu = 0.3
base = "frictionless"
"""


def _write(tmp_path, text, name="rig.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reference_rig_values():
    rig = load_rig(reference_rig_path())
    assert rig.name == "reference"
    assert rig.M == 6.28 and rig.R == 0.025
    assert math.isclose(rig.friction_force, 6.28 * 0.067, rel_tol=1e-12)
    assert rig.sensor.model == "ILD1420-50" and rig.sensor.measuring_range == 0.05
    assert rig.sensor.sample_rate == 1000.0 and rig.sensor.sign == 1  # an ILD1420 rate
    assert rig.specimen.thickness == 0.1 and rig.specimen.radius == 0.2
    assert rig.specimen.nu == 0.0 and rig.specimen.base == "bonded"
    raw = reference_rig_path().read_bytes()
    assert rig.sha256 == hashlib.sha256(raw).hexdigest()
    assert rig.source.endswith("rig-reference.toml")


def test_good_file_all_keys(tmp_path):
    rig = load_rig(_write(tmp_path, GOOD))
    s = rig.sensor
    assert (s.sign, s.offset, s.scale, s.sample_rate) == (-1, 0.04, 1.01, 2000.0)
    assert s.surface_position is None
    assert rig.specimen.thickness == math.inf and rig.specimen.base == "frictionless"


def test_to_position_formula_and_inverse():
    s = SensorCalibration(model="X", measuring_range=0.05, sign=-1, offset=0.04, scale=1.01)
    d = np.array([0.0, 0.01, 0.025, np.nan])
    x = s.to_position(d)
    expected = -1 * 1.01 * d + 0.04  # the documented formula, written out
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-15, err_msg="x = sign*scale*d+off")
    assert np.isnan(x[-1])
    np.testing.assert_allclose(s.to_reading(x[:3]), d[:3], rtol=0, atol=1e-15,
                               err_msg="to_reading inverts to_position to 1e-15 m")
    # position increases toward the specimen: with sign=-1 the reading decreases
    assert x[1] < x[0]


def test_defaults_and_missing_specimen(tmp_path):
    text = GOOD.split("[specimen]")[0].replace("offset_m = 0.04\n", "").replace(
        "scale = 1.01\n", "").replace("sample_rate_Hz = 2000\n", "")
    rig = load_rig(_write(tmp_path, text))
    assert rig.sensor.offset == 0.0 and rig.sensor.scale == 1.0
    assert rig.sensor.sample_rate == 1000.0  # the default: an ILD1420 rate
    assert rig.specimen.thickness == math.inf and rig.specimen.base == "bonded"


@pytest.mark.parametrize(
    "old,new,needle",
    [
        ("M_kg = 2.0", "M_kg = -2.0", "rig.M_kg = -2.0 is outside the allowed range (0, 1000]"),
        ("M_kg = 2.0", "M_kg = 0", "rig.M_kg = 0.0 is outside the allowed range (0, 1000]"),
        ("M_kg = 2.0", 'M_kg = "heavy"', "rig.M_kg = 'heavy' is not a number"),
        ("M_kg = 2.0\n", "", "rig.M_kg is missing; allowed range (0, 1000]"),
        ("R_m = 0.01", "R_m = 2.0", "rig.R_m = 2.0 is outside the allowed range (0, 1]"),
        ("friction_N = 0.1", "friction_N = -0.1", "rig.friction_N = -0.1 is outside"),
        ("friction_N = 0.1", "friction_N = nan", "rig.friction_N = nan is outside"),
        ("sign = -1", "sign = 0", "sensor.sign = 0 is not allowed; allowed: 1 | -1"),
        ("sign = -1", "sign = true", "sensor.sign = True is not allowed"),
        ("scale = 1.01", "scale = 3", "sensor.scale = 3.0 is outside the allowed range [0.5, 2]"),
        ("sample_rate_Hz = 2000", "sample_rate_Hz = 0", "sensor.sample_rate_Hz = 0.0 is outside"),
        ("measuring_range_m = 0.025", "measuring_range_m = 0.05",
         "does not match the model 'ILD1420-25'"),
        ("nu = 0.3", "nu = 0.5", "specimen.nu = 0.5 is outside the allowed range [0, 0.5)"),
        ("thickness_m = inf", "thickness_m = -inf", "specimen.thickness_m = -inf is outside"),
        ("thickness_m = inf", "thickness_m = 0.0", "allowed range (0, 10] or inf"),
        ('base = "frictionless"', 'base = "glued"',
         "specimen.base = 'glued' is not allowed; allowed: bonded | frictionless"),
        ("M_kg = 2.0", "M_kg = 2.0\nmass = 3", "unknown key rig.mass; allowed keys in [rig]"),
        ("[specimen]", "[extra]\n[specimen]", "unknown table [extra]"),
    ],
)
def test_validation_messages_name_file_key_range(tmp_path, old, new, needle):
    assert old in GOOD
    p = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(LabqcError) as exc:
        load_rig(p)
    msg = str(exc.value)
    assert str(p) in msg, f"message must name the file: {msg}"
    assert needle in msg, f"expected {needle!r} in {msg!r}"
    assert "\n" not in msg


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(LabqcError, match="does not exist"):
        load_rig(tmp_path / "nope.toml")
    with pytest.raises(LabqcError, match="not valid TOML"):
        load_rig(_write(tmp_path, "[rig\nname="))
    with pytest.raises(LabqcError, match=r"the \[rig\] table is missing"):
        load_rig(_write(tmp_path, "[sensor]\nmodel='x'"))
    with pytest.raises(LabqcError, match=r"\[sensor\] table is missing"):
        load_rig(_write(tmp_path, GOOD.split("[sensor]")[0]))


def test_sensor_file_reference_and_override(tmp_path):
    sensor_text = '[sensor]\nmodel = "ILD1420-50"\nmeasuring_range_m = 0.05\nsign = 1\n'
    _write(tmp_path, sensor_text, "sensor.toml")
    assert load_sensor(tmp_path / "sensor.toml").measuring_range == 0.05
    rig_text = ('[rig]\nname = "r"\nM_kg = 6.28\nR_m = 0.025\nfriction_N = 0.4\n'
                'sensor_file = "sensor.toml"\n')
    rig = load_rig(_write(tmp_path, rig_text))
    assert rig.sensor.model == "ILD1420-50" and rig.sensor.sign == 1
    override = "[sensor]\nsign = -1\noffset_m = 0.05\n"
    rig2 = load_rig(_write(tmp_path, rig_text + override, "r2.toml"))
    assert rig2.sensor.sign == -1 and rig2.sensor.offset == 0.05
    assert rig2.sensor.measuring_range == 0.05
    with pytest.raises(LabqcError, match="unknown table"):
        load_sensor(_write(tmp_path, sensor_text + "[rig]\n", "bad.toml"))


def test_bundled_sensor_file():
    s = load_sensor(reference_rig_path().parent / "sensor-ild1420-50.toml")
    assert s.model == "ILD1420-50" and s.measuring_range == 0.05


def test_as_dict_round_trip_keys():
    rig = load_rig(reference_rig_path())
    d = rig.as_dict()
    assert d["rig"]["M_kg"] == 6.28 and d["sensor"]["measuring_range_m"] == 0.05
    assert d["specimen"]["base"] == "bonded" and d["sha256"] == rig.sha256


def test_packaged_reference_rig_equals_the_calibration_file():
    """labqc/data/rig-reference.toml (installed with the package) mirrors calibration/."""
    from pathlib import Path

    import labqc.calibration as cal

    root = Path(cal.__file__).resolve().parent
    assert (root / "data" / "rig-reference.toml").read_text() == (
        root.parent / "calibration" / "rig-reference.toml").read_text()
    assert cal.reference_rig_path().is_file()
