"""Driver for Micro-Epsilon optoNCDT ILD1420-class laser displacement sensors over RS422.

This driver follows the maker's *public* operating instructions (optoNCDT 1420 manual, chapters
"Digital Interfaces RS422" and "ASCII Communication with Sensor"; REFERENCES.md lists the facts
used). It has been exercised against the protocol-exact simulator in :mod:`drivers.sim` and a
pseudo-terminal, **not against a real sensor**. Points that are taken from the manual but not
verified on hardware:

* the first-value flag is bit 6 of the H-byte (0 = first value of a block, 1 = additional);
* the order of additional values in a block is the one ``GETOUTINFO_RS422`` lists, and its
  reply is one line of blank-separated output names (we fall back to the order of the
  ``OUTADD_RS422`` keyword list when the command is refused);
* ``TIMESTAMP`` arrives as two 16-bit values, low word first, t[ms] = (65536·hi + lo)/100;
* the 18-bit measurement counter keeps counting while output is paused;
* ASCII replies are inserted between whole 3-byte values, never inside one;
* ``MEASRATE`` takes kHz (the ILD1420 offers 0.25, 0.5, 1, 2 and 4 kHz; other values are
  refused by the sensor with an ``Exxx`` reply, which this driver raises);
* with ``ECHO ON`` a reply starts with the echoed command line, with ``ECHO OFF`` it does not.

Protocol summary: a command is an ASCII line ``NAME [param ...]`` ended by CR LF; the sensor
answers with zero or more lines and then the prompt ``->``; a refused command answers
``Exxx message``, a warning ``Wxxx message`` (the command is executed). A command without
parameters returns its current setting as ``NAME value ...``. While commands are exchanged
the sensor keeps sending binary values, so replies are fished out of the binary stream by
:class:`drivers.optoncdt.codec.StreamDecoder`.

Settings are declared once each (:class:`Setting`): command name, unit, allowed values and a
docstring, in the manner of PyMeasure's instrument properties.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from drivers.errors import DeviceCommandError, DeviceDisconnected, DriverError, ProtocolError
from drivers.frameworks.adapters import as_port
from drivers.optoncdt import codec
from drivers.optoncdt.codec import ERROR_CODES, StreamDecoder, counts_to_m
from drivers.sensor import Samples, SensorInfo

__all__ = ["ILD1420", "Samples", "Setting", "ADDITIONAL_OUTPUTS", "ENDLESS", "RATES_HZ"]

#: Additional RS422 outputs and how many 3-byte values each takes in a block.
ADDITIONAL_OUTPUTS: dict[str, int] = {
    "SHUTTER": 1,
    "COUNTER": 1,
    "TIMESTAMP": 2,
    "INTENSITY": 1,
    "STATE": 1,
    "DIST_RAW": 1,
}
ENDLESS = 16383  #: TRIGGERCOUNT value meaning "output until stopped"
RATES_HZ = (250.0, 500.0, 1000.0, 2000.0, 4000.0)  #: the ILD1420's measuring rates
_PROMPT = b"->"
_DEFAULT_BAUD = 921600


class Setting:
    """A sensor setting declared once: ``NAME`` queried without and set with parameters.

    Parameters
    ----------
    name : str
        Command name, e.g. ``"MEASRATE"``.
    doc : str
        What it is, with unit and allowed values (becomes the attribute's docstring).
    parse : callable
        Turns the list of reply tokens (after the name) into the Python value.
    format : callable
        Turns a Python value into the parameter string.
    validate : callable, optional
        Raises :class:`DriverError` for a value the sensor would refuse.
    """

    def __init__(self, name: str, doc: str, parse: Callable[[list[str]], Any],
                 format: Callable[[Any], str], validate: Callable[[Any], None] | None = None):
        self.name, self.__doc__ = name, doc
        self.parse, self.format, self.validate = parse, format, validate

    def __set_name__(self, owner, attr):
        self.attr = attr

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        lines = obj.command(self.name)
        return self.parse(_reply_tokens(self.name, lines))

    def __set__(self, obj, value):
        if self.validate is not None:
            self.validate(value)
        obj.command(f"{self.name} {self.format(value)}")


def _reply_tokens(name: str, lines: list[str]) -> list[str]:
    for line in lines:
        m = re.search(rf"(?:^|[^A-Z0-9_]){re.escape(name.upper())}(?:\s|$)", line.upper())
        if m:
            return line[m.end():].split()
    if len(lines) == 1:
        return lines[0].split()
    raise ProtocolError(f"no value in the reply to {name}: {lines!r}")


def _choice(name: str, allowed: Sequence[str]) -> Callable[[Any], None]:
    def check(value):
        if str(value).upper() not in allowed:
            raise DriverError(f"{name} must be one of {' | '.join(allowed)}; got {value!r}")

    return check


def _measrate_check(hz):
    if not (isinstance(hz, int | float) and 0 < hz <= 100_000):
        raise DriverError(f"MEASRATE must be a rate in (0, 100000] Hz; got {hz!r}")


def _outadd_check(names):
    names = [names] if isinstance(names, str) else list(names)
    bad = [n for n in names if n.upper() not in ADDITIONAL_OUTPUTS and n.upper() != "NONE"]
    if bad:
        raise DriverError(
            f"OUTADD_RS422 outputs must be NONE or among {', '.join(ADDITIONAL_OUTPUTS)}; "
            f"got {bad[0]!r}"
        )


def _fmt_outadd(names) -> str:
    names = [names] if isinstance(names, str) else list(names)
    return " ".join(n.upper() for n in names) if names else "NONE"


def _parse_outadd(toks: list[str]) -> list[str]:
    return [t.upper() for t in toks if t.upper() != "NONE"]


def _triggercount_check(n):
    if not (isinstance(n, int) and 0 <= n <= ENDLESS):
        raise DriverError(f"TRIGGERCOUNT must be an integer in [0, {ENDLESS}]; got {n!r}")


class ILD1420:
    """optoNCDT ILD1420-class sensor on a serial port (RS422 via a USB adapter, a pty, or a
    ``sim://``/``replay://`` pyserial URL).

    Parameters
    ----------
    port : serial.Serial-like or PyMeasure adapter
        An open port (anything with ``read``, ``write``, ``in_waiting``, ``close``), or a
        PyMeasure adapter (``SerialAdapter``, ``ProtocolAdapter``), used through
        :class:`drivers.frameworks.adapters.AdapterPort`.
    reply_timeout : float
        Seconds to wait for the ``->`` prompt after a command.
    measuring_range : float, optional
        Measuring range [m]; read from ``GETINFO`` by :meth:`get_info` when not given.

    The class implements :class:`drivers.sensor.Sensor` (``identify``, ``configure``,
    ``start_stream``, ``read_samples``, ``stop_stream``, ``counts_to_m``...), which is all
    that acquisition uses.
    """

    counter_modulus = codec.COUNTER_MODULUS
    error_codes = ERROR_CODES
    allowed_rates_hz = RATES_HZ
    #: additional outputs after the distance: name -> values per block (a subclass for
    #: another model states its own table; set_layout reads it from here)
    additional_outputs = ADDITIONAL_OUTPUTS
    scaling = codec.SCALING

    measrate = Setting(
        "MEASRATE",
        "Measuring rate [Hz] (sent in kHz). ILD1420: 250, 500, 1000, 2000 or 4000 Hz.",
        parse=lambda toks: float(toks[0]) * 1000.0,
        format=lambda hz: f"{hz / 1000.0:.6g}",
        validate=_measrate_check,
    )
    output = Setting(
        "OUTPUT",
        "Measurement value output: NONE | RS422 | ANALOG.",
        parse=lambda toks: toks[0].upper(),
        format=lambda v: str(v).upper(),
        validate=_choice("OUTPUT", ("NONE", "RS422", "ANALOG")),
    )
    outadd = Setting(
        "OUTADD_RS422",
        "Additional RS422 outputs (list of names): SHUTTER COUNTER TIMESTAMP INTENSITY STATE "
        "DIST_RAW, or NONE.",
        parse=_parse_outadd,
        format=_fmt_outadd,
        validate=_outadd_check,
    )
    trigger = Setting(
        "TRIGGER",
        "Trigger mode: NONE (continuous output) | PULSE | EDGE | SOFTWARE.",
        parse=lambda toks: toks[0].upper(),
        format=lambda v: str(v).upper(),
        validate=_choice("TRIGGER", ("NONE", "PULSE", "EDGE", "SOFTWARE")),
    )
    triggercount = Setting(
        "TRIGGERCOUNT",
        f"Values output per trigger: 1..16382, {ENDLESS} = endless, 0 = stop output.",
        parse=lambda toks: int(toks[0]),
        format=lambda n: str(int(n)),
        validate=_triggercount_check,
    )
    echo = Setting(
        "ECHO",
        "Command echo: ON | OFF (the driver works with either).",
        parse=lambda toks: toks[0].upper() == "ON",
        format=lambda on: "ON" if on else "OFF",
    )

    def __init__(self, port, *, reply_timeout: float = 2.0, measuring_range: float | None = None):
        self.port = as_port(port)
        self.reply_timeout = float(reply_timeout)
        self.read_chunk = 4096  # bytes asked for while streaming with nothing waiting
        self.measuring_range = measuring_range
        self.info: dict[str, str] = {}
        self.info_text = ""
        self.warnings: list[str] = []
        self.layout: list[str] = []  # additional outputs in block order
        self._decoder = StreamDecoder(1)
        self._text = bytearray()
        self._pending: list[np.ndarray] = []
        self._discarded = 0
        self._resyncs = 0
        self.bytes_read = 0

    # ------------------------------------------------------------------ opening and closing
    @classmethod
    def open(cls, url: str, *, baudrate: int = _DEFAULT_BAUD, **kwargs) -> ILD1420:
        """Open ``url`` (a device path or a pyserial URL) at 8N1 and wrap it."""
        import serial

        import drivers.sim  # noqa: F401  (registers the sim:// and replay:// handlers)

        try:
            port = serial.serial_for_url(url, baudrate=baudrate, bytesize=8, parity="N",
                                         stopbits=1, timeout=0.02, write_timeout=2.0)
        except (serial.SerialException, ValueError) as exc:
            raise DriverError(f"cannot open the laser sensor port {url!r}: {exc}") from None
        return cls(port, **kwargs)

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - closing a dead port must not mask the first error
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ transport
    def _read_some(self, quick: bool = False) -> bytes:
        """What is waiting; if nothing is, wait for data: for a command reply (``quick``)
        only for the first byte (returns as soon as it arrives), while streaming for a block
        of :attr:`read_chunk` bytes or the port timeout (fewer, larger reads)."""
        try:
            n = self.port.in_waiting
            if n > 0:
                data = self.port.read(min(n, 1 << 22))
            elif quick:
                # asking for a large block here waited the whole port timeout (20 ms) on
                # every command reply
                data = self.port.read(1)
                n = self.port.in_waiting if data else 0
                if n > 0:
                    data += self.port.read(min(n, 1 << 22))
            else:
                data = self.port.read(self.read_chunk)
        except AssertionError:  # a protocol test's verdict, not a port fault
            raise
        except Exception as exc:  # serial.SerialException, OSError, ...
            raise DeviceDisconnected(f"laser sensor port stopped working: {exc}") from None
        self.bytes_read += len(data)
        return data

    def _pump(self, quick: bool = False) -> int:
        """Read what is available, decode it; returns the number of bytes read."""
        data = self._read_some(quick)
        if data:
            dec = self._decoder.feed(data)
        else:
            self._text += self._decoder.flush_prompt()
            return 0
        if dec.n:
            self._pending.append(dec.values)
        self._text += dec.text
        self._discarded += dec.discarded
        self._resyncs += dec.resyncs
        return len(data)

    def _write(self, line: str) -> None:
        try:
            self.port.write(line.encode("ascii") + b"\r\n")
        except AssertionError:  # a protocol test's verdict, not a port fault
            raise
        except Exception as exc:
            raise DeviceDisconnected(f"laser sensor port stopped working: {exc}") from None

    def command(self, line: str, *, timeout: float | None = None) -> list[str]:
        """Send one command line; return the reply lines (prompt and echo removed).

        Binary values that arrive meanwhile are kept for :meth:`read_samples`.

        Raises
        ------
        DeviceCommandError
            The sensor answered ``Exxx``.
        ProtocolError
            No prompt within ``timeout`` seconds.
        DeviceDisconnected
            The port failed.
        """
        timeout = self.reply_timeout if timeout is None else timeout
        self._text.clear()
        self._write(line)
        deadline = time.monotonic() + timeout
        while True:
            i = self._text.find(_PROMPT)
            if i >= 0:
                raw = bytes(self._text[:i])
                del self._text[: i + len(_PROMPT)]
                break
            if time.monotonic() > deadline:
                raise ProtocolError(
                    f"the laser sensor did not answer {line!r} within {timeout:g} s "
                    f"(no '->' prompt); check the port, baud rate and cable"
                )
            self._pump(quick=True)
        text = bytes(b for b in raw if 0x20 <= b < 0x7F or b in (0x0A, 0x0D)).decode("ascii")
        lines = [s.strip() for s in re.split(r"\r?\n|\r", text) if s.strip()]
        if lines and lines[0].upper() == line.strip().upper():
            lines = lines[1:]  # echo
        for s in lines:
            if re.match(r"^E\d{3}\b", s):
                raise DeviceCommandError(
                    f"the laser sensor refused {line!r}: {s}", command=line, code=s[:4]
                )
            if re.match(r"^W\d{3}\b", s):
                self.warnings.append(f"{line}: {s}")
        return [s for s in lines if not re.match(r"^[EW]\d{3}\b", s)]

    # ------------------------------------------------------------------ commands
    def get_info(self) -> dict[str, str]:
        """``GETINFO``: model name, serial, article, measuring range, versions.

        Sets :attr:`measuring_range` [m] from the ``Measuring range: 50.00mm`` line.
        """
        lines = self.command("GETINFO")
        info: dict[str, str] = {}
        for s in lines:
            key, sep, value = s.partition(":")
            if sep:
                info[key.strip()] = value.split("//")[0].strip()
        if "Name" not in info:
            raise ProtocolError(f"GETINFO reply has no 'Name:' line: {lines!r}")
        mr = info.get("Measuring range", "")
        m = re.match(r"^\s*([0-9.]+)\s*mm", mr)
        if m:
            self.measuring_range = float(m.group(1)) * 1e-3
        self.info = info
        self.info_text = "\n".join(lines)
        return info

    def identify(self) -> SensorInfo:
        """``ECHO OFF``, :meth:`_quiet_line`, then :meth:`get_info`."""
        self.command("ECHO OFF")
        self._quiet_line()
        info = self.get_info()
        return SensorInfo(model=info["Name"], serial=info.get("Serial", ""),
                          measuring_range=self.measuring_range, text=self.info_text,
                          fields=dict(info))

    def _quiet_line(self) -> None:
        """Stop the value output before identification: ``OUTPUT NONE``."""
        self.output = "NONE"

    def configure(self, *, rate_hz: float,
                  outputs: Sequence[str] = ("COUNTER", "TIMESTAMP")) -> list[str]:
        """``MEASRATE`` [Hz], then :meth:`configure_outputs`; returns ``["DIST1", *layout]``.

        A rate the sensor refuses raises :class:`DeviceCommandError` naming the ILD1420's
        rates (:data:`RATES_HZ`).
        """
        try:
            self.measrate = rate_hz
        except DeviceCommandError as exc:
            rates = ", ".join(f"{r:g}" for r in self.allowed_rates_hz)
            raise DeviceCommandError(f"{exc}; the ILD1420 measures at {rates} Hz",
                                     command=exc.command, code=exc.code) from None
        return ["DIST1", *self.configure_outputs(outputs)]

    def get_outinfo(self) -> list[str]:
        """``GETOUTINFO_RS422``: the selected outputs in block order (distance first)."""
        lines = self.command("GETOUTINFO_RS422")
        toks = _reply_tokens("GETOUTINFO_RS422", lines) if lines else []
        return [t.upper() for t in toks]

    def reset_counter(self) -> None:
        """``RESETCNT``: reset the measurement counter and timestamp."""
        self.command("RESETCNT")

    def trigger_sw(self) -> None:
        """``TRIGGERSW``: software trigger pulse (needs ``TRIGGER SOFTWARE``)."""
        self.command("TRIGGERSW")

    def set_baudrate(self, baud: int) -> None:
        """``BAUDRATE``: change the sensor's RS422 baud rate, then the port's."""
        self.command(f"BAUDRATE {int(baud)}")
        self.port.baudrate = int(baud)

    # ------------------------------------------------------------------ streaming
    def configure_outputs(self, additional: Sequence[str] = ("COUNTER", "TIMESTAMP")) -> list[str]:
        """Select the additional outputs and learn the block layout (``GETOUTINFO_RS422``)."""
        self.outadd = list(additional)
        try:
            order = self.get_outinfo()
        except DeviceCommandError:
            order = []
        names = [n for n in order if n in ADDITIONAL_OUTPUTS]
        if not names:  # fall back to the documented keyword order
            sel = {a.upper() for a in additional}
            names = [n for n in ADDITIONAL_OUTPUTS if n in sel]
        if {n for n in names} != {a.upper() for a in additional}:
            raise ProtocolError(
                f"the sensor reports outputs {order!r} after OUTADD_RS422 {_fmt_outadd(additional)}"
            )
        self.set_layout(names)
        return names

    def set_layout(self, names: Sequence[str]) -> None:
        """Tell the decoder which additional outputs follow the distance in each block."""
        self.layout = [n.upper() for n in names]
        width = 1 + sum(self.additional_outputs[n] for n in self.layout)
        if width != self._decoder.width:
            self._decoder = StreamDecoder(width)
            self._pending.clear()  # values decoded with the old layout are meaningless

    def start_stream(self, mode: str = "software") -> None:
        """Start the value output: ``software`` = ``TRIGGER SOFTWARE``, ``TRIGGERCOUNT 16383``,
        ``TRIGGERSW``; ``continuous`` = ``TRIGGER NONE`` (output runs at once)."""
        if mode == "software":
            self.trigger = "SOFTWARE"  # output stops here: what came before is stale
            self.triggercount = ENDLESS
            self.output = "RS422"
            self.discard_pending()
            self.trigger_sw()
        elif mode == "continuous":
            self.trigger = "NONE"
            self.output = "RS422"
        else:
            raise DriverError(f"stream mode must be 'software' or 'continuous'; got {mode!r}")
        self._mode = mode

    def stop_stream(self) -> None:
        """Stop the value output (``TRIGGERCOUNT 0`` or ``OUTPUT NONE``) and drain the line."""
        if getattr(self, "_mode", "software") == "software":
            self.triggercount = 0
        else:
            self.output = "NONE"

    def discard_pending(self) -> None:
        """Forget decoded samples not yet handed out."""
        self._pending.clear()

    def read_samples(self, timeout: float = 0.05, max_samples: int | None = None) -> Samples:
        """Decoded samples received so far, reading for up to ``timeout`` seconds if none.

        Returns an empty :class:`Samples` when nothing arrived (a quiet line is not an error;
        the caller decides how long a silence it accepts).
        """
        deadline = time.monotonic() + timeout
        while not self._pending:
            got = self._pump()
            if self._pending or (not got and time.monotonic() > deadline):
                break
            if time.monotonic() > deadline:
                break
        vals = np.concatenate(self._pending) if self._pending else np.empty(
            (0, self._decoder.width), np.uint32)
        self._pending.clear()
        if max_samples is not None and vals.shape[0] > max_samples:
            self._pending.append(vals[max_samples:])
            vals = vals[:max_samples]
        out = self._split(vals)
        self._discarded = self._resyncs = 0
        return out

    def _split(self, vals: np.ndarray) -> Samples:
        col = 1
        counter = timestamp = None
        extra: dict[str, np.ndarray] = {}
        for name in self.layout:
            k = ADDITIONAL_OUTPUTS[name]
            if name == "COUNTER":
                counter = vals[:, col].copy()
            elif name == "TIMESTAMP":
                timestamp = (vals[:, col] & 0xFFFF) + ((vals[:, col + 1] & 0xFFFF) << 16)
            else:
                extra[name] = vals[:, col].copy()
            col += k
        return Samples(counts=vals[:, 0].copy(), counter=counter, timestamp=timestamp,
                       extra=extra, discarded_bytes=self._discarded, resyncs=self._resyncs)

    def to_distance(self, counts) -> np.ndarray:
        """Distance [m] from raw counts with the measuring range from ``GETINFO``."""
        if self.measuring_range is None:
            raise DriverError("measuring range unknown: call get_info() first")
        return counts_to_m(counts, self.measuring_range)

    def counts_to_m(self, counts) -> np.ndarray:
        """Sensor reading [m] from raw counts (error values become NaN)."""
        return self.to_distance(counts)

    @staticmethod
    def is_error(counts) -> np.ndarray:
        """True where a raw value is an error value, not a distance."""
        return codec.is_error(counts)

    @staticmethod
    def out_of_range(counts) -> np.ndarray:
        """-1 "peak before the measuring range", +1 "after", 0 elsewhere (int8)."""
        return codec.range_side(counts)

    @staticmethod
    def describe_error(code: int) -> str:
        """Text of an error value (``262076`` -> ``"no peak available"``)."""
        return ERROR_CODES.get(int(code), f"value {int(code)} beyond the distance range")
