"""Batched, bounded Levenberg-Marquardt on a vectorised residual function.

Shared by the library identification (:mod:`labqc.identify.library_id`, where one call of
the residual function is one batch of master-curve look-ups) and usable by any fit whose
residuals can be evaluated for many parameter rows at once. The per-start step arithmetic
runs in the private numba kernels of :mod:`labqc.identify._lm_kernels`.
"""

from __future__ import annotations

import numpy as np

from labqc.identify import _lm_kernels as LK

__all__ = ["levenberg_marquardt", "levenberg_marquardt_many"]


def levenberg_marquardt(rows, q0, lo, hi, max_iter: int = 50, xtol: float = 1e-10,
                        gn_tol: float = 1e-4):
    """Bounded Levenberg-Marquardt on a vectorised residual function (one start); see
    :func:`levenberg_marquardt_many`. Returns (q, cost, n_calls)."""
    out, calls = levenberg_marquardt_many(rows, [q0], [lo], [hi], max_iter=max_iter,
                                          xtol=xtol, gn_tol=gn_tol)
    return out[0][0], out[0][1], calls


def levenberg_marquardt_many(rows, q0s, los, his, max_iter: int = 50, xtol: float = 1e-10,
                             gn_tol: float = 1e-4):
    """Bounded Levenberg-Marquardt from several starts at once, on a vectorised residual
    function.

    ``rows(Q)`` returns the residual rows for parameter rows ``Q``. Each iteration of every
    start tries three damping values, each with its forward-difference Jacobian, and all
    starts' trial points go into one call of ``rows`` (one batch of master-curve look-ups:
    their cost is mostly per call, not per point), so neither a rejected step nor another
    start costs an extra call. The steps for every damping value come from one
    eigendecomposition of the scaled normal matrix. Parameters at a bound whose descent
    direction points outward are held there (active set); the other steps are projected
    onto the box [lo, hi]. A start stops when its step or misfit change is negligible, when
    the Gauss-Newton model predicts less than ``gn_tol``·(1 + chi2) left to gain (a
    parameter change of ~sqrt(gn_tol) standard uncertainties; 0: off). Returns
    ([(q, cost), ...], n_calls).
    """
    starts = [np.clip(np.asarray(q0, float), lo_, hi_)
              for q0, lo_, hi_ in zip(q0s, los, his, strict=True)]
    if not starts:
        return [], 0
    n = starts[0].size
    factors = np.array([1.0 / 3.0, 2.0, 12.0])

    def evaluate(qs):
        """Residuals and forward-difference Jacobians at the trial points ``qs`` (k, n)
        (steps of 1e-6: the curves are piecewise cubic, so the difference is accurate to
        ~1e-6 relative, ample for the steps; the covariance uses central differences)."""
        k = qs.shape[0]
        H = np.empty((k, n))
        Q = np.empty((k * (n + 1), n))
        LK._jacobian_points(np.ascontiguousarray(qs, float), H, Q)
        R = np.ascontiguousarray(rows(Q), dtype=float)
        Js = np.empty((k, R.shape[1], n))
        LK._jacobians(R, H, Js)
        return R[:k], Js

    R0, Js = evaluate(np.array(starts))
    calls = 1
    st = []
    for i, q in enumerate(starts):
        st.append({"q": q, "lo": np.ascontiguousarray(los[i], float),
                   "hi": np.ascontiguousarray(his[i], float), "r": R0[i], "J": Js[i],
                   "cost": float(R0[i] @ R0[i]), "mu": 1e-3, "it": 0, "active": True})
    m = factors.size
    for _ in range(4 * max_iter):
        trials, owners, mus_all = [], [], []
        for k, S in enumerate(st):
            if not S["active"]:
                continue
            tq = np.empty((m, n))
            mus = np.empty(m)
            code = LK._trials(S["r"], S["J"], S["q"], S["lo"], S["hi"], S["mu"], factors,
                              float(gn_tol), S["cost"], float(xtol), tq, mus)
            if code != LK.TRIALS:
                S["active"] = False
                continue
            trials.append(tq)
            owners.append(k)
            mus_all.append(mus)
        if not trials:
            break
        R0, Js = evaluate(np.concatenate(trials))
        calls += 1
        cs = np.einsum("ij,ij->i", R0, R0)
        cs = np.where(np.isfinite(cs), cs, np.inf)
        for j, k in enumerate(owners):
            S = st[k]
            c = cs[j * m:(j + 1) * m]
            b_ = int(np.argmin(c))
            if c[b_] < S["cost"]:
                qn, cn = trials[j][b_], float(c[b_])
                # a misfit change of 1e-9 (chi2 units) is statistically meaningless
                done = (S["cost"] - cn) <= 1e-12 * S["cost"] + 1e-9 or np.all(
                    np.abs(qn - S["q"]) <= xtol * np.maximum(1.0, np.abs(S["q"])))
                S.update(q=qn.copy(), r=R0[j * m + b_], J=Js[j * m + b_], cost=cn,
                         mu=float(mus_all[j][b_]))
                S["it"] += 1
                if done or S["it"] >= max_iter:
                    S["active"] = False
            else:
                S["mu"] = float(mus_all[j][-1]) * 4.0
                if S["mu"] >= 1e12:
                    S["active"] = False
    return [(S["q"], S["cost"]) for S in st], calls
