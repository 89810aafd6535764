"""One shot from arguments to result: :func:`acquire`.

:func:`acquire` drives the rig file's sensor through its driver (``drivers.registry`` picks
it by ``[sensor] model``; acquisition uses only the ``drivers.sensor.Sensor`` protocol) and
the sled launcher (real ports, ``sim://`` or ``replay://``), writes the trace incrementally to
HDF5 (see ``docs/trace-format.md``), checks the sensor's measurement counter for lost samples,
and saves a quick-look figure beside the file. Steps and stop rules: ``docs/acquisition.md``.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import uuid
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from labqc.acquisition.check import check_at_rest
from labqc.acquisition.ports import launcher_url_for, sim_port_for_rig
from labqc.acquisition.quicklook import quicklook
from labqc.acquisition.result import AcquisitionResult
from labqc.acquisition.settings import (
    PENDING_SIGNALS,
    AcquisitionError,
    AcquisitionSettings,
    interruption_reason,
    raise_pending_interrupt,
)
from labqc.acquisition.shot import Interrupted, Shot
from labqc.errors import LabqcError
from labqc.rig import Rig, load_rig
from drivers.errors import DriverError
from drivers.registry import driver_for
from labqc.io.h5 import TraceWriteError, read_record_h5

__all__ = ["acquire", "sensor_driver"]


def sensor_driver(rig: Rig) -> type:
    """The driver class for the rig's sensor model (``drivers.registry``).

    Raises
    ------
    AcquisitionError
        No driver serves the model.
    """

    try:
        return driver_for(rig.sensor.model)
    except DriverError as exc:
        raise AcquisitionError(f"the rig file {rig.source or '(rig)'}: {exc}") from None


@contextlib.contextmanager
def terminate_as_interrupt():
    """While inside: SIGINT, SIGTERM and SIGHUP are deferred to the recording loop's next
    safe point (:func:`raise_pending_interrupt`), where they raise a KeyboardInterrupt, so a
    terminated or interrupted shot is finished the same way (file kept, marked incomplete,
    launcher made SAFE). Raising from the handler itself could land inside a finaliser or a
    weakref callback, where Python only prints the exception and goes on. Handlers set by
    the application are left alone; the previous ones are restored on leaving, and a signal
    still pending then is raised."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _defer(signum, _frame):
        PENDING_SIGNALS.append(signum)

    old = {}
    for name, default in (("SIGINT", signal.default_int_handler), ("SIGTERM", signal.SIG_DFL),
                          ("SIGHUP", signal.SIG_DFL)):
        num = getattr(signal, name, None)
        if num is not None and signal.getsignal(num) in (default, signal.SIG_DFL, None):
            old[num] = signal.signal(num, _defer)
    PENDING_SIGNALS.clear()
    try:
        yield
    finally:
        for num, handler in old.items():
            signal.signal(num, handler)
    raise_pending_interrupt()


def acquire(port: str, rig: Rig | str | Path, out: str | Path, *,
            launcher: str | None = "auto", specimen_id: str = "", lot_id: str = "",
            operator: str = "", settings: AcquisitionSettings | None = None,
            progress: Callable[[dict[str, Any]], None] | None = None, figure: bool = True,
            extra_attrs: dict[str, Any] | None = None) -> AcquisitionResult:
    """Record one shot.

    Parameters
    ----------
    port : str
        Laser sensor port: a device path, ``sim://...`` or ``replay://FILE.h5...``.
    rig : labqc.rig.Rig or path
        The rig description (its sensor model picks the driver; model and measuring range
        are checked against what the sensor reports).
    out : path
        Trace file to write (``.h5``); the quick-look figure goes beside it (``.png``).
    launcher : str or None
        Launcher port; ``"auto"`` derives it for ``sim://``/``replay://`` ports.
    specimen_id, lot_id, operator : str
        Context stored in the file.
    settings : AcquisitionSettings
    progress : callable, optional
        Called with a dict (``phase``, ``t``, ``n``, ``lost``, ``invalid``, ``x``) as data
        arrive.
    figure : bool
        Save the quick-look figure.
    extra_attrs : dict, optional
        More root attributes for the file (replay provenance).

    Raises
    ------
    AcquisitionError
        No driver for the rig's sensor, sensor check failed (nothing fired, no file kept),
        or the line died / went silent during the shot (the partial file is kept, marked
        incomplete).
    """
    settings = settings or AcquisitionSettings()
    if not isinstance(rig, Rig):
        rig = load_rig(rig)
    out = Path(out)
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise LabqcError(f"output file {out} must end in .h5 or .hdf5")
    port = sim_port_for_rig(port, rig.source or None)  # sim:// simulates this rig file
    if launcher == "auto":
        launcher = launcher_url_for(port)
        if launcher is None:
            raise LabqcError(f"give the launcher's port for {port!r} (--launcher PORT)")
    driver = sensor_driver(rig)
    shot = Shot(driver.open(port, baudrate=settings.laser_baudrate), rig, settings, port,
                 progress or (lambda _info: None))
    attrs = {"specimen_id": specimen_id, "lot_id": lot_id, "operator": operator,
             # this shot's identity: copies of its file, however edited, keep it (QC finds
             # them duplicates); a replay is a new acquisition with replay_of_sha256
             "acquisition_id": uuid.uuid4().hex, "port": port,
             "launcher_port": launcher or "", "settings": asdict(settings),
             **(extra_attrs or {})}
    try:
        with terminate_as_interrupt():
            info, outputs, ln_idn = shot.connect(launcher)
            shot.open_file(out, attrs, info, outputs, ln_idn)
            pre = shot.pretrigger()
            end_reason = shot.record(pre, check_at_rest(pre, settings,
                                                        shot.sensor.error_codes))
    except (Interrupted, TraceWriteError) as exc:
        if shot.writer is None:  # the file could not be set up: nothing fired, none kept
            shot.close(safe=True)
            out.unlink(missing_ok=True)
            raise AcquisitionError(f"{exc}; nothing was fired") from None
        write_failed = isinstance(exc, TraceWriteError)
        n, problem = shot.interrupted(f"write failed: {shot.writer.failed}" if write_failed
                                      else str(exc), safe=write_failed)
        kept = ("marked incomplete" if not problem else
                "its status could not be written, so it reads as unfinished")
        what = str(exc) if write_failed else f"recording stopped ({exc})"
        raise AcquisitionError(f"{what}; the partial trace ({n} samples) is kept in {out}, "
                               f"{kept}") from None
    except AcquisitionError:
        shot.abandon(out)
        raise
    except BaseException as exc:
        shot.abort(interruption_reason(exc) if isinstance(exc, KeyboardInterrupt)
                   else f"error: {exc}")
        raise
    shot.close()
    return _result(out, rig, shot, end_reason, info, figure)


def _result(out: Path, rig, shot, end_reason: str, info, figure: bool) -> AcquisitionResult:
    """Read the finished file back, add the quick look, sum up."""

    rec = read_record_h5(out)
    contact = shot.contact  # found on the samples before the file was finished
    fig_path = quicklook(rec, out.with_suffix(".png"), contact=contact) if figure else None
    return AcquisitionResult(
        path=out, status="complete", end_reason=end_reason, n_samples=int(rec.time.size),
        n_lost=shot.conv.kept_lost(),
        n_invalid=int(rec.time.size - np.count_nonzero(rec.valid)),
        sample_rate=shot.rate, fire_index=shot.n_pre, contact=contact, quicklook=fig_path,
        resyncs=int(rec.attrs.get("resyncs", 0)),
        discarded_bytes=int(rec.attrs.get("discarded_bytes", 0)), sensor=dict(info.fields))
