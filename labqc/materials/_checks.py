"""Input validation and array helpers of the materials package (private).

Plain Python, shared by the material interface (:mod:`labqc.materials.base`), the model
constructors and the Dirichlet series: finite reals, ranges with messages that state the
allowed values, time and frequency arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from labqc.errors import LabqcError

__all__: list[str] = []  # private module


def _as_finite_float(name: str, value: Any, unit: str = "") -> float:
    """Return ``value`` as a finite float or raise :class:`LabqcError` naming ``name``."""
    u = f" [{unit}]" if unit else ""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise LabqcError(f"{name}{u} must be a finite real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise LabqcError(f"{name}{u} must be a finite real number, got {v!r}")
    return v


def _check_range(
    name: str,
    value: Any,
    lo: float | None,
    hi: float | None,
    *,
    lo_closed: bool,
    hi_closed: bool,
    unit: str = "",
) -> float:
    """Validate ``lo <(=) value <(=) hi``; the message states the allowed range."""
    v = _as_finite_float(name, value, unit)
    ok_lo = lo is None or (v >= lo if lo_closed else v > lo)
    ok_hi = hi is None or (v <= hi if hi_closed else v < hi)
    if ok_lo and ok_hi:
        return v
    u = f" {unit}" if unit else ""
    if hi is None:
        allowed = f"{'>=' if lo_closed else '>'} {lo:g}{u}"
        raise LabqcError(f"{name} must be {allowed}, got {v:g}")
    if lo is None:  # pragma: no cover - not used by the models
        allowed = f"{'<=' if hi_closed else '<'} {hi:g}{u}"
        raise LabqcError(f"{name} must be {allowed}, got {v:g}")
    lb = "[" if lo_closed else "("
    rb = "]" if hi_closed else ")"
    raise LabqcError(f"{name} must be in {lb}{lo:g}, {hi:g}{rb}{u}, got {v:g}")


def _positive(name: str, value: Any, unit: str) -> float:
    return _check_range(name, value, 0.0, None, lo_closed=False, hi_closed=False, unit=unit)


def _poisson(value: Any) -> float:
    return _check_range("nu", value, 0.0, 0.5, lo_closed=True, hi_closed=False)


def _time_array(t: Any, what: str = "t") -> tuple[np.ndarray, bool]:
    """Convert ``t`` [s] to a float array; raise unless every entry is finite and >= 0."""
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise LabqcError(f"{what} must be real numbers [s], got {t!r}") from None
    if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr < 0.0)):
        raise LabqcError(f"{what} must be finite and >= 0 [s]")
    return arr, arr.ndim == 0


def _freq_array(omega: Any) -> tuple[np.ndarray, bool]:
    """Convert ``omega`` [rad/s] to a float array; raise unless finite and >= 0."""
    try:
        arr = np.asarray(omega, dtype=float)
    except (TypeError, ValueError):
        raise LabqcError(f"omega must be real numbers [rad/s], got {omega!r}") from None
    if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr < 0.0)):
        raise LabqcError("omega must be finite and >= 0 [rad/s]")
    return arr, arr.ndim == 0


def _out(values: np.ndarray, scalar: bool):
    """Return a Python-friendly scalar for scalar input, else the array."""
    if scalar:
        return values.reshape(()).item()
    return values


def _fmt(v: float) -> str:
    return f"{v:.3g}"
