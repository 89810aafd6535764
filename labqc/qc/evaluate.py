"""Batch QC of one lot: analyse every trace, check the test conditions, identify if the spec
asks for parameters, compute statistics, check the bands and give a verdict with reasons.

The steps (``docs/guide-qc.md`` explains them for users):

1. :func:`labqc.qc.discover_lot` finds the trace files and their specimens;
2. every trace is analysed (:func:`labqc.qc.tasks.analyse_file`, in local processes or on a
   Dask scheduler); a file that cannot be read or analysed is recorded as "not analysable"
   with the reason and the run goes on;
3. test conditions: an impact whose measured V is outside the spec's range, or recorded on a
   rig whose R or M differs from the spec's, is excluded with the reason;
4. per specimen: mean, s, range of every measured quantity over its valid impacts;
5. only if the spec has an ``[identification]`` table: every specimen is identified from its
   valid impacts (:func:`labqc.identify.identify`, verification by re-simulation) and its
   impacts are re-simulated for the report;
6. band checks (impact, specimen or lot level), lot statistics over the specimen values and
   the verdict (``pass`` / ``fail`` / ``incomplete``, see :class:`labqc.qc.LotResult`).
"""

from __future__ import annotations

import datetime as _dt
import functools
import math
import platform
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.qc.lot import LotInput, discover_lot
from labqc.qc.result import Check, ImpactRecord, LotResult, SpecimenResult, display
from labqc.qc.spc import describe
from labqc.qc.spec import MEASURED_QUANTITIES, Band, ProductSpec, load_spec
from labqc.qc.tasks import analyse_file, identify_specimen, run_tasks, warm_up
from labqc.identify.conditions import RigSetup, condition_warnings
from labqc.rig import load_rig, reference_rig
from labqc.signal import AnalysisSettings

__all__ = ["evaluate_lot", "check_band", "software_versions"]


#: Longest time [s] one trace's analysis may take in a worker process before it is stopped
#: and the trace reported as not analysable (a normal analysis takes well under a second).
ANALYSIS_TIMEOUT_S = 300.0
#: The same for one specimen's identification (refinement of many impacts can take minutes).
IDENTIFICATION_TIMEOUT_S = 3600.0


def _analysis_failed(args, reason: str) -> dict[str, Any]:
    return {"path": args[0], "status": "not analysable", "reason": f"the analysis {reason}",
            "kinematics": None, "trace": None, "rig": None, "rig_source": None, "meta": {}}


def _identification_failed(args, reason: str) -> dict[str, Any]:
    return {"specimen": args[0], "status": "failed", "reason": f"the identification {reason}",
            "identification": None, "overlays": []}


def software_versions() -> dict[str, str]:
    """Versions of labqc, Python and the numerical libraries (for provenance).

    A library the run has not imported is not imported for its version (matplotlib alone
    costs ~0.15 s at start-up, and a run without the PDF never needs it): its installed
    distribution's version is read from the package metadata instead.
    """
    from importlib import metadata

    out = {"labqc": __version__, "python": platform.python_version()}
    for mod in ("numpy", "scipy", "numba", "h5py", "matplotlib"):
        m = sys.modules.get(mod)
        if m is not None:
            out[mod] = str(getattr(m, "__version__", "?"))
            continue
        try:
            out[mod] = metadata.version(mod)
        except metadata.PackageNotFoundError:
            continue
    return out


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def check_band(band: Band, value: float, subject: str, specimen: str | None) -> Check:
    """Check one value against a band; the message names the subject, quantity and limit."""
    q = band.quantity
    shown = display(value, band.unit)
    if value is None or not math.isfinite(value):
        ok, msg = False, f"{subject}: {q} could not be determined (band {_band_text(band)})"
    elif band.min is not None and value < band.min:
        ok = False
        msg = (f"{subject}: {q} = {shown} is below the minimum {display(band.min, band.unit)} "
               f"(band {_band_text(band)})")
    elif band.max is not None and value > band.max:
        ok = False
        msg = (f"{subject}: {q} = {shown} is above the maximum {display(band.max, band.unit)} "
               f"(band {_band_text(band)})")
    else:
        ok, msg = True, f"{subject}: {q} = {shown} within {_band_text(band)}"
    return Check(quantity=q, kind=band.kind, applies_to=band.applies_to, subject=subject,
                 specimen=specimen, value=float(value) if value is not None else math.nan,
                 band=band, passed=ok, message=msg)


def _band_text(band: Band) -> str:
    lo = display(band.min, band.unit) if band.min is not None else None
    hi = display(band.max, band.unit) if band.max is not None else None
    if lo and hi:
        return f"[{lo}, {hi}]"
    return f">= {lo}" if lo else f"<= {hi}"


def _impact_record(f, res: dict[str, Any]) -> ImpactRecord:
    meta = res.get("meta") or {}
    tr = res.get("trace")
    status = meta.get("status") or f.attrs.get("status")
    complete = bool(meta["complete"]) if "complete" in meta else status in (None, "",
                                                                             "complete")
    base = {"file": f.name, "path": str(f.path), "sha256": f.sha256, "size": f.size,
            "specimen": f.specimen, "impact": f.impact, "meta": meta,
            "rig": res.get("rig"), "rig_source": res.get("rig_source"), "complete": complete,
            "end_reason": str(meta.get("end_reason") or f.attrs.get("end_reason") or ""),
            "samples_sha256": tr.samples_sha256() if tr is not None else "",
            "acquisition_id": (tr.acquisition_id if tr is not None else "")
            or f.attrs.get("acquisition_id", "")}
    if res["status"] != "ok":
        return ImpactRecord(status="not analysable", reason=res["reason"], **base)
    kin = res["kinematics"]
    values = {"V": float(kin.V)}
    for q in MEASURED_QUANTITIES:
        v = getattr(kin, q, None)
        values[q] = math.nan if v is None else float(v)
    unc = {k: float(v) for k, v in kin.uncertainty.items() if v is not None}
    rec = ImpactRecord(status="ok", values=values, uncertainty=unc,
                       warnings=tuple(kin.warnings), kinematics=kin, trace=tr, **base)
    if not complete:
        rec = replace(rec, status="excluded", exclusion="incomplete", reason=(
            f"the recording is incomplete ({rec.end_reason or 'no end reason stored'}): "
            f"not a valid impact"))
    return rec


def _independence(files, records: list[ImpactRecord],
                  earlier_lots: list[dict[str, Any]]) -> list[ImpactRecord]:
    """Exclude the impacts that are not independent: replays (root attribute ``kind =
    "replay"``), and duplicates.

    Two files are the same shot when they hold identical samples or the same acquisition ID;
    the files linked that way, directly or through others, are one shot, counted once: its
    first file in lot order is kept, unless one of them is a trace of an earlier lot in the
    register (its entries' ``traces``), then none is. Each excluded file names a file it is
    directly linked to (the kept one where it can). Incomplete recordings and files that
    could not be analysed are left as they are.
    """
    by_sha = {f.sha256: f.name for f in files}
    hist: dict[tuple[str, str], str] = {}  # ("h" | "a", key) -> where
    for e in earlier_lots:
        for t in e.get("traces") or []:
            if not isinstance(t, dict):
                continue
            where = f"{t.get('file', '?')} of lot {e.get('lot')} (lot register)"
            for kind, key in (("h", "samples_sha256"), ("a", "acquisition_id")):
                if t.get(key):
                    hist.setdefault((kind, str(t[key])), where)
    out = list(records)
    cand = []
    for k, (f, r) in enumerate(zip(files, records, strict=True)):
        if r.status == "not analysable" or r.exclusion == "incomplete":
            continue
        if (r.meta.get("kind") or f.attrs.get("kind")) == "replay":
            src_sha = f.attrs.get("replay_of_sha256", "")
            src = by_sha.get(src_sha)
            what = (f"{src} of this lot" if src else
                    f"{Path(f.attrs.get('replay_of') or '?').name} (SHA-256 "
                    f"{src_sha[:12] or '?'}...)")
            out[k] = replace(r, status="excluded", exclusion="replay",
                             duplicate_of=src or f.attrs.get("replay_of", ""),
                             reason=f"a replay of {what}: not an independent impact")
            continue
        cand.append(k)

    def keys(r):
        return [kk for kk in (("h", r.samples_sha256), ("a", r.acquisition_id)) if kk[1]]

    def why(kind, key):
        return ("identical samples (times and positions)" if kind == "h" else
                f"the same acquisition (acquisition_id {key})")

    parent = {k: k for k in cand}

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    first_of: dict[tuple[str, str], int] = {}
    for k in cand:
        for kk in keys(records[k]):
            if kk in first_of:
                a, b = root(first_of[kk]), root(k)
                parent[max(a, b)] = min(a, b)  # the root is the component's first file
            else:
                first_of[kk] = k
    comps: dict[int, list[int]] = {}
    for k in cand:
        comps.setdefault(root(k), []).append(k)
    for first, members in comps.items():
        in_hist = any(kk in hist for m in members for kk in keys(records[m]))
        keep = None if in_hist else first
        for m in members:
            if m == keep:
                continue
            r = records[m]
            link = None
            for kk in keys(r):  # the kept file, else the register, else another member
                if keep is not None and kk in keys(records[keep]):
                    link = (records[keep].file, why(*kk))
                    break
            for kk in keys(r) if link is None else ():
                if kk in hist:
                    link = (hist[kk], why(*kk))
                    break
            if link is None:
                o, kk = next((o, kk) for o in members if o != m
                             for kk in keys(r) if kk in keys(records[o]))
                link = (records[o].file, why(*kk))
            out[m] = replace(r, status="excluded", exclusion="duplicate", duplicate_of=link[0],
                             reason=f"a duplicate of {link[0]}: {link[1]}; not an "
                                    f"independent impact")
    return out


def _conditions(rec: ImpactRecord, spec: ProductSpec) -> tuple[str, list[str]]:
    """('' or the exclusion reason, notes) for one analysed impact."""
    c = spec.conditions
    notes: list[str] = []
    V = rec.values["V"]
    if not c.V_min <= V <= c.V_max:
        return (f"impact velocity V = {V:.4g} m/s is outside the test conditions "
                f"[{c.V_min:g}, {c.V_max:g}] m/s"), notes
    rig = rec.rig
    if rig is not None:
        for key, unit, want in (("M", "kg", c.M), ("R", "m", c.R)):
            have = float(rig[key])
            if abs(have / want - 1.0) > c.rig_tolerance:
                return (f"recorded on a rig with {key} = {have:g} {unit}; the spec requires "
                        f"{want:g} {unit} (within {100 * c.rig_tolerance:g} %)"), notes
        th = rig.get("specimen", {}).get("thickness_m")
        if th is not None and math.isfinite(c.thickness) and not math.isclose(
                float(th), c.thickness, rel_tol=0.02):
            notes.append(f"{rec.file}: the rig file gives a specimen thickness of {th:g} m; "
                         f"the spec's {c.thickness:g} m is used")
    return "", notes


def _setup(spec: ProductSpec, impacts: tuple[ImpactRecord, ...]) -> dict[str, Any]:
    c = spec.conditions
    friction, src = 0.0, "spec (no rig calibration: friction from each trace)"
    for i in impacts:
        if i.valid and i.rig is not None:
            friction, src = float(i.rig["friction_force"]), f"spec + rig {i.rig['source']}"
            break
    # the impactor profile: the spec's if it states one, else the rig file's
    profile, psrc = c.profile, "spec"
    if profile is None:
        rigs = [i.rig for i in impacts if i.valid and i.rig is not None and i.rig.get("profile")]
        profile, psrc = (rigs[0]["profile"], "rig file") if rigs else (
            reference_rig().impactor.shape, "reference rig")
    return {"R": c.R, "M": c.M, "friction_force": friction, "shape": profile,
            "thickness": c.thickness, "radius": c.radius, "nu": c.nu, "base": c.base,
            "source": f"{src}; specimen from the spec {spec.source}; profile from the {psrc}"}


def _condition_notes(setup: dict[str, Any], impacts) -> list[str]:
    """Where the identification's assumed test differs from what the traces record."""
    rs = RigSetup(**setup)
    notes: list[str] = []
    for r in impacts:
        if r.valid:
            for w in condition_warnings(rs, r.meta, what="QC"):
                if f"{r.file}: {w}" not in notes:
                    notes.append(f"{r.file}: {w}")
    return notes


def evaluate_lot(lot_dir: str | Path, spec: ProductSpec | str | Path, *,
                 rig: str | Path | None = None, workers: int | None = None,
                 scheduler: str | None = None, refine: bool | None = None,
                 operator: str | None = None, lot_id: str | None = None,
                 library: str | Path | None = None,
                 analysis_settings: dict[str, Any] | None = None,
                 earlier_lots: list[dict[str, Any]] | None = None,
                 progress=None) -> LotResult:
    """QC of one lot folder against a product spec (nothing is written; see :func:`run_qc`).

    Parameters
    ----------
    lot_dir : path
        The lot folder (see :mod:`labqc.qc.lot`).
    spec : ProductSpec or path
        The product spec (:func:`labqc.qc.load_spec`).
    rig : path, optional
        Rig calibration file for all traces (needed for CSV traces; an ``.h5`` trace's stored
        calibration is used otherwise).
    workers : int, optional
        Local worker processes (1 = in this process; default: all CPUs).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:8786``); needs ``labqc[dist]``.
    refine : bool, optional
        Override the spec's ``identification.refine``.
    operator, lot_id : str, optional
        Override the lot's operator and ID.
    library : path, optional
        Master-curve library (default: the bundled file).
    analysis_settings : dict, optional
        :class:`labqc.signal.AnalysisSettings` fields for every trace.
    earlier_lots : list of dict, optional
        Lot register entries (:func:`labqc.qc.read_register`); a trace whose samples or
        acquisition ID are those of a trace of another lot of this product among them is a
        duplicate (entries of this lot itself, a re-run, are ignored).
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    LotResult
        ``control`` is empty: :func:`labqc.qc.run_qc` adds the control charts from the
        lot register.

    Raises
    ------
    LabqcError
        Only for bad input of the run itself (missing folder, bad spec, bad rig file, bad
        options); a bad trace never raises.
    """
    t_start = time.perf_counter()
    if not isinstance(spec, ProductSpec):
        spec = load_spec(spec)
    lot: LotInput = discover_lot(lot_dir, lot_id=lot_id, operator=operator)
    rig_text = rig_source = None
    if rig is not None:
        cal = load_rig(rig)  # validate now: a bad rig file is the run's error, not a trace's
        rig_text, rig_source = cal.text, str(rig)
    if analysis_settings:
        try:
            AnalysisSettings(**analysis_settings)
        except TypeError as exc:
            raise LabqcError(f"bad analysis settings: {exc}") from None
    c = spec.conditions
    calls = [(str(f.path), rig_text, rig_source, c.M, c.R, analysis_settings)
             for f in lot.files]

    def stage(name):
        return (lambda done, total: progress(name, done, total)) if progress else None

    timing: dict[str, float] = {}
    warm_id = None if spec.identification is None else {
        "setup": _setup(spec, ()), "library": None if library is None else str(library)}
    with run_tasks(workers, scheduler, warm=functools.partial(warm_up, warm_id)) as runner:
        t0 = time.perf_counter()
        results = runner.map(analyse_file, calls, progress=stage("analysis"),
                             on_fail=_analysis_failed, timeout=ANALYSIS_TIMEOUT_S)
        timing["analysis_s"] = time.perf_counter() - t0

        notes: list[str] = list(lot.notes)
        records: list[ImpactRecord] = []
        for f, res in zip(lot.files, results, strict=True):
            rec = _impact_record(f, res)
            if rec.status == "ok":
                why, more = _conditions(rec, spec)
                notes.extend(more)
                if why:
                    rec = replace(rec, status="excluded", exclusion="conditions", reason=why)
            records.append(rec)
        earlier = [e for e in earlier_lots or () if e.get("product") == spec.code
                   and str(e.get("lot")) != lot.lot_id]
        impacts = tuple(_independence(lot.files, records, earlier))

        specimen_ids = lot.specimens
        by_spec = {sid: tuple(r for r in impacts if r.specimen == sid) for sid in specimen_ids}
        ident_out: dict[str, dict[str, Any]] = {}
        setup = None
        ispec = spec.identification
        if ispec is not None:
            setup = _setup(spec, impacts)
            notes.extend(_condition_notes(setup, impacts))
            aux = {**ispec.priors, **lot.auxiliary}
            do_refine = ispec.refine if refine is None else bool(refine)
            todo = [sid for sid in specimen_ids if any(r.valid for r in by_spec[sid])]
            icalls = [(sid, [(r.file, r.trace, r.kinematics) for r in by_spec[sid] if r.valid],
                       ispec.model, setup, aux, do_refine, ispec.verify,
                       dict(ispec.verification) or None,
                       None if library is None else str(library)) for sid in todo]
            t0 = time.perf_counter()
            ident = (functools.partial(identify_specimen, fixed=dict(ispec.fixed))
                     if ispec.fixed else identify_specimen)
            outs = runner.map(ident, icalls, progress=stage("identification"),
                              on_fail=_identification_failed, timeout=IDENTIFICATION_TIMEOUT_S)
            for sid, out in zip(todo, outs, strict=True):
                ident_out[sid] = out
            timing["identification_s"] = time.perf_counter() - t0
        backend, n_workers = runner.backend, runner.n_workers
        cluster = getattr(runner, "cluster", None)  # Dask: scheduler and worker addresses
        if runner.warm_s is not None:
            timing["warm_up_s"] = runner.warm_s

    specimens = []
    for sid in specimen_ids:
        recs = by_spec[sid]
        valid = [r for r in recs if r.valid]
        stats = {q: describe([r.value(q) for r in valid]) for q in ("V", *MEASURED_QUANTITIES)}
        s = SpecimenResult(id=sid, impacts=recs, stats=stats)
        if ispec is not None:
            out = ident_out.get(sid)
            if out is None:
                s = replace(s, identification_status="skipped",
                            identification_reason="no valid impact to identify from")
            elif out["status"] == "ok":
                s = replace(s, identification=out["identification"], identification_status="ok",
                            overlays=tuple(out["overlays"]))
            else:
                s = replace(s, identification_status="failed",
                            identification_reason=out["reason"])
        specimens.append(s)

    result = _judge(spec, lot, tuple(specimens), impacts, notes)
    timing["total_s"] = time.perf_counter() - t_start
    n_files = len(impacts)
    timing["traces_per_s"] = n_files / timing["total_s"] if timing["total_s"] > 0 else math.nan
    provenance = _provenance(spec, lot, impacts, specimens, setup, backend, n_workers, timing,
                             analysis_settings, refine, library, rig_source)
    if cluster:
        provenance["cluster"] = cluster
    return replace(result, setup=setup, provenance=provenance)


def _judge(spec: ProductSpec, lot: LotInput, specimens: tuple[SpecimenResult, ...],
           impacts: tuple[ImpactRecord, ...], notes: list[str]) -> LotResult:
    """Band checks, specimen statuses, lot statistics and the verdict."""
    fail: list[str] = []
    incomplete: list[str] = []
    notes = list(notes)
    smp = spec.sampling
    ispec = spec.identification
    checks_by_spec: dict[str, list[Check]] = {s.id: [] for s in specimens}
    lot_checks: list[Check] = []
    spec_fail: dict[str, list[str]] = {s.id: [] for s in specimens}
    spec_inc: dict[str, list[str]] = {s.id: [] for s in specimens}

    for s in specimens:
        hard: list[str] = []  # make the specimen INCOMPLETE however many valid impacts it has
        for r in s.impacts:
            who = f"{r.file} (specimen {s.id})"
            if r.status == "not analysable":
                (spec_inc[s.id] if r.complete else hard).append(
                    f"{who}: not analysable: {r.reason}")
            elif r.status == "excluded":
                (hard if r.exclusion in ("incomplete", "replay", "duplicate")
                 else spec_inc[s.id]).append(f"{who}: excluded: {r.reason}")
            for w in r.warnings:
                notes.append(f"{r.file}: {w}")
        if s.n_valid < smp.min_impacts_per_specimen:
            spec_inc[s.id].append(f"specimen {s.id}: {s.n_valid} valid impact(s); the spec "
                                  f"requires {smp.min_impacts_per_specimen}")
        elif spec_inc[s.id]:
            # enough valid impacts: the bad files are findings, not a missing piece of evidence
            notes.extend(spec_inc[s.id])
            spec_inc[s.id] = []
        # an unfinished recording, a replay or a duplicate in the lot folder is never only a
        # finding: the folder does not hold what it claims until it is repeated or removed
        spec_inc[s.id][:0] = hard
        if len(s.impacts) > smp.impacts_per_specimen:
            notes.append(f"specimen {s.id}: {len(s.impacts)} trace files, the spec asks for "
                         f"{smp.impacts_per_specimen}; all valid impacts are used")
        if ispec is not None:
            idn = s.identification
            if s.identification_status == "failed":
                spec_inc[s.id].append(f"specimen {s.id}: identification failed: "
                                      f"{s.identification_reason}")
            elif idn is not None:
                for w in idn.warnings:
                    notes.append(f"specimen {s.id} identification: {w}")
                ver = idn.verification
                if ispec.verify and ver is not None and not ver.passed:
                    spec_fail[s.id].append(
                        f"specimen {s.id}: the identified {idn.model} parameters do not "
                        f"reproduce its impacts ({_verification_text(ver)})")

    evaluated = [s for s in specimens if s.n_valid > 0]
    for band in spec.measured:
        if band.applies_to == "impact":
            for s in evaluated:
                for r in s.valid_impacts:
                    checks_by_spec[s.id].append(check_band(
                        band, r.value(band.quantity), f"impact {r.file} (specimen {s.id})", s.id))
        elif band.applies_to == "specimen":
            for s in evaluated:
                checks_by_spec[s.id].append(check_band(band, s.value(band.quantity),
                                                       f"specimen {s.id}", s.id))
        else:
            vals = [s.value(band.quantity) for s in evaluated]
            if vals:
                lot_checks.append(check_band(band, describe(vals).mean, f"lot {lot.lot_id}",
                                             None))
    if ispec is not None:
        identified = [s for s in specimens if s.identification is not None]
        for band in ispec.bands:
            # a band on a parameter the impacts do not determine can neither pass nor fail
            open_ = {s.id: _undetermined(s, band) for s in identified}
            if band.applies_to == "specimen":
                for s in identified:
                    if open_[s.id]:
                        spec_inc[s.id].append(open_[s.id])
                        continue
                    checks_by_spec[s.id].append(check_band(band, s.value(band.quantity),
                                                           f"specimen {s.id}", s.id))
            else:
                vals = [s.value(band.quantity) for s in identified]
                why = [w for w in open_.values() if w]
                if why:
                    incomplete.append(f"lot {lot.lot_id}: the lot band on {band.quantity} "
                                      f"cannot be checked: {why[0]}")
                elif vals:
                    lot_checks.append(check_band(band, describe(vals).mean,
                                                 f"lot {lot.lot_id}", None))

    out_specimens = []
    for s in specimens:
        cks = tuple(checks_by_spec[s.id])
        bad = [c.message for c in cks if not c.passed] + spec_fail[s.id]
        status = "fail" if bad else ("incomplete" if spec_inc[s.id] or s.n_valid == 0
                                     else "pass")
        reasons = tuple(bad + spec_inc[s.id])
        if s.n_valid == 0 and not spec_inc[s.id]:
            reasons += (f"specimen {s.id}: no valid impact",)
        out_specimens.append(replace(s, checks=cks, status=status, reasons=reasons))
        fail.extend(bad)
        incomplete.extend(spec_inc[s.id])
    fail.extend(c.message for c in lot_checks if not c.passed)

    n_eval = len(evaluated)
    if n_eval < smp.specimens:
        incomplete.append(f"lot {lot.lot_id}: {n_eval} specimen(s) with valid impacts; the "
                          f"spec requires {smp.specimens}")
    elif len(specimens) > smp.specimens:
        notes.append(f"lot {lot.lot_id}: {len(specimens)} specimens, the spec asks for "
                     f"{smp.specimens}; all are evaluated")

    quantities = ["V", *MEASURED_QUANTITIES]
    lot_stats = {q: describe([s.value(q) for s in evaluated]) for q in quantities}
    if ispec is not None:
        ids = [s for s in out_specimens if s.identification is not None]
        for p in ispec.parameter_names:
            lot_stats[p] = describe([s.value(p) for s in ids])

    verdict = "fail" if fail else ("incomplete" if incomplete else "pass")
    all_checks = tuple(c for s in out_specimens for c in s.checks) + tuple(lot_checks)
    return LotResult(lot_id=lot.lot_id, spec=spec, lot=lot, operator=lot.operator,
                     created_utc=_utc_now(), specimens=tuple(out_specimens), impacts=impacts,
                     lot_stats=lot_stats, checks=all_checks, verdict=verdict,
                     reasons=tuple(fail + incomplete), failures=tuple(fail),
                     notes=tuple(dict.fromkeys(notes)))


def _undetermined(s: SpecimenResult, band: Band) -> str:
    """Why specimen ``s``'s identified parameter cannot be checked against ``band``, or "".

    It cannot when its impacts do not determine it (:mod:`labqc.identify.identifiability`:
    relative uncertainty above 100 %), or when its 95 % interval is wider than the band
    itself (the data do not resolve the band: any verdict would be the estimate's noise)."""
    name = band.quantity
    rep = s.identification.identifiability
    par = rep.get("parameters", {}).get(name)
    if not par:
        return ""
    lo, hi = s.identification.intervals.get(name, (math.nan, math.nan))
    advice = " or ".join(rep.get("advice", [])) or "auxiliary data or impacts at other velocities"
    if par.get("status") == "not determined":
        why = "is not determined by its impacts"
    elif (band.min is not None and band.max is not None and math.isfinite(hi - lo)
          and hi - lo > band.max - band.min):
        why = (f"is not resolved to its band {_band_text(band)} (the 95 % interval is wider "
               "than the band)")
    else:
        return ""
    if not rep.get("advice"):  # the parameter alone is the problem: name the usual remedies
        advice = "auxiliary data (a relaxation or creep test) or impacts at other velocities"
    return (f"specimen {s.id}: {name} {why}: 95 % interval {lo:.3g} … {hi:.3g}, so its band "
            f"can neither pass nor fail; add {advice}")


def _verification_text(ver) -> str:
    parts = []
    th = ver.thresholds
    for m in ver.failed:
        if m == "simulation":
            parts.append("a re-simulation failed")
            continue
        v = getattr(ver, m, None)
        if v is not None and math.isfinite(v):
            parts.append(f"{m} = {100 * v:+.2f} % exceeds ±{100 * getattr(th, m):g} %")
        else:
            parts.append(m)
    return "; ".join(parts) or "verification failed"


def _provenance(spec, lot, impacts, specimens, setup, backend, n_workers, timing,
                analysis_settings, refine, library, rig_source) -> dict[str, Any]:
    rigs: dict[str, dict[str, Any]] = {}
    for r in impacts:
        if r.rig is not None:
            key = r.rig["sha256"]
            entry = rigs.setdefault(key, {"source": r.rig["source"], "sha256": key,
                                          "name": r.rig["name"], "files": []})
            entry["files"].append(r.file)
    curves = None
    for s in specimens:
        idn = s.identification
        if idn is not None:
            curves = (idn.provenance or {}).get("curves")
            break
    return {
        "software": software_versions(),
        "command": " ".join(sys.argv) if sys.argv and sys.argv[0] else "",
        "spec": {"source": spec.source, "sha256": spec.sha256, "name": spec.name,
                 "revision": spec.revision},
        "lot_folder": str(lot.directory),
        "lot_id_source": lot.lot_id_source,
        "manifest": lot.manifest or None,
        "inputs": [{"file": r.file, "sha256": r.sha256, "size": r.size, "status": r.status}
                   for r in impacts],
        "rigs": list(rigs.values()),
        "rig_option": rig_source,
        "analysis_settings": asdict(AnalysisSettings(**(analysis_settings or {}))),
        "identification": None if spec.identification is None else {
            **spec.identification.as_dict(), "refine_override": refine,
            "library": str(library) if library else "bundled", "curves": curves,
            "auxiliary_lot": dict(lot.auxiliary)},
        "identification_note": None if spec.identification is not None else
        "not run: the spec checks measured quantities only",
        "backend": backend,
        "workers": n_workers,
        "timing": timing,
        "setup": setup,
    }
