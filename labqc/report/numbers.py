"""Numbers in the report tables: display units and consistent significant figures.

One quantity is shown with one number of decimals throughout a table (its values, mean, SD,
minimum, maximum and spec limits), chosen so that its typical magnitude has
:data:`SIGNIFICANT` significant figures; the coefficient of variation always with 2 decimals.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["SIGNIFICANT", "display_factor", "decimals", "fixed", "cv_percent", "band_text"]

#: Significant figures of a quantity's typical value.
SIGNIFICANT = 4

_FACTOR = {"m": 1e3, "s": 1e3, "Pa": 1e-3}


def display_factor(unit: str) -> float:
    """SI -> display unit factor (m -> mm, s -> ms, Pa -> kPa)."""
    return _FACTOR.get(unit, 1.0)


def _finite(values: Iterable) -> list[float]:
    out = []
    for v in values:
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return out


def decimals(values: Iterable, unit: str = "", sig: int = SIGNIFICANT) -> int:
    """Decimals giving ``sig`` significant figures to the median magnitude of ``values`` (SI,
    shown in the display unit of ``unit``); 0 for an empty or all-zero column, at most 6."""
    f = display_factor(unit)
    mags = sorted(abs(v * f) for v in _finite(values) if v != 0.0)
    if not mags:
        return 0
    typical = mags[len(mags) // 2]
    return int(min(6, max(0, sig - 1 - math.floor(math.log10(typical)))))


def fixed(v, unit: str, d: int) -> str:
    """``v`` (SI) in the display unit of ``unit`` with ``d`` decimals (``"n/a"`` if missing);
    the minus sign is U+2212."""
    if not _finite([v]):
        return "n/a"
    x = float(v) * display_factor(unit)
    s = f"{x:.{d}f}"
    if float(s) == 0.0:
        s = s.lstrip("-")
    return s.replace("-", "−")


def cv_percent(mean, sd) -> str:
    """Coefficient of variation 100·SD/|mean| [%] with 2 decimals (``"n/a"`` if undefined)."""
    if not _finite([mean, sd]) or mean == 0.0:
        return "n/a"
    return f"{100.0 * abs(sd / mean):.2f}"


def band_text(lo, hi, unit: str, d: int) -> tuple[str, str]:
    """The spec limits as two cells (``"–"`` where a side is open)."""
    return (fixed(lo, unit, d) if lo is not None else "–",
            fixed(hi, unit, d) if hi is not None else "–")
