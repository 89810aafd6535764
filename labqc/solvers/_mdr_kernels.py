"""Numba kernels of the half-space impact solver (method of dimensionality reduction).

Private and dumb: arrays and scalars in, outputs written into caller-allocated arrays.
The orchestration (validation, estimates, array growth, post-processing) lives in
:mod:`labqc.solvers.mdr`.

Discretisation (see ``docs/solver.md``): the 1-D MDR foundation is sampled at nodes
x_j = j·dx; the line load q_j(t) is piecewise linear in time, so the hereditary integral
w = (1-ν²)·∫J(t-s) dq(s) is evaluated exactly for that load, either with a Dirichlet
series of J (exponential integrators, O(K) per node and step: ``MODE_PRONY``) or by the
full convolution with the closed-form ∫J (O(n) per node and step: ``MODE_CONV``).
The force is the integral of the positive part of the piecewise-linear interpolant of
δ - z(x), where z = profile + creep history; the impactor follows Newmark's average
acceleration rule; steps adapt to a local error estimate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from labqc.solvers._stepping import (  # noqa: F401  (status codes re-exported)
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

MODE_PRONY = 0
MODE_CONV = 1

# closed-form ∫J models for MODE_CONV (parameters in jpar)
JM_SERIES = 0  # jpar = [J0, inv_eta]; terms in Ji/lam (exact Dirichlet series: Elastic, Prony)
JM_MX = 1  # [E, tau]
JM_SLS = 2  # [E0, alpha, tau]
JM_PL = 3  # [E0, beta, tau]
JM_SRKV = 4  # [E_inf, gamma, tau]
JM_LOG = 5  # [E0, lam, tau]

# status codes returned by _run (ST_SEPARATED = 0 and ST_STUCK = 4 from _stepping)
ST_GRID_FULL = 1
ST_OUTPUT_FULL = 2
ST_TIME_LIMIT = 3
ST_STEP_TOO_SMALL = 5
ST_EDGE = 6
ST_FIT_WINDOW = 7

# layout of the scalar state vector ``st``
S_T, S_U, S_V, S_UDD, S_DT, S_NREC, S_NTOUCH, S_LANDING, S_EPS, S_USCALE = range(10)
S_DTMIN, S_DTMAX, S_TLIMIT, S_TFIT, S_NEDGE, S_NREJ, S_NNEWTON, S_RESTING = range(10, 18)
S_VREST, S_FREST, S_DTSEP = 18, 19, 20
N_STATE = 21


@njit(cache=True)
def _jint(jm, jpar, Ji, lam, t):
    """∫_0^t J(s) ds for the closed-form models (t >= 0), without cancellation at small t."""
    if t <= 0.0:
        return 0.0
    if jm == JM_SERIES:
        acc = jpar[0] * t + 0.5 * jpar[1] * t * t
        for k in range(Ji.size):
            x = t / lam[k]
            if x < 1e-3:
                # t - λ(1 - e^{-x}) = λ(x - 1 + e^{-x}) = λ(x²/2 - x³/6 + x⁴/24 - ...)
                acc += Ji[k] * lam[k] * x * x * (0.5 + x * (-1.0 / 6.0 + x * (
                    1.0 / 24.0 + x * (-1.0 / 120.0 + x / 720.0))))
            else:
                acc += Ji[k] * (t + lam[k] * math.expm1(-x))
        return acc
    if jm == JM_MX:
        return (t + 0.5 * t * t / jpar[1]) / jpar[0]
    if jm == JM_SLS:
        E0, alpha, tau = jpar[0], jpar[1], jpar[2]
        Einf = (1.0 - alpha) * E0
        r = tau / (1.0 - alpha)
        # (t - α r (1 - e^{-x})) / E_inf, x = t/r, as ((1-α) t + α r (x - 1 + e^{-x})) / E_inf
        # so that nothing cancels for α → 1 or small x
        x = t / r
        if x < 1e-3:
            h = x * x * (0.5 + x * (-1.0 / 6.0 + x * (1.0 / 24.0 + x * (-1.0 / 120.0 + x / 720.0))))
        else:
            h = x + math.expm1(-x)
        return ((1.0 - alpha) * t + alpha * r * h) / Einf
    if jm == JM_PL:
        E0, beta, tau = jpar[0], jpar[1], jpar[2]
        return (t + tau * (t / tau) ** (beta + 1.0) / (beta + 1.0)) / E0
    if jm == JM_SRKV:
        Einf, gamma, tau = jpar[0], jpar[1], jpar[2]
        s = math.sqrt(t / tau)
        # f(s) = s²/2 - 1 + (1+s) e^{-s} = s³/3 - s⁴/8 + s⁵/30 - s⁶/144 + ...  (> 0)
        if s < 0.1:  # series to s^10: truncation < 1e-14 relative
            f = s * s * s * (1.0 / 3.0 + s * (-1.0 / 8.0 + s * (1.0 / 30.0 + s * (
                -1.0 / 144.0 + s * (1.0 / 840.0 + s * (-1.0 / 5760.0 + s * (
                    1.0 / 45360.0 - s / 403200.0)))))))
        else:
            f = 0.5 * s * s + math.expm1(-s) + s * math.exp(-s)
        return tau * ((1.0 - gamma) * s * s + 2.0 * gamma * f) / Einf
    # JM_LOG: (t + λ τ [(1+x) ln(1+x) - x]) / E0, x = t/τ
    E0, lamb, tau = jpar[0], jpar[1], jpar[2]
    x = t / tau
    if x < 1e-2:  # Σ (-1)^n x^n / (n(n-1)), n >= 2, to x^8: truncation < 1e-16 relative
        g = x * x * (0.5 + x * (-1.0 / 6.0 + x * (1.0 / 12.0 + x * (-1.0 / 20.0 + x * (
            1.0 / 30.0 + x * (-1.0 / 42.0 + x / 56.0))))))
    else:
        g = (1.0 + x) * math.log1p(x) - x
    return (t + lamb * tau * g) / E0


@njit(cache=True)
def jint_array(jm, jpar, Ji, lam, t, out):
    """Vectorised :func:`_jint` (used by tests as an independent check of the materials)."""
    for i in range(t.size):
        out[i] = _jint(jm, jpar, Ji, lam, t[i])


@njit(cache=True)
def _force(z, dx, n_nodes, n_touch, d):
    """Integral over x >= 0 of the positive part of the linear interpolant of d - z,
    and its derivative with respect to d. Nodes at or beyond ``n_touch`` carry no history
    and an increasing profile, so the sum stops at the first dry interval there."""
    I = 0.0
    D = 0.0
    for j in range(n_nodes - 1):
        s0 = d - z[j]
        s1 = d - z[j + 1]
        if s0 > 0.0:
            if s1 > 0.0:
                I += 0.5 * (s0 + s1) * dx
                D += dx
            else:
                w = s0 / (s0 - s1)
                I += 0.5 * dx * s0 * w
                D += dx * w
        elif s1 > 0.0:
            w = s1 / (s1 - s0)
            I += 0.5 * dx * s1 * w
            D += dx * w
        elif j >= n_touch:
            break
    return I, D


@njit(cache=True)
def _edge(z, dx, n_nodes, d):
    """Contact radius: the outermost zero crossing of the interpolant of d - z [m],
    and the index of the last wet node (-1 if none)."""
    last = -1
    for j in range(n_nodes):
        if d - z[j] > 0.0:
            last = j
    if last < 0:
        return 0.0, -1
    if last == n_nodes - 1:
        return last * dx, last
    s0 = d - z[last]
    s1 = d - z[last + 1]
    return (last + s0 / (s0 - s1)) * dx, last


@njit(cache=True)
def _solve_delta(z, dx, n_nodes, n_touch, inv_c0, upred, kappa, fs, d, scale):
    """Newton for r(δ) = δ - upred + κ (F(δ) + fs) = 0 with F = 2/c0 ∫(δ - z)_+ dx.

    r is convex and increasing in δ, so Newton converges from any start (after at most
    one overshoot it approaches the root monotonically)."""
    F = 0.0
    nit = 0
    for _ in range(100):
        nit += 1
        I, D = _force(z, dx, n_nodes, n_touch, d)
        F = 2.0 * inv_c0 * I
        r = d - upred + kappa * (F + fs)
        step = r / (1.0 + kappa * 2.0 * inv_c0 * D)
        d -= step
        if abs(step) <= 1e-14 * scale:
            break
    I, D = _force(z, dx, n_nodes, n_touch, d)
    return d, 2.0 * inv_c0 * I, nit


@njit(cache=True)
def _run(mode, g, z, q, phi, zeta, dhist, J0, Ji, lam, inv_eta, jm, jpar,
         one_m_nu2, M, fric, dx, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, st, wbuf):
    """Advance the impact until separation or until something needs the caller.

    Arrays per node: g (profile), z (work), q (line load), phi (n_nodes x K Prony
    internal variables, MODE_PRONY), zeta (fluid term), dhist (steps x nodes load
    increments, MODE_CONV). Records every accepted step into the *_rec arrays.
    Returns a status code (ST_*); the state in ``st`` lets the caller resume.
    """
    n_nodes = g.size
    K = Ji.size
    cap = t_rec.size
    t = st[S_T]
    u = st[S_U]
    v = st[S_V]
    udd = st[S_UDD]
    dt = st[S_DT]
    n_rec = int(st[S_NREC])
    n_touch = int(st[S_NTOUCH])
    landing = st[S_LANDING] != 0.0
    resting = st[S_RESTING] != 0.0
    eps = st[S_EPS]
    uscale = st[S_USCALE]
    dt_min = st[S_DTMIN]
    dt_max = st[S_DTMAX]
    t_limit = st[S_TLIMIT]
    t_fit = st[S_TFIT]
    n_edge = int(st[S_NEDGE])
    v_rest_tol = st[S_VREST]
    F_rest_tol = st[S_FREST]
    dt_sep = st[S_DTSEP]
    F_zero = 1e-4 * F_rest_tol  # a contact force below this is round-off: no contact
    sep_search = False
    E = np.empty(K)
    B = np.empty(K)
    status = ST_SEPARATED
    while True:
        if n_rec >= cap:
            status = ST_OUTPUT_FULL
            break
        if t >= t_limit:
            status = ST_TIME_LIMIT
            break
        if mode == MODE_PRONY and t + dt > t_fit:
            status = ST_FIT_WINDOW
            break
        if dt < dt_min:
            status = ST_STEP_TOO_SMALL
            break
        # --- hereditary part of the displacement for this trial step -------------------
        if mode == MODE_PRONY:
            c0 = one_m_nu2 * _exp_integrator(dt, J0, Ji, lam, inv_eta, E, B)
            for j in range(n_touch):
                z[j] = g[j] + one_m_nu2 * _history(j, dt, q, zeta, phi, Ji, E, B, inv_eta)
        else:
            tn1 = t + dt
            jd = _jint(jm, jpar, Ji, lam, dt) / dt
            c0 = one_m_nu2 * jd
            nk = n_rec - 1  # number of completed steps
            for k in range(nk):
                wbuf[k] = (_jint(jm, jpar, Ji, lam, tn1 - t_rec[k])
                           - _jint(jm, jpar, Ji, lam, tn1 - t_rec[k + 1])) / (
                               t_rec[k + 1] - t_rec[k])
            for j in range(n_touch):
                acc = -q[j] * jd
                for k in range(nk):
                    acc += dhist[k, j] * wbuf[k]
                z[j] = g[j] + one_m_nu2 * acc
        inv_c0 = 1.0 / c0
        fs = _friction_sign(fric, resting, v)
        # --- implicit Newmark step (average acceleration) ------------------------------------
        upred = u + dt * v + 0.25 * dt * dt * udd
        kappa = 0.25 * dt * dt / M
        d, F, nit = _solve_delta(z, dx, n_nodes, n_touch, inv_c0, upred, kappa, fs,
                                 max(u, upred), uscale)
        st[S_NNEWTON] += nit
        udd_new = -(F + fs) / M
        v_new = v + 0.5 * dt * (udd + udd_new)
        # contact must not reach the last node (grid) or the sphere's edge
        if d - z[n_nodes - 2] > 0.0:
            status = ST_GRID_FULL
            break
        if n_edge < n_nodes and d - z[n_edge] > 0.0:
            status = ST_EDGE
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
        # --- accept ------------------------------------------------------------------------------
        new_touch = n_touch
        for j in range(n_nodes):
            s = d - z[j]
            if s > 0.0:
                qn = s * inv_c0
                if j >= new_touch:
                    new_touch = j + 1
            else:
                if j >= n_touch:
                    if j >= new_touch:
                        break
                qn = 0.0
            if mode == MODE_PRONY:
                _advance(j, qn, dt, q, zeta, phi, E, B, inv_eta)
            else:
                dhist[n_rec - 1, j] = qn - q[j]
                q[j] = qn
        if mode == MODE_CONV:
            for j in range(new_touch, dhist.shape[1]):
                dhist[n_rec - 1, j] = 0.0
        # nodes touched for the first time get their history part (zero) in z lazily
        n_touch = min(new_touch + 1, n_nodes)
        t += dt
        was_landing = landing
        landing = False
        F_old = F_rec[n_rec - 1]
        u = d
        v = 0.0 if was_landing else v_new  # a landed step ends on the turning point (O(dt^2))
        udd = udd_new
        crad, _ = _edge(z, dx, n_nodes, d)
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
    st[S_NTOUCH] = n_touch
    st[S_LANDING] = 1.0 if landing else 0.0
    st[S_RESTING] = 1.0 if resting else 0.0
    return status
