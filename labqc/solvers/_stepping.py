"""Numba pieces shared by the impact kernels (half-space MDR and finite-specimen FE).

Both kernels advance the same impactor with the same rules; only the contact solve
differs. What is common lives here, once:

- the exponential integrator of a Dirichlet series for one step (``_exp_integrator``),
- the direction of the rail friction (``_friction_sign``),
- the decision on a trial step: reject for accuracy, land on the turning point, bracket
  the separation, or accept (``_trial_action``),
- the decision after an accepted step: separated, came to rest, or go on with which step
  (``_after_accept``),
- the hereditary term of one node and its update after a step (``_history``, ``_advance``),
  and the record of an accepted step (``_store``); the smooth mode's kernels
  (:mod:`labqc.solvers._smooth_kernels`) use them too.

See ``docs/solver.md`` for the rules themselves.
"""

from __future__ import annotations

import math

from numba import njit

# status codes shared by the kernels
ST_SEPARATED = 0
ST_STUCK = 4
ST_CONTINUE = -1

# actions on a trial step
ACT_ACCEPT = 0
ACT_RETRY = 1


@njit(cache=True)
def _exp_integrator(dt, J0, Ji, lam, inv_eta, E, B):
    """Fill E_k = e^{-dt/λ_k}, B_k = λ_k(1 - E_k)/dt; return ∫_0^dt J / dt of the series."""
    jsum = J0
    jb = 0.0
    for k in range(Ji.size):
        E[k] = math.exp(-dt / lam[k])
        B[k] = -lam[k] * math.expm1(-dt / lam[k]) / dt
        jsum += Ji[k]
        jb += Ji[k] * B[k]
    return jsum - jb + 0.5 * dt * inv_eta


@njit(cache=True)
def _friction_sign(fric, resting, v):
    """Friction force along the penetration axis [N]: opposes the motion; when leaving the
    turning point (``resting``) the motion is the rebound."""
    if fric <= 0.0:
        return 0.0
    if resting:
        return -fric
    return fric if v > 0.0 else -fric


@njit(cache=True)
def _trial_action(dt, dt_min, dt_sep, u, uscale, eps, udd, udd_new, v, v_new, F, F_prev,
                  F_zero, fric, resting, landing):
    """Judge a trial step. Returns (action, dt, landing, sep_search, ratio, rejected).

    In order: the local error estimate dt²|Δü|/12 (Zienkiewicz–Xie) must stay below
    eps·max(uscale, |u|); with friction, a step that reverses the velocity is shortened to
    land on the turning point; a step inside which the contact ends is halved until it is
    shorter than dt_sep."""
    err = dt * dt * abs(udd_new - udd) / 12.0
    ratio = err / (eps * max(uscale, abs(u)))
    if ratio > 1.0 and dt > dt_min:
        return ACT_RETRY, dt * max(0.2, 0.9 * ratio ** (-1.0 / 3.0)), False, False, ratio, True
    if fric > 0.0 and not resting and v != 0.0 and v_new * v < 0.0 and not landing:
        return ACT_RETRY, max(dt * v / (v - v_new), dt_min), True, False, ratio, False
    if F <= F_zero and F_prev > F_zero and v_new < 0.0 and dt > dt_sep:
        return ACT_RETRY, 0.5 * dt, False, True, ratio, False
    return ACT_ACCEPT, dt, landing, False, ratio, False


@njit(cache=True)
def _after_accept(F, F_old, v, fric, F_zero, F_rest_tol, v_rest_tol, was_landing, sep_search,
                  dt, dt_max, ratio):
    """After an accepted step. Returns (status, resting, dt_next).

    At a landed turning point the impactor rebounds only if the contact force beats
    friction. The contact has ended when the force drops to round-off (F_zero) while
    rebounding; a rebound slower than v_rest_tol, or creeping to rest with no force left,
    is no rebound (ST_STUCK). A halved separation step is held once, else the step grows
    by the controller (at most 2x, at most dt_max)."""
    resting = False
    if was_landing:
        if F <= fric:
            return ST_STUCK, False, dt
        resting = True
    if F <= F_zero and F_old > F_zero and v < 0.0:
        return (ST_SEPARATED if -v >= v_rest_tol else ST_STUCK), resting, dt
    if abs(v) < v_rest_tol and F <= fric + F_rest_tol:
        return ST_STUCK, resting, dt
    if not sep_search:
        dt = min(dt * min(2.0, 0.9 * max(ratio, 1e-12) ** (-1.0 / 3.0)), dt_max)
    return ST_CONTINUE, resting, dt


@njit(cache=True)
def _history(j, dt, f, zeta, phi, Ji, E, B, inv_eta):
    """History part of node j's displacement per unit compliance factor for a trial step:
    zeta + dt/2·inv_eta·f + Σ J_k (f B_k - E_k phi_k) (the load held at f over the step)."""
    acc = zeta[j] + 0.5 * dt * inv_eta * f[j]
    for k in range(Ji.size):
        acc += Ji[k] * (f[j] * B[k] - E[k] * phi[j, k])
    return acc


@njit(cache=True)
def _advance(j, fn, dt, f, zeta, phi, E, B, inv_eta):
    """Accept node j's new load fn: update its fluid term and Dirichlet internal variables."""
    df = fn - f[j]
    zeta[j] += 0.5 * dt * inv_eta * (f[j] + fn)
    for k in range(phi.shape[1]):
        phi[j, k] = E[k] * phi[j, k] + df * B[k]
    f[j] = fn


@njit(cache=True)
def _store(n, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, t, u, v, a, F, c):
    """Write record n of an accepted step."""
    t_rec[n] = t
    u_rec[n] = u
    v_rec[n] = v
    a_rec[n] = a
    F_rec[n] = F
    c_rec[n] = c
