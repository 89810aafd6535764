"""The sequencing of one shot: check, arm, pre-trigger, fire, record, stop, finish.

:class:`Shot` holds the sensor (a ``drivers.sensor.Sensor``), the launcher, the trace file
and the converter, and does each step; :func:`labqc.acquisition.acquire` calls the steps in
order and decides what a failure leaves behind.
"""

from __future__ import annotations

import datetime as dt
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from labqc.acquisition.append import append_block
from labqc.acquisition.check import check_identity
from labqc.acquisition.convert import Converter, cat_blocks, slice_block
from labqc.acquisition.quicklook import detect_contact
from labqc.acquisition.settings import (
    AcquisitionError,
    AcquisitionSettings,
    raise_pending_interrupt,
)
from labqc.acquisition.stop import StopRule
from drivers.errors import DriverError
from drivers.launcher import Launcher
from labqc.io.h5 import TraceWriteError, TraceWriter

__all__ = ["Shot", "Interrupted"]


class Interrupted(Exception):
    """The line died or went silent after FIRE (internal: becomes AcquisitionError)."""


class Shot:
    """The devices, the file and the converter of one shot, step by step."""

    def __init__(self, sensor, rig, settings: AcquisitionSettings, port: str, notify):
        self.sensor, self.rig, self.settings, self.port = sensor, rig, settings, port
        self.notify = notify
        self.rate = rig.sensor.sample_rate
        self.ln = None
        self.writer = None
        self.conv: Converter | None = None
        self.n_pre = 0
        self.contact: dict[str, Any] | None = None

    # ---------------------------------------------------------------- before FIRE
    def connect(self, launcher: str | None):
        """Identify and check the sensor, configure it, open and arm the launcher."""

        try:
            info = self.sensor.identify()
            check_identity(self.rig, info, self.port)
            outputs = self.sensor.configure(rate_hz=self.rate, outputs=self.settings.outputs)
            if launcher:
                self.ln = Launcher.open(launcher, baudrate=self.settings.launcher_baudrate)
            ln_idn = self.ln.identify() if self.ln else {}
            if self.ln:
                self.ln.arm()
        except DriverError as exc:
            raise AcquisitionError(f"rig not ready: {exc}") from None
        return info, outputs, ln_idn

    def open_file(self, out: Path, attrs: dict[str, Any], info, outputs: list[str],
                  ln_idn: dict[str, str]) -> None:
        """Create the trace file with what is known before the first sample."""

        extra = set(outputs[1:])
        self.conv = Converter(self.sensor, self.rig, "COUNTER" in extra)
        raw = ("distance",) + tuple(name for name in ("counter", "timestamp")
                                    if name.upper() in extra)
        rig, s = self.rig, self.sensor
        groups = {
            "sensor": {"getinfo": info.text, "model": info.model, "serial": info.serial,
                       "measuring_range_m": s.measuring_range, "measrate_Hz": self.rate,
                       "outputs": list(outputs), "baudrate": self.settings.laser_baudrate,
                       "driver": type(s).__module__, "scaling": s.scaling},
            "calibration": {"rig_toml": rig.text, "sha256": rig.sha256, "source": rig.source,
                            "rig": rig.as_dict(), "formula": "x = sign*scale*d + offset"},
            "launcher": {"idn": ln_idn},
        }
        sim = self._sim_truth()
        if sim:  # known before FIRE; its FIRE time is written in place at the end
            groups["simulation"] = {k: math.nan if v is None else v for k, v in sim.items()}
        # every attribute finish() sets exists from the start: the file is never reopened
        final = {"resyncs": 0, "discarded_bytes": 0, "bytes_read": 0, "quicklook_contact": {}}
        self.writer = TraceWriter(out, sample_rate=self.rate, raw=raw, attrs=attrs,
                                  groups=groups, final=final)

    def _read(self, stalled: Callable[[], Exception]):
        """Samples as they come; raises ``stalled()`` after ``stall_timeout_s`` [s] of
        silence."""
        last_data = time.monotonic()
        while True:
            raise_pending_interrupt()  # a deferred Ctrl-C / SIGTERM stops the shot here
            s = self.sensor.read_samples(timeout=0.05)
            if s.n:
                last_data = time.monotonic()
                yield s
            elif time.monotonic() - last_data > self.settings.stall_timeout_s:
                raise stalled()

    def pretrigger(self) -> dict[str, np.ndarray]:
        """Stream and keep the last ``pretrigger_s`` of samples (a ring buffer)."""
        self.n_pre = n_pre = max(1, int(round(self.settings.pretrigger_s * self.rate)))
        self.sensor.start_stream(self.settings.stream_mode)
        ring: list[dict[str, np.ndarray]] = []
        n_ring = 0
        for s in self._read(lambda: AcquisitionError(
                f"the sensor on {self.port} sends no data (waited "
                f"{self.settings.stall_timeout_s:g} s before FIRE)")):
            blk = self.conv.process(s)
            ring.append(blk)
            n_ring += blk["seq"].size
            while ring and n_ring - ring[0]["seq"].size >= n_pre:
                n_ring -= ring.pop(0)["seq"].size
            self.notify({"phase": "pretrigger", "n": n_ring, "of": n_pre})
            if n_ring >= n_pre:
                break
        pre = cat_blocks(ring)
        return slice_block(pre, slice(pre["seq"].size - n_pre, None))

    # ---------------------------------------------------------------- FIRE and after
    def record(self, pre: dict[str, np.ndarray], x_rest: float) -> str:
        """Fire, write the pre-trigger buffer (its end is t = 0), record until the stop
        rule says so, stop the devices, finish the file as complete; the end reason."""
        seq0 = int(pre["seq"][-1]) + 1  # t = 0: the measurement after the pre-trigger buffer
        wall_fire = time.time()
        try:
            t_us = self.ln.fire() if self.ln else None
        except DriverError as exc:
            raise AcquisitionError(f"the launcher did not fire: {exc}") from None
        self._append(pre, seq0)
        events = [{"t": 0.0, "name": "fire", "detail": f"launcher T_US={t_us}",
                   "wall_utc": _iso(wall_fire)}]
        rule = StopRule(x_rest, self.settings)
        n_post, stats = self._record_until_stop(seq0, rule)
        if rule.rebound_seen:
            events.append({"t": rule.t_rebound, "name": "rebound",
                           "detail": f"sled {self.settings.settle_distance_m * 1e3:g} mm back"})
        events.append({"t": self.writer.t_last if n_post else 0.0, "name": "stop",
                       "detail": rule.reason})
        events += self._stop_devices()
        sim = self._sim_truth()
        t, x, valid = self.writer.data()
        self.contact = detect_contact(t, x, valid, self.rig.sensor.surface_position)
        self.writer.finish("complete", rule.reason, attrs={
            "events": events, "n_lost": self.conv.kept_lost(), "fire_index": self.n_pre,
            **stats, "bytes_read": self.sensor.bytes_read,
            "quicklook_contact": self.contact},  # the operator's look, on record
            groups={"simulation": sim} if sim else None)
        return rule.reason

    def _append(self, blk: dict[str, np.ndarray], seq0: int) -> None:
        append_block(self.writer, blk, seq0, self.rate, self.conv, self.sensor.error_codes)

    def _record_until_stop(self, seq0: int, rule: StopRule) -> tuple[int, dict[str, int]]:
        """Convert, cut and write chunks until the stop rule cuts one; the number of samples
        written and the decoder's statistics (``resyncs``, ``discarded_bytes``)."""
        stall = self.settings.stall_timeout_s
        n_post = n_resyncs = n_discarded = 0
        chunks = self._read(lambda: Interrupted(f"the sensor went silent for {stall:g} s"))
        while True:
            try:
                s = next(chunks)
            except DriverError as exc:
                raise Interrupted(f"disconnect: {exc}") from None
            blk = self.conv.process(s)
            n_resyncs += s.resyncs
            n_discarded += s.discarded_bytes
            if s.resyncs or s.discarded_bytes:
                self.conv.faults.append((int(blk["seq"][0]) if blk["seq"].size else None,
                                         "resync", f"{s.discarded_bytes} garbage byte(s) "
                                         f"skipped, {s.resyncs} resync(s)"))
            t = (blk["seq"] - seq0) / self.rate
            cut = rule.cut(t, blk["position"], blk["valid"], blk["back"], self.rate)
            if cut is not None:
                blk = slice_block(blk, slice(0, cut))
            self._append(blk, seq0)
            n_post += blk["seq"].size
            if blk["seq"].size:
                self.notify({"phase": "recording", "t": float(t[blk["seq"].size - 1]),
                             "n": self.writer.n, "lost": self.conv.kept_lost(),
                             "invalid": self.writer.n_invalid,
                             "x": float(blk["position"][-1])})
            if cut is not None:
                return n_post, {"resyncs": n_resyncs, "discarded_bytes": n_discarded}

    def _stop_devices(self) -> list[dict[str, Any]]:
        """Stop the stream, make the launcher SAFE; its events. Failures are logged."""
        try:
            self.sensor.stop_stream()
        except DriverError as exc:
            self.writer.fault(None, "stop", f"stopping the stream failed: {exc}")
        if not self.ln:
            return []
        try:
            self.ln.safe()
            return [{"t": None, "name": "launcher", "detail": e} for e in self.ln.events]
        except DriverError as exc:
            self.writer.fault(None, "launcher", f"SAFE failed: {exc}")
            return []

    def _sim_truth(self) -> dict[str, Any] | None:
        truth = getattr(self.sensor.port, "sim_truth", None)
        return dict(truth) if truth else None

    # ---------------------------------------------------------------- endings
    def interrupted(self, reason: str, *, safe: bool = False) -> tuple[int, str]:
        """The line died (or the file could not take more) after FIRE: keep the partial file
        as incomplete, close the ports (the launcher made SAFE first when ``safe``); its
        samples and "" -- or why its status could not be written."""
        n = self.writer.n
        sim = self._sim_truth()
        if safe:
            try:
                self.sensor.stop_stream()
            except Exception:  # noqa: BLE001 - the first error is the one to report
                pass
        problem = ""
        try:
            self.writer.finish("incomplete", reason, attrs={"n_lost": self.conv.kept_lost(),
                                                            "fire_index": self.n_pre},
                               groups={"simulation": sim} if sim else None)
        except TraceWriteError as exc:
            problem = str(exc)
        self.close(safe=safe)
        return n, problem

    def abandon(self, out: Path) -> None:
        """Nothing was shot: no file is better than a useless one."""
        if self.writer is not None and not self.writer.finished:
            try:
                self.writer.finish("incomplete", "sensor check failed, not fired")
            except TraceWriteError:
                pass  # the file goes anyway
            try:
                out.unlink()
            except OSError:
                pass
        self.close(safe=True)

    def abort(self, reason: str) -> None:
        """An unexpected error or Ctrl-C: keep what was written, marked incomplete."""
        if self.writer is not None and not self.writer.finished:
            try:
                self.writer.finish("incomplete", reason)
            except TraceWriteError:
                pass  # its samples are kept; it reads as unfinished; the first error counts
        self.close(safe=True)

    def close(self, safe: bool = False) -> None:
        """Close the ports (launcher made SAFE first when ``safe``, errors ignored)."""
        if self.ln is not None:
            if safe:
                try:
                    self.ln.safe()
                except Exception:  # noqa: BLE001 - the first error is the one to report
                    pass
            self.ln.close()
        self.sensor.close()


def _iso(ts: float) -> str:
    return dt.datetime.fromtimestamp(ts, dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
