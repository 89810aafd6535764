"""Local-polynomial smoothing and differentiation (thesis §4.1.2, Appendix A.4).

For every sample a least-squares polynomial of ``order`` is fitted to the ``k = 2n + 1``
samples centred on it (the thesis' moving least squares with unit weights) and its value,
first and second time derivative at that sample are returned.

* Uniform sampling without gaps: the Savitzky–Golay filter (scipy's coefficients, one
  fused numba pass for value and both derivatives), identical to
  ``scipy.signal.savgol_filter(mode='interp')`` (fast path).
* Non-uniform timestamps or gaps: the numba kernel :func:`labqc.signal._kernels._local_poly`
  fits each window in its real sample times.
* Edges: the window is shifted inward so it always holds ``k`` samples, and the edge
  polynomial is evaluated at the edge samples (scipy's ``'interp'`` rule).
* Gaps: invalid samples (sensor error codes, NaN, dropouts) and missing samples (a time
  step longer than 1.5 median steps) are left out of the fits; windows are taken over the
  ``k`` nearest *valid* samples. A gap of at most ``max_gap`` missing samples is bridged
  and the invalid samples inside it get fitted values, marked in ``Smoothed.filled``.
  A longer gap is refused (:class:`~labqc.errors.LabqcError`). Invalid samples before the
  first or after the last valid sample are not extrapolated (NaN outputs).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from labqc.errors import LabqcError

__all__ = ["Gap", "Smoothed", "find_gaps", "noise_gain", "smooth", "smooth_trace"]

#: Largest polynomial order accepted (higher orders are numerically pointless here).
MAX_ORDER = 6
#: A time step longer than this many median steps counts as missing samples.
GAP_STEP_FACTOR = 1.5
#: Relative spread of the time steps below which sampling counts as uniform.
UNIFORM_RTOL = 1e-9


@dataclass(frozen=True)
class Gap:
    """A run of missing or invalid samples between two valid samples.

    Attributes
    ----------
    before, after : int
        Indices (into the full trace) of the valid samples enclosing the gap.
    n_missing : int
        Number of samples missing between them (invalid samples plus samples absent from
        the time base, counted in median time steps).
    t_start, t_stop : float
        Times of the enclosing valid samples [s].
    kind : str
        ``"invalid"`` when invalid samples lie inside the gap, else ``"missing"``.
    """

    before: int
    after: int
    n_missing: int
    t_start: float
    t_stop: float
    kind: str

    def describe(self) -> str:
        """One-line human description."""
        what = "invalid samples (NaN / sensor error)" if self.kind == "invalid" else (
            "missing samples")
        return (f"{self.n_missing} {what} between t={self.t_start:.6g} s and "
                f"t={self.t_stop:.6g} s (samples {self.before}..{self.after})")


@dataclass(frozen=True, eq=False)
class Smoothed:
    """Result of :func:`smooth`: local-polynomial value and derivatives at every sample.

    Attributes
    ----------
    t : ndarray
        Sample times [s] (the input times).
    x : ndarray
        Smoothed value [unit of the input, e.g. m].
    dx : ndarray
        First time derivative [unit/s].
    d2x : ndarray
        Second time derivative [unit/s²] (zero for ``order < 2``).
    filled : ndarray of bool
        True where the input sample was invalid and the output is the fit through its
        neighbours (a bridged short gap).
    window : int
        Window length k = 2n + 1 [samples].
    order : int
        Polynomial order.
    method : str
        ``"savgol"`` (uniform fast path) or ``"kernel"`` (numba, real timestamps).
    gaps : tuple of Gap
        The bridged gaps.
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    d2x: np.ndarray
    filled: np.ndarray
    window: int
    order: int
    method: str
    gaps: tuple[Gap, ...] = ()


def _check_times(t: np.ndarray) -> None:
    if not np.isfinite(t).all():
        raise LabqcError("sample times must all be finite numbers")
    dt = np.diff(t)
    if dt.min() <= 0:
        i = int(np.argmax(dt <= 0))
        raise LabqcError(
            f"sample times must increase strictly; sample {i + 1} (t={float(t[i + 1]):.9g} s) "
            f"does not follow t={float(t[i]):.9g} s"
        )


def _check_window(window, order) -> tuple[int, int]:
    if isinstance(window, bool) or int(window) != window:
        raise LabqcError(f"window must be an odd integer number of samples, got {window!r}")
    if isinstance(order, bool) or int(order) != order:
        raise LabqcError(f"order must be an integer 0..{MAX_ORDER}, got {order!r}")
    window, order = int(window), int(order)
    if window < 3 or window % 2 == 0:
        raise LabqcError(f"window must be an odd number of samples >= 3 (k = 2n+1), got {window}")
    if not 0 <= order <= MAX_ORDER:
        raise LabqcError(f"order must be an integer 0..{MAX_ORDER}, got {order}")
    if order >= window:
        raise LabqcError(
            f"order {order} needs a window of at least {order + 1} samples (odd), got {window}"
        )
    return window, order


def _median_step(t: np.ndarray) -> float:
    return float(np.median(np.diff(t)))


def find_gaps(t, valid=None, dt: float | None = None) -> list[Gap]:
    """Gaps between consecutive valid samples.

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times [s].
    valid : array_like of bool, optional
        Validity of each sample (default all valid).
    dt : float, optional
        Nominal sample step [s]; default the median step of ``t``.

    Returns
    -------
    list of Gap
        In time order. Invalid samples before the first / after the last valid sample are
        not gaps (they are outside the valid record).
    """
    t = np.asarray(t, dtype=float)
    valid = np.ones(t.size, bool) if valid is None else np.asarray(valid, bool)
    if dt is None:
        dt = _median_step(t)
    idx = np.flatnonzero(valid)
    if idx.size < 2:
        return []
    steps = np.diff(t[idx]) / dt
    n_missing = np.rint(steps).astype(np.int64) - 1
    # a long step that rounds to one sample still counts when it exceeds the factor
    n_missing = np.where((steps > GAP_STEP_FACTOR) & (n_missing < 1), 1, n_missing)
    n_missing = np.where(steps > GAP_STEP_FACTOR, n_missing, 0)
    between = np.diff(idx) - 1  # invalid samples present in the record
    n_missing = np.maximum(n_missing, between)
    out = []
    for j in np.flatnonzero(n_missing > 0):
        a, b = int(idx[j]), int(idx[j + 1])
        out.append(Gap(before=a, after=b, n_missing=int(n_missing[j]), t_start=float(t[a]),
                       t_stop=float(t[b]), kind="invalid" if between[j] > 0 else "missing"))
    return out


@functools.lru_cache(maxsize=512)
def _savgol_unit(window: int, order: int, deriv: int) -> np.ndarray:
    """Savitzky–Golay coefficients of the ``deriv``-th derivative at the centre of
    ``window`` unit-spaced samples (dot form), as ``scipy.signal.savgol_coeffs(...,
    use="dot")``: the minimum-norm solution of Σ_j c_j j^i = i!·δ_{i,deriv}, i <= order
    (tested equal to scipy's to 1e-12). Cached and numpy-only (importing scipy.signal
    costs ~0.5 s per process)."""
    h = (window - 1) // 2
    j = np.arange(-h, window - h, dtype=float)
    A = j[None, :] ** np.arange(order + 1)[:, None]
    y = np.zeros(order + 1)
    y[deriv] = float(math.factorial(deriv))
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    c.setflags(write=False)
    return c


def savgol_coefficients(window: int, order: int, deriv: int = 0, delta: float = 1.0
                        ) -> np.ndarray:
    """Savitzky–Golay coefficients (dot form) for samples spaced ``delta``."""
    if deriv > order:
        return np.zeros(window)
    return np.ascontiguousarray(_savgol_unit(int(window), int(order), int(deriv))
                                / float(delta) ** deriv)


def noise_gain(window: int, order: int, deriv: int) -> float:
    """Noise amplification of the centred local-polynomial estimate (uniform sampling).

    For white noise of standard deviation σ on samples spaced dt, the estimate of the
    ``deriv``-th derivative at the window centre has standard deviation
    ``σ · noise_gain(window, order, deriv) / dt**deriv``: the Euclidean norm of the
    Savitzky–Golay coefficients.
    """
    window, order = _check_window(window, order)
    if deriv > order:
        return 0.0
    return float(np.linalg.norm(_savgol_unit(window, order, deriv)))


def _is_uniform(t: np.ndarray) -> bool:
    """All steps equal to the mean step within ``UNIFORM_RTOL`` plus the rounding of the
    time values themselves (a few ulps of the largest time), without a sort."""
    dt = np.diff(t)
    mean = (t[-1] - t[0]) / (t.size - 1)
    tol = UNIFORM_RTOL * mean + 4.0 * np.finfo(float).eps * max(abs(t[0]), abs(t[-1]))
    return bool(max(dt.max() - mean, mean - dt.min()) <= tol)


def smooth(t, x, window: int, order: int = 3, *, valid=None, max_gap: int = 3,
           method: str = "auto") -> Smoothed:
    """Local least-squares polynomial value and first two derivatives at every sample.

    Parameters
    ----------
    t : array_like
        Sample times [s], finite and strictly increasing (uniform or not).
    x : array_like
        Samples (e.g. position [m]); NaN marks an invalid sample.
    window : int
        Odd window length k = 2n + 1 [samples], larger than ``order``.
    order : int, default 3
        Polynomial order 0..6. Orders 2 and 3 give the same value and second derivative
        at the centre of a uniform window; order 3 has the smaller velocity bias.
    valid : array_like of bool, optional
        False marks invalid samples (combined with ``isfinite(x)``).
    max_gap : int, default 3
        Longest bridgeable gap [missing samples]; a longer gap raises.
    method : {"auto", "savgol", "kernel"}
        ``auto`` uses savgol_filter for uniform, gap-free data and the kernel otherwise.

    Returns
    -------
    Smoothed

    Raises
    ------
    LabqcError
        Bad times, window or order, too few valid samples, or a gap longer than ``max_gap``.
    """
    t = np.ascontiguousarray(t, dtype=float)
    x = np.ascontiguousarray(x, dtype=float)
    if t.ndim != 1 or x.ndim != 1 or t.shape != x.shape:
        raise LabqcError("t and x must be 1-D arrays of the same length")
    if method not in ("auto", "savgol", "kernel"):
        raise LabqcError(f"method must be 'auto', 'savgol' or 'kernel', got {method!r}")
    window, order = _check_window(window, order)
    if isinstance(max_gap, bool) or int(max_gap) != max_gap or max_gap < 0:
        raise LabqcError(f"max_gap must be a non-negative integer [samples], got {max_gap!r}")
    if t.size < 2:
        raise LabqcError(f"too few samples: {t.size}; the window needs {window}")
    _check_times(t)
    ok = np.isfinite(x)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != x.shape:
            raise LabqcError("the validity mask must have one entry per sample")
        ok &= valid
    n_ok = int(np.count_nonzero(ok))
    if n_ok < window:
        raise LabqcError(
            f"too few valid samples: {n_ok} valid of {t.size}; the window needs {window}"
        )
    # fast check first (no sort): uniform steps and all samples valid means no gaps
    uniform = n_ok == t.size and _is_uniform(t)
    gaps: list[Gap] = []
    if not uniform:
        gaps = find_gaps(t, ok, _median_step(t))
        long = [g for g in gaps if g.n_missing > max_gap]
        if long:
            raise LabqcError(
                f"gap too long to bridge: {long[0].describe()}; at most max_gap={max_gap} "
                f"missing samples can be bridged (crop the trace or raise max_gap)"
            )
    if method == "savgol" and not uniform:
        raise LabqcError("method 'savgol' needs uniform sampling without gaps; use 'kernel'")
    if method == "savgol" or (method == "auto" and uniform):
        return _smooth_savgol(t, x, window, order)
    return _smooth_kernel(t, x, ok, window, order, tuple(gaps))


def _smooth_savgol(t, x, window, order) -> Smoothed:
    """Uniform sampling: Savitzky–Golay coefficients applied as three correlations in the
    interior; the ``n`` edge samples on each side get the shifted-window fit, i.e.
    ``savgol_filter(mode='interp')``: one least-squares polynomial over the first (last)
    ``window`` samples, evaluated at each edge sample. numpy only, so a rig-sized trace
    loads no compiled kernel (the numba cache costs ~0.4 s per process)."""
    n_tot = t.size
    delta = (t[-1] - t[0]) / (n_tot - 1)
    h = (window - 1) // 2
    out = [np.empty(n_tot) for _ in range(3)]
    for d in range(3):
        c = savgol_coefficients(window, order, d, delta)
        out[d][h:n_tot - h] = np.correlate(x, c, mode="valid")
    for sl, edge in ((slice(0, window), np.arange(h)),
                     (slice(n_tot - window, n_tot), np.arange(n_tot - h, n_tot))):
        _edge_fit(t[sl], x[sl], t[edge], order, out, edge)
    return Smoothed(t=t, x=out[0], dx=out[1], d2x=out[2], filled=np.zeros(n_tot, bool),
                    window=window, order=order, method="savgol")


def _edge_fit(tw, xw, tq, order, out, idx) -> None:
    """Least-squares polynomial of ``order`` through ``(tw, xw)`` (scaled, centred
    coordinates), its value and first two time derivatives at ``tq`` written to
    ``out[0..2][idx]``."""
    if idx.size == 0:
        return
    mid, half = 0.5 * (tw[0] + tw[-1]), 0.5 * (tw[-1] - tw[0]) or 1.0
    s = (tw - mid) / half
    coef = np.linalg.lstsq(s[:, None] ** np.arange(order + 1), xw, rcond=None)[0]
    poly = np.polynomial.Polynomial(coef)
    sq = (tq - mid) / half
    out[0][idx] = poly(sq)
    out[1][idx] = poly.deriv(1)(sq) / half if order >= 1 else 0.0
    out[2][idx] = poly.deriv(2)(sq) / half ** 2 if order >= 2 else 0.0


def _smooth_kernel(t, x, ok, window, order, gaps) -> Smoothed:
    from labqc.signal._kernels import _local_poly

    idx = np.flatnonzero(ok)
    tv = np.ascontiguousarray(t[idx])
    xv = np.ascontiguousarray(x[idx])
    first, last = int(idx[0]), int(idx[-1])
    q = np.arange(first, last + 1)
    tq = np.ascontiguousarray(t[q])
    # centre of each query: the nearest valid sample in time
    pos = np.searchsorted(tv, tq)
    pos = np.clip(pos, 1, tv.size - 1)
    left_closer = (tq - tv[pos - 1]) <= (tv[pos] - tq)
    centre = np.where(left_closer, pos - 1, pos).astype(np.int64)
    o0 = np.empty(q.size)
    o1 = np.empty(q.size)
    o2 = np.empty(q.size)
    _local_poly(tv, xv, tq, centre, (window - 1) // 2, order, o0, o1, o2)
    n = t.size
    x0 = np.full(n, np.nan)
    x1 = np.full(n, np.nan)
    x2 = np.full(n, np.nan)
    x0[q], x1[q], x2[q] = o0, o1, o2
    filled = np.zeros(n, bool)
    filled[q] = ~ok[q]
    return Smoothed(t=t, x=x0, dx=x1, d2x=x2, filled=filled, window=window, order=order,
                    method="kernel", gaps=gaps)


def smooth_trace(trace, window: int, order: int = 3, *, max_gap: int = 3,
                 method: str = "auto") -> Smoothed:
    """:func:`smooth` applied to a :class:`labqc.trace.Trace` (position [m] vs time [s])."""
    return smooth(trace.t, trace.x, window, order, valid=trace.valid, max_gap=max_gap,
                  method=method)
