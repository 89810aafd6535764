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
specimen values: an X̄–R chart, or X–mR when every lot has a single specimen. How the
limits are made depends on the data (``status`` of each chart):

* ``none`` -- one lot and no baseline: no limits ("insufficient data: 1 lot, limits need
  >= 20 (or a frozen baseline)"), no capability;
* ``provisional`` -- 2 to 19 lots and no baseline: limits from all the lots so far, marked
  provisional (they move with every new lot, and a lot is judged partly against itself);
* ``frozen`` -- a Phase I baseline is stored in the register: every lot, earlier or later,
  is judged against the baseline's centre and σ̂. ``run_qc`` freezes one automatically from
  the first :data:`MIN_BASELINE_LOTS` lots once the register holds that many;
  ``labqc qc baseline REGISTER [--lots A..B | --first N]`` (:func:`freeze_baseline`) freezes
  one from chosen lots (it replaces the product's earlier baseline).

A baseline is one more line of the register (version 2; one per product)::

    {"format": "labqc-lot-register", "version": 2, "kind": "baseline", "product": "SR110D",
     "created_utc": "...", "lots": ["L1", ..., "L20"], "source": "...",
     "quantities": {"u_max": {"kind": "xbar-r", "center": 0.0052, "sigma": 3.1e-05,
                              "dof": 35.1, "n_obs": 60, "n_lots": 20}, ...}}

(SI units, like ``values``.) :func:`read_register` returns the lots only,
:func:`read_baselines` the baselines; :func:`write_register` keeps the file's baselines
unless told otherwise. Capability (Cp, Cpk with confidence intervals, :func:`labqc.qc.spc.
capability`) uses the band's limits and the baseline's (else the chart's) μ̂, σ̂, its
degrees of freedom and the number of specimen values, and is given only from
:data:`labqc.qc.spc.MIN_CAPABILITY_OBSERVATIONS` values on.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from labqc._json import finite_or_none as _num
from labqc.errors import LabqcError
from labqc.qc.files import atomic_write_text
from labqc.qc.result import LotResult
from labqc.qc.spc import capability, control_chart
from labqc.qc.spec import MEASURED_QUANTITIES

__all__ = ["REGISTER_FORMAT", "register_entry", "read_register", "update_register",
           "merge_entry", "write_register", "control_from_register", "default_register_path",
           "register_lock", "read_baselines", "make_baseline", "freeze_baseline",
           "select_lots", "auto_baseline", "baseline_words", "MIN_BASELINE_LOTS",
           "BASELINE_VERSION"]

REGISTER_FORMAT = "labqc-lot-register"
REGISTER_VERSION = 1
#: Version of a baseline line (readers older than it stop with "newer than this labqc").
BASELINE_VERSION = 2
#: Lots after which ``run_qc`` freezes the Phase I baseline by itself (the first this many).
MIN_BASELINE_LOTS = 20


def default_register_path(out_dir: str | Path, product_code: str) -> Path:
    """``OUT_DIR/register-<product code>.jsonl``."""
    return Path(out_dir) / f"register-{product_code}.jsonl"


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


def _read_lines(path: str | Path) -> list[dict[str, Any]]:
    """Every line of a register file: lots and baselines (an absent file: none)."""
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
        if int(e.get("version", 0)) > BASELINE_VERSION:
            raise LabqcError(f"{path}, line {k}: register version {e.get('version')} is newer "
                             f"than this labqc reads ({BASELINE_VERSION})")
        keys = ("product", "lots", "quantities") if e.get("kind") == "baseline" else (
            "product", "lot", "values")
        for key in keys:
            if key not in e:
                raise LabqcError(f"{path}, line {k}: the entry has no {key!r}")
        field = "quantities" if e.get("kind") == "baseline" else "values"
        if not isinstance(e[field], dict):
            raise LabqcError(f"{path}, line {k}: {field!r} must be an object")
        out.append(e)
    return out


def read_register(path: str | Path) -> list[dict[str, Any]]:
    """The lot entries of a register file (an absent file is an empty register; baselines
    are left out: :func:`read_baselines`).

    Raises
    ------
    LabqcError
        A line that is not a register entry (the message gives the line number).
    """
    return [e for e in _read_lines(path) if e.get("kind") != "baseline"]


def read_baselines(path: str | Path) -> dict[str, dict[str, Any]]:
    """Product code -> its frozen baseline in a register file (the last line of each)."""
    return {e["product"]: e for e in _read_lines(path) if e.get("kind") == "baseline"}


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


def write_register(path: str | Path, entries: list[dict[str, Any]],
                   baselines: dict[str, dict[str, Any]] | None = None) -> Path:
    """Rewrite the register file atomically with ``entries`` (lots) and ``baselines``
    (product -> baseline line; default: the baselines already in the file). Call it under
    :func:`register_lock`."""
    if baselines is None:
        baselines = read_baselines(path)
    lines = [*entries, *baselines.values()]
    return atomic_write_text(path, "".join(
        json.dumps(e, ensure_ascii=False, allow_nan=False) + "\n" for e in lines))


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


def _groups(entries: list[dict[str, Any]], q: str) -> tuple[list[list[float]], list[str]]:
    groups, labels = [], []
    for e in entries:
        vals = [float(v) for v in (e["values"].get(q) or []) if v is not None
                and math.isfinite(float(v))]
        if vals:
            groups.append(vals)
            labels.append(str(e["lot"]))
    return groups, labels


def select_lots(entries: list[dict[str, Any]], lots: str | None = None,
                first: int | None = None) -> list[dict[str, Any]]:
    """The entries of ``lots`` (``"A..B"``: from lot A to lot B inclusive, in register order;
    ``"A"``: that lot alone) or of the ``first`` N lots; all of them if neither is given.

    Raises
    ------
    LabqcError
        Both given; a lot not in the register; B before A; N < 1 or more than the lots.
    """
    if lots is not None and first is not None:
        raise LabqcError("give --lots A..B or --first N, not both")
    ids = [str(e["lot"]) for e in entries]
    if first is not None:
        if isinstance(first, bool) or not isinstance(first, int) or first < 1:
            raise LabqcError(f"--first must be an integer >= 1, got {first!r}")
        if first > len(entries):
            raise LabqcError(f"--first {first}: the register holds {len(entries)} lot(s) of "
                             "the product")
        return list(entries[:first])
    if lots is None:
        return list(entries)
    a, sep, b = str(lots).partition("..")
    a, b = a.strip(), (b.strip() if sep else a.strip())
    for lot in (a, b):
        if lot not in ids:
            shown = ", ".join(ids[:8]) + (", ..." if len(ids) > 8 else "")
            raise LabqcError(f"--lots {lots}: lot {lot!r} is not in the register (lots: "
                             f"{shown or 'none'}); write A..B with two lot IDs")
    i, j = ids.index(a), ids.index(b)
    if j < i:
        raise LabqcError(f"--lots {lots}: lot {b!r} comes before {a!r} in the register")
    return list(entries[i:j + 1])


def make_baseline(entries: list[dict[str, Any]], source: str,
                  created_utc: str | None = None) -> dict[str, Any]:
    """The baseline line frozen from ``entries`` (one product's lots): the centre, σ̂ and its
    degrees of freedom of every quantity with a within-lot σ̂.

    Raises
    ------
    LabqcError
        Fewer than 2 lots, lots of more than one product, or no quantity with a σ̂.
    """
    if len(entries) < 2:
        raise LabqcError(f"a baseline needs at least 2 lots, got {len(entries)} (limits "
                         f"normally come from >= {MIN_BASELINE_LOTS})")
    products = sorted({str(e["product"]) for e in entries})
    if len(products) != 1:
        raise LabqcError(f"a baseline is made from the lots of one product, got "
                         f"{', '.join(products)}")
    names: list[str] = []
    for e in entries:
        names += [q for q in e["values"] if q not in names]
    quantities: dict[str, dict[str, Any]] = {}
    for q in names:
        groups, labels = _groups(entries, q)
        if len(groups) < 2:
            continue
        ch = control_chart(groups, labels)
        if not (math.isfinite(ch.sigma) and ch.sigma > 0):
            continue
        quantities[q] = {"kind": ch.kind, "center": ch.center, "sigma": ch.sigma,
                         "dof": ch.dof if math.isfinite(ch.dof) else None,
                         "n_obs": int(sum(len(g) for g in groups)), "n_lots": len(groups)}
    if not quantities:
        raise LabqcError("no quantity of these lots has a within-lot sigma (every lot one "
                         "value and all equal?): no baseline")
    if created_utc is None:
        from datetime import UTC, datetime

        created_utc = datetime.now(UTC).isoformat(timespec="seconds")
    return {"format": REGISTER_FORMAT, "version": BASELINE_VERSION, "kind": "baseline",
            "product": products[0], "created_utc": created_utc,
            "lots": [str(e["lot"]) for e in entries], "source": source,
            "quantities": quantities}


def freeze_baseline(path: str | Path, product: str | None = None, lots: str | None = None,
                    first: int | None = None) -> dict[str, Any]:
    """Freeze a product's Phase I baseline from chosen lots of a register and store it there
    (atomically, under the register's lock; it replaces the product's earlier baseline).

    Parameters
    ----------
    path : path
        The register file.
    product : str, optional
        Product code (needed when the register holds more than one product).
    lots, first :
        The lots (:func:`select_lots`; default: all the product's lots).

    Returns
    -------
    dict
        The baseline line written.

    Raises
    ------
    LabqcError
        No such register or product; bad lots (:func:`select_lots`, :func:`make_baseline`).
    """
    path = Path(path)
    if not path.is_file():
        raise LabqcError(f"lot register {path} does not exist")
    with register_lock(path):
        entries = read_register(path)
        products = list(dict.fromkeys(str(e["product"]) for e in entries))
        if product is None:
            if len(products) != 1:
                raise LabqcError(f"{path} holds lots of {len(products)} products "
                                 f"({', '.join(products) or 'none'}): give --product")
            product = products[0]
        elif product not in products:
            raise LabqcError(f"{path} has no lot of product {product!r} (products: "
                             f"{', '.join(products) or 'none'})")
        mine = [e for e in entries if e["product"] == product]
        chosen = select_lots(mine, lots=lots, first=first)
        how = (f"--lots {lots}" if lots is not None else f"--first {first}"
               if first is not None else "all lots")
        base = make_baseline(chosen, source=f"labqc qc baseline ({how})")
        baselines = read_baselines(path)
        baselines[product] = base
        write_register(path, entries, baselines)
    return base


def auto_baseline(entries: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The baseline ``run_qc`` freezes from the first :data:`MIN_BASELINE_LOTS` lots (one
    product's entries), or None while there are fewer."""
    if len(entries) < MIN_BASELINE_LOTS:
        return None
    try:
        return make_baseline(entries[:MIN_BASELINE_LOTS], source=(
            f"automatic: the first {MIN_BASELINE_LOTS} lots of the register"))
    except LabqcError:
        return None


def baseline_words(base: dict[str, Any]) -> str:
    """``frozen baseline from lots A–B (20 lots, 2026-12-17)``."""
    lots = base.get("lots") or []
    span = f"{lots[0]}–{lots[-1]}" if len(lots) > 1 else (lots[0] if lots else "?")
    day = str(base.get("created_utc") or "")[:10]
    return f"frozen baseline from lots {span} ({len(lots)} lots{', ' + day if day else ''})"


def control_from_register(entries: list[dict[str, Any]], spec,
                          baseline: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Control chart and capability of every banded quantity over the register's lots.

    Parameters
    ----------
    entries : list of dict
        One product's lot entries, in register order.
    spec : ProductSpec
    baseline : dict, optional
        The product's frozen baseline (:func:`read_baselines`, :func:`make_baseline`).

    Returns
    -------
    dict
        Quantity -> ``{"chart": ControlChart, "capability": dict, "band": Band,
        "n_lots": int, "status": "none" | "provisional" | "frozen", "message": str,
        "baseline": {"lots", "created_utc", "source"} or None}``; quantities without any
        value are left out.
    """
    out: dict[str, dict[str, Any]] = {}
    seen: set[str] = set()
    frozen_q = (baseline or {}).get("quantities") or {}
    for band in spec.bands:
        q = band.quantity
        if q in seen:
            continue
        seen.add(q)
        groups, labels = _groups(entries, q)
        if not groups:
            continue
        n_lots = len(groups)
        n_obs = int(sum(len(g) for g in groups))
        base = frozen_q.get(q)
        info = None
        if base is not None:
            chart = control_chart(groups, labels, center=float(base["center"]),
                                  sigma=float(base["sigma"]), kind=base.get("kind"))
            status, message = "frozen", baseline_words(baseline)
            info = {"lots": list(baseline.get("lots") or []),
                    "created_utc": baseline.get("created_utc"),
                    "source": baseline.get("source")}
            dof = base.get("dof")
            cap = capability(float(base["center"]), float(base["sigma"]), band.min, band.max,
                             n_obs=int(base.get("n_obs") or 0),
                             dof=None if dof is None else float(dof))
        elif n_lots >= 2:
            chart = control_chart(groups, labels)
            status = "provisional"
            message = (f"provisional limits from {n_lots} lots (they change with every lot; "
                       f"limits are frozen from {MIN_BASELINE_LOTS} lots, or by labqc qc "
                       "baseline)")
            cap = capability(chart.center, chart.sigma, band.min, band.max, n_obs=n_obs,
                             dof=chart.dof)
        else:
            chart = control_chart(groups, labels).without_limits()
            status = "none"
            message = (f"insufficient data: {n_lots} lot, limits need >= {MIN_BASELINE_LOTS} "
                       "(or a frozen baseline)")
            cap = capability(chart.center, math.nan, band.min, band.max, n_obs=n_obs)
            if n_obs >= 1 and not cap["reason"].startswith("insufficient"):
                cap["reason"] = "insufficient data: no control limits from a single lot"
        out[q] = {"chart": chart, "capability": cap, "band": band, "n_lots": n_lots,
                  "status": status, "message": message, "baseline": info}
    return out
