"""The work of a QC run, as picklable top-level functions for local processes or Dask.

* :func:`analyse_file` -- read one trace and analyse it; never raises: a trace that cannot be
  read or analysed comes back as ``{"status": "not analysable", "reason": ...}``;
* :func:`identify_specimen` -- identify the specimen's impacts (``labqc.identify``), verify
  by re-simulation and re-simulate every impact for the report's overlay; never raises.

:func:`run_tasks` runs a list of calls in this process, in local processes
(``concurrent.futures``) or on a Dask scheduler.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.rig import reference_rig
from labqc.runner import TaskRunner, forks, resolve_workers
from labqc.calibration import parse_rig
from labqc.identify import ImpactData, RigSetup, VerificationThresholds, identify
from labqc.identify.verification import measured_history, simulated_position
from labqc.identify.workflow import priors_from_spec
from labqc.io import read_trace
from labqc.library import load_library
from labqc.materials import SRKV
from labqc.signal import AnalysisSettings, RigParams, analyse_impact
from labqc.signal.synthetic import hertz_contact, synthetic_trace
from labqc.solvers import simulate

__all__ = ["analyse_file", "identify_specimen", "run_tasks", "resolve_workers", "warm_up",
           "check_workers_see", "unreadable_paths"]

#: Longest array handed back for the report's curves (decimated beyond it).
_MAX_POINTS = 1500
#: The report's overlays reuse the verification's re-simulations when they were run under
#: the same conditions (same material, impactor, specimen and tolerance: the same numbers),
#: instead of simulating every impact a second time. ``False`` only to measure the saving
#: (``benchmarks/profile_pipeline.py``).
REUSE_VERIFICATION_SIMULATIONS = True
#: Before a local process pool is forked, this process loads what the tasks need (imports,
#: numba kernels from their cache, the master-curve library) by analysing and simulating a
#: synthetic impact, so that every forked worker starts warm instead of paying ~1-2 s of
#: cold start-up each (see :func:`warm_up`). ``False`` only to measure the saving.
WARM_START_WORKERS = True


def _reason(exc: BaseException) -> str:
    """One line: the message of a LabqcError, else the exception's type and message."""
    msg = " ".join(str(exc).split()) or exc.__class__.__name__
    return msg if isinstance(exc, LabqcError) else f"{exc.__class__.__name__}: {msg}"


def _truncated_h5(path: str) -> str | None:
    """The reason if ``path`` is a truncated HDF5 file, else None.

    HDF5 refuses a truncated file on an ordinary open; ``labqc.io`` then retries in SWMR mode
    (meant for files whose writer died), which skips that check and can hang on the corrupt
    data. The ordinary open is therefore tried first here.
    """
    import re

    import h5py

    try:
        with h5py.File(path, "r"):
            return None
    except OSError as exc:
        msg = " ".join(str(exc).split())
        if "truncated file" not in msg:
            return None
        m = re.search(r"eof = (\d+).*stored_eof = (\d+)", msg)
        size = f"{m.group(1)} of {m.group(2)} bytes" if m else f"{os.path.getsize(path)} bytes"
        return f"the file is truncated ({size} present; HDF5: {msg})"


def _rig_summary(cal) -> dict[str, Any]:
    s = cal.sensor
    return {"name": cal.name, "M": cal.M, "R": cal.R, "friction_force": cal.friction_force,
            "profile": cal.impactor.shape,
            "sensor_model": s.model, "measuring_range": s.measuring_range,
            "sample_rate": s.sample_rate, "surface_position": s.surface_position,
            "sign": s.sign, "scale": s.scale, "offset": s.offset,
            "specimen": cal.specimen.as_dict(), "source": cal.source, "sha256": cal.sha256}


def _meta_summary(meta: dict[str, Any]) -> dict[str, Any]:
    keys = ("specimen_id", "lot_id", "operator", "created_utc", "finished_utc", "status",
            "end_reason", "kind", "n_lost", "n_invalid", "n_samples", "sample_rate_Hz",
            "software_version", "port")
    out = {k: meta[k] for k in keys if k in meta}
    out["complete"] = bool(meta.get("complete", True))
    out["n_faults"] = len(meta.get("faults") or [])
    sim = meta.get("simulation")
    if isinstance(sim, dict):
        out["simulation"] = {k: sim[k] for k in ("foam", "foam_params", "V", "u_max", "t_u",
                                                 "v_final", "material", "impactor",
                                                 "specimen") if k in sim}
    return out


def _decimate(*arrays, n_max: int = _MAX_POINTS):
    n = len(arrays[0])
    if n <= n_max:
        return [np.asarray(a, float) for a in arrays]
    idx = np.unique(np.linspace(0, n - 1, n_max).round().astype(int))
    return [np.asarray(a, float)[idx] for a in arrays]


def analyse_file(path: str, rig_text: str | None = None, rig_source: str | None = None,
                 default_M: float | None = None, default_R: float | None = None,
                 settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read and analyse one trace file (never raises).

    Parameters
    ----------
    path : str
        The trace file (.h5, .hdf5, .csv).
    rig_text, rig_source : str, optional
        Rig calibration TOML text (``--rig``) and its name; default: the calibration stored in
        an acquired ``.h5`` file; without either, ``default_M``/``default_R`` (the spec's) are
        used and the onset is fitted.
    settings : dict, optional
        :class:`labqc.signal.AnalysisSettings` fields.

    Returns
    -------
    dict
        ``status`` (``ok`` / ``not analysable``), ``reason``, ``kinematics``
        (:class:`~labqc.signal.ImpactKinematics`), ``trace``, ``rig`` (summary of the
        calibration used), ``rig_source``, ``meta`` (context of the file), ``time_s``.
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"path": path, "status": "not analysable", "reason": "",
                           "kinematics": None, "trace": None, "rig": None, "rig_source": None,
                           "meta": {}}
    try:
        if str(path).lower().endswith((".h5", ".hdf5")):
            why = _truncated_h5(path)
            if why:
                out["reason"] = why
                return out
        try:
            tr = read_trace(path)
        except Exception as exc:  # noqa: BLE001 - any unreadable file is reported, not fatal
            out["reason"] = f"the file cannot be read: {_reason(exc)}"
            return out
        out["meta"] = _meta_summary(tr.meta)
        cal = None
        if rig_text:
            cal = parse_rig(rig_text, source=rig_source or "--rig")
            out["rig_source"] = rig_source or "--rig"
        else:
            stored = tr.meta.get("calibration")
            toml = stored.get("rig_toml") if isinstance(stored, dict) else None
            if toml:
                src = str(stored.get("source") or f"{path} (stored)")
                cal = parse_rig(toml, source=src)
                out["rig_source"] = f"stored in the trace (from {src})"
        if cal is not None:
            params = RigParams.from_calibration(cal, source=out["rig_source"])
            out["rig"] = _rig_summary(cal)
        else:
            params = RigParams(M=default_M, R=default_R, source="spec (no rig calibration)")
        s = AnalysisSettings(**(settings or {}))
        kin = analyse_impact(tr, params, s)
        out.update(status="ok", kinematics=kin, trace=tr)
    except Exception as exc:  # noqa: BLE001 - a trace that cannot be analysed never aborts
        out["reason"] = _reason(exc)
    finally:
        out["time_s"] = time.perf_counter() - t0
    return out


def identify_specimen(specimen: str, impacts: list[tuple[str, Any, Any]], model: str,
                      setup: dict[str, Any], auxiliary: dict[str, float] | None = None,
                      refine: bool = False, verify: bool = True,
                      thresholds: dict[str, float] | None = None, library: str | None = None,
                      tol: float = 1e-3, fixed: dict[str, float] | None = None
                      ) -> dict[str, Any]:
    """Identify one specimen from its impacts and re-simulate them (never raises).

    Parameters
    ----------
    specimen : str
    impacts : list of (label, Trace, ImpactKinematics)
    model : str
    setup : dict
        :class:`labqc.identify.RigSetup` fields.
    auxiliary : dict
        Spec/lot auxiliary data (``Y_Pa``, ``Y_rel_std``, ...).
    refine, verify : bool
    thresholds : dict
        Verification thresholds.
    library : str, optional
        Master-curve library file (default: the bundled one).
    tol : float
        Solver tolerance of the re-simulations.
    fixed : dict, optional
        Given values of the model's fixed parameters (the spec's ``[identification.fixed]``).

    Returns
    -------
    dict
        ``status`` (``ok``/``failed``), ``reason``, ``identification``
        (:class:`labqc.identify.Identification`), ``overlays`` (per impact: measured and
        simulated u, v, a histories and the residual u_meas − u_sim at the raw samples),
        ``time_s``.
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"specimen": specimen, "status": "failed", "reason": "",
                           "identification": None, "overlays": []}
    try:
        rs = RigSetup(**setup)
        imps = [ImpactData.from_kinematics(kin, tr, label=label) for label, tr, kin in impacts]
        th = VerificationThresholds.from_dict(thresholds) if thresholds else None
        idn = identify(imps, model, rs, priors=priors_from_spec(model, auxiliary), library=library,
                       refine_traces=refine, verification=verify, thresholds=th, verify_tol=tol,
                       fixed=fixed)
        out["identification"] = idn
        mat = idn.material
        done = _verified_simulations(idn, len(imps)) if REUSE_VERIFICATION_SIMULATIONS else {}
        for k, imp in enumerate(imps):
            kin = imp.kinematics
            fric = imp.friction_force(rs)
            ov: dict[str, Any] = {"label": imp.label}
            conditions = (mat, rs.impactor(imp.V, fric), rs.specimen(), tol)
            res = done.get(k, (None, None))
            if res[0] is not None and _same(res[1], conditions):
                res = res[0]
            else:
                try:
                    res = simulate(*conditions[:3], tol=tol)
                except LabqcError as exc:
                    ov["error"] = str(exc)
                    out["overlays"].append(ov)
                    continue
            t, u, _, src = measured_history(imp)
            d = fric / rs.M
            ov["residual_t"], ov["residual_u"] = _decimate(t, u - simulated_position(res, t, d))
            ov["residual_source"] = src
            ov["sim_t"], ov["sim_u"], ov["sim_v"], ov["sim_a"] = _decimate(res.t, res.u, res.v,
                                                                           res.a)
            ov["meas_t"], ov["meas_u"], ov["meas_v"], ov["meas_a"] = _decimate(
                kin.t, kin.u, kin.v, kin.a)
            ov["solver"] = res.solver
            ov["sim"] = {"u_max": res.u_max, "t_u": res.t_u, "v_final": res.v_final,
                         "a_max": res.a_max, "t_contact": res.t_contact}
            out["overlays"].append(ov)
        out["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - one specimen's failure never aborts the lot
        out["reason"] = _reason(exc)
    finally:
        out["time_s"] = time.perf_counter() - t0
    return out


def _same(a, b) -> bool:
    """``a == b`` for condition tuples; anything not comparable counts as different."""
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


def _verified_simulations(idn, n: int) -> dict[int, tuple]:
    """``{impact index: (ImpactResult, conditions)}`` of the identification's verification."""
    ver = getattr(idn, "verification", None)
    sims = getattr(ver, "simulations", ()) if ver is not None else ()
    return dict(enumerate(sims)) if len(sims) == n else {}


def warm_up(identification: dict[str, Any] | None = None) -> float:
    """Load into this process what :func:`analyse_file` (and, with ``identification``,
    :func:`identify_specimen`) need: the modules, the numba kernels (from their disk cache)
    and the master-curve library, by sampling and analysing one synthetic impact (a damped
    Hertz contact: no solver needed for an analysis-only lot) and, for identification,
    simulating a nominal foam on the setup's specimen (no user data: a crash on a user's
    file stays in a worker).

    Forked worker processes inherit all of it. Never raises (a failed warm-up only means
    cold workers). ``identification``: ``{"setup": RigSetup fields, "library": path or
    None}``. Returns the time taken [s].
    """
    t0 = time.perf_counter()
    try:
        import h5py  # noqa: F401  (a cold worker's first trace file pays h5py's import)

        rig = reference_rig()
        V, x_s = rig.impactor.V, rig.sensor.surface_position
        contact = hertz_contact(165e3, rig.R, rig.M, V, rig.friction_force, damping=1.0)
        tr, _ = synthetic_trace(contact, V, rig.friction_force / rig.M, surface=x_s, seed=0)
        analyse_impact(tr, RigParams(M=rig.M, R=rig.R, surface_position=x_s))
        if identification is not None:
            load_library(identification.get("library"))
            rs = RigSetup(**identification["setup"])
            simulate(SRKV(E_inf=165e3, gamma=0.97, tau=0.76), rs.impactor(V, rs.friction_force),
                     rs.specimen(), tol=1e-3)
    except Exception:  # noqa: BLE001, S110 - warming is an optimisation, never an error
        pass
    return time.perf_counter() - t0


def _forks() -> bool:
    """Do new local worker processes start by fork (and so inherit this process' state)?"""
    return forks()


# --------------------------------------------------------------------------- execution


#: How long a Dask run waits for the scheduler to have a worker [s].
WORKER_WAIT_S = 5.0
#: How long the check that every worker reads the lot's files may take [s].
PATH_CHECK_S = 20.0


def unreadable_paths(paths: list[str]) -> list[str]:
    """The paths of ``paths`` this process cannot open for reading (run on every Dask worker
    before a lot is analysed there)."""
    bad = []
    for p in paths:
        try:
            with open(p, "rb") as f:
                f.read(1)
        except OSError:
            bad.append(p)
    return bad


def check_workers_see(client, paths: list[str], scheduler: str = "") -> None:
    """Raise unless every worker of the Dask ``client`` can read every file of ``paths``
    (absolute paths: a worker runs in its own working folder).

    Raises
    ------
    LabqcError
        ``workers must share the lot folder: worker tcp://... cannot read /abs/path`` (the
        first worker and file; how many more), or a worker that does not answer.
    """
    relative = [p for p in paths if not os.path.isabs(p)]
    if relative:
        raise LabqcError(f"paths sent to Dask workers must be absolute, got {relative[0]!r}")
    try:
        answers = client.run(unreadable_paths, list(paths), on_error="return")
    except Exception as exc:  # noqa: BLE001 - a cluster that cannot run the check
        raise LabqcError(f"the Dask workers of {scheduler or 'the scheduler'} could not check "
                         f"the lot's files: {_reason(exc)}") from None
    problems = []
    for worker, bad in sorted(answers.items()):
        if isinstance(bad, BaseException):
            problems.append(f"worker {worker} failed to check the files ({_reason(bad)})")
        elif bad:
            more = f" (and {len(bad) - 1} more file(s))" if len(bad) > 1 else ""
            problems.append(f"worker {worker} cannot read {bad[0]}{more}")
    if problems:
        extra = f"; {len(problems) - 1} more worker(s) too" if len(problems) > 1 else ""
        raise LabqcError(f"workers must share the lot folder: {problems[0]}{extra} (mount the "
                         "folder at the same path on every worker machine: docs/distributed.md)")


class _Runner(TaskRunner):
    """The QC's runner: :class:`labqc.runner.TaskRunner`, plus for Dask: waits (up to
    :data:`WORKER_WAIT_S`) for a worker, records the scheduler's address and its workers
    (``cluster``), and checks that every worker reads the trace files before they are
    analysed there (:func:`check_workers_see`)."""

    cluster: dict[str, Any] | None = None

    def __enter__(self):
        super().__enter__()
        if self.client is not None:
            try:
                self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except (TimeoutError, OSError):
                self.__exit__(None, None, None)
                raise LabqcError(f"the Dask scheduler {self.scheduler} has no worker (none "
                                 f"connected within {WORKER_WAIT_S:g} s): start one with "
                                 f"'dask worker {self.scheduler}'") from None
            self._note_cluster()
        return self

    def _note_cluster(self) -> None:
        info = self.client.scheduler_info(n_workers=-1)
        workers = sorted((info.get("workers") or {}).keys())
        self.n_workers = len(workers)
        self.cluster = {"scheduler": info.get("address") or str(self.scheduler),
                        "scheduler_given": str(self.scheduler), "n_workers": len(workers),
                        "workers": workers,
                        "threads": int(sum(w.get("nthreads", 0) for w in
                                           (info.get("workers") or {}).values()))}

    def map(self, fn, calls, *args, **kwargs):
        if self.client is not None and fn is analyse_file and calls:
            check_workers_see(self.client, [c[0] for c in calls], str(self.scheduler))
            self._note_cluster()  # the workers that were there when the lot ran
        return super().map(fn, calls, *args, **kwargs)


def run_tasks(workers: int | None = None, scheduler: str | None = None,
              warm: Callable[[], Any] | None = None) -> _Runner:
    """A context manager whose ``map(fn, calls)`` runs the calls (:mod:`labqc.runner`).

    ``warm``: called once in this process before a local process pool is first forked
    (e.g. ``functools.partial(warm_up, ...)``), so that the workers start warm (not when
    :data:`WARM_START_WORKERS` is off).
    """
    return _Runner(workers, scheduler, warm if WARM_START_WORKERS else None)
