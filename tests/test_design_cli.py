"""`labqc design`: JSON keys (CONTRACT.md), text output, plots, clean one-line errors."""

import json
import math

import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.design import design_protector
from labqc.solvers import hertz_scales

runner = CliRunner()
RIG = ["--R", "0.025", "--M", "6.28", "--V", "0.285", "--E", "165e3"]


@pytest.fixture(scope="module")
def mx_json():
    res = runner.invoke(app, ["design", "--model", "MX", "--source", "simulate", "--json", *RIG])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_help_lists_design():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0 and "design" in res.output
    res = runner.invoke(app, ["design", "--help"])
    assert res.exit_code == 0
    for opt in ("--model", "--shape-param", "--w-u", "--R", "--M", "--V", "--E", "--json",
                "--plot"):
        assert opt in res.output, opt


def test_json_contract_keys(mx_json):
    assert set(mx_json["optimum"]) == {"weighted", "l2", "minmax", "min_restitution"}
    for crit, o in mx_json["optimum"].items():
        assert "Pi_tau_theta" in o and "tau" in o, crit
    assert mx_json["source"] == "simulation"
    assert mx_json["provenance"]["labqc"] and mx_json["provenance"]["curves"]["solver"] == "mdr"
    assert mx_json["weights"] == {"w_u": 0.5, "w_a": 0.5}


def test_json_values_match_the_python_api(mx_json):
    d = design_protector("MX", source="simulate", R=0.025, M=6.28, V=0.285, E=165e3)
    hs = hertz_scales(0.025, 6.28, 0.285, 165e3)
    for crit in ("weighted", "l2", "minmax"):
        o = mx_json["optimum"][crit]
        assert o["Pi_tau_theta"] == pytest.approx(d.optimum[crit].Pi_tau_theta, rel=1e-12)
        assert o["tau"] == pytest.approx(o["Pi_tau_theta"] * hs.theta, rel=1e-12), \
            "tau [s] = Pi_tau_theta * theta"


def test_dimensionless_json_has_no_tau():
    res = runner.invoke(app, ["design", "--model", "SLS", "--shape-param", "0.9", "--w-u", "0.3",
                              "--source", "simulate", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["weights"] == {"w_u": 0.3, "w_a": pytest.approx(0.7)}
    for o in data["optimum"].values():
        assert "tau" not in o and o["Pi_tau_theta"] > 0
    assert "impact" not in data and data["shape"] == 0.9


def test_text_output_and_plot(tmp_path):
    png = tmp_path / "mx.png"
    res = runner.invoke(app, ["design", "--model", "MX", "--source", "simulate", *RIG,
                              "--plot", str(png)])
    assert res.exit_code == 0, res.output
    for word in ("weighted", "l2", "minmax", "min_restitution", "direct simulation",
                 "no-rebound limit", "tau = "):
        assert word in res.output, word
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, msg", [
    (["--model", "MX", "--w-u", "0.7", "--w-a", "0.5"], "weights must sum to 1"),
    (["--model", "MX", "--w-u", "-0.1"], "weights must lie in [0, 1]"),
    (["--model", "SLS"], "needs its shape parameter alpha"),
    (["--model", "MX", "--shape-param", "0.5"], "no shape parameter"),
    (["--model", "LOG", "--shape-param", "10", "--R", "0.025"], "missing M, V, E"),
    (["--model", "FOO"], "unknown model"),
    (["--model", "MX", "--plot", "out.txt"], "plot file must end in"),
])
def test_bad_input_is_one_line_exit_1(args, msg):
    res = runner.invoke(app, ["design", *args, "--source", "simulate"])
    assert res.exit_code == 1, res.output
    assert msg in res.output
    assert "Traceback" not in res.output
    assert res.output.strip().count("\n") == 0, res.output


def test_model_without_curves_fails_clearly(tmp_path):
    missing = tmp_path / "none.h5"
    res = runner.invoke(app, ["design", "--model", "MX", "--source", "library",
                              "--library", str(missing)])
    assert res.exit_code == 1 and "library file not found" in res.output
    res = runner.invoke(app, ["design", "--model", "SRKV", "--shape-param", "0.9", "--chi", "0.3",
                              "--library", str(missing)])
    assert res.exit_code == 1 and "no finite-specimen master curves for SRKV" in res.output


def test_auto_source_says_when_it_falls_back(tmp_path):
    missing = tmp_path / "none.h5"
    res = runner.invoke(app, ["design", "--model", "MX", "--library", str(missing), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["source"] == "simulation"
    assert "library file not found" in data["provenance"]["curves"]["library_not_used"]
    assert math.isfinite(data["optimum"]["weighted"]["Pi_tau_theta"])
