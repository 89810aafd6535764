"""Firmware emulation of an optoNCDT ILD1420-class sensor: commands in, bytes out.

:class:`SensorEmulator` answers the ASCII commands the driver uses, byte for byte as in the
public manual, and produces the binary output stream (3-byte values, blocks of distance plus
additional values) from a :class:`MeasurementSource` (the simulated rig's physics, or a
recorded trace for replay). Replies are inserted into the running binary stream a few
measurements after the command, as the real sensor does. Faults (garbage bytes, lost blocks,
a dead line) are injected here; error values come from the source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.optoncdt.codec import encode_values

__all__ = ["SensorEmulator", "MeasurementSource", "Faults", "OUTPUT_ORDER"]

#: Order in which the emulator puts additional values in a block (and GETOUTINFO_RS422 says so).
OUTPUT_ORDER = ("SHUTTER", "COUNTER", "TIMESTAMP", "INTENSITY", "STATE", "DIST_RAW")
_WORDS = {"SHUTTER": 1, "COUNTER": 1, "TIMESTAMP": 2, "INTENSITY": 1, "STATE": 1, "DIST_RAW": 1}
ENDLESS = 16383
TOO_MUCH_DATA = 262075


@dataclass(frozen=True)
class Faults:
    """Faults injected into the byte stream (probabilities per output block)."""

    garbage: float = 0.0  #: chance that 1..8 random bytes follow a block
    lose: float = 0.0  #: chance that a block is lost on the line (counter shows the gap)


class MeasurementSource:
    """Where measurements come from. Subclasses: the simulated rig and the replay of a file.

    Measurement ``k`` (0, 1, 2, ... since power-on) happens at sensor time ``time_of(k)``.
    """

    realtime: bool = False
    #: whether measurements made while output is off are skipped (a live sensor) or kept for
    #: later (a replay, which must not lose recorded samples)
    skips_when_idle: bool = True

    def k_due(self) -> int | None:
        """Measurements that exist by now (exclusive bound); None = as many as wanted."""
        raise NotImplementedError

    def time_of(self, k) -> np.ndarray:
        raise NotImplementedError

    def values(self, k0: int, k1: int) -> dict[str, np.ndarray]:
        """``dist`` (uint32 counts), optionally ``counter`` and ``timestamp`` overrides."""
        raise NotImplementedError

    def set_rate(self, hz: float, k_now: int) -> str | None:
        """Change the measuring rate at measurement ``k_now``; an error text if refused."""
        raise NotImplementedError

    @property
    def rate(self) -> float:
        raise NotImplementedError

    def dead_at(self) -> int | None:
        """Measurement index at which the line dies (disconnect), if any."""
        return None

    def k_limit(self) -> int | None:
        """Measurements available for output at all by now (a replay waits for FIRE and ends
        with its recording); None = no limit."""
        return None


class SensorEmulator:
    """Command interpreter and output stream of one simulated sensor.

    Parameters
    ----------
    source : MeasurementSource
    info : dict
        GETINFO fields (``Name``, ``Serial``, ``Measuring range``...), in reply order.
    baudrate : int
        Line speed [Bd]; blocks that do not fit (10 bits per byte, 8N1) are dropped and the
        next block sent carries 262075 ("too much data for the selected baud rate").
    faults : Faults
    rng : numpy Generator
    reply_delay : float
        Seconds between a command and its reply (measurements keep streaming meanwhile).
    """

    #: additional outputs in block order (as ``GETOUTINFO_RS422`` reports them) and how many
    #: 3-byte values each takes; bits a byte costs on the line; the largest distance count
    output_order: tuple[str, ...] = OUTPUT_ORDER
    words: dict[str, int] = _WORDS
    line_bits_per_byte: float = 10.0  # 8N1
    raw_max: int = 65520

    def __init__(self, source: MeasurementSource, info: dict[str, str], *, baudrate: int = 921600,
                 faults: Faults = Faults(), rng: np.random.Generator | None = None,
                 reply_delay: float = 0.002, known_rates_hz: tuple[float, ...] | None = None):
        self.source = source
        self.info = dict(info)
        self.baudrate = int(baudrate)
        self.faults = faults
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.reply_delay = float(reply_delay)
        self.known_rates_hz = known_rates_hz
        self.echo = False
        self.output = "RS422"
        self.outadd: list[str] = []
        self.trigger = "NONE"
        self.triggercount = ENDLESS
        self.remaining: float = 0.0  # values still to output after a software trigger
        self.k = 0  # next measurement to consider
        self.counter_offset = 0
        self.t_offset = 0.0
        self.out = bytearray()
        self._replies: list[tuple[int, bytes]] = []
        self._line = bytearray()
        self._budget = 0.0  # byte budget carried between generation calls (baud limit)
        self._skipped = False
        self.dead = False
        self.blocks_sent = 0
        self.blocks_lost = 0
        self.garbage_bytes = 0

    # ------------------------------------------------------------------ state
    @property
    def active(self) -> bool:
        if self.output != "RS422":
            return False
        if self.trigger == "NONE":
            return True
        return self.trigger == "SOFTWARE" and self.remaining > 0

    @property
    def width(self) -> int:
        return 1 + sum(self.words[n] for n in self.order)

    @property
    def order(self) -> list[str]:
        return [n for n in self.output_order if n in self.outadd]

    # ------------------------------------------------------------------ commands
    def write(self, data: bytes) -> None:
        """Bytes from the host; complete lines are executed."""
        self.service()
        self._line += data
        while True:
            i = self._line.find(b"\n")
            if i < 0:
                break
            raw = bytes(self._line[:i]).rstrip(b"\r")
            del self._line[: i + 1]
            text = raw.decode("ascii", errors="replace").strip()
            if not text:
                reply = b"->"
            else:
                body = self.execute(text)
                reply = ((text + "\r\n") if self.echo else "") + body
                reply = reply.encode("ascii") + b"->"
            self._schedule(reply)

    def _schedule(self, reply: bytes) -> None:
        delay = max(1, math.ceil(self.reply_delay * self.source.rate))
        self._replies.append((self.k + delay, reply))

    def execute(self, line: str) -> str:
        """Run one command line; return the reply text before the prompt."""
        toks = line.split()
        name, args = toks[0].upper(), toks[1:]
        handler = getattr(self, "_cmd_" + name, None)
        if handler is None:
            return f"E200 Unknown command {name}\r\n"
        try:
            return handler(args)
        except _Refused as exc:
            return f"{exc}\r\n"

    def _cmd_GETINFO(self, args):
        return "".join(f"{k}: {v}\r\n" for k, v in self.info.items())

    def _cmd_ECHO(self, args):
        if not args:
            return f"ECHO {'ON' if self.echo else 'OFF'}\r\n"
        _expect(args, ("ON", "OFF"))
        self.echo = args[0].upper() == "ON"
        return ""

    def _cmd_MEASRATE(self, args):
        if not args:
            return f"MEASRATE {self.source.rate / 1000.0:.3f}\r\n"
        try:
            khz = float(args[0])
        except ValueError:
            raise _Refused(f"E210 Wrong parameter {args[0]}") from None
        if self.known_rates_hz is not None and not any(
                abs(khz * 1000 - r) < 1e-6 for r in self.known_rates_hz):
            allowed = " | ".join(f"{r / 1000:g}" for r in self.known_rates_hz)
            raise _Refused(f"E211 Value out of range, allowed {allowed}")
        if not 0 < khz <= 100:
            raise _Refused("E211 Value out of range")
        err = self.source.set_rate(khz * 1000.0, self.k)
        if err:
            raise _Refused(err)
        return ""

    def _cmd_OUTPUT(self, args):
        if not args:
            return f"OUTPUT {self.output}\r\n"
        _expect(args, ("NONE", "RS422", "ANALOG"))
        self.output = args[0].upper()
        return ""

    def _cmd_OUTADD_RS422(self, args):
        if not args:
            return "OUTADD_RS422 " + (" ".join(self.order) or "NONE") + "\r\n"
        names = [a.upper() for a in args]
        if names == ["NONE"]:
            self.outadd = []
            return ""
        bad = [n for n in names if n not in self.words]
        if bad:
            raise _Refused(f"E210 Wrong parameter {bad[0]}")
        self.outadd = names
        return ""

    def _cmd_GETOUTINFO_RS422(self, args):
        return "GETOUTINFO_RS422 " + " ".join(["DIST1", *self.order]) + "\r\n"

    def _cmd_TRIGGER(self, args):
        if not args:
            return f"TRIGGER {self.trigger}\r\n"
        _expect(args[:1], ("NONE", "PULSE", "EDGE", "SOFTWARE"))
        self.trigger = args[0].upper()
        self.remaining = 0
        return ""

    def _cmd_TRIGGERCOUNT(self, args):
        if not args:
            return f"TRIGGERCOUNT {self.triggercount}\r\n"
        try:
            n = int(args[0])
        except ValueError:
            raise _Refused(f"E210 Wrong parameter {args[0]}") from None
        if not 0 <= n <= ENDLESS:
            raise _Refused("E211 Value out of range")
        self.triggercount = n
        if n == 0:
            self.remaining = 0  # stop triggering, end the output
        return ""

    def _cmd_TRIGGERSW(self, args):
        if self.trigger != "SOFTWARE":
            raise _Refused("E213 Trigger mode is not SOFTWARE")
        self.remaining = math.inf if self.triggercount == ENDLESS else float(self.triggercount)
        return ""

    def _cmd_RESETCNT(self, args):
        self.counter_offset = self.k
        self.t_offset = float(self.source.time_of(np.array([self.k]))[0])
        return ""

    def _cmd_BAUDRATE(self, args):
        if not args:
            return f"BAUDRATE {self.baudrate}\r\n"
        try:
            b = int(args[0])
        except ValueError:
            raise _Refused(f"E210 Wrong parameter {args[0]}") from None
        if not 9600 <= b <= 12_000_000:
            raise _Refused("E211 Value out of range")
        self.baudrate = b
        return ""

    def _cmd_RESET(self, args):
        self.echo, self.output, self.outadd = False, "RS422", []
        self.trigger, self.triggercount, self.remaining = "NONE", ENDLESS, 0
        return ""

    # ------------------------------------------------------------------ output stream
    def service(self, want_bytes: int = 0) -> None:
        """Produce the output due by now (realtime), or enough for ``want_bytes`` (fast)."""
        if self.dead:
            return
        due = self.source.k_due()
        if due is None:  # fast mode: make what the reader wants, at least the pending replies
            n = 0
            if self.active:
                need = max(0, want_bytes - len(self.out))
                n = math.ceil(need / (3 * self.width)) if need else 0
            if self._replies:
                n = max(n, self._replies[0][0] - self.k)
            due = self.k + min(max(n, 0), 1 << 16)
        self._advance(due)
        limit = self.source.k_limit()
        if self._replies and (not self.active or (limit is not None and self.k >= limit)):
            # nothing is streaming: replies cannot wait for measurements
            for _, reply in self._replies:
                self.out += reply
            self._replies.clear()

    def _flush_due_replies(self) -> bool:
        done = False
        while self._replies and self._replies[0][0] <= self.k:
            self.out += self._replies.pop(0)[1]
            done = True
        return done

    def _advance(self, k_end: int) -> None:
        dead = self.source.dead_at()
        if dead is not None and k_end >= dead:
            k_end = dead
        while self.k < k_end:
            target = k_end
            if self._replies:
                target = min(target, max(self._replies[0][0], self.k))
            k_before = self.k
            if target > self.k:
                self._emit(self.k, target)
            flushed = self._flush_due_replies()
            if self.k == k_before and not flushed:
                break
        self._flush_due_replies()
        if dead is not None and self.k >= dead:
            self.dead = True

    def _emit(self, k0: int, k1: int) -> None:
        """Measurements k0..k1-1: output them (when active) and move on."""
        if not self.active:
            if self.source.skips_when_idle:
                self.k = k1
            return
        counted = self.trigger == "SOFTWARE" and self.remaining != math.inf
        if counted:
            k1 = min(k1, k0 + int(self.remaining))
        limit = self.source.k_limit()
        if limit is not None:
            k1 = min(k1, limit)
        n = k1 - k0
        if n <= 0:
            return
        vals = self.source.values(k0, k1)
        ks = np.arange(k0, k1, dtype=np.int64)
        block = np.stack(self._columns(vals, ks), axis=1)
        keep = np.ones(n, dtype=bool)
        # baud limit: line_bits_per_byte bits per byte on the line
        bytes_per_block = 3 * block.shape[1]
        cap = self.baudrate / self.line_bits_per_byte / self.source.rate  # bytes per period
        if cap < bytes_per_block:
            budget = self._budget + cap * np.arange(1, n + 1)
            sent = np.floor(budget / bytes_per_block)
            prev = np.concatenate(([np.floor(self._budget / bytes_per_block)], sent[:-1]))
            keep = sent > prev
            self._budget = float(budget[-1] - bytes_per_block * sent[-1])
            after_skip = keep & ~np.concatenate(([not self._skipped], keep[:-1]))
            block[after_skip, 0] = TOO_MUCH_DATA
            self._skipped = not keep[-1]
        if self.faults.lose > 0:
            keep &= self.rng.random(n) >= self.faults.lose
        self.blocks_lost += int(n - np.count_nonzero(keep))
        block = block[keep]
        first = np.zeros(block.shape, dtype=bool)
        first[:, 0] = True
        data = encode_values(block.ravel(), first.ravel())
        if self.faults.garbage > 0 and block.shape[0]:
            hits = np.flatnonzero(self.rng.random(block.shape[0]) < self.faults.garbage)
            if hits.size:
                parts, last = [], 0
                for h in hits:
                    cut = (h + 1) * bytes_per_block
                    parts.append(data[last:cut])
                    g = self.rng.integers(0, 256, size=int(self.rng.integers(1, 9)),
                                          dtype=np.uint8).tobytes()
                    parts.append(g)
                    self.garbage_bytes += len(g)
                    last = cut
                parts.append(data[last:])
                data = b"".join(parts)
        self.out += data
        self.blocks_sent += int(block.shape[0])
        if counted:
            self.remaining -= n
        self.k = k1

    def _columns(self, vals: dict[str, np.ndarray], ks: np.ndarray) -> list[np.ndarray]:
        """The values of measurements ``ks``: the distance, then each additional output in
        block order (one array per 3-byte value)."""
        n = ks.size
        cols = [np.asarray(vals["dist"], dtype=np.int64)]
        for name in self.order:
            if name == "COUNTER":
                c = vals.get("counter")
                cols.append(c if c is not None else (ks - self.counter_offset) % (1 << 18))
            elif name == "TIMESTAMP":
                ts = vals.get("timestamp")
                if ts is None:
                    t = self.source.time_of(ks) - self.t_offset
                    ts = np.rint(t * 1e5).astype(np.int64) % (1 << 32)
                ts = np.asarray(ts, dtype=np.int64)
                cols += [ts & 0xFFFF, (ts >> 16) & 0xFFFF]
            elif name == "DIST_RAW":
                cols.append(np.minimum(cols[0], 65535))
            elif name == "SHUTTER":
                cols.append(np.full(n, 2000))
            elif name == "INTENSITY":
                cols.append(np.where(cols[0] > 65520, 0, 60000))
            elif name == "STATE":
                cols.append(np.zeros(n, dtype=np.int64))
        return cols

    def take(self, size: int) -> bytes:
        """Hand out up to ``size`` bytes of the output buffer."""
        data = bytes(self.out[:size])
        del self.out[:size]
        return data


class _Refused(Exception):
    pass


def _expect(args, allowed):
    if not args or args[0].upper() not in allowed:
        got = args[0] if args else ""
        raise _Refused(f"E210 Wrong parameter {got}, allowed {' | '.join(allowed)}")
