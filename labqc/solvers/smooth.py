"""Smooth fitting mode of the impact solvers: outputs differentiable in the parameters.

The adaptive solvers (:mod:`labqc.solvers.mdr`, :mod:`labqc.solvers.layer`) choose their
step sequence, contact grid, Dirichlet series and FE contact zone from the parameters, so
their outputs jump by ~tol/10 when a parameter moves by 1e-7 (a step is rejected or halved
one time more or less). A least-squares fit with difference Jacobians then sees noise and
false minima. The smooth mode fixes every discrete choice once per fit:

1. :func:`smooth_plan` runs the adaptive solver at the start point and keeps its accepted
   step times (in units of the Hertz half contact time θ), its MDR node spacing (in units
   of the Hertz contact radius), its FE compliance (contact zone, mesh) and the retardation
   times of its Dirichlet series (in units of τ);
2. :func:`simulate_smooth` integrates on that step sequence scaled by the current θ (which
   is smooth in E, V), refits the Dirichlet strengths by ordinary (not non-negative) least
   squares on the plan's retardation times, integrates the rail friction exactly across the
   turning point, and locates the separation as the root of the linear interpolant of the
   signed contact depth (dense output), not by a step that depends on the parameters.

Every output is then continuous and differentiable in the parameters to round-off (~1e-12
relative, tested at 1e-9: ``tests/test_solver_smooth.py``). At the plan's own parameters the
results equal the adaptive run's to well within its ``tol`` (same steps, same series); away
from them the accuracy degrades slowly (the step sequence is no longer the adaptive one),
which ``docs/solver.md`` quantifies; a fit re-plans when it has moved far.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, NoReboundError, SimulationError
from labqc.materials.dirichlet import shape_values
from labqc.materials.registry import model_info
from labqc.solvers import _smooth_kernels as SK
from labqc.solvers.hertz import hertz_scales
from labqc.solvers.mdr import _finish, _profile, settings_for_tol, simulate_halfspace
from labqc.solvers.types import Impactor, ImpactResult, Specimen

__all__ = ["SmoothPlan", "smooth_plan", "simulate_smooth"]

_MAX_RECORDS = 2_000_000


@dataclass(frozen=True, eq=False)
class SmoothPlan:
    """Discretisation of the smooth mode, fixed from one adaptive run (:func:`smooth_plan`).

    Attributes
    ----------
    solver : {"mdr", "fe"}
        Half-space MDR or the condensed FE model of the finite specimen.
    tol : float
        Tolerance of the planning run.
    s_grid : ndarray
        Step times of the planning run divided by its Hertz θ (starts at 0) [-].
    s_ext : float
        Step after the end of ``s_grid``, in units of θ [-].
    theta : float
        Hertz half contact time of the planning run [s].
    dx_over_a : float
        MDR node spacing in units of the Hertz contact radius √(R u_el) [-].
    n_nodes : int
        MDR nodes of the planning run (grown on demand).
    series : tuple or None
        ``(x_lam, x_rows, x_hi, fluid)`` of a fitted Dirichlet series (retardation times and
        fit rows in units of τ); None when the model's series is exact.
    compliance : SurfaceCompliance or None
        FE compliance (contact zone, mesh) of the planning run.
    specimen : Specimen
    R, M : float
        Impactor radius [m] and mass [kg] (fixed by the plan).
    shape : str
        Impactor profile.
    reference : ImpactResult
        The adaptive planning run.
    """

    solver: str
    tol: float
    s_grid: np.ndarray = field(repr=False)
    s_ext: float
    theta: float
    dx_over_a: float
    n_nodes: int
    series: tuple | None = field(repr=False)
    compliance: object = field(repr=False)
    specimen: Specimen
    R: float
    M: float
    shape: str
    reference: ImpactResult = field(repr=False)
    _factors: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_steps(self) -> int:
        """Steps of the planning run's sequence."""
        return int(self.s_grid.size - 1)


def _series_basis(material, settings):
    """Retardation times and fit rows (units of τ) of the planning run's fitted series."""
    if material._exact_dirichlet() is not None:
        return None
    t_min, t_max = settings["prony_window"]
    rtol = settings.get("prony_rtol")
    if rtol is None:
        rtol = settings_for_tol(settings["tol"])["prony_rtol"]
    ser = material.dirichlet(t_min, t_max, rtol=rtol)
    tau = float(material.tau)
    lo, hi = ser.t_min / tau, ser.t_max / tau
    m = max(int(ser.terms_per_decade), 1)
    dec = math.log10(hi / lo)
    n_rows = max(int(math.ceil(dec * max(3 * m, 6))), 4) + 1
    x_rows = np.logspace(math.log10(lo), math.log10(hi), n_rows)
    return (np.asarray(ser.lam_i, float) / tau, x_rows, hi, bool(model_info(material.name).fluid))


def _series(material, plan: SmoothPlan, t_lo: float, t_hi: float):
    """(J0, J_i, lam_i, inv_eta, max relative error) of J for this run; smooth in the
    parameters (fixed retardation times in units of τ, strengths by least squares)."""
    if plan.series is None or material._exact_dirichlet() is not None:
        ser = material.dirichlet(t_lo, t_hi, rtol=0.25)  # exact: the window only sets the check
        return (float(ser.J0), np.ascontiguousarray(ser.J_i, float),
                np.ascontiguousarray(ser.lam_i, float), float(ser.inv_eta),
                float(ser.max_rel_error))
    x_lam, x_rows, x_hi, fluid = plan.series
    info = model_info(material.name)
    shape = shape_values(material)
    Jr = np.asarray(info.dimless_J(x_rows, shape), float)
    J0d = float(info.dimless_J0(shape))
    A = -np.expm1(-x_rows[:, None] / x_lam[None, :]) / Jr[:, None]
    if fluid:
        A = np.column_stack([A, (x_rows / x_hi) / Jr])
    coef = np.linalg.lstsq(A, 1.0 - J0d / Jr, rcond=None)[0]
    E, tau = float(material.E_ref), float(material.tau)
    nl = x_lam.size
    inv_eta = float(coef[nl] / x_hi) if fluid else 0.0
    # error on a dense grid over the plan's window (x = t/τ)
    xc = np.geomspace(x_rows[0], x_rows[-1], 8 * x_rows.size)
    fit = J0d + (-np.expm1(-xc[:, None] / x_lam[None, :])) @ coef[:nl] + inv_eta * xc
    err = float(np.max(np.abs(fit / np.asarray(info.dimless_J(xc, shape), float) - 1.0)))
    return (J0d / E, np.ascontiguousarray(coef[:nl] / E), np.ascontiguousarray(x_lam * tau),
            inv_eta / (E * tau), err)


def smooth_plan(material, impactor: Impactor, specimen: Specimen | None = None,
                tol: float = 1e-4, *, resolution: int | None = None) -> SmoothPlan:
    """Run the adaptive solver once and fix its discretisation for :func:`simulate_smooth`.

    Parameters
    ----------
    material : labqc.materials.Material
        The start point of the fit.
    impactor : Impactor
        R [m], M [kg], profile are fixed by the plan; V [m/s] and the friction [N] may vary.
    specimen : Specimen, optional
        Default: half-space. The solver is chosen as by :func:`labqc.solvers.simulate`.
    tol : float
        Tolerance of the planning run (sets the step sequence, node spacing, series).
    resolution : int, optional
        FE resolution (cells across the contact zone); default
        :func:`labqc.solvers.layer.resolution_for_tol` of ``tol``.

    Returns
    -------
    SmoothPlan
    """
    from labqc.solvers.layer import finite_size_effect, simulate_layer

    if not isinstance(impactor, Impactor):
        raise LabqcError("impactor must be a labqc.solvers.Impactor")
    specimen = specimen if specimen is not None else Specimen()
    use_mdr = specimen.is_halfspace or (
        specimen.radius >= 4.0 * specimen.thickness
        and finite_size_effect(material, impactor, specimen) < tol)
    if use_mdr:
        res = simulate_halfspace(material, impactor, tol=tol)
    else:
        res = simulate_layer(material, impactor, specimen, tol=tol, resolution=resolution)
    st = res.settings
    hs = res.hertz
    t = np.asarray(res.t, float)
    tc = float(res.t_contact)
    grid = t[t < tc]
    dts = np.diff(grid)
    late = dts[grid[1:] >= 0.8 * tc] if dts.size else dts
    dt_ext = float(late.max()) if late.size else float(dts.max())
    # extension past the planned separation: the first step puts it mid-step, the next grow
    # by 1.5x to the late contact steps, up to 1.5 contact times
    h = max(2.0 * (tc - float(grid[-1])), 1e-6 * tc)
    ext = []
    tt = float(grid[-1])
    while tt < 1.5 * tc:
        tt += h
        ext.append(tt)
        h = min(1.5 * h, dt_ext)
    grid = np.concatenate([grid, ext])
    comp = None
    if res.solver == "fe":
        from labqc.fe.compliance import surface_compliance

        fe = st["fe"]
        comp = surface_compliance(st["radius_model"], specimen.thickness, material.nu,
                                  specimen.base, st["contact_zone"], int(fe["resolution"]),
                                  float(fe["growth"]))
        dx_over_a, n_nodes = 0.0, 0
    else:
        dx_over_a = float(st["dx"]) / hs.a_contact
        n_nodes = int(st["n_nodes"])
    return SmoothPlan(
        solver="fe" if res.solver == "fe" else "mdr", tol=float(tol),
        s_grid=grid / hs.theta, s_ext=dt_ext / hs.theta, theta=hs.theta, dx_over_a=dx_over_a,
        n_nodes=n_nodes, series=_series_basis(material, st), compliance=comp,
        specimen=specimen, R=impactor.R, M=impactor.M, shape=impactor.shape, reference=res)


def _factors(plan: SmoothPlan, m: int):
    """Cholesky factors of the plan's compliance on the m reachable nodes (computed once per
    plan: the compliance does not change within a fit)."""
    from labqc.fe._lcp_kernels import _leading_factors

    got = plan._factors.get(m)
    if got is None:
        got = _leading_factors(np.ascontiguousarray(plan.compliance.C[:m, :m]))
        plan._factors[m] = got
    return got


def _separation(rec, n, fric, M):
    """Separation time and state from the root of the linear interpolant of psi."""
    t, u, v, psi = rec["t"], rec["u"], rec["v"], rec["psi"]
    p0, p1 = psi[n - 2], psi[n - 1]
    t0, t1 = t[n - 2], t[n - 1]
    frac = p0 / (p0 - p1) if p0 > p1 else 1.0
    ts = t0 + (t1 - t0) * min(max(frac, 0.0), 1.0)
    hb = t1 - ts  # back from the first free step to the separation (free flight)
    v_s = v[n - 1] - (fric / M) * hb
    u_s = u[n - 1] - v_s * hb - 0.5 * (fric / M) * hb * hb
    return float(ts), float(u_s), float(v_s)


def simulate_smooth(material, impactor: Impactor, plan: SmoothPlan,
                    max_time: float | None = None) -> ImpactResult:
    """Impact on the fixed discretisation of ``plan``: differentiable in the parameters.

    Parameters
    ----------
    material : labqc.materials.Material
        Same model and Poisson ratio as the plan's start; any parameter values.
    impactor : Impactor
        Same R, M and profile as the plan; any V [m/s] and friction [N].
    plan : SmoothPlan
        From :func:`smooth_plan`.
    max_time : float, optional
        Give up after this contact time [s]; default 20x the plan's contact time (scaled).

    Returns
    -------
    ImpactResult
        As the adaptive solvers' (same post-processing); ``settings["mode"] == "smooth"``,
        ``settings["series_max_rel_error"]`` the Dirichlet refit's error on the plan window.

    Raises
    ------
    LabqcError
        Impactor or material not matching the plan.
    SimulationError
        No rebound, edge of the sphere or of the plan's FE contact zone reached.
    """
    if not isinstance(impactor, Impactor):
        raise LabqcError("impactor must be a labqc.solvers.Impactor")
    if (impactor.R, impactor.M, impactor.shape) != (plan.R, plan.M, plan.shape):
        raise LabqcError(
            f"the smooth plan was made for R = {plan.R} m, M = {plan.M} kg, "
            f"profile {plan.shape}; got R = {impactor.R} m, M = {impactor.M} kg, profile "
            f"{impactor.shape} (make a new plan: smooth_plan)")
    if material.name != plan.reference.material.name or material.nu != plan.reference.material.nu:
        raise LabqcError(
            f"the smooth plan was made for model {plan.reference.material.name} with nu = "
            f"{plan.reference.material.nu}; got {material.name} with nu = {material.nu}")
    t_start = time.perf_counter()
    R, M, V, fric = impactor.R, impactor.M, impactor.V, impactor.friction
    hs = hertz_scales(R, M, V, material.Y_ref)
    grid = np.ascontiguousarray(plan.s_grid * hs.theta)
    dt_ext = plan.s_ext * hs.theta
    tc_plan = float(plan.reference.t_contact) * hs.theta / plan.theta
    t_limit = max_time if max_time is not None else 20.0 * tc_plan
    J0, Ji, lam, inv_eta, ser_err = _series(material, plan, grid[1] / 10.0, 10.0 * tc_plan)
    nu = material.nu
    cap = grid.size + 256
    n_nodes = plan.n_nodes
    while True:
        rec = {k: np.zeros(cap) for k in ("t", "u", "v", "a", "F", "c", "psi")}
        rec["v"][0] = V
        rec["a"][0] = fric / M
        counts = np.zeros(3, dtype=np.int64)
        if plan.solver == "mdr":
            dx = plan.dx_over_a * hs.a_contact
            x = dx * np.arange(n_nodes)
            g = _profile(x, R, impactor.shape)
            n_edge = n_nodes + 10
            if impactor.shape == "sphere":
                n_edge = int(np.searchsorted(x, 0.95 * R))
                if n_edge < n_nodes and x[n_edge] >= R * (1.0 - 1e-12):
                    n_edge -= 1
            status = SK._run_mdr_fixed(
                g, g.copy(), np.zeros(n_nodes), np.zeros((n_nodes, Ji.size)), np.zeros(n_nodes),
                J0, Ji, lam, inv_eta, 1.0 - nu * nu, M, fric, dx, n_edge, grid, dt_ext,
                t_limit, hs.u_el, V, rec["t"], rec["u"], rec["v"], rec["a"], rec["F"],
                rec["c"], rec["psi"], counts)
            if status == SK.ST_GRID_FULL:
                n_nodes = int(1.5 * n_nodes) + 4
                continue
        else:
            from labqc.fe.contact import indenter_gap
            from labqc.solvers.layer import _run_fe_fixed

            comp = plan.compliance
            phir_all = indenter_gap(comp.r, R, impactor.shape)
            reach = np.isfinite(phir_all)
            if impactor.shape == "sphere":
                reach &= comp.r < 0.95 * R
            m = int(reach.sum())
            phir = np.ascontiguousarray(np.where(reach, phir_all, 0.0))
            # the compliance is for E = 1 Pa; J carries the modulus
            L, W, sw = _factors(plan, m)
            status = _run_fe_fixed(
                np.ascontiguousarray(comp.C), phir, m, np.ascontiguousarray(comp.r), J0, Ji,
                lam, inv_eta, M, fric, grid, dt_ext, t_limit, V, rec["t"], rec["u"],
                rec["v"], rec["a"], rec["F"], rec["c"], rec["psi"], counts, L, W, sw)
        if status == SK.ST_OUTPUT_FULL:
            if cap >= _MAX_RECORDS:
                raise NoReboundError(f"no rebound: no separation after {cap} time steps")
            cap *= 2
            continue
        break
    if status == SK.ST_TIME_LIMIT:
        raise NoReboundError(f"no rebound within {t_limit:.3g} s (smooth mode): the material "
                             "creeps without rebounding")
    if status == SK.ST_STUCK:
        raise NoReboundError("no rebound: the impactor comes to rest in the specimen (the "
                             "rail friction exceeds the contact force)")
    if status == SK.ST_EDGE:
        raise SimulationError(
            f"the contact radius reaches the edge of the hemispherical impactor (R = {R} m): "
            "the penetration is too large for shape='sphere'")
    if status == SK.ST_ZONE_FULL:
        raise SimulationError(
            "the contact reached the edge of the smooth plan's FE contact zone: make a new "
            "plan at these parameters (smooth_plan)")
    if status == SK.ST_LCP:
        raise SimulationError("the contact LCP did not converge (report this case)")
    n = int(counts[0])
    ts, u_s, v_s = _separation(rec, n, fric, M)
    out = {k: rec[k][:n].copy() for k in ("t", "u", "v", "a", "F", "c")}
    if ts - out["t"][n - 2] <= 1e-12 * ts:  # separation on a step time: drop the duplicate
        for k in out:
            out[k] = np.delete(out[k], n - 2)
    settings = {
        "method": "prony", "mode": "smooth", "tol": plan.tol, "n_steps": n - 1,
        "n_rejected": 0, "plan_steps": plan.n_steps, "plan_theta": plan.theta,
        "series_max_rel_error": ser_err, "prony_terms": int(Ji.size),
        "friction_iterations": int(counts[2]),
        ("newton_iterations" if plan.solver == "mdr" else "lcp_iterations"): int(counts[1]),
        "wall_time_s": time.perf_counter() - t_start,
    }
    if plan.solver == "mdr":
        settings["dx"] = plan.dx_over_a * hs.a_contact
        settings["n_nodes"] = n_nodes
    else:
        settings["contact_zone"] = plan.compliance.contact_radius
        settings["fe"] = plan.reference.settings.get("fe")
    res = _finish(out, material, impactor, hs, settings, separation=(ts, u_s, v_s))
    if plan.solver == "fe":
        res = dataclasses.replace(
            res, solver="fe", specimen=plan.specimen,
            provenance={"labqc": __version__, "solver": "fe", "method": "prony",
                        "mode": "smooth"})
    else:
        res = dataclasses.replace(
            res, specimen=plan.specimen,
            provenance={**res.provenance, "mode": "smooth"})
    return res
