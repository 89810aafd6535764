"""Batched, bounded Levenberg-Marquardt on a vectorised residual function.

Shared by the library identification (:mod:`labqc.identify.library_id`, where one call of
the residual function is one batch of master-curve look-ups) and usable by any fit whose
residuals can be evaluated for many parameter rows at once. By default the steps minimise a
quadratic model of the residuals (Jacobian and Hessians from one stencil of look-ups per
trial point), which follows curved valleys instead of crawling along them. The per-start step
arithmetic runs in the private numba kernels of :mod:`labqc.identify._lm_kernels`.
"""

from __future__ import annotations

import numpy as np

from labqc.identify import _lm_kernels as LK

__all__ = ["levenberg_marquardt", "levenberg_marquardt_many"]


def levenberg_marquardt(rows, q0, lo, hi, max_iter: int = 50, xtol: float = 1e-10,
                        gn_tol: float = 1e-4, second_order: bool = True):
    """Bounded Levenberg-Marquardt on a vectorised residual function (one start); see
    :func:`levenberg_marquardt_many`. Returns (q, cost, n_calls)."""
    out, calls = levenberg_marquardt_many(rows, [q0], [lo], [hi], max_iter=max_iter,
                                          xtol=xtol, gn_tol=gn_tol, second_order=second_order)
    return out[0][0], out[0][1], calls


#: Relative step of the second-order stencil (Jacobian error ~1e-8, Hessian error ~1e-4
#: relative: ample for the steps; the covariance uses its own central differences).
SECOND_ORDER_STEP = 1e-4

#: Most Gauss-Newton iterations on the quadratic model per trial step.
MODEL_ITERATIONS = 8


def levenberg_marquardt_many(rows, q0s, los, his, max_iter: int = 50, xtol: float = 1e-10,
                             gn_tol: float = 1e-4, second_order: bool = True):
    """Bounded Levenberg-Marquardt from several starts at once, on a vectorised residual
    function.

    ``rows(Q)`` returns the residual rows for parameter rows ``Q``. Each iteration of every
    start tries three damping values, and all starts' trial points with the points their
    derivatives need go into one call of ``rows`` (one batch of master-curve look-ups:
    their cost is mostly per call, not per point), so neither a rejected step nor another
    start costs an extra call.

    ``second_order`` (default): each trial point comes with the residuals' Jacobian and
    Hessians (a stencil of ``1 + 2n + n(n-1)/2`` points, steps ``SECOND_ORDER_STEP``), and
    a step minimises the damped *quadratic* model of the residuals (Gauss-Newton iterations
    on the model, :func:`labqc.identify._lm_kernels._trials2`). Along a curved, narrow
    valley (a weakly determined parameter combination) the linear model's steps are cut
    short by the bend and crawl; the quadratic model follows the bend (e.g. the power law on
    layer tables: 6-20 iterations instead of 20-50). ``second_order=False``: the classical
    step from forward-difference Jacobians (``n + 1`` points per trial), the steps for every
    damping value from one eigendecomposition of the scaled normal matrix.

    Parameters at a bound whose descent direction points outward are held there (active
    set); the other steps are projected onto the box [lo, hi]. A start stops when its step
    or misfit change is negligible, or when the Gauss-Newton model predicts less than
    ``gn_tol``·(1 + chi2) left to gain (a parameter change of ~sqrt(gn_tol) standard
    uncertainties; 0: off). Returns ([(q, cost), ...], n_calls).
    """
    starts = [np.clip(np.asarray(q0, float), lo_, hi_)
              for q0, lo_, hi_ in zip(q0s, los, his, strict=True)]
    if not starts:
        return [], 0
    n = starts[0].size
    factors = np.array([1.0 / 3.0, 2.0, 12.0])

    def evaluate(qs):
        """Residuals, Jacobians (and Hessians) at the trial points ``qs`` (k, n)."""
        qs = np.ascontiguousarray(qs, float)
        k = qs.shape[0]
        H = np.empty((k, n))
        if second_order:
            ns = 1 + 2 * n + (n * (n - 1)) // 2
            Q = np.empty((k * ns, n))
            LK._stencil_points(qs, SECOND_ORDER_STEP, H, Q)
            R = np.ascontiguousarray(rows(Q), dtype=float)
            r = np.empty((k, R.shape[1]))
            Js = np.empty((k, R.shape[1], n))
            Hs = np.empty((k, R.shape[1], n, n))
            LK._derivatives(R, H, r, Js, Hs)
            return r, Js, Hs
        # forward differences with steps of 1e-6: the curves are piecewise cubic, so the
        # difference is accurate to ~1e-6 relative, ample for the steps
        Q = np.empty((k * (n + 1), n))
        LK._jacobian_points(qs, H, Q)
        R = np.ascontiguousarray(rows(Q), dtype=float)
        Js = np.empty((k, R.shape[1], n))
        LK._jacobians(R, H, Js)
        return R[:k], Js, None

    R0, Js, Hs = evaluate(np.array(starts))
    calls = 1
    st = []
    for i, q in enumerate(starts):
        st.append({"q": q, "lo": np.ascontiguousarray(los[i], float),
                   "hi": np.ascontiguousarray(his[i], float), "r": R0[i], "J": Js[i],
                   "H": None if Hs is None else Hs[i],
                   "cost": float(R0[i] @ R0[i]), "mu": 1e-3, "it": 0, "active": True})
    m = factors.size
    for _ in range(4 * max_iter):
        trials, owners, mus_all = [], [], []
        for k, S in enumerate(st):
            if not S["active"]:
                continue
            tq = np.empty((m, n))
            mus = np.empty(m)
            if second_order:
                code = LK._trials2(S["r"], S["J"], S["H"], S["q"], S["lo"], S["hi"], S["mu"],
                                   factors, float(gn_tol), S["cost"], float(xtol),
                                   MODEL_ITERATIONS, tq, mus)
            else:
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
        R0, Js, Hs = evaluate(np.concatenate(trials))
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
                S.update(q=qn.copy(), r=R0[j * m + b_], J=Js[j * m + b_],
                         H=None if Hs is None else Hs[j * m + b_], cost=cn,
                         mu=float(mus_all[j][b_]))
                S["it"] += 1
                if done or S["it"] >= max_iter:
                    S["active"] = False
            else:
                S["mu"] = float(mus_all[j][-1]) * 4.0
                if S["mu"] >= 1e12:
                    S["active"] = False
    return [(S["q"], S["cost"]) for S in st], calls
