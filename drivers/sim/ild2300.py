"""Firmware emulation of an optoNCDT ILD2300: the ILD1420 twin with the ILD2300's facts.

What differs from :class:`drivers.sim.sensor.SensorEmulator` (facts and assumptions:
:mod:`drivers.optoncdt.ild2300` and ``drivers/README.md``):

* ``MEASRATE 1.5|2.5|5|10|20|30|49`` [kHz] only (49 selects 49.140 kHz); any other value is
  refused unless the rig is built with ``strict=0``;
* additional outputs ``TEMP SHUTTER COUNTER TIMESTAMP INTENSITY STATE``, one 3-byte value
  each, in that order; the timestamp is bits 8 ... 25 of a 1 µs clock;
* distances 0 ... 65519; the line costs 11 bits per byte (the manual's 33 bits per value);
* ``BAUDRATE 691200|921600`` (strict) and ``RESETCNT [TIMESTAMP] [MEASCNT] [TRIGCNT]``;
* with ``ECHO ON`` a reply starts with ``<command> ok``;
* it answers :data:`REPLY_DELAY_S` after a command (the manual states no reply time).

Faults (dropout, error values, garbage, lost blocks, disconnect, interlock) are the simulated
rig's, as for the ILD1420 twin.
"""

from __future__ import annotations

import math

import numpy as np

from drivers.optoncdt.ild2300 import (
    ADDITIONAL_OUTPUTS,
    BAUD_RATES,
    MEASRATE_KHZ,
    RAW_MAX,
    TIMESTAMP_TICK_S,
)
from drivers.sim.sensor import SensorEmulator, _Refused

__all__ = ["ILD2300Emulator", "REPLY_DELAY_S", "FAST_CHUNK_BYTES"]

#: Seconds between a command and its reply in the twin (an assumption: not in the manual).
REPLY_DELAY_S = 0.0005
#: Bytes a fast-mode twin has waiting for a reader while it streams.
FAST_CHUNK_BYTES = 4096


class ILD2300Emulator(SensorEmulator):
    """Command interpreter and RS422 output stream of one simulated ILD2300.

    Parameters are those of :class:`SensorEmulator`; ``strict`` (default True) refuses
    measuring rates and baud rates the ILD2300 does not have.
    """

    output_order = tuple(ADDITIONAL_OUTPUTS)
    words = dict(ADDITIONAL_OUTPUTS)
    line_bits_per_byte = 11.0
    raw_max = RAW_MAX

    def __init__(self, *args, strict: bool = True, **kwargs):
        kwargs.setdefault("reply_delay", REPLY_DELAY_S)
        kwargs.pop("known_rates_hz", None)
        super().__init__(*args, **kwargs)
        self.strict = bool(strict)

    def service(self, want_bytes: int = 0) -> None:
        """As :meth:`SensorEmulator.service`; in fast mode (``realtime=0``) a reader that
        asks what is waiting finds a chunk of :data:`FAST_CHUNK_BYTES` (bytes exist there only
        when read, and a driver that reads what is waiting would get one value per read)."""
        if self.source.k_due() is None and self.active:
            want_bytes = max(want_bytes, FAST_CHUNK_BYTES)
        super().service(want_bytes)

    def _schedule(self, reply: bytes) -> None:
        if self.echo and b"\r\n" in reply:
            # the ILD1420 echo is the command line; the ILD2300's is "<command> ok"
            head, _, rest = reply.partition(b"\r\n")
            reply = head + b" ok\r\n" + rest
        super()._schedule(reply)

    def _cmd_MEASRATE(self, args):
        if not args:
            param = next((p for p, r in MEASRATE_KHZ.items()
                          if math.isclose(r, self.source.rate)), f"{self.source.rate / 1e3:g}")
            return f"MEASRATE {param}\r\n"
        hz = MEASRATE_KHZ.get(args[0])
        if hz is None:
            if self.strict:
                raise _Refused(f"E211 Value out of range, allowed {' | '.join(MEASRATE_KHZ)}")
            try:
                hz = float(args[0]) * 1000.0
            except ValueError:
                raise _Refused(f"E210 Wrong parameter {args[0]}") from None
            if not 0 < hz <= 100_000:
                raise _Refused("E211 Value out of range")
        err = self.source.set_rate(hz, self.k)
        if err:
            raise _Refused(err)
        return ""

    def _cmd_BAUDRATE(self, args):
        if args and self.strict:
            try:
                ok = int(args[0]) in BAUD_RATES
            except ValueError:
                ok = False
            if not ok:
                raise _Refused(f"E211 Value out of range, allowed "
                               f"{' | '.join(str(b) for b in BAUD_RATES)}")
        return super()._cmd_BAUDRATE(args)

    def _cmd_RESETCNT(self, args):
        which = {a.upper() for a in args} or {"TIMESTAMP", "MEASCNT", "TRIGCNT"}
        bad = which - {"TIMESTAMP", "MEASCNT", "TRIGCNT"}
        if bad:
            raise _Refused(f"E210 Wrong parameter {sorted(bad)[0]}")
        if "MEASCNT" in which:
            self.counter_offset = self.k
        if "TIMESTAMP" in which:
            self.t_offset = float(self.source.time_of(np.array([self.k]))[0])
        return ""

    def _cmd_OUTPUT(self, args):
        if args and args[0].upper() == "ANALOG":  # the ILD2300 has no analog output
            raise _Refused(f"E210 Wrong parameter {args[0]}")
        return super()._cmd_OUTPUT(args)

    def _columns(self, vals, ks):
        n = ks.size
        dist = np.asarray(vals["dist"], dtype=np.int64)
        cols = [dist]
        for name in self.order:
            if name == "COUNTER":
                c = vals.get("counter")
                cols.append(c if c is not None else (ks - self.counter_offset) % (1 << 18))
            elif name == "TIMESTAMP":
                t_us = np.rint((self.source.time_of(ks) - self.t_offset) * 1e6).astype(np.int64)
                cols.append((t_us >> round(math.log2(TIMESTAMP_TICK_S * 1e6))) & 0x3FFFF)
            elif name == "TEMP":
                cols.append(np.full(n, 4 * 35))  # +35.00 degC in 0.25 degC steps
            elif name == "SHUTTER":
                cols.append(np.full(n, 2000))  # 25 us in 12.5 ns steps
            elif name == "INTENSITY":
                cols.append(np.where(dist > RAW_MAX, 0, 60000))
            elif name == "STATE":
                cols.append(np.zeros(n, dtype=np.int64))
        return cols
