"""Numba kernels of the master-curve interpolation (private; see :mod:`labqc.library.interp`).

Tensor-product interpolation on a grid with up to three "smooth" axes (a1, a2, a3; an axis
of length 1 is inert) and the x axis (log10 Pi_tau_theta):

* along x: cubic Hermite with precomputed (PCHIP, monotone) node slopes;
* along a1, a2, a3: a not-a-knot cubic spline through the valid run of nodes that contains
  the query's interval (3 nodes: the parabola; 2 nodes: the line). Invalid (NaN) nodes
  split the runs, so a no-rebound region only affects the cells that touch it.

All arrays are float64 and C-contiguous; outputs are allocated by the caller.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__: list[str] = []  # private module


@njit(cache=True)
def _locate(c, q):
    """Index j of the interval [c[j], c[j+1]] containing q (clamped to the grid)."""
    n = c.size
    if n < 2:
        return 0
    j = np.searchsorted(c, q, side="right") - 1
    if j < 0:
        j = 0
    if j > n - 2:
        j = n - 2
    return j


@njit(cache=True)
def _hermite(t, h, f0, f1, s0, s1):
    t2 = t * t
    t3 = t2 * t
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * f0 + (t3 - 2.0 * t2 + t) * h * s0
            + (-2.0 * t3 + 3.0 * t2) * f1 + (t3 - t2) * h * s1)


@njit(cache=True)
def _spline_slopes(c, f, lo, hi, s, sub, diag, sup, rhs):
    """Slopes s[lo..hi] of the not-a-knot cubic spline through (c, f)[lo..hi] (scipy's
    CubicSpline(bc_type='not-a-knot') conventions: 2 nodes -> line, 3 -> parabola)."""
    n = hi - lo + 1
    if n == 2:
        d = (f[hi] - f[lo]) / (c[hi] - c[lo])
        s[lo] = d
        s[hi] = d
        return
    if n == 3:
        x0, x1, x2 = c[lo], c[lo + 1], c[lo + 2]
        d0 = (f[lo + 1] - f[lo]) / (x1 - x0)
        d1 = (f[lo + 2] - f[lo + 1]) / (x2 - x1)
        f012 = (d1 - d0) / (x2 - x0)
        s[lo] = d0 + f012 * (x0 - x1)
        s[lo + 1] = d0 + f012 * (x1 - x0)
        s[lo + 2] = d0 + f012 * (2.0 * x2 - x0 - x1)
        return
    # tridiagonal system for the slopes (rows 0 and n-1: not-a-knot conditions)
    for k in range(n):
        i = lo + k
        if k == 0:
            dx0 = c[lo + 1] - c[lo]
            dx1 = c[lo + 2] - c[lo + 1]
            m0 = (f[lo + 1] - f[lo]) / dx0
            m1 = (f[lo + 2] - f[lo + 1]) / dx1
            sub[k] = 0.0
            diag[k] = dx1
            sup[k] = dx0 + dx1
            rhs[k] = ((dx0 + 2.0 * (dx0 + dx1)) * dx1 * m0 + dx0 * dx0 * m1) / (dx0 + dx1)
        elif k == n - 1:
            dxa = c[hi - 1] - c[hi - 2]
            dxb = c[hi] - c[hi - 1]
            ma = (f[hi - 1] - f[hi - 2]) / dxa
            mb = (f[hi] - f[hi - 1]) / dxb
            sub[k] = dxa + dxb
            diag[k] = dxa
            sup[k] = 0.0
            rhs[k] = (dxb * dxb * ma + (2.0 * (dxa + dxb) + dxb) * dxa * mb) / (dxa + dxb)
        else:
            dxa = c[i] - c[i - 1]
            dxb = c[i + 1] - c[i]
            ma = (f[i] - f[i - 1]) / dxa
            mb = (f[i + 1] - f[i]) / dxb
            sub[k] = dxb
            diag[k] = 2.0 * (dxa + dxb)
            sup[k] = dxa
            rhs[k] = 3.0 * (dxb * ma + dxa * mb)
    # Thomas algorithm (the eliminated diagonal stays positive for increasing nodes)
    for k in range(1, n):
        w = sub[k] / diag[k - 1]
        diag[k] -= w * sup[k - 1]
        rhs[k] -= w * rhs[k - 1]
    s[hi] = rhs[n - 1] / diag[n - 1]
    for k in range(n - 2, -1, -1):
        s[lo + k] = (rhs[k] - sup[k] * s[lo + k + 1]) / diag[k]


@njit(cache=True)
def _spline_valid(c, f, j, q, s, sub, diag, sup, rhs):
    """Spline value at q (in interval j) through the run of finite f around [j, j+1]."""
    n = c.size
    if n == 1:
        return f[0]
    if np.isnan(f[j]) or np.isnan(f[j + 1]):
        return np.nan
    lo = j
    while lo > 0 and not np.isnan(f[lo - 1]):
        lo -= 1
    hi = j + 1
    while hi < n - 1 and not np.isnan(f[hi + 1]):
        hi += 1
    _spline_slopes(c, f, lo, hi, s, sub, diag, sup, rhs)
    h = c[j + 1] - c[j]
    return _hermite((q - c[j]) / h, h, f[j], f[j + 1], s[j], s[j + 1])


@njit(cache=True)
def _contract(c, f, w, j, q, s, sub, diag, sup, rhs):
    """Spline value at q through the valid run of f around interval j: the dot product with
    the full-axis weights ``w`` when every node is valid, else :func:`_spline_valid`."""
    n = f.size
    dot = 0.0
    for k in range(n):
        v = f[k]
        if np.isnan(v):
            return _spline_valid(c, f, j, q, s, sub, diag, sup, rhs)
        dot += w[k] * v
    return dot


@njit(cache=True)
def _spline_work(n):
    """Work arrays of the spline routines for axes of up to n nodes: s, sub, diag, sup, rhs
    and f (f zeroed)."""
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.zeros(n))


@njit(cache=True)
def _slope_matrix(c, S):
    """S (n x n): node slopes of the not-a-knot spline through (c, f) are S @ f."""
    n = c.size
    if n < 2:
        return
    s, sub, diag, sup, rhs, f = _spline_work(n)
    for k in range(n):
        f[:] = 0.0
        f[k] = 1.0
        _spline_slopes(c, f, 0, n - 1, s, sub, diag, sup, rhs)
        for i in range(n):
            S[i, k] = s[i]


@njit(cache=True)
def _weights(c, S, j, q, w):
    """Weights w (n) of the node values in the spline's value at q (interval j)."""
    n = c.size
    if n == 1:
        w[0] = 1.0
        return
    h = c[j + 1] - c[j]
    t = (q - c[j]) / h
    t2 = t * t
    t3 = t2 * t
    a10 = h * (t3 - 2.0 * t2 + t)
    a11 = h * (t3 - t2)
    for k in range(n):
        w[k] = a10 * S[j, k] + a11 * S[j + 1, k]
    w[j] += 2.0 * t3 - 3.0 * t2 + 1.0
    w[j + 1] += -2.0 * t3 + 3.0 * t2


#: longest axis whose validity patterns are cached (2**n entries); longer axes contract
#: each response separately where nodes are missing
_MAX_CACHED_AXIS = 12


@njit(cache=True)
def _run_weights(c, mask, j, q, w, s, sub, diag, sup, rhs, f, Sr, done):
    """Weights w (n) of the spline through the run of valid nodes (bit k of ``mask``) around
    interval j, at q: the spline is linear in the node values, so w_k is its value for the
    unit vector e_k. Returns False (no value) if node j or j+1 is invalid.

    The run's slope matrix (slopes = Sr[lo, hi] @ f, as :func:`_slope_matrix` for the run)
    is computed once per run [lo, hi] and kept in ``Sr`` (n, n, n, n) where ``done[lo,
    hi]`` is set (a kernel call passes the same arrays for every query); then the weights
    cost what :func:`_weights` costs."""
    n = c.size
    if not ((mask >> j) & 1 and (mask >> (j + 1)) & 1):
        return False
    lo = j
    while lo > 0 and (mask >> (lo - 1)) & 1:
        lo -= 1
    hi = j + 1
    while hi < n - 1 and (mask >> (hi + 1)) & 1:
        hi += 1
    if not done[lo, hi]:
        for k in range(n):
            f[k] = 0.0
        for k in range(lo, hi + 1):
            f[k] = 1.0
            _spline_slopes(c, f, lo, hi, s, sub, diag, sup, rhs)
            for i in range(lo, hi + 1):
                Sr[lo, hi, i, k] = s[i]
            f[k] = 0.0
        done[lo, hi] = True
    h = c[j + 1] - c[j]
    t = (q - c[j]) / h
    t2 = t * t
    t3 = t2 * t
    a10 = h * (t3 - 2.0 * t2 + t)
    a11 = h * (t3 - t2)
    for k in range(n):
        w[k] = 0.0
    for k in range(lo, hi + 1):
        w[k] = a10 * Sr[lo, hi, j, k] + a11 * Sr[lo, hi, j + 1, k]
    w[j] += 2.0 * t3 - 3.0 * t2 + 1.0
    w[j + 1] += -2.0 * t3 + 3.0 * t2
    return True


@njit(cache=True)
def _run_cache(n):
    """Empty cache of run slope matrices for an axis of n nodes (see :func:`_run_weights`;
    one node per axis of more than ``_MAX_CACHED_AXIS`` nodes, which do not use it)."""
    m = n if n <= _MAX_CACHED_AXIS else 1
    return np.empty((m, m, m, m)), np.zeros((m, m), np.bool_)


@njit(cache=True)
def _contract_rows(c, w_full, j, q, F, out, wc, stamp, qid, s, sub, diag, sup, rhs, f, Sr,
                   done):
    """out[m, r] = spline along the axis of F[m, :, r] at q (interval j), for each row m.

    A row whose nodes are all valid uses the full-axis weights ``w_full``; one with invalid
    nodes (the same for every response r, as the tables store them) uses the weights of its
    valid run, computed once per query and validity pattern (cache ``wc[mask]``, valid while
    ``stamp[mask] == qid``); a row whose validity differs between responses is contracted
    response by response (:func:`_contract`)."""
    nrow, n, R = F.shape
    cacheable = n <= _MAX_CACHED_AXIS
    for m in range(nrow):
        mask = 0
        uniform = True
        complete = True
        for k in range(n):
            nan0 = np.isnan(F[m, k, 0])
            for r in range(1, R):
                if np.isnan(F[m, k, r]) != nan0:
                    uniform = False
            if nan0:
                complete = False
            elif cacheable:
                mask |= 1 << k
        if not complete and not (uniform and cacheable):
            for r in range(R):
                for k in range(n):
                    f[k] = F[m, k, r]
                out[m, r] = _contract(c, f[:n], w_full, j, q, s, sub, diag, sup, rhs)
            continue
        if complete:
            for r in range(R):
                acc = 0.0
                for k in range(n):
                    acc += w_full[k] * F[m, k, r]
                out[m, r] = acc
            continue
        if stamp[mask] != qid:
            stamp[mask] = qid
            if not _run_weights(c, mask, j, q, wc[mask], s, sub, diag, sup, rhs, f, Sr,
                                done):
                wc[mask, 0] = np.nan
        if np.isnan(wc[mask, 0]):
            for r in range(R):
                out[m, r] = np.nan
            continue
        for r in range(R):
            acc = 0.0
            for k in range(n):
                if (mask >> k) & 1:
                    acc += wc[mask, k] * F[m, k, r]
            out[m, r] = acc


@njit(cache=True)
def _cells(V, Dx, C):
    """The kernel's cell layout: C[i] = (V[i], Dx[i], V[i + 1], Dx[i + 1]) for every x cell i
    (V, Dx: (nx, n1, n2, n3, R); C: (nx - 1, 4, n1, n2, n3, R))."""
    nx = V.shape[0]
    for i in range(nx - 1):
        C[i, 0] = V[i]
        C[i, 1] = Dx[i]
        C[i, 2] = V[i + 1]
        C[i, 3] = Dx[i + 1]


@njit(cache=True)
def _contract_cells(c, S, q, C, out):
    """Fix the last smooth axis (nodes c, slope matrix S) at q, cell by cell.

    C (nc, 4, M, n, R): the cell layout of :func:`_cells` with the other smooth axes
    flattened to M and the contracted axis next; out (nc, 4, M, R). In x cell i a column's
    Hermite values along x are valid at the nodes valid at both ends of the cell; the
    kernel's valid-run spline along the axis through those nodes is linear in them, so its
    weights (the full-axis ones for a complete column, :func:`_run_weights` otherwise, NaN
    if the query's interval is not in a run) applied to the four cell arrays give the same
    value as contracting after the Hermite step (to rounding) -- in every cell, including
    those next to missing nodes. Axes of more than ``_MAX_CACHED_AXIS`` nodes: False, out
    untouched (the caller keeps the full table for cells with missing nodes)."""
    nc, _, M, n, R = C.shape
    if n > _MAX_CACHED_AXIS:
        return False
    j = _locate(c, q)
    w_full = np.empty(n)
    _weights(c, S, j, q, w_full)
    w = np.empty(n)
    s, sub, diag, sup, rhs, f = _spline_work(n)
    Sr, done = _run_cache(n)
    for i in range(nc):
        for m in range(M):
            mask = 0
            for k in range(n):
                ok = True
                for e in range(4):
                    for r in range(R):
                        if np.isnan(C[i, e, m, k, r]):
                            ok = False
                if ok:
                    mask |= 1 << k
            if mask == (1 << n) - 1:
                for k in range(n):
                    w[k] = w_full[k]
            elif n == 1 or not _run_weights(c, mask, j, q, w, s, sub, diag, sup, rhs, f,
                                            Sr, done):
                for e in range(4):
                    for r in range(R):
                        out[i, e, m, r] = np.nan
                continue
            for e in range(4):
                for r in range(R):
                    acc = 0.0
                    for k in range(n):
                        if (mask >> k) & 1:
                            acc += w[k] * C[i, e, m, k, r]
                    out[i, e, m, r] = acc
    return True


@njit(cache=True)
def _interp(c1, c2, c3, S1, S2, S3, cx, C, q1, q2, q3, qx, out):
    """Interpolate the table in cell layout C (nx - 1, 4, n1, n2, n3, R; :func:`_cells`) at
    the N queries into out (N, R).

    Cell-major, so that the nodes a query needs (both ends of its x cell with their slopes,
    every node of the smooth axes) lie together in memory.

    S1..S3 are the spline slope matrices of the smooth axes (:func:`_slope_matrix`). Where
    every column is valid at the query's x cell, the value is the weighted sum of the
    columns' Hermite values (fast path); otherwise each axis is contracted with a spline
    through the valid run of nodes around the query (:func:`_spline_valid`).
    """
    _, _, n1, n2, n3, R = C.shape
    nmax = max(n1, max(n2, max(n3, 2)))
    P = np.empty((n1, n2, n3, R))
    Q = np.empty((n1, n2, R))
    S = np.empty((n1, R))
    s, sub, diag, sup, rhs, f = _spline_work(nmax)
    w1 = np.empty(n1)
    w2 = np.empty(n2)
    w3 = np.empty(n3)
    acc = np.empty(R)
    # valid-run weights per axis and validity pattern, recomputed once per query
    z1 = (1 << n1) if n1 <= _MAX_CACHED_AXIS else 1
    z2 = (1 << n2) if n2 <= _MAX_CACHED_AXIS else 1
    z3 = (1 << n3) if n3 <= _MAX_CACHED_AXIS else 1
    wc1 = np.empty((z1, n1))
    wc2 = np.empty((z2, n2))
    wc3 = np.empty((z3, n3))
    st1 = np.full(z1, -1)
    st2 = np.full(z2, -1)
    st3 = np.full(z3, -1)
    Sr1, dn1 = _run_cache(n1)
    Sr2, dn2 = _run_cache(n2)
    Sr3, dn3 = _run_cache(n3)
    for q in range(qx.size):
        i = _locate(cx, qx[q])
        h = cx[i + 1] - cx[i]
        t = (qx[q] - cx[i]) / h
        j1 = _locate(c1, q1[q])
        j2 = _locate(c2, q2[q])
        j3 = _locate(c3, q3[q])
        t2 = t * t
        t3 = t2 * t
        h00 = 2.0 * t3 - 3.0 * t2 + 1.0
        h10 = (t3 - 2.0 * t2 + t) * h
        h01 = -2.0 * t3 + 3.0 * t2
        h11 = (t3 - t2) * h
        finite = True
        for a in range(n1):
            for b in range(n2):
                for k in range(n3):
                    for r in range(R):
                        v = (h00 * C[i, 0, a, b, k, r] + h10 * C[i, 1, a, b, k, r]
                             + h01 * C[i, 2, a, b, k, r] + h11 * C[i, 3, a, b, k, r])
                        P[a, b, k, r] = v
                        if np.isnan(v):
                            finite = False
        if finite:
            _weights(c1, S1, j1, q1[q], w1)
            _weights(c2, S2, j2, q2[q], w2)
            _weights(c3, S3, j3, q3[q], w3)
            for r in range(R):
                out[q, r] = 0.0
            for a in range(n1):
                for r in range(R):
                    acc[r] = 0.0
                for b in range(n2):
                    for k in range(n3):
                        wbk = w2[b] * w3[k]
                        for r in range(R):
                            acc[r] += wbk * P[a, b, k, r]
                for r in range(R):
                    out[q, r] += w1[a] * acc[r]
            continue
        # some column is invalid at this x cell: contract axis by axis; a node run without
        # a gap is the full-axis spline (the precomputed weights), only a run with an
        # invalid node needs its own spline
        _weights(c1, S1, j1, q1[q], w1)
        _weights(c2, S2, j2, q2[q], w2)
        _weights(c3, S3, j3, q3[q], w3)
        P3 = P.reshape((n1 * n2, n3, R))
        Q2 = Q.reshape((n1 * n2, R))
        if n3 == 1:
            Q2[:, :] = P3[:, 0, :]
        else:
            _contract_rows(c3, w3, j3, q3[q], P3, Q2, wc3, st3, q, s, sub, diag, sup, rhs, f,
                           Sr3, dn3)
        if n2 == 1:
            S[:, :] = Q[:, 0, :]
        else:
            _contract_rows(c2, w2, j2, q2[q], Q, S, wc2, st2, q, s, sub, diag, sup, rhs, f,
                           Sr2, dn2)
        O1 = out[q:q + 1, :]
        if n1 == 1:
            O1[0, :] = S[0, :]
        else:
            _contract_rows(c1, w1, j1, q1[q], S.reshape((1, n1, R)), O1, wc1, st1, q, s, sub,
                           diag, sup, rhs, f, Sr1, dn1)
