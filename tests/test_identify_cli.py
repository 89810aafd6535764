"""``labqc identify``, ``identify-relaxation``, ``identify-creep``: contract keys, options,
precedence of direct options over the rig file, and one-line errors (exit 1)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.calibration import reference_rig_path
from labqc.cli import app
from labqc.identify import CreepRecord, RelaxationRecord, write_creep, write_relaxation
from labqc.io import write_trace
from labqc.materials import SRKV, LogCreep
from labqc.solvers import Impactor, Specimen, simulate
from labqc.trace import Trace
from tests.test_identify_library import identify_test_library

runner = CliRunner()


def _trace(mat, V, path, seed=0):
    from labqc.signal.synthetic import ContactHistory, synthetic_trace

    r = simulate(mat, Impactor(V=V, friction=0.42076), Specimen(), tol=1e-5)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, 0.067, seed=seed)
    write_trace(tr, path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify-cli")
    srkv = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    log = LogCreep(E0=3e6, lam=2.0, tau=5e-3)
    out = {"lib": str(identify_test_library()),
           "srkv": str(_trace(srkv, 0.285, d / "srkv.csv", seed=1)),
           "srkv_h5": str(_trace(srkv, 0.285, d / "srkv.h5", seed=2)),
           "log": str(_trace(log, 0.4, d / "log.csv", seed=3))}
    t = np.linspace(1.0, 600.0, 600)
    out["relax"] = str(write_relaxation(RelaxationRecord.from_arrays(
        t, np.full(t.size, 12.3), np.full(t.size, 0.005)), d / "relax.csv"))
    F = 4 / 3 * math.sqrt(0.025) * 0.005 ** 1.5 * log.R(t)
    out["relax_fluid"] = str(write_relaxation(RelaxationRecord.from_arrays(
        t, F, np.full(t.size, 0.005)), d / "relax_fluid.csv"))
    tc = np.arange(0.0, 1000.0, 0.1)
    eps = 11300.0 / 6.0 * (log.J_integral(tc) - log.J_integral(np.maximum(tc - 6.0, 0.0)))
    out["creep"] = str(write_creep(CreepRecord.from_arrays(
        tc, eps, stress=11300.0 * np.clip(tc / 6.0, 0, 1)), d / "creep.h5"))
    flat = Trace.from_arrays(np.arange(400) / 1200.0, np.full(400, 0.01) +
                             np.random.default_rng(0).normal(0, 2e-6, 400))
    out["flat"] = str(write_trace(flat, d / "flat.csv"))
    return out


def _json(result):
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_identify_json_has_the_contract_keys(files):
    r = runner.invoke(app, ["identify", files["srkv"], "--model", "SRKV", "--Y", "165e3",
                            "--surface", "0.03", "--library", files["lib"], "--json"])
    d = _json(r)
    for key in ("model", "parameters", "confidence", "pi", "candidates", "verification"):
        assert key in d, key
    assert d["model"] == "SRKV"
    assert set(d["parameters"]) == set(d["confidence"]) == {"E_inf", "gamma", "tau"}
    for key in ("nrmse_u", "err_u_max", "err_t_u", "err_v_final", "passed"):
        assert key in d["verification"], key
    assert d["verification"]["passed"] is True
    assert abs(d["parameters"]["gamma"] - 0.97) < 0.02
    assert d["parameters"]["tau"] == pytest.approx(0.76, rel=0.15)
    assert d["pi"]["Pi_tau_theta"] > 0 and d["candidates"][0]["status"] == "selected"


def test_identify_text_output_and_rig_precedence(files):
    # the reference rig says 100 mm thick; --thickness inf (a direct option) wins
    r = runner.invoke(app, ["identify", files["srkv_h5"], "--model", "SRKV", "--Y", "165e3",
                            "--rig", str(reference_rig_path()), "--thickness", "inf",
                            "--library", files["lib"], "--json"])
    d = _json(r)
    assert d["setup"]["thickness"] == "inf" and d["setup"]["R"] == 0.025
    assert d["setup"]["friction_force"] == pytest.approx(0.42076)
    r = runner.invoke(app, ["identify", files["srkv"], "--model", "SRKV", "--Y", "165e3",
                            "--surface", "0.03", "--library", files["lib"], "--no-verify"])
    assert r.exit_code == 0, r.output
    assert "E_inf" in r.output and "candidate" in r.output and "verified" not in r.output


def test_identify_log_with_creep_file_and_refinement(files):
    r = runner.invoke(app, ["identify", files["log"], "--model", "LOG", "--creep",
                            files["creep"], "--surface", "0.03", "--library", files["lib"],
                            "--refine", "--json"])
    d = _json(r)
    assert d["method"] == "refine"
    assert d["priors"][0]["name"] == "lambda_over_E0"
    assert d["priors"][0]["value"] == pytest.approx(2.0 / 3e6, rel=2e-3)
    assert d["parameters"]["lam"] == pytest.approx(2.0, rel=0.075)
    assert d["parameters"]["tau"] == pytest.approx(5e-3, rel=0.1)
    assert d["refinement"]["nuisance"][0]["V"] == pytest.approx(0.4, rel=1e-3)
    assert d["creep"]["model_check"]["LOG"]["consistent"] is True


def test_identify_errors_are_one_line(files):
    cases = [
        (["identify", files["log"], "--model", "LOG", "--Y", "1e6", "--surface", "0.03",
          "--library", files["lib"]], "equilibrium modulus"),
        (["identify", files["flat"], "--model", "SRKV", "--Y", "1e5"],
         "trace analysis failed"),
        (["identify", files["srkv"], "--model", "SRKV", "--Y", "165e3", "--surface", "0.03",
          "--library", files["lib"], "--threshold", "nrmse_v=0.1"],
         "unknown verification threshold"),
        (["identify", files["srkv"], "--model", "KV", "--library", files["lib"]],
         "unknown model"),
        (["identify", files["srkv"], "--model", "SRKV", "--Y", "165e3", "--relaxation",
          files["relax"], "--library", files["lib"]], "given twice"),
    ]
    for args, msg in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 1, (args, r.output)
        lines = [x for x in r.output.strip().splitlines() if x]
        assert len(lines) == 1 and lines[0].startswith("error:"), r.output
        assert msg in lines[0], (msg, lines[0])
        assert "Traceback" not in r.output


def test_identify_relaxation_command(files):
    d = _json(runner.invoke(app, ["identify-relaxation", files["relax"], "--R", "0.025",
                                  "--json"]))
    assert d["Y"] == pytest.approx(165.0e3, rel=1e-3) and d["plateau_found"] is True
    r = runner.invoke(app, ["identify-relaxation", files["relax_fluid"], "--R", "0.025"])
    assert r.exit_code == 1 and "no force plateau" in r.output
    r = runner.invoke(app, ["identify-relaxation", files["relax_fluid"], "--R", "0.025",
                            "--allow-no-plateau"])
    assert r.exit_code == 0 and "warning: no force plateau" in r.output
    d = _json(runner.invoke(app, ["identify-relaxation", files["relax"], "--R", "0.025",
                                  "--profile", "sphere", "--json"]))
    assert d["correction"] > 1.01


def test_identify_creep_command(files):
    d = _json(runner.invoke(app, ["identify-creep", files["creep"], "--model", "LOG",
                                  "--json"]))
    assert d["lambda_over_E0"] == pytest.approx(2.0 / 3e6, rel=2e-3)
    assert d["priors"][0]["name"] == "lambda_over_E0"
    r = runner.invoke(app, ["identify-creep", files["creep"], "--model", "PL"])
    assert r.exit_code == 1 and "contradicts the PL model" in r.output
    r = runner.invoke(app, ["identify-creep", files["creep"]])
    assert r.exit_code == 0 and "lam/E0" in r.output and "slope" in r.output
