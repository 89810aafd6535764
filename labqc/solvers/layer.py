"""Impact of a rigid sphere on a finite viscoelastic specimen (condensed FE model).

The specimen is an axisymmetric FE model (:mod:`labqc.fe`) condensed once per geometry onto
the elastic compliance ``C`` (m/N for E = 1 Pa) of its top-surface candidate contact nodes.
With a constant Poisson ratio the nodal surface displacements are ``w(t) = C (J * df)(t)``
for the vector ``f`` of consistent nodal ring forces, so a time step needs only ``C``:

* the hereditary integral uses the Dirichlet series of ``J`` (``J0 + sum J_k (1 - e^{-t/l_k})
  + inv_eta t``) with the load piecewise linear in time, exactly as the half-space solver
  (:mod:`labqc.solvers.mdr`): ``w_{n+1} = C (c0 f_{n+1} + h_n)`` with
  ``c0 = J0 + sum J_k (1 - B_k) + dt inv_eta / 2``, ``B_k = l_k (1 - e^{-dt/l_k}) / dt``;
* the impactor follows Newmark's average-acceleration rule,
  ``delta = u + dt v + dt^2 udd / 4 - dt^2 / (4 M) (F + friction)``;
* contact: ``g = (c0 C + dt^2/(4M) 1 1^T) f + q >= 0``, ``f >= 0``, ``f . g = 0``, a small
  symmetric positive-definite LCP solved exactly by block principal pivoting, warm-started
  from the previous step's active set.

Time steps adapt with the same local error estimate, turning-point landing (rail friction)
and separation search as the half-space solver, and the record is post-processed by the
same routine, so results are directly comparable. The force is the sum of the nodal forces
of an exact LCP solution, hence continuous in time (no stair-steps as nodes enter contact).

Candidate contact zone: ``a_c`` is taken from a ladder ``Rs 2^(-k/4)`` (so that similar runs
share one cached matrix), the smallest rung above ``1.25 sqrt(R u_est)``; the run is repeated
on a larger rung if the contact reaches the zone's edge and on a smaller one if the contact
stayed below 55 % of it.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from numba import njit

from labqc._version import __version__
from labqc.errors import LabqcError, NoReboundError, SimulationError
from labqc.fe._lcp_kernels import _lcp_bpp_rank1, _leading_factors
from labqc.fe.compliance import DEFAULT_RESOLUTION, surface_compliance
from labqc.fe.contact import indenter_gap
from labqc.fe.layer_theory import layer_c1
from labqc.fe.mesh import DEFAULT_GROWTH
from labqc.solvers._stepping import (
    ACT_RETRY,
    ST_CONTINUE,
    ST_SEPARATED,
    ST_STUCK,
    _advance,
    _after_accept,
    _exp_integrator,
    _friction_sign,
    _history,
    _store,
    _trial_action,
)
from labqc.solvers._smooth_kernels import (
    _friction_done,
    _friction_impulses,
    _next_step,
    _record,
)
from labqc.solvers.hertz import hertz_scales
from labqc.solvers.mdr import _finish, estimate_scales, settings_for_tol
from labqc.solvers.types import Impactor, ImpactResult, Specimen

__all__ = ["simulate_layer", "finite_size_effect", "resolution_for_tol", "LATERAL_FACTOR"]

#: A specimen of unbounded radius is modelled with ``Rs = LATERAL_FACTOR * thickness``.
LATERAL_FACTOR = 30.0
_MAX_RECORDS = 2_000_000
_ZONE_FACTOR = 1.25
_LADDER = 4  # rungs per octave

# status codes of _run_layer (ST_SEPARATED = 0 and ST_STUCK = 4 from _stepping)
ST_OUTPUT_FULL = 2
ST_TIME_LIMIT = 3
ST_STEP_TOO_SMALL = 5
ST_EDGE = 6
ST_FIT_WINDOW = 7
ST_ZONE_FULL = 8
ST_LCP = 9

# scalar state vector layout
S_T, S_U, S_V, S_UDD, S_DT, S_NREC, S_LANDING, S_RESTING, S_EPS, S_USCALE = range(10)
S_DTMIN, S_DTMAX, S_TLIMIT, S_TFIT, S_NREJ, S_NLCP, S_VREST, S_FREST, S_DTSEP = range(10, 19)
N_STATE = 19


@njit(cache=True)
def _accept_forces(x, m, dt, f, zeta, phi, E, B, inv_eta, active, trial, rnode):
    """Accept the nodal forces x of a step: histories, warm-start set. Returns the contact
    radius (outermost loaded node) and that node's index (-1: none)."""
    crad = 0.0
    last = -1
    for j in range(m):
        fn = x[j]
        _advance(j, fn, dt, f, zeta, phi, E, B, inv_eta)
        active[j] = trial[j]
        if fn > 0.0:
            crad = rnode[j]
            last = j
    return crad, last


@njit(cache=True)
def _run_layer(C, phir, m, f, phi, zeta, active, J0, Ji, lam, inv_eta, M, fric, rnode,
               t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, st, L, W, sw):
    """Advance the impact on the condensed compliance until separation or a caller event.

    C (n x n, m/N at unit modulus), phir (n, initial gaps, m), m (nodes the indenter can
    reach: the first m), f (n, nodal forces N), phi (n x K Dirichlet internal variables),
    zeta (n, fluid term), active (n, bool, warm start), L, W, sw (factors of C[:m, :m] from
    ``_leading_factors``, reused by every contact solve). Records go to *_rec. Returns ST_*.
    """
    n = f.size
    K = Ji.size
    cap = t_rec.size
    t = st[S_T]
    u = st[S_U]
    v = st[S_V]
    udd = st[S_UDD]
    dt = st[S_DT]
    n_rec = int(st[S_NREC])
    landing = st[S_LANDING] != 0.0
    resting = st[S_RESTING] != 0.0
    eps = st[S_EPS]
    uscale = st[S_USCALE]
    dt_min = st[S_DTMIN]
    dt_max = st[S_DTMAX]
    t_limit = st[S_TLIMIT]
    t_fit = st[S_TFIT]
    v_rest_tol = st[S_VREST]
    F_rest_tol = st[S_FREST]
    dt_sep = st[S_DTSEP]
    F_zero = 1e-4 * F_rest_tol  # a contact force below this is round-off: no contact
    sep_search = False
    E = np.empty(K)
    B = np.empty(K)
    h = np.empty(n)
    A = np.empty((m, m))
    q = np.empty(m)
    x = np.empty(m)
    w = np.empty(m)
    trial = np.empty(m, dtype=np.bool_)
    status = ST_SEPARATED
    ratio = 1.0
    while True:
        if n_rec >= cap:
            status = ST_OUTPUT_FULL
            break
        if t >= t_limit:
            status = ST_TIME_LIMIT
            break
        if t + dt > t_fit:
            status = ST_FIT_WINDOW
            break
        if dt < dt_min:
            status = ST_STEP_TOO_SMALL
            break
        # --- hereditary part for this trial step ---------------------------------------
        c0 = _exp_integrator(dt, J0, Ji, lam, inv_eta, E, B)
        for j in range(n):
            h[j] = _history(j, dt, f, zeta, phi, Ji, E, B, inv_eta)
        fs = _friction_sign(fric, resting, v)
        upred = u + dt * v + 0.25 * dt * dt * udd
        kappa = 0.25 * dt * dt / M
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += C[i, j] * h[j]
            q[i] = s + phir[i] - upred + kappa * fs
            for j in range(m):
                A[i, j] = c0 * C[i, j] + kappa
            trial[i] = active[i]
        it = _lcp_bpp_rank1(A, q, trial, x, w, 1e-13, 10 * m + 50, L, W, sw, c0, kappa)
        if it < 0:
            status = ST_LCP
            break
        st[S_NLCP] += it
        F = 0.0
        for i in range(m):
            F += x[i]
        d = upred - kappa * (F + fs)
        udd_new = -(F + fs) / M
        v_new = v + 0.5 * dt * (udd + udd_new)
        if x[m - 1] > 0.0:
            status = ST_ZONE_FULL if m == n else ST_EDGE
            break
        action, dt, landing, halved, ratio, rejected = _trial_action(
            dt, dt_min, dt_sep, u, uscale, eps, udd, udd_new, v, v_new, F, F_rec[n_rec - 1],
            F_zero, fric, resting, landing)
        if rejected:
            st[S_NREJ] += 1
        if halved:
            sep_search = True
        if action == ACT_RETRY:
            continue
        # --- accept ---------------------------------------------------------------------------
        crad, _ = _accept_forces(x, m, dt, f, zeta, phi, E, B, inv_eta, active, trial, rnode)
        t += dt
        was_landing = landing
        landing = False
        F_old = F_rec[n_rec - 1]
        u = d
        v = 0.0 if was_landing else v_new
        udd = udd_new
        _store(n_rec, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, t, u, v, -udd, F, crad)
        n_rec += 1
        status, resting, dt = _after_accept(F, F_old, v, fric, F_zero, F_rest_tol, v_rest_tol,
                                            was_landing, sep_search, dt, dt_max, ratio)
        sep_search = False
        if status != ST_CONTINUE:
            break
    st[S_T] = t
    st[S_U] = u
    st[S_V] = v
    st[S_UDD] = udd
    st[S_DT] = dt
    st[S_NREC] = n_rec
    st[S_LANDING] = 1.0 if landing else 0.0
    st[S_RESTING] = 1.0 if resting else 0.0
    return status


@njit(cache=True)
def _run_fe_fixed(C, phir, m, rnode, J0, Ji, lam, inv_eta, M, fric, grid, dt_ext, t_limit,
                  V, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, psi_rec, counts, L, W, sw):
    """Finite-specimen (condensed FE) impact on the given step sequence; see
    :func:`_run_mdr_fixed`. ``L, W, sw``: factors of ``C[:m, :m]``
    (:func:`labqc.fe._lcp_kernels._leading_factors`), reused by every contact solve.
    ``counts`` receives [records, LCP iterations, friction iterations]."""
    n = C.shape[0]
    K = Ji.size
    cap = t_rec.size
    E = np.empty(K)
    B = np.empty(K)
    f = np.zeros(n)
    phi = np.zeros((n, K))
    zeta = np.zeros(n)
    active = np.zeros(m, dtype=np.bool_)
    trial = np.empty(m, dtype=np.bool_)
    h = np.empty(n)
    Ch = np.empty(m)
    A = np.empty((m, m))
    qv = np.empty(m)
    x = np.empty(m)
    w = np.empty(m)
    t = 0.0
    u = 0.0
    v = V
    ac = 0.0
    n_rec = 1
    kgrid = 0
    n_lcp = 0
    n_fric = 0
    n_f = 0  # nodes that carried force so far (the rest have no history)
    status = ST_SEPARATED
    while True:
        stop, dt = _next_step(n_rec, cap, t, t_limit, grid, kgrid, dt_ext)
        if stop >= 0:
            status = stop
            break
        c0 = _exp_integrator(dt, J0, Ji, lam, inv_eta, E, B)
        for j in range(n_f):
            h[j] = _history(j, dt, f, zeta, phi, Ji, E, B, inv_eta)
        for i in range(m):
            sacc = 0.0
            for j in range(n_f):
                sacc += C[i, j] * h[j]
            Ch[i] = sacc
        base = u + dt * v + 0.25 * dt * dt * ac
        kappa = 0.25 * dt * dt / M
        for i in range(m):
            for j in range(m):
                A[i, j] = c0 * C[i, j] + kappa
        s = dt if v > 0.0 else 0.0
        F = 0.0
        d = 0.0
        v_new = v
        ac_new = 0.0
        psi = 0.0
        failed = False
        for _ in range(60):
            n_fric += 1
            imp, mom = _friction_impulses(fric, dt, s)
            upred = base - mom / M
            qmin = math.inf
            for i in range(m):
                qv[i] = Ch[i] + phir[i] - upred
                if qv[i] < qmin:
                    qmin = qv[i]
                trial[i] = active[i]
            it = _lcp_bpp_rank1(A, qv, trial, x, w, 1e-13, 10 * m + 50, L, W, sw, c0, kappa)
            if it < 0:
                failed = True
                break
            n_lcp += it
            F = 0.0
            for i in range(m):
                F += x[i]
            d = upred - kappa * F
            psi = -qmin - kappa * F
            ac_new = -F / M
            v_new = v + 0.5 * dt * (ac + ac_new) - imp / M
            done, s = _friction_done(fric, v, v_new, dt, s)
            if done:
                break
        if failed:
            status = ST_LCP
            break
        if x[m - 1] > 0.0:
            status = ST_ZONE_FULL if m == n else ST_EDGE
            break
        if v <= 0.0 and v_new > 0.0:
            status = ST_STUCK
            break
        crad, last = _accept_forces(x, m, dt, f, zeta, phi, E, B, inv_eta, active, trial,
                                    rnode)
        n_f = max(n_f, last + 1)
        t += dt
        kgrid += 1
        F_old = F_rec[n_rec - 1]
        u = d
        v = v_new
        ac = ac_new
        _record(n_rec, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, psi_rec, t, u, v, F, crad,
                psi, fric, M)
        n_rec += 1
        if F <= 0.0 and F_old > 0.0 and v < 0.0:
            status = ST_SEPARATED
            break
    counts[0] = n_rec
    counts[1] = n_lcp
    counts[2] = n_fric
    return status


def resolution_for_tol(tol: float) -> int:
    """FE resolution (cells across the candidate zone) used for a requested tolerance.

    The default resolution (24) keeps the static force error near 0.1-0.2 % (measured,
    ``benchmarks/fe.py``); below ``tol = 1e-3`` it grows with the measured convergence rate
    (~1.8), capped at 64.
    """
    if tol >= 1e-3:
        return DEFAULT_RESOLUTION
    return int(min(64, math.ceil(DEFAULT_RESOLUTION * (1e-3 / tol) ** (1.0 / 1.8))))


def finite_size_effect(material, impactor: Impactor, specimen: Specimen) -> float:
    """Estimated relative change of the contact force caused by the finite thickness.

    Criterion for choosing the half-space solver: ``finite_size_effect(...) < tol``. The
    estimate is the start of the exact layer expansion (:mod:`labqc.fe.layer_theory`),

        eps = c1 chi + (7/6) c1^2 chi^2,   chi = sqrt(R u_est) / H,

    with ``c1(nu, base)`` from the layer kernel (0.74 frictionless; 0.77 ... 1.13 bonded for
    nu = 0 ... 0.5) and ``u_est`` the half-space estimate of the maximum penetration
    (:func:`labqc.solvers.mdr.estimate_scales`). It is the force change at a given penetration;
    the impact features change less (measured: ``Pi_u`` by ``-0.32 eps``, ``Pi_a`` by
    ``+0.49 eps`` for an elastic 0.3 m bonded specimen), so the criterion is conservative.
    The lateral face is not included: for ``Rs >= 4 H`` it changes the force by < 0.01 %
    (bonded) and < 0.2 % (frictionless) at ``chi <= 0.35`` (measured with the FE model);
    specimens narrower than that should use the FE model. Returns 0 for a half-space and
    ``inf`` for a semi-infinite rod.
    """
    H, Rs = specimen.thickness, specimen.radius
    if math.isinf(H):
        return 0.0 if math.isinf(Rs) else math.inf
    hs = hertz_scales(impactor.R, impactor.M, impactor.V, material.Y_ref)
    _, u_est = estimate_scales(material, hs)
    chi = math.sqrt(impactor.R * u_est) / H
    c1 = layer_c1(float(material.nu), specimen.base)
    return c1 * chi + 7.0 / 6.0 * (c1 * chi) ** 2


def _rung(Rs: float, a_target: float) -> int:
    """Smallest ladder rung k >= 1 (zone ``Rs 2^(-k/4)``) whose zone is >= a_target."""
    return max(int(math.floor(_LADDER * math.log2(Rs / a_target) + 1e-9)), 0)


def _zone(Rs: float, k: int) -> float:
    return Rs * 2.0 ** (-k / _LADDER)


def _run_once(material, impactor, comp, hs, T_est, cfg, tol, max_time):
    """One simulation on a given compliance; returns (status, record dict, st, fit_info)."""
    R, M, V, fric = impactor.R, impactor.M, impactor.V, impactor.friction
    phir_all = indenter_gap(comp.r, R, impactor.shape)
    reach = np.isfinite(phir_all)
    if impactor.shape == "sphere":
        reach &= comp.r < 0.95 * R
    m = int(reach.sum())
    if m < 3:
        raise SimulationError("the candidate contact zone lies outside the sphere")
    phir = np.where(reach, phir_all, 0.0)
    C = np.ascontiguousarray(comp.C)
    L, W, sw = _leading_factors(np.ascontiguousarray(C[:m, :m]))
    dt0 = cfg["dt0_over_theta"] * min(hs.theta, T_est)
    t_limit = max_time if max_time is not None else 100.0 * T_est
    t_fit = 10.0 * T_est
    while True:
        ser = material.dirichlet(dt0 / 10.0, t_fit, rtol=cfg["prony_rtol"])
        J0, Ji, lam, inv_eta = (float(ser.J0), np.ascontiguousarray(ser.J_i, float),
                                np.ascontiguousarray(ser.lam_i, float), float(ser.inv_eta))
        fit_info = {"prony_terms": int(Ji.size), "prony_max_rel_error": ser.max_rel_error,
                    "prony_window": (ser.t_min, ser.t_max), "prony_exact": bool(ser.exact),
                    "prony_rtol": cfg["prony_rtol"]}
        n = comp.n
        f = np.zeros(n)
        phi = np.zeros((n, Ji.size))
        zeta = np.zeros(n)
        active = np.zeros(n, dtype=np.bool_)
        cap = 1024
        rec = {k: np.zeros(cap) for k in ("t", "u", "v", "a", "F", "c")}
        st = np.zeros(N_STATE)
        st[S_V] = V
        st[S_UDD] = -fric / M
        st[S_DT] = dt0
        st[S_NREC] = 1
        st[S_EPS] = cfg["eps_local"]
        st[S_USCALE] = hs.u_el
        st[S_DTMIN] = dt0 * 1e-8
        st[S_DTMAX] = T_est / 10.0
        st[S_TLIMIT] = t_limit
        st[S_TFIT] = t_fit
        st[S_VREST] = 1e-9 * V
        st[S_FREST] = 1e-9 * hs.F_el
        st[S_DTSEP] = 0.02 * tol * min(hs.theta, T_est)
        rec["v"][0] = V
        rec["a"][0] = fric / M
        while True:
            status = _run_layer(C, phir, m, f, phi, zeta, active, J0, Ji, lam, inv_eta, M,
                                fric, comp.r, rec["t"], rec["u"], rec["v"], rec["a"],
                                rec["F"], rec["c"], st, L, W, sw)
            if status == ST_OUTPUT_FULL:
                if cap >= _MAX_RECORDS:
                    raise NoReboundError(
                        f"no rebound: no separation after {cap} time steps (t = {st[S_T]:.3g} s); "
                        "the material does not rebound in a reasonable time")
                cap *= 2
                for k, arr in rec.items():
                    new = np.zeros(cap)
                    new[: arr.size] = arr
                    rec[k] = new
                continue
            break
        if status != ST_FIT_WINDOW:
            break
        t_fit *= 10.0
    nrec = int(st[S_NREC])
    return status, {k: v[:nrec].copy() for k, v in rec.items()}, st, fit_info


def _raise_for(status, st, impactor, hs, t_limit_msg):
    fric = impactor.friction
    if status == ST_TIME_LIMIT:
        raise NoReboundError(
            f"no rebound within {t_limit_msg}: the impactor is still in contact at "
            f"u = {st[S_U]:.3g} m; the material creeps without rebounding")
    if status == ST_STUCK:
        why = (f"the rail friction ({fric:.3g} N) exceeds the contact force there"
               if fric > 0 else "the material flows like a viscous fluid at this time "
               "scale and does not push it back")
        raise NoReboundError(
            f"no rebound: the impactor comes to rest in the specimen at t = {st[S_T]:.4g} s, "
            f"u = {st[S_U]:.4g} m ({st[S_U] / hs.u_el:.3g} u_el), because {why}")
    if status == ST_EDGE:
        raise SimulationError(
            "the contact radius reaches 0.95 R of the hemispherical impactor "
            f"(R = {impactor.R} m): the penetration is too large for the sphere profile (--profile "
            "sphere; Python: shape='sphere')")
    if status == ST_LCP:
        raise SimulationError("the contact LCP did not converge (report this case)")
    raise SimulationError(
        f"time step fell below {st[S_DTMIN]:.3g} s at t = {st[S_T]:.4g} s; "
        "the problem is numerically unresolvable with these parameters")


def simulate_layer(material, impactor: Impactor, specimen: Specimen, tol: float = 1e-3, *,
                   resolution: int | None = None, growth: float = DEFAULT_GROWTH,
                   cache: bool = True, max_time: float | None = None,
                   contact_radius: float | None = None) -> ImpactResult:
    """Impact of a rigid sphere on a finite viscoelastic specimen by the condensed FE model.

    Parameters
    ----------
    material : labqc.materials.Material
        Linear viscoelastic material with constant Poisson ratio ``nu < 0.5``.
    impactor : Impactor
        Radius R [m], mass M [kg], velocity V [m/s], rail friction [N], profile.
    specimen : Specimen
        Finite thickness H [m]; radius Rs [m] (``inf``: modelled as
        ``LATERAL_FACTOR * H``); base ``"bonded"`` or ``"frictionless"``.
    tol : float
        Requested relative accuracy (1e-6 ... 0.1): sets the time-step control and the
        Dirichlet-series accuracy exactly as the half-space solver, and the FE resolution
        (:func:`resolution_for_tol`). The spatial FE error is about 0.1-0.2 % at the default
        resolution, so tolerances below ~1e-3 are not reached unless ``resolution`` is raised.
    resolution : int, optional
        Cells across the candidate contact zone (overrides :func:`resolution_for_tol`).
    growth : float, optional
        Mesh growth parameter (:mod:`labqc.fe.mesh`).
    cache : bool, optional
        Use the disk cache of compliance matrices (``LABQC_CACHE_DIR``, default
        ``~/.cache/labqc``).
    max_time : float, optional
        Give up (SimulationError) if the impactor has not separated after this time [s].
    contact_radius : float, optional
        Fix the candidate zone radius [m] instead of choosing it from the ladder.

    Returns
    -------
    ImpactResult
        ``solver == "fe"``; ``settings`` holds the FE model (zone, resolution, dofs, cache
        use), the time stepping and the Dirichlet series; ``validity`` warns when
        ``u_max / R > 0.2``, the contact radius exceeds half the thickness or a tenth of Rs.

    Raises
    ------
    LabqcError
        Thickness not finite and positive, ``nu >= 0.5``, contact running into the lateral
        face, penetration reaching the base.
    SimulationError
        No rebound, sphere edge reached, numerical failure.
    """
    if not hasattr(material, "J") or not hasattr(material, "dirichlet"):
        raise LabqcError(f"material must be a labqc.materials model, got {type(material)!r}")
    if not isinstance(impactor, Impactor):
        raise LabqcError("impactor must be a labqc.solvers.Impactor")
    if not isinstance(specimen, Specimen):
        raise LabqcError("specimen must be a labqc.solvers.Specimen")
    H = specimen.thickness
    if not (math.isfinite(H) and H > 0):
        raise LabqcError(
            f"the FE solver needs a finite specimen thickness > 0 m, got {H!r}: thickness=inf "
            "is a half-space only with radius=inf (a semi-infinite rod has no finite "
            "compliance)")
    if not (1e-6 <= tol <= 0.1):
        raise LabqcError(f"tol must lie in [1e-6, 0.1], got {tol!r}")
    t_start = time.perf_counter()
    Rs = specimen.radius if math.isfinite(specimen.radius) else LATERAL_FACTOR * H
    nu = material.nu
    n_res = int(resolution) if resolution is not None else resolution_for_tol(tol)
    R = impactor.R
    hs = hertz_scales(R, impactor.M, impactor.V, material.Y_ref)
    T_est, u_est = estimate_scales(material, hs)
    cfg = settings_for_tol(tol)
    a_target = _ZONE_FACTOR * math.sqrt(R * min(u_est, H))
    if impactor.shape == "sphere":
        a_target = min(a_target, 0.95 * R)
    fixed_zone = contact_radius is not None
    k = _rung(Rs, a_target) if not fixed_zone else None
    tried: set = set()
    t_limit_msg = (f"{max_time:.3g} s" if max_time is not None else
                   f"{100.0 * T_est:.3g} s (100x the estimated contact time)")
    while True:
        zone = float(contact_radius) if fixed_zone else _zone(Rs, k)
        if zone >= Rs * (1 - 1e-12) or (not fixed_zone and k < 1):
            raise LabqcError(
                f"the contact runs into the lateral face: a candidate zone of {zone:.4g} m "
                f"would be needed on a specimen of radius {Rs:.4g} m")
        comp = surface_compliance(Rs, H, nu, specimen.base, zone, n_res, growth, cache=cache)
        status, rec, st, fit_info = _run_once(material, impactor, comp, hs, T_est, cfg, tol,
                                              max_time)
        tried.add(k)
        if status == ST_ZONE_FULL:
            if fixed_zone:
                raise LabqcError(
                    f"the contact reached the edge of the candidate zone ({zone:.4g} m): "
                    "give a larger contact_radius")
            k = max(k - 2, 1) if k > 1 else 0  # 0: the zone would reach the lateral face
            continue
        if status != ST_SEPARATED:
            _raise_for(status, st, impactor, hs, t_limit_msg)
        c_max = float(rec["c"].max())
        if not fixed_zone and c_max < 0.55 * zone:
            k_new = _rung(Rs, max(c_max, 1e-300) * 1.2 + 2.0 * zone / (2 * n_res))
            if k_new > k and k_new not in tried:
                k = k_new
                continue
        break
    u_max_raw = float(rec["u"].max())
    if u_max_raw >= H:
        raise LabqcError(
            f"the penetration ({u_max_raw:.4g} m) reaches the base of the specimen "
            f"(thickness {H:.4g} m): outside the small-strain model")
    n = rec["t"].size
    elapsed = time.perf_counter() - t_start
    settings = {
        "method": "prony",
        "tol": tol,
        "n_steps": n - 1,
        "n_rejected": int(st[S_NREJ]),
        "lcp_iterations": int(st[S_NLCP]),
        "dt0": cfg["dt0_over_theta"] * min(hs.theta, T_est),
        "eps_local": cfg["eps_local"],
        "contact_zone": zone,
        "contact_zone_rung": k,
        "nodes_in_contact_max": int(np.searchsorted(comp.r, c_max * (1 + 1e-12))),
        "fe": comp.settings,
        "fe_from_cache": comp.from_cache,
        "fe_build_time_s": comp.build_time_s,
        "radius_model": Rs,
        "wall_time_s": elapsed,
        **fit_info,
    }
    res = _finish(rec, material, impactor, hs, settings)
    validity = list(res.validity)
    if res.u_max / R > 0.2:
        validity.append(f"u_max/R = {res.u_max / R:.3g} > 0.2: large penetration, outside "
                        "the small-strain contact model")
    if c_max > 0.5 * H:
        validity.append(f"contact radius {c_max:.4g} m exceeds half the thickness "
                        f"({0.5 * H:.4g} m)")
    if c_max > 0.1 * Rs:
        validity.append(f"contact radius {c_max:.4g} m exceeds a tenth of the specimen "
                        f"radius ({0.1 * Rs:.4g} m)")
    if not math.isfinite(specimen.radius):
        validity.append(f"specimen radius not given: modelled as {Rs:.4g} m "
                        f"({LATERAL_FACTOR:g} x thickness)")
    provenance = {"labqc": __version__, "solver": "fe", "method": "prony",
                  "fe_cache_key_settings": comp.settings}
    return dataclasses.replace(res, solver="fe", specimen=specimen, validity=tuple(validity),
                               provenance=provenance)
