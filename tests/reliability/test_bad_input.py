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
