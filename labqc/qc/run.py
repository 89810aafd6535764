"""``labqc qc``: evaluate a lot, update the lot register, write the PDF report, JSON and CSV."""

from __future__ import annotations

import json
import re
import time
from dataclasses import replace
from pathlib import Path

from labqc._json import to_jsonable as _jsonable
from labqc.errors import LabqcError
from labqc.io.atomic import atomic_write_bytes, atomic_write_text
from labqc.qc.evaluate import evaluate_lot
from labqc.qc.register import (
    auto_baseline,
    control_from_register,
    default_register_path,
    merge_entry,
    read_baselines,
    read_register,
    register_entry,
    register_lock,
    write_register,
)
from labqc.qc.result import CSV_ENCODING, LotResult
from labqc.qc.spec import ProductSpec, load_spec

__all__ = ["run_qc", "default_report_path", "DEFAULT_REPORT_DIR"]

#: Where reports go unless ``out`` says otherwise (relative to the working folder).
DEFAULT_REPORT_DIR = Path("reports")


def _safe(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", s).strip("-.") or "lot"


def default_report_path(spec: ProductSpec, lot_id: str, folder: str | Path | None = None
                        ) -> Path:
    """``reports/<product code>-<lot>.pdf``."""
    return Path(folder or DEFAULT_REPORT_DIR) / f"{_safe(spec.code)}-{_safe(lot_id)}.pdf"


def run_qc(lot_dir: str | Path, spec: ProductSpec | str | Path, *,
           out: str | Path | None = None, register: str | Path | None = "default",
           pdf: bool = True, register_incomplete: bool = False, **options) -> LotResult:
    """QC of a lot with all outputs: PDF report, JSON, CSV table and the lot register.

    Parameters
    ----------
    lot_dir, spec :
        As :func:`labqc.qc.evaluate_lot`.
    out : path, optional
        The PDF report (default ``reports/<product code>-<lot>.pdf``); the JSON and CSV go
        beside it (same name, ``.json`` and ``.csv``).
    register : path, "default" or None
        The lot register (default ``register-<product code>.jsonl`` beside the report);
        ``None`` or ``"none"``: no register (the control charts show this lot alone).
    pdf : bool
        Write the PDF report (JSON and CSV are always written).
    register_incomplete : bool
        Enter an INCOMPLETE lot into the register too (by default only lots with a PASS or
        FAIL verdict enter it: a lot that could not be judged is no point of a control chart).
    **options
        :func:`labqc.qc.evaluate_lot` keywords (``rig``, ``workers``, ``scheduler``,
        ``refine``, ``operator``, ``lot_id``, ``library``, ``analysis_settings``, ``progress``).

    Every file is written atomically (temporary file + rename); the register last, under
    its lock (:func:`labqc.qc.register.register_lock`), merged with what other runs wrote
    meanwhile. The control charts use the product's frozen baseline from the register; when
    there is none and the register (with this lot) holds
    :data:`labqc.qc.register.MIN_BASELINE_LOTS` lots, the baseline of the first of them is
    frozen and stored with this lot's entry.
    """
    if not isinstance(spec, ProductSpec):
        spec = load_spec(spec)
    if out is not None and Path(out).suffix.lower() != ".pdf":
        raise LabqcError(f"--out must be a .pdf file, got {str(out)!r}")
    if register is None or str(register).lower() == "none":
        reg_path = None
    elif str(register) == "default":
        reg_path = default_register_path(Path(out).parent if out is not None else
                                         DEFAULT_REPORT_DIR, spec.code)
    else:
        reg_path = Path(register)
    # the earlier lots' traces: a trace re-used from one of them is a duplicate
    earlier = read_register(reg_path) if reg_path else []
    result = evaluate_lot(lot_dir, spec, earlier_lots=earlier, **options)
    pdf_path = Path(out) if out is not None else default_report_path(spec, result.lot_id)
    entry = register_entry(result, report=str(pdf_path))
    if reg_path and result.verdict == "incomplete" and not register_incomplete:
        result = replace(result, notes=tuple(result.notes) + (
            f"the lot is INCOMPLETE and was not entered into the register {reg_path} "
            "(--register-incomplete enters it)",))
        reg_path = None
    entries = merge_entry(read_register(reg_path), entry) if reg_path else [entry]
    mine = [e for e in entries if e["product"] == spec.code]
    baseline = read_baselines(reg_path).get(spec.code) if reg_path else None
    new_baseline = auto_baseline(mine) if reg_path and baseline is None else None
    control = control_from_register(mine, spec, baseline=baseline or new_baseline)
    outputs = {"json": str(pdf_path.with_suffix(".json")), "csv": str(pdf_path.with_suffix(
        ".csv"))}
    if pdf:
        outputs["pdf"] = str(pdf_path)
    if reg_path:
        outputs["register"] = str(reg_path)
    result = replace(result, control=control, register=str(reg_path) if reg_path else None,
                     outputs=outputs)
    if pdf:
        from labqc.report import write_report  # deliberately lazy: the report stack

        t0 = time.perf_counter()
        show = options.get("progress")  # the CLI's (stage, done, total) display
        write_report(result, pdf_path, progress=(lambda i, n, _title: show("report", i, n))
                     if show else None)
        result.provenance.setdefault("timing", {})["report_s"] = time.perf_counter() - t0
    atomic_write_text(outputs["json"], json.dumps(_jsonable(result.summary()), indent=1,
                                                  ensure_ascii=False) + "\n")
    atomic_write_bytes(outputs["csv"], result.csv_text().encode(CSV_ENCODING))
    if reg_path:
        with register_lock(reg_path):  # another run may have added its lot meanwhile
            lots = merge_entry(read_register(reg_path), entry)
            baselines = read_baselines(reg_path)
            if spec.code not in baselines:  # none yet: frozen once there are enough lots
                late = auto_baseline([e for e in lots if e["product"] == spec.code])
                if late is not None:
                    baselines[spec.code] = late
            write_register(reg_path, lots, baselines)
    return result
