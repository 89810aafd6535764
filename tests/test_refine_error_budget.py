"""The forward model's numerical error as a term of the refinement's error budget (issue 15).

Oracles: (1) a linear least-squares problem, where the parameter shift a systematic error of
the model causes and every term's share of the variance are closed forms; (2) synthetic rig
traces of known SRKV materials (the impact solver at tol 1e-6 on a half-space, tol 1e-5 on
the 100 mm block; noise, quantisation, rail friction) refined with a forward model made
coarse on purpose (solver tol 1e-2; FE resolution 8): the truth must stay inside the stated
95 % intervals, and is outside the intervals of the statistical terms alone.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from labqc.identify import ImpactData, Prior, RefineSettings, RigSetup, refine
from labqc.identify.refinement import error_budget
from labqc.materials import material
from labqc.rig import reference_rig


def test_error_budget_is_the_closed_form_of_a_linear_fit():
    n = 40
    t = np.linspace(0.0, 1.0, n)
    # two trace parameters (offset, slope) and one prior row on the slope
    J = np.column_stack([np.ones(n), t])
    Jp = np.array([[0.0, 2.0]])
    Jall = np.vstack([J, Jp])
    scale = 1.3
    cov_stat = scale * np.linalg.inv(Jall.T @ Jall)
    delta = np.concatenate([0.5 * t ** 2, [0.0]])  # a systematic model error, in noise units
    cov, b = error_budget(Jall, cov_stat, delta, n, scale, 2, ["a", "k"], [1.0, 2.0])
    shift = np.linalg.solve(Jall.T @ Jall, Jall.T @ delta)  # normal equations
    np.testing.assert_allclose(cov - cov_stat, np.outer(shift, shift), rtol=1e-10, atol=1e-14)
    C = np.linalg.inv(Jall.T @ Jall)
    v_trace = scale * np.diag(C @ J.T @ J @ C)
    v_prior = scale * np.diag(C @ Jp.T @ Jp @ C)
    for i, name in enumerate(["a", "k"]):
        tot = v_trace[i] + v_prior[i] + shift[i] ** 2
        f = b["variance_fraction"][name]
        assert f["trace noise"] == pytest.approx(v_trace[i] / tot, rel=1e-10)
        assert f["auxiliary data"] == pytest.approx(v_prior[i] / tot, rel=1e-10)
        assert f["numerical"] == pytest.approx(shift[i] ** 2 / tot, rel=1e-10)
        assert sum(f.values()) == pytest.approx(1.0, abs=1e-12)
        # standard deviations in the parameter's unit (d param / dq = 1, 2)
        assert b["std"][name]["numerical"] == pytest.approx([1.0, 2.0][i] * abs(shift[i]))
    # the shift in units of the statistical std
    assert b["numerical"]["shift_over_std"]["k"] == pytest.approx(
        shift[1] / math.sqrt(v_trace[1] + v_prior[1]))


def _trace(mat, V, setup, seed, tol):
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace
    from labqc.solvers import simulate

    r = simulate(mat, setup.impactor(V), setup.specimen(), tol=tol)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, setup.friction_force / setup.M,
                            fs=1200.0, noise=2e-6, seed=seed)
    kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R,
                                       friction_force=setup.friction_force,
                                       surface_position=0.03, profile=setup.shape))
    return ImpactData.from_kinematics(kin, tr)


def _z(res, mat):
    """z of every parameter with the stated std and with the statistical terms alone."""
    b = res.error_budget
    out = {}
    for k in ("E_inf", "gamma", "tau"):
        err = res.parameters[k] - mat.params[k]
        stat = math.hypot(b["std"][k]["trace noise"], b["std"][k]["auxiliary data"])
        lo, hi = res.intervals[k]
        out[k] = (err / res.confidence[k], err / stat, lo <= mat.params[k] <= hi)
    return out


# (E_inf, gamma, tau, V, Y_eq measured): random SRKV foams of the coverage benchmark's range
CASES = {
    "half-space": (199327.27, 0.610615, 0.2824056, 0.2757140, 198139.4, 11),
    "block": (199327.27, 0.610615, 0.2824056, 0.2757140, 198139.4, 11),
    "half-space stiff": (369872.26, 0.666338, 0.0473986, 0.3001649, 381847.1, 12),
}


@pytest.mark.parametrize("case, settings, tol_truth", [
    ("half-space", RefineSettings(tol=1e-2), 1e-6),
    ("half-space stiff", RefineSettings(tol=1e-2), 1e-6),
    ("block", RefineSettings(fe_resolution=8), 1e-5),
])
def test_coarse_forward_model_intervals_still_cover_the_truth(case, settings, tol_truth):
    E, g, tau, V, Y, seed = CASES[case]
    rig = reference_rig()
    setup = (RigSetup.from_rig(rig) if case == "block"
             else RigSetup.from_rig(rig, thickness=math.inf, radius=math.inf))
    mat = material("SRKV", E_inf=E, gamma=g, tau=tau)
    imp = _trace(mat, V, setup, seed, tol_truth)
    start = {"E_inf": 1.04 * E, "gamma": g, "tau": 0.95 * tau}
    res = refine([imp], "SRKV", start, setup, priors=[Prior("Y_eq", Y, 0.02 * Y)],
                 settings=settings)
    z = _z(res, mat)
    b = res.error_budget
    for k, (z_all, _z_stat, inside) in z.items():
        assert inside and abs(z_all) <= 1.96, (k, z_all)
        assert sum(b["variance_fraction"][k].values()) == pytest.approx(1.0, abs=1e-9)
    # without the numerical term the truth would lie outside (> 2 statistical sigmas)
    assert max(abs(v[1]) for v in z.values()) > 2.0, z
    # ... and the budget says the numerical term dominates, with a warning
    assert max(b["variance_fraction"][k]["numerical"] for k in z) > 0.5
    assert any("numerical error dominates" in w for w in res.warnings)
    json.dumps(res.summary()["error_budget"])  # JSON as reported


def test_numerical_term_is_small_at_the_data_tied_tolerance():
    E, g, tau, V, Y, seed = CASES["half-space"]
    rig = reference_rig()
    setup = RigSetup.from_rig(rig, thickness=math.inf, radius=math.inf)
    mat = material("SRKV", E_inf=E, gamma=g, tau=tau)
    imp = _trace(mat, V, setup, seed, 1e-6)
    res = refine([imp], "SRKV", {"E_inf": 1.04 * E, "gamma": g, "tau": 0.95 * tau}, setup,
                 priors=[Prior("Y_eq", Y, 0.02 * Y)])
    b = res.error_budget
    for k, f in b["variance_fraction"].items():
        assert f["numerical"] < 0.1, (k, f)  # measured 0.02
    assert b["numerical"]["per_impact"][0]["estimate"] == "defect correction (Richardson)"
    from labqc.identify.workflow import report_lines

    line = [ln for ln in report_lines(res) if ln.startswith("budget")]
    assert len(line) == 1 and "numerical" in line[0] and "trace noise" in line[0], line
    for k, (z_all, _, inside) in _z(res, mat).items():
        assert inside, (k, z_all)
