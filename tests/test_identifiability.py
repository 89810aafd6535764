"""The identifiability report: which combinations the data determine (oracle: LOG at t >> tau).

For LOG creep J(t) = (1 + lam ln(1 + t/tau))/E0 at t >> tau, J depends on a = lam/E0 and
b = 1/E0 + a ln(1/tau) only; data that measure a and b determine those and leave one
direction free: in (ln E0, ln lam, ln tau) the vector (1, 1, -1/lam) keeps both fixed.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from labqc.identify.identifiability import identifiability

E0, LAM, TAU = 45e6, 25.0, 1e-5


def _log_case(rel=1e-3):
    """Identification-like object whose covariance is that of measuring a and b to ``rel``."""
    q = np.array([math.log(E0), math.log10(LAM), math.log(TAU)])
    a = LAM / E0
    b = 1 / E0 - a * q[2]
    ln10 = math.log(10.0)
    # rows: d ln a / dq, d ln b / dq (q = ln E0, log10 lam, ln tau)
    J = np.array([[-1.0, ln10, 0.0],
                  [(-1 / E0 + a * q[2]) / b, -a * q[2] * ln10 / b, -a / b]])
    F = J.T @ J / rel**2
    cov = np.linalg.inv(F + 1e-10 * np.eye(3))  # the null direction: variance ~ 1e10
    return SimpleNamespace(model="LOG", parameters={"E0": E0, "lam": LAM, "tau": TAU},
                           q=tuple(q), cov_q=cov, priors=[], nu=0.0)


def test_log_at_long_times_determines_two_combinations_and_names_the_third():
    rep = identifiability(_log_case())
    det = [c for c in rep["combinations"] if c["status"] == "determined"]
    nd = [c for c in rep["combinations"] if c["status"] == "not determined"]
    assert len(det) == 2 and len(nd) == 1, rep["combinations"]
    # lam/E0 lies in the determined plane: its exponent vector is orthogonal to the null one
    v = np.array([nd[0]["exponents"].get(k, 0.0) for k in ("E0", "lam", "tau")])
    want = np.array([1.0, 1.0, -1.0 / LAM])
    cos = abs(v @ want) / (np.linalg.norm(v) * np.linalg.norm(want))
    assert cos > 0.999, f"null direction {v} vs (1, 1, -1/lam) (cos {cos:.5f}, tol 1e-3)"
    assert nd[0]["expression"].startswith("E0·λ"), nd[0]["expression"]
    # lam/E0 itself is determined to about the measurement's 0.1 %
    e = np.array([-1.0, 1.0, 0.0])
    C_dir = e @ np.array(_log_cov_in_logs()) @ e
    assert math.sqrt(C_dir) < 2e-3
    # a creep test's lam/E0 cannot fix the free direction; a modulus can
    assert any("E_ref" in a for a in rep["advice"]), rep["advice"]
    assert not any("λ/E0" in a for a in rep["advice"]), rep["advice"]
    for name in ("E0", "lam"):
        assert rep["parameters"][name]["status"] == "not determined", rep["parameters"]
    assert rep["text"].startswith("determined: ") and "not determined: E0·λ" in rep["text"]


def _log_cov_in_logs():
    c = _log_case()
    D = np.diag([1.0, math.log(10.0), 1.0])  # d ln p / dq
    return D @ c.cov_q @ D.T


def test_well_measured_parameters_are_all_determined():
    c = _log_case()
    c.cov_q = np.diag([1e-4, 1e-5, 1e-3])  # 1 %, 0.7 % (lam), 3 % (tau)
    rep = identifiability(c)
    assert rep["not_determined"] == [] and len(rep["determined"]) == 3
    assert rep["parameters"]["tau"]["rel_std"] == pytest.approx(math.sqrt(1e-3), rel=1e-12)


def test_infinite_variance_marks_the_parameter_not_determined():
    c = _log_case()
    c.cov_q = np.diag([1e-4, 1e-5, np.inf])
    rep = identifiability(c)
    assert rep["parameters"]["tau"]["status"] == "not determined"
    assert "τ" in rep["not_determined"]


def test_identify_reports_it_in_json_and_text():
    """A real identification carries the report (SRKV on the reference impact, Y given)."""
    from labqc.identify import ImpactData, RigSetup, identify_library
    from labqc.identify.priors import Prior
    from labqc.materials import SRKV
    from labqc.solvers import Impactor, simulate

    r = simulate(SRKV(E_inf=165e3, gamma=0.97, tau=0.76), Impactor(V=0.285), tol=1e-5)
    imp = ImpactData(V=0.285, u_max=r.u_max, t_u=r.t_u, v_final=r.v_final,
                     uncertainty={"u_max": 1e-5, "t_u": 5e-4, "v_final": 1e-3})
    idn = identify_library(imp, "SRKV", RigSetup(), priors=[Prior("Y_eq", 165e3, 3300.0)])
    rep = idn.summary()["identifiability"]
    assert rep["not_determined"] == [], rep["text"]
    assert rep["text"].startswith("determined: ")


def test_qc_band_on_an_undetermined_parameter_is_incomplete_not_pass(tmp_path):
    """SRKV from one impact without Y: tau's 95 % interval spans a factor ~40, wider than the
    band, so a tau band gives INCOMPLETE with the reason and the remedy; with Y from the spec
    the same lot is judged (PASS)."""
    from labqc.qc import parse_spec, run_qc
    from labqc.qc.synthetic import write_synthetic_lot

    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="ID-1")
    text = ("[product]\nname = 'x'\ncode = 'IDF'\n[conditions]\nR_m = 0.025\nM_kg = 6.28\n"
            "V_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n[sampling]\nspecimens = 1\n"
            "impacts_per_specimen = 1\n[identification]\nmodel = 'SRKV'\n{aux}"
            "[identification.bands]\ntau = {{ min = 0.3, max = 1.5 }}\n")
    res = run_qc(lot, parse_spec(text.format(aux=""), source="a.toml"), out=tmp_path / "a.pdf",
                 register=None, pdf=False, workers=1)
    assert res.verdict == "incomplete", res.reasons
    assert any("specimen S1: tau is not" in r and "can neither pass nor fail" in r
               and "indentation-relaxation" in r for r in res.reasons), res.reasons
    res = run_qc(lot, parse_spec(text.format(aux="Y_Pa = 165e3\nY_rel_std = 0.02\n"),
                                 source="b.toml"), out=tmp_path / "b.pdf", register=None,
                 pdf=False, workers=1)
    assert res.verdict == "pass", res.reasons
