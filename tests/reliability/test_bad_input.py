"""Bad input at the edges: one clear message, no traceback, nothing half-written."""

import numpy as np
from typer.testing import CliRunner

from labqc.cli import app
from labqc.io import read_trace
from labqc.io.csvfile import write_trace_csv
from labqc.signal.synthetic import hertz_contact, synthetic_trace

runner = CliRunner()


def _csv(tmp_path, name="t.csv"):
    tr, _ = synthetic_trace(hertz_contact(165e3, 0.025, 6.28, 0.285, 0.42, damping=1.0), 0.285, 0.067,
                            noise=2e-6, surface=0.03, seed=1)
    return write_trace_csv(tr, tmp_path / name, meta=False)


def test_utf8_bom_csv_from_a_spreadsheet_is_read(tmp_path):
    path = _csv(tmp_path)
    raw = path.read_bytes()
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + raw)
    a, b = read_trace(path), read_trace(bom)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x, b.x)
    res = runner.invoke(app, ["analyse", str(bom), "--rig", "calibration/rig-reference.toml"])
    assert res.exit_code == 0, res.output


import pytest  # noqa: E402


@pytest.mark.parametrize("opt, value, needle", [
    ("--M", "-1", "--M must be a finite number in (0, 1000] kg, got -1"),
    ("--M", "0", "--M must be a finite number in (0, 1000] kg, got 0"),
    ("--M", "nan", "--M must be a finite number in (0, 1000] kg, got nan"),
    ("--R", "-1", "--R must be a finite number in (0, 1] m, got -1"),
])
def test_analyse_refuses_unphysical_rig_numbers(tmp_path, opt, value, needle):
    path = _csv(tmp_path)
    res = runner.invoke(app, ["analyse", str(path), opt, value])
    assert res.exit_code == 1 and needle in res.output, res.output
    assert "Traceback" not in res.output


def test_identify_refuses_unphysical_numbers_before_work(tmp_path):
    path = _csv(tmp_path)
    res = runner.invoke(app, ["identify", str(path), "--model", "SRKV", "--Y", "1e300"])
    assert res.exit_code == 1 and "--Y must be a finite number in (1, 1e+12] Pa" in res.output
