"""Numba kernels of the batched Levenberg-Marquardt (``labqc.identify.lm``).

Small, private, arrays and scalars only; the orchestration (which starts are active, the
look-ups, acceptance) stays in Python. Per iteration and start, the Python version spent
~150 µs in some thirty numpy calls on 3-vectors; these do the same arithmetic in a few µs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: _trials return codes
TRIALS = 0  # trial points written
NO_FREE = 1  # every parameter held at a bound
GN_DONE = 2  # the Gauss-Newton model predicts less than gn_tol·(1 + cost) left
NEGLIGIBLE = 3  # the smallest-damping step is below xtol
BAD_MODEL = 4  # the normal matrix has no finite eigendecomposition


@njit(cache=True)
def _normal_equations(r, J, q, lo, hi, gn_tol, cost, bvec):
    """The part of an LM iteration shared by both step kinds.

    Gradient g = Jᵀr; the free parameters (a parameter at a bound whose descent points
    outward is held); their normal matrix scaled by its diagonal D (floored at 1e-12 of
    the largest) and its eigendecomposition As = V diag(w) Vᵀ; bvec = Vᵀ D⁻¹ g (first nf
    entries). Returns (code, idx, ds, w, V): code TRIALS to go on, else NO_FREE, BAD_MODEL
    or GN_DONE (the Gauss-Newton model predicts less than gn_tol·(1 + cost) left to gain).
    """
    n = q.size
    m = r.size
    g = np.zeros(n)
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, j] * r[i]
        g[j] = s
    free = np.empty(n, np.bool_)
    nf = 0
    for j in range(n):
        span = max(hi[j] - lo[j], 1e-300)
        held = ((q[j] - lo[j] <= 1e-12 * span) and g[j] > 0.0) or (
            (hi[j] - q[j] <= 1e-12 * span) and g[j] < 0.0)
        free[j] = not held
        if not held:
            nf += 1
    idx = np.empty(nf, np.int64)
    ds = np.empty(nf)
    w = np.empty(nf)
    V = np.empty((nf, nf))
    if nf == 0:
        return NO_FREE, idx, ds, w, V
    k = 0
    for j in range(n):
        if free[j]:
            idx[k] = j
            k += 1
    A = np.empty((nf, nf))
    for a in range(nf):
        for b in range(nf):
            s = 0.0
            ja, jb = idx[a], idx[b]
            for i in range(m):
                s += J[i, ja] * J[i, jb]
            A[a, b] = s
    dmax = 0.0
    for a in range(nf):
        dmax = max(dmax, A[a, a])
    for a in range(nf):
        ds[a] = np.sqrt(max(A[a, a], 1e-12 * max(dmax, 1e-300)))
    As = np.empty((nf, nf))
    for a in range(nf):
        for b in range(nf):
            As[a, b] = A[a, b] / (ds[a] * ds[b])
            if not np.isfinite(As[a, b]):
                return BAD_MODEL, idx, ds, w, V
    w, V = np.linalg.eigh(As)
    for a in range(nf):
        if not np.isfinite(w[a]):
            return BAD_MODEL, idx, ds, w, V
    left = 0.0
    for a in range(nf):
        s = 0.0
        for c in range(nf):
            s += V[c, a] * g[idx[c]] / ds[c]
        bvec[a] = s
        left += s * s / max(w[a], 1e-12)
    if gn_tol > 0.0 and 0.0 <= left < gn_tol * (1.0 + cost):
        return GN_DONE, idx, ds, w, V
    return TRIALS, idx, ds, w, V


@njit(cache=True)
def _negligible(trials, q, xtol):
    """TRIALS if the smallest-damping trial moves some parameter by more than xtol (relative
    to max(1, |q|)), else NEGLIGIBLE."""
    for j in range(q.size):
        if abs(trials[0, j] - q[j]) > xtol * max(1.0, abs(q[j])):
            return TRIALS
    return NEGLIGIBLE


@njit(cache=True)
def _trials(r, J, q, lo, hi, mu, factors, gn_tol, cost, xtol, trials, mus):
    """Trial points of one LM iteration for every damping factor.

    Normal equations of the free parameters (a parameter at a bound whose descent points
    outward is held), scaled by their diagonal D, one eigendecomposition; step(mu) =
    -(Af + mu·diag(D))⁻¹ g, projected onto [lo, hi]. Writes ``trials`` (n_mu, n) and
    ``mus`` (n_mu); returns one of the codes above.
    """
    n = q.size
    bvec = np.empty(n)
    code, idx, ds, w, V = _normal_equations(r, J, q, lo, hi, gn_tol, cost, bvec)
    if code != TRIALS:
        return code
    nf = idx.size
    for t in range(factors.size):
        mu_t = max(mu * factors[t], 1e-12)
        mus[t] = mu_t
        for j in range(n):
            trials[t, j] = q[j]
        for c in range(nf):
            s = 0.0
            for a in range(nf):
                s += V[c, a] * bvec[a] / (w[a] + mu_t)
            j = idx[c]
            v = q[j] - s / ds[c]
            trials[t, j] = min(max(v, lo[j]), hi[j])
    return _negligible(trials, q, xtol)


@njit(cache=True)
def _jacobian_points(qs, H, Q):
    """Rows of one look-up batch: each trial point, then its n forward-difference points
    (steps H = 1e-6·max(1, |q|)). qs (k, n); writes H (k, n) and Q (k·(n+1), n)."""
    k, n = qs.shape
    for t in range(k):
        for j in range(n):
            H[t, j] = 1e-6 * max(1.0, abs(qs[t, j]))
            Q[t, j] = qs[t, j]
    for t in range(k):
        for d in range(n):
            row = k + t * n + d
            for j in range(n):
                Q[row, j] = qs[t, j]
            Q[row, d] = qs[t, d] + H[t, d]


@njit(cache=True)
def _jacobians(R, H, Js):
    """Forward-difference Jacobians Js (k, n_res, n) from the batch residuals R."""
    k, n = H.shape
    nr = R.shape[1]
    for t in range(k):
        for d in range(n):
            row = k + t * n + d
            h = H[t, d]
            for i in range(nr):
                Js[t, i, d] = (R[row, i] - R[t, i]) / h


# -- second-order steps: a quadratic model of the residuals -----------------------------------


@njit(cache=True)
def _stencil_points(qs, hrel, H, Q):
    """Look-up rows of the second-order stencil of every trial point.

    For each of the k rows of ``qs`` (k, n), a block of ``1 + 2n + n(n-1)/2`` rows of Q: the
    point, the points one and two steps along each axis, and one step along each pair of
    axes (steps H = hrel·max(1, |q|), written to H (k, n)). From them
    :func:`_derivatives` takes the Jacobian (second-order forward differences) and the
    Hessian of every residual.
    """
    k, n = qs.shape
    ns = 1 + 2 * n + (n * (n - 1)) // 2
    for t in range(k):
        b = t * ns
        for j in range(n):
            H[t, j] = hrel * max(1.0, abs(qs[t, j]))
        for row in range(ns):
            for j in range(n):
                Q[b + row, j] = qs[t, j]
        for d in range(n):
            Q[b + 1 + d, d] += H[t, d]
            Q[b + 1 + n + d, d] += 2.0 * H[t, d]
        row = b + 1 + 2 * n
        for i in range(n):
            for j in range(i + 1, n):
                Q[row, i] += H[t, i]
                Q[row, j] += H[t, j]
                row += 1


@njit(cache=True)
def _derivatives(R, H, r, J, Hs):
    """Residuals r (k, m), Jacobians J (k, m, n) and Hessians Hs (k, m, n, n) from the
    stencil residuals R (k·ns, m) of :func:`_stencil_points`.

    J: (-r(q+2h) + 4 r(q+h) - 3 r(q)) / 2h (error O(h²)); diagonal of Hs: (r(q+2h) -
    2 r(q+h) + r(q)) / h²; off-diagonal: (r(q+h_i+h_j) - r(q+h_i) - r(q+h_j) + r(q)) /
    (h_i h_j) (errors O(h)).
    """
    k, n = H.shape
    m = R.shape[1]
    ns = 1 + 2 * n + (n * (n - 1)) // 2
    for t in range(k):
        b = t * ns
        for i in range(m):
            r0 = R[b, i]
            r[t, i] = r0
            for d in range(n):
                h = H[t, d]
                r1 = R[b + 1 + d, i]
                r2 = R[b + 1 + n + d, i]
                J[t, i, d] = (-r2 + 4.0 * r1 - 3.0 * r0) / (2.0 * h)
                Hs[t, i, d, d] = (r2 - 2.0 * r1 + r0) / (h * h)
            row = b + 1 + 2 * n
            for a in range(n):
                for c in range(a + 1, n):
                    v = (R[row, i] - R[b + 1 + a, i] - R[b + 1 + c, i] + r0) / (
                        H[t, a] * H[t, c])
                    Hs[t, i, a, c] = v
                    Hs[t, i, c, a] = v
                    row += 1


@njit(cache=True)
def _model(r, J, Hs, d, mv, Jm):
    """Quadratic model of the residuals at step d: mv = r + J d + ½ dᵀHs d and its
    Jacobian Jm = J + Hs d."""
    m, n = J.shape
    for i in range(m):
        s = r[i]
        for a in range(n):
            ja = J[i, a]
            hd = 0.0
            for c in range(n):
                hd += Hs[i, a, c] * d[c]
            s += (ja + 0.5 * hd) * d[a]
            Jm[i, a] = ja + hd
        mv[i] = s


@njit(cache=True)
def _model_objective(r, J, Hs, d, mv, Jm, idx, ds, mu):
    """The damped model objective |mv|² + mu |D d|² at step d (mv, Jm: :func:`_model`)."""
    _model(r, J, Hs, d, mv, Jm)
    obj = 0.0
    for i in range(mv.size):
        obj += mv[i] * mv[i]
    for a in range(idx.size):
        sd = ds[a] * d[idx[a]]
        obj += mu * sd * sd
    return obj


@njit(cache=True)
def _solve(M, b):
    """(True, x) with M x = b, or (False, b) if M is singular."""
    try:
        return True, np.linalg.solve(M, b)
    except Exception:  # numba: LinAlgError of a singular matrix
        return False, b


@njit(cache=True)
def _trials2(r, J, Hs, q, lo, hi, mu, factors, gn_tol, cost, xtol, inner, trials, mus):
    """Trial points of one second-order LM iteration for every damping factor.

    The same free set, scaling, stop tests and return codes as :func:`_trials`, but each
    step minimises the damped quadratic model |r + J d + ½ dᵀHs d|² + mu |D d|² (Gauss-Newton
    iterations on the model, at most ``inner``, projected onto the box; the first is the
    linear LM step; the best iterate is kept). Along a curved valley the quadratic model
    follows the bend, so a step goes several times further than the linear one before the
    model fails.
    """
    n = q.size
    m = r.size
    for i in range(m):
        for a in range(n):
            for c in range(n):
                if not np.isfinite(Hs[i, a, c]):
                    return BAD_MODEL
    bvec = np.empty(n)
    code, idx, ds, _, _ = _normal_equations(r, J, q, lo, hi, gn_tol, cost, bvec)
    if code != TRIALS:
        return code
    nf = idx.size
    d = np.zeros(n)
    best = np.zeros(n)
    mv = np.empty(m)
    Jm = np.empty((m, n))
    M = np.empty((nf, nf))
    rhs = np.empty(nf)
    for t in range(factors.size):
        mu_t = max(mu * factors[t], 1e-12)
        mus[t] = mu_t
        d[:] = 0.0
        best[:] = 0.0
        best_obj = np.inf
        for it in range(inner + 1):
            obj = _model_objective(r, J, Hs, d, mv, Jm, idx, ds, mu_t)
            if obj < best_obj:
                best_obj = obj
                best[:] = d
            if it == inner:
                break
            # damped Gauss-Newton step on the model, in the scaled free variables
            ok = True
            for a in range(nf):
                ja = idx[a]
                s = 0.0
                for i in range(m):
                    s += Jm[i, ja] * mv[i]
                rhs[a] = -(s / ds[a] + mu_t * ds[a] * d[ja])
                for b in range(nf):
                    jb = idx[b]
                    s = 0.0
                    for i in range(m):
                        s += Jm[i, ja] * Jm[i, jb]
                    M[a, b] = s / (ds[a] * ds[b])
                    ok = ok and np.isfinite(M[a, b])
                M[a, a] += mu_t
                ok = ok and np.isfinite(rhs[a])
            if not ok:
                break
            ok, y = _solve(M, rhs)
            if not ok:
                break
            moved = 0.0
            for a in range(nf):
                j = idx[a]
                v = min(max(q[j] + d[j] + y[a] / ds[a], lo[j]), hi[j])
                moved = max(moved, abs(v - q[j] - d[j]))
                d[j] = v - q[j]
            if moved <= 1e-2 * xtol:  # converged: the last iterate is the model's minimum
                obj = _model_objective(r, J, Hs, d, mv, Jm, idx, ds, mu_t)
                if obj < best_obj:
                    best[:] = d
                break
        for j in range(n):
            trials[t, j] = q[j] + best[j]
    return _negligible(trials, q, xtol)
