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
def _trials(r, J, q, lo, hi, mu, factors, gn_tol, cost, xtol, trials, mus):
    """Trial points of one LM iteration for every damping factor.

    Normal equations of the free parameters (a parameter at a bound whose descent points
    outward is held), scaled by their diagonal D, one eigendecomposition; step(mu) =
    -(Af + mu·diag(D))⁻¹ g, projected onto [lo, hi]. Writes ``trials`` (n_mu, n) and
    ``mus`` (n_mu); returns one of the codes above.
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
    if nf == 0:
        return NO_FREE
    idx = np.empty(nf, np.int64)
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
    ds = np.empty(nf)
    for a in range(nf):
        ds[a] = np.sqrt(max(A[a, a], 1e-12 * max(dmax, 1e-300)))
    As = np.empty((nf, nf))
    for a in range(nf):
        for b in range(nf):
            As[a, b] = A[a, b] / (ds[a] * ds[b])
    for a in range(nf):
        for b in range(nf):
            if not np.isfinite(As[a, b]):
                return BAD_MODEL
    w, V = np.linalg.eigh(As)
    for a in range(nf):
        if not np.isfinite(w[a]):
            return BAD_MODEL
    bvec = np.zeros(nf)
    for a in range(nf):
        s = 0.0
        for c in range(nf):
            s += V[c, a] * g[idx[c]] / ds[c]
        bvec[a] = s
    if gn_tol > 0.0:
        left = 0.0
        for a in range(nf):
            left += bvec[a] * bvec[a] / max(w[a], 1e-12)
        if 0.0 <= left < gn_tol * (1.0 + cost):
            return GN_DONE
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
    for j in range(n):
        if abs(trials[0, j] - q[j]) > xtol * max(1.0, abs(q[j])):
            return TRIALS
    return NEGLIGIBLE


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
