"""Exact interconversion between Prony (relaxation) and Dirichlet (creep) series.

A relaxation series R(t) = E_inf + sum_i E_i exp(-t/tau_i) and a creep series
J(t) = J0 + sum_k J_k (1 - exp(-t/lam_k)) + inv_eta t describe the same material when
s R_hat(s) * s J_hat(s) = 1 (Park & Schapery 1999). Writing s = -1/x, both directions reduce
to the real roots of one increasing function

    g(x) = c0 + c1 x - sum_i a_i / (x - theta_i),   a_i > 0, c1 >= 0,

which has exactly one root between consecutive poles theta_i (the retardation times interlace
the relaxation times). The residue of the transform at a root x is 1 / (x g'(x)).

* R -> J: theta = tau_i, a_i = E_i tau_i, c0 = E_inf, c1 = 0; roots lam_k, J_k = 1/(lam g'(lam)),
  J0 = 1/(E_inf + sum E_i), inv_eta = 1/sum(E_i tau_i) when E_inf = 0 (a fluid).
* J -> R: theta = lam_k, a_k = J_k lam_k, c0 = -(J0 + sum J_k), c1 = inv_eta; roots tau_i,
  E_i = 1/(tau g'(tau)), E_inf = 1/(J0 + sum J_k) when inv_eta = 0, else 0.

Roots are found by a vectorised bisection in log(distance from the nearest pole), so a root that
sits very close to a pole keeps full relative accuracy in that distance. g is evaluated as

    g(x) = K(x) + c1 x - sum_{theta_i <= x} a_i/(x - theta_i)
                       + sum_{theta_i > x} w_i x/(theta_i - x),    w_i = a_i/theta_i,

(using a/(theta - x) = w + w x/(theta - x) for the poles above x), where K(x) = c0 +
sum_{theta_i > x} w_i is summed from terms of one sign: from c0 = E_inf >= 0 for R -> J, and
as g(0) - sum_{theta_i <= x} w_i with g(0) = -J0 for J -> R. The textbook form instead
cancels c0 = -(J0 + sum J_k) against the term of a far retardation time (a nearly fluid solid
has J_k ~ 1/E_inf there), which cost up to ~1e-8 in the recovered strengths.
"""

from __future__ import annotations

import numpy as np

from labqc.errors import LabqcError

__all__ = ["prony_to_dirichlet", "dirichlet_to_prony"]

_LOG_SPAN = 92.0  # bisection range in log(distance): 1e-40 .. 1 of the half interval
_ITER = 66


def _merge(amp: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort by time, drop zero amplitudes and merge equal times (summing amplitudes)."""
    keep = amp > 0.0
    amp, times = amp[keep], times[keep]
    order = np.argsort(times, kind="stable")
    amp, times = amp[order], times[order]
    if times.size > 1:
        uniq, inv = np.unique(times, return_inverse=True)
        if uniq.size != times.size:
            amp = np.bincount(inv, weights=amp)
            times = uniq
    return amp, times


def _g(c0, g0, c1, a, w, theta, anchor, sgn, d):
    """g at x = anchor + sgn*d for each root candidate, plus the pole differences x - theta
    (the cancellation-free form of the module docstring)."""
    diff = (anchor[:, None] - theta[None, :]) + (sgn * d)[:, None]
    x = anchor + sgn * d
    above = diff < 0.0
    if c0 >= 0.0:
        K = c0 + np.where(above, w[None, :], 0.0).sum(axis=1)
    else:
        K = g0 - np.where(above, 0.0, w[None, :]).sum(axis=1)
    terms = np.where(above, -w[None, :] * x[:, None], -a[None, :]) / diff
    return K + c1 * x + terms.sum(axis=1), diff


def _g1(c0, g0, c1, a, w, theta, x: float) -> float:
    """g at one point x (not at a pole)."""
    one = np.array([float(x)])
    return float(_g(c0, g0, c1, a, w, theta, one, np.ones(1), np.zeros(1))[0][0])


def _interlaced_roots(
    c0: float, g0: float, c1: float, a: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positive roots of ``g`` and ``g'`` there (see the module docstring); ``g0`` = g(0)."""
    n = theta.size
    w = a / theta
    anchors, sgns, dmax = [], [], []

    def add_bounded(lo: float, hi: float) -> None:
        mid = 0.5 * (lo + hi)
        gm = _g1(c0, g0, c1, a, w, theta, mid)
        if gm > 0.0:  # root in (lo, mid]: measure from the lower end
            anchors.append(lo)
            sgns.append(1.0)
            dmax.append(mid - lo)
        else:  # root in [mid, hi): measure from the upper pole
            anchors.append(hi)
            sgns.append(-1.0)
            dmax.append(hi - mid)

    if g0 < 0.0:  # a root below the smallest pole
        add_bounded(0.0, float(theta[0]))
    for k in range(n - 1):
        add_bounded(float(theta[k]), float(theta[k + 1]))
    if c1 > 0.0 or c0 > 0.0:  # g -> +inf or c0 > 0 beyond the largest pole
        top = float(theta[-1])
        d = top
        for _ in range(4000):
            gv, _ = _g(c0, g0, c1, a, w, theta, np.array([top]), np.ones(1), np.array([d]))
            if gv[0] > 0.0:
                break
            d *= 2.0
        else:  # pragma: no cover - needs an absurd dynamic range
            raise LabqcError("interconversion failed: no root above the largest time constant")
        anchors.append(top)
        sgns.append(1.0)
        dmax.append(d)
    anchor = np.array(anchors, dtype=float)
    sgn = np.array(sgns, dtype=float)
    hi = np.log(np.array(dmax, dtype=float))
    lo = hi - _LOG_SPAN
    for _ in range(_ITER):
        um = 0.5 * (lo + hi)
        gv, _ = _g(c0, g0, c1, a, w, theta, anchor, sgn, np.exp(um))
        below = sgn * gv > 0.0  # root at a smaller distance than exp(um)
        hi = np.where(below, um, hi)
        lo = np.where(below, lo, um)
    d = np.exp(0.5 * (lo + hi))
    _, diff = _g(c0, g0, c1, a, w, theta, anchor, sgn, d)
    roots = anchor + sgn * d
    gprime = c1 + (a[None, :] / diff**2).sum(axis=1)
    order = np.argsort(roots)
    return roots[order], gprime[order]


def prony_to_dirichlet(E_inf: float, E_i, tau_i) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Creep series of a relaxation (Prony) series, exactly.

    Parameters
    ----------
    E_inf : float
        Equilibrium modulus [Pa] (>= 0; 0 gives a fluid with a linear creep term).
    E_i, tau_i : array_like
        Relaxation strengths [Pa] (> 0) and times [s] (> 0).

    Returns
    -------
    J0 : float
        Instantaneous compliance 1/(E_inf + sum E_i) [1/Pa].
    J_k : ndarray
        Retardation strengths [1/Pa] (> 0).
    lam_k : ndarray
        Retardation times [s], interlacing the relaxation times.
    inv_eta : float
        Coefficient of the linear creep term [1/(Pa s)] (0 unless E_inf = 0).
    """
    E = np.atleast_1d(np.asarray(E_i, dtype=float))
    tau = np.atleast_1d(np.asarray(tau_i, dtype=float))
    E, tau = _merge(E, tau)
    E0 = float(E_inf) + float(E.sum())
    if E0 <= 0.0:
        raise LabqcError("prony_to_dirichlet needs E_inf + sum(E_i) > 0")
    J0 = 1.0 / E0
    if tau.size == 0:
        return J0, np.zeros(0), np.zeros(0), 0.0
    lam, gp = _interlaced_roots(float(E_inf), E0, 0.0, E * tau, tau)
    J_k = 1.0 / (lam * gp)
    inv_eta = 1.0 / float(np.sum(E * tau)) if E_inf == 0.0 else 0.0
    return J0, J_k, lam, inv_eta


def dirichlet_to_prony(J0: float, J_k, lam_k, inv_eta: float = 0.0):
    """Relaxation (Prony) series of a creep (Dirichlet) series, exactly.

    Parameters
    ----------
    J0 : float
        Instantaneous compliance [1/Pa] (> 0).
    J_k, lam_k : array_like
        Retardation strengths [1/Pa] (>= 0) and times [s] (> 0).
    inv_eta : float
        Linear creep coefficient [1/(Pa s)] (>= 0).

    Returns
    -------
    E_inf : float
        Equilibrium modulus [Pa] (0 for a fluid, inv_eta > 0).
    E_i : ndarray
        Relaxation strengths [Pa], summing with E_inf to 1/J0.
    tau_i : ndarray
        Relaxation times [s], interlacing the retardation times.
    """
    if not J0 > 0.0:
        raise LabqcError(f"dirichlet_to_prony needs J0 > 0, got {J0!r}")
    Jk = np.atleast_1d(np.asarray(J_k, dtype=float))
    lam = np.atleast_1d(np.asarray(lam_k, dtype=float))
    Jk, lam = _merge(Jk, lam)
    J_inf = float(J0) + float(Jk.sum())
    if lam.size == 0:
        if inv_eta > 0.0:  # Maxwell: R = E exp(-t/tau), tau = J0/inv_eta
            return 0.0, np.array([1.0 / J0]), np.array([J0 / inv_eta])
        return 1.0 / J0, np.zeros(0), np.zeros(0)
    tau, gp = _interlaced_roots(-J_inf, -float(J0), float(inv_eta), Jk * lam, lam)
    E_i = 1.0 / (tau * gp)
    E_inf = 1.0 / J_inf if inv_eta == 0.0 else 0.0
    return E_inf, E_i, tau
