"""Test conditions (standard, conditioning, density) from the spec and lot.toml: parsed in SI,
shown in the report's units, "not stated" when absent; bad values are refused by name."""

import math

import pytest

from labqc.errors import LabqcError
from labqc.qc import parse_spec
from labqc.qc.lot import discover_lot
from labqc.qc.synthetic import write_synthetic_lot
from labqc.report.conditions import condition_rows

BASE = ("[product]\nname = \"F\"\ncode = \"F\"\n[conditions]\nR_m = 0.025\nM_kg = 6.28\n"
        "V_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n{extra}[sampling]\n"
        "specimens = 1\nimpacts_per_specimen = 1\n[measured]\n"
        "u_max = {{ min = 1e-3, max = 9e-3 }}\n")


def test_spec_conditions_parsed_in_si_and_shown_in_report_units():
    s = parse_spec(BASE.format(extra='standard = "ISO 6603-2"\nconditioning_temperature_C = 23\n'
                                     "conditioning_humidity_percent = 50\n"
                                     "conditioning_time_h = 88\ndensity_kg_m3 = 110\n"))
    c = s.conditions
    assert c.standard == "ISO 6603-2"
    assert math.isclose(c.conditioning_temperature, 296.15, rel_tol=0, abs_tol=1e-12)
    assert math.isclose(c.conditioning_humidity, 0.5, rel_tol=1e-15)
    assert math.isclose(c.conditioning_time, 88 * 3600.0, rel_tol=1e-15)
    assert c.density == 110.0
    rows = {r[0]: r[1:] for r in condition_rows(c, {})}
    assert rows["test standard / method"] == ["ISO 6603-2", "not stated"]
    assert rows["conditioning temperature"] == ["23 °C", "not stated"]
    assert rows["conditioning relative humidity"] == ["50 %", "not stated"]
    assert rows["conditioning time"] == ["88 h", "not stated"]
    assert rows["foam density"] == ["110 kg/m³", "not stated"]


def test_nothing_stated_says_so():
    s = parse_spec(BASE.format(extra=""))
    assert all(r[1:] == ["not stated", "not stated"] for r in condition_rows(s.conditions, None))


@pytest.mark.parametrize("line, word", [("conditioning_humidity_percent = 120", "humidity"),
                                         ("density_kg_m3 = 0", "density"),
                                         ("standard = \"  \"", "standard")])
def test_bad_spec_condition_is_refused_by_name(line, word):
    with pytest.raises(LabqcError, match=word):
        parse_spec(BASE.format(extra=line + "\n"))


def test_lot_toml_conditions(tmp_path):
    write_synthetic_lot(tmp_path, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,))
    (tmp_path / "lot.toml").write_text(
        '[conditions]\nstandard = "in-house IM-3"\nconditioning_temperature_C = 22.5\n'
        "density_kg_m3 = 112\n", encoding="utf-8")
    lot = discover_lot(tmp_path)
    s = parse_spec(BASE.format(extra="conditioning_temperature_C = 23\n"))
    rows = {r[0]: r[1:] for r in condition_rows(s.conditions, lot.manifest)}
    assert rows["test standard / method"] == ["not stated", "in-house IM-3"]
    assert rows["conditioning temperature"] == ["23 °C", "22.5 °C"]
    assert rows["foam density"] == ["not stated", "112 kg/m³"]
    (tmp_path / "lot.toml").write_text("[conditions]\ncolour = 1\n", encoding="utf-8")
    with pytest.raises(LabqcError, match="unknown key conditions.colour; allowed: "):
        discover_lot(tmp_path)
    (tmp_path / "lot.toml").write_text("[conditions]\nconditioning_time_h = -1\n",
                                       encoding="utf-8")
    with pytest.raises(LabqcError, match=r"conditions.conditioning_time_h = -1 must be"):
        discover_lot(tmp_path)
