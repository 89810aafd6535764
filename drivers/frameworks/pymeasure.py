"""PyMeasure ``Instrument`` classes for the ILD1420 and ILD2300 sensors and the sled launcher
(``pip install 'labqc[pymeasure]'``).

Each class *is* the labqc driver (every command, setting and streaming method of
:class:`drivers.optoncdt.ild1420.ILD1420`, :class:`drivers.optoncdt.ild2300.ILD2300`,
:class:`drivers.launcher.Launcher`) and a
PyMeasure :class:`~pymeasure.instruments.Instrument` (``name``, ``adapter``, ``shutdown``,
``id``, context manager), so it can be used in PyMeasure procedures and tested with
``pymeasure.test.expected_protocol``::

    from pymeasure.test import expected_protocol
    with expected_protocol(LauncherInstrument, [(b"ARM\\n", b"OK ARMED\\n")]) as ln:
        ln.arm()

The exchanges are bytes as they go over the line, terminators and the ILD1420's ``->``
prompt included: the drivers send and parse whole lines themselves (replies come
interleaved with binary values), so the adapter adds no termination. The drivers reach the
adapter through :class:`drivers.frameworks.adapters.AdapterPort` (``write_bytes`` and
``read_bytes`` only).

The ``adapter`` argument: a PyMeasure adapter (``SerialAdapter`` for hardware,
``ProtocolAdapter`` in tests), an open pyserial port, or a device path / pyserial URL
(``"/dev/ttyUSB0"``, ``"sim://laser?v=0.3"``), which is opened as a ``SerialAdapter`` at the
device's line settings (unlike PyMeasure's default for strings, VISA: the drivers need
pyserial's ``in_waiting`` to read replies as soon as they arrive).
"""

from __future__ import annotations

from typing import Any

import serial
from pymeasure.adapters import Adapter, SerialAdapter
from pymeasure.instruments import Instrument

from drivers.errors import DriverError
from drivers.frameworks.adapters import as_port
from drivers.launcher import Launcher
from drivers.optoncdt.ild1420 import _DEFAULT_BAUD, ILD1420
from drivers.optoncdt.ild2300 import ILD2300, _baud_check

__all__ = ["ILD1420Instrument", "ILD2300Instrument", "LauncherInstrument", "serial_adapter"]


def serial_adapter(port: Any, *, baudrate: int) -> Any:
    """A PyMeasure adapter for ``port``: an adapter is returned as is, a pyserial port is
    wrapped in a ``SerialAdapter``, a device path or pyserial URL is opened at 8N1,
    ``baudrate`` [Bd], 20 ms read timeout (the drivers' own setting).

    Raises
    ------
    DriverError
        The port cannot be opened, or ``port`` is none of these.
    """
    if isinstance(port, Adapter):
        return port
    if isinstance(port, serial.SerialBase):
        return SerialAdapter(port)
    if isinstance(port, str):
        import drivers.sim  # noqa: F401  (registers sim:// and replay://)

        try:
            conn = serial.serial_for_url(port, baudrate=baudrate, bytesize=8, parity="N",
                                         stopbits=1, timeout=0.02, write_timeout=2.0)
        except (serial.SerialException, ValueError) as exc:
            raise DriverError(f"cannot open the port {port!r}: {exc}") from None
        return SerialAdapter(conn)
    raise DriverError(f"adapter must be a PyMeasure adapter, a pyserial port, or a device "
                      f"path / pyserial URL; got {type(port).__name__}")


class _OnAdapter:
    """What both instruments add to their driver: it opens a URL as a ``SerialAdapter``
    and sits on the PyMeasure ``Instrument`` (put before the driver and ``Instrument`` in
    the bases, so the driver's members win over ``Instrument``'s: ``Launcher.status``)."""

    _driver: type  # the labqc driver class

    def _attach(self, adapter: Any, name: str, baudrate: int, **driver_kwargs) -> None:
        Instrument.__init__(self, serial_adapter(adapter, baudrate=baudrate), name,
                            includeSCPI=False)
        # the shim here, not left to the driver: a driver that takes a port only works too
        self._driver.__init__(self, as_port(self.adapter), **driver_kwargs)

    @classmethod
    def open(cls, url: str, **kwargs):
        """Open a device path or pyserial URL (``baudrate=`` [Bd] as the constructor's)."""
        return cls(url, **kwargs)

    def close(self) -> None:
        self._driver.close(self)


class ILD1420Instrument(_OnAdapter, ILD1420, Instrument):
    """The ILD1420 driver as a PyMeasure instrument.

    Parameters
    ----------
    adapter : pymeasure Adapter, serial port or str
        See the module docstring; a string is opened at ``baudrate``.
    name : str
        PyMeasure's instrument name.
    baudrate : int
        Line speed [Bd] when ``adapter`` is a string (921600, the sensor's factory setting).
    reply_timeout : float
        Seconds to wait for the ``->`` prompt after a command.
    measuring_range : float, optional
        Measuring range [m]; read from ``GETINFO`` when not given.
    """

    _driver = ILD1420

    def __init__(self, adapter: Any, name: str = "optoNCDT ILD1420", *,
                 baudrate: int = _DEFAULT_BAUD, reply_timeout: float = 2.0,
                 measuring_range: float | None = None):
        self._attach(adapter, name, baudrate, reply_timeout=reply_timeout,
                     measuring_range=measuring_range)

    @property
    def id(self) -> str:
        """``"<Name>,<Serial>"`` from ``GETINFO``."""
        info = self.get_info()
        return f"{info['Name']},{info.get('Serial', '')}"


class ILD2300Instrument(ILD1420Instrument, ILD2300):
    """The ILD2300 driver as a PyMeasure instrument (the ILD2300's members win over the
    ILD1420's: it is the driver's subclass).

    Parameters as :class:`ILD1420Instrument`; ``baudrate`` [Bd] one of the driver's
    ``BAUD_RATES`` (921600 by default). Under ``expected_protocol`` give the line speed the
    driver sizes its blocks by: ``connection_attributes={"baudrate": 921600}``.
    """

    _driver = ILD2300

    def __init__(self, adapter: Any, name: str = "optoNCDT ILD2300", *,
                 baudrate: int = _DEFAULT_BAUD, **kwargs):
        if isinstance(adapter, str):
            _baud_check(baudrate)  # the driver's rule, before the port is opened
        super().__init__(adapter, name, baudrate=baudrate, **kwargs)


class LauncherInstrument(_OnAdapter, Launcher, Instrument):
    """The sled launcher driver as a PyMeasure instrument; :meth:`shutdown` makes it SAFE.

    ``adapter``, ``name``, ``reply_timeout``: as :class:`ILD1420Instrument`; ``baudrate``
    [Bd] defaults to 115200 (the firmware contract's).
    """

    _driver = Launcher

    def __init__(self, adapter: Any, name: str = "sled launcher", *, baudrate: int = 115200,
                 reply_timeout: float = 2.0):
        self._attach(adapter, name, baudrate, reply_timeout=reply_timeout)

    @property
    def id(self) -> str:
        """The ``*IDN?`` payload: ``maker,model,serial,firmware``."""
        return ",".join(self.identify().values())

    def shutdown(self) -> None:
        """``SAFE`` (disarm and vent), then PyMeasure's shutdown bookkeeping."""
        self.safe()
        Instrument.shutdown(self)

    def __exit__(self, *exc) -> None:
        try:
            self.shutdown()
        finally:
            self.close()
