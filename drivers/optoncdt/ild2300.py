"""Driver for Micro-Epsilon optoNCDT ILD2300 laser displacement sensors over RS422.

Facts from the maker's public operating instructions "optoNCDT 2300" (page numbers of the
206-page English edition; ``drivers/README.md`` lists each fact with its source and what is
assumed where the manual, as far as it was read, is silent):

* ``MEASRATE 1.5|2.5|5|10|20|30|49``: measuring rate in kHz (A 6.4.1.4, p. 136); the top
  rate is 49.140 kHz (9.2, p. 98), with a reduced measuring range;
* ``OUTADD_RS422 NONE|([TEMP] [SHUTTER] [COUNTER] [TIMESTAMP] [INTENSITY] [STATE])`` and
  ``GETOUTINFO_RS422`` ("the sequence shown corresponds to the output sequence") (A 6.5.2.1
  and A 6.5.2.5, pp. 142-143);
* RS422 values: raw 16-bit distances 0 ... 65519 (0 ... 642 reserve before the range, 643 ...
  64876 the range, 64877 ... 65519 reserve after it), d = (1.02·x/65520 − 0.01)·MR (9.1,
  p. 94); the counter is sent as its bits 0 ... 17 (wraps at 262144), the timestamp as bits
  8 ... 25 of the 1 µs clock (256 µs ticks, "0.25 ms") (8.x, p. 86);
* a value costs 3 bytes and 11 bits per byte on the line: the baud rate must exceed
  33 · rate · values per block (Fig. 32, p. 57);
* ``TRIGGERCOUNT 0..16383`` (16383 endless, 0 stops the output), ``TRIGGERSW`` (A 6.3.3.4-5,
  p. 133); ``RESETCNT [TIMESTAMP] [MEASCNT] [TRIGCNT]``, ``ECHO ON|OFF`` (A 6.3.1.5-6,
  p. 129); replies end with the prompt ``->``, errors ``Exx``, warnings ``Wxx`` (A 6.1,
  p. 122);
* 691.2 kBd ex factory, 921.6 kBd the setting Micro-Epsilon's interface modules ask for
  (IF2030/ENETIP manual A 3.9, IF2035-PROFINET manual A 4.9).

**Assumed, not from the ILD2300 text read** (stated in ``drivers/README.md``; verified on no
real ILD2300): the byte layout of a value (L, M, H bytes with the ILD1420's two marker bits
and its first-value flag: :mod:`drivers.optoncdt.codec`); the RS422 numbers of the error
values (the ILD1420's: the Ethernet table, p. 98, names the same conditions); that ``OUTPUT
RS422`` and ``TRIGGER NONE|SOFTWARE`` are spelled as on the ILD1420; the ``GETINFO`` field
names (``Name``; the measuring range from a ``Measuring range`` line, else from the model
name's ``-NN`` suffix); 8N1; that only 691.2 and 921.6 kBd are offered (the full ``BAUDRATE``
list was not found, so no other rate is accepted).

The transport (replies fished out of the binary stream, settings declared once) is the
ILD1420 driver's; this class changes what differs, and reads only what is waiting (a command
reply or a chunk of values returns as soon as its first bytes arrive).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

from drivers.errors import DeviceCommandError, DriverError
from drivers.optoncdt import codec
from drivers.optoncdt.ild1420 import ILD1420, Setting, _choice, _fmt_outadd, _parse_outadd
from drivers.sensor import Samples

__all__ = ["ILD2300", "RATES_HZ", "MEASRATE_KHZ", "BAUD_RATES", "ADDITIONAL_OUTPUTS",
           "RAW_MAX", "ERROR_CODES", "LINE_BITS_PER_VALUE", "TIMESTAMP_TICK_S", "fits_line"]

#: The ``MEASRATE`` parameters [kHz] and the rates they select [Hz] (p. 136; 49 -> 49.140 kHz,
#: p. 98).
MEASRATE_KHZ: dict[str, float] = {"1.5": 1500.0, "2.5": 2500.0, "5": 5000.0, "10": 10000.0,
                                  "20": 20000.0, "30": 30000.0, "49": 49140.0}
RATES_HZ: tuple[float, ...] = tuple(MEASRATE_KHZ.values())
#: Baud rates accepted: 691.2 kBd ex factory and 921.6 kBd (see the module docstring).
BAUD_RATES: tuple[int, ...] = (691200, 921600)
#: Additional RS422 outputs in the order ``OUTADD_RS422`` lists them; one 3-byte value each.
ADDITIONAL_OUTPUTS: dict[str, int] = {"TEMP": 1, "SHUTTER": 1, "COUNTER": 1, "TIMESTAMP": 1,
                                      "INTENSITY": 1, "STATE": 1}
#: Outputs dropped first when a block does not fit the line (the counter is kept: it is how
#: acquisition finds lost samples).
_DROP_ORDER = ("TEMP", "SHUTTER", "INTENSITY", "STATE", "TIMESTAMP")
RAW_MAX = 65519  #: largest distance count (end of the reserve after the range, p. 94)
LINE_BITS_PER_VALUE = 33  #: 3 bytes of 11 bits on the line per value (Fig. 32, p. 57)
TIMESTAMP_TICK_S = 256e-6  #: RS422 timestamp = bits 8 ... 25 of a 1 µs clock (p. 86)
#: Error values (the ILD1420 family's RS422 numbers; assumed, see the module docstring).
ERROR_CODES: dict[int, str] = dict(codec.ERROR_CODES)
_DEFAULT_BAUD = 921600


def fits_line(rate_hz: float, values_per_block: int, baudrate: int) -> bool:
    """Whether blocks of ``values_per_block`` values at ``rate_hz`` fit ``baudrate``
    (the manual's dimensioning: BR > 33 · rate · values, Fig. 32)."""
    return LINE_BITS_PER_VALUE * rate_hz * values_per_block < baudrate


def _measrate_param(hz) -> str:
    for param, rate in MEASRATE_KHZ.items():
        if isinstance(hz, int | float) and math.isclose(hz, rate, rel_tol=1e-9):
            return param
    raise DriverError(f"the ILD2300 measures at {', '.join(f'{r:g}' for r in RATES_HZ)} Hz "
                      f"(MEASRATE {'|'.join(MEASRATE_KHZ)} kHz); got {hz!r} Hz")


def _parse_measrate(toks: list[str]) -> float:
    khz = float(toks[0])
    for param, rate in MEASRATE_KHZ.items():
        if math.isclose(khz, float(param), rel_tol=1e-6) or math.isclose(khz * 1e3, rate,
                                                                            rel_tol=1e-6):
            return rate
    return khz * 1000.0


def _outadd_check(names):
    names = [names] if isinstance(names, str) else list(names)
    bad = [n for n in names if n.upper() not in ADDITIONAL_OUTPUTS and n.upper() != "NONE"]
    if bad:
        raise DriverError(f"OUTADD_RS422 outputs must be NONE or among "
                          f"{', '.join(ADDITIONAL_OUTPUTS)}; got {bad[0]!r}")


def _baud_check(baud) -> None:
    if baud not in BAUD_RATES:
        raise DriverError(f"the ILD2300 driver runs the RS422 line at "
                          f"{' or '.join(str(b) for b in BAUD_RATES)} Bd; got {baud!r}")


class ILD2300(ILD1420):
    """optoNCDT ILD2300 on a serial port (RS422 via a USB adapter, a pty, or ``sim://``).

    Parameters are those of :class:`drivers.optoncdt.ild1420.ILD1420`. Implements
    :class:`drivers.sensor.Sensor`. Only the manual's measuring rates are accepted
    (:data:`RATES_HZ`), only :data:`BAUD_RATES` on the line; :meth:`configure` leaves out
    additional outputs a block cannot carry at the rate and baud rate (``warnings`` says
    which), keeping ``COUNTER``.
    """

    counter_modulus = codec.COUNTER_MODULUS
    error_codes = ERROR_CODES
    allowed_rates_hz = RATES_HZ
    scaling = codec.SCALING
    additional_outputs = ADDITIONAL_OUTPUTS

    measrate = Setting(
        "MEASRATE",
        "Measuring rate [Hz] (sent as the manual's kHz parameter): 1500, 2500, 5000, 10000, "
        "20000, 30000 or 49140 Hz.",
        parse=_parse_measrate, format=_measrate_param, validate=_measrate_param)
    output = Setting(
        "OUTPUT", "Measurement value output interface; this driver uses RS422.",
        parse=lambda toks: toks[0].upper(), format=lambda v: str(v).upper(),
        validate=_choice("OUTPUT", ("RS422",)))
    outadd = Setting(
        "OUTADD_RS422",
        "Additional RS422 outputs (list of names): TEMP SHUTTER COUNTER TIMESTAMP INTENSITY "
        "STATE, or NONE.",
        parse=_parse_outadd, format=_fmt_outadd, validate=_outadd_check)

    @classmethod
    def open(cls, url: str, *, baudrate: int = _DEFAULT_BAUD, **kwargs) -> ILD2300:
        """Open ``url`` at one of :data:`BAUD_RATES` (8N1) and wrap it."""
        _baud_check(baudrate)
        return super().open(url, baudrate=baudrate, **kwargs)

    # ------------------------------------------------------------------ transport
    def _read_some(self, quick: bool = False) -> bytes:
        """What is waiting, or, when nothing is, the first byte to arrive (within the port
        timeout) and what came with it: never a fixed-size read that waits the timeout out."""
        return super()._read_some(quick=True)

    def command(self, line: str, *, timeout: float | None = None) -> list[str]:
        """One command line; the reply lines (echo ``<command> ok`` and prompt removed).

        Raises :class:`DeviceCommandError` for an ``Exx`` reply; ``Wxx`` goes to
        ``warnings``."""
        lines = super().command(line, timeout=timeout)  # handles Exxx/Wxxx (3 digits)
        head = line.strip().upper()
        out = []
        for s in lines:
            if s.upper() in (head, f"{head} OK"):
                continue
            if re.match(r"^E\d{2}\b", s):
                raise DeviceCommandError(f"the laser sensor refused {line!r}: {s}",
                                         command=line, code=s.split()[0])
            if re.match(r"^W\d{2}\b", s):
                self.warnings.append(f"{line}: {s}")
                continue
            out.append(s)
        return out

    # ------------------------------------------------------------------ commands
    def get_info(self) -> dict[str, str]:
        """``GETINFO``; the measuring range [m] from ``Measuring range`` or else from the
        model name's ``-NN`` suffix (mm)."""
        info = super().get_info()
        if self.measuring_range is None:
            m = re.search(r"-(\d+(?:\.\d+)?)$", info["Name"].strip())
            if m:
                self.measuring_range = float(m.group(1)) * 1e-3
        return info

    def _quiet_line(self) -> None:
        """``TRIGGER SOFTWARE`` without a trigger: values only after one (TRIGGEROUT
        TRIGGERED, p. 133), so a quiet line without ``OUTPUT NONE``."""
        self.trigger = "SOFTWARE"

    def configure(self, *, rate_hz: float,
                  outputs: Sequence[str] = ("COUNTER", "TIMESTAMP")) -> list[str]:
        """``MEASRATE``, then the additional outputs that fit the line; ``["DIST1", ...]``.

        Raises
        ------
        DriverError
            ``rate_hz`` is not an ILD2300 rate, or not even distance and counter fit the
            baud rate at it.
        """
        _measrate_param(rate_hz)
        wanted = [o.upper() for o in outputs]
        _outadd_check(wanted)
        baud = int(getattr(self.port, "baudrate", _DEFAULT_BAUD))
        keep = list(wanted)
        for name in _DROP_ORDER:
            if fits_line(rate_hz, 1 + len(keep), baud):
                break
            if name in keep:
                keep.remove(name)
        if not fits_line(rate_hz, 1 + len(keep), baud):
            raise DriverError(
                f"at {rate_hz:g} Hz a block of {1 + len(keep)} values needs more than "
                f"{LINE_BITS_PER_VALUE * rate_hz * (1 + len(keep)) / 1e3:g} kBd; the line runs "
                f"at {baud / 1e3:g} kBd (manual Fig. 32: BR > 33 * rate * values)")
        if keep != wanted:
            dropped = [n for n in wanted if n not in keep]
            self.warnings.append(f"left out {', '.join(dropped)}: {1 + len(wanted)} values at "
                                 f"{rate_hz:g} Hz do not fit {baud / 1e3:g} kBd")
        self.measrate = rate_hz
        return ["DIST1", *self.configure_outputs(keep)]

    def configure_outputs(self, additional: Sequence[str] = ("COUNTER",)) -> list[str]:
        """Select the additional outputs; the block order from ``GETOUTINFO_RS422``
        (fallback: the ``OUTADD_RS422`` keyword order)."""
        self.outadd = list(additional)
        try:
            order = [t for t in self.get_outinfo() if t in ADDITIONAL_OUTPUTS]
        except DeviceCommandError:
            order = []
        sel = {a.upper() for a in additional}
        names = order or [n for n in ADDITIONAL_OUTPUTS if n in sel]
        if set(names) != sel:
            raise DriverError(f"the sensor reports outputs {order!r} after OUTADD_RS422 "
                              f"{_fmt_outadd(additional)}")
        self.set_layout(names)
        return names

    def set_baudrate(self, baud: int) -> None:
        """``BAUDRATE``: one of :data:`BAUD_RATES` on the sensor, then on the port."""
        _baud_check(baud)
        super().set_baudrate(baud)

    def stop_stream(self) -> None:
        """Stop the value output: ``TRIGGERCOUNT 0`` (software mode) or ``TRIGGER SOFTWARE``
        without a trigger (continuous mode)."""
        if getattr(self, "_mode", "software") == "software":
            self.triggercount = 0
        else:
            self.trigger = "SOFTWARE"

    # ------------------------------------------------------------------ values
    def _split(self, vals: np.ndarray) -> Samples:
        cols = {name: vals[:, 1 + j] for j, name in enumerate(self.layout)}
        ts = cols.pop("TIMESTAMP", None)
        counter = cols.pop("COUNTER", None)
        return Samples(
            counts=vals[:, 0].copy(),
            counter=None if counter is None else counter.copy(),
            # Samples carry 10 us ticks: 256 us ticks x 25.6 (wraps every 2**18 ticks, 67.1 s)
            timestamp=None if ts is None else np.rint(ts * 25.6).astype(np.uint32),
            extra={k: v.copy() for k, v in cols.items()},
            discarded_bytes=self._discarded, resyncs=self._resyncs)

    def counts_to_m(self, counts) -> np.ndarray:
        """Sensor reading [m] from raw counts (values above 65519 become NaN)."""
        if self.measuring_range is None:
            raise DriverError("measuring range unknown: call get_info() first")
        d = codec.counts_to_m(counts, self.measuring_range)
        return np.where(self.is_error(counts), np.nan, d)

    to_distance = counts_to_m

    @staticmethod
    def is_error(counts) -> np.ndarray:
        """True where a raw value is not a distance (above 65519: an error value)."""
        return np.asarray(counts) > RAW_MAX
