"""The smooth fitting mode of the impact solvers (labqc.solvers.smooth).

Oracles: the adaptive solver at tight tolerance (1e-6), the Hertz closed forms, the
friction energy balance, Hunter's near-elastic Maxwell asymptotics, and the smoothness
itself (finite differences over 1e-7 steps against a central-difference Jacobian).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import optimize

from labqc.errors import LabqcError
from labqc.materials import SRKV, Elastic, LogCreep, Maxwell, PowerLaw
from labqc.solvers import Impactor, Specimen, hertz_scales, simulate
from labqc.solvers.smooth import simulate_smooth, smooth_plan

IMP = Impactor(R=0.025, M=6.28, V=0.285, friction=0.42)
BLOCK = Specimen(thickness=0.1, radius=0.4)
E = 165e3


def _outputs(mat, imp, plan):
    r = simulate_smooth(mat, imp, plan)
    return np.array([r.u_max, r.v_final])


@pytest.mark.parametrize("mat, spec, name", [
    (SRKV(E_inf=165e3, gamma=0.97, tau=0.76), Specimen(), "tau"),
    (SRKV(E_inf=165e3, gamma=0.97, tau=0.76), Specimen(), "gamma"),
    (LogCreep(E0=3e6, lam=2.0, tau=5e-3), Specimen(), "E0"),
    (PowerLaw(E0=3e5, beta=0.4, tau=0.05), Specimen(), "beta"),
    (LogCreep(E0=3e6, lam=2.0, tau=5e-3), BLOCK, "lam"),
    (SRKV(E_inf=165e3, gamma=0.97, tau=0.76), BLOCK, "E_inf"),
])
def test_outputs_are_monotone_and_differentiable_over_1e7_steps(mat, spec, name):
    """Issue 15: u_max and v_final over 20 steps of 1e-7 relative are monotone and their
    finite differences agree with the Jacobian (central differences, step 1e-5) within 1e-3."""
    plan = smooth_plan(mat, IMP, spec, tol=1e-4, resolution=24)
    p0 = mat.params[name]
    vals = np.array([_outputs(dataclasses.replace(mat, **{name: p0 * (1 + 1e-7 * k)}), IMP,
                              plan) for k in range(21)])
    assert np.all(np.isfinite(vals))
    h = 1e-5
    jac = (_outputs(dataclasses.replace(mat, **{name: p0 * (1 + h)}), IMP, plan)
           - _outputs(dataclasses.replace(mat, **{name: p0 * (1 - h)}), IMP, plan)) / (2 * h * p0)
    fd = np.diff(vals, axis=0) / (1e-7 * p0)
    for i, out in enumerate(("u_max", "v_final")):
        steps = np.diff(vals[:, i])
        assert np.all(np.sign(steps) == np.sign(jac[i])), f"{out} not monotone in {name}"
        err = np.max(np.abs(fd[:, i] / jac[i] - 1.0))
        assert err <= 1e-3, f"d{out}/d{name}: 1e-7 differences differ from the Jacobian by {err:.2g}"


def test_velocity_and_friction_enter_smoothly():
    """The nuisance parameters of a fit (V, rail friction) too: 1e-7 steps, 1e-3 agreement."""
    mat = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    plan = smooth_plan(mat, IMP, tol=1e-4)
    for field_, x0 in (("V", IMP.V), ("friction", IMP.friction)):
        def f(x, field_=field_):
            return _outputs(mat, dataclasses.replace(IMP, **{field_: x}), plan)

        vals = np.array([f(x0 * (1 + 1e-7 * k)) for k in range(21)])
        jac = (f(x0 * (1 + 1e-5)) - f(x0 * (1 - 1e-5))) / (2e-5 * x0)
        fd = np.diff(vals, axis=0) / (1e-7 * x0)
        err = np.max(np.abs(fd / jac - 1.0))
        assert err <= 1e-3, f"{field_}: differences vs Jacobian {err:.2g} > 1e-3"


_REFERENCE: dict = {}  # adaptive runs at tol 1e-6, shared by both tolerances


@pytest.mark.parametrize("mat", [SRKV(E_inf=165e3, gamma=0.97, tau=0.76),
                                 LogCreep(E0=3e6, lam=2.0, tau=5e-3),
                                 PowerLaw(E0=3e5, beta=0.4, tau=0.05)])
@pytest.mark.parametrize("tol", [1e-3, 1e-4])
def test_accuracy_against_the_adaptive_solver(mat, tol):
    """±20 % away from the plan's parameters (one parameter at a time), the features are
    within tol of the adaptive solver at tol 1e-6 (v_final: tol·V); the plan point itself:
    test_fe_plan_matches_the_adaptive_fe_run."""
    plan = smooth_plan(mat, IMP, tol=tol)
    for name in [n for n in mat.params if n != "nu"]:
        for fac in (0.8, 1.2):
            x = mat.params[name] * fac
            if name in ("gamma", "beta"):
                x = min(x, 0.99)
            m = dataclasses.replace(mat, **{name: x})
            r = simulate_smooth(m, IMP, plan)
            key = (m.name, tuple(sorted(m.params.items())))
            if key not in _REFERENCE:
                _REFERENCE[key] = simulate(m, IMP, tol=1e-6)
            ref = _REFERENCE[key]
            for k in ("u_max", "t_u", "a_max", "t_contact"):
                e = abs(getattr(r, k) / getattr(ref, k) - 1.0)
                assert e <= tol, f"{k} at {name} x {fac}: {e:.2g} > tol {tol:g}"
            assert abs(r.v_final - ref.v_final) <= tol * IMP.V, f"v_final at {name} x {fac}"
            assert r.settings["mode"] == "smooth" and r.settings["n_rejected"] == 0


def test_elastic_hertz_closed_forms_away_from_the_plan():
    """Plan at E, run at 1.3 E: Hertz u_el, a_el, θ, 2θ and restitution 1, within tol."""
    tol = 1e-4
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    plan = smooth_plan(Elastic(E=E), imp, tol=tol)
    r = simulate_smooth(Elastic(E=1.3 * E), imp, plan)
    h = hertz_scales(imp.R, imp.M, imp.V, 1.3 * E)
    assert r.u_max == pytest.approx(h.u_el, rel=tol), "u_max vs u_el"
    assert r.a_max == pytest.approx(h.a_el, rel=tol), "a_max vs a_el"
    assert r.t_u == pytest.approx(h.theta, rel=tol), "t_u vs θ"
    assert r.t_contact == pytest.approx(2 * h.theta, rel=tol), "t_contact vs 2θ"
    assert r.v_final == pytest.approx(imp.V, rel=tol), "restitution 1"


def test_elastic_with_friction_energy_balance():
    """Friction integrated exactly across the turning point: the energy balance to 1e-5."""
    f = 2.0
    imp = Impactor(R=IMP.R, M=IMP.M, V=IMP.V, friction=f)
    plan = smooth_plan(Elastic(E=E), dataclasses.replace(imp, friction=1.0), tol=1e-5)
    r = simulate_smooth(Elastic(E=E), imp, plan)
    W = lambda u: (8 / 15) * E * math.sqrt(imp.R) * u**2.5  # noqa: E731
    u_max = optimize.brentq(lambda u: W(u) + f * u - 0.5 * imp.M * imp.V**2, 0, 0.1, xtol=1e-15)
    v_f = math.sqrt(2 * (W(u_max) - f * u_max) / imp.M)
    assert r.u_max == pytest.approx(u_max, rel=1e-5)
    assert r.v_final == pytest.approx(v_f, rel=1e-5)


def test_near_elastic_maxwell_hunter():
    """Hunter (1960): 1 - Π_rest ≈ 8θ/(9τ) for τ ≫ θ (τ = 100 θ: within 1 %)."""
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    th = hertz_scales(imp.R, imp.M, imp.V, E).theta
    plan = smooth_plan(Maxwell(E=E, tau=50 * th), imp, tol=1e-4)
    r = simulate_smooth(Maxwell(E=E, tau=100 * th), imp, plan)
    assert (1 - r.v_final / imp.V) * 100 == pytest.approx(8 / 9, rel=0.01)


def test_fe_plan_matches_the_adaptive_fe_run():
    """On the 100 mm block the smooth run at the plan point equals the adaptive FE run
    (same mesh, steps, series) to tol; the result is an FE result on that specimen."""
    mat = LogCreep(E0=3e6, lam=2.0, tau=5e-3)
    plan = smooth_plan(mat, IMP, BLOCK, tol=1e-4, resolution=24)
    assert plan.solver == "fe"
    r = simulate_smooth(mat, IMP, plan)
    ref = plan.reference
    assert r.solver == "fe" and r.specimen == BLOCK
    for k in ("u_max", "t_u", "t_contact"):
        assert getattr(r, k) == pytest.approx(getattr(ref, k), rel=1e-4), k
    assert abs(r.v_final - ref.v_final) <= 1e-4 * IMP.V


def test_plan_mismatch_is_a_clear_error():
    plan = smooth_plan(Elastic(E=E), IMP, tol=1e-3)
    with pytest.raises(LabqcError, match="made for R"):
        simulate_smooth(Elastic(E=E), dataclasses.replace(IMP, M=5.0), plan)
    with pytest.raises(LabqcError, match="made for model"):
        simulate_smooth(Maxwell(E=E, tau=1.0), IMP, plan)
