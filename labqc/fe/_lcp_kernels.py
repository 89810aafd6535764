"""Numba kernels of the contact linear complementarity problem (private, arrays only)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _cholesky(L, m):
    """In-place lower Cholesky factor of L[:m, :m] (upper part ignored). False if not SPD."""
    for j in range(m):
        s = L[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            return False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return True


@njit(cache=True)
def _forward_backward(L, b, k, y, out):
    """out[:k] = (L L^T)^-1 b[:k] for the lower factor L[:k, :k] (y: work array)."""
    for i in range(k):
        s = b[i]
        for j in range(i):
            s -= L[i, j] * y[j]
        y[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, k):
            s -= L[j, i] * out[j]
        out[i] = s / L[i, i]


@njit(cache=True)
def _solve_passive(A, q, passive, x):
    """x_P = -A_PP^{-1} q_P, x_Z = 0 (Cholesky). Returns False if A_PP is not SPD."""
    n = q.size
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        x[i] = 0.0
        if passive[i]:
            idx[m] = i
            m += 1
    if m == 0:
        return True
    L = np.empty((m, m))
    for a in range(m):
        for b in range(m):
            L[a, b] = A[idx[a], idx[b]]
    if not _cholesky(L, m):
        return False
    b = np.empty(m)
    for i in range(m):
        b[i] = -q[idx[i]]
    y = np.empty(m)
    sol = np.empty(m)
    _forward_backward(L, b, m, y, sol)
    for i in range(m):
        x[idx[i]] = sol[i]
    return True


@njit(cache=True)
def _leading_factors(C):
    """Factors for :func:`_lcp_bpp_rank1`: the Cholesky factor L of C (lower) and, for every
    leading block k, W[k-1, :k] = C[:k, :k]^-1 1 and sw[k-1] = 1^T C[:k, :k]^-1 1 (the
    leading blocks of L are the Cholesky factors of the leading blocks of C)."""
    m = C.shape[0]
    L = C.copy()
    _cholesky(L, m)
    W = np.zeros((m, m))
    sw = np.zeros(m)
    ones = np.ones(m)
    y = np.empty(m)
    for kk in range(1, m + 1):
        _forward_backward(L, ones, kk, y, W[kk - 1])
        acc = 0.0
        for i in range(kk):
            acc += W[kk - 1, i]
        sw[kk - 1] = acc
    return L, W, sw


@njit(cache=True)
def _solve_leading(L, W, sw, c0, kappa, q, k, x):
    """x[:k] = -(c0 C_kk + kappa 1 1^T)^-1 q[:k] by the stored factor of C_kk and
    Sherman-Morrison (O(k^2) instead of a new O(k^3) Cholesky); x[k:] = 0."""
    n = q.size
    for i in range(n):
        x[i] = 0.0
    if k == 0:
        return
    b = np.empty(k)
    for i in range(k):
        b[i] = -q[i]
    _forward_backward(L, b, k, np.empty(k), x)
    r = kappa / c0
    acc = 0.0
    for i in range(k):
        acc += x[i]
    f = r * acc / (1.0 + r * sw[k - 1])
    for i in range(k):
        x[i] = (x[i] - f * W[k - 1, i]) / c0


@njit(cache=True)
def _lcp_bpp(A, q, passive, x, w, rtol, maxit):
    """Solve the LCP  x >= 0, w = A x + q >= 0, x.w = 0  for symmetric positive-definite A.

    Block principal pivoting (Judice & Pires 1994; Kim & Park 2011) with the single-index
    fallback of Murty after three non-improving block exchanges, which makes it finite for
    P-matrices. ``passive`` (bool, in/out) is the initial guess of the set ``x > 0`` (warm
    start) and holds the final one. ``x`` and ``w`` are outputs. Returns the number of
    iterations, or -1 if ``maxit`` was reached, -2 if a principal submatrix was not SPD.
    """
    E = np.zeros((0, 0))
    return _lcp_bpp_rank1(A, q, passive, x, w, rtol, maxit, E, E, np.zeros(0), 1.0, 0.0)


@njit(cache=True)
def _lcp_bpp_rank1(A, q, passive, x, w, rtol, maxit, L, W, sw, c0, kappa):
    """:func:`_lcp_bpp` for A = c0 C + kappa 1 1^T with the factors of C from
    :func:`_leading_factors` (L empty: none). A leading passive set {0..k-1} (the usual
    contact disc) is solved from the stored factor in O(k^2); any other by a new Cholesky."""
    n = q.size
    fast = L.shape[0] >= n
    qscale = 0.0
    for i in range(n):
        qscale = max(qscale, abs(q[i]))
    if qscale == 0.0:
        for i in range(n):
            x[i] = 0.0
            w[i] = 0.0
            passive[i] = False
        return 0
    best = n + 1
    chances = 3
    for it in range(1, maxit + 1):
        lead = 0
        if fast:
            while lead < n and passive[lead]:
                lead += 1
            for i in range(lead, n):
                if passive[i]:
                    lead = -1
                    break
        if lead >= 0 and fast:
            _solve_leading(L, W, sw, c0, kappa, q, lead, x)
        elif not _solve_passive(A, q, passive, x):
            return -2
        xscale = 0.0
        for i in range(n):
            xscale = max(xscale, abs(x[i]))
        for i in range(n):
            s = q[i]
            for j in range(n):
                if passive[j]:
                    s += A[i, j] * x[j]
            w[i] = 0.0 if passive[i] else s
        tol_x = rtol * xscale
        tol_w = rtol * qscale
        ninf = 0
        last = -1
        for i in range(n):
            if (passive[i] and x[i] < -tol_x) or ((not passive[i]) and w[i] < -tol_w):
                ninf += 1
                last = i
        if ninf == 0:
            for i in range(n):
                if x[i] < 0.0:
                    x[i] = 0.0
                if w[i] < 0.0:
                    w[i] = 0.0
            return it
        if ninf < best:
            best = ninf
            chances = 3
            full = True
        elif chances > 0:
            chances -= 1
            full = True
        else:
            full = False
        if full:
            for i in range(n):
                if (passive[i] and x[i] < -tol_x) or ((not passive[i]) and w[i] < -tol_w):
                    passive[i] = not passive[i]
        else:
            passive[last] = not passive[last]
    return -1
