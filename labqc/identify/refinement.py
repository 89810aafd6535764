"""Full-trace refinement: least squares of simulated against measured sled positions.

Starting from the library estimate, the material parameters q = (ln E_ref, c, ln tau) are
adjusted so that the simulated sled trajectory matches the raw trace samples of every impact
(several impacts at different velocities are fitted jointly, with shared material
parameters). The trajectory model of one impact, with t' = t − t0:

* approach (t' < 0, the free run the trace analysis accepted): x_s + V t' − ½ d t'²;
* contact (0 <= t' <= t_contact of the simulation): x_s + u_sim(t'), the impact solver
  (``labqc.solvers.simulate``: the half-space MDR solver, or the FE model where the
  specimen needs it) at velocity V with the rail friction M·d and the rig's R, M, profile;
* rebound (after the simulated separation, over the free run the analysis accepted, at most
  ``post`` contact times): x_s + u_sep − v_final s + ½ d s².

Per impact, the onset time t0, the velocity V and the rail deceleration d (one constant
friction force on approach, in contact and on the rebound, thesis §4.1.3) are nuisance
parameters fitted with the material: the trace determines them better than the separate
free-run fits of the analysis, and small errors there (0.01 % in V, 1 % in d) would bias
the damping; without a calibrated surface position the surface x_s is fitted too.
Residuals are divided by the trace noise (free-run residual of the analysis). Raw positions
are used rather than the smoothed velocity: they carry the same information without the
smoothing's correlations (``use_velocity`` adds smoothed-velocity residuals at one sample
per window, weighted by the smoothing's noise gain).

Bounds keep the parameters physical (E within a factor 10 of the start, the shape inside its
admissible range, tau within a factor 1000); auxiliary data enter as priors. The Jacobian is
formed by finite differences per impact (the nuisance parameters of one impact need no new
simulation of the others). The covariance is s²·(JᵀJ)⁻¹ at the solution (s² = chi²/dof,
at least 1) with correlations and the condition number of the normalised Fisher matrix of
the material parameters as the identifiability report.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, SimulationError
from labqc.identify.conditions import ImpactData, RigSetup
from labqc.identify.library_id import _budget_split, _param_stats, _variance_part
from labqc.identify.models import model_spec
from labqc.identify.priors import check_priors
from labqc.identify.result import Candidate, Identification
from labqc.identify.verification import simulated_position
from labqc.signal.smoothing import noise_gain
from labqc.solvers import Impactor, simulate
from labqc.solvers.hertz import hertz_scales
from labqc.solvers.smooth import simulate_smooth, smooth_plan

__all__ = ["RefineSettings", "refine", "data_tolerance", "error_budget"]


def data_tolerance(data) -> float:
    """Solver tolerance tied to the traces: the smallest 2 noise / (u_max sqrt(n_contact))
    of the impacts (twice the relative statistical resolution of the peak penetration),
    within [1e-5, 1e-3]."""
    vals = [2.0 * d.sigma / (max(d.u_max, 1e-9) * math.sqrt(max(d.n_contact, 1)))
            for d in data]
    return float(min(max(min(vals), 1e-5), 1e-3))


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def error_budget(J, cov_stat, delta, n_trace_rows: int, scale: float, nq: int, names,
                 dparam_dq) -> tuple[np.ndarray, dict]:
    """Add the forward model's numerical error to a least-squares covariance and split
    every material parameter's variance into its sources.

    Parameters
    ----------
    J : ndarray (n_rows, n_x)
        Jacobian of the normalised residuals (trace rows first, then the priors').
    cov_stat : ndarray (n_x, n_x)
        Statistical covariance, ``scale * (JᵀJ)⁻¹``.
    delta : ndarray (n_rows,)
        Estimated numerical error of the simulated trajectory at every row, in units of the
        row's noise (zero for the priors).
    n_trace_rows : int
        Rows that come from the traces.
    scale : float
        Factor of ``cov_stat`` over ``(JᵀJ)⁻¹`` (max(1, chi²/dof)).
    nq : int
        Leading entries of x that are the material parameters ``names``.
    dparam_dq : array_like (nq,)
        d(parameter)/dq, to state the standard deviations in the parameters' units.

    Returns
    -------
    cov : ndarray
        ``cov_stat + b bᵀ``, b = J⁺ delta the parameter shift the error would cause (a
        systematic error of unknown sign, its estimate taken as one standard uncertainty).
    budget : dict
        ``variance_fraction`` and ``std`` per parameter and term (``trace noise``,
        ``auxiliary data``, ``numerical``; the fractions sum to 1), ``numerical``:
        ``shift_over_std`` (b over the statistical std), ``rms_over_noise`` of delta.
    """
    delta = np.asarray(delta, float)
    budget = {"terms": {"trace noise": "the trace samples' noise (times max(1, chi2/dof))",
                        "auxiliary data": "the priors' stated uncertainties",
                        "numerical": "the forward model's numerical error (solver "
                                     "tolerance, FE resolution), propagated to the "
                                     "parameters"},
              "variance_fraction": {}, "std": {},
              "numerical": {"rms_over_noise": float(np.sqrt(np.mean(delta[:n_trace_rows] ** 2)))
                            if n_trace_rows else 0.0, "shift_over_std": {}}}
    if J is None or not np.all(np.isfinite(cov_stat)) or not np.all(np.isfinite(J)):
        return cov_stat, budget
    C = cov_stat / scale
    Jt, Jp = J[:n_trace_rows], J[n_trace_rows:]
    v_trace = scale * _variance_part(C, Jt.T @ Jt)
    v_prior = scale * _variance_part(C, Jp.T @ Jp) if Jp.size else np.zeros(C.shape[0])
    b = np.linalg.lstsq(J, delta, rcond=None)[0] if np.any(delta) else np.zeros(J.shape[1])
    cov = cov_stat + np.outer(b, b)
    budget["variance_fraction"], budget["std"] = _budget_split(
        names[:nq], np.asarray(dparam_dq, float),
        {"trace noise": v_trace, "auxiliary data": v_prior, "numerical": b ** 2})
    for i, name in enumerate(names[:nq]):
        stat = math.sqrt(max(v_trace[i] + v_prior[i], 0.0))
        budget["numerical"]["shift_over_std"][name] = float(b[i] / stat) if stat > 0 else 0.0
    return cov, budget

_FAIL = 1e3
#: smooth mode: the fit's own solver tolerance at most this tight (finer: by correction)
_FIT_TOL = 1e-4
#: smooth mode: re-plan when a material coordinate (log E, shape, log tau) moved this far
_REPLAN = 0.2
#: convergence rate of the FE model in its resolution (measured, benchmarks/fe.py; the rate
#: labqc.solvers.layer.resolution_for_tol assumes)
_FE_RATE = 1.8


@dataclass(frozen=True)
class RefineSettings:
    """Settings of :func:`refine`.

    Attributes
    ----------
    tol : float or None
        Solver tolerance of the simulations. Default (None): tied to the data, twice the
        statistical resolution of the peak penetration, ``2 noise / (u_max sqrt(n_contact))``
        (trace noise, samples in the contact), within [1e-5, 1e-3]: the smooth mode's error
        is 0.3-0.7 tol (``docs/solver.md``), so the solver error stays below the resolution
        (9e-5 for a 2 µm, 1.2 kHz trace of the reference rig).
    post : float
        Longest rebound free run fitted after separation, in contact times (never beyond the
        free run the trace analysis accepted).
    pre : float
        Longest approach free run fitted before the onset, in contact times.
    use_velocity : bool
        Add smoothed-velocity residuals (see module docstring).
    max_nfev : int
        Most iterations (residual evaluations) of the least-squares solver.
    diff_step : float
        Finite-difference step of the material parameters (in q: logarithms or the shape
        coordinate). The smooth solver mode makes forward differences at 1e-5 reliable
        (``tests/test_solver_smooth.py``); the adaptive mode needs ~1e-3 and secants.
    smooth : bool
        Simulate in the smooth mode (:mod:`labqc.solvers.smooth`, default): one adaptive
        planning run per impact at the start, then a fixed discretisation, so the misfit is
        differentiable and the Jacobian at the solution is the covariance's. False: the
        adaptive solver for every simulation (the behaviour before issue 15; slower).
    fe_resolution : int or None
        FE resolution (cells across the contact zone) on a finite specimen. Default (None):
        the fit runs the FE model's default resolution (24; force error ~0.1-0.2 %,
        ``docs/fe.md``) and adds the difference between the resolution ``tol`` asks for
        (:func:`labqc.solvers.layer.resolution_for_tol`) and it, from one run of each at the
        start (defect correction: the fine model's trajectory to first order in the
        parameter change, at the coarse model's cost). An integer: that resolution alone.
    """

    tol: float | None = None
    post: float = 3.0
    pre: float = 3.0
    use_velocity: bool = False
    max_nfev: int = 100
    diff_step: float = 1e-5
    smooth: bool = True
    fe_resolution: int | None = None

    def __post_init__(self):
        if self.tol is not None and not (1e-7 <= self.tol <= 1e-2):
            raise LabqcError(f"refine tol must lie in [1e-7, 1e-2] (or None: tied to the "
                             f"trace noise), got {self.tol!r}")
        if self.fe_resolution is not None and not (8 <= int(self.fe_resolution) <= 64):
            raise LabqcError(f"fe_resolution must lie in [8, 64] cells, got "
                             f"{self.fe_resolution!r}")
        if not (0 <= self.post <= 10 and 0 <= self.pre <= 10):
            raise LabqcError("pre and post must lie in [0, 10] contact times")
        if int(self.max_nfev) < 5:
            raise LabqcError("max_nfev must be >= 5")
        if not (1e-7 <= self.diff_step <= 1e-2):
            raise LabqcError("diff_step must lie in [1e-7, 1e-2]")


class _Impact:
    """Samples and nuisance parameters of one impact."""

    def __init__(self, imp: ImpactData, setup: RigSetup, s: RefineSettings):
        kin, tr = imp.kinematics, imp.trace
        if kin is None or tr is None:
            raise LabqcError(f"impact {imp.label or ''}: refinement needs the trace and its "
                             "analysis (ImpactData.from_kinematics(kin, trace))")
        self.imp = imp
        self.t0 = float(kin.t_onset)
        self.xs = float(kin.surface_position)
        self.fit_surface = kin.onset_method != "surface reference"
        t = np.asarray(tr.t, float)
        x = np.asarray(tr.x, float)
        ok = np.asarray(tr.valid, bool) & np.isfinite(x)
        prov = kin.provenance or {}
        fb = prov.get("free_run_before")
        fa = prov.get("free_run_after")
        tc = float(kin.t_contact)
        t_lo = max(float(fb[0]) if fb else -math.inf, self.t0 - s.pre * tc)
        t_hi = min(float(fa[1]) if fa else math.inf, self.t0 + tc * (1.0 + s.post))
        t_hi = max(t_hi, self.t0 + tc)
        sel = ok & (t >= t_lo) & (t <= t_hi)
        self.t, self.x = t[sel], x[sel]
        if int(((self.t >= self.t0) & (self.t <= self.t0 + tc)).sum()) < 10:
            raise LabqcError(f"impact {imp.label or ''}: fewer than 10 valid samples in the "
                             "contact; refinement needs more")
        self.sigma = max(float(kin.noise), 1e-9)
        self.n_contact = int(((self.t >= self.t0) & (self.t <= self.t0 + tc)).sum())
        self.u_max = float(kin.u_max)
        self.dt = float(np.median(np.diff(t)))
        self.V = float(imp.V)
        self.d = max(float(kin.friction_decel), 0.0) if math.isfinite(
            kin.friction_decel) else imp.friction_force(setup) / setup.M
        self.M = setup.M
        self.vel = None
        if s.use_velocity:
            kt = np.asarray(kin.t, float)
            m = (kt >= 0) & (kt <= tc)
            idx = np.flatnonzero(m)[:: max(int(kin.window), 1)]
            sv = self.sigma * noise_gain(int(kin.window), int(kin.order), 1) / self.dt
            self.vel = (kt[idx], np.asarray(kin.v, float)[idx], sv)
        # local parameters: onset shift [samples], V [m/s], rail deceleration d [m/s²]
        # (approach, contact and rebound: one constant friction force, thesis §4.1.3), and
        # without a calibrated surface its shift [µm]
        # the onset may move 5 samples, or 4 of the analysis' onset uncertainties (from
        # u_max's, which holds V times it without a surface reference): a bound inside the
        # analysis' own error left a 5 kHz refinement 45 sigma off at the bound
        span = 5.0
        su = float((kin.uncertainty or {}).get("u_max", math.nan))
        if self.fit_surface and math.isfinite(su):
            span = min(max(span, 4.0 * su / (max(self.V, 1e-9) * self.dt)),
                       max(5.0, 0.25 * self.n_contact))
        self.local0 = [0.0, self.V, self.d] + ([0.0] if self.fit_surface else [])
        self.local_lo = [-span, 0.5 * self.V, 0.0] + ([-2000.0] if self.fit_surface else [])
        self.local_hi = [span, 2.0 * self.V, max(1.0, 10 * self.d)] + (
            [2000.0] if self.fit_surface else [])
        self.n_res = self.t.size + (0 if self.vel is None else self.vel[0].size)
        self.corr = None
        self.num = None  # (times from onset, estimated numerical error of the model [m])

    def difference(self, a, b, d):
        """(grid of times from onset, positions of ``a`` - ``b`` on it) over the fitted
        samples (the free rebound after each simulation's separation included)."""
        lo = float(self.t[0] - self.t0) - 6.0 * self.dt
        hi = float(self.t[-1] - self.t0) + 6.0 * self.dt
        tg = np.linspace(max(lo, 0.0), max(hi, 1e-9), 4001)
        return tg, simulated_position(a, tg, d) - simulated_position(b, tg, d)

    def set_correction(self, fine, coarse, d):
        """Add ``fine - coarse`` (positions from onset of two simulations at the start) to
        every simulated position: the fine FE model's trajectory at the cost of the coarse
        one, to first order in the parameter change (defect correction)."""
        self.corr = self.difference(fine, coarse, d)

    def numerical_rows(self, loc) -> np.ndarray:
        """The estimated numerical error of the fitted trajectory at the samples, in units of
        the trace noise (zero before the onset; the approach is exact)."""
        if self.num is None:
            return np.zeros(self.n_res)
        tp = self.t - self.t0 - loc[0] * self.dt
        e = np.where(tp < 0, 0.0, np.interp(tp, self.num[0], self.num[1])) / self.sigma
        if self.vel is not None:
            e = np.concatenate([e, np.zeros(self.vel[0].size)])
        return e

    @property
    def n_local(self) -> int:
        return len(self.local0)

    def residuals(self, res, loc) -> np.ndarray:
        """Normalised residuals of this impact for a simulation ``res`` and local params."""
        shift, V, d = loc[0] * self.dt, loc[1], loc[2]
        xs = self.xs + (loc[3] * 1e-6 if self.fit_surface else 0.0)
        tp = self.t - self.t0 - shift
        u = simulated_position(res, tp, d)
        if self.corr is not None:
            u += np.interp(tp, self.corr[0], self.corr[1])
        pre = tp < 0
        u[pre] = V * tp[pre] - 0.5 * d * tp[pre] ** 2
        out = [(xs + u - self.x) / self.sigma]
        if self.vel is not None:
            tv, vv, sv = self.vel
            tt = np.clip(tv - shift, 0.0, float(res.t[-1]))
            out.append((res.interpolate(tt)[1] - vv) / sv)
        return np.concatenate(out)


def refine(impacts, model: str, start, setup: RigSetup | None = None, *, priors=(),
           settings: RefineSettings | None = None) -> Identification:
    """Refine a creep law's parameters against the full traces.

    Parameters
    ----------
    impacts : ImpactData or sequence
        Impacts with ``trace`` and ``kinematics`` (from :meth:`ImpactData.from_kinematics`).
    model : str
        MX, SLS, PL, SRKV or LOG.
    start : Identification or dict
        Starting point: the library identification, or parameters by constructor name.
    setup : RigSetup
    priors : sequence of Prior
        Auxiliary data (as in :func:`labqc.identify.identify_library`).
    settings : RefineSettings, optional

    Returns
    -------
    Identification
        ``method = "refine"``; ``refinement`` holds the fit details, the nuisance
        parameters per impact and the start.
    """
    from scipy.optimize import least_squares  # deliberately lazy: scipy.optimize is heavy

    from labqc.fe.compliance import DEFAULT_RESOLUTION
    from labqc.solvers.layer import resolution_for_tol, simulate_layer

    t_begin = time.perf_counter()
    s = settings or RefineSettings()
    setup = setup or RigSetup()
    spec = model_spec(model)
    priors = check_priors(spec, priors)
    imps = [impacts] if isinstance(impacts, ImpactData) else list(impacts)
    data = [_Impact(i, setup, s) for i in imps]
    lib_id = start if hasattr(start, "parameters") and hasattr(start, "candidates") else None
    p0 = dict(start.parameters) if lib_id is not None else dict(start)
    p0.pop("nu", None)
    # the model's fixed parameters (e.g. q of FZ) stay at the start's given values
    spec = model_spec(spec, {f: p0[f] for f in spec.fixed_names if f in p0}).require_fixed()
    q0 = spec.q_from_params(p0)
    nq = q0.size
    offs = []
    n = nq
    for d in data:
        offs.append(n)
        n += d.n_local
    x0 = np.concatenate([q0] + [np.array(d.local0, float) for d in data])
    lo = [q0[0] - math.log(10.0)]
    hi = [q0[0] + math.log(10.0)]
    cb = spec.shape_c_bounds()
    if cb is not None:
        lo.append(cb[0])
        hi.append(cb[1])
        x0[1] = min(max(x0[1], cb[0] + 1e-9), cb[1] - 1e-9)
    lo.append(q0[-1] - math.log(1e3))
    hi.append(q0[-1] + math.log(1e3))
    for d in data:
        lo += d.local_lo
        hi += d.local_hi
    lo, hi = np.array(lo), np.array(hi)
    x0 = np.clip(x0, lo, hi)
    n_sim = [0]
    failures: list[str] = []
    cache: dict[bytes, list] = {}
    tol = s.tol if s.tol is not None else data_tolerance(data)
    plans: dict[int, object] = {}
    budget_runs: dict[int, dict] = {}  # how each impact's numerical error was estimated
    fe_res = s.fe_resolution or DEFAULT_RESOLUTION
    # the fit runs at tol_fit (and the FE model at fe_res); a fine run at tol (and the FE
    # resolution tol asks for) at the plan point corrects it (defect correction)
    tol_fit = max(tol, _FIT_TOL) if s.smooth else tol

    def prepare(xc):
        """Plans (one adaptive run per impact) and corrections at the point xc."""
        mat0 = spec.material(spec.params_from_q(xc[:nq]), setup.nu)
        cache.clear()
        for k, dk in enumerate(data):
            imp0 = Impactor(R=setup.R, M=setup.M, V=float(xc[offs[k] + 1]),
                            friction=float(xc[offs[k] + 2]) * setup.M, shape=setup.shape)
            try:
                plans[k] = smooth_plan(mat0, imp0, setup.specimen(), tol=tol_fit,
                                       resolution=fe_res)
                n_sim[0] += 1
                fe = plans[k].solver == "fe"
                fine_res = resolution_for_tol(tol) if s.fe_resolution is None else fe_res
                dk.corr = None
                d_k = float(xc[offs[k] + 2])
                coarse = simulate_smooth(mat0, imp0, plans[k])
                if tol < tol_fit or (fe and fine_res > fe_res):
                    fine = (simulate_layer(mat0, imp0, setup.specimen(), tol=tol,
                                           resolution=fine_res) if fe else
                            simulate(mat0, imp0, setup.specimen(), tol=tol))
                    dk.set_correction(fine, coarse, d_k)
                    n_sim[0] += 2
                    # the fine model's own error, from the two levels (Richardson): the
                    # solver error goes as tol, the FE discretisation's as resolution^-1.8
                    ratios = [tol / tol_fit] if tol < tol_fit else []
                    if fe and fine_res > fe_res:
                        ratios.append((fe_res / fine_res) ** _FE_RATE)
                    kappa = max(r / (1.0 - r) for r in ratios)
                    dk.num = (dk.corr[0], kappa * dk.corr[1])
                    budget_runs[k] = {"estimate": "defect correction (Richardson)",
                                      "tol": [tol_fit, tol], "fe_resolution":
                                      [fe_res, fine_res] if fe else None, "factor": kappa}
                    if fe and fine_res <= fe_res and fine_res < 64:
                        # the resolution was not refined (given): its error from a check
                        # run at twice the resolution
                        chk_res = min(2 * fine_res, 64)
                        chk = simulate_layer(mat0, imp0, setup.specimen(), tol=tol,
                                             resolution=chk_res)
                        n_sim[0] += 1
                        r = (fine_res / chk_res) ** _FE_RATE
                        tg, diff = dk.difference(chk, fine, d_k)
                        dk.num = (tg, dk.num[1] + diff / (1.0 - r))
                        budget_runs[k]["fe_check"] = {"fe_resolution": [fine_res, chk_res],
                                                      "factor": 1.0 / (1.0 - r)}
                else:
                    # one check run a level finer than the fitted model (tol / 4, and twice
                    # the FE resolution up to 64): the model's error is (check - model) /
                    # (1 - r), r the ratio of the two levels' errors
                    chk_res = min(2 * fe_res, 64)
                    chk = (simulate_layer(mat0, imp0, setup.specimen(), tol=tol_fit / 4,
                                          resolution=chk_res) if fe else
                           simulate(mat0, imp0, setup.specimen(), tol=tol_fit / 4))
                    n_sim[0] += 2
                    r = max(0.25, (fe_res / chk_res) ** _FE_RATE if fe and chk_res > fe_res
                            else 0.0)
                    tg, diff = dk.difference(chk, coarse, d_k)
                    dk.num = (tg, diff / (1.0 - r))
                    budget_runs[k] = {"estimate": "check run", "tol": [tol_fit, tol_fit / 4],
                                      "fe_resolution": [fe_res, chk_res] if fe else None,
                                      "factor": 1.0 / (1.0 - r)}
            except SimulationError as exc:
                raise LabqcError(f"impact {dk.imp.label or k}: the refinement cannot simulate "
                                 f"its starting point: {exc}") from None

    if s.smooth:
        prepare(x0)

    def run(q, V, d, k=0):
        mat = spec.material(spec.params_from_q(q), setup.nu)
        imp = Impactor(R=setup.R, M=setup.M, V=V, friction=d * setup.M, shape=setup.shape)
        n_sim[0] += 1
        try:
            if s.smooth:
                return simulate_smooth(mat, imp, plans[k])
            return simulate(mat, imp, setup.specimen(), tol=tol)
        except SimulationError as exc:
            if len(failures) < 3:
                failures.append(str(exc))
            return None

    def impact_rows(k, res, x):
        d = data[k]
        if res is None:
            return np.full(d.n_res, _FAIL)
        return d.residuals(res, x[offs[k]:offs[k] + d.n_local])

    def sims(x):
        key = x.tobytes()
        if key not in cache:
            if len(cache) > 8:
                cache.clear()
            cache[key] = [run(x[:nq], x[offs[k] + 1], x[offs[k] + 2], k)
                          for k, _ in enumerate(data)]
        return cache[key]

    def prior_rows(x):
        return [p.residual(spec, x[None, :nq], setup.nu) for p in priors]

    def fun(x):
        rs = sims(x)
        return np.concatenate([impact_rows(k, rs[k], x) for k in range(len(data))]
                              + prior_rows(x))

    def jac(x, central: bool = False, steps=None):
        """Finite-difference Jacobian; material parameters by an absolute step in q (they
        are logarithms or the shape coordinate; ``steps`` overrides it), central when asked
        (final covariance)."""
        base = sims(x)
        r0 = [impact_rows(k, base[k], x) for k in range(len(data))]
        n_imp_rows = sum(d.n_res for d in data)
        J = np.zeros((n_imp_rows + len(priors), x.size))
        row = np.cumsum([0] + [d.n_res for d in data])
        for j in range(x.size):
            k_loc = None
            if j < nq:
                h = s.diff_step if steps is None else float(steps[j])
            else:
                k_loc = max(k for k in range(len(data)) if offs[k] <= j)
                i_loc = j - offs[k_loc]
                h = {0: 1e-3, 1: 1e-6 * abs(x[j]) + 1e-9, 2: 1e-4 * max(abs(x[j]), 1e-2),
                     3: 1e-2}[i_loc]
            two = central and j < nq and x[j] - h >= lo[j] and x[j] + h <= hi[j]
            xp = x.copy()
            xp[j] = min(x[j] + h, hi[j])
            if xp[j] == x[j]:
                xp[j] = x[j] - h
            xm = x.copy()
            if two:
                xm[j] = x[j] - h
            dh = xp[j] - xm[j] if two else xp[j] - x[j]
            for k in range(len(data)):
                if k_loc is not None and k != k_loc:
                    continue
                if j < nq or (j - offs[k]) in (1, 2):
                    res = run(xp[:nq], xp[offs[k] + 1], xp[offs[k] + 2], k)
                    r_m = (impact_rows(k, run(xm[:nq], xm[offs[k] + 1], xm[offs[k] + 2], k),
                                       xm) if two else r0[k])
                else:
                    res = base[k]
                    r_m = r0[k]
                J[row[k]:row[k + 1], j] = (impact_rows(k, res, xp) - r_m) / dh
            if j < nq and priors:
                pr_p = np.concatenate(prior_rows(xp))
                pr_m = np.concatenate(prior_rows(xm if two else x))
                J[n_imp_rows:, j] = (pr_p - pr_m) / dh
        return J

    n_rows = sum(d.n_res for d in data) + len(priors)
    if s.smooth:
        # stop when an iteration gains less than 0.01 in chi2 (the misfit is smooth, so the
        # trust region's relative reduction test is meaningful at that level)
        ftol = max(1e-10, 0.005 / max(n_rows, 1))
        sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                            max_nfev=int(s.max_nfev), ftol=ftol, xtol=1e-8, gtol=1e-8)
        if np.max(np.abs(sol.x[:nq] - x0[:nq])) > _REPLAN:
            # moved far from the plan: plan and correct again there, and polish
            n_first = int(sol.nfev)
            prepare(sol.x)
            sol = least_squares(fun, sol.x, jac=jac, bounds=(lo, hi), method="trf",
                                x_scale="jac", max_nfev=int(s.max_nfev), ftol=ftol,
                                xtol=1e-8, gtol=1e-8)
            sol.nfev += n_first
    else:
        sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                            max_nfev=int(s.max_nfev), ftol=1e-10, xtol=1e-10, gtol=1e-10)
    x = sol.x
    r = sol.fun
    n_res = r.size
    chi2 = float(r @ r)
    dof = max(n_res - x.size, 1)
    s2 = chi2 / dof

    def covariance(J):
        F = J.T @ J
        dd = np.sqrt(np.maximum(np.diag(F), 1e-300))
        Fn = F / np.outer(dd, dd)
        cov_all = np.linalg.inv(Fn) / np.outer(dd, dd) * max(s2, 1.0)
        # identifiability of the material parameters (nuisance parameters profiled out)
        Fq = np.linalg.inv(cov_all[:nq, :nq])
        dq = np.sqrt(np.abs(np.diag(Fq)))
        return cov_all, float(np.linalg.cond(Fq / np.outer(dq, dq)))

    # The covariance from secants over half a standard uncertainty of each material
    # parameter (two passes): the simulated trajectory carries small discontinuities where
    # the solver's adaptive step sequence changes (~tol/10 in v_final), which make tiny
    # difference steps meaningless along poorly determined directions.
    # In the smooth mode the Jacobian at the solution (forward differences, checked against
    # 1e-7 steps in tests/test_solver_smooth.py) is reliable and used as it is.
    warnings: list[str] = []
    steps = np.full(nq, max(s.diff_step, 1e-3))
    J_fin = None
    try:
        if s.smooth:
            J_fin = np.asarray(sol.jac, float)
            cov_all, cond = covariance(J_fin)
        for _ in range(0 if s.smooth else 3):
            J = jac(x, central=True, steps=steps)
            J_fin = J
            cov_all, cond = covariance(J)
            sq = np.sqrt(np.maximum(np.diag(cov_all)[:nq], 0.0))
            new = np.clip(0.5 * sq, s.diff_step, 0.3)
            if np.all(np.abs(np.log(new / steps)) < math.log(2.0)):
                break
            steps = new
    except np.linalg.LinAlgError:
        cond = math.inf
        cov_all = np.full((x.size, x.size), np.inf)
    if not s.smooth:
        # adaptive mode: the numerical error from a check run at tol / 4 at the solution
        mat_x = spec.material(spec.params_from_q(x[:nq]), setup.nu)
        for k, dk in enumerate(data):
            loc = x[offs[k]:offs[k] + dk.n_local]
            imp_k = Impactor(R=setup.R, M=setup.M, V=float(loc[1]),
                             friction=float(loc[2]) * setup.M, shape=setup.shape)
            try:
                model_k = simulate(mat_x, imp_k, setup.specimen(), tol=tol)
                chk_k = simulate(mat_x, imp_k, setup.specimen(), tol=tol / 4)
            except SimulationError:
                continue
            n_sim[0] += 2
            tg, diff = dk.difference(chk_k, model_k, float(loc[2]))
            dk.num = (tg, diff / 0.75)
            budget_runs[k] = {"estimate": "check run", "tol": [tol, tol / 4],
                              "fe_resolution": None, "factor": 1.0 / 0.75}
    q = x[:nq]
    n_imp_rows = sum(d.n_res for d in data)
    delta = np.concatenate([d.numerical_rows(x[offs[k]:offs[k] + d.n_local])
                            for k, d in enumerate(data)] + [np.zeros(len(priors))])
    cov_all, budget = error_budget(J_fin, cov_all, delta, n_imp_rows, max(s2, 1.0), nq,
                                   list(spec.param_names), np.diag(spec.jacobian_params(q)))
    budget["numerical"]["per_impact"] = [budget_runs.get(k) for k in range(len(data))]
    budget["numerical"]["max_abs_m"] = max(
        (float(np.max(np.abs(d.num[1]))) for d in data if d.num is not None), default=0.0)
    cov = cov_all[:nq, :nq]
    params, conf, intervals, corr = _param_stats(spec, q, cov)
    names = list(params)
    dominated = [k for k, f in budget["variance_fraction"].items()
                 if f.get("numerical", 0.0) > 0.5]
    if dominated:
        warnings.append(
            "the forward model's numerical error dominates the uncertainty of "
            + ", ".join(f"{k} ({100 * budget['variance_fraction'][k]['numerical']:.0f} % of "
                        "its variance)" for k in dominated)
            + ": a tighter tol or a finer fe_resolution would narrow it")
    for i in range(nq):
        for j in range(i + 1, nq):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > 0.95:
                warnings.append(f"{names[i]} and {names[j]} are strongly correlated "
                                f"(rho = {corr[i, j]:+.3f}): only a combination of them is "
                                "well determined")
    if not math.isfinite(cond) or cond > 1e8:
        warnings.append(f"poorly identifiable: condition number {cond:.2g}")
    if s2 > 4.0:
        warnings.append(f"the fit leaves residuals {math.sqrt(s2):.2g} times the trace noise "
                        f"(chi2/dof = {s2:.3g}): the {spec.name} model does not follow the "
                        "trace exactly")
    at_bound = [names[i] for i in range(nq)
                if min(abs(x[i] - lo[i]), abs(hi[i] - x[i])) < 1e-6 * max(1.0, abs(x[i]))]
    if at_bound:
        warnings.append(f"refinement stopped at the bound of {', '.join(at_bound)}: the "
                        "result is not a free optimum")
    if failures:
        warnings.append("some trial materials did not rebound: " + failures[0])
    if sol.status <= 0:
        warnings.append(f"least squares did not converge: {sol.message}")
    mat = spec.material(params, setup.nu)
    pis, nuis = [], []
    for k, d in enumerate(data):
        imp = d.imp
        loc = x[offs[k]:offs[k] + d.n_local]
        sd = np.sqrt(np.maximum(np.diag(cov_all)[offs[k]:offs[k] + d.n_local], 0.0))
        V = float(loc[1])
        hs = hertz_scales(setup.R, setup.M, V, mat.Y_ref)
        pis.append({"Pi_u": imp.u_max / hs.u_el, "Pi_rest": imp.v_final / imp.V,
                    "Pi_theta_tu": hs.theta / imp.t_u, "t_u_theta": imp.t_u / hs.theta,
                    "Pi_tau_theta": params["tau"] / hs.theta,
                    "chi": (0.0 if setup.is_halfspace else
                            math.sqrt(setup.R * hs.u_el) / setup.thickness),
                    "u_el": hs.u_el, "theta": hs.theta, "a_el": hs.a_el, "Y": mat.Y_ref,
                    "V": V, "label": imp.label})
        nu_k = {"label": imp.label, "n_samples": int(d.t.size), "noise": d.sigma,
                "t_onset": d.t0 + float(loc[0]) * d.dt, "t_onset_std": float(sd[0]) * d.dt,
                "V": V, "V_std": float(sd[1]), "friction_decel": float(loc[2]),
                "friction_decel_std": float(sd[2]),
                "analysis": {"t_onset": d.t0, "V": d.V, "friction_decel": d.d}}
        if d.fit_surface:
            nu_k["surface_position"] = d.xs + float(loc[3]) * 1e-6
            nu_k["surface_position_std"] = float(sd[3]) * 1e-6
        nuis.append(nu_k)
    prior_out = []
    for p in priors:
        g = float(p.quantity(spec, q[None], setup.nu)[0])
        pull = float(p.residual(spec, q[None], setup.nu)[0])
        prior_out.append({**p.summary(), "fitted": g, "pull": pull})
        if abs(pull) > 3.0:
            warnings.append(f"the traces pull the auxiliary {p.name} by {pull:+.1f} sigma "
                            f"({_fmt(p.value)} -> {_fmt(g)} {p.unit}): they disagree with it; "
                            "check the auxiliary test, the specimen description or the model")
    cands = list(lib_id.candidates) if lib_id is not None else []
    cands = [Candidate(parameters=c.parameters, q=c.q, chi2=c.chi2,
                       status="library estimate" if c.status == "selected" else c.status,
                       reason=c.reason, pi=c.pi, residuals=c.residuals, in_range=c.in_range)
             for c in cands]
    cands.insert(0, Candidate(parameters=params, q=tuple(float(v) for v in q), chi2=chi2,
                              status="selected",
                              reason=f"full-trace least squares (chi2/dof = {s2:.3g})",
                              pi={k: pis[0][k] for k in ("Pi_tau_theta", "Pi_u", "Pi_rest",
                                                         "t_u_theta", "chi")}))
    t_end = time.perf_counter()
    refinement = {
        "start": p0, "n_simulations": n_sim[0], "nfev": int(sol.nfev),
        "njev": int(sol.njev or 0), "chi2": chi2, "dof": dof, "chi2_red": s2,
        "n_samples": int(n_res), "nuisance": nuis, "time_s": t_end - t_begin,
        "time_per_impact_s": (t_end - t_begin) / len(data), "status": sol.message,
        "solver": ("mdr" if setup.is_halfspace else "fe (where the finite size matters)"),
        "tol": tol, "tol_fit": tol_fit, "mode": "smooth" if s.smooth else "adaptive",
        "corrected": [d.corr is not None for d in data], "error_budget": budget,
        "plans": [{"solver": p.solver, "steps": p.n_steps} for p in plans.values()],
    }
    prov = {"software": "labqc", "version": __version__, "method": "refine",
            "settings": asdict(s), "setup": setup.as_dict(),
            "library": None if lib_id is None else lib_id.provenance}
    warn = list(lib_id.warnings) if lib_id is not None else []
    return Identification(
        model=spec.name, parameters=params, nu=setup.nu, confidence=conf, intervals=intervals,
        correlation=corr, condition_number=cond, chi2=chi2, dof=dof, pi=pis[0],
        pi_impacts=pis, candidates=cands, priors=prior_out, method="refine",
        features=("trace",), q=tuple(float(v) for v in q), cov_q=cov,
        warnings=tuple(warn + warnings), provenance=prov, refinement=refinement)
