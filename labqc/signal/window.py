"""Automatic choice of the smoothing window (documented in docs/analysis.md).

Criterion: the window ``k`` minimises the estimated root-mean-square error of the peak
deceleration, the fragile feature (thesis Fig. 4.2),

    RMSE(k)² = B(k)² + σ_a(k)²,

* ``σ_a(k) = σ_x · ‖w₂(k)‖ / Δt²`` — the noise of the second-derivative estimate, from the
  measured position noise σ_x (free-run residuals) and the Savitzky–Golay coefficients
  ``w₂`` of the window (exact for white noise);
* ``B(k) = β · m_q(k)`` — the leading smoothing bias of a local polynomial of order p at a
  smooth peak, ``m_q(k) = Σ_j w₂,j · j^q / q!`` with ``q = p + 2`` (p even) or ``p + 1``
  (p odd), ``β = x^{(q)}·Δt^{q−2}`` the (unknown) derivative at the peak. β is estimated by
  regressing the measured peak deceleration â(k) on m_q(k) over the windows whose noise
  is small (σ_a < 5 % of the peak); this is a plug-in bandwidth selector (Fan & Gijbels
  1996, ch. 4) with the pilot replaced by the bias's known dependence on k.

When the regression is not usable (too few low-noise windows) the smallest window with
``σ_a ≤ 2 %`` of the peak deceleration is taken (the noise-target rule).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
from labqc.signal.smoothing import savgol_coefficients

__all__ = ["WindowChoice", "bias_factor", "candidate_windows", "choose_window", "odd_window"]

#: Windows whose relative deceleration noise is below this enter the bias regression.
REGRESSION_NOISE = 0.05
#: Noise target of the fallback rule (relative noise of the peak deceleration).
NOISE_TARGET = 0.02


def odd_window(k: float, minimum: int = 3) -> int:
    """Nearest odd integer >= ``minimum`` to ``k``."""
    k = int(round(k))
    if k % 2 == 0:
        k += 1
    return max(k, minimum if minimum % 2 else minimum + 1)


#: Most candidate windows of the automatic choice: below, every odd window is tried; above
#: (fast sampling: long contacts in samples), a geometric grid of this many windows.
MAX_CANDIDATES = 40


def candidate_windows(k_min: int, k_max: int, n_max: int = MAX_CANDIDATES) -> list[int]:
    """Odd candidate windows from ``k_min`` to ``k_max``: all of them if there are at most
    ``n_max``, else ``n_max`` spaced geometrically (the bias and the noise of the second
    derivative vary as powers of the window, so a geometric grid resolves the optimum
    equally well at every scale; the full sweep costs O(n²) in the contact's samples)."""
    k_min, k_max = int(k_min), max(int(k_max), int(k_min))
    if (k_max - k_min) // 2 + 1 <= n_max:
        return list(range(k_min, k_max + 1, 2))
    g = np.geomspace(k_min, k_max, n_max)
    out = sorted({min(odd_window(v, k_min), k_max if k_max % 2 else k_max - 1) for v in g})
    return out


def bias_factor(window: int, order: int) -> float:
    """Leading bias factor ``m_q = Σ_j w₂,j·j^q/q!`` of the centred second derivative.

    The bias of the order-``order`` local-polynomial second derivative over ``window``
    uniform samples at a smooth point is ``x^{(q)}·Δt^{q−2}·m_q`` (to leading order).
    """

    q = order + 2 if order % 2 == 0 else order + 1
    w = savgol_coefficients(window, order, 2)
    n = (window - 1) // 2
    j = np.arange(-n, n + 1, dtype=float)
    return float(w @ j ** q) / factorial(q)


@dataclass(frozen=True)
class WindowChoice:
    """The automatic window and the evidence behind it.

    Attributes
    ----------
    window : int
        Chosen window [samples].
    rule : str
        ``"min-rmse"`` (bias–noise balance) or ``"noise-target"`` (fallback).
    table : tuple of tuple
        Rows ``(k, a_peak [m/s²], sigma_a [m/s²], bias [m/s²], rmse [m/s²])``.
    beta : float
        Estimated bias coefficient (NaN with the fallback rule).
    """

    window: int
    rule: str
    table: tuple
    beta: float


def choose_window(windows, a_peak, sigma_a, order: int) -> WindowChoice:
    """Pick the window from a sweep of peak decelerations.

    Parameters
    ----------
    windows : sequence of int
        Candidate windows, increasing.
    a_peak : sequence of float
        Peak deceleration [m/s²] measured with each window.
    sigma_a : sequence of float
        Noise standard deviation of the deceleration estimate [m/s²] for each window.
    order : int
        Polynomial order.
    """
    k = np.asarray(windows, int)
    a = np.asarray(a_peak, float)
    s = np.asarray(sigma_a, float)
    m = np.array([bias_factor(int(kk), order) for kk in k])
    ok = np.isfinite(a) & (s < REGRESSION_NOISE * np.abs(a))
    beta = float("nan")
    rule = "noise-target"
    if ok.sum() >= 3:
        # weighted least squares a = a0 + C·m (the weights trust the low-noise windows)
        w = 1.0 / np.maximum(s[ok], 1e-12)
        A = np.column_stack([np.ones(ok.sum()), m[ok]]) * w[:, None]
        coef, *_ = np.linalg.lstsq(A, a[ok] * w, rcond=None)
        beta = float(coef[1])
        bias = beta * m
        rmse = np.sqrt(bias ** 2 + s ** 2)
        rmse = np.where(np.isfinite(a), rmse, np.inf)
        best = int(np.argmin(rmse))
        rule = "min-rmse"
    else:
        bias = np.full(k.size, np.nan)
        rmse = np.full(k.size, np.nan)
        target = s <= NOISE_TARGET * np.abs(a)
        best = int(np.argmax(target)) if target.any() else int(k.size - 1)
    table = tuple((int(k[i]), float(a[i]), float(s[i]), float(bias[i]), float(rmse[i]))
                  for i in range(k.size))
    return WindowChoice(window=int(k[best]), rule=rule, table=table, beta=beta)
