"""The ``Sensor`` protocol: what acquisition asks of a displacement sensor's driver.

A driver is one class per sensor family (``drivers/<maker>/<model>.py``) that provides the
members of :class:`Sensor`; :mod:`drivers.registry` says which class serves which model name.
Acquisition (``labqc.acquisition``) talks to the protocol only: it never knows a sensor's
byte format, scaling, error values, counter width or rates.

Units: rates in Hz, distances in m, raw values in the sensor's own counts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = ["Sensor", "Samples", "SensorInfo", "missing_members", "STREAM_MODES"]

#: How a stream can be started: ``software`` (the output starts on a software trigger, so
#: nothing stale comes first) or ``continuous`` (free-running output).
STREAM_MODES = ("software", "continuous")


@dataclass(frozen=True)
class Samples:
    """Decoded measurements, one entry per measurement.

    Attributes
    ----------
    counts : uint32 array
        Raw distance values in the sensor's counts (error values included).
    counter : uint32 array or None
        The sensor's measurement counter (wraps at the driver's ``counter_modulus``), when
        it is output.
    timestamp : uint32 array or None
        Sensor timestamp in ticks of 10 µs, when it is output.
    extra : dict
        Any other additional outputs by name.
    discarded_bytes : int
        Garbage bytes skipped while decoding these samples.
    resyncs : int
        Places where the decoder had to resynchronise.
    """

    counts: np.ndarray
    counter: np.ndarray | None = None
    timestamp: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    discarded_bytes: int = 0
    resyncs: int = 0

    @property
    def n(self) -> int:
        return int(self.counts.size)


@dataclass(frozen=True)
class SensorInfo:
    """What a sensor says about itself.

    Attributes
    ----------
    model : str
        Model name as the sensor reports it (compared with the rig file's ``sensor.model``).
    serial : str
        Serial number ("" when not reported).
    measuring_range : float or None
        Measuring range [m] ("None" when the sensor does not report it).
    text : str
        The identification reply as sent, kept in the trace file (``/sensor getinfo``).
    fields : dict of str
        The reply's fields by name.
    """

    model: str
    serial: str
    measuring_range: float | None
    text: str
    fields: dict[str, str] = field(default_factory=dict)


@runtime_checkable
class Sensor(Protocol):
    """A displacement sensor on a port, as acquisition uses it.

    Class-level facts (one declaration per driver):

    * ``counter_modulus``: the measurement counter counts modulo this (1 << 18 for an 18-bit
      counter); acquisition unwraps it to find lost samples.
    * ``error_codes``: raw values sent in place of a distance, value -> meaning.
    * ``allowed_rates_hz``: the measuring rates the maker documents (the device is the judge;
      :meth:`configure` reports a refusal with this list).
    * ``scaling``: the counts -> reading formula as text, stored in the trace file.

    State after :meth:`identify`: ``measuring_range`` [m]; ``bytes_read`` counts the bytes
    read from ``port`` (the transport, which a simulated port may annotate with its truth).
    """

    counter_modulus: ClassVar[int]
    error_codes: ClassVar[Mapping[int, str]]
    allowed_rates_hz: ClassVar[tuple[float, ...]]
    scaling: ClassVar[str]
    measuring_range: float | None
    bytes_read: int
    port: Any

    @classmethod
    def open(cls, url: str, *, baudrate: int) -> Sensor:
        """Open a device path or a pyserial URL and wrap it (raises ``DriverError``)."""

    def close(self) -> None:
        """Close the port; never raises."""

    def identify(self) -> SensorInfo:
        """Quiet the line and read the sensor's identification (sets ``measuring_range``)."""

    def configure(self, *, rate_hz: float, outputs: Sequence[str]) -> list[str]:
        """Set the measuring rate [Hz] and the additional outputs (e.g. ``COUNTER``,
        ``TIMESTAMP``); return the names of the values in each block, the distance first."""

    def start_stream(self, mode: str = "software") -> None:
        """Start the value output (``mode`` one of :data:`STREAM_MODES`)."""

    def read_samples(self, timeout: float = 0.05) -> Samples:
        """Measurements received so far, waiting up to ``timeout`` [s] if none (an empty
        :class:`Samples` on a quiet line)."""

    def stop_stream(self) -> None:
        """Stop the value output."""

    def counts_to_m(self, counts) -> np.ndarray:
        """Sensor reading [m] from raw counts (NaN where a value is an error value)."""

    def is_error(self, counts) -> np.ndarray:
        """True where a raw value is not a distance."""

    def out_of_range(self, counts) -> np.ndarray:
        """-1 where a raw value says "target before the measuring range" (reading too
        small), +1 "after the measuring range" (too large), 0 elsewhere (int8)."""


def missing_members(cls: type) -> list[str]:
    """Members of :class:`Sensor` that ``cls`` does not define (empty: it is a driver)."""
    names = set(Sensor.__annotations__) | {
        n for n, v in vars(Sensor).items()
        if not n.startswith("_") and (callable(v) or isinstance(v, classmethod))}
    instance_state = {"measuring_range", "bytes_read", "port"}  # set in __init__
    return sorted(n for n in names - instance_state if not hasattr(cls, n))
