"""Mittag-Leffler functions E_beta(-x) and E_{beta,b}(-x) for x >= 0, 0 < beta <= 1.

E_{beta,b}(z) = sum_k z^k / Gamma(beta k + b); E_beta = E_{beta,1} is the power-law
relaxation, E_{beta,2} gives the integral of the fractional Zener creep,
int_0^t E_beta(-(s/c)^beta) ds = t E_{beta,2}(-(t/c)^beta).

For 0 < beta < 1, E_{beta,b}(-x) is the inverse Laplace transform, evaluated at time 1, of

    F(s) = s**(beta - b) / (s**beta + x),

which is analytic in the plane cut along the negative real axis (the poles
s**beta = -x lie on other sheets). The complement 1/Gamma(b) - E_{beta,b}(-x) is the inverse
transform of x s**-b / (s**beta + x), which has no cancellation at small x. The Bromwich
integral is deformed onto the optimised cotangent ("Talbot") contour of Trefethen, Weideman &
Schmelzer (BIT 46, 2006)

    z(theta) = N (0.5017 theta cot(0.6407 theta) - 0.6122 + 0.2645 i theta),

and summed by the midpoint rule in theta with N nodes (geometric convergence ~3.89**-N,
rounding amplified by max|e^z| = e^{0.171 N}): N = 24 for b <= 1, N = 32 for b > 1 (the
discretisation error of the slowly decaying s**-b parts grows with b: at N = 24 it is 2e-12
for b = 2, at N = 32 3e-13). The same nodes serve every x, so the evaluation is one small
dense product.

Measured relative errors of E_beta (b = 1; tests/test_materials.py, docs/materials.md): 3e-14
against erfcx for beta = 1/2 over x = 1e-300..1e300; against the spectral integral and the
large-x expansion <= 3e-14 for beta <= 0.5, 1.4e-13 at 0.8, 1e-12 at 0.95, 7e-12 at 0.99;
against the power series (x <= 2) ~2e-14 up to beta = 0.99999. In the algebraic tail the
error grows roughly like 1e-14/(1 - beta) (about 5e-11 at beta = 0.999, 5e-10 at 0.9999
against the spectral integral). beta = 1 is exp(-x) exactly. E_{beta,2} and the complements
(tests/test_materials_fz.py, against the power series in 60-digit arithmetic and the large-x
expansion): <= 3e-13 for b = 2, <= 3e-12 for the complement at b = 1. beta = 1 uses the
closed forms exp(-x), (1 - e^-x)/x and their complements (b = 1 and b = 2 only).
"""

from __future__ import annotations

import math

import numpy as np

from labqc.errors import LabqcError
from labqc.materials._dimless import phi

__all__ = ["mittag_leffler"]


def _talbot(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z, weights, log z) of the n-node cotangent contour for inversion at time 1."""
    theta = -np.pi + (np.arange(n) + 0.5) * (2.0 * np.pi / n)
    z = n * (0.5017 * theta / np.tan(0.6407 * theta) - 0.6122 + 0.2645j * theta)
    dz = n * (
        0.5017 / np.tan(0.6407 * theta)
        - 0.5017 * 0.6407 * theta / np.sin(0.6407 * theta) ** 2
        + 0.2645j
    )
    # (1 / 2 pi i) * e^z * z'(theta) * (2 pi / N): the quadrature weights of the Bromwich integral
    return z, np.exp(z) * dz / (1j * n), np.log(z)


_N = 24
_Z, _W, _LOGZ = _talbot(_N)
_Z32, _W32, _LOGZ32 = _talbot(32)
_CHUNK = 65536
_B_MAX = 3.0


def _ml_neg(x: np.ndarray, beta: float) -> np.ndarray:
    """E_beta(-x) for validated float array ``x`` >= 0 and scalar 0 < beta <= 1."""
    x = np.asarray(x, dtype=float)
    if beta == 1.0:
        return np.exp(-x)
    out = np.ones(x.shape)
    flat = x.reshape(-1)
    res = out.reshape(-1)
    zb = np.exp(beta * _LOGZ)  # principal z**beta on the contour
    wz = _W * zb / _Z  # weights times z**(beta-1)
    pos = np.flatnonzero((flat > 0.0) & np.isfinite(flat))
    res[np.isinf(flat)] = 0.0
    for start in range(0, pos.size, _CHUNK):
        idx = pos[start : start + _CHUNK]
        vals = (wz[None, :] / (zb[None, :] + flat[idx, None])).sum(axis=1).real
        res[idx] = vals
    return out


def _ml2_neg(x: np.ndarray, beta: float, b: float, complement: bool = False) -> np.ndarray:
    """E_{beta,b}(-x), or 1/Gamma(b) - E_{beta,b}(-x) when ``complement``, for validated x >= 0.

    ``beta`` in (0, 1], ``b`` in (0, 3]; for beta = 1 only b = 1 and b = 2 (closed forms).
    """
    x = np.asarray(x, dtype=float)
    if b == 1.0 and not complement:
        return _ml_neg(x, beta)
    if beta == 1.0:
        return _ml2_exp(x, b, complement)
    z, w, logz = (_Z, _W, _LOGZ) if b <= 1.0 else (_Z32, _W32, _LOGZ32)
    at_zero = 0.0 if complement else 1.0 / math.gamma(b)
    out = np.full(x.shape, at_zero)
    flat = x.reshape(-1)
    res = out.reshape(-1)
    zq = np.exp(beta * logz)  # principal z**beta on the contour
    wz = w * np.exp(-b * logz) if complement else w * np.exp((beta - b) * logz)
    pos = np.flatnonzero((flat > 0.0) & np.isfinite(flat))
    res[np.isinf(flat)] = 1.0 / math.gamma(b) if complement else 0.0
    for start in range(0, pos.size, _CHUNK):
        idx = pos[start : start + _CHUNK]
        xs = flat[idx, None]
        num = wz[None, :] * xs if complement else wz[None, :]
        res[idx] = (num / (zq[None, :] + xs)).sum(axis=1).real
    return out


def _ml2_exp(x: np.ndarray, b: float, complement: bool) -> np.ndarray:
    """E_{1,b}(-x) (or its complement) in closed form for b = 1 and b = 2."""
    if b == 1.0:
        return -np.expm1(-x) if complement else np.exp(-x)
    if b != 2.0:
        raise LabqcError(f"for beta = 1 the second parameter b must be 1 or 2, got {b:g}")
    out = np.full(x.shape, 0.0 if complement else 1.0)
    pos = x > 0.0
    xp = x[pos]
    with np.errstate(invalid="ignore"):  # inf/inf: the limits are set below
        if complement:  # phi(x) ~ x^2/2 underflows for x < 1e-154: use x/2 (error x/3)
            out[pos] = np.where(xp < 1e-100, 0.5 * xp, phi(xp) / np.maximum(xp, 1e-100))
        else:
            out[pos] = -np.expm1(-xp) / xp
    out[np.isinf(x)] = 1.0 if complement else 0.0
    return out


def mittag_leffler(z, beta: float, b: float = 1.0):
    """Mittag-Leffler function E_{beta,b}(z) for real z <= 0, 0 < beta <= 1, 0 < b <= 3.

    Parameters
    ----------
    z : array_like
        Real arguments <= 0.
    beta : float
        Order, 0 < beta <= 1 (beta = 1 gives exp(z), beta = 1/2 gives erfcx(-z)).
    b : float, optional
        Second parameter, 0 < b <= 3 (default 1: the one-parameter E_beta). For beta = 1 only
        b = 1 (exp(z)) and b = 2 ((e^z - 1)/z) are available.

    Returns
    -------
    ndarray or float
        E_{beta,b}(z); relative error <= ~1e-11 for beta <= 0.99 (see the module docstring).

    Raises
    ------
    LabqcError
        beta or b out of range, or an argument that is not real and <= 0.
    """
    q = float(beta)
    if not (0.0 < q <= 1.0):
        raise LabqcError(f"beta must be in (0, 1], got {q:g}")
    bb = float(b)
    if not (0.0 < bb <= _B_MAX):
        raise LabqcError(f"b must be in (0, {_B_MAX:g}], got {bb:g}")
    if q == 1.0 and bb not in (1.0, 2.0):
        raise LabqcError(f"for beta = 1 the second parameter b must be 1 or 2, got {bb:g}")
    arr = np.asarray(z, dtype=float)
    if np.any(np.isnan(arr)) or np.any(arr > 0.0):
        raise LabqcError("mittag_leffler supports real arguments z <= 0 only")
    val = _ml2_neg(-arr, q, bb)
    return float(val) if arr.ndim == 0 else val
