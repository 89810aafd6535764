"""The command line: exit codes, JSON output, clean errors, lazy imports."""

import json
import subprocess
import sys

from typer.testing import CliRunner

from labqc.cli import app

runner = CliRunner()


def test_help_lists_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    assert "simulate" in res.output


def test_help_does_not_import_heavy_modules():
    code = ("import sys; import labqc.cli; "
            "heavy = [m for m in ('numba', 'matplotlib', 'h5py', 'scipy', 'pandas') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_simulate_json():
    res = runner.invoke(app, ["simulate", "SRKV", "-p", "E_inf=165e3", "-p", "gamma=0.97",
                              "-p", "tau=0.76", "--V", "0.285", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    for key in ("u_max", "t_u", "a_max", "t_a", "v_final", "t_contact", "pi", "solver"):
        assert key in data
    assert 0 < data["pi"]["Pi_rest"] < 1
    assert data["material"]["model"] == "SRKV"
    assert data["provenance"]["labqc"]


def test_simulate_text():
    res = runner.invoke(app, ["simulate", "ELASTIC", "-p", "E=165e3"])
    assert res.exit_code == 0, res.output
    assert "u_max" in res.output and "Pi_rest" in res.output


def test_bad_parameter_is_one_clean_line():
    for args in (["simulate", "SRKV", "-p", "E_inf=165e3", "-p", "gamma=1.5", "-p", "tau=1"],
                 ["simulate", "SRKV", "-p", "gamma"],
                 ["simulate", "NOPE", "-p", "E=1"],
                 ["simulate", "ELASTIC", "-p", "E=165e3", "--V", "-1"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 1, (args, res.output)
        assert res.output.startswith("error: "), res.output
        assert "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1, res.output


def test_no_rebound_is_a_clean_error():
    res = runner.invoke(app, ["simulate", "MX", "-p", "E=165e3", "-p", "tau=0.001"])
    assert res.exit_code == 1
    assert "no rebound" in res.output


def test_simulate_with_rig_file_and_overrides():
    args = ["simulate", "SRKV", "-p", "E_inf=165e3", "-p", "gamma=0.97", "-p", "tau=0.76",
            "--rig", "calibration/rig-reference.toml", "--json"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["solver"] == "fe"  # the reference rig's 100 mm block
    assert data["specimen"]["thickness"] == 0.1 and data["impactor"]["M"] == 6.28
    assert data["impactor"]["friction"] > 0
    res = runner.invoke(app, args + ["--thickness", "inf", "--M", "5.0"])
    data = json.loads(res.output)
    assert data["solver"] == "mdr" and data["impactor"]["M"] == 5.0  # direct options win
    res = runner.invoke(app, args[:-3] + ["--rig", "missing.toml"])
    assert res.exit_code == 1 and res.output.startswith("error: ")


def test_to_jsonable_handles_numpy_paths_and_non_finite():
    import math
    from pathlib import Path

    import numpy as np

    from labqc._json import to_jsonable

    out = to_jsonable({"a": np.float64(1.5), "b": np.array([1, 2]), "c": float("nan"),
                       "d": -math.inf, "e": Path("/x"), 1: (np.int64(3),)})
    assert out == {"a": 1.5, "b": [1, 2], "c": None, "d": "-inf", "e": "/x", "1": [3]}
    json.dumps(out)


def test_python_dash_m_labqc_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "labqc", "--help"], capture_output=True,
                         text=True, check=True)
    assert "Usage: python -m labqc" in out.stdout and "simulate" in out.stdout
