"""Replay of a recorded trace file through emulated sensor and launcher ports.

``replay://PATH.h5?speed=max`` is a sensor that answers the commands of the acquisition path
with the recorded GETINFO, streams the recorded pre-trigger samples, waits for FIRE on
``replay://PATH.h5?speed=max&device=launcher``, then streams the rest, byte-exact (recorded
distance counts, counters and timestamps). ``speed=1`` paces samples at the recorded rate
(``speed=2`` twice as fast, ...). A recording that ended with a disconnect ends the same way.
The replay sensor powers up with its output off, so no recorded sample is streamed before the
acquisition asks for it.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from drivers.sim.launcher import LauncherEmulator
from drivers.sim.sensor import MeasurementSource, SensorEmulator
from labqc.io.h5 import read_record_h5

__all__ = ["ReplayRig", "attach", "detach", "parse_replay_url"]


def parse_replay_url(url: str) -> tuple[str, str, float]:
    """``replay://PATH?speed=S&device=D`` -> (path, device, speed; inf for ``max``)."""
    parts = urlsplit(url)
    if parts.scheme.lower() != "replay":
        raise ValueError(f"expected a replay:// URL, got {url!r}")
    path = (parts.netloc + parts.path) or ""
    if not path:
        raise ValueError("replay:// needs a trace file: replay://PATH.h5 or replay:///abs/PATH.h5")
    device, speed = "laser", math.inf
    for key, value in parse_qsl(parts.query):
        if key == "device":
            if value not in ("laser", "launcher"):
                raise ValueError(f"replay device {value!r}; allowed: laser | launcher")
            device = value
        elif key == "speed":
            if value == "max":
                speed = math.inf
            else:
                try:
                    speed = float(value)
                except ValueError:
                    raise ValueError(f"replay speed {value!r}; allowed: max or a number > 0")\
                        from None
                if not (speed > 0 and math.isfinite(speed)):
                    raise ValueError(f"replay speed {value!r}; allowed: max or a number > 0")
        else:
            raise ValueError(f"unknown replay option {key!r}; allowed: speed, device")
    return path, device, speed


class _ReplaySource(MeasurementSource):
    def __init__(self, rig: ReplayRig, speed: float):
        self.rig = rig
        self.speed = speed
        self.realtime = math.isfinite(speed)
        self.skips_when_idle = False
        self._wall0: float | None = None

    @property
    def rate(self) -> float:
        return self.rig.rate

    def set_rate(self, hz: float, k_now: int) -> str | None:
        if not math.isclose(hz, self.rig.rate, rel_tol=1e-9):
            return f"E211 replay of a trace recorded at {self.rig.rate / 1000:g} kHz"
        return None

    def time_of(self, k) -> np.ndarray:
        k = np.clip(np.asarray(k, dtype=np.int64), 0, max(self.rig.n - 1, 0))
        return self.rig.time[k] if self.rig.n else np.zeros(np.shape(k))

    def k_limit(self) -> int | None:
        return self.rig.n if self.rig.fired else self.rig.fire_index

    def k_due(self) -> int | None:
        if not self.realtime:
            return None
        r = self.rig
        now = time.monotonic()
        if not r.fired:
            if self._wall0 is None:
                self._wall0 = now
            elapsed = (now - self._wall0) * self.speed
            t = r.time[: r.fire_index] - (r.time[0] if r.n else 0.0)
            return int(np.searchsorted(t, elapsed, side="right"))
        elapsed = (now - r.wall_fire) * self.speed
        t = r.time[r.fire_index:] - (r.time[r.fire_index] if r.fire_index < r.n else 0.0)
        return r.fire_index + int(np.searchsorted(t, elapsed, side="right"))

    def values(self, k0: int, k1: int) -> dict[str, np.ndarray]:
        r = self.rig
        out = {"dist": r.raw["distance"][k0:k1].astype(np.int64)}
        if "counter" in r.raw:
            out["counter"] = r.raw["counter"][k0:k1].astype(np.int64)
        if "timestamp" in r.raw:
            out["timestamp"] = r.raw["timestamp"][k0:k1].astype(np.int64)
        return out

    def dead_at(self) -> int | None:
        return self.rig.n if (self.rig.fired and self.rig.ended_by_disconnect) else None


class ReplayRig:
    """The recorded shot behind one pair of ``replay://`` ports."""

    def __init__(self, path: str, speed: float):
        rec = read_record_h5(path)
        if "distance" not in rec.raw:
            raise ValueError(f"{path} holds no raw sensor data (/raw/distance); only acquired "
                             f"traces can be replayed")
        self.record = rec
        self.n = int(rec.time.size)
        self.time = rec.time
        self.raw = rec.raw
        self.rate = float(rec.groups.get("sensor", {}).get("measrate_Hz")
                          or rec.attrs.get("sample_rate_Hz"))
        self.fire_index = int(rec.attrs.get("fire_index", 0))
        if not 0 <= self.fire_index <= self.n:
            raise ValueError(f"{path}: fire_index {self.fire_index} outside 0..{self.n}")
        reason = str(rec.attrs.get("end_reason", ""))
        self.ended_by_disconnect = rec.attrs.get("status") != "complete" and reason.startswith(
            "disconnect")
        self.fired = False
        self.wall_fire = 0.0
        info: dict[str, str] = {}
        for line in str(rec.groups.get("sensor", {}).get("getinfo", "")).splitlines():
            key, sep, value = line.partition(":")
            if sep:
                info[key.strip()] = value.strip()
        self.source = _ReplaySource(self, speed)
        self.sensor = SensorEmulator(self.source, info, reply_delay=0.002)
        self.sensor.output = "NONE"
        self.launcher = LauncherEmulator(self._fire, self._clock, serial="REPLAY")
        self.open_ports: set[str] = set()
        self._t0 = time.monotonic()

    def _clock(self) -> float:
        return time.monotonic() - self._t0

    def _fire(self) -> str | None:
        if self.fired:
            return "SLED NOT READY"
        self.fired = True
        self.wall_fire = time.monotonic()
        return None

    def truth(self) -> dict[str, Any] | None:
        return self.record.groups.get("simulation") or None

    def device(self, name: str):
        return self.sensor if name == "laser" else self.launcher


_LOCK = threading.Lock()
_RIGS: dict[str, ReplayRig] = {}


def attach(url: str) -> tuple[ReplayRig, str]:
    path, device, speed = parse_replay_url(url)
    key = f"{path}|{speed}"
    with _LOCK:
        rig = _RIGS.get(key)
        if rig is None:
            try:
                rig = ReplayRig(path, speed)
            except Exception as exc:  # LabqcError (missing file...) is a ValueError too
                raise ValueError(f"cannot replay {path}: {exc}") from None
            rig.key = key
            _RIGS[key] = rig
        if device in rig.open_ports:
            raise ValueError(f"replay {device} of {path} is already open")
        rig.open_ports.add(device)
    return rig, device


def detach(rig: ReplayRig, device: str) -> None:
    with _LOCK:
        rig.open_ports.discard(device)
        if not rig.open_ports and _RIGS.get(rig.key) is rig:
            del _RIGS[rig.key]
