"""Exact half-space impact of a rigid paraboloid or sphere on a viscoelastic body (MDR).

With constant Poisson ratio the method of dimensionality reduction maps the 3-D problem
exactly onto independent 1-D viscoelastic elements with the equivalent profile g(x)
(paraboloid: x²/R; sphere: (x/2)·ln((R+x)/(R−x))); see ``docs/solver.md``.
The numerics live in :mod:`labqc.solvers._mdr_kernels`; this module validates, estimates
the scales, chooses the discretisation from ``tol``, grows arrays on demand and
post-processes the record (sub-step peak and separation).
"""

from __future__ import annotations

import math
import time

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, NoReboundError, SimulationError
from labqc.materials.registry import model_info
from labqc.solvers import _mdr_kernels as K
from labqc.solvers.hertz import hertz_scales
from labqc.solvers.types import Impactor, ImpactResult, Specimen

__all__ = ["simulate_halfspace", "METHODS", "estimate_scales", "settings_for_tol"]

METHODS = ("prony", "convolution")

# Discretisation constants, calibrated on the elastic impact (tests/test_mdr.py checks the
# outcome): the global error of the Newmark integration grows like eps_local^0.6
# (≈ 0.25·eps_local^0.6 for u, a, t_contact), the force quadrature's like 0.16/N_a² with
# N_a nodes across the contact radius. Each is given about 0.3·tol.
_EPS_EXPONENT = 5.0 / 3.0  # eps_local = (0.4·tol)^(5/3): viscoelastic cases need 3x the margin
_C_NA = 1.5  # N_a = _C_NA / sqrt(tol); viscoelastic edges (LOG) need twice the elastic 0.75
_MAX_RECORDS = 4_000_000


def estimate_scales(material, hs) -> tuple[float, float]:
    """Rough contact duration [s] and maximum penetration [m] of a viscoelastic impact.

    Self-consistent Hertz estimate: the effective modulus at the half contact time t* is
    1/J(t*), so t* = θ·(E_ref·J(t*))^0.4 and u ≈ u_el·(E_ref·J(t*))^0.4.
    """
    t_half = hs.theta
    s = 1.0
    for _ in range(30):
        s = float(material.E_ref * material.J(np.array([t_half]))[0]) ** 0.4
        new = hs.theta * s
        if abs(new - t_half) <= 1e-3 * t_half:
            t_half = new
            break
        t_half = new
    return 2.0 * t_half, hs.u_el * s


def settings_for_tol(tol: float) -> dict[str, float]:
    """Discretisation parameters chosen from the requested relative tolerance."""
    return {
        "eps_local": (0.4 * tol) ** _EPS_EXPONENT,
        "nodes_per_radius": max(8, math.ceil(_C_NA / math.sqrt(tol))),
        "dt0_over_theta": 0.05 * math.sqrt(tol),
        "prony_rtol": max(min(0.1 * tol, 1e-4), 1e-8),
    }


def _profile(x: np.ndarray, R: float, shape: str) -> np.ndarray:
    if shape == "paraboloid":
        return x * x / R
    g = np.full(x.shape, 1e300)
    inside = x < R * (1.0 - 1e-12)
    xi = x[inside]
    g[inside] = 0.5 * xi * (np.log1p(xi / R) - np.log1p(-xi / R))
    return g


def _kernel_id(kernel: str) -> int:
    """The numba kernel constant ``JM_<kernel>`` of a registry kernel id (``ModelInfo.kernel``)."""
    jm = getattr(K, f"JM_{kernel}", None)
    if not isinstance(jm, int):
        raise SimulationError(f"the half-space solver has no closed-form creep kernel "
                              f"{kernel!r} (a model declares a kernel the solver lacks)")
    return jm


def _conv_model(material):
    """(model id, parameters, Ji, lam) of the closed-form ∫J used by the convolution path.

    The kernel is the model's registry declaration (``ModelInfo.kernel``), with parameters
    (modulus, [shape], tau); a model without a kernel uses its Dirichlet series when that is
    exact (Elastic, Prony), and cannot be simulated by convolution otherwise.
    """
    name = material.name
    p = material.params
    empty = np.zeros(0)
    info = model_info(name)
    if info.kernel is not None:
        names = [n for n in (info.modulus, info.shape, "tau") if n is not None]
        return _kernel_id(info.kernel), np.array([p[n] for n in names], float), empty, empty
    ser = None if material._exact_dirichlet() is None else material.dirichlet(
        1e-12, 1e12, rtol=1e-10)
    if ser is None or not ser.exact:
        raise LabqcError(f"model {name} has no closed-form creep integral for "
                         "method='convolution'; simulate it with method='prony' (its "
                         "Dirichlet series, the default fast path)")
    return (K.JM_SERIES, np.array([ser.J0, ser.inv_eta]), np.asarray(ser.J_i, float),
            np.asarray(ser.lam_i, float))


class _Arrays:
    """Resizable state of one run (per node, per record)."""

    def __init__(self, n_nodes, n_terms, cap, mode):
        self.mode = mode
        self.q = np.zeros(n_nodes)
        self.zeta = np.zeros(n_nodes)
        self.phi = np.zeros((n_nodes, n_terms if mode == K.MODE_PRONY else 0))
        conv = mode == K.MODE_CONV
        self.dhist = np.zeros((cap if conv else 0, n_nodes if conv else 0))
        self.wbuf = np.zeros(cap if conv else 0)
        self.rec = {k: np.zeros(cap) for k in ("t", "u", "v", "a", "F", "c")}

    def grow_nodes(self, n_new):
        n_old = self.q.size
        add = n_new - n_old
        self.q = np.concatenate([self.q, np.zeros(add)])
        self.zeta = np.concatenate([self.zeta, np.zeros(add)])
        self.phi = np.concatenate([self.phi, np.zeros((add, self.phi.shape[1]))])
        if self.mode == K.MODE_CONV:
            self.dhist = np.concatenate(
                [self.dhist, np.zeros((self.dhist.shape[0], add))], axis=1)

    def grow_records(self, cap_new):
        for k, arr in self.rec.items():
            new = np.zeros(cap_new)
            new[: arr.size] = arr
            self.rec[k] = new
        if self.mode == K.MODE_CONV:
            d = np.zeros((cap_new, self.dhist.shape[1]))
            d[: self.dhist.shape[0]] = self.dhist
            self.dhist = d
            self.wbuf = np.zeros(cap_new)


def simulate_halfspace(material, impactor: Impactor, tol: float = 1e-3, method: str = "prony",
                       max_time: float | None = None, _dx: float | None = None) -> ImpactResult:
    """Impact on a viscoelastic half-space by the method of dimensionality reduction.

    Parameters
    ----------
    material : labqc.materials.Material
    impactor : Impactor
    tol : float
        Requested relative accuracy of u_max, a_max, v_final and t_contact (1e-6..1e-1).
    method : {"prony", "convolution"}
        Hereditary integral by a Dirichlet series of J with exponential integrators (fast,
        O(n·K)) or by the exact piecewise-linear convolution with closed-form ∫J
        (reference, O(n²)).
    max_time : float, optional
        Give up (SimulationError) if the impactor has not separated after this time [s];
        default 100× the estimated contact duration.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if not (1e-7 <= tol <= 0.1):
        raise ValueError(f"tol must lie in [1e-7, 0.1], got {tol!r}")
    t_start = time.perf_counter()
    R, M, V, fric = impactor.R, impactor.M, impactor.V, impactor.friction
    nu = material.nu
    hs = hertz_scales(R, M, V, material.Y_ref)
    T_est, u_est = estimate_scales(material, hs)
    cfg = settings_for_tol(tol)
    a_est = math.sqrt(R * u_est)
    if impactor.shape == "sphere":
        a_est = min(a_est, 0.9 * R)
    dx = _dx if _dx is not None else a_est / cfg["nodes_per_radius"]
    dt0 = cfg["dt0_over_theta"] * min(hs.theta, T_est)
    t_limit = max_time if max_time is not None else 100.0 * T_est
    mode = K.MODE_PRONY if method == "prony" else K.MODE_CONV

    t_fit = 10.0 * T_est
    while True:  # restarts only when the Dirichlet window must be widened
        if mode == K.MODE_PRONY:
            ser = material.dirichlet(dt0 / 10.0, t_fit, rtol=cfg["prony_rtol"])
            J0, Ji, lam, inv_eta = (float(ser.J0), np.ascontiguousarray(ser.J_i, float),
                                    np.ascontiguousarray(ser.lam_i, float), float(ser.inv_eta))
            jm, jpar = K.JM_SERIES, np.zeros(2)
            fit_info = {"prony_terms": int(Ji.size), "prony_max_rel_error": ser.max_rel_error,
                        "prony_window": (ser.t_min, ser.t_max), "prony_exact": bool(ser.exact)}
        else:
            jm, jpar, Ji, lam = _conv_model(material)
            J0, inv_eta = 0.0, 0.0
            fit_info = {}
        n_nodes = int(1.6 * a_est / dx) + 4
        cap = 1024
        arr = _Arrays(n_nodes, Ji.size, cap, mode)
        x = dx * np.arange(n_nodes)
        g = _profile(x, R, impactor.shape)
        z = g.copy()
        st = np.zeros(K.N_STATE)
        st[K.S_V] = V
        st[K.S_UDD] = -fric / M
        st[K.S_DT] = dt0
        st[K.S_NREC] = 1
        st[K.S_NTOUCH] = 1
        st[K.S_EPS] = cfg["eps_local"]
        st[K.S_USCALE] = hs.u_el
        st[K.S_DTMIN] = dt0 * 1e-8
        st[K.S_DTMAX] = T_est / 10.0
        st[K.S_TLIMIT] = t_limit
        st[K.S_TFIT] = t_fit
        st[K.S_VREST] = 1e-9 * V
        st[K.S_FREST] = 1e-9 * hs.F_el
        st[K.S_DTSEP] = 0.02 * tol * min(hs.theta, T_est)
        arr.rec["v"][0] = V
        arr.rec["a"][0] = fric / M
        while True:
            n_edge = n_nodes + 10
            if impactor.shape == "sphere":  # first node at 0.95 R or beyond, but inside R
                n_edge = int(np.searchsorted(x, 0.95 * R))
                if n_edge < n_nodes and x[n_edge] >= R * (1.0 - 1e-12):
                    n_edge -= 1
            st[K.S_NEDGE] = n_edge
            r = arr.rec
            status = K._run(mode, g, z, arr.q, arr.phi, arr.zeta, arr.dhist, J0, Ji, lam,
                            inv_eta, jm, jpar, 1.0 - nu * nu, M, fric, dx, r["t"], r["u"],
                            r["v"], r["a"], r["F"], r["c"], st, arr.wbuf)
            if status == K.ST_SEPARATED:
                break
            if status == K.ST_GRID_FULL:
                n_new = int(n_nodes * 1.5) + 4
                arr.grow_nodes(n_new)
                x = dx * np.arange(n_new)
                g_new = _profile(x, R, impactor.shape)
                z = np.concatenate([z, g_new[n_nodes:]])
                g, n_nodes = g_new, n_new
            elif status == K.ST_OUTPUT_FULL:
                if cap >= _MAX_RECORDS:
                    raise NoReboundError(
                        f"no rebound: no separation after {cap} time steps "
                        f"(t = {st[K.S_T]:.3g} s); the material does not rebound in a "
                        "reasonable time")
                cap *= 2
                arr.grow_records(cap)
            elif status == K.ST_FIT_WINDOW:
                break
            elif status == K.ST_TIME_LIMIT:
                raise NoReboundError(
                    f"no rebound within {t_limit:.3g} s (the estimated contact time is "
                    f"{T_est:.3g} s): the impactor is still in contact at u = "
                    f"{st[K.S_U]:.3g} m; the material creeps without rebounding")
            elif status == K.ST_STUCK:
                why = (f"the rail friction ({fric:.3g} N) exceeds the contact force there"
                       if fric > 0 else "the material flows like a viscous fluid at this time "
                       "scale and does not push it back")
                raise NoReboundError(
                    f"no rebound: the impactor comes to rest in the specimen at "
                    f"t = {st[K.S_T]:.4g} s, u = {st[K.S_U]:.4g} m ({st[K.S_U] / hs.u_el:.3g} "
                    f"u_el), because {why}")
            elif status == K.ST_EDGE:
                raise SimulationError(
                    "the contact radius reaches the edge of the hemispherical impactor "
                    f"(R = {R} m): the penetration is too large for the sphere profile (--profile "
                    "sphere; Python: shape='sphere')")
            else:
                raise SimulationError(
                    f"time step fell below {st[K.S_DTMIN]:.3g} s at t = {st[K.S_T]:.4g} s; "
                    "the problem is numerically unresolvable with these parameters")
        if status == K.ST_SEPARATED:
            break
        t_fit *= 10.0

    n = int(st[K.S_NREC])
    rec = {k: v[:n].copy() for k, v in arr.rec.items()}
    c_max = float(rec["c"].max())
    if _dx is None and c_max / dx < 0.6 * cfg["nodes_per_radius"]:
        # the contact stayed much smaller than estimated: redo on a grid fit to it
        return simulate_halfspace(material, impactor, tol, method, max_time,
                                  _dx=c_max / cfg["nodes_per_radius"])
    elapsed = time.perf_counter() - t_start
    settings = {
        "method": method,
        "tol": tol,
        "n_steps": n - 1,
        "n_rejected": int(st[K.S_NREJ]),
        "newton_iterations": int(st[K.S_NNEWTON]),
        "n_nodes": int(n_nodes),
        "dx": dx,
        "nodes_in_contact_max": c_max / dx,
        "dt0": dt0,
        "eps_local": cfg["eps_local"],
        "wall_time_s": elapsed,
        **fit_info,
    }
    return _finish(rec, material, impactor, hs, settings)


def _hermite_peak(t0, t1, u0, u1, v0, v1):
    """Maximum of the cubic Hermite interpolant on [t0, t1] where v changes sign."""
    h = t1 - t0
    # u(s) = h00 u0 + h10 h v0 + h01 u1 + h11 h v1, s in [0, 1]; u'(s)/h is quadratic
    a = 6 * u0 + 3 * h * v0 - 6 * u1 + 3 * h * v1
    b = -6 * u0 - 4 * h * v0 + 6 * u1 - 2 * h * v1
    c = h * v0
    # solve a s² + b s + c = 0 for s in [0, 1] (stable form of the quadratic formula)
    roots = []
    if a == 0.0:
        if b != 0.0:
            roots = [-c / b]
    else:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            qq = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            roots = [qq / a] + ([c / qq] if qq != 0.0 else [])
    roots = [r for r in roots if -1e-9 <= r <= 1.0 + 1e-9]
    s = min(max(min(roots), 0.0), 1.0) if roots else (0.0 if u0 >= u1 else 1.0)
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return t0 + s * h, h00 * u0 + h10 * h * v0 + h01 * u1 + h11 * h * v1


def _parabola_peak(t, y, i):
    """Vertex of the parabola through samples i-1, i, i+1 (non-uniform spacing)."""
    if i <= 0 or i >= t.size - 1:
        return float(t[i]), float(y[i])
    x0, x1, x2 = t[i - 1], t[i], t[i + 1]
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    d1 = (y1 - y0) / (x1 - x0)
    d2 = (y2 - y1) / (x2 - x1)
    c2 = (d2 - d1) / (x2 - x0)
    if c2 >= 0:
        return float(x1), float(y1)
    c1 = d1 - c2 * (x0 + x1)
    tp = -c1 / (2 * c2)
    if not (x0 <= tp <= x2):
        return float(x1), float(y1)
    yp = y0 + d1 * (tp - x0) + c2 * (tp - x0) * (tp - x1)
    return float(tp), float(max(yp, y1))


def _finish(rec, material, impactor, hs, settings, separation=None) -> ImpactResult:
    """Post-process a record whose last entry is the first step after separation.

    ``separation = (t_s, u_s, v_s)`` gives the separation (smooth mode: root of the signed
    contact depth); otherwise it is extrapolated from the end behaviour F ~ (t_s - t)^1.5.
    """
    t, u, v, a, F, c = (rec[k] for k in ("t", "u", "v", "a", "F", "c"))
    M, fric, V = impactor.M, impactor.friction, impactor.V
    fs = -fric  # rebounding: friction pushes toward the specimen
    n = t.size
    if separation is not None:
        ts, u_s, v_s = separation
    else:
        # --- separation to sub-step accuracy: near the end F ~ (t_s - t)^1.5 --------------
        if n >= 3 and F[-2] > 0 and F[-3] > F[-2]:
            p0, p1 = F[-3] ** (2 / 3), F[-2] ** (2 / 3)
            ts = t[-2] + (t[-2] - t[-3]) * p1 / (p0 - p1)
            ts = float(np.clip(ts, t[-2], t[-1]))
        else:
            ts = float(t[-1])
        hs_ = ts - t[-2]
        Fn, vn, un = F[-2], v[-2], u[-2]
        v_s = vn - (Fn * hs_ / 2.5 + fs * hs_) / M
        u_s = un + vn * hs_ - Fn * hs_**2 / (3.5 * M) - fs * hs_**2 / (2 * M)
    t[-1], u[-1], v[-1], a[-1], F[-1], c[-1] = ts, u_s, v_s, fs / M, 0.0, 0.0
    v_final = -v_s
    t_contact = ts
    # --- short free flight after separation -------------------------------------------------
    tf = ts + np.linspace(0, 0.05 * ts, 11)[1:]
    vf = v_s + (fric / M) * (tf - ts)
    uf = u_s + v_s * (tf - ts) + 0.5 * (fric / M) * (tf - ts) ** 2
    t = np.concatenate([t, tf])
    u = np.concatenate([u, uf])
    v = np.concatenate([v, vf])
    a = np.concatenate([a, np.full(tf.size, -fric / M)])
    F = np.concatenate([F, np.zeros(tf.size)])
    c = np.concatenate([c, np.zeros(tf.size)])
    # --- maximum penetration: first sign change of v ---------------------------------------
    k = int(np.argmax(v[1:n] <= 0.0)) + 1
    t_u, u_max = _hermite_peak(t[k - 1], t[k], u[k - 1], u[k], v[k - 1], v[k])
    # --- maximum force and deceleration ------------------------------------------------------
    i = int(np.argmax(F[:n]))
    t_F, F_max = _parabola_peak(t[:n], F[:n], i)
    sign = 1.0 if t_F <= t_u else -1.0
    a_max, t_a = (F_max + sign * fric) / M, t_F
    if fric > 0:
        # just before the turning point the friction still adds to the force
        i_u = max(k - 1, 0)
        a_turn = (F[i_u] + fric) / M
        if a_turn > a_max:
            a_max, t_a = a_turn, float(t[i_u])
    tau = getattr(material, "tau", None)
    pi = {
        "Pi_u": u_max / hs.u_el,
        "Pi_rest": v_final / V,
        "Pi_a": a_max / hs.a_el,
        "Pi_tau_theta": tau / hs.theta if tau else None,
        "Pi_tau_tu": tau / t_u if tau else None,
        "Pi_tau_ta": tau / t_a if tau and t_a > 0 else None,
        "Pi_theta_tu": hs.theta / t_u,
        "t_u_theta": t_u / hs.theta,
        "t_a_theta": t_a / hs.theta,
        "t_contact_theta": t_contact / hs.theta,
    }
    validity = []
    if u_max >= impactor.R:
        validity.append(f"u_max/R = {u_max / impactor.R:.3g} >= 1: the hemispherical impactor "
                        "would be buried; the result is not physical")
    elif u_max / impactor.R > 0.2:
        validity.append(f"u_max/R = {u_max / impactor.R:.3g} > 0.2: large penetration, "
                        "outside small-strain linear viscoelasticity")
    if u_max / impactor.R > 0.1 and impactor.shape == "paraboloid":
        validity.append(f"u_max/R = {u_max / impactor.R:.3g} > 0.1: the paraboloid (Hertz) "
                        "profile departs from the sphere; use the sphere profile (--profile sphere; "
                        "Python: Impactor(shape='sphere'))")
    if fric > 0.1 * M * a_max:
        validity.append(f"rail friction {fric:.3g} N exceeds 10 % of the peak contact force "
                        f"{M * a_max:.3g} N: friction dominates the rebound")
    if v_final > V * (1 + settings["tol"]):
        validity.append("rebound faster than impact beyond tol: energy not conserved")
    for arr_ in (t, u, v, a, F, c):
        arr_.setflags(write=False)
    return ImpactResult(
        t=t, u=u, v=v, a=a, F=F, contact_radius=c, u_max=float(u_max), t_u=float(t_u),
        a_max=float(a_max), t_a=float(t_a), F_max=float(F_max), v_final=float(v_final),
        t_contact=float(t_contact), hertz=hs, pi=pi, solver="mdr", settings=settings,
        material=material, impactor=impactor, specimen=Specimen(), validity=tuple(validity),
        provenance={"labqc": __version__, "solver": "mdr", "method": settings["method"]},
    )
