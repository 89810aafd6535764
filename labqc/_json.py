"""JSON-safe conversion shared by the CLI, the trace files and the QC results."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["to_jsonable", "finite_or_none"]


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths and non-finite floats into JSON-safe values
    (NaN → null, ±inf → "inf"/"-inf"); dict keys become strings. numpy is imported lazily so
    that ``labqc --help`` stays light."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if type(obj).__module__ == "numpy":
        import numpy as np

        if isinstance(obj, np.ndarray):
            return to_jsonable(obj.tolist())
        if isinstance(obj, np.generic):
            obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def finite_or_none(v: Any) -> float | None:
    """``float(v)`` when it is a finite number, else None (missing, text, NaN, ±inf): the
    numbers of the QC results, the register and the rig's shot lines."""
    if v is None:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None
