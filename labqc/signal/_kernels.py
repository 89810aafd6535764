"""Numba kernels of the signal package (private; validation lives in the callers).

The kernels take arrays and scalars only and write into outputs allocated by the
caller. They assume valid input: strictly increasing finite times, ``k = 2n + 1 <= t.size``
and ``order < k``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _lsq_householder(A, b, m, coef):
    """Least-squares solution of ``A[:, :m] c = b`` by Householder QR (A, b overwritten).

    Returns False when the matrix is rank deficient (a zero column after reflection).
    """
    k = A.shape[0]
    for j in range(m):
        norm = 0.0
        for i in range(j, k):
            norm += A[i, j] * A[i, j]
        norm = np.sqrt(norm)
        if norm == 0.0:
            return False
        alpha = -norm if A[j, j] > 0.0 else norm
        # Householder vector v = a - alpha e1 (stored in column j below the diagonal)
        A[j, j] -= alpha
        vnorm2 = 0.0
        for i in range(j, k):
            vnorm2 += A[i, j] * A[i, j]
        if vnorm2 > 0.0:
            for c in range(j + 1, m):
                dot = 0.0
                for i in range(j, k):
                    dot += A[i, j] * A[i, c]
                f = 2.0 * dot / vnorm2
                for i in range(j, k):
                    A[i, c] -= f * A[i, j]
            dot = 0.0
            for i in range(j, k):
                dot += A[i, j] * b[i]
            f = 2.0 * dot / vnorm2
            for i in range(j, k):
                b[i] -= f * A[i, j]
        A[j, j] = alpha
        if alpha == 0.0:
            return False
    for j in range(m - 1, -1, -1):
        s = b[j]
        for c in range(j + 1, m):
            s -= A[j, c] * coef[c]
        coef[j] = s / A[j, j]
    return True


@njit(cache=True)
def _local_poly(t, x, tq, centre, n, order, out0, out1, out2):
    """Local least-squares polynomial of ``order`` over ``2n+1`` samples, evaluated at ``tq``.

    For query ``j`` the window is samples ``centre[j]-n .. centre[j]+n`` of ``(t, x)``,
    shifted inward at the ends so that it always holds ``2n+1`` samples (the same edge
    rule as ``scipy.signal.savgol_filter(mode='interp')``). The polynomial is fitted in the
    scaled variable ``s = (t - tq[j]) / h`` (h the largest distance in the window) and
    its value, first and second time derivatives at ``tq[j]`` are written to
    ``out0, out1, out2``. Rank-deficient windows give NaN.
    """
    N = t.size
    k = 2 * n + 1
    m = order + 1
    A = np.empty((k, m))
    b = np.empty(k)
    coef = np.zeros(m)
    for j in range(tq.size):
        lo = centre[j] - n
        if lo < 0:
            lo = 0
        hi = lo + k
        if hi > N:
            hi = N
            lo = N - k
        t0 = tq[j]
        h = max(abs(t[lo] - t0), abs(t[hi - 1] - t0))
        if h == 0.0:
            h = 1.0
        for i in range(k):
            s = (t[lo + i] - t0) / h
            p = 1.0
            for c in range(m):
                A[i, c] = p
                p *= s
            b[i] = x[lo + i]
        if _lsq_householder(A, b, m, coef):
            out0[j] = coef[0]
            out1[j] = coef[1] / h if m > 1 else 0.0
            out2[j] = 2.0 * coef[2] / (h * h) if m > 2 else 0.0
        else:
            out0[j] = np.nan
            out1[j] = np.nan
            out2[j] = np.nan
