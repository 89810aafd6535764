"""Verdicts at the rig, computed by the QC's own code so they equal ``labqc qc``'s.

:func:`specimen_verdict` runs :func:`labqc.qc.evaluate_lot` (one process, no pool) on a
temporary folder that holds links to one specimen's trace files so far (and the lot's
``lot.toml``): every analysis, exclusion rule, identification, verification and band check
is the one ``labqc qc`` applies to that specimen in the whole lot. Only the lot-level parts
(specimen count, lot bands, duplicates across specimens) wait for :func:`lot_verdict`, which
is ``evaluate_lot`` on the lot folder itself.

The results are plain JSON-able dicts, so the same function runs in a background process
(refinement) and its answer crosses the process boundary cheaply.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from labqc._json import to_jsonable
from labqc.materials.registry import model_info
from labqc.qc import evaluate as qc_evaluate
from labqc.qc.evaluate import evaluate_lot
from labqc._json import finite_or_none as _num
from labqc.qc.spec import MEASURED_QUANTITIES

__all__ = ["specimen_verdict", "lot_verdict", "shot_verdict", "MANIFEST_NAME"]

#: The lot manifest the QC reads beside the traces (linked into the specimen folder too).
MANIFEST_NAME = "lot.toml"


def _identification(s) -> dict[str, Any] | None:
    idn = s.identification
    if idn is None:
        return None
    ver = idn.verification
    units = {p.name: p.unit for p in model_info(idn.model).params}
    return {"model": idn.model, "method": idn.method,
            "parameters": {k: {"value": _num(v), "interval": [_num(x) for x in
                                                             idn.intervals.get(k, (None, None))],
                               "confidence": _num(idn.confidence.get(k)),
                               "unit": units.get(k, "")}
                           for k, v in idn.parameters.items()},
            "verification": None if ver is None else {"passed": bool(ver.passed),
                                                      "failed": list(ver.failed)},
            "refined": idn.refinement is not None,
            "warnings": list(idn.warnings)}


def _impact(rec, checks) -> dict[str, Any]:
    units = {"V": "m/s", **{q: u for q, (u, _) in MEASURED_QUANTITIES.items()}}
    mine = [c for c in checks if c.applies_to == "impact"
            and c.subject.startswith(f"impact {rec.file} ")]
    return {"file": rec.file, "status": rec.status, "reason": rec.reason,
            "exclusion": rec.exclusion, "complete": rec.complete,
            "features": {q: {"value": _num(v), "uncertainty": _num(rec.uncertainty.get(q)),
                             "unit": units.get(q, "")} for q, v in rec.values.items()},
            "warnings": list(rec.warnings),
            "checks": [c.summary() for c in mine]}


def _summary(res, specimen: str) -> dict[str, Any]:
    """The parts of a LotResult the rig shows for one specimen (JSON-able)."""
    s = res.specimen(specimen)
    checks = [c for c in s.checks]
    return to_jsonable({
        "specimen": specimen, "status": s.status, "reasons": list(s.reasons),
        "n_valid": s.n_valid, "n_files": len(s.impacts),
        "checks": [c.summary() for c in checks if c.applies_to != "impact"],
        "impacts": {r.file: _impact(r, checks) for r in s.impacts},
        "identification_status": s.identification_status,
        "identification_reason": s.identification_reason,
        "identification": _identification(s),
        "means": {q: _num(st.mean) for q, st in s.stats.items()},
        "notes": [n for n in res.notes if specimen in n or any(r.file in n for r in s.impacts)],
    })


#: Analyses of this process, by (real path, size, mtime): a shot's file is analysed once per
#: session, not again at every later shot of its specimen (see :func:`_analysis_cache`).
_ANALYSED: dict[tuple[str, int, int], dict[str, Any]] = {}


@contextlib.contextmanager
def _analysis_cache():
    """While inside, the QC's per-trace analysis (:func:`labqc.qc.tasks.analyse_file`, as
    :mod:`labqc.qc.evaluate` calls it) answers a file it has analysed before from memory: the
    same function's result for the same bytes (a file is keyed by its real path, size and
    modification time), so the verdicts stay those of ``labqc qc``."""
    original = getattr(qc_evaluate, "analyse_file", None)
    if original is None:  # pragma: no cover - the QC changed its layout: no cache, same result
        yield
        return

    def cached(path, *args, **kwargs):
        try:
            st = os.stat(path)
            key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)
        except OSError:
            return original(path, *args, **kwargs)
        if key not in _ANALYSED:
            _ANALYSED[key] = original(path, *args, **kwargs)
        return _ANALYSED[key]

    qc_evaluate.analyse_file = cached
    try:
        yield
    finally:
        qc_evaluate.analyse_file = original


def specimen_verdict(lot_dir: str | Path, spec, specimen: str, files: list[str], *,
                     lot_id: str, operator: str, refine: bool | None = None,
                     library: str | None = None) -> dict[str, Any]:
    """QC of one specimen's trace files as ``labqc qc`` judges them in the lot.

    Parameters
    ----------
    lot_dir : path
        The lot folder (its ``lot.toml``, if any, is used).
    spec : labqc.qc.ProductSpec
    specimen : str
    files : list of str
        File names (in ``lot_dir``) of the specimen's shots so far.
    lot_id, operator : str
    refine : bool, optional
        Override the spec's refinement (``False``: library identification only).
    library : str, optional
        Master-curve library file (default: the bundled one).

    Returns
    -------
    dict
        ``status`` (``pass``/``fail``/``incomplete``), ``reasons``, ``checks``
        (specimen-level), ``impacts`` (file -> status, reason, features with uncertainty,
        impact-level checks), ``identification`` (parameters with 95 % intervals and units,
        verification), ``means``, ``notes``, ``time_s`` (wall time [s]).
    """
    t0 = time.perf_counter()
    lot_dir = Path(lot_dir).resolve()
    tmp = Path(tempfile.mkdtemp(prefix="labqc-rig-"))
    try:
        for name in (*files, MANIFEST_NAME):
            src = lot_dir / name
            if src.is_file():
                os.symlink(src, tmp / name)
        with _analysis_cache():
            res = evaluate_lot(tmp, spec, workers=1, lot_id=lot_id, operator=operator or None,
                               refine=refine, library=library)
        out = _summary(res, specimen)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["time_s"] = time.perf_counter() - t0
    return out


def lot_verdict(lot_dir: str | Path, spec, *, lot_id: str, operator: str,
                refine: bool | None = None, library: str | None = None):
    """``labqc qc``'s evaluation of the lot folder (no register, no report; ``refine`` as
    ``qc --refine/--no-refine``): a :class:`labqc.qc.LotResult`."""
    with _analysis_cache():
        return evaluate_lot(lot_dir, spec, workers=1, lot_id=lot_id,
                            operator=operator or None, refine=refine, library=library)


def shot_verdict(judged: dict[str, Any], file: str, complete: bool) -> tuple[str, list[str]]:
    """The shot's verdict and reasons from :func:`specimen_verdict`'s answer.

    ``REPEAT`` when the shot is not a valid impact (not analysable, or excluded: incomplete
    recording, outside the test conditions, a duplicate); else, once the specimen has all its
    shots (``complete``), the specimen's verdict (``PASS``/``FAIL``/``INCOMPLETE``, its
    reasons); before that ``FAIL`` if one of the shot's impact-level bands fails, else
    ``PASS``.
    """
    imp = judged["impacts"].get(file)
    if imp is None:
        return "REPEAT", [f"{file}: not found in the specimen's files"]
    if imp["status"] != "ok":
        return "REPEAT", [f"{file}: {imp['status']}: {imp['reason']}"]
    if complete:
        return judged["status"].upper(), list(judged["reasons"])
    bad = [c["message"] for c in imp["checks"] if not c["passed"]]
    return ("FAIL" if bad else "PASS"), bad
