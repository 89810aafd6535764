"""Driver for the sled launcher: a microcontroller that arms and fires the air valve.

The protocol (firmware contract in ``drivers/README.md``): ASCII lines ended by LF (CR
ignored), 115200 Bd 8N1. Each command gets exactly one reply line, ``OK [payload]`` or
``ERR <code> <TEXT>``; lines starting with ``!`` are asynchronous events (``! DISARMED
TIMEOUT``, ``! FAULT <code> <TEXT>``) that may arrive at any time and are collected in
:attr:`Launcher.events`.

Commands: ``*IDN?``, ``STATUS?``, ``ARM``, ``FIRE``, ``SAFE``, ``PULSE <ms>``, ``PULSE?``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from drivers.errors import DeviceCommandError, DeviceDisconnected, DriverError, ProtocolError
from drivers.frameworks.adapters import as_port

__all__ = ["Launcher", "LauncherStatus", "ERROR_TEXT"]

ERROR_TEXT = {
    "1": "unknown command",
    "2": "safety interlock open",
    "3": "not armed",
    "4": "supply pressure too low",
    "5": "cannot fire",
    "6": "bad value",
}


@dataclass(frozen=True)
class LauncherStatus:
    """Parsed ``STATUS?`` reply."""

    state: str
    pressure_kpa: float
    valve_open: bool
    interlock_closed: bool
    pulse_ms: int
    shots: int


class Launcher:
    """Sled launcher on a serial port (or ``sim://launcher``).

    Parameters
    ----------
    port : serial.Serial-like or PyMeasure adapter
        Open port with a short read timeout (``read``, ``write``, ``in_waiting``), or a
        PyMeasure adapter, used through :class:`drivers.frameworks.adapters.AdapterPort`.
    reply_timeout : float
        Seconds to wait for a reply line.
    """

    def __init__(self, port, *, reply_timeout: float = 2.0):
        self.port = as_port(port)
        self.reply_timeout = float(reply_timeout)
        self.events: list[str] = []
        self._buf = bytearray()

    @classmethod
    def open(cls, url: str, *, baudrate: int = 115200, **kwargs) -> Launcher:
        """Open ``url`` (a device path or a pyserial URL) at 8N1."""
        import serial

        import drivers.sim  # noqa: F401  (registers sim:// and replay://)

        try:
            port = serial.serial_for_url(url, baudrate=baudrate, timeout=0.02, write_timeout=2.0)
        except (serial.SerialException, ValueError) as exc:
            raise DriverError(f"cannot open the launcher port {url!r}: {exc}") from None
        return cls(port, **kwargs)

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _readline(self, deadline: float) -> str | None:
        while True:
            i = self._buf.find(b"\n")
            if i >= 0:
                line = bytes(self._buf[:i]).rstrip(b"\r").decode("ascii", errors="replace")
                del self._buf[: i + 1]
                return line.strip()
            if time.monotonic() > deadline:
                return None
            try:
                self._buf += self.port.read(max(1, self.port.in_waiting))
            except AssertionError:  # a protocol test's verdict, not a port fault
                raise
            except Exception as exc:
                raise DeviceDisconnected(f"launcher port stopped working: {exc}") from None

    def command(self, line: str, *, timeout: float | None = None) -> str:
        """Send a command; return the payload after ``OK`` (raises on ``ERR``)."""
        try:
            self.port.write(line.encode("ascii") + b"\n")
        except AssertionError:  # a protocol test's verdict, not a port fault
            raise
        except Exception as exc:
            raise DeviceDisconnected(f"launcher port stopped working: {exc}") from None
        deadline = time.monotonic() + (self.reply_timeout if timeout is None else timeout)
        while True:
            reply = self._readline(deadline)
            if reply is None:
                raise ProtocolError(f"the launcher did not answer {line!r} within "
                                    f"{self.reply_timeout:g} s; check the port and its power")
            if not reply:
                continue
            if reply.startswith("!"):
                self.events.append(reply[1:].strip())
                continue
            if reply == "OK" or reply.startswith("OK "):
                return reply[3:].strip()
            if reply.startswith("ERR"):
                parts = reply.split(maxsplit=2)
                code = parts[1] if len(parts) > 1 else "?"
                text = parts[2] if len(parts) > 2 else ERROR_TEXT.get(code, "")
                raise DeviceCommandError(f"the launcher refused {line!r}: ERR {code} {text}",
                                         command=line, code=code)
            raise ProtocolError(f"unexpected launcher reply to {line!r}: {reply!r}")

    def poll_events(self) -> list[str]:
        """Read pending event lines without sending anything."""
        deadline = time.monotonic()
        while (line := self._readline(deadline)) is not None:
            if line.startswith("!"):
                self.events.append(line[1:].strip())
        return list(self.events)

    def identify(self) -> dict[str, str]:
        """``*IDN?`` -> maker, model, serial, firmware."""
        payload = self.command("*IDN?")
        parts = [p.strip() for p in payload.split(",")]
        if len(parts) != 4:
            raise ProtocolError(f"*IDN? reply must have 4 comma-separated fields: {payload!r}")
        return dict(zip(("maker", "model", "serial", "firmware"), parts, strict=True))

    def status(self) -> LauncherStatus:
        """``STATUS?``."""
        payload = self.command("STATUS?")
        kv = dict(tok.split("=", 1) for tok in payload.split() if "=" in tok)
        try:
            return LauncherStatus(
                state=kv["STATE"],
                pressure_kpa=float(kv["PRESSURE_KPA"]),
                valve_open=kv["VALVE"] == "OPEN",
                interlock_closed=kv["INTERLOCK"] == "CLOSED",
                pulse_ms=int(kv["PULSE_MS"]),
                shots=int(kv["SHOTS"]),
            )
        except (KeyError, ValueError):
            raise ProtocolError(f"malformed STATUS? reply: {payload!r}") from None

    def arm(self) -> None:
        """``ARM``: enable the valve (refused when the interlock is open)."""
        self.command("ARM")

    def fire(self) -> int:
        """``FIRE``: open the valve; returns the launcher's clock at opening [µs]."""
        payload = self.command("FIRE")
        for tok in payload.split():
            if tok.startswith("T_US="):
                return int(tok[5:])
        raise ProtocolError(f"FIRE reply has no T_US=: {payload!r}")

    def safe(self) -> None:
        """``SAFE``: disarm and vent."""
        self.command("SAFE")

    @property
    def pulse_ms(self) -> int:
        """Valve opening time [ms], 1..500."""
        payload = self.command("PULSE?")
        return int(payload.split("=", 1)[1])

    @pulse_ms.setter
    def pulse_ms(self, ms: int) -> None:
        if not (isinstance(ms, int) and 1 <= ms <= 500):
            raise DriverError(f"PULSE must be an integer number of ms in [1, 500]; got {ms!r}")
        self.command(f"PULSE {ms}")
