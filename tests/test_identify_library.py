"""Library identification: round trips, candidates, corrections, bad input.

The master curves come from a small library built once per session with the project's own
builder (half-space tables of all five models at tol 1e-3, a few seconds); the oracles are
the impact solver (the true material is known), direct simulation of the curves
(:class:`SimulationCurves`, no interpolation) and the thesis' identification steps.
"""

from __future__ import annotations

import atexit
import functools
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.identify import (
    ImpactData,
    LibrarySettings,
    Prior,
    RigSetup,
    SimulationCurves,
    identify_library,
    model_spec,
)
from labqc.materials import SLS, SRKV, LogCreep, Maxwell, PowerLaw
from labqc.solvers import Specimen, simulate
from labqc.solvers.hertz import hertz_scales

FRICTION = 0.42076  # N, the reference rig (6.28 kg x 0.067 m/s²)


@functools.lru_cache(maxsize=1)
def identify_test_library() -> Path:
    """Build (once per session) a small half-space library of all five models."""
    from labqc.library import build_library
    from labqc.library.grid import Axis, GridSpec, TableSpec, _log1m_nodes, _sig, pi_axis

    tol = 1e-3
    grid = GridSpec("identify-tests", (
        TableSpec("MX", "halfspace", (pi_axis(8, math.log10(0.3), 3.0),), tol),
        TableSpec("SLS", "halfspace", (Axis("shape", tuple(_log1m_nodes(0.1, 0.9, 7)),
                                            "log1m"), pi_axis(6, -2.0, 2.0)), tol),
        TableSpec("PL", "halfspace", (Axis("shape", (0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 1.0),
                                           "linear"), pi_axis(6, math.log10(0.3), 3.0)), tol),
        TableSpec("SRKV", "halfspace", (Axis("shape", tuple(_log1m_nodes(0.0, 0.99, 13)),
                                             "log1m"), pi_axis(8, -2.0, 3.0)), tol),
        TableSpec("LOG", "halfspace", (Axis("shape", tuple(_sig(10 ** np.linspace(
            math.log10(0.3), 2.0, 13), 10)), "log10"), pi_axis(8, -2.0, 2.0)), tol),
    ))
    d = Path(tempfile.mkdtemp(prefix="labqc-identify-lib-"))
    atexit.register(shutil.rmtree, d, ignore_errors=True)
    out = d / "identify-tests.h5"
    build_library(grid, out=out, workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def lib():
    from labqc.library import load_library

    return load_library(identify_test_library())


SETUP = RigSetup(friction_force=FRICTION)


def exact_impact(mat, V, setup=SETUP, specimen=None, tol=1e-5, rel_unc=(2e-4, 3e-3, 1e-3)):
    """Features of a simulated impact with small stated uncertainties."""
    r = simulate(mat, setup.impactor(V), specimen or Specimen(), tol=tol)
    unc = {"u_max": rel_unc[0] * r.u_max, "t_u": rel_unc[1] * r.t_u,
           "v_final": rel_unc[2] * r.v_final}
    return ImpactData(V=V, u_max=r.u_max, t_u=r.t_u, v_final=r.v_final, a_max=r.a_max,
                      t_a=r.t_a, t_contact=r.t_contact, uncertainty=unc,
                      friction_decel=setup.friction_force / setup.M), r


def synthetic_impact(mat, V, seed, setup=SETUP):
    """A rig trace (noise, ILD quantisation, friction) analysed like a measured one."""
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace

    r = simulate(mat, setup.impactor(V), Specimen(), tol=1e-5)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, setup.friction_force / setup.M,
                            seed=seed)
    kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R, surface_position=0.03))
    return ImpactData.from_kinematics(kin, tr, label=f"seed {seed}")


def random_srkv(rng):
    V = rng.uniform(0.25, 0.45)
    E = 10 ** rng.uniform(5.0, 5.6)
    th = hertz_scales(0.025, 6.28, V, E).theta
    return SRKV(E_inf=E, gamma=rng.uniform(0.6, 0.97),
                tau=10 ** rng.uniform(math.log10(0.5), math.log10(30.0)) * th), V


def random_log(rng):
    V = rng.uniform(0.3, 0.5)
    E = 10 ** rng.uniform(6.0, 7.0)
    th = hertz_scales(0.025, 6.28, V, E).theta
    return LogCreep(E0=E, lam=10 ** rng.uniform(math.log10(0.5), math.log10(5.0)),
                    tau=10 ** rng.uniform(math.log10(0.3), math.log10(5.0)) * th), V


def rel_err(idn, mat):
    out = {}
    for k, v in idn.parameters.items():
        t = mat.params[k]
        out[k] = v - t if k == "gamma" else v / t - 1.0
    return out


# ----------------------------------------------------------------------------- basics


@pytest.mark.parametrize("mat", [Maxwell(E=1e6, tau=0.01), SLS(E0=1e6, alpha=0.7, tau=0.02),
                                 PowerLaw(E0=1e6, beta=0.4, tau=0.03),
                                 SRKV(E_inf=165e3, gamma=0.97, tau=0.76),
                                 LogCreep(E0=45e6, lam=25, tau=1.6e-3)])
def test_model_coordinates_round_trip(mat):
    spec = model_spec(mat.name)
    q = spec.q_from_params(mat.params)
    back = spec.params_from_q(q)
    for k, v in back.items():
        assert v == pytest.approx(mat.params[k], rel=1e-12), f"{mat.name} {k}"
    assert type(spec.material(back, mat.nu)) is type(mat)
    # d(params)/dq against finite differences
    Jp = spec.jacobian_params(q)
    for j in range(q.size):
        h = 1e-7
        qp = q.copy()
        qp[j] += h
        num = (np.array(list(spec.params_from_q(qp).values())) -
               np.array(list(back.values()))) / h
        np.testing.assert_allclose(np.diag(Jp)[j], num[j], rtol=1e-5,
                                   err_msg=f"{mat.name} dparam/dq[{j}]")


@pytest.mark.parametrize("model", ["MX", "SLS", "PL", "SRKV", "LOG"])
def test_curve_source_equals_the_library_lookup(lib, model):
    """LibraryCurves (the identification's fast path) against lookup(): same values, error
    estimates and status, to the last bit."""
    from labqc.identify import LibraryCurves

    lc = LibraryCurves(lib)
    rg = lc.ranges(model)
    rng = np.random.default_rng(3)
    n = 300
    P = 10 ** rng.uniform(*np.log10(rg["Pi_tau_theta"]), n)
    sh = rng.uniform(*rg["shape"], n) if "shape" in rg else None
    a = lc.responses(model, sh, P)
    r = lib.lookup(model, shape=sh, Pi_tau_theta=P)
    for k in ("Pi_u", "Pi_rest", "Pi_a", "t_u_theta", "t_a_theta", "t_contact_theta"):
        np.testing.assert_array_equal(a[k], r[k], err_msg=f"{model} {k}")
        np.testing.assert_array_equal(a["error"][k], r["error"][k], err_msg=f"{model} {k} err")
    np.testing.assert_array_equal(a["status"], r["status"], err_msg=f"{model} status")


def test_sylomer_srkv_from_exact_features(lib):
    mat = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    imp, _ = exact_impact(mat, 0.285)
    idn = identify_library(imp, "SRKV", SETUP, priors=[Prior("Y_eq", 165e3, 1650.0)],
                           library=lib)
    e = rel_err(idn, mat)
    assert abs(e["gamma"]) < 2e-3 and abs(e["tau"]) < 0.02 and abs(e["E_inf"]) < 1e-3, e
    assert idn.candidates[0].status == "selected"
    for k in idn.parameters:  # the reported uncertainty covers the error
        assert abs(idn.parameters[k] - mat.params[k]) < 3 * idn.confidence[k], k
    assert idn.pi["Pi_tau_theta"] == pytest.approx(idn.parameters["tau"] / idn.pi["theta"],
                                                   rel=1e-12)
    assert idn.priors[0]["check"] in ("consistent", "not checkable: the impacts alone "
                                                    "determine it only poorly")


def test_library_and_direct_simulation_agree(lib):
    """The interpolated curves give the same material as the curves simulated exactly."""
    mat = SRKV(E_inf=2e5, gamma=0.85, tau=0.1)
    imp, _ = exact_impact(mat, 0.3)
    pri = [Prior("Y_eq", 2e5, 2e3)]
    a = identify_library(imp, "SRKV", SETUP, priors=pri, library=lib)
    b = identify_library(imp, "SRKV", SETUP, priors=pri, library=SimulationCurves(tol=1e-4),
                         settings=LibrarySettings(scan_per_decade=2))
    for k in a.parameters:
        assert a.parameters[k] == pytest.approx(b.parameters[k], rel=5e-3), (
            f"{k}: library {a.parameters[k]:.6g} vs simulation {b.parameters[k]:.6g} (0.5 %)")
    assert b.provenance["curves"]["source"] == "simulation"


# ------------------------------------------------------------------------ round trips


def test_srkv_round_trips_on_synthetic_traces(lib):
    """Issue 6: with the library alone gamma within 0.02 and tau within 15 %."""
    rng = np.random.default_rng(2026)
    for k in range(4):
        mat, V = random_srkv(rng)
        imp = synthetic_impact(mat, V, seed=k)
        idn = identify_library(imp, "SRKV", SETUP,
                               priors=[Prior("Y_eq", mat.Y_ref, 0.01 * mat.Y_ref)], library=lib)
        e = rel_err(idn, mat)
        assert abs(e["gamma"]) <= 0.02, f"case {k} {mat}: gamma error {e['gamma']:+.4f} > 0.02"
        assert abs(e["tau"]) <= 0.15, f"case {k} {mat}: tau error {e['tau']:+.3f} > 15 %"
        for p in idn.parameters:
            assert abs(idn.parameters[p] - mat.params[p]) <= 3 * idn.confidence[p], (
                f"case {k}: {p} outside 3 sigma")


def test_log_round_trips_on_synthetic_traces(lib):
    """Issue 6: LOG lam within 15 %, E0 within 15 %, tau within 20 % (lam/E0 from creep)."""
    rng = np.random.default_rng(7)
    for k in range(4):
        mat, V = random_log(rng)
        imp = synthetic_impact(mat, V, seed=10 + k)
        kappa = mat.lam / mat.E0
        idn = identify_library(imp, "LOG", SETUP,
                               priors=[Prior("lambda_over_E0", kappa, 0.01 * kappa)],
                               library=lib)
        e = rel_err(idn, mat)
        assert abs(e["lam"]) <= 0.15, f"case {k} {mat}: lam error {e['lam']:+.3f}"
        assert abs(e["E0"]) <= 0.15, f"case {k} {mat}: E0 error {e['E0']:+.3f}"
        assert abs(e["tau"]) <= 0.20, f"case {k} {mat}: tau error {e['tau']:+.3f}"


def test_thesis_log_candidates_and_the_limit_of_identifiability(lib):
    """LOG at the thesis' Sylomer point: two Pi_tau_theta branches of Pi_rest; the wrong one
    is rejected by the penetration; lam itself is barely determined there (lam >> 1)."""
    mat = LogCreep(E0=45e6, lam=25.0, tau=1.6e-3)
    imp, r = exact_impact(mat, 0.465)
    kappa = 25.0 / 45e6
    idn = identify_library(imp, "LOG", SETUP, priors=[Prior("lambda_over_E0", kappa,
                                                             0.01 * kappa)], library=lib)
    # lam/E0 and tau are determined, lam (and hence E0) only poorly
    assert idn.parameters["tau"] == pytest.approx(1.6e-3, rel=0.05)
    assert idn.parameters["lam"] / idn.parameters["E0"] == pytest.approx(kappa, rel=0.02)
    assert idn.relative_uncertainty["lam"] > 0.3, "lam must be reported as poorly determined"
    assert abs(idn.parameters["lam"] - 25.0) < 3 * idn.confidence["lam"]
    # the thesis' step 5: Pi_rest alone has two Pi_tau_theta roots at this lam
    roots = lib.inverse("LOG", "Pi_rest", r.pi["Pi_rest"], shape=25.0)
    assert roots.size == 2 and roots[0] < 1 < roots[1], roots
    # steps 5-6 as labqc lists them: the other root at the selected lam is a candidate,
    # rejected by the penetration (or, without u_max, by t_u)
    for feats, by in ((("u_max", "t_u", "v_final"), "u_max"), (("t_u", "v_final"), "t_u")):
        idf = identify_library(imp, "LOG", SETUP, library=lib, settings=LibrarySettings(
            features=feats), priors=[Prior("lambda_over_E0", kappa, 0.01 * kappa)])
        sel = [c for c in idf.candidates if c.status == "selected"]
        assert len(sel) == 1 and sel[0].pi["Pi_tau_theta"] == pytest.approx(
            r.pi["Pi_tau_theta"], rel=0.05)
        other = [c for c in idf.candidates if c.pi["Pi_tau_theta"] > 3]
        assert other and other[0].status == "rejected", [c.reason for c in idf.candidates]
        assert "step 5" in other[0].reason and by in other[0].reason, other[0].reason
        target = (imp.v_final - idf.pi["corrections"]["v_final"]) / imp.V
        r2 = lib.inverse("LOG", "Pi_rest", target, shape=sel[0].parameters["lam"])
        assert other[0].pi["Pi_tau_theta"] == pytest.approx(r2[1], rel=0.01), (
            "the rejected candidate is the library's second Pi_rest root (1 %)")


@pytest.mark.parametrize("case", ["MX", "SLS", "PL"])
def test_mx_sls_pl_from_the_features_they_need(lib, case):
    if case == "MX":
        mat, V, pri = Maxwell(E=2e6, tau=0.03), 0.3, []
    elif case == "SLS":
        mat, V = SLS(E0=1e6, alpha=0.6, tau=0.02), 0.3
        pri = [Prior("Y_eq", 0.4e6, 0.004e6)]  # equilibrium modulus (1 - alpha) E0
    else:
        mat, V = PowerLaw(E0=1e6, beta=0.5, tau=0.05), 0.3
        pri = [Prior("beta", 0.5, 0.01)]  # from a creep test's slope
    imp, _ = exact_impact(mat, V)
    idn = identify_library(imp, case, SETUP, priors=pri, library=lib)
    e = rel_err(idn, mat)
    for k, v in e.items():
        assert abs(v) < 0.05, f"{case} {k} error {v:+.3f} (5 %)"
        assert abs(idn.parameters[k] - mat.params[k]) < 3 * idn.confidence[k], (case, k)
    if case == "MX":
        assert idn.dof == 1, "MX: 3 features for 2 parameters"


def test_two_velocities_determine_the_modulus_without_auxiliary_data(lib):
    mat = SRKV(E_inf=2e5, gamma=0.8, tau=0.1)
    one, _ = exact_impact(mat, 0.25)
    two, _ = exact_impact(mat, 0.45)
    a = identify_library([one], "SRKV", SETUP, library=lib)
    b = identify_library([one, two], "SRKV", SETUP, library=lib)
    assert b.dof == 3 and a.dof == 0
    assert b.relative_uncertainty["E_inf"] < a.relative_uncertainty["E_inf"]
    e = rel_err(b, mat)
    assert abs(e["E_inf"]) < 0.05 and abs(e["gamma"]) < 0.01 and abs(e["tau"]) < 0.1, e
    assert len(b.pi_impacts) == 2


# ------------------------------------------------------------------------ corrections


def test_friction_correction_removes_the_rail_friction_bias(lib):
    mat = SRKV(E_inf=1.2e5, gamma=0.9, tau=0.5)
    imp, r = exact_impact(mat, 0.22)  # slow and soft: friction matters most
    pri = [Prior("Y_eq", mat.Y_ref, 0.01 * mat.Y_ref)]
    on = identify_library(imp, "SRKV", SETUP, priors=pri, library=lib)
    off = identify_library(imp, "SRKV", SETUP, priors=pri, library=lib,
                           settings=LibrarySettings(corrections=False))
    e_on, e_off = rel_err(on, mat), rel_err(off, mat)
    assert abs(e_on["tau"]) < 0.5 * abs(e_off["tau"]), (e_on, e_off)
    assert abs(e_on["gamma"]) < abs(e_off["gamma"])
    # the applied correction of v_final equals the direct simulation difference
    r0 = simulate(mat, SETUP.impactor(0.22, 0.0), Specimen(), tol=1e-5)
    dv = on.pi["corrections"]["v_final"]
    assert dv == pytest.approx(r.v_final - r0.v_final, rel=0.05), "friction effect on v_final"
    assert "rail friction" in on.provenance["corrections"]["what"]


def test_finite_specimen_without_layer_table_is_corrected_by_fe(lib):
    setup = RigSetup(friction_force=FRICTION, thickness=0.1, radius=0.4)
    mat = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    imp, r = exact_impact(mat, 0.285, setup=setup, specimen=setup.specimen(), tol=1e-4)
    assert r.solver == "fe"
    idn = identify_library(imp, "SRKV", setup, priors=[Prior("Y_eq", 165e3, 1650.0)],
                           library=lib)
    assert any("finite-specimen table" in w for w in idn.warnings)
    e = rel_err(idn, mat)
    assert abs(e["gamma"]) < 0.02 and abs(e["tau"]) < 0.15, e
    half = identify_library(imp, "SRKV", setup.__class__(friction_force=FRICTION),
                            priors=[Prior("Y_eq", 165e3, 1650.0)], library=lib)
    # ignoring the 100 mm specimen biases tau; the FE correction removes most of it
    assert abs(e["tau"]) < abs(rel_err(half, mat)["tau"])


# -------------------------------------------------------------------------- bad input


def test_nearly_elastic_impact_is_refused_without_extrapolation(lib):
    mat = SRKV(E_inf=165e3, gamma=0.02, tau=0.05)  # Pi_rest ≈ 0.99
    imp, r = exact_impact(mat, 0.3)
    assert r.pi["Pi_rest"] > 0.97
    with pytest.raises(LabqcError, match="nearly elastic|library"):
        identify_library(imp, "SRKV", SETUP, priors=[Prior("Y_eq", 165e3 * 1.05, 1650.0)],
                         library=lib)


def test_contradictory_auxiliary_modulus_is_refused(lib):
    mat = SRKV(E_inf=2e5, gamma=0.8, tau=0.1)
    one, _ = exact_impact(mat, 0.25)
    two, _ = exact_impact(mat, 0.45)
    with pytest.raises(LabqcError, match="contradictory auxiliary data"):
        identify_library([one, two], "SRKV", SETUP, priors=[Prior("Y_eq", 4e5, 4e3)],
                         library=lib)
    # a milder disagreement (+50 %, ~3.4 sigma of the impacts' own estimate) only warns
    idn = identify_library([one, two], "SRKV", SETUP, priors=[Prior("Y_eq", 3e5, 3e3)],
                           library=lib)
    assert idn.priors[0]["check"] == "in tension"
    assert any("tension" in w for w in idn.warnings)
    ok = identify_library([one, two], "SRKV", SETUP, priors=[Prior("Y_eq", 2e5, 4e3)],
                          library=lib)
    assert ok.priors[0]["check"] == "consistent" and abs(ok.priors[0]["pull"]) < 3


def test_impossible_srkv_penetration_for_the_given_modulus(lib):
    # SRKV is scaled with its final modulus, which is its softest: u_max < u_el always. A Y
    # so large that u_el < u_max cannot belong to an SRKV material.
    mat = SRKV(E_inf=2e5, gamma=0.8, tau=0.1)
    imp, r = exact_impact(mat, 0.3)
    Y = 10 * mat.Y_ref
    assert imp.u_max > hertz_scales(0.025, 6.28, 0.3, Y).u_el
    with pytest.raises(LabqcError, match="contradictory auxiliary data: no SRKV material"):
        identify_library(imp, "SRKV", SETUP, priors=[Prior("Y_eq", Y, 0.01 * Y)], library=lib)


def test_bad_requests_have_clear_messages(lib):
    mat = LogCreep(E0=3e6, lam=2.0, tau=5e-3)
    imp, _ = exact_impact(mat, 0.4)
    with pytest.raises(LabqcError, match="equilibrium modulus.*fluid"):
        identify_library(imp, "LOG", SETUP, priors=[Prior("Y_eq", 1e6, 1e4)], library=lib)
    with pytest.raises(LabqcError, match="LOG model"):
        identify_library(imp, "SRKV", SETUP, priors=[Prior("lambda_over_E0", 1e-6, 1e-8)],
                         library=lib)
    with pytest.raises(LabqcError, match="only 2 measurements"):
        identify_library(imp, "LOG", SETUP, library=lib,
                         settings=LibrarySettings(features=("u_max", "v_final")))
    with pytest.raises(LabqcError, match="unknown model"):
        identify_library(imp, "KV", SETUP, library=lib)
    with pytest.raises(LabqcError, match="features must be"):
        LibrarySettings(features=("u_max", "speed"))
    with pytest.raises(LabqcError, match="not below V"):
        ImpactData(V=0.3, u_max=0.005, t_u=0.03, v_final=0.31)
    with pytest.raises(LabqcError, match="uncertainty of Y_eq"):
        Prior("Y_eq", 1e5, 0.0)


@pytest.mark.parametrize("model", ["MX", "SRKV", "LOG"])
@pytest.mark.parametrize("base", ["bonded", "frictionless"])
def test_layer_curve_source_equals_the_library_lookup(model, base):
    """LibraryCurves on a layer table at a fixed Poisson ratio (the Poisson axis contracted
    once, then the smaller table interpolated) against lookup(): the same values to rounding
    (rtol 1e-12), the same error estimates and status; next to missing nodes (near the
    no-rebound limit) the Poisson axis is contracted cell by cell with the valid-run
    weights. A look-up of some responses only (``names``) gives the same values bit for
    bit. The bundled library (the test library has no layer tables)."""
    from labqc.identify import LibraryCurves
    from labqc.library import load_library

    lib = load_library()
    lc = LibraryCurves(lib)
    rg = lc.ranges(model, True, base)
    rng = np.random.default_rng(5)
    n = 400
    P = 10 ** rng.uniform(*np.log10(rg["Pi_tau_theta"]), n)
    chi = rng.uniform(*rg["chi"], n)
    sh = rng.uniform(*rg["shape"], n) if "shape" in rg else None
    for nu in (0.0, 0.3, 0.37):
        a = lc.responses(model, sh, P, chi, nu, base, layered=True)
        r = lib.lookup(model, shape=sh, Pi_tau_theta=P, chi=chi, nu=nu, base=base)
        for k in ("Pi_u", "Pi_rest", "Pi_a", "t_u_theta", "t_a_theta", "t_contact_theta"):
            np.testing.assert_allclose(a[k], r[k], rtol=1e-12, atol=1e-14,
                                       err_msg=f"{model} {base} nu={nu} {k}")
            np.testing.assert_allclose(a["error"][k], r["error"][k], rtol=1e-12, atol=1e-15,
                                       err_msg=f"{model} {base} nu={nu} {k} err")
        np.testing.assert_array_equal(a["status"], r["status"], err_msg=f"{model} status")
        assert np.isnan(a["Pi_u"]).sum() == np.isnan(r["Pi_u"]).sum()
        b = lc.responses(model, sh, P, chi, nu, base, layered=True, errors=(),
                         with_status=False, names=("t_u_theta",))
        assert set(b) == {"Pi_u", "Pi_rest", "t_u_theta", "error", "ok", "status"}
        for k in ("Pi_u", "Pi_rest", "t_u_theta"):
            np.testing.assert_array_equal(b[k], a[k], err_msg=f"{model} {k} (names)")


def test_deep_penetration_with_paraboloid_curves_warns(lib):
    """Stress matrix: at u_max/R > 0.2 the paraboloid master curves are biased for a
    hemispherical impactor; the identification says so (and how to correct)."""
    mat = SRKV(E_inf=60e3, gamma=0.9, tau=0.05)
    imp, r = exact_impact(mat, 0.45)
    assert imp.u_max / SETUP.R > 0.2
    idn = identify_library(imp, "SRKV", SETUP, priors=[Prior("Y_eq", 60e3, 600.0)],
                           library=lib)
    assert any("--profile sphere" in w and 'profile = "sphere"' in w
               for w in idn.warnings), idn.warnings
    small, _ = exact_impact(SRKV(E_inf=165e3, gamma=0.97, tau=0.76), 0.2)
    assert small.u_max / SETUP.R < 0.2
    idn2 = identify_library(small, "SRKV", SETUP, priors=[Prior("Y_eq", 165e3, 1650.0)],
                            library=lib)
    assert not any("--profile sphere" in w for w in idn2.warnings)


@pytest.mark.parametrize("case", ["MX", "PL"])
def test_mx_pl_on_a_finite_block_with_the_layer_tables(case):
    """Pipeline benchmark: MX and PL on a 100 mm block failed with 'chi must be finite'
    (the closed-form modulus of the scan is NaN at no-rebound nodes, and their status was
    looked up at NaN chi). The bundled library's layer tables; exact features."""
    from labqc.materials import PowerLaw

    s = RigSetup(thickness=0.1, radius=0.4)
    if case == "MX":
        mat, pri = Maxwell(E=2e6, tau=0.03), []
    else:
        mat, pri = PowerLaw(E0=1e6, beta=0.5, tau=0.05), [Prior("beta", 0.5, 0.01)]
    r = simulate(mat, s.impactor(0.3), s.specimen(), tol=1e-4)
    imp = ImpactData(V=0.3, u_max=r.u_max, t_u=r.t_u, v_final=r.v_final,
                     uncertainty={"u_max": 2e-4 * r.u_max, "t_u": 3e-3 * r.t_u,
                                  "v_final": 1e-3 * r.v_final})
    idn = identify_library(imp, case, s, priors=pri)
    assert idn.provenance["layer_table"]
    for k, v in mat.params.items():
        if k in idn.parameters and k != "nu":
            assert abs(idn.parameters[k] / v - 1) < 0.03, (case, k, idn.parameters[k], v)
