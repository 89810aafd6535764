"""The simulated rig: one sled, one laser sensor, one launcher, one clock.

``sim://laser?...`` and ``sim://launcher?...`` ports with the same query share one
:class:`SimRig` (FIRE on the launcher starts the shot the laser sees). URL options (all
optional; SI units):
=================  ===========================================================================
``calib``          rig calibration file (default ``calibration/rig-reference.toml``): M, R,
                   friction, impactor profile, nominal velocity, sensor model, measuring
                   range, sign/offset/scale, surface position, and the specimen (thickness,
                   radius, nu, base) -- the simulated rig simulates what the rig file says
                   (its ``[sensor] model`` picks the twin: ``ILD2300-*`` an ILD2300, else an
                   ILD1420)
``v``              impact velocity [m/s] (the rig file's nominal ``V_m_s``)
``foam``           material model for ``labqc.materials.material`` (``SRKV``); any other
                   unknown numeric option is a material parameter (``E_inf=165e3&gamma=0.97``)
``contact``        ``auto`` (solver, else Hertz) | ``solver`` | ``hertz``
``thickness``      specimen thickness [m] (``inf``: half-space); default: the rig file's
``radius``         specimen lateral radius [m]; default: the rig file's (inf for a half-space)
``base``           ``bonded`` | ``frictionless``; default: the rig file's
``profile``        impactor profile ``sphere`` | ``paraboloid``; default: the rig file's
``tol``            solver tolerance (1e-4)
``rate``           initial measuring rate [Hz] (the calibration's sample rate)
``baud``           line speed [Bd] (921600); blocks beyond it are dropped and flagged
``noise``          sensor noise, standard deviation [m] (2e-6)
``realtime``       1: bytes appear at the real pace (default); 0: as fast as they are read
``seed``           random seed (0)
``rest``           sled rest position [m] (surface − 0.028)
``stroke``         air-push length [m] (0.005); ``latency`` valve delay [s] (0.015)
``dropout``        fraction of measurements replaced by an error value (on average), in
                   bursts of ``dropout_len`` (3) samples; ``error_code`` which value
                   (262076 no peak)
``garbage``        chance per block that 1..8 random bytes follow it
``lose``           chance per block that it is lost on the line (counter gap)
``disconnect``     the line dies this many seconds after FIRE
``strict``         1 (default): MEASRATE accepts only the sensor's rates (ILD1420: 0.25 0.5
                   1 2 4 kHz; ILD2300: 1.5 2.5 5 10 20 30 49 kHz, and 691.2/921.6 kBd);
                   0: any rate in (0, 100] kHz, for experiments
``interlock``      ``open`` simulates an open safety guard (ARM refused)
``id``             share key (default: the query itself)
=================  ===========================================================================
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from typing import Any
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from drivers.optoncdt.codec import m_to_counts
from drivers.sim.ild2300 import ILD2300Emulator
from drivers.sim.launcher import LauncherEmulator
from drivers.sim.physics import CONTACT_FUNCTIONS, RigPhysics, Trajectory
from drivers.sim.sensor import Faults, MeasurementSource, SensorEmulator
from labqc.calibration import load_rig, reference_rig_path

__all__ = ["SimConfig", "SimRig", "attach", "detach", "parse_sim_url", "ILD1420_RATES_HZ"]

ILD1420_RATES_HZ = (250.0, 500.0, 1000.0, 2000.0, 4000.0)

_FLOAT_OPTS = {
    "v": (0.01, 5.0), "tol": (1e-8, 1e-1), "rate": (1.0, 100_000.0), "noise": (0.0, 1e-3),
    "rest": (-10.0, 10.0), "stroke": (1e-4, 0.1), "latency": (0.0, 1.0),
    "dropout": (0.0, 1.0), "garbage": (0.0, 1.0), "lose": (0.0, 1.0),
    "disconnect": (0.0, 3600.0), "thickness": (1e-3, math.inf), "radius": (1e-3, math.inf),
}
_INT_OPTS = {"baud": (9600, 12_000_000), "seed": (0, 2**32 - 1), "realtime": (0, 1),
             "dropout_len": (1, 10_000), "error_code": (262075, 262082), "strict": (0, 1)}
_STR_OPTS = {"calib", "foam", "contact", "interlock", "id", "model", "serial", "base", "profile"}
_DEFAULT_FOAMS = {
    "SRKV": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76},
    "ELASTIC": {"E": 165e3},
}


def _err(msg: str) -> ValueError:
    return ValueError(f"sim:// option error: {msg}")


@dataclass(frozen=True)
class SimConfig:
    """Parsed and validated ``sim://`` options (see the module docstring)."""

    options: dict[str, Any] = field(default_factory=dict)
    foam_params: dict[str, float] = field(default_factory=dict)

    def get(self, key, default=None):
        return self.options.get(key, default)

    @classmethod
    def from_query(cls, query: str) -> SimConfig:
        opts: dict[str, Any] = {}
        foam: dict[str, float] = {}
        for key, value in parse_qsl(query, keep_blank_values=True):
            if key in _FLOAT_OPTS:
                lo, hi = _FLOAT_OPTS[key]
                try:
                    x = float(value)
                except ValueError:
                    raise _err(f"{key}={value!r} is not a number") from None
                if not (lo <= x <= hi):
                    raise _err(f"{key}={value!r} outside the allowed range [{lo:g}, {hi:g}]")
                opts[key] = x
            elif key in _INT_OPTS:
                lo, hi = _INT_OPTS[key]
                try:
                    x = int(value)
                except ValueError:
                    raise _err(f"{key}={value!r} is not an integer") from None
                if not (lo <= x <= hi):
                    raise _err(f"{key}={value!r} outside the allowed range [{lo}, {hi}]")
                opts[key] = x
            elif key in _STR_OPTS:
                opts[key] = value
            else:
                try:
                    foam[key] = float(value)
                except ValueError:
                    raise _err(f"unknown option {key!r} (material parameters must be "
                               f"numbers; options: {', '.join(sorted(_all_opts()))})") from None
        if "contact" in opts and opts["contact"] not in CONTACT_FUNCTIONS:
            raise _err(f"contact={opts['contact']!r}; allowed: {' | '.join(CONTACT_FUNCTIONS)}")
        if "interlock" in opts and opts["interlock"] not in ("open", "closed"):
            raise _err(f"interlock={opts['interlock']!r}; allowed: open | closed")
        for key, allowed in (("base", ("bonded", "frictionless")),
                             ("profile", ("sphere", "paraboloid"))):
            if key in opts and opts[key] not in allowed:
                raise _err(f"{key}={opts[key]!r}; allowed: {' | '.join(allowed)}")
        return cls(opts, foam)


def _all_opts():
    return set(_FLOAT_OPTS) | set(_INT_OPTS) | _STR_OPTS


def parse_sim_url(url: str) -> tuple[str, str]:
    """``sim://laser?q`` -> (``"laser"``, ``"q"``); an empty host means the laser."""
    parts = urlsplit(url)
    if parts.scheme.lower() != "sim":
        raise _err(f"expected a sim:// URL, got {url!r}")
    device = (parts.netloc or parts.path.strip("/") or "laser").lower()
    if device not in ("laser", "launcher"):
        raise _err(f"device {device!r} in {url!r}; allowed: sim://laser or sim://launcher")
    return device, parts.query


class _RigSource(MeasurementSource):
    """Measurements of the simulated sled."""

    def __init__(self, rig: SimRig, rate: float, realtime: bool):
        self.rig = rig
        self.realtime = realtime
        self.skips_when_idle = True
        self._rate = float(rate)
        self.k_base, self.t_base = 0, 0.0
        self.t_power_on = time.monotonic()

    @property
    def rate(self) -> float:
        return self._rate

    def now(self) -> float:
        """Sensor time [s] since power-on."""
        if self.realtime:
            return time.monotonic() - self.t_power_on
        return float(self.time_of(np.array([self.rig.sensor.k]))[0])

    def time_of(self, k) -> np.ndarray:
        return self.t_base + (np.asarray(k, dtype=np.float64) - self.k_base) / self._rate

    def k_due(self) -> int | None:
        if not self.realtime:
            return None
        return self.k_base + int(math.floor((self.now() - self.t_base) * self._rate)) + 1

    def set_rate(self, hz: float, k_now: int) -> str | None:
        self.t_base = float(self.time_of(np.array([k_now]))[0])
        self.k_base = k_now
        self._rate = float(hz)
        return None

    def dead_at(self) -> int | None:
        d = self.rig.config.get("disconnect")
        if d is None or self.rig.t_fire is None:
            return None
        return self.k_base + int(math.ceil((self.rig.t_fire + d - self.t_base) * self._rate))

    def values(self, k0: int, k1: int) -> dict[str, np.ndarray]:
        rig = self.rig
        t = self.time_of(np.arange(k0, k1))
        if rig.t_fire is None:
            x = np.full(t.shape, rig.trajectory.x_rest)
        else:
            x = rig.trajectory.position(t - rig.t_fire)
        s = rig.sensor_cal
        d = (x - s.offset) / (s.sign * s.scale)
        if rig.noise > 0:
            d = d + rig.rng.normal(0.0, rig.noise, size=d.shape)
        counts = m_to_counts(d, s.measuring_range)
        # beyond the sensor's last count: "peak after the measuring range"
        dist = np.where(counts < 0, 262077, np.where(counts > rig.sensor.raw_max, 262078,
                                                     counts))
        p = rig.config.get("dropout", 0.0)
        if p > 0:
            L = rig.config.get("dropout_len", 3)
            # bursts of L samples starting with probability q cover a fraction p of them
            q = 1.0 - (1.0 - p) ** (1.0 / L)
            starts = rig.rng.random(dist.size) < q
            # a burst that starts near the end of one block goes on in the next: keep the
            # last L-1 starts, so the statistics do not depend on how the host reads
            prev = getattr(self, "_burst_tail", np.zeros(0, bool))
            allst = np.concatenate((prev, starts)).astype(np.int8)
            hit = np.convolve(allst, np.ones(L, np.int8))[prev.size: prev.size + dist.size] > 0
            self._burst_tail = allst[-(L - 1):].astype(bool) if L > 1 else np.zeros(0, bool)
            dist = np.where(hit, rig.config.get("error_code", 262076), dist)
        return {"dist": dist.astype(np.int64)}


class SimRig:
    """The shared state behind one set of ``sim://`` ports."""

    def __init__(self, config: SimConfig):
        self.config = config
        cal = load_rig(config.get("calib") or reference_rig_path())
        self.calibration = cal
        self.sensor_cal = cal.sensor
        self.rng = np.random.default_rng(config.get("seed", 0))
        self.noise = config.get("noise", 2e-6)
        foam = (config.get("foam") or "SRKV").upper()
        params = dict(_DEFAULT_FOAMS.get(foam, {})) if not config.foam_params else {}
        params.update(config.foam_params)
        surface = cal.sensor.surface_position
        if surface is None:  # no calibrated surface: put it 60 % into the measuring range
            surface = float(cal.sensor.to_position(0.6 * cal.sensor.measuring_range))
        # the specimen and impactor are the rig file's; URL options override them
        spec = cal.specimen.with_changes(thickness=config.get("thickness"),
                                         radius=config.get("radius"), base=config.get("base"))
        if spec.nu:
            params.setdefault("nu", spec.nu)  # the foam's Poisson ratio is the specimen's
        imp = cal.impactor
        self.physics = RigPhysics(
            M=imp.M, R=imp.R, friction=imp.friction, V=config.get("v", imp.V),
            foam=foam, foam_params=tuple(sorted(params.items())),
            thickness=spec.thickness, radius=spec.radius, base=spec.base,
            shape=config.get("profile", imp.shape), tol=config.get("tol", 1e-4),
        )
        contact_fn = CONTACT_FUNCTIONS[config.get("contact", "auto")]
        self.contact = contact_fn(self.physics)
        self.trajectory = Trajectory(
            self.contact, V=self.physics.V, M=cal.M, friction=cal.friction_force,
            x_rest=config.get("rest", surface - 0.028), x_surface=surface,
            stroke=config.get("stroke", 0.005), latency=config.get("latency", 0.015),
        )
        self.t_fire: float | None = None
        rate = config.get("rate", cal.sensor.sample_rate)
        self.source = _RigSource(self, rate, realtime=bool(config.get("realtime", 1)))
        mr_mm = cal.sensor.measuring_range * 1e3
        info = {
            "Name": config.get("model") or cal.sensor.model,
            "Serial": config.get("serial") or "SIM00001",
            "Option": "000",
            "Article": "0000000",
            "Cable head": "Wire",
            "Measuring range": f"{mr_mm:.2f}mm",
            "Version": "sim.001",
            "Hardware-rev": "00",
            "Boot-version": "000.000",
        }
        common = dict(baudrate=config.get("baud", 921600), rng=self.rng,
                      faults=Faults(garbage=config.get("garbage", 0.0),
                                    lose=config.get("lose", 0.0)))
        if fnmatchcase(cal.sensor.model.upper(), "ILD2300-*"):
            self.sensor = ILD2300Emulator(self.source, info, strict=config.get("strict", 1),
                                          **common)
        else:
            self.sensor = SensorEmulator(
                self.source, info, **common,
                known_rates_hz=ILD1420_RATES_HZ if config.get("strict", 1) else None)
        self.launcher = LauncherEmulator(
            self._fire, self.source.now,
            interlock_closed=config.get("interlock", "closed") != "open",
        )
        self.open_ports: set[str] = set()

    def _fire(self) -> str | None:
        if self.t_fire is not None:
            return "SLED NOT READY"
        self.t_fire = self.source.now()
        return None

    def truth(self) -> dict[str, Any]:
        """What the shot should show (times since FIRE) plus the simulation settings."""
        out = self.trajectory.truth()
        out["foam"] = self.physics.foam
        out["foam_params"] = dict(self.physics.foam_params)
        out["t_fire_sensor_s"] = self.t_fire
        out["M"], out["R"], out["friction"] = self.physics.M, self.physics.R, self.physics.friction
        out.update(self.physics.ground_truth())
        out["rig_file"] = self.calibration.source
        out["rig_sha256"] = self.calibration.sha256
        return out

    def device(self, name: str):
        return self.sensor if name == "laser" else self.launcher


_LOCK = threading.Lock()
_RIGS: dict[str, SimRig] = {}


def attach(url: str) -> tuple[SimRig, str]:
    """The rig for ``url`` (created on first use) and the device name; one port per device."""
    device, query = parse_sim_url(url)
    cfg = SimConfig.from_query(query)
    key = cfg.get("id") or "&".join(sorted(f"{k}={v}" for k, v in parse_qsl(query)))
    with _LOCK:
        rig = _RIGS.get(key)
        if rig is None:
            rig = SimRig(cfg)
            rig.key = key
            _RIGS[key] = rig
        if device in rig.open_ports:
            raise _err(f"sim://{device} with these options is already open (one port per device)")
        rig.open_ports.add(device)
    return rig, device


def detach(rig: SimRig, device: str) -> None:
    with _LOCK:
        rig.open_ports.discard(device)
        if not rig.open_ports and _RIGS.get(rig.key) is rig:
            del _RIGS[rig.key]
