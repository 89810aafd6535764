"""The serial-port calls the labqc drivers make, on top of a PyMeasure adapter.

The drivers (:class:`drivers.optoncdt.ild1420.ILD1420`, :class:`drivers.launcher.Launcher`)
talk to a pyserial-like ``port``: ``write(bytes)``, ``read(size)``, ``in_waiting``,
``close()`` and ``baudrate``. A PyMeasure adapter offers ``write_bytes(bytes)`` and
``read_bytes(count)`` instead. :class:`AdapterPort` is the thin shim between the two, and
:func:`as_port` puts it in place when a driver is handed an adapter, so ``Launcher(adapter)``
and ``ILD1420(adapter)`` work with any adapter, including ``pymeasure.test``'s
``ProtocolAdapter`` (which has no ``in_waiting``).

This module does not import PyMeasure: it recognises an adapter by its two methods.

How reads map:

* an adapter whose ``connection`` is a pyserial port (PyMeasure's ``SerialAdapter``):
  ``read(size)`` is ``read_bytes(size)`` (pyserial's rule: up to ``size`` bytes, waiting at
  most the port timeout) and ``in_waiting`` is the port's, so command replies are read as
  soon as they arrive (no waiting for the timeout);
* any other adapter (``ProtocolAdapter``): the shim cannot ask what is waiting, so a read
  with nothing held takes ``read_bytes(-1)`` (everything the adapter has: a reply, or the
  next device-initiated message of a protocol list), keeps it and hands it out;
  ``in_waiting`` counts what it holds.

A quiet line: a serial port's read returns short (empty) after its timeout, and the drivers
rely on that (the ILD1420 driver releases a prompt's last byte ``>`` only on a quiet line).
``ProtocolAdapter`` cannot time out; when it has nothing to give (its next exchange starts
with a write, or none is left) it raises ``AssertionError`` or ``ValueError`` without
changing its state. The shim turns exactly those two, from a ``ProtocolAdapter`` only, into
an empty read after :data:`QUIET_SLEEP_S` (so a driver waiting for a reply that never comes
times out as it would on a port). Writes to a ``ProtocolAdapter`` go through its ``write``,
which checks each command line as a whole message, so a wrong command fails at once.
"""

from __future__ import annotations

import time
from typing import Any

import serial

from drivers.errors import DriverError

__all__ = ["AdapterPort", "as_port", "is_adapter", "QUIET_SLEEP_S"]

#: Seconds an empty read from a ``ProtocolAdapter`` takes (a port would wait its timeout).
QUIET_SLEEP_S = 0.001


def is_adapter(obj: Any) -> bool:
    """True for a PyMeasure-style adapter (``write_bytes`` and ``read_bytes``, no pyserial
    ``in_waiting``)."""
    return (callable(getattr(obj, "write_bytes", None))
            and callable(getattr(obj, "read_bytes", None))
            and not hasattr(type(obj), "in_waiting"))


def as_port(port: Any) -> Any:
    """An :class:`AdapterPort` around ``port`` if it is a PyMeasure adapter, else ``port``
    itself (a pyserial port, a ``sim://`` port, a test double)."""
    if is_adapter(port) and not isinstance(port, AdapterPort):
        return AdapterPort(port)
    return port


def _serial_connection(adapter: Any) -> Any:
    """The adapter's pyserial port, or None (``ProtocolAdapter``'s connection is a mock)."""
    conn = getattr(adapter, "connection", None)
    return conn if isinstance(conn, serial.SerialBase) else None


def _is_protocol_adapter(adapter: Any) -> bool:
    """``pymeasure.adapters.ProtocolAdapter`` or a subclass (told by name: no import)."""
    return any(c.__name__ == "ProtocolAdapter" and c.__module__.startswith("pymeasure.")
               for c in type(adapter).__mro__)


class AdapterPort:
    """A pyserial-like port (``write``, ``read``, ``in_waiting``, ``close``, ``baudrate``)
    over a PyMeasure adapter.

    Parameters
    ----------
    adapter : pymeasure.adapters.Adapter
        Anything with ``write_bytes(bytes)`` and ``read_bytes(count)``; ``count = -1`` must
        return what the adapter has (PyMeasure's meaning).

    Attributes of the adapter's pyserial port that the shim does not define (``timeout``,
    ``sim_truth`` of a ``sim://`` port, ...) are read from that port.
    """

    def __init__(self, adapter: Any):
        if not is_adapter(adapter):
            raise DriverError(f"AdapterPort needs a PyMeasure adapter (read_bytes, "
                              f"write_bytes); got {type(adapter).__name__}")
        self.adapter = adapter
        self._serial = _serial_connection(adapter)
        self._quiet = (AssertionError, ValueError) if _is_protocol_adapter(adapter) else ()
        self._held = bytearray()
        self._baudrate: int | None = None

    def write(self, data: bytes) -> int:
        """Send ``data`` (one whole command line: the drivers never split one)."""
        data = bytes(data)
        if self._quiet:
            # ProtocolAdapter.write checks the whole message against the next exchange at
            # once (write_bytes would wait for more bytes, and a wrong command would only
            # show as a missing reply)
            self.adapter.write(data.decode("ascii"))
        else:
            self.adapter.write_bytes(data)
        return len(data)

    @property
    def in_waiting(self) -> int:
        """Bytes that a read returns at once."""
        n = len(self._held)
        if self._serial is not None:
            n += self._serial.in_waiting
        return n

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes (pyserial's rule on a serial adapter; what the adapter holds
        otherwise)."""
        if not self._held:
            if self._serial is not None:
                return bytes(self.adapter.read_bytes(size))
            try:
                self._held += self.adapter.read_bytes(-1)
            except self._quiet:  # ProtocolAdapter: nothing to read now (a quiet line)
                time.sleep(QUIET_SLEEP_S)
                return b""
        out = bytes(self._held[:size])
        del self._held[:size]
        return out

    @property
    def baudrate(self) -> int | None:
        """Line speed [Bd]: the serial port's; on other adapters the connection's integer
        ``baudrate`` (``expected_protocol(..., connection_attributes={"baudrate": 921600})``),
        else the last one set (None before)."""
        if self._serial is not None:
            return self._serial.baudrate
        conn_baud = getattr(getattr(self.adapter, "connection", None), "baudrate", None)
        return conn_baud if isinstance(conn_baud, int) else self._baudrate

    @baudrate.setter
    def baudrate(self, baud: int) -> None:
        if self._serial is not None:
            self._serial.baudrate = baud
            return
        self._baudrate = int(baud)
        conn = getattr(self.adapter, "connection", None)
        if conn is not None:
            conn.baudrate = int(baud)

    @property
    def is_open(self) -> bool:
        return bool(self._serial.is_open) if self._serial is not None else True

    def close(self) -> None:
        self.adapter.close()

    def __getattr__(self, name: str) -> Any:
        # only reached for names not defined here; never forward to a mock connection
        serial_port = self.__dict__.get("_serial")
        if serial_port is not None and not name.startswith("_"):
            return getattr(serial_port, name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")
