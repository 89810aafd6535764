"""Binary value format of optoNCDT ILD1420-class sensors: encoding, vectorised stream decoding.

Every output value is 18 bits sent as three bytes, L, M, H, whose two top bits say which byte
of a value they are (from the maker's public ILD1420 manual, "Measurement Data Format")::

    L-byte  0 0 D5  D4  D3  D2  D1  D0
    M-byte  0 1 D11 D10 D9  D8  D7  D6
    H-byte  1 F D17 D16 D15 D14 D13 D12

F = 0 marks the first value of an output block (the distance), F = 1 each additional value
(counter, timestamp words, ...) that follows it in the block. Distances use 16 bits; error
values and the 18-bit counter use D16 and D17 too.

Because an ASCII byte is never >= 0x80 it can never be an H-byte, so ASCII command replies that
the sensor interleaves *between* values can be told apart from values; bytes that are not part
of a complete, well-formed block are handed back as "text" (replies, or garbage to be dropped).
A decoder that has lost its place resynchronises on the next L, M, H pattern.

Unverified on hardware (stated, not hidden): the meaning of F as *the* first-value flag (the
manual's footnote numbers the bit as "bit 7"; we read it as the bit after the H marker, which is
the only one left); the order of additional values (we take the order that ``GETOUTINFO_RS422``
reports, defaulting to the order of the ``OUTADD_RS422`` keyword list); that a timestamp is two
values, low word first; and that replies are only ever inserted between whole values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ERROR_CODES",
    "RAW_MAX",
    "RAW_RANGE_START",
    "RAW_RANGE_END",
    "FRAME_BYTES",
    "encode_values",
    "encode_blocks",
    "decode_frames",
    "counts_to_mm",
    "counts_to_m",
    "m_to_counts",
    "is_error",
    "range_side",
    "COUNTER_MODULUS",
    "BEFORE_RANGE",
    "AFTER_RANGE",
    "SCALING",
    "StreamDecoder",
    "DecodedBlocks",
]

FRAME_BYTES = 3
RAW_MAX = 65520  #: largest distance count (end of the reserve after the range)
RAW_RANGE_START = 643  #: counts below are the reserve before the measuring range
RAW_RANGE_END = 64877  #: counts above are the reserve after the measuring range
COUNTER_MODULUS = 1 << 18  #: the measurement counter has 18 bits
SCALING = "d = (1.02*x/65520 - 0.01)*MR"  #: counts x -> distance d, MR the measuring range

#: Error values sent in place of a distance (ILD1420 manual, "Additional information
#: transmitted in the distance value").
ERROR_CODES: dict[int, str] = {
    262075: "too much data for the selected baud rate",
    262076: "no peak available",
    262077: "peak before the measuring range",
    262078: "peak after the measuring range",
    262080: "measurement value cannot be calculated",
    262081: "peak too large",
    262082: "laser is off",
}
BEFORE_RANGE = 262077  #: the error value "peak before the measuring range"
AFTER_RANGE = 262078  #: the error value "peak after the measuring range"
_ERROR_MIN = min(ERROR_CODES)


def is_error(counts) -> np.ndarray:
    """True where a distance value is not a distance (an error value or beyond 65520)."""
    return np.asarray(counts) > RAW_MAX


def range_side(counts) -> np.ndarray:
    """-1 where a value is "peak before the measuring range", +1 "after", else 0 (int8)."""
    c = np.asarray(counts)
    return ((c == AFTER_RANGE).astype(np.int8) - (c == BEFORE_RANGE).astype(np.int8))


def counts_to_mm(counts, measuring_range_mm: float, *, mastered: bool = False) -> np.ndarray:
    """Distance [mm] from raw counts: d = (1.02·x/65520 − 0.01)·MR (mastered: − 0.51).

    Error values (x > 65520) become NaN.
    """
    x = np.asarray(counts, dtype=np.float64)
    d = (1.02 * x / RAW_MAX - (0.51 if mastered else 0.01)) * measuring_range_mm
    return np.where(x > RAW_MAX, np.nan, d)


def counts_to_m(counts, measuring_range_m: float) -> np.ndarray:
    """Distance [m] from raw counts (error values become NaN); MR in metres."""
    return counts_to_mm(counts, measuring_range_m)


def m_to_counts(distance_m, measuring_range_m: float) -> np.ndarray:
    """Inverse scaling, rounded to the nearest count: x = (d/MR + 0.01)·65520/1.02.

    Values outside [0, 65520] are *not* clipped here; the caller decides which error value a
    distance outside the sensor's reach becomes.
    """
    d = np.asarray(distance_m, dtype=np.float64)
    return np.rint((d / measuring_range_m + 0.01) * RAW_MAX / 1.02).astype(np.int64)


def encode_values(values, first) -> bytes:
    """Encode 18-bit values as L, M, H byte triples.

    Parameters
    ----------
    values : array of int
        Values in [0, 2**18).
    first : array of bool
        True for the first value of a block (F = 0), False for an additional value (F = 1).
    """
    v = np.asarray(values, dtype=np.uint32)
    if v.size and int(v.max()) >= 1 << 18:
        raise ValueError("values must fit in 18 bits")
    f = np.broadcast_to(np.asarray(first, dtype=bool), v.shape)
    out = np.empty((v.size, 3), dtype=np.uint8)
    out[:, 0] = v & 0x3F
    out[:, 1] = 0x40 | ((v >> 6) & 0x3F)
    out[:, 2] = 0x80 | np.where(f, 0, 0x40) | ((v >> 12) & 0x3F)
    return out.tobytes()


def encode_blocks(columns: list[np.ndarray]) -> bytes:
    """Encode blocks of values: ``columns[0]`` the distances, the rest the additional values
    in output order (each array one entry per block)."""
    cols = [np.asarray(c, dtype=np.uint32) for c in columns]
    n = cols[0].size
    vals = np.empty((n, len(cols)), dtype=np.uint32)
    for j, c in enumerate(cols):
        vals[:, j] = c
    first = np.zeros((n, len(cols)), dtype=bool)
    first[:, 0] = True
    return encode_values(vals.ravel(), first.ravel())


def decode_frames(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All well-formed L, M, H triples in a byte array.

    Returns
    -------
    starts : int array
        Byte offsets of the triples (never overlapping: a triple's M-byte cannot start one).
    values : uint32 array
        18-bit values.
    first : bool array
        True where F = 0 (first value of a block).
    """
    b = np.asarray(buf, dtype=np.uint8)
    if b.size < 3:
        return np.empty(0, np.int64), np.empty(0, np.uint32), np.empty(0, bool)
    c = b >> 6
    ok = (c[:-2] == 0) & (c[1:-1] == 1) & (c[2:] >= 2)
    starts = np.flatnonzero(ok)
    b0 = b[starts].astype(np.uint32)
    b1 = b[starts + 1].astype(np.uint32)
    b2 = b[starts + 2].astype(np.uint32)
    values = (b0 & 0x3F) | ((b1 & 0x3F) << 6) | ((b2 & 0x3F) << 12)
    first = (b2 & 0x40) == 0
    return starts, values, first


@dataclass(frozen=True)
class DecodedBlocks:
    """Blocks decoded from one chunk of the stream.

    Attributes
    ----------
    values : uint32 array, shape (n, width)
        Column 0 the distance counts, then the additional values in output order.
    text : bytes
        Bytes that belong to no complete block (ASCII replies, garbage), in stream order.
    discarded : int
        How many of the ``text`` bytes are not printable ASCII (garbage seen, bytes >= 0x80
        or control characters other than CR/LF).
    resyncs : int
        Number of places where the decoder skipped bytes to find the next block.
    """

    values: np.ndarray
    text: bytes
    discarded: int
    resyncs: int

    @property
    def n(self) -> int:
        return int(self.values.shape[0])


_PRINTABLE = np.zeros(256, dtype=bool)
_PRINTABLE[0x20:0x7F] = True
_PRINTABLE[[0x0A, 0x0D]] = True


class StreamDecoder:
    """Incremental decoder of an output stream of blocks of ``width`` values.

    ``feed(data)`` decodes every complete block in the bytes seen so far and keeps back a tail
    that may be the beginning of a block; ``flush()`` releases that tail as text (call it when
    the line has gone quiet, so a final ``->`` prompt is not held back).

    The work is vectorised with numpy (no Python loop over bytes).
    """

    def __init__(self, width: int = 1):
        if width < 1:
            raise ValueError("block width must be >= 1 value")
        self.width = int(width)
        self._tail = np.empty(0, dtype=np.uint8)

    @property
    def block_bytes(self) -> int:
        return FRAME_BYTES * self.width

    @property
    def tail(self) -> bytes:
        return self._tail.tobytes()

    def _empty(self, text: bytes = b"") -> DecodedBlocks:
        discarded = int(np.count_nonzero(~_PRINTABLE[np.frombuffer(text, np.uint8)]))
        return DecodedBlocks(np.empty((0, self.width), np.uint32), text, discarded, 0)

    def flush(self) -> bytes:
        """Release the held-back tail as text."""
        t = self._tail.tobytes()
        self._tail = np.empty(0, dtype=np.uint8)
        return t

    def flush_prompt(self) -> bytes:
        """Release a held-back ``>`` (the end of a ``->`` prompt on a quiet line) as text."""
        if self._tail.size and self._tail[0] == 0x3E:
            self._tail = self._tail[1:].copy()
            return b">"
        return b""

    def feed(self, data: bytes) -> DecodedBlocks:
        """Decode ``data`` appended to the held-back tail."""
        new = np.frombuffer(data, dtype=np.uint8)
        buf = np.concatenate((self._tail, new)) if self._tail.size else new
        n = buf.size
        w = self.width
        blen = FRAME_BYTES * w
        starts, values, first = decode_frames(buf)
        nf = starts.size
        if nf >= w:
            # a block: a first-value frame, then w-1 additional frames packed right after it
            m = nf - w + 1
            ok = first[:m].copy()
            for k in range(1, w):
                ok &= ~first[k : k + m]
                ok &= starts[k : k + m] == starts[:m] + FRAME_BYTES * k
            bidx = np.flatnonzero(ok)
        else:
            bidx = np.empty(0, np.int64)
        if bidx.size:
            bstart = starts[bidx]
            vals = np.empty((bidx.size, w), dtype=np.uint32)
            for k in range(w):
                vals[:, k] = values[bidx + k]
            last_end = int(bstart[-1]) + blen
        else:
            bstart = np.empty(0, np.int64)
            vals = np.empty((0, w), np.uint32)
            last_end = 0
        # hold back the shortest tail that could still grow into a block
        keep_from = max(last_end, n - (blen - 1))
        keep_from = self._prefix_start(buf, keep_from, last_end)
        if (bidx.size * w == nf and keep_from == FRAME_BYTES * nf
                and (nf == 0 or int(starts[-1]) == FRAME_BYTES * (nf - 1))):
            # the common case: nothing but whole blocks back to back (no text, no garbage)
            self._tail = buf[keep_from:].copy()
            return DecodedBlocks(vals, b"", 0, 0)
        # bytes of all well-formed frames (in blocks or orphaned) are not text: ASCII never
        # forms a frame, so this separates replies from values exactly; orphans are dropped
        covered = np.zeros(n, dtype=bool)
        for k in range(FRAME_BYTES):
            covered[starts + k] = True
        covered[keep_from:] = True
        gap_idx = np.flatnonzero(~covered)
        gap_bytes = buf[gap_idx]
        text = gap_bytes.tobytes()
        bad_pos = gap_idx[~_PRINTABLE[gap_bytes]]
        in_block = np.zeros(nf, dtype=bool)
        for k in range(w):
            in_block[bidx + k] = True
        orphan = starts[~in_block & (starts < keep_from)]
        discarded = int(bad_pos.size) + FRAME_BYTES * int(orphan.size)
        # a resync: a stretch between two blocks in which bytes had to be skipped
        resyncs = 0
        if discarded:
            skipped = np.concatenate((bad_pos, orphan))
            resyncs = int(np.unique(np.searchsorted(bstart, skipped)).size)
        self._tail = buf[keep_from:].copy()
        return DecodedBlocks(vals, text, discarded, resyncs)

    def _prefix_start(self, buf: np.ndarray, lo: int, last_end: int) -> int:
        """Smallest i >= lo such that buf[i:] is a prefix of a well-formed block."""
        n = buf.size
        blen = FRAME_BYTES * self.width
        for i in range(max(lo, last_end), n):
            seg = buf[i:]
            if seg.size >= blen:
                continue
            if _is_block_prefix(seg, self.width):
                return i
        return n


def _is_block_prefix(seg: np.ndarray, width: int) -> bool:
    for j, byte in enumerate(seg.tolist()):
        pos = j % 3
        cls = byte >> 6
        if pos == 0 and cls != 0:
            return False
        if pos == 1 and cls != 1:
            return False
        if pos == 2:
            if cls < 2:
                return False
            is_first = (byte & 0x40) == 0
            if is_first != (j // 3 == 0):
                return False
    return True
