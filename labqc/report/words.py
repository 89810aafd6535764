"""Words and units the report pages share: quantity labels, SI units, display units."""

from __future__ import annotations

from labqc.materials.registry import model_info, registered_models
from labqc.qc.spec import MEASURED_QUANTITIES

__all__ = ["MAIN_QUANTITIES", "WORDS"]

#: Measured quantities shown in the summary tables (banded ones are added).
MAIN_QUANTITIES = ("V", "u_max", "t_u", "restitution", "energy_return", "peak_g", "force_max",
                   "energy_absorbed")
_UNITS = {"V": "m/s", **{k: v[0] for k, v in MEASURED_QUANTITIES.items()}}
_LABEL = {"V": "V", "u_max": "u_max", "t_u": "t_u", "a_max": "a_max", "peak_g": "peak g",
          "v_final": "v_final", "restitution": "Π_rest", "energy_return": "energy return",
          "t_contact": "t_contact", "energy_absorbed": "E_abs", "force_max": "F_max"}
#: Quantities in words (the lot statistics table).
WORDS = {"V": "impact velocity", "u_max": "maximum penetration", "t_u": "time to u_max",
         "a_max": "peak deceleration", "peak_g": "peak deceleration", "v_final": "rebound speed",
         "restitution": "restitution", "energy_return": "energy return",
         "t_contact": "contact time", "energy_absorbed": "energy absorbed",
         "force_max": "peak force"}


def _u(q: str, spec_model: str | None = None) -> str:
    if q in _UNITS:
        return _UNITS[q]
    if spec_model and spec_model in registered_models():
        units = model_info(spec_model).units  # identified and fixed parameters
        if q in units:
            return units[q]
    return ""


def _disp_unit(unit: str) -> str:
    return {"m": "mm", "s": "ms", "Pa": "kPa", "1": "–", "": "–"}.get(unit, unit)


def _head(q: str, unit: str, lines: int = 2) -> str:
    """Column header: the label, then its display unit (on a second line by default)."""
    du = _disp_unit(unit)
    if du == "–":
        return _LABEL.get(q, q)
    return f"{_LABEL.get(q, q)}{chr(10) if lines == 2 else ' '}[{du}]"


def _verdict_word(v: str) -> str:
    return {"pass": "PASS", "fail": "FAIL", "incomplete": "INCOMPLETE"}.get(v, v.upper())
