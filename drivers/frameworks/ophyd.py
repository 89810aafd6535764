"""ophyd devices for Bluesky (``pip install 'labqc[bluesky]'``): the laser position as a
triggered read, and one impact shot as a flyer.

* :class:`LaserPosition`: ``stage`` opens the rig's sensor (its driver from
  ``drivers.registry``), sets its rate and starts the value output; each ``trigger`` averages
  the next ``n_average`` valid measurements. ``read()`` gives ``<name>_sled_position`` (the
  calibrated sled position [m], the rig file's mounting calibration applied to the sensor
  reading), ``<name>_spread`` (their standard deviation [m]) and ``<name>_n_valid``;
  ``describe()`` carries ``units`` and ``precision`` (decimal places of metres that the
  sensor's count step resolves). Use it in any plan: ``RE(count([laser], num=3))``.
* :class:`ImpactShot`: ``kickoff`` starts :func:`labqc.acquisition.acquire` (arm, pre-trigger,
  FIRE, record, SAFE, the trace file) in a thread and is done when the recording runs;
  ``complete`` is done when the trace file is finished (an error fails the status with the
  acquisition's message); ``collect`` yields one event per sample (``position`` [m],
  ``time`` since FIRE [s], ``valid``) read back from the trace file, whose path is the
  configuration signal ``<name>_trace``. Use it with ``RE(fly([shot]))``.

Units are SI, as in the trace file. Both devices are in-process (no EPICS): the serial port
is opened by the Python process that runs the RunEngine.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from ophyd import Component as Cpt
from ophyd import Device, DeviceStatus, Kind, Signal
from ophyd.signal import SignalRO

from drivers.errors import DriverError
from labqc.acquisition import AcquisitionSettings, acquire, sensor_driver
from labqc.acquisition.ports import sim_port_for_rig
from labqc.io import read_record_h5
from labqc.rig import Rig, load_rig, reference_rig

__all__ = ["LaserPosition", "ImpactShot", "Quantity", "count_step_precision",
           "step_precision"]


class Quantity(SignalRO):
    """A read-only number with ``units`` (and ``precision``, decimal places) in its
    ``describe()``; the device that owns it sets its value."""

    def __init__(self, *args, units: str, precision: int | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.units = units
        self.precision = precision

    def describe(self):
        desc = super().describe()
        desc[self.name]["units"] = self.units
        if self.precision is not None:
            desc[self.name]["precision"] = int(self.precision)
        return desc

    def _update(self, value: Any, timestamp: float) -> None:
        Signal.put(self, value, timestamp=timestamp, force=True)


def step_precision(step: float) -> int:
    """Decimal places that resolve ``step``: ``ceil(-log10(step))`` (7 for 0.78 µm in m).

    Raises
    ------
    DriverError
        ``step`` is not a positive finite number.
    """
    if not (math.isfinite(step) and step > 0):
        raise DriverError(f"a resolution step must be a positive finite number; got {step!r}")
    return max(0, math.ceil(-math.log10(step)))


def count_step_precision(sensor: Any) -> int:
    """:func:`step_precision` of one raw count of ``sensor`` in m: the change of
    ``sensor.counts_to_m`` over one count at mid-range (7 for an ILD1420-50:
    1.02 · 50 mm / 65520 = 0.78 µm)."""
    mid = 32760
    return step_precision(abs(float(np.diff(sensor.counts_to_m(np.array([mid, mid + 1])))[0])))


def _data_precision(x: np.ndarray) -> int | None:
    """:func:`step_precision` of the smallest difference between distinct values of ``x``
    (one count step for quantised readings); None for fewer than two distinct values."""
    u = np.unique(x[np.isfinite(x)])
    d = np.diff(u)
    return step_precision(float(d.min())) if d.size else None


def _rig(rig: Rig | str | Path | None) -> Rig:
    if rig is None:
        return reference_rig()
    return rig if isinstance(rig, Rig) else load_rig(rig)


def _run(status: DeviceStatus, work) -> DeviceStatus:
    """Run ``work()`` in a thread; finish ``status`` with its outcome."""

    def target():
        try:
            work()
        except BaseException as exc:  # noqa: BLE001 - to the RunEngine through the status
            status.set_exception(exc)
        else:
            status.set_finished()

    threading.Thread(target=target, daemon=True).start()
    return status


class LaserPosition(Device):
    """The rig's laser sensor as a triggered, averaged position reading.

    Parameters
    ----------
    port : str
        Sensor port: a device path or a pyserial URL; ``sim://...`` simulates ``rig``.
    rig : labqc.rig.Rig or path, optional
        The rig file (sensor model -> driver, rate, mounting calibration); the reference rig
        when not given.
    rate_hz : float, optional
        Measuring rate [Hz]; the rig file's ``sample_rate_Hz`` when not given.
    n_average : int
        Valid measurements averaged per trigger (>= 1).
    timeout : float
        Seconds a trigger waits for them.
    name : str
        ophyd name (prefix of the data keys).
    """

    sled_position = Cpt(Quantity, units="m", kind=Kind.hinted)  # "position" is ophyd's
    spread = Cpt(Quantity, units="m", kind=Kind.normal)
    n_valid = Cpt(SignalRO, value=0, kind=Kind.normal)
    rate = Cpt(Quantity, units="Hz", kind=Kind.config)
    measuring_range = Cpt(Quantity, units="m", kind=Kind.config)
    model = Cpt(SignalRO, value="", kind=Kind.config)
    serial = Cpt(SignalRO, value="", kind=Kind.config)

    def __init__(self, port: str, *, rig: Rig | str | Path | None = None,
                 rate_hz: float | None = None, n_average: int = 10, timeout: float = 2.0,
                 name: str = "laser", **kwargs):
        if not (isinstance(n_average, int) and n_average >= 1):
            raise DriverError(f"n_average must be an integer >= 1; got {n_average!r}")
        if not (timeout > 0):
            raise DriverError(f"timeout must be > 0 s; got {timeout!r}")
        super().__init__(name=name, **kwargs)
        self.rig = _rig(rig)
        self.port_url = sim_port_for_rig(port, self.rig.source or None)
        self.rate_hz = float(rate_hz if rate_hz is not None else self.rig.sensor.sample_rate)
        self.n_average = n_average
        self.timeout = float(timeout)
        self.sensor = None

    def stage(self):
        """Open the sensor, identify it, set the rate, start the value output."""
        sensor = sensor_driver(self.rig).open(self.port_url,
                                              baudrate=AcquisitionSettings().laser_baudrate)
        try:
            info = sensor.identify()
            sensor.configure(rate_hz=self.rate_hz, outputs=("COUNTER",))
            sensor.start_stream("software")
        except BaseException:
            sensor.close()
            raise
        self.sensor = sensor
        now = time.time()
        self.sled_position.precision = self.spread.precision = count_step_precision(sensor)
        self.rate._update(self.rate_hz, now)
        self.measuring_range._update(float(sensor.measuring_range or math.nan), now)
        Signal.put(self.model, info.model, timestamp=now, force=True)
        Signal.put(self.serial, info.serial, timestamp=now, force=True)
        return super().stage()

    def unstage(self):
        """Stop the value output and close the port."""
        sensor, self.sensor = self.sensor, None
        if sensor is not None:
            try:
                sensor.stop_stream()
            finally:
                sensor.close()
        return super().unstage()

    def trigger(self) -> DeviceStatus:
        """Average the next ``n_average`` valid measurements (done when they are in)."""
        if self.sensor is None:
            raise DriverError(f"{self.name}: stage the device before triggering it "
                              f"(bluesky plans do)")
        return _run(DeviceStatus(self), self._measure)

    def _measure(self) -> None:
        sensor = self.sensor
        sensor.discard_pending()
        readings: list[np.ndarray] = []
        n = 0
        deadline = time.monotonic() + self.timeout
        while n < self.n_average:
            if time.monotonic() > deadline:
                raise DriverError(f"{self.name}: {n} of {self.n_average} valid measurements "
                                  f"in {self.timeout:g} s from {self.port_url}")
            got = sensor.read_samples(timeout=0.05)
            ok = ~np.asarray(sensor.is_error(got.counts), bool)
            if ok.any():
                readings.append(sensor.counts_to_m(got.counts[ok]))
                n += int(ok.sum())
        x = self.rig.sensor.to_position(np.concatenate(readings)[: self.n_average])
        now = time.time()
        self.sled_position._update(float(np.mean(x)), now)
        self.spread._update(float(np.std(x)), now)
        Signal.put(self.n_valid, int(x.size), timestamp=now, force=True)


class ImpactShot(Device):
    """One impact shot (launcher and sensor) as a Bluesky flyer.

    Parameters
    ----------
    port : str
        Sensor port (``sim://...`` simulates ``rig``); the launcher's port is derived for
        ``sim://``/``replay://`` ports, else give ``launcher``.
    rig : labqc.rig.Rig or path, optional
        The rig file; the reference rig when not given.
    out_dir : path
        Folder for the trace files (``<name>-<n>.h5``, numbered on).
    launcher : str
        Launcher port, ``"auto"`` for ``sim://``/``replay://``.
    settings : labqc.acquisition.AcquisitionSettings, optional
    specimen_id, lot_id, operator : str
        Stored in the trace file.
    name : str
        ophyd name (prefix of the data keys).
    """

    trace = Cpt(SignalRO, value="", kind=Kind.config)

    def __init__(self, port: str, *, out_dir: str | Path, rig: Rig | str | Path | None = None,
                 launcher: str = "auto", settings: AcquisitionSettings | None = None,
                 specimen_id: str = "", lot_id: str = "", operator: str = "",
                 name: str = "shot", **kwargs):
        super().__init__(name=name, **kwargs)
        self.rig = _rig(rig)
        self.port_url = port
        self.out_dir = Path(out_dir)
        self.launcher = launcher
        self.settings = settings
        self.context = {"specimen_id": specimen_id, "lot_id": lot_id, "operator": operator}
        self.result = None
        self._record = None
        self._shots = 0
        self._complete: DeviceStatus | None = None
        self._t_fire: float | None = None

    def _path(self) -> Path:
        self._shots += 1
        return self.out_dir / f"{self.name}-{self._shots}.h5"

    def kickoff(self) -> DeviceStatus:
        """Start the shot; done when the recording runs (failed if it cannot start)."""
        if self._complete is not None and not self._complete.done:
            raise DriverError(f"{self.name}: a shot is running; wait for complete()")
        started, finished = DeviceStatus(self), DeviceStatus(self)
        self._complete, self._t_fire, self.result, self._record = finished, None, None, None
        path = self._path()
        self.out_dir.mkdir(parents=True, exist_ok=True)

        def progress(info: dict[str, Any]) -> None:
            if info.get("phase") == "recording" and self._t_fire is None:
                self._t_fire = time.time() - float(info.get("t", 0.0))
                started.set_finished()

        def work():
            try:
                self.result = acquire(self.port_url, self.rig, path, launcher=self.launcher,
                                      settings=self.settings, progress=progress,
                                      figure=False, **self.context)
            except BaseException as exc:
                if not started.done:
                    started.set_exception(exc)
                raise
            if not started.done:  # a shot too short to report progress
                started.set_finished()
            Signal.put(self.trace, str(path), timestamp=time.time(), force=True)

        _run(finished, work)
        return started

    def complete(self) -> DeviceStatus:
        """Done when the trace file is finished."""
        if self._complete is None:
            raise DriverError(f"{self.name}: kickoff() first")
        return self._complete

    def _finished_record(self):
        if self.result is None:
            raise DriverError(f"{self.name}: no finished shot to collect (kickoff, complete)")
        if self._record is None:
            self._record = read_record_h5(self.result.path)
        return self._record

    def describe_collect(self) -> dict[str, dict[str, dict[str, Any]]]:
        """One stream, ``<name>``: position [m] (precision: the trace's count step), time
        since FIRE [s], valid."""
        src = f"labqc:{self.port_url}"
        position = {"source": src, "dtype": "number", "shape": [], "units": "m"}
        if self.result is not None:
            p = _data_precision(self._finished_record().position)
            if p is not None:
                position["precision"] = p
        return {self.name: {
            f"{self.name}_position": position,
            f"{self.name}_time": {"source": src, "dtype": "number", "shape": [], "units": "s"},
            f"{self.name}_valid": {"source": src, "dtype": "boolean", "shape": []},
        }}

    def collect(self):
        """One event per sample of the finished trace file (time stamps: FIRE + time)."""
        rec = self._finished_record()
        t0 = self._t_fire if self._t_fire is not None else time.time()
        keys = (f"{self.name}_position", f"{self.name}_time", f"{self.name}_valid")
        for x, t, ok in zip(rec.position.tolist(), rec.time.tolist(), rec.valid.tolist(),
                            strict=True):
            ts = t0 + t
            yield {"time": ts, "data": dict(zip(keys, (x, t, bool(ok)), strict=True)),
                   "timestamps": dict.fromkeys(keys, ts)}
