"""Test conditions of a lot in words: standard, conditioning and density, from the spec's
``[conditions]`` and the lot's ``lot.toml`` ``[conditions]`` ("not stated" otherwise).

Keys (the same in both files; the spec states the requirement, ``lot.toml`` what was done):
``standard`` (text), ``conditioning_temperature_C``, ``conditioning_humidity_percent``,
``conditioning_time_h``, ``density_kg_m3``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CONDITION_ROWS", "condition_rows"]

NOT_STATED = "not stated"

#: (TOML key, label, spec attribute, SI -> shown value, unit shown).
CONDITION_ROWS = (
    ("standard", "test standard / method", "standard", None, ""),
    ("conditioning_temperature_C", "conditioning temperature", "conditioning_temperature",
     lambda k: k - 273.15, "°C"),
    ("conditioning_humidity_percent", "conditioning relative humidity", "conditioning_humidity",
     lambda f: 100.0 * f, "%"),
    ("conditioning_time_h", "conditioning time", "conditioning_time", lambda s: s / 3600.0,
     "h"),
    ("density_kg_m3", "foam density", "density", lambda d: d, "kg/m³"),
)


def _show(v: Any, unit: str) -> str:
    if v is None:
        return NOT_STATED
    if isinstance(v, str):
        return v
    return f"{float(v):.4g} {unit}".strip()


def condition_rows(spec_conditions: Any, manifest: dict[str, Any] | None) -> list[list[str]]:
    """``[[label, spec, this lot], ...]`` for the standard, conditioning and density.

    Parameters
    ----------
    spec_conditions : labqc.qc.spec.TestConditions
        The spec's conditions (SI: K, fraction, s, kg/m^3; None where not stated).
    manifest : dict or None
        The parsed ``lot.toml`` (its ``[conditions]`` in the TOML units: °C, %, h, kg/m^3).
    """
    lot = (manifest or {}).get("conditions", {}) or {}
    rows = []
    for key, label, attr, to_shown, unit in CONDITION_ROWS:
        sv = getattr(spec_conditions, attr, None)
        if sv is not None and to_shown is not None:
            sv = to_shown(float(sv))
        rows.append([label, _show(sv, unit), _show(lot.get(key), unit)])
    return rows
