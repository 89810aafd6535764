"""Slow, independent reference implementations for tests of ``labqc.materials``.

Nothing here is used by the package. Each oracle takes a different route from the production
code:

* ``quad_J_integral``: adaptive quadrature (QUADPACK) of J instead of the closed forms.
* ``ml_series``, ``ml_asymptotic``, ``ml_spectral``: Mittag-Leffler by its power series
  (math.fsum), its large-argument expansion and its spectral (Laplace-Stieltjes) integral,
  instead of the Talbot contour; ``ml2_series_mp``: the two-parameter E_{q,b} by its power
  series in mpmath with enough digits to absorb the cancellation.
* ``talbot_R``: relaxation modulus by the *fixed* Talbot inversion (Abate & Valko 2004) of the
  closed-form Laplace transforms (thesis B.33, B.41, B.44), instead of fit + interconversion.
* ``carson_modulus``: R* = 1/(i w J_hat(i w)) by quadrature of the closed-form J continued to
  the complex ray arg t = -pi/4 (no special functions, unlike thesis B.36-B.48).
* ``fourier_modulus``: R* = R(inf) + i w int_0^inf (R(t) - R(inf)) e^{-i w t} dt by QUADPACK
  (graded panels, then the Fourier-integral routine QAWF for the tail) of a real R(t).
* ``convolution_identity``: int_0^t R(t-s) J(s) ds / t by graded Gauss-Legendre quadrature.
* ``prony_retardation_times``: roots of the polynomial numerator of s R_hat(s) by numpy.roots.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.integrate import IntegrationWarning, quad
from scipy.special import erfcx, exp1, rgamma
from scipy.special import gamma as gamma_fn

# ---------------------------------------------------------------------------------------------
# int J by quadrature
# ---------------------------------------------------------------------------------------------


def quad_J_integral(J, t: float, tau: float) -> float:
    """int_0^t J(s) ds by QUADPACK on log-graded panels (breakpoints at tau 10**k)."""
    edges = [0.0]
    k = -30
    while True:
        e = tau * 10.0**k
        if e >= t:
            break
        if e > 0:
            edges.append(e)
        k += 1
    edges.append(t)
    total = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            v, _ = quad(lambda s: float(J(s)), a, b, epsabs=0.0, epsrel=1.2e-14, limit=200)
            total.append(v)
    return math.fsum(total)


# ---------------------------------------------------------------------------------------------
# Mittag-Leffler references
# ---------------------------------------------------------------------------------------------


def ml_series(x: float, beta: float, kmax: int = 400) -> float:
    """E_beta(-x) by its power series, summed exactly rounded (use for x <~ 2)."""
    terms = []
    for k in range(kmax):
        lt = k * math.log(x) - math.lgamma(beta * k + 1.0) if x > 0 else (0.0 if k == 0 else None)
        if lt is None:
            break
        term = (-1) ** k * math.exp(lt)
        terms.append(term)
        if k > 5 and abs(term) < 1e-30:
            break
    return math.fsum(terms)


def ml_asymptotic(x: float, beta: float, K: int = 6, b: float = 1.0) -> float:
    """Large-x expansion E_{beta,b}(-x) ~ sum_{k=1..K} (-1)^(k+1) x^-k / Gamma(b - beta k)."""
    return math.fsum((-1) ** (k + 1) * x ** (-k) * float(rgamma(b - beta * k))
                     for k in range(1, K + 1))


def ml2_series_mp(x: float, q: float, b: float, complement: bool = False) -> float:
    """E_{q,b}(-x) = sum_k (-x)^k / Gamma(q k + b) in mpmath (or 1/Gamma(b) minus it).

    The terms grow to ~exp(x^(1/q)) before they decay, so the working precision is raised by
    x^(1/q)/ln(10) digits; use for x^(1/q) up to a few hundred (~x^(1/q)/q terms).
    """
    import mpmath as mp

    with mp.workdps(40 + int(float(x) ** (1.0 / q) / 2.3)):
        xm, qm, bm = mp.mpf(x), mp.mpf(q), mp.mpf(b)
        tail, k, peaked = mp.mpf(0), 1, False
        while True:  # plain summation; stop once the terms decay below 1e-40 of the sum
            term = (-xm) ** k / mp.gamma(qm * k + bm)
            tail += term
            peaked = peaked or k * q > float(x) ** (1.0 / q) + 2.0
            if peaked and abs(term) < mp.mpf(10) ** -40 * abs(tail):
                break
            k += 1
        return float(-tail if complement else 1 / mp.gamma(bm) + tail)


def ml_spectral(x: float, beta: float) -> float:
    """E_beta(-x) = sin(pi b)/(pi b) int_0^inf exp(-(x v)**(1/b)) / (v^2 + 2 v cos(pi b) + 1) dv.

    (Complete monotonicity / spectral representation, 0 < beta < 1.) Integrated in log v with
    breakpoints at v = 1/x (the cut-off) and v = 1 (the near-singular peak for beta -> 1).
    """
    sb, cb = math.sin(beta * math.pi), math.cos(beta * math.pi)
    lx = math.log(x)

    def f(lv):
        v = math.exp(lv)
        arg = (lv + lx) / beta
        if arg > 700:
            return 0.0
        return v * math.exp(-math.exp(arg)) / (v * v + 2.0 * v * cb + 1.0)

    lo, hi = -lx - 60.0 * beta - 45.0, -lx + 7.0 * beta + 1.0
    pts = sorted({-lx, 0.0})
    edges = [lo] + [p for p in pts if lo < p < hi] + [hi]
    parts = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            parts.append(quad(f, a, b, epsabs=0.0, epsrel=1.2e-14, limit=500)[0])
    return sb / (math.pi * beta) * math.fsum(parts)


# ---------------------------------------------------------------------------------------------
# relaxation modulus by fixed-Talbot inversion of closed-form Laplace transforms
# ---------------------------------------------------------------------------------------------


def _exp_e1_ref(z: np.ndarray) -> np.ndarray:
    """e^z E1(z) (principal branch); asymptotic series with 30 terms for |z| >= 60."""
    z = np.asarray(z, dtype=complex)
    out = np.empty_like(z)
    big = np.abs(z) >= 60.0
    out[~big] = np.exp(z[~big]) * exp1(z[~big])
    zb = z[big]
    acc = np.zeros_like(zb)
    term = 1.0 / zb
    for k in range(30):
        acc = acc + term
        term = term * (-(k + 1)) / zb
    out[big] = acc
    return out


def s_J_hat(model: str, shape: float, s: np.ndarray) -> np.ndarray:
    """Dimensionless s J_hat(s) (tau = 1, E_ref = 1) from the thesis' transforms."""
    s = np.asarray(s, dtype=complex)
    if model == "SRKV":  # B.38: 1 - gamma + gamma sqrt(pi) W erfcx(W), W = (4 s)^-1/2
        W = 1.0 / np.sqrt(4.0 * s)
        return 1.0 - shape + shape * math.sqrt(math.pi) * W * erfcx(W)
    if model == "LOG":  # B.44 with Ei(-z) = -E1(z)
        return 1.0 + shape * _exp_e1_ref(s)
    if model == "PL":  # B.32
        return 1.0 + math.gamma(1.0 + shape) * s ** (-shape)
    raise ValueError(model)


def talbot_R(model: str, shape: float, x: np.ndarray, M: int = 28) -> np.ndarray:
    """R(tau x)/E_ref by the fixed Talbot method applied to R_hat(s) = 1/(s * s J_hat(s))."""
    out = []
    k = np.arange(1, M)
    th = k * math.pi / M
    cot = 1.0 / np.tan(th)
    sig = th + (th * cot - 1.0) * cot
    for xv in np.atleast_1d(x):
        r = 2.0 * M / (5.0 * xv)
        s = r * th * (cot + 1j)
        F = 1.0 / (s * s_J_hat(model, shape, s))
        F0 = 1.0 / (r * s_J_hat(model, shape, np.array([r + 0j]))[0]).real
        terms = (np.exp(xv * s) * F * (1.0 + 1j * sig)).real
        out.append(r / M * (0.5 * F0 * math.exp(r * xv) + terms.sum()))
    return np.array(out)


# ---------------------------------------------------------------------------------------------
# complex modulus by numerical Laplace-Carson transform of J
# ---------------------------------------------------------------------------------------------


def complex_J(m):
    """Closed-form J(t) of material ``m`` continued to complex t (principal branches)."""
    p = m.params
    if m.name == "MX":
        return lambda t: (1.0 + t / p["tau"]) / p["E"]
    if m.name == "SLS":
        c = 1.0 - p["alpha"]
        return lambda t: (1.0 - p["alpha"] * np.exp(-c * t / p["tau"])) / (c * p["E0"])
    if m.name == "PL":
        return lambda t: (1.0 + (t / p["tau"]) ** p["beta"]) / p["E0"]
    if m.name == "SRKV":
        return lambda t: (1.0 - p["gamma"] * np.exp(-np.sqrt(t / p["tau"]))) / p["E_inf"]
    if m.name == "LOG":
        return lambda t: (1.0 + p["lam"] * np.log(1.0 + t / p["tau"])) / p["E0"]
    if m.name == "PRONY":  # the (already tested) exact creep series
        J0, Jk, lam, ie = m.retardation
        return lambda t: J0 + np.sum(Jk * (1.0 - np.exp(-t / lam))) + ie * t
    if m.name == "ELASTIC":
        return lambda t: 1.0 / p["E"] + 0.0 * t
    raise ValueError(m.name)


def carson_modulus(Jc, omega: float, phi: float = math.pi / 4) -> complex:
    """R*(w) = 1/(i w J_hat(i w)) by quadrature, with J_hat(i w) = int_0^inf J(t) e^{-i w t} dt.

    The Fourier integral is rotated onto the ray t = u e^{-i phi}/w (J is analytic in the
    closed lower-right quadrant and grows at most polynomially, so the arc at infinity
    vanishes):

        i w J_hat(i w) = i e^{-i phi} int_0^inf J(u e^{-i phi}/w) exp(-i u e^{-i phi}) du.

    With phi = pi/4 the kernel decays like e^{-u/sqrt 2} and exponential terms of J decay at
    least as fast as they oscillate, so QUADPACK (real and imaginary parts) is accurate.
    """
    rot = complex(math.cos(phi), -math.sin(phi))

    def part(u, which):
        v = complex(Jc(u * rot / omega)) * np.exp(-1j * u * rot)
        return v.real if which == 0 else v.imag

    vals = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        for which in (0, 1):
            acc = []
            for a, b in ((0.0, 1e-6), (1e-6, 1e-2), (1e-2, 1.0), (1.0, 10.0), (10.0, 60.0),
                         (60.0, 200.0), (200.0, 1100.0)):
                acc.append(quad(part, a, b, args=(which,), epsabs=0.0, epsrel=1.2e-14,
                                limit=400)[0])
            vals.append(math.fsum(acc))
    return 1.0 / (1j * rot * complex(vals[0], vals[1]))


def fourier_modulus(R, R_inf: float, omega: float) -> complex:
    """R*(w) = R_inf + i w int_0^inf g(t) e^{-i w t} dt, g = R - R_inf, by quadrature.

    For a relaxation modulus decaying monotonically to R_inf (slowly, e.g. algebraically):
    [0, T] (T = 4 periods) on panels graded geometrically toward t = 0 (where g may have a
    cusp), the tail [T, inf) by QUADPACK's QAWF (cos/sin weights, cycle-wise extrapolation).
    """
    def g(t):
        return float(R(t)) - R_inf

    T = 8.0 * math.pi / omega
    edges = [0.0] + [T * 10.0**k for k in range(-12, 0)] + [T]
    parts = {"cos": [], "sin": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            parts["cos"].append(quad(lambda t: g(t) * math.cos(omega * t), a, b, epsabs=0.0,
                                     epsrel=1e-13, limit=400)[0])
            parts["sin"].append(quad(lambda t: g(t) * math.sin(omega * t), a, b, epsabs=0.0,
                                     epsrel=1e-13, limit=400)[0])
        scale = abs(g(0.0)) / omega
        for w in ("cos", "sin"):
            parts[w].append(quad(g, T, np.inf, weight=w, wvar=omega, epsabs=1e-15 * scale,
                                 limlst=200)[0])
    c, s = math.fsum(parts["cos"]), math.fsum(parts["sin"])
    return complex(R_inf + omega * s, omega * c)


# ---------------------------------------------------------------------------------------------
# convolution identity by graded Gauss-Legendre quadrature
# ---------------------------------------------------------------------------------------------
_GL_X, _GL_W = np.polynomial.legendre.leggauss(20)


def _graded_nodes(h: float, q: float = 0.25, levels: int = 32):
    """Nodes/weights on (0, h] graded geometrically toward 0 (panels [h q^{k+1}, h q^k])."""
    xs, ws = [], []
    for k in range(levels):
        a, b = h * q ** (k + 1), h * q**k
        xs.append(0.5 * (b - a) * _GL_X + 0.5 * (a + b))
        ws.append(0.5 * (b - a) * _GL_W)
    return np.concatenate(xs), np.concatenate(ws)


def convolution_identity(R, J, t: float) -> float:
    """int_0^t R(t - s) J(s) ds / t, which equals 1 for an exact (R, J) pair.

    Split at t/2; each half is graded toward its singular end (J's at s = 0, R's at s = t).
    """
    u, w = _graded_nodes(0.5 * t)
    s_left = u  # s in (0, t/2], graded toward 0
    s_right = t - u  # s in [t/2, t), graded toward t
    left = np.dot(w, R(t - s_left) * J(s_left))
    right = np.dot(w, R(t - s_right) * J(s_right))
    return (left + right) / t


# ---------------------------------------------------------------------------------------------
# Prony retardation times from polynomial roots
# ---------------------------------------------------------------------------------------------


def prony_retardation_times(E_inf: float, E_i, tau_i) -> np.ndarray:
    """Retardation times -1/s_k, s_k the roots of E_inf P(s) + sum_i E_i s tau_i P_i(s).

    P(s) = prod_j (1 + s tau_j), P_i = P / (1 + s tau_i). Fine for a handful of terms.
    """
    from numpy.polynomial import Polynomial

    E_i, tau_i = np.asarray(E_i, float), np.asarray(tau_i, float)
    lin = [Polynomial([1.0, tj]) for tj in tau_i]  # 1 + s tau_j
    P = Polynomial([1.0])
    for f in lin:
        P = P * f
    num = E_inf * P
    for i, (e, ti) in enumerate(zip(E_i, tau_i, strict=True)):
        Pi = Polynomial([0.0, e * ti])  # E_i tau_i s
        for j, f in enumerate(lin):
            if j != i:
                Pi = Pi * f
        num = num + Pi
    roots = num.trim().roots()
    roots = roots[np.abs(roots) > 1e-12 / tau_i.max()].real
    return np.sort(-1.0 / roots)


__all__ = [
    "quad_J_integral",
    "ml_series",
    "ml_asymptotic",
    "ml_spectral",
    "ml2_series_mp",
    "talbot_R",
    "s_J_hat",
    "carson_modulus",
    "fourier_modulus",
    "complex_J",
    "convolution_identity",
    "prony_retardation_times",
    "gamma_fn",
]
