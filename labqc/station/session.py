"""One warm process runs a lot at the rig: :class:`RigSession`.

Per shot: :func:`labqc.acquisition.acquire` (exactly as ``labqc acquire``: the rig file's
sensor, the launcher, specimen/lot/operator stored in the file ``<specimen>_<n>.h5`` of the
lot folder), then :func:`labqc.station.judge.specimen_verdict` (``labqc qc``'s evaluation of
the specimen's shots so far: analysis, exclusions, identification with the spec's model and
priors, verification, impact and specimen bands), one verdict record, the lot state saved.
When the spec asks for refinement it runs in a background process (it takes longer than the
1 s the verdict may take) while the sled is reset; its record follows when it is done. At the
end :func:`labqc.station.judge.lot_verdict` (``labqc qc``'s evaluation of the folder) gives the
lot record.

Output goes through an ``out`` object (:class:`labqc.station.console.Console` in the CLI)
with ``status(text)``, ``record(dict)``, ``live()`` -> (show, done), ``ask(prompt)`` -> str or
None (interactive mode; None: end of input).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from labqc._json import to_jsonable
from labqc.errors import LabqcError
from labqc.acquisition import acquire, sensor_driver
from labqc.io import write_trace_h5
from labqc.qc.spec import load_spec
from labqc.rig import load_rig
from labqc.runner import _worker_init
from labqc.materials import SRKV
from labqc.signal.synthetic import ContactHistory, hertz_contact, synthetic_trace
from labqc.solvers import simulate
from labqc.station.judge import lot_verdict, shot_verdict, specimen_verdict
from labqc.station.plot import shot_figure
from labqc.station.plan import Plan
from labqc.station.state import (
    EXCLUDED_DIR,
    STATE_NAME,
    Attempt,
    LotState,
    load_state,
    utc_now,
)

__all__ = ["SessionConfig", "RigSession", "ACTIONS"]

#: Interactive answers: what the operator types at the prompt -> action.
ACTIONS = {"": "fire", "next": "fire", "fire": "fire", "r": "repeat", "repeat": "repeat",
           "s": "skip", "skip": "skip", "n": "note", "note": "note", "f": "finish",
           "finish": "finish", "q": "finish", "quit": "finish"}
PROMPT_HELP = "[Enter] fire   r repeat last shot   s skip specimen   n TEXT note   f finish"


@dataclass(frozen=True)
class SessionConfig:
    """What a rig session runs with.

    Attributes
    ----------
    port : str
        Laser sensor port (device, ``sim://laser?...``).
    rig, spec : path
        Rig calibration file and product spec.
    lot_dir : Path
        Lot folder (created); the trace files, ``rig-session.json`` and ``excluded/``.
    plan : Plan
    launcher : str or None
        Launcher port (``"auto"`` pairs ``sim://`` ports).
    settings : labqc.acquisition.AcquisitionSettings or None
    plot : bool
        A PNG per shot (``<file>.rig.png``): u, v, a against the specimen's earlier shots
        with the spec's bands.
    refine : bool or None
        Override the spec's ``identification.refine``.
    library : str or None
        Master-curve library (default: the bundled one).
    """

    port: str
    rig: str | Path
    spec: str | Path
    lot_dir: Path
    plan: Plan
    launcher: str | None = "auto"
    settings: Any = None
    plot: bool = False
    refine: bool | None = None
    library: str | None = None


def _attempt_port(port: str, attempt: str, extra: str) -> str:
    """The port for one attempt: ``sim://`` gets its own seed (the given ``seed``, default 0,
    plus a CRC-32 of ``attempt`` = ``"<lot>/<specimen>_<n>"``, so no two shots of any lots
    hold the same samples) and the plan's rehearsal options ``extra``."""
    if not port.startswith("sim://"):
        return port
    import zlib
    from urllib.parse import parse_qsl, urlencode

    base, _, query = port.partition("?")
    opts = dict(parse_qsl(query, keep_blank_values=True))
    try:
        seed = int(opts.get("seed", 0))
    except ValueError:
        raise LabqcError(f"--port {port}: seed={opts['seed']!r} is not an integer") from None
    opts["seed"] = str((seed + zlib.crc32(attempt.encode())) % 2**32)
    opts.update(parse_qsl(extra, keep_blank_values=True))
    return f"{base}?{urlencode(opts, safe='/:.')}"


class RigSession:
    """A lot at the rig (see the module docstring). ``run()`` returns the lot record."""

    def __init__(self, config: SessionConfig, out):
        self.cfg = config
        self.out = out
        self.rig = load_rig(config.rig)
        self.spec = load_spec(config.spec)
        self._check_rig_against_spec()
        if config.plan.sim and not config.port.startswith("sim://"):
            raise LabqcError(f"the plan's [sim] options ({', '.join(config.plan.sim)}) "
                             f"rehearse faults on the simulated rig only; the port is "
                             f"{config.port}")
        self.lot_dir = Path(config.lot_dir)
        self.state = self._open_state()
        self.plan = Plan.from_dict(self.state.plan)
        ispec = self.spec.identification
        self.refine = bool(ispec is not None and (ispec.refine if config.refine is None
                                                   else config.refine))
        self._pool = None
        self._pending: list[tuple[Any, dict[str, Any]]] = []
        self._curves: dict[str, tuple] = {}

    # ------------------------------------------------------------------ set-up
    def _check_rig_against_spec(self) -> None:
        c = self.spec.conditions
        for key, have, want, unit in (("M", self.rig.M, c.M, "kg"), ("R", self.rig.R, c.R, "m")):
            if abs(have / want - 1.0) > c.rig_tolerance:
                raise LabqcError(f"the rig file {self.cfg.rig} has {key} = {have:g} {unit}; the "
                                 f"spec {self.cfg.spec} requires {want:g} {unit} (within "
                                 f"{100 * c.rig_tolerance:g} %): every shot would be excluded")

    def _open_state(self) -> LotState:
        import hashlib

        d = self.lot_dir
        plan = self.cfg.plan
        st = load_state(d) if d.is_dir() else None
        if st is not None:
            if st.plan.get("lot") != plan.lot:
                raise LabqcError(f"{d / STATE_NAME} is the session of lot {st.plan.get('lot')!r}, "
                                 f"not {plan.lot!r}; give another --lot-dir")
            for what, path, stored in (("spec", self.cfg.spec, st.spec),
                                       ("rig", self.cfg.rig, st.rig)):
                sha = hashlib.sha256(Path(path).read_bytes()).hexdigest()
                if sha != stored.get("sha256"):
                    self.out.status(f"warning: the {what} file {path} differs from the one the "
                                    f"lot was started with ({stored.get('source')}, SHA-256 "
                                    f"{str(stored.get('sha256'))[:12]}...); the shots from now "
                                    "on are judged with the file given now")
            if st.finished:
                self.out.status(f"lot {plan.lot} in {d} was finished; its lot verdict is "
                                "recomputed")
            else:
                done = sum(len(st.kept(s)) for s in st.plan["specimens"])
                self.out.status(f"resuming lot {plan.lot} in {d}: {done} shot(s) kept, "
                                f"{len(st.attempts)} attempt(s) so far (plan from the state "
                                "file)")
            return st
        if d.exists() and any(p.suffix.lower() in (".h5", ".hdf5", ".csv") for p in d.iterdir()):
            raise LabqcError(f"the lot folder {d} already holds trace files but no {STATE_NAME}; "
                             "give an empty or new folder (a labqc rig session writes its own "
                             "state there)")
        d.mkdir(parents=True, exist_ok=True)

        def ident(p) -> dict[str, str]:
            return {"source": str(p), "sha256": hashlib.sha256(Path(p).read_bytes()).hexdigest()}

        st = LotState(lot_dir=d, plan=plan.as_dict(), spec=ident(self.cfg.spec),
                      rig=ident(self.cfg.rig))
        st.save()
        return st

    def warm_up(self) -> float:
        """Load everything the shots need before the first one (modules, numba kernels from
        their cache, the master-curve library, the finite-element set-up) by judging a
        synthetic impact on the rig file's set-up. Returns the time taken [s]."""
        import tempfile

        t0 = time.perf_counter()
        self.out.status("warming up (analysis, identification, verification kernels; master "
                        "curves) ...")
        sensor_driver(self.rig)
        rig = self.rig
        V = rig.impactor.V
        try:  # the nominal foam of the reference spec on this rig: identifiable, verifiable
            contact = ContactHistory.from_result(simulate(
                SRKV(E_inf=165e3, gamma=0.97, tau=0.76), rig.impactor, rig.specimen, tol=1e-3))
        except LabqcError:  # no rebound on this set-up: a damped Hertz contact still warms
            contact = hertz_contact(165e3, rig.R, rig.M, V, rig.friction_force, damping=1.0)
        tr, _ = synthetic_trace(contact, V, rig.friction_force / rig.M,
                                surface=rig.sensor.surface_position, seed=0)
        text = Path(self.cfg.rig).read_text(encoding="utf-8")
        tr = type(tr).from_arrays(tr.t, tr.x, tr.valid, meta={
            **tr.meta, "specimen_id": "WARM",
            "calibration": {"rig_toml": text, "source": str(self.cfg.rig)}})
        with tempfile.TemporaryDirectory(prefix="labqc-rig-warm-") as tmp:
            write_trace_h5(tr, Path(tmp) / "WARM_1.h5")
            try:
                specimen_verdict(tmp, self.spec, "WARM", ["WARM_1.h5"], lot_id="warm-up",
                                 operator="", refine=False, library=self.cfg.library)
            except Exception:  # noqa: BLE001 - warming is an optimisation, never an error
                pass
        if self.cfg.plot:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot  # noqa: F401
        if self.refine:
            self._start_pool()
        dt = time.perf_counter() - t0
        self.out.status(f"ready in {dt:.1f} s" + (" (refinement runs in a background process)"
                                                 if self.refine else ""))
        return dt

    def _start_pool(self) -> None:
        """One forked worker process for the refinement (it inherits the warm state)."""
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor

        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self._pool = ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context(method), initializer=_worker_init,
            initargs=(os.getpid(), True, method))

    # ------------------------------------------------------------------ the loop
    def current(self) -> str | None:
        """The specimen the next shot is for (None: the plan is done)."""
        want = self.plan.shots_per_specimen
        for s in self.plan.specimens:
            if s not in self.state.skipped and len(self.state.kept(s)) < want:
                return s
        return None

    def run(self) -> dict[str, Any]:
        """Fire the plan (asking the operator in interactive mode), then judge the lot."""
        try:
            self.warm_up()
            while not self.state.finished:
                sid = self.current()
                if sid is None:
                    break
                if self.plan.interactive:
                    act, text = self._ask(sid)
                    if act == "finish":
                        break
                    if act == "skip":
                        self.state.skipped.append(sid)
                        self.state.save()
                        self.out.status(f"specimen {sid} skipped")
                        continue
                    if act == "note":
                        self._note(text)
                        continue
                    if act == "repeat":
                        if not self._repeat_last("repeated by the operator"):
                            continue
                        sid = self.current()
                        if sid is None:
                            break
                att = self.shoot(sid)
                if not self.plan.interactive and att.verdict == "REPEAT":
                    self._plan_repeat(att)
                self._collect(block=False)
            return self.finish()
        except KeyboardInterrupt:
            self._interrupted()
            raise
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)

    def _repeats(self, att: Attempt) -> int:
        """Attempts of this shot position already set aside (excluded, no file) before
        ``att``: the attempts of its specimen since its last kept one."""
        n = 0
        for a in reversed(self.state.attempts[:-1]):
            if a.specimen != att.specimen or a.outcome == "kept":
                break
            n += 1
        return n

    def _plan_repeat(self, att: Attempt) -> None:
        """Plan mode: a shot that needs repeating is set aside and fired again, at most
        ``max_repeats`` times; then a file is left for QC to judge, and a shot that never
        made a file ends its specimen (skipped)."""
        again = self._repeats(att) < self.plan.max_repeats
        if att.file and again:
            where = self.state.exclude(att, "needed repeating: " + "; ".join(att.reasons))
            self.out.status(f"{att.file}: repeating the shot (plan); this file is kept as "
                            f"{where}")
        elif not att.file and again:
            self.out.status(f"{att.specimen}_{att.n}: no file; repeating the shot (plan)")
        elif not att.file:
            self.state.skipped.append(att.specimen)
            self.state.save()
            self.out.status(f"specimen {att.specimen}: no recording after "
                            f"{self.plan.max_repeats + 1} attempts; the specimen is skipped")
        else:
            self.out.status(f"{att.file}: still needs repeating after {self.plan.max_repeats} "
                            "repeats; left in the lot for QC to judge")

    def _ask(self, sid: str) -> tuple[str, str]:
        k = len(self.state.kept(sid)) + 1
        prompt = (f"{sid} shot {k}/{self.plan.shots_per_specimen} "
                  f"({sid}_{self.state.next_n(sid)}.h5) - {PROMPT_HELP} > ")
        while True:
            line = self.out.ask(prompt)
            if line is None:
                return "finish", ""
            word, _, rest = line.strip().partition(" ")
            act = ACTIONS.get(word.lower())
            if act is None:
                self.out.status(f"unknown answer {line.strip()!r}; {PROMPT_HELP}")
                continue
            if act == "note" and not rest.strip():
                self.out.status("a note needs its text: n TEXT")
                continue
            return act, rest.strip()

    def _note(self, text: str) -> None:
        last = self.state.attempts[-1] if self.state.attempts else None
        if last is not None:
            last.notes.append(text)
            where = last.file or f"{last.specimen}_{last.n}"
        else:
            self.state.notes.append(text)
            where = f"lot {self.plan.lot}"
        self.state.save()
        self.out.status(f"note kept for {where}")

    def _repeat_last(self, why: str) -> bool:
        kept = [a for a in self.state.attempts if a.outcome == "kept"]
        if not kept:
            self.out.status("nothing to repeat yet")
            return False
        att = kept[-1]
        where = self.state.exclude(att, why)
        self.out.status(f"{att.file}: excluded ({why}), kept as {where}; firing it again")
        return True

    # ------------------------------------------------------------------ one shot
    def shoot(self, sid: str) -> Attempt:
        """Fire, record and judge one shot of specimen ``sid``; never raises for a fault of
        the shot (it is marked and reported), only for Ctrl-C."""
        n = self.state.next_n(sid)
        name = f"{sid}_{n}.h5"
        att = Attempt(specimen=sid, n=n, file=name, utc=utc_now())
        self.state.attempts.append(att)
        self.state.save()
        path = self.lot_dir / name
        port = _attempt_port(self.cfg.port, f"{self.plan.lot}/{sid}_{n}",
                             self.plan.sim.get(f"{sid}_{n}", ""))
        show, done = self.out.live()
        last = {"t": None}

        def progress(info):
            if info.get("phase") != "pretrigger":
                last["t"] = time.perf_counter()
            show(info)

        fault = ""
        acq = None
        self.out.status(f"{name}: firing specimen {sid}, shot {len(self.state.kept(sid))}/"
                        f"{self.plan.shots_per_specimen} ...")
        try:
            acq = acquire(port, self.rig, path, launcher=self.cfg.launcher,
                          specimen_id=sid, lot_id=self.plan.lot, operator=self.plan.operator,
                          settings=self.cfg.settings, progress=progress, figure=False)
        except LabqcError as exc:  # AcquisitionError, a port that cannot be opened, ...
            fault = str(exc)
        except Exception as exc:  # noqa: BLE001 - a driver or line failure labqc did not
            # foresee is still a fault of this shot, not the end of the lot
            fault = f"{type(exc).__name__}: {exc} (unexpected; the shot is marked)"
        finally:
            done()
        t_end = last["t"] if last["t"] is not None else time.perf_counter()
        if not path.exists():
            att.file, att.outcome = "", "no file"
            att.verdict, att.reasons = "REPEAT", [f"{name}: no file: {fault}"]
            att.latency_s = time.perf_counter() - t_end
            self.state.save()
            self.out.status(f"fault: {fault}")
            self.out.record(self._shot_record(att, None, acq, fault))
            return att
        if fault:
            self.out.status(f"fault: {fault}")
        judged = self._judge(sid, refine=False)
        complete = len(self.state.kept(sid)) >= self.plan.shots_per_specimen
        if judged.get("error"):
            att.verdict, att.reasons = "REPEAT", [judged["error"]]
        else:
            att.verdict, att.reasons = shot_verdict(judged, name, complete)
        if fault:
            att.reasons.insert(0, f"{name}: {fault}")
        att.latency_s = time.perf_counter() - t_end
        self.state.save()
        rec = self._shot_record(att, judged, acq, fault)
        if self.refine and not judged.get("error") and att.verdict != "REPEAT":
            rec["refinement"] = "running in the background"
            self._submit_refinement(att, t_end)
        self.out.record(rec)
        if self.cfg.plot:
            self._plot(att, judged)
        return att

    def _judge(self, sid: str, refine: bool) -> dict[str, Any]:
        files = [a.file for a in self.state.kept(sid)]
        try:
            return specimen_verdict(self.lot_dir, self.spec, sid, files, lot_id=self.plan.lot,
                                    operator=self.plan.operator, refine=refine,
                                    library=self.cfg.library)
        except Exception as exc:  # noqa: BLE001 - a shot's evaluation never ends the session
            return {"error": f"the evaluation failed: {type(exc).__name__}: {exc}"}

    def _shot_record(self, att: Attempt, judged, acq, fault: str) -> dict[str, Any]:
        imp = (judged or {}).get("impacts", {}).get(att.file, {})
        sid = att.specimen
        kept = self.state.kept(sid)
        rec = {"type": "shot", "lot": self.plan.lot, "specimen": sid,
               "shot": len(kept) if att.outcome == "kept" else None, "attempt": att.n,
               "of": self.plan.shots_per_specimen,
               "file": str(self.lot_dir / att.file) if att.file else None,
               "features": imp.get("features", {}),
               "parameters": ((judged or {}).get("identification") or {}).get("parameters", {}),
               "verdict": att.verdict, "reasons": list(att.reasons),
               "impact_status": imp.get("status", "no file" if not att.file else ""),
               "impact_reason": imp.get("reason", ""),
               "warnings": imp.get("warnings", []),
               "specimen_status": (judged or {}).get("status"),
               "specimen_reasons": (judged or {}).get("reasons", []),
               "specimen_complete": len(kept) >= self.plan.shots_per_specimen,
               "identification_status": (judged or {}).get("identification_status"),
               "verification": ((judged or {}).get("identification") or {}).get("verification"),
               "fault": fault or None,
               "recording": None if acq is None else {
                   "status": acq.status, "end_reason": acq.end_reason,
                   "n_samples": acq.n_samples, "n_lost": acq.n_lost,
                   "n_invalid": acq.n_invalid},
               "latency_s": att.latency_s,
               "evaluation_s": (judged or {}).get("time_s")}
        return rec

    # ------------------------------------------------------------------ refinement
    def _submit_refinement(self, att: Attempt, t_end: float) -> None:
        files = [a.file for a in self.state.kept(att.specimen)]
        fut = self._pool.submit(specimen_verdict, str(self.lot_dir), self.spec, att.specimen,
                                files, lot_id=self.plan.lot, operator=self.plan.operator,
                                refine=True, library=self.cfg.library)
        self._pending.append((fut, {"att": att, "t_end": t_end, "files": files}))

    def _collect(self, block: bool) -> None:
        """Report the refinements that are done (all of them with ``block``)."""
        keep = []
        for fut, ctx in self._pending:
            if not (block or fut.done()):
                keep.append((fut, ctx))
                continue
            att = ctx["att"]
            try:
                judged = fut.result()
                complete = len(ctx["files"]) >= self.plan.shots_per_specimen
                verdict, reasons = shot_verdict(judged, att.file, complete)
            except Exception as exc:  # noqa: BLE001 - a failed refinement is reported
                judged, verdict, reasons = {}, "INCOMPLETE", [f"the refinement failed: {exc}"]
            ident = judged.get("identification") or {}
            self.out.record({"type": "refinement", "lot": self.plan.lot,
                             "specimen": att.specimen, "file": str(self.lot_dir / att.file),
                             "files": ctx["files"], "parameters": ident.get("parameters", {}),
                             "verification": ident.get("verification"),
                             "refined": ident.get("refined"), "verdict": verdict,
                             "reasons": reasons, "specimen_status": judged.get("status"),
                             "latency_s": time.perf_counter() - ctx["t_end"],
                             "evaluation_s": judged.get("time_s")})
        self._pending = keep

    # ------------------------------------------------------------------ the end
    def finish(self) -> dict[str, Any]:
        """Wait for the background refinements, judge the lot as ``labqc qc`` does, record."""
        self._collect(block=True)
        self.out.status(f"lot {self.plan.lot}: judging the folder {self.lot_dir} as labqc qc ...")
        t0 = time.perf_counter()
        res = lot_verdict(self.lot_dir, self.spec, lot_id=self.plan.lot,
                          operator=self.plan.operator, refine=self.cfg.refine,
                          library=self.cfg.library)
        self.state.finished = self.current() is None
        self.state.save()
        excluded = [{"file": f"{EXCLUDED_DIR}/{a.file}", "why": a.excluded_why}
                    for a in self.state.attempts if a.outcome == "excluded"]
        rec = {"type": "lot", "lot": res.lot_id, "verdict": res.verdict.upper(),
               "reasons": list(res.reasons), "failures": list(res.failures),
               "notes": list(res.notes) + list(self.state.notes),
               "specimens": [{"specimen": s.id, "status": s.status.upper(),
                              "reasons": list(s.reasons), "n_valid": s.n_valid,
                              "files": [i.file for i in s.impacts]} for s in res.specimens],
               "counts": res.summary()["counts"], "excluded": excluded,
               "skipped": list(self.state.skipped), "plan_done": self.state.finished,
               "lot_dir": str(self.lot_dir), "state": str(self.state.path),
               "time_s": time.perf_counter() - t0}
        rec = to_jsonable(rec)
        self.out.record(rec)
        return rec

    def _interrupted(self) -> None:
        """Ctrl-C: the current file (marked incomplete by the acquisition) is set aside in
        ``excluded/``, the state is saved; running the command again resumes."""
        last = self.state.attempts[-1] if self.state.attempts else None
        msg = f"interrupted: the lot state is kept in {self.state.path}"
        if last is not None and not last.verdict:  # the shot under way
            last.verdict, last.reasons = "REPEAT", ["interrupted during the shot"]
            if last.file and (self.lot_dir / last.file).exists():
                where = self.state.exclude(last, "interrupted (Ctrl-C) before its verdict")
                msg += f"; {last.file} is kept as {where}"
            else:
                last.outcome, last.file = "interrupted", ""
        self.state.save()
        self.out.status(msg + "; run the same command again to resume the lot")

    # ------------------------------------------------------------------ figure
    def _plot(self, att: Attempt, judged) -> None:
        try:
            path = shot_figure(self, att, judged)
        except Exception as exc:  # noqa: BLE001 - a figure never ends the session
            self.out.status(f"figure not drawn: {type(exc).__name__}: {exc}")
            return
        if path is not None:
            self.out.status(f"figure {path}")
