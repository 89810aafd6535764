"""Result types of a QC run: impacts, checks, specimens, the lot; JSON and CSV views."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from typing import Any

from labqc._json import finite_or_none as _num
from labqc.qc.spc import Stats
from labqc.qc.spec import MEASURED_QUANTITIES, Band, ProductSpec

__all__ = ["ImpactRecord", "Check", "SpecimenResult", "LotResult", "display", "CSV_COLUMNS",
           "VERDICTS", "csv_header", "CSV_ENCODING"]

VERDICTS = ("pass", "fail", "incomplete")

#: Columns of the CSV table (one row per trace file): the keys of the values.
CSV_COLUMNS = ("lot", "product", "specimen", "impact", "file", "status", "reason", "V",
               *MEASURED_QUANTITIES, "u_V", "u_u_max", "u_t_u", "u_a_max", "u_v_final",
               "u_restitution", "sha256")
#: Quantities whose standard uncertainty the CSV table gives (columns ``u(q) [unit]``).
_CSV_UNCERTAIN = ("V", "u_max", "t_u", "a_max", "v_final", "restitution")


def _csv_unit(q: str) -> str:
    unit = "m/s" if q == "V" else MEASURED_QUANTITIES[q][0]
    return "1" if unit in ("", "1") else unit


def csv_header() -> list[str]:
    """The CSV table's header row: :data:`CSV_COLUMNS` with their SI unit in brackets
    (``V [m/s]``, ``u_max [m]``, ``restitution [1]``; standard uncertainties
    ``u(u_max) [m]``); text columns have none."""
    head = list(CSV_COLUMNS[:7])
    head += [f"{q} [{_csv_unit(q)}]" for q in ("V", *MEASURED_QUANTITIES)]
    head += [f"u({q}) [{_csv_unit(q)}]" for q in _CSV_UNCERTAIN]
    return [*head, "sha256"]

_DISPLAY = {"m": ("mm", 1e3), "s": ("ms", 1e3), "Pa": ("kPa", 1e-3)}


def display(value: float | None, unit: str, digits: int = 4) -> str:
    """A value in a readable unit: m -> mm, s -> ms, Pa -> kPa (``"n/a"`` if missing)."""
    if value is None or not isinstance(value, int | float) or not math.isfinite(value):
        return "n/a"
    u, f = _DISPLAY.get(unit, (unit, 1.0))
    u = "" if u in ("1", "") else f" {u}"
    return f"{value * f:.{digits}g}{u}"


@dataclass(frozen=True, eq=False)
class ImpactRecord:
    """One trace file of the lot and what became of it.

    Attributes
    ----------
    file, path, sha256 : str
        File name, path and SHA-256 of its bytes.
    size : int
        File size [bytes].
    specimen : str
    impact : int or None
        Impact number from the file name.
    status : {"ok", "not analysable", "excluded"}
        ``excluded``: analysed, but not a valid impact: an incomplete recording, a replay,
        a duplicate, or outside the spec's test conditions (V range, rig); ``exclusion``
        says which.
    reason : str
        Why it is not analysable or excluded ("" if ok).
    values : dict
        ``V`` and the measured quantities (:data:`labqc.qc.spec.MEASURED_QUANTITIES`), SI;
        NaN where unavailable.
    uncertainty : dict
        Standard uncertainties of the values (same keys, where known).
    warnings : tuple of str
        Analysis warnings.
    meta : dict
        Context of the file (specimen/lot/operator, status, acquisition time...).
    rig : dict or None
        Summary of the rig calibration used; ``rig_source`` where it came from.
    kinematics, trace :
        The :class:`~labqc.signal.ImpactKinematics` and :class:`~labqc.trace.Trace` (not
        serialised).
    exclusion : {"", "incomplete", "replay", "duplicate", "conditions"}
        Why an analysed impact is excluded ("" if it is not).
    complete : bool
        False when the file says its recording did not finish normally (status
        ``incomplete``, or ``recording`` left by a writer that died or still writes it);
        ``end_reason`` says why.
    samples_sha256, acquisition_id : str
        SHA-256 of the samples (:meth:`labqc.trace.Trace.samples_sha256`; "" if the file
        could not be read) and the acquisition's ID ("" if the file has none): what makes
        two files the same impact.
    duplicate_of : str
        The file (or the earlier lot's file) this one duplicates or replays ("" if none).
    """

    file: str
    path: str
    sha256: str
    size: int
    specimen: str
    impact: int | None
    status: str
    reason: str = ""
    values: dict[str, float] = field(default_factory=dict)
    uncertainty: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    rig: dict[str, Any] | None = None
    rig_source: str | None = None
    kinematics: Any = None
    trace: Any = None
    exclusion: str = ""
    complete: bool = True
    end_reason: str = ""
    samples_sha256: str = ""
    acquisition_id: str = ""
    duplicate_of: str = ""

    @property
    def valid(self) -> bool:
        """Analysed and within the test conditions."""
        return self.status == "ok"

    def value(self, quantity: str) -> float:
        return float(self.values.get(quantity, math.nan))

    def summary(self) -> dict[str, Any]:
        return {"file": self.file, "path": self.path, "sha256": self.sha256, "size": self.size,
                "specimen": self.specimen, "impact": self.impact, "status": self.status,
                "reason": self.reason, "values": {k: _num(v) for k, v in self.values.items()},
                "uncertainty": {k: _num(v) for k, v in self.uncertainty.items()},
                "warnings": list(self.warnings), "meta": dict(self.meta),
                "rig_source": self.rig_source, "exclusion": self.exclusion,
                "complete": self.complete, "end_reason": self.end_reason,
                "samples_sha256": self.samples_sha256, "acquisition_id": self.acquisition_id,
                "duplicate_of": self.duplicate_of}


@dataclass(frozen=True)
class Check:
    """One band check: a value against a band, for a specimen, an impact or the lot."""

    quantity: str
    kind: str
    applies_to: str
    subject: str
    specimen: str | None
    value: float
    band: Band
    passed: bool
    message: str

    def summary(self) -> dict[str, Any]:
        return {"quantity": self.quantity, "kind": self.kind, "applies_to": self.applies_to,
                "subject": self.subject, "specimen": self.specimen, "value": _num(self.value),
                "min": self.band.min, "max": self.band.max, "unit": self.band.unit,
                "passed": self.passed, "message": self.message}


@dataclass(frozen=True, eq=False)
class SpecimenResult:
    """One specimen: its impacts, statistics, identification and verdict.

    Attributes
    ----------
    id : str
    impacts : tuple of ImpactRecord
        All its trace files, valid or not.
    stats : dict
        Quantity -> :class:`~labqc.qc.spc.Stats` over the valid impacts.
    identification : labqc.identify.Identification or None
    identification_status : str
        ``not asked`` (the spec checks measured quantities only), ``ok``, ``failed``,
        ``skipped``.
    identification_reason : str
    overlays : tuple of dict
        Per impact: measured and re-simulated histories and residuals (report).
    checks : tuple of Check
        The checks of this specimen and its impacts.
    status : {"pass", "fail", "incomplete"}
    reasons : tuple of str
    """

    id: str
    impacts: tuple[ImpactRecord, ...]
    stats: dict[str, Stats]
    identification: Any = None
    identification_status: str = "not asked"
    identification_reason: str = ""
    overlays: tuple[dict[str, Any], ...] = ()
    checks: tuple[Check, ...] = ()
    status: str = "pass"
    reasons: tuple[str, ...] = ()

    @property
    def valid_impacts(self) -> tuple[ImpactRecord, ...]:
        return tuple(i for i in self.impacts if i.valid)

    @property
    def n_valid(self) -> int:
        return len(self.valid_impacts)

    def value(self, quantity: str) -> float:
        """Specimen value: the mean of a measured quantity, or an identified parameter."""
        if quantity in self.stats:
            return self.stats[quantity].mean
        idn = self.identification
        if idn is not None and quantity in idn.parameters:
            return float(idn.parameters[quantity])
        return math.nan

    def summary(self) -> dict[str, Any]:
        idn = self.identification
        ident = None
        if idn is not None:
            ver = idn.verification
            ident = {"model": idn.model, "method": idn.method,
                     "parameters": dict(idn.parameters), "confidence": dict(idn.confidence),
                     "intervals": {k: list(v) for k, v in idn.intervals.items()},
                     "pi": {k: v for k, v in idn.pi.items() if not isinstance(v, dict)},
                     "chi2": idn.chi2, "dof": idn.dof, "warnings": list(idn.warnings),
                     "verification": None if ver is None else {
                         k: v for k, v in ver.summary().items() if k != "impacts"},
                     "curves": (idn.provenance or {}).get("curves")}
        return {"id": self.id, "status": self.status, "reasons": list(self.reasons),
                "n_impacts": len(self.impacts), "n_valid": self.n_valid,
                "files": [i.file for i in self.impacts],
                "statistics": {k: _stats_json(s) for k, s in self.stats.items()},
                "identification_status": self.identification_status,
                "identification_reason": self.identification_reason,
                "identification": ident,
                "checks": [c.summary() for c in self.checks]}


def _stats_json(s: Stats) -> dict[str, Any]:
    return {k: (_num(v) if k != "n" else v) for k, v in s.as_dict().items()}


@dataclass(frozen=True, eq=False)
class LotResult:
    """The QC of one lot (see :func:`labqc.qc.evaluate_lot`).

    Attributes
    ----------
    lot_id : str
    spec : ProductSpec
    lot : labqc.qc.LotInput
    operator : str
    created_utc : str
        When the QC ran (ISO 8601 UTC).
    specimens : tuple of SpecimenResult
    impacts : tuple of ImpactRecord
        Every trace file, in lot order.
    lot_stats : dict
        Quantity -> Stats over the specimen values (means / identified parameters).
    checks : tuple of Check
        Every band check (impact, specimen and lot level).
    verdict : {"pass", "fail", "incomplete"}
        ``fail``: a band or a verification failed; ``incomplete``: nothing failed but the
        evidence the spec requires is missing (traces not analysable or excluded, too few
        specimens, identification impossible); ``pass`` otherwise.
    reasons : tuple of str
        What decided the verdict: the failures, then what is missing.
    failures : tuple of str
        The failures among the reasons (band or verification failures).
    notes : tuple of str
        Other findings the signer should know (non-decisive).
    setup : dict or None
        The :class:`labqc.identify.RigSetup` used for identification.
    control : dict
        Quantity -> ``{"chart": ControlChart, "capability": dict, "band": Band, "n_lots",
        "status" ("none" / "provisional" / "frozen"), "message", "baseline"}`` from the lot
        register (:func:`labqc.qc.register.control_from_register`; empty until
        :func:`labqc.qc.run_qc` ran).
    register : str or None
        The lot register file.
    provenance : dict
        Software and library versions, input hashes, settings, backend, timings.
    outputs : dict
        Files written (``pdf``, ``json``, ``csv``, ``register``).
    """

    lot_id: str
    spec: ProductSpec
    lot: Any
    operator: str
    created_utc: str
    specimens: tuple[SpecimenResult, ...]
    impacts: tuple[ImpactRecord, ...]
    lot_stats: dict[str, Stats]
    checks: tuple[Check, ...]
    verdict: str
    reasons: tuple[str, ...]
    failures: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    setup: dict[str, Any] | None = None
    control: dict[str, dict[str, Any]] = field(default_factory=dict)
    register: str | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, str] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    @property
    def not_analysable(self) -> tuple[ImpactRecord, ...]:
        return tuple(i for i in self.impacts if i.status == "not analysable")

    @property
    def excluded(self) -> tuple[ImpactRecord, ...]:
        return tuple(i for i in self.impacts if i.status == "excluded")

    @property
    def identified(self) -> bool:
        return any(s.identification is not None for s in self.specimens)

    def specimen(self, sid: str) -> SpecimenResult:
        for s in self.specimens:
            if s.id == sid:
                return s
        raise KeyError(sid)

    def summary(self) -> dict[str, Any]:
        """JSON-able dict of everything but the arrays (``labqc qc --json``)."""
        control = {}
        for q, c in self.control.items():
            control[q] = {"chart": c["chart"].as_dict(), "capability": c["capability"],
                          "band": c["band"].as_dict(), "status": c.get("status"),
                          "message": c.get("message"), "n_lots": c.get("n_lots"),
                          "baseline": c.get("baseline")}
        return {
            "lot": self.lot_id,
            "product": {"name": self.spec.name, "code": self.spec.code,
                        "revision": self.spec.revision},
            "verdict": self.verdict,
            "passed": self.passed,
            "reasons": list(self.reasons),
            "failures": list(self.failures),
            "notes": list(self.notes),
            "operator": self.operator,
            "created_utc": self.created_utc,
            "spec": self.spec.as_dict(),
            "counts": {"files": len(self.impacts),
                       "analysed": sum(i.status != "not analysable" for i in self.impacts),
                       "valid": sum(i.valid for i in self.impacts),
                       "not_analysable": len(self.not_analysable),
                       "excluded": len(self.excluded), "specimens": len(self.specimens),
                       "incomplete_recordings": sum(not i.complete for i in self.impacts),
                       "replays": sum(i.exclusion == "replay" for i in self.impacts),
                       "duplicates": sum(i.exclusion == "duplicate" for i in self.impacts)},
            "not_analysable": [{"file": i.file, "specimen": i.specimen, "reason": i.reason}
                               for i in self.not_analysable],
            "excluded": [{"file": i.file, "specimen": i.specimen, "reason": i.reason,
                          "exclusion": i.exclusion} for i in self.excluded],
            "specimens": [s.summary() for s in self.specimens],
            "impacts": [i.summary() for i in self.impacts],
            "lot_statistics": {k: _stats_json(s) for k, s in self.lot_stats.items()},
            "checks": [c.summary() for c in self.checks],
            "control": control,
            "setup": self.setup,
            "register": self.register,
            "outputs": dict(self.outputs),
            "provenance": dict(self.provenance),
        }

    def csv_text(self) -> str:
        """The CSV table: one row per trace file, SI units named in the header
        (:func:`csv_header`), comma-separated, ``.`` as decimal mark, numbers in full
        precision, CRLF line ends (RFC 4180). Written with a UTF-8 byte-order mark
        (:data:`CSV_ENCODING`) so that Excel reads the non-ASCII text (µ, Π, ≥) right."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")
        w.writerow(csv_header())
        for i in self.impacts:
            row: list[Any] = [self.lot_id, self.spec.code, i.specimen,
                              "" if i.impact is None else i.impact, i.file, i.status, i.reason]
            for q in ("V", *MEASURED_QUANTITIES):
                v = _num(i.values.get(q))
                row.append("" if v is None else repr(v))
            for q in _CSV_UNCERTAIN:
                v = _num(i.uncertainty.get(q))
                row.append("" if v is None else repr(v))
            row.append(i.sha256)
            w.writerow(row)
        return buf.getvalue()


#: Encoding of the CSV file ``run_qc`` writes: UTF-8 with a byte-order mark (Excel takes a
#: BOM-less file for the local code page; Python reads it back with ``encoding="utf-8-sig"``).
CSV_ENCODING = "utf-8-sig"
