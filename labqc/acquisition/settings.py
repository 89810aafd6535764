"""How a shot is recorded (:class:`AcquisitionSettings`) and why it failed
(:class:`AcquisitionError`)."""

from __future__ import annotations

import math
import signal
from dataclasses import dataclass
from typing import Any

from drivers.sensor import STREAM_MODES
from labqc.errors import LabqcError

__all__ = ["AcquisitionSettings", "AcquisitionError", "Terminated", "interruption_reason",
           "PENDING_SIGNALS", "raise_pending_interrupt"]


class AcquisitionError(LabqcError):
    """The shot could not be recorded completely (the message says what was kept)."""


class Terminated(KeyboardInterrupt):
    """A termination signal (SIGTERM, SIGHUP) during a shot, raised like Ctrl-C's
    KeyboardInterrupt so the same clean-up runs; ``signum`` is the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)


def interruption_reason(exc: BaseException) -> str:
    """``"interrupted (SIGTERM)"`` for :class:`Terminated`, ``"interrupted (SIGINT)"`` for
    any other KeyboardInterrupt (Ctrl-C)."""
    import signal

    num = getattr(exc, "signum", signal.SIGINT)
    try:
        name = signal.Signals(num).name
    except ValueError:
        name = f"signal {num}"
    return f"interrupted ({name})"


@dataclass(frozen=True)
class AcquisitionSettings:
    """How a shot is recorded (times in s, distances in m).

    Attributes
    ----------
    pretrigger_s : float
        Length of the pre-trigger buffer kept from before FIRE.
    max_duration_s : float
        Recording stops this long after FIRE at the latest (sensor time), "timeout".
    post_rebound_s : float
        Recording goes on this long after the rebound was detected.
    settle_distance_m : float
        The rebound is detected when the sled is this far back from its furthest position
        (or leaves the measuring range backward) after having moved this far forward.
    stall_timeout_s : float
        Wall-clock silence of the sensor that ends the recording as incomplete.
    min_valid_fraction : float
        Sensor check: fraction of valid pre-trigger samples needed to fire.
    max_rest_motion_m : float
        Sensor check: largest peak-to-peak motion of the sled at rest before FIRE.
    stream_mode : {"software", "continuous"}
        Output started by a software trigger (nothing stale first) or free-running.
    outputs : tuple of str
        Additional sensor outputs; ``COUNTER`` is needed for the lost-sample check.
    laser_baudrate, launcher_baudrate : int
        Serial line speeds [Bd].
    """

    pretrigger_s: float = 0.2
    max_duration_s: float = 3.0
    post_rebound_s: float = 0.15
    settle_distance_m: float = 0.005
    stall_timeout_s: float = 2.0
    min_valid_fraction: float = 0.9
    max_rest_motion_m: float = 1e-3
    stream_mode: str = "software"
    outputs: tuple[str, ...] = ("COUNTER", "TIMESTAMP")
    laser_baudrate: int = 921600
    launcher_baudrate: int = 115200

    def __post_init__(self):
        for name, lo, hi in (("pretrigger_s", 0.0, 60.0), ("max_duration_s", 0.01, 3600.0),
                             ("post_rebound_s", 0.0, 60.0), ("settle_distance_m", 1e-5, 1.0),
                             ("stall_timeout_s", 0.05, 600.0), ("min_valid_fraction", 0.0, 1.0),
                             ("max_rest_motion_m", 0.0, 1.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise LabqcError(f"acquisition setting {name} = {v!r} outside [{lo:g}, {hi:g}]")
        if self.stream_mode not in STREAM_MODES:
            raise LabqcError(f"stream_mode must be 'software' or 'continuous'; "
                             f"got {self.stream_mode!r}")
        object.__setattr__(self, "outputs", tuple(o.upper() for o in self.outputs))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AcquisitionSettings:
        """Settings from a dict (as stored in a trace file's ``settings``); unknown keys are
        ignored."""
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if "outputs" in known:
            known["outputs"] = tuple(known["outputs"])
        return cls(**known)


#: Signals caught during a shot (:func:`labqc.acquisition.run.terminate_as_interrupt`),
#: raised at the recording loop's next safe point.
PENDING_SIGNALS: list[int] = []


def raise_pending_interrupt() -> None:
    """Raise a signal caught during the shot (Ctrl-C as KeyboardInterrupt, SIGTERM/SIGHUP as
    :class:`Terminated`) -- called by the recording loop between reads, where the file and
    the devices are in a consistent state."""
    if PENDING_SIGNALS:
        num = PENDING_SIGNALS[0]
        PENDING_SIGNALS.clear()
        raise KeyboardInterrupt() if num == signal.SIGINT else Terminated(num)
