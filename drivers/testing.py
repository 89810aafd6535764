"""Byte-level protocol testing without hardware, for the base install.

With the ``pymeasure`` extra, a driver's exchanges are best tested with PyMeasure's own
``pymeasure.test.expected_protocol`` and the instruments of
:mod:`drivers.frameworks.pymeasure` (``tests/test_pymeasure_drivers.py``): it is the tool
PyMeasure users know, it checks every exchange as a whole message, and it fails when the
block ends with an exchange not done or a reply not read. :class:`ExpectedPort` is kept as
the fallback the base install needs (CI runs without extras) and for what
``expected_protocol`` cannot express: a port that dies (``dead_after``) and a record of what
was sent (``sent``). It follows the same rules, so one list of exchanges serves both:

>>> from drivers.testing import ExpectedPort
>>> port = ExpectedPort([(b"GETINFO\\r\\n", b"Name: ILD1420-50\\r\\n->")])
>>> # ... drive a driver with ``port`` ...
>>> port.assert_done()

Each write must equal the next expected ``sent`` bytes exactly (whole messages, terminators
included); its ``reply`` bytes then become readable. A pair ``(None, data)`` is a message the
device sends on its own: a read with nothing left to give delivers it (as PyMeasure's
``ProtocolAdapter`` does). A read with nothing to give and no such pair returns ``b""`` (a
quiet line, like a serial port after its timeout). ``assert_done`` fails if an exchange was
not done or reply bytes were left unread. ``feed(data)`` queues bytes at once (the older way
of writing a device-initiated message).
"""

from __future__ import annotations

__all__ = ["ExpectedPort"]


class ExpectedPort:
    """A fake serial port that checks every byte the driver sends.

    Parameters
    ----------
    pairs : list of (bytes or None, bytes)
        The exchanges in order: what the driver sends, what the device answers; ``None`` as
        the first item for a message the device sends on its own.
    dead_after : int, optional
        After this many writes every write and every read with nothing buffered raises
        ``OSError`` (a pulled USB adapter).
    """

    def __init__(self, pairs: list[tuple[bytes | None, bytes]], *,
                 dead_after: int | None = None):
        self.pairs = list(pairs)
        self.sent: list[bytes] = []
        self._rx = bytearray()
        self.is_open = True
        self.baudrate = 921600
        self._dead_after = dead_after

    def feed(self, data: bytes) -> None:
        self._rx += data

    def write(self, data: bytes) -> int:
        data = bytes(data)
        if self._dead_after is not None and len(self.sent) >= self._dead_after:
            raise OSError("write failed: device disconnected")
        self.sent.append(data)
        if not self.pairs:
            raise AssertionError(f"unexpected write {data!r}: no more exchanges expected")
        if self.pairs[0][0] is None:
            raise AssertionError(f"sent {data!r} while the device was to send "
                                 f"{self.pairs[0][1]!r} on its own first")
        expected, reply = self.pairs.pop(0)
        if data != expected:
            raise AssertionError(f"sent {data!r}, expected {expected!r}")
        self._rx += reply
        return len(data)

    def _deliver(self) -> None:
        """Nothing buffered: the next device-initiated message, if that is what comes next."""
        if not self._rx and self.pairs and self.pairs[0][0] is None:
            self._rx += self.pairs.pop(0)[1]

    @property
    def in_waiting(self) -> int:
        return len(self._rx)

    def read(self, size: int = 1) -> bytes:
        if self._dead_after is not None and len(self.sent) >= self._dead_after and not self._rx:
            raise OSError("device reports readiness to read but returned no data")
        self._deliver()
        out = bytes(self._rx[:size])
        del self._rx[:size]
        return out

    def close(self) -> None:
        self.is_open = False

    def assert_done(self) -> None:
        """Fail if an exchange was not done or reply bytes were not read."""
        if self.pairs:
            raise AssertionError(f"{len(self.pairs)} expected exchange(s) not done; next: "
                                 f"{self.pairs[0][0]!r}")
        if self._rx:
            raise AssertionError(f"{len(self._rx)} reply byte(s) not read: "
                                 f"{bytes(self._rx[:40])!r}")
