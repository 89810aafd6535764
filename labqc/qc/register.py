"""The lot register: one line per lot of a product (JSON Lines), the history behind the charts.

Each line is one JSON object::

    {"format": "labqc-lot-register", "version": 1, "product": "SR110D", "lot": "2026-117",
     "created_utc": "...", "verdict": "pass", "spec_sha256": "...", "spec_revision": "1",
     "specimens": ["S1", "S2", "S3"],
     "values": {"u_max": [0.00521, 0.00518, 0.00523], "gamma": [...], ...},
     "traces": [{"file": "S1_1.h5", "specimen": "S1", "samples_sha256": "...",
                 "acquisition_id": "..."}, ...],
     "report": "reports/SR110D-2026-117.pdf"}

``values`` holds every specimen's value of every measured quantity (the mean of its valid
impacts) and identified parameter, in SI units (``null`` where undefined). ``traces`` (optional:
entries written before it existed have none) names the valid impacts the values come from,
with the SHA-256 of their samples and their acquisition ID (``null`` if none), so that a later
lot re-using one of them is found a duplicate (:func:`labqc.qc.evaluate_lot`,
``earlier_lots``). Running QC again
on a lot already in the register replaces its line and keeps its place; the file is
rewritten atomically. Lots of other products in the same file are kept and ignored.
Concurrent QC runs on one register are serialised by an exclusive lock on a companion file
``<register>.lock`` (``fcntl.flock``; held for the read-merge-write only), so no run loses
another's entry.

The control charts (:func:`control_from_register`) take each lot as a subgroup of its
specimen values: an X̄–R chart, or X–mR when every lot has a single specimen; the
capability Cpk uses the band's limits and the chart's within-lot σ̂.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from labqc.errors import LabqcError
from labqc.qc.files import atomic_write_text
from labqc.qc.result import LotResult
from labqc.qc.spc import capability, control_chart
from labqc.qc.spec import MEASURED_QUANTITIES

__all__ = ["REGISTER_FORMAT", "register_entry", "read_register", "update_register",
           "merge_entry", "write_register", "control_from_register", "default_register_path",
           "register_lock"]

REGISTER_FORMAT = "labqc-lot-register"
REGISTER_VERSION = 1


def default_register_path(out_dir: str | Path, product_code: str) -> Path:
    """``OUT_DIR/register-<product code>.jsonl``."""
    return Path(out_dir) / f"register-{product_code}.jsonl"


def _num(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def register_entry(result: LotResult, report: str | None = None) -> dict[str, Any]:
    """The register line of a QC result (specimens with at least one valid impact)."""
    evaluated = [s for s in result.specimens if s.n_valid > 0]
    names = list(MEASURED_QUANTITIES)
    if result.spec.identification is not None:
        names += list(result.spec.identification.parameter_names)
    return {"format": REGISTER_FORMAT, "version": REGISTER_VERSION,
            "product": result.spec.code, "lot": result.lot_id,
            "created_utc": result.created_utc, "verdict": result.verdict,
            "spec_sha256": result.spec.sha256, "spec_revision": result.spec.revision,
            "specimens": [s.id for s in evaluated],
            "values": {q: [_num(s.value(q)) for s in evaluated] for q in names},
            "traces": [{"file": i.file, "specimen": i.specimen,
                        "samples_sha256": i.samples_sha256 or None,
                        "acquisition_id": i.acquisition_id or None}
                       for s in evaluated for i in s.valid_impacts],
            "report": report}


def read_register(path: str | Path) -> list[dict[str, Any]]:
    """All entries of a register file (an absent file is an empty register).

    Raises
    ------
    LabqcError
        A line that is not a register entry (the message gives the line number).
    """
    path = Path(path)
    if not path.exists():
        return []
    out = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise LabqcError(f"lot register {path} cannot be read: {exc}") from None
    for k, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as exc:
            raise LabqcError(f"{path}, line {k}: not a JSON object ({exc.msg})") from None
        if not isinstance(e, dict) or e.get("format") != REGISTER_FORMAT:
            raise LabqcError(f"{path}, line {k}: not a labqc lot register entry "
                             f"(format {REGISTER_FORMAT!r} expected)")
        if int(e.get("version", 0)) > REGISTER_VERSION:
            raise LabqcError(f"{path}, line {k}: register version {e.get('version')} is newer "
                             f"than this labqc reads ({REGISTER_VERSION})")
        for key in ("product", "lot", "values"):
            if key not in e:
                raise LabqcError(f"{path}, line {k}: the entry has no {key!r}")
        if not isinstance(e["values"], dict):
            raise LabqcError(f"{path}, line {k}: 'values' must be an object")
        out.append(e)
    return out


def merge_entry(entries: list[dict[str, Any]], entry: dict[str, Any]) -> list[dict[str, Any]]:
    """A new list of entries with ``entry`` replacing the same product and lot, or appended."""
    out = list(entries)
    key = (entry["product"], entry["lot"])
    for k, e in enumerate(out):
        if (e["product"], e["lot"]) == key:
            out[k] = entry
            return out
    out.append(entry)
    return out


def write_register(path: str | Path, entries: list[dict[str, Any]]) -> Path:
    """Rewrite the register file atomically with ``entries``."""
    return atomic_write_text(path, "".join(
        json.dumps(e, ensure_ascii=False, allow_nan=False) + "\n" for e in entries))


@contextlib.contextmanager
def register_lock(path: str | Path) -> Iterator[None]:
    """Hold the exclusive lock of register ``path`` (``<path>.lock``; blocks until free).

    Where the platform has no ``fcntl`` (Windows) the lock is a no-op and concurrent QC runs
    on one register must be avoided.
    """
    lock = Path(str(path) + ".lock")
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
    except OSError as exc:
        raise LabqcError(f"lot register {path}: cannot open its lock file {lock}: "
                         f"{exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def update_register(path: str | Path, entry: dict[str, Any]) -> list[dict[str, Any]]:
    """Add (or replace) a lot's entry and rewrite the file atomically, under the register's
    lock (:func:`register_lock`).

    Returns
    -------
    list of dict
        The entries of the entry's product, in register order.
    """
    with register_lock(path):
        entries = merge_entry(read_register(path), entry)
        write_register(path, entries)
    return [e for e in entries if e["product"] == entry["product"]]


def control_from_register(entries: list[dict[str, Any]], spec) -> dict[str, dict[str, Any]]:
    """Control chart and capability of every banded quantity over the register's lots.

    Returns
    -------
    dict
        Quantity -> ``{"chart": ControlChart, "capability": dict, "band": Band,
        "n_lots": int}``; quantities without any value are left out.
    """
    out: dict[str, dict[str, Any]] = {}
    seen: set[str] = set()
    for band in spec.bands:
        q = band.quantity
        if q in seen:
            continue
        seen.add(q)
        groups, labels = [], []
        for e in entries:
            vals = [float(v) for v in (e["values"].get(q) or []) if v is not None
                    and math.isfinite(float(v))]
            if vals:
                groups.append(vals)
                labels.append(str(e["lot"]))
        if not groups:
            continue
        chart = control_chart(groups, labels)
        cap = capability(chart.center, chart.sigma, band.min, band.max)
        out[q] = {"chart": chart, "capability": cap, "band": band, "n_lots": len(groups)}
    return out
