"""Numba kernels of the smooth fitting mode (fixed step sequence; see ``docs/solver.md``).

Private and dumb like :mod:`labqc.solvers._mdr_kernels`: arrays and scalars in, records
written into caller-allocated arrays. Unlike the adaptive kernels nothing here depends
discretely on the parameters: the step sequence is given, no step is rejected, landed or
halved, and the rail friction is integrated exactly across the turning point (its sign
changes inside the step, at the zero of the linearly interpolated velocity, found by a
fixed-point iteration to round-off). Every output is then a continuous and continuously
differentiable function of the material, the velocity and the friction.

The FE kernel (``_run_fe_fixed``) lives in :mod:`labqc.solvers.layer` with the rest of the
FE stack, which loads only for finite specimens; it uses the helpers here.

Each accepted step also records ``psi``, the signed contact depth: the largest overlap of
the impactor with the surface the history alone would leave (``d - min z`` on the MDR line,
``max(d - phi - C h)`` on the FE nodes). It is the instantaneous compliance times the
largest load while in contact and minus the gap after it, so it crosses zero transversally
at separation and the caller locates the separation as its root.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from labqc.solvers._mdr_kernels import _edge, _solve_delta
from labqc.solvers._stepping import _advance, _exp_integrator, _history, _store

ST_SEPARATED = 0
ST_GRID_FULL = 1
ST_OUTPUT_FULL = 2
ST_TIME_LIMIT = 3
ST_STUCK = 4
ST_EDGE = 6
ST_ZONE_FULL = 8
ST_LCP = 9


@njit(cache=True)
def _friction_impulses(fric, dt, s):
    """Friction impulse ∫fs and moment ∫(dt - s') fs ds' over a step whose first ``s``
    seconds move into the specimen (fs = +fric) and the rest out of it (fs = -fric)."""
    imp = fric * (2.0 * s - dt)
    mom = fric * (dt * s - 0.5 * s * s - 0.5 * (dt - s) * (dt - s))
    return imp, mom


@njit(cache=True)
def _split(v, v_new, dt):
    """Time inside the step with positive velocity (linear interpolation of v)."""
    if v <= 0.0:
        return 0.0
    if v_new >= 0.0:
        return dt
    return dt * v / (v - v_new)


@njit(cache=True)
def _friction_done(fric, v, v_new, dt, s):
    """(converged, next split) of the fixed-point iteration for the turning point."""
    if fric <= 0.0:
        return True, s
    s_new = _split(v, v_new, dt)
    return abs(s_new - s) <= 1e-15 * dt, s_new


@njit(cache=True)
def _next_step(n_rec, cap, t, t_limit, grid, kgrid, dt_ext):
    """(status, dt) of the next fixed step: ST_OUTPUT_FULL / ST_TIME_LIMIT to stop, else -1
    and the step from the grid (``dt_ext`` past its end)."""
    if n_rec >= cap:
        return ST_OUTPUT_FULL, 0.0
    if t >= t_limit:
        return ST_TIME_LIMIT, 0.0
    if kgrid + 1 < grid.size:
        return -1, grid[kgrid + 1] - grid[kgrid]
    return -1, dt_ext


@njit(cache=True)
def _record(n, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, psi_rec, t, u, v, F, c, psi, fric, M):
    """Record an accepted step (deceleration with the friction of the final direction)."""
    fs_end = fric if v > 0.0 else -fric
    _store(n, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, t, u, v, (F + fs_end) / M, F, c)
    psi_rec[n] = psi


@njit(cache=True)
def _run_mdr_fixed(g, z, q, phi, zeta, J0, Ji, lam, inv_eta, one_m_nu2, M, fric, dx,
                   n_edge, grid, dt_ext, t_limit, uscale, V,
                   t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, psi_rec, counts):
    """Half-space (MDR) impact on the given step sequence, until the contact has ended.

    ``grid`` holds the step times (grid[0] = 0); after its end steps of ``dt_ext`` follow.
    Records start at index 1 (index 0 is the first touch, filled by the caller). Returns a
    status code; ``counts`` receives [records, Newton iterations, friction iterations].
    """
    n_nodes = g.size
    K = Ji.size
    cap = t_rec.size
    E = np.empty(K)
    B = np.empty(K)
    t = 0.0
    u = 0.0
    v = V
    ac = 0.0  # contact part of the acceleration (-F/M)
    n_rec = 1
    n_touch = 1
    kgrid = 0
    n_newton = 0
    n_fric = 0
    status = ST_SEPARATED
    while True:
        stop, dt = _next_step(n_rec, cap, t, t_limit, grid, kgrid, dt_ext)
        if stop >= 0:
            status = stop
            break
        c0 = one_m_nu2 * _exp_integrator(dt, J0, Ji, lam, inv_eta, E, B)
        for j in range(n_touch):
            z[j] = g[j] + one_m_nu2 * _history(j, dt, q, zeta, phi, Ji, E, B, inv_eta)
        inv_c0 = 1.0 / c0
        base = u + dt * v + 0.25 * dt * dt * ac
        kappa = 0.25 * dt * dt / M
        s = dt if v > 0.0 else 0.0
        d = 0.0
        F = 0.0
        v_new = v
        ac_new = 0.0
        imp = 0.0
        for _ in range(60):
            n_fric += 1
            imp, mom = _friction_impulses(fric, dt, s)
            upred = base - mom / M
            d, F, nit = _solve_delta(z, dx, n_nodes, n_touch, inv_c0, upred, kappa, 0.0,
                                     max(u, upred), uscale)
            n_newton += nit
            ac_new = -F / M
            v_new = v + 0.5 * dt * (ac + ac_new) - imp / M
            done, s = _friction_done(fric, v, v_new, dt, s)
            if done:
                break
        if d - z[n_nodes - 2] > 0.0:
            status = ST_GRID_FULL
            break
        if n_edge < n_nodes and d - z[n_edge] > 0.0:
            status = ST_EDGE
            break
        if v <= 0.0 and v_new > 0.0:
            status = ST_STUCK  # the rebound reversed: friction beat the contact force
            break
        # signed contact depth against the surface the history leaves
        zmin = z[0]
        for j in range(1, min(n_touch + 1, n_nodes)):
            if z[j] < zmin:
                zmin = z[j]
        psi = d - zmin
        # --- accept -------------------------------------------------------------------------
        new_touch = n_touch
        for j in range(n_nodes):
            sj = d - z[j]
            if sj > 0.0:
                qn = sj * inv_c0
                if j >= new_touch:
                    new_touch = j + 1
            else:
                if j >= n_touch:
                    if j >= new_touch:
                        break
                qn = 0.0
            _advance(j, qn, dt, q, zeta, phi, E, B, inv_eta)
        n_touch = min(new_touch + 1, n_nodes)
        t += dt
        kgrid += 1
        F_old = F_rec[n_rec - 1]
        u = d
        v = v_new
        ac = ac_new
        crad, _ = _edge(z, dx, n_nodes, d)
        _record(n_rec, t_rec, u_rec, v_rec, a_rec, F_rec, c_rec, psi_rec, t, u, v, F, crad,
                psi, fric, M)
        n_rec += 1
        if F <= 0.0 and F_old > 0.0 and v < 0.0:
            status = ST_SEPARATED
            break
    counts[0] = n_rec
    counts[1] = n_newton
    counts[2] = n_fric
    return status
