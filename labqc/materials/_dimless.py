"""Dimensionless creep functions and cancellation-free integrals (private).

Times are x = t/tau and compliances are scaled by the model's reference modulus E_ref, so
``J(t) = Jt(t/tau) / E_ref``. The helpers ``phi``, ``psi`` and ``chi`` evaluate the parts of the
closed-form integrals of J that cancel catastrophically in their textbook form at small
arguments; each switches to its Taylor series there.
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []  # private module

# Taylor coefficients ------------------------------------------------------------------------
# phi(y) = y - (1 - e^-y) = sum_{n>=2} (-1)^n y^n / n!
_PHI_C = np.array([(-1.0) ** n / math.factorial(n) for n in range(2, 20)])
# psi(s) = s^2 - 2 + 2 (1 + s) e^-s = sum_{n>=3} 2 (-1)^(n+1) (n-1) s^n / n!
_PSI_C = np.array([2.0 * (-1.0) ** (n + 1) * (n - 1) / math.factorial(n) for n in range(3, 26)])
# chi(x) = (1 + x) log1p(x) - x = sum_{n>=2} (-1)^n x^n / (n (n-1))
_CHI_C = np.array([(-1.0) ** n / (n * (n - 1)) for n in range(2, 22)])


def _horner(y: np.ndarray, coef: np.ndarray) -> np.ndarray:
    acc = np.zeros_like(y)
    for c in coef[::-1]:
        acc = acc * y + c
    return acc


def phi(y: np.ndarray) -> np.ndarray:
    """y + expm1(-y) = y - (1 - e^-y) >= 0, accurate to rounding for all y >= 0."""
    y = np.asarray(y, dtype=float)
    out = np.array(y + np.expm1(-y), dtype=float)
    small = y < 0.1
    if np.any(small):
        ys = y[small]
        out[small] = ys * ys * _horner(ys, _PHI_C)
    return out


def psi(s: np.ndarray) -> np.ndarray:
    """s**2 - 2 + 2 (1 + s) exp(-s) >= 0 (SRKV integral, s = sqrt(t/tau))."""
    s = np.asarray(s, dtype=float)
    out = np.array(s * s - 2.0 + 2.0 * (1.0 + s) * np.exp(-s), dtype=float)
    small = s < 1.0
    if np.any(small):
        ss = s[small]
        out[small] = ss**3 * _horner(ss, _PSI_C)
    return out


def chi(x: np.ndarray) -> np.ndarray:
    """(1 + x) log1p(x) - x >= 0 (LOG integral)."""
    x = np.asarray(x, dtype=float)
    out = np.array((1.0 + x) * np.log1p(x) - x, dtype=float)
    small = x < 0.1
    if np.any(small):
        xs = x[small]
        out[small] = xs * xs * _horner(xs, _CHI_C)
    return out


# dimensionless creep compliances E_ref * J(tau x) (declared per model in the registry) ------
def j_pl(x: np.ndarray, beta: float) -> np.ndarray:
    return 1.0 + np.power(x, beta)


def j_srkv(x: np.ndarray, gamma: float) -> np.ndarray:
    return 1.0 - gamma * np.exp(-np.sqrt(x))


def j_log(x: np.ndarray, lam: float) -> np.ndarray:
    return 1.0 + lam * np.log1p(x)


def sum_exp(x: np.ndarray, amp: np.ndarray, times: np.ndarray, *, creep: bool) -> np.ndarray:
    """sum_k amp_k (1 - exp(-x/times_k)) if ``creep`` else sum_k amp_k exp(-x/times_k).

    Evaluated in row chunks so that large time arrays do not allocate huge temporaries.
    """
    x = np.asarray(x, dtype=float)
    flat = x.reshape(-1)
    out = np.zeros(flat.shape)
    if amp.size == 0:
        return out.reshape(x.shape)
    chunk = max(1, 2_000_000 // amp.size)
    inv = 1.0 / times
    for s in range(0, flat.size, chunk):
        arg = -flat[s : s + chunk, None] * inv[None, :]
        basis = -np.expm1(arg) if creep else np.exp(arg)
        out[s : s + chunk] = basis @ amp
    return out.reshape(x.shape)


def sum_creep_integral(x: np.ndarray, amp: np.ndarray, times: np.ndarray) -> np.ndarray:
    """sum_k amp_k * int_0^x (1 - exp(-u/times_k)) du = sum_k amp_k times_k phi(x/times_k)."""
    x = np.asarray(x, dtype=float)
    flat = x.reshape(-1)
    out = np.zeros(flat.shape)
    if amp.size == 0:
        return out.reshape(x.shape)
    chunk = max(1, 2_000_000 // amp.size)
    w = amp * times
    for s in range(0, flat.size, chunk):
        y = flat[s : s + chunk, None] / times[None, :]
        out[s : s + chunk] = phi(y) @ w
    return out.reshape(x.shape)
