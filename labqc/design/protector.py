"""Optimal characteristic time of a protector material (thesis §4.4).

For a model and shape parameter (and a half-space or a finite specimen) the design variable is
Pi_tau_theta = tau/theta. Two conflicting objectives (thesis Eqs. 4.5-4.6)

    f_u = 1 - u_el/u_ve  (penetration),      f_a = a_ve/a_el - 1  (deceleration)

are traded off by the weighted sum F = w_u f_u + w_a f_a (Eq. 4.7), the L2 and the min-max
compromises of the distances d_i = f_i - f_i* (Eqs. 4.10-4.11: no denominator, both objectives
being of unit range), and the Pareto front. A third, single objective is the dissipation:
minimal restitution Pi_rest. With an impact (R, M, V) and the reference modulus E the answers
become dimensional: tau* = Pi* theta [s], u_max, a_max, v_final.

The ideal point f* of a half-space is, by default, the infimum over the whole Pi_tau_theta
axis, including the two elastic limits (Pi -> 0: relaxed modulus, 0 for fluids; Pi -> inf:
instantaneous modulus) -- for the Maxwell model f_u* = 0 and f_a* = -1, as in the thesis.
Designs whose impactor is not ejected (the fluids at small Pi_tau_theta) are outside the
master curves and excluded from the search; the no-rebound limit is located by bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.design.curves import MasterCurves, elastic_limits, master_curves
from labqc.design.pareto import MultiObjectiveProblem, ParetoFront, check_weights, minimise
from labqc.errors import LabqcError
from labqc.library.groups import ElasticScales, check_model, chi_el, elastic_scales
from labqc.materials.registry import model_info

__all__ = [
    "CRITERIA",
    "IDEAL_RULES",
    "DesignOptimum",
    "ProtectorDesign",
    "design_protector",
    "rebound_limit",
    "min_restitution",
    "OBJECTIVE_NAMES",
]

#: The criteria of a design (JSON keys of ``optimum``).
CRITERIA = ("weighted", "l2", "minmax", "min_restitution")

#: How the ideal point f* is chosen.
IDEAL_RULES = ("auto", "limits", "domain")

OBJECTIVE_NAMES = ("f_u", "f_a")

#: Weights of the sweep shown in the plots (w_u; w_a = 1 - w_u), cf. thesis Fig. 4.12.
SWEEP_W_U = (0.0, 0.25, 0.5, 0.75, 1.0)

_LIMIT_RTOL = 1e-4  # relative accuracy of the located no-rebound limit


@dataclass(frozen=True)
class DesignOptimum:
    """The optimal design for one criterion.

    Attributes
    ----------
    criterion : str
        One of :data:`CRITERIA`.
    Pi_tau_theta : float
        Optimal tau/theta.
    Pi_u, Pi_a, Pi_rest : float
        Responses there.
    f_u, f_a : float
        Objectives (thesis Eqs. 4.5-4.6).
    d_u, d_a : float
        Distances to the ideal point (normalised as the design says).
    w_u, w_a : float
        Given weights (``weighted``) or supporting weights (the weights whose weighted sum is
        stationary at this design, thesis §4.4.2); NaN for ``min_restitution`` and on the
        boundary of the search range.
    F : float
        w_u f_u + w_a f_a with these weights.
    value : float
        The minimised merit (F, ||d||_2, max d_i or Pi_rest).
    at_bound : str or None
        "lower"/"upper" when the optimum lies on the boundary of the searched range,
        "no-rebound limit" when that lower boundary is the fluid's no-rebound limit, else None.
    tau : float or None
        Optimal characteristic time [s] (with an impact given).
    u_max, a_max, v_final : float or None
        Penetration [m], deceleration [m/s²], rebound speed [m/s] (with an impact given).
    """

    criterion: str
    Pi_tau_theta: float
    Pi_u: float
    Pi_a: float
    Pi_rest: float
    f_u: float
    f_a: float
    d_u: float
    d_a: float
    w_u: float
    w_a: float
    F: float
    value: float
    at_bound: str | None
    tau: float | None = None
    u_max: float | None = None
    a_max: float | None = None
    v_final: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict; dimensional keys only when an impact was given."""
        out = {k: getattr(self, k) for k in (
            "Pi_tau_theta", "Pi_u", "Pi_a", "Pi_rest", "f_u", "f_a", "d_u", "d_a", "w_u",
            "w_a", "F", "value", "at_bound")}
        if self.tau is not None:
            out.update({"tau": self.tau, "u_max": self.u_max, "a_max": self.a_max,
                        "v_final": self.v_final})
        return out


@dataclass(frozen=True, eq=False)
class ProtectorDesign:
    """Result of :func:`design_protector`.

    Attributes
    ----------
    model, shape : str, float or None
        Rheological model and its shape parameter.
    chi, nu, base : float, float, str
        Specimen (chi = 0: half-space).
    w_u, w_a : float
        Weights of the weighted sum.
    ideal : tuple of float
        (f_u*, f_a*); ``ideal_rule`` says how it was chosen.
    normalisation : str
        "none" (d_i = f_i - f_i*) or "relative" (d_i = (f_i - f_i*)/|f_i*|).
    domain : tuple of float
        Pi_tau_theta range searched (its lower end is ``rebound_limit`` when there is one).
    rebound_limit : float or None
        Pi_tau_theta below which the impactor is not ejected (None: rebounds everywhere).
    optimum : dict
        :class:`DesignOptimum` per criterion of :data:`CRITERIA`.
    sweep : tuple
        Weighted optima for w_u in :data:`SWEEP_W_U` (cf. thesis Table D.1, Fig. 4.12).
    curves : dict
        Arrays on the search grid: Pi_tau_theta, f_u, f_a, Pi_u, Pi_a, Pi_rest.
    pareto : ParetoFront
        Non-dominated grid designs in (f_u, f_a).
    scales : ElasticScales or None
        Hertz scales of the given impact.
    impact : dict
        R, M, V, E (reference modulus), nu, thickness as given.
    source : str
        "library" or "simulation".
    provenance : dict
        labqc version, curve provenance (library file or solver settings), search settings.
    fixed : dict
        Values of the model's fixed parameters (e.g. ``{"q": 0.5}`` for FZ; {} for most).
    """

    model: str
    shape: float | None
    chi: float
    nu: float
    base: str
    w_u: float
    w_a: float
    ideal: tuple[float, float]
    ideal_rule: str
    normalisation: str
    domain: tuple[float, float]
    rebound_limit: float | None
    optimum: dict[str, DesignOptimum]
    sweep: tuple[DesignOptimum, ...]
    curves: dict[str, np.ndarray]
    pareto: ParetoFront
    scales: ElasticScales | None
    impact: dict[str, Any]
    source: str
    provenance: dict[str, Any] = field(default_factory=dict)
    fixed: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The design as a JSON-able dict (CONTRACT.md: ``optimum`` per criterion)."""
        info = model_info(self.model)
        out: dict[str, Any] = {
            "model": self.model,
            "shape": self.shape,
            "shape_key": info.shape,
            "scaling_modulus": info.modulus_doc,
            "specimen": {"chi": self.chi, "nu": self.nu,
                         "base": None if self.chi == 0 else self.base,
                         "halfspace": self.chi == 0},
            "weights": {"w_u": self.w_u, "w_a": self.w_a},
            "objectives": {"f_u": "1 - u_el/u_ve = 1 - 1/Pi_u",
                           "f_a": "a_ve/a_el - 1 = Pi_a - 1"},
            "ideal": {"f_u": self.ideal[0], "f_a": self.ideal[1], "rule": self.ideal_rule},
            "normalisation": self.normalisation,
            "domain": {"Pi_tau_theta": list(self.domain), "rebound_limit": self.rebound_limit},
            "optimum": {c: self.optimum[c].to_dict() for c in CRITERIA},
            "sweep": [{"w_u": s.w_u, "Pi_tau_theta": s.Pi_tau_theta, "f_u": s.f_u,
                       "f_a": s.f_a, "F": s.F} for s in self.sweep],
            "source": self.source,
            "provenance": dict(self.provenance),
        }
        if self.scales is not None:
            sc = self.scales
            out["impact"] = {**self.impact, "u_el": sc.u_el, "a_el": sc.a_el,
                             "theta": sc.theta, "Y": sc.Y}
        if self.fixed:
            out["fixed"] = dict(self.fixed)
        return out


# ---------------------------------------------------------------------------------------------
def rebound_limit(curves: MasterCurves, lo: float, hi: float, *, per_decade: int = 24,
                  rtol: float = _LIMIT_RTOL) -> float | None:
    """The no-rebound limit of ``curves`` in [lo, hi]: Pi_tau_theta below which the impactor
    is not ejected.

    The grid (``per_decade`` log-spaced nodes) is probed from ``hi`` downward
    (:meth:`~labqc.design.curves.MasterCurves.rebounds`); at the first node without rebound
    the limit is bracketed and located by bisection in log Pi_tau_theta to ``rtol``. Smaller
    Pi_tau_theta are taken to be fluid as well (relaxing faster can only make a fluid flow
    more), so they are not probed.

    Returns
    -------
    float or None
        The smallest Pi_tau_theta found with a rebound (None: rebound at every node).

    Raises
    ------
    LabqcError
        If the impactor is not ejected even at ``hi``.
    """
    n = max(2, int(round(per_decade * math.log10(hi / lo))) + 1)
    grid = np.logspace(math.log10(hi), math.log10(lo), n)
    for k, x in enumerate(grid):
        if curves.rebounds(float(x)):
            continue
        if k == 0:
            raise LabqcError(f"{curves.describe()}: the impactor is not ejected anywhere in "
                             f"Pi_tau_theta <= {hi:g} (no rebound); no design to optimise")
        a, b = math.log10(x), math.log10(grid[k - 1])  # a: no rebound, b: rebound
        while b - a > math.log10(1.0 + rtol):
            m = 0.5 * (a + b)
            if curves.rebounds(10.0**m):
                b = m
            else:
                a = m
        return float(10.0**b)
    return None


def _search_floor(curves: MasterCurves, limit: float, hi: float) -> float:
    """Lowest Pi_tau_theta of the search above a no-rebound limit, with a finite response."""
    x = limit * (1.0 + curves.limit_margin)
    for _ in range(20):
        if x >= hi:
            break
        if np.isfinite(curves.responses(np.array([x]))["Pi_u"][0]):
            return x
        x *= 1.01
    raise LabqcError(f"{curves.describe()}: no rebound just above the located no-rebound "
                     f"limit Pi_tau_theta = {limit:g}; the curves are inconsistent there")


def min_restitution(curves: MasterCurves, lo: float, hi: float, *, per_decade: int = 24,
                    xtol: float = 1e-7) -> tuple[float, float, str | None]:
    """Pi_tau_theta in [lo, hi] of minimal restitution Pi_rest (maximal dissipation).

    Global grid (``per_decade``), then bounded Brent on the bracketing grid interval. For an
    interpolated provider (the library) a monotone (shape-preserving) interpolant has zero
    slope at the tabulated node of the discrete minimum, so its minimum sits on that node;
    the location is then refined by the vertex of the parabola (in log Pi_tau_theta) through
    that node and its two neighbours.

    Returns
    -------
    (Pi_tau_theta, Pi_rest, at_bound) with at_bound "lower"/"upper"/None.
    """
    n = max(3, int(round(per_decade * math.log10(hi / lo))) + 1)

    def rest(X):
        return curves.responses(X)["Pi_rest"]

    x, v = minimise(rest, (lo, hi), log=True, grid=n, xtol=xtol)
    x, v = float(x[0]), float(v)
    nodes = curves.nodes
    if nodes is not None and nodes.size >= 3:
        k = int(np.argmin(np.abs(np.log(nodes / x))))
        if 0 < k < nodes.size - 1 and lo <= nodes[k - 1] and nodes[k + 1] <= hi:
            c = np.log10(nodes[k - 1:k + 2])
            y = rest(nodes[k - 1:k + 2])
            if np.all(np.isfinite(y)) and y[1] <= min(y[0], y[2]):
                A = np.vander(c, 3)
                a2, a1, _ = np.linalg.solve(A, y)
                if a2 > 0:
                    cv = float(np.clip(-a1 / (2.0 * a2), c[0], c[2]))
                    x = 10.0**cv
                    v = float(rest(np.array([x]))[0])
    c, span = math.log10(x), math.log10(hi / lo)
    at = "lower" if c - math.log10(lo) <= 1e3 * xtol * span else (
        "upper" if math.log10(hi) - c <= 1e3 * xtol * span else None)
    return x, v, at


def _check_impact(R, M, V, E) -> bool:
    given = {k: v for k, v in (("R", R), ("M", M), ("V", V), ("E", E)) if v is not None}
    if not given:
        return False
    if len(given) < 4:
        missing = [k for k in ("R", "M", "V", "E") if k not in given]
        raise LabqcError(f"a dimensional design needs all of R [m], M [kg], V [m/s] and E "
                         f"[Pa]; missing {', '.join(missing)} (or give none for the "
                         f"dimensionless answer)")
    return True


def _ideal_point(rule: str, curves: MasterCurves, problem_domain_ideal: np.ndarray):
    if rule == "domain":
        return problem_domain_ideal
    lim = elastic_limits(curves.model, curves.shape, curves.fixed)
    at_limits = np.array([min(lim.zero["f_u"], lim.inf["f_u"]),
                          min(lim.zero["f_a"], lim.inf["f_a"])])
    return np.minimum(at_limits, problem_domain_ideal)


def design_protector(model: str, shape=None, *, w_u: float = 0.5, w_a: float | None = None,
                     R: float | None = None, M: float | None = None, V: float | None = None,
                     E: float | None = None, nu: float = 0.0, thickness: float | None = None,
                     chi: float | None = None, base: str = "bonded", source: str = "auto",
                     library=None, pi_range: tuple[float, float] | None = None,
                     ideal: str | tuple[float, float] = "auto", normalisation: str = "none",
                     per_decade: int | None = None, tol: float = 1e-4,
                     fixed=None, time_limit: float | None = None,
                     progress=None) -> ProtectorDesign:
    """Optimal Pi_tau_theta (and tau) of a protector material, per criterion.

    Parameters
    ----------
    model : str
        Rheological model with master curves (MX, SLS, PL, SRKV, LOG, ...: the registry's).
    shape : float, optional
        The model's shape parameter: alpha (SLS), beta (PL), gamma (SRKV), lam (LOG); none
        for MX.
    w_u, w_a : float
        Weights of penetration and deceleration, in [0, 1] with w_u + w_a = 1 (w_a defaults
        to 1 - w_u).
    R, M, V, E : float, optional
        Impact and stiffness for the dimensional answer: impactor radius [m], mass [kg],
        velocity [m/s] and the model's reference modulus [Pa] (E for MX, E0 for SLS/PL/LOG,
        E_inf for SRKV). All four or none.
    nu : float
        Poisson ratio (enters Y = E/(1-nu²) and, for a finite specimen, the curves).
    thickness : float, optional
        Specimen thickness H [m] (needs R, M, V, E: chi = sqrt(R*u_el)/H); inf or None for a
        half-space.
    chi : float, optional
        The finite-specimen group sqrt(R*u_el)/H directly (instead of ``thickness``).
    base : {"bonded", "frictionless"}
        Base condition of a finite specimen.
    source : {"auto", "library", "simulate"}
        Where the master curves come from (see :func:`labqc.design.curves.master_curves`).
    library : MasterCurveLibrary or path, optional
        Library to use (default: the bundled one).
    pi_range : (float, float), optional
        Pi_tau_theta range to search (default: the curves' range, 1e-3 .. 1e3).
    ideal : {"auto", "limits", "domain"} or (f_u*, f_a*)
        Ideal point: ``limits`` = the infimum including the elastic limits Pi -> 0 and
        Pi -> inf (thesis §4.4.2; default for a half-space), ``domain`` = the minima over the
        searched range (default for a finite specimen, whose elastic limits are not Hertz's),
        or explicit demand levels.
    normalisation : {"none", "relative"}
        d_i = f_i - f_i* (thesis Eqs. 4.10-4.11) or (f_i - f_i*)/|f_i*| (Eq. D.4).
    per_decade : int, optional
        Grid density of the global search (default 24; 8 for finite-specimen simulation).
    tol : float
        Solver tolerance when the curves are simulated.
    time_limit : float, optional
        With simulated curves: no simulation starts after this many seconds [s]; the design
        then stops with a LabqcError naming the limit (default: none).
    progress : callable, optional
        With simulated curves: ``progress(n_done, Pi_tau_theta, elapsed_s)`` after each
        simulation.
    fixed : dict, optional
        Values of the model's fixed parameters, which the curves need (e.g. ``{"q": 0.5}``
        for FZ); refused for models without.

    Returns
    -------
    ProtectorDesign

    Raises
    ------
    LabqcError
        Weights outside [0, 1] or not summing to 1, a shape parameter that the model does not
        have or lacks, incomplete impact data, curves that are unavailable, or a range where
        the impactor is never ejected.
    """
    model = check_model(model)
    try:
        w_u = float(w_u)
        w_a = 1.0 - w_u if w_a is None else float(w_a)
    except (TypeError, ValueError):
        raise LabqcError(f"weights must be numbers, got w_u={w_u!r}, w_a={w_a!r}") from None
    if not (0.0 <= w_u <= 1.0) or not (0.0 <= w_a <= 1.0):
        raise LabqcError(f"weights must lie in [0, 1] with w_u + w_a = 1; got w_u = {w_u:g}, "
                         f"w_a = {w_a:g}")
    weights = check_weights([w_u, w_a], 2, ("w_u", "w_a"))
    dimensional = _check_impact(R, M, V, E)
    scales = elastic_scales(R, M, V, E_ref=E, nu=nu) if dimensional else None
    if thickness is not None and chi is not None:
        raise LabqcError("give either the specimen thickness or chi, not both")
    if thickness is not None and not math.isinf(float(thickness)):
        if scales is None:
            raise LabqcError("a finite thickness needs R, M, V and E to form chi = "
                             "sqrt(R*u_el)/H; or give chi directly")
        chi_v = chi_el(R, scales.u_el, float(thickness))
    else:
        chi_v = 0.0 if chi is None else float(chi)
    if normalisation not in ("none", "relative"):
        raise LabqcError(f"normalisation must be none or relative, got {normalisation!r}")
    f_star = None
    if isinstance(ideal, str):
        if ideal not in IDEAL_RULES:
            raise LabqcError(f"ideal must be one of {', '.join(IDEAL_RULES)} or two numbers, "
                             f"got {ideal!r}")
        rule = ("limits" if chi_v == 0.0 else "domain") if ideal == "auto" else ideal
        if rule == "limits" and chi_v != 0.0:
            raise LabqcError("ideal 'limits' uses the Hertz limits of a half-space; a finite "
                             "specimen needs ideal 'domain' or explicit values")
    else:
        rule = "given"
        try:
            f_star = np.array([float(v) for v in ideal])
        except (TypeError, ValueError):
            raise LabqcError(f"ideal must be a rule name or two numbers, got {ideal!r}") from None
        if f_star.size != 2 or not np.all(np.isfinite(f_star)):
            raise LabqcError(f"ideal must be two finite numbers (f_u*, f_a*), got {ideal!r}")

    curves = master_curves(model, shape, chi=chi_v, nu=nu, base=base, source=source,
                           library=library, tol=tol, fixed=fixed)
    if hasattr(curves, "set_budget"):  # simulated curves: bounded, with progress
        curves.set_budget(time_limit, progress)
    lo, hi = curves.domain
    if pi_range is not None:
        try:
            a, b = (float(v) for v in pi_range)
        except (TypeError, ValueError):
            raise LabqcError(f"pi_range must be two numbers (lo, hi), got {pi_range!r}") from None
        if not (math.isfinite(a) and math.isfinite(b) and 0 < a < b):
            raise LabqcError(f"pi_range must satisfy 0 < lo < hi, got ({a:g}, {b:g})")
        if a < lo * (1 - 1e-9) or b > hi * (1 + 1e-9):
            raise LabqcError(f"pi_range ({a:g}, {b:g}) leaves the curves' range "
                             f"[{lo:g}, {hi:g}] ({curves.source})")
        lo, hi = max(a, lo), min(b, hi)
    if per_decade is None:
        per_decade = 8 if (curves.source == "simulation" and not curves.is_halfspace) else 24
    per_decade = int(per_decade)
    if per_decade < 2:
        raise LabqcError(f"per_decade must be >= 2, got {per_decade}")

    limit = rebound_limit(curves, lo, hi, per_decade=per_decade)
    lo_search = lo if limit is None else _search_floor(curves, limit, hi)
    if hi / lo_search <= 1.0 + 1e-6:
        raise LabqcError(f"{curves.describe()}: the impactor is ejected only at "
                         f"Pi_tau_theta >= {lo_search:g}, too close to the upper end {hi:g}")
    n_grid = max(5, int(round(per_decade * math.log10(hi / lo_search))) + 1)

    problem_kw = dict(log=True, names=OBJECTIVE_NAMES, normalisation=normalisation,
                      grid=n_grid, xtol=1e-7, fd_step=2e-4)
    fun = curves.objectives
    if rule != "given":
        base_problem = MultiObjectiveProblem(fun, (lo_search, hi), **problem_kw)
        f_star = _ideal_point(rule, curves, base_problem.ideal)
    problem = MultiObjectiveProblem(fun, (lo_search, hi), ideal=f_star, **problem_kw)

    def pack(criterion, x, w, F, value, at) -> DesignOptimum:
        r = curves.responses(np.array([x]))
        pu, pa, pr = (float(r[k][0]) for k in ("Pi_u", "Pi_a", "Pi_rest"))
        f = problem.evaluate(np.array([x]))[0]
        try:
            d = (f - problem.ideal) / problem.scales
        except LabqcError:
            d = np.full(2, math.nan)
        extra: dict[str, Any] = {}
        if scales is not None:
            extra = {"tau": x * scales.theta, "u_max": pu * scales.u_el,
                     "a_max": pa * scales.a_el, "v_final": pr * scales.V}
        if limit is not None and at == "lower":
            at = "no-rebound limit"
        return DesignOptimum(criterion=criterion, Pi_tau_theta=float(x), Pi_u=pu, Pi_a=pa,
                             Pi_rest=pr, f_u=float(f[0]), f_a=float(f[1]), d_u=float(d[0]),
                             d_a=float(d[1]), w_u=float(w[0]), w_a=float(w[1]), F=float(F),
                             value=float(value), at_bound=at, **extra)

    def from_solution(sol) -> DesignOptimum:
        return pack(sol.criterion, sol.x1, sol.weights, sol.F, sol.value, sol.at_bound[0])

    optimum = {"weighted": from_solution(problem.weighted_optimum(weights)),
               "l2": from_solution(problem.l2_compromise()),
               "minmax": from_solution(problem.minmax_compromise())}
    x_r, v_r, at_r = min_restitution(curves, lo_search, hi, per_decade=per_decade)
    optimum["min_restitution"] = pack("min_restitution", x_r, (math.nan, math.nan), math.nan,
                                      v_r, at_r)
    sweep = tuple(from_solution(s) for s in problem.weight_sweep(list(SWEEP_W_U)))

    grid_x = problem.grid_x
    r = curves.responses(grid_x)
    gf = problem.grid_f
    curve_arrays = {"Pi_tau_theta": grid_x, "f_u": gf[:, 0], "f_a": gf[:, 1],
                    "Pi_u": r["Pi_u"], "Pi_a": r["Pi_a"], "Pi_rest": r["Pi_rest"]}
    impact: dict[str, Any] = {}
    if dimensional:
        impact = {"R": float(R), "M": float(M), "V": float(V), "E": float(E),
                  "modulus": model_info(model).modulus, "nu": float(nu),
                  "thickness": math.inf if thickness is None else float(thickness)}
    prov = {"labqc": __version__, "source": curves.source, "curves": curves.provenance,
            "search": {"Pi_tau_theta": [lo_search, hi], "grid_nodes": n_grid,
                       "per_decade": per_decade, "local": "bounded Brent in log10 Pi_tau_theta",
                       "rebound_limit_rtol": _LIMIT_RTOL}}
    return ProtectorDesign(
        model=model, shape=curves.shape, chi=chi_v, nu=float(nu), base=base, w_u=w_u,
        w_a=w_a, ideal=(float(problem.ideal[0]), float(problem.ideal[1])), ideal_rule=rule,
        normalisation=normalisation, domain=(lo_search, hi), rebound_limit=limit,
        optimum=optimum, sweep=sweep, curves=curve_arrays, pareto=problem.pareto_front(),
        scales=scales, impact=impact, source=curves.source, provenance=prov,
        fixed=dict(curves.fixed))

