"""Raw samples -> counter-checked sequence numbers, calibrated positions, validity.

Everything sensor-specific comes from the driver through the ``drivers.sensor.Sensor``
protocol: the counter's modulus, which raw values are errors, the counts -> reading scaling
and which values say "out of the measuring range". A *block* is a dict of equal-length
arrays (``seq``, ``distance``, ``counter``, ``timestamp``, ``position``, ``valid``, ``back``);
``counter``/``timestamp`` are None when the sensor does not output them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Converter", "GLITCH_GAP", "cat_blocks", "slice_block"]

GLITCH_GAP = 1000  #: counter steps accepted as a gap (lost samples) without looking ahead


class Converter:
    """Turns the sensor's samples into blocks, chunk after chunk, and keeps the counter's
    history: lost samples, glitches and jumps become ``faults`` (unwrapped counter, kind,
    text) for the trace file's fault log.

    Parameters
    ----------
    sensor : drivers.sensor.Sensor
        The driver (its ``measuring_range`` known, i.e. after ``identify``).
    rig : labqc.rig.Rig
        The rig: ``sensor.to_position`` turns readings [m] into sled positions [m], and
        ``sensor.sign`` says on which side of the measuring range the sled leaves it backward.
    has_counter : bool
        The samples carry the measurement counter (else samples are numbered as they come).
    """

    def __init__(self, sensor, rig, has_counter: bool):
        self.sensor = sensor
        self.to_position = rig.sensor.to_position
        self.back_side = -1 if rig.sensor.sign > 0 else 1  # moving back = reading falls (+1)
        self.modulus = int(sensor.counter_modulus)
        self.has_counter = has_counter
        self.prev: int | None = None  # unwrapped counter of the last accepted sample
        self.prev_raw: int | None = None
        self.index = 0  # samples seen, used when there is no counter
        self.lost = 0
        self.first_seq: int | None = None
        self.last_seq: int | None = None
        self.n_kept = 0
        self.faults: list[tuple[int | None, str, str]] = []  # (unwrapped counter, kind, text)

    def kept_lost(self) -> int:
        """Samples missing between the first and last written ones (counter gaps)."""
        if self.first_seq is None:
            return 0
        return int(self.last_seq - self.first_seq + 1 - self.n_kept)

    def kept(self, seq: np.ndarray) -> None:
        """Note that the samples numbered ``seq`` were written to the file."""
        if seq.size:
            if self.first_seq is None:
                self.first_seq = int(seq[0])
            self.last_seq = int(seq[-1])
            self.n_kept += int(seq.size)

    def process(self, s) -> dict[str, np.ndarray]:
        """One chunk of :class:`drivers.sensor.Samples` (not empty) as a block."""
        counts = s.counts.astype(np.int64)
        n = counts.size
        keep = np.ones(n, dtype=bool)
        if self.has_counter:
            seq = self._unwrap(s.counter.astype(np.int64), keep)[keep]
        else:
            seq = self.index + np.arange(n, dtype=np.int64)
            self.index += n
        counts = counts[keep]
        valid = ~np.asarray(self.sensor.is_error(counts), dtype=bool)
        reading = self.sensor.counts_to_m(counts)
        return {
            "seq": seq,
            "distance": counts.astype(np.uint32),
            "counter": None if s.counter is None else s.counter[keep].astype(np.uint32),
            "timestamp": None if s.timestamp is None else s.timestamp[keep].astype(np.uint32),
            "position": np.where(valid, self.to_position(reading), np.nan),
            "valid": valid,
            "back": np.asarray(self.sensor.out_of_range(counts)) == self.back_side,
        }

    def _lost(self, at: int, k: int, counter: int) -> None:
        self.lost += k
        self.faults.append((at, "lost", f"{k} sample(s) lost before counter {counter}"))

    def _unwrap(self, c: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Unwrapped counter of every sample; clears ``keep`` where a sample is a glitch."""
        prev, prev_raw = self.prev, self.prev_raw
        if prev is None:
            prev, prev_raw = int(c[0]) - 1, (int(c[0]) - 1) % self.modulus
        d = np.diff(np.concatenate(([prev_raw], c))) % self.modulus
        if not np.all((d >= 1) & (d <= GLITCH_GAP)):
            return self._unwrap_one_by_one(c, keep, prev, prev_raw)
        unwrapped = prev + np.cumsum(d)
        for g in np.flatnonzero(d > 1):
            self._lost(int(unwrapped[g]), int(d[g] - 1), int(c[g]))
        self.prev, self.prev_raw = int(unwrapped[-1]), int(c[-1])
        return unwrapped

    def _unwrap_one_by_one(self, c, keep, prev: int, prev_raw: int) -> np.ndarray:
        """The slow path, for chunks with a step outside 1..GLITCH_GAP: a sample out of
        sequence whose successor continues the sequence is a glitch (dropped); otherwise the
        counter jumped (the sequence goes on from there)."""
        n = c.size
        unwrapped = np.empty(n, dtype=np.int64)
        for i in range(n):
            di = (int(c[i]) - prev_raw) % self.modulus
            if not 1 <= di <= GLITCH_GAP:
                nxt = (int(c[i + 1]) - prev_raw) % self.modulus if i + 1 < n else None
                if nxt is not None and 1 <= nxt <= GLITCH_GAP + 1:
                    keep[i] = False
                    self.faults.append((prev, "glitch", f"block with counter {int(c[i])} "
                                        f"out of sequence, dropped"))
                    continue
                self.faults.append((prev, "counter", f"counter jumped from {prev_raw} to "
                                    f"{int(c[i])}"))
            elif di > 1:
                self._lost(prev + di, di - 1, int(c[i]))
            prev, prev_raw = prev + di, int(c[i])
            unwrapped[i] = prev
        self.prev, self.prev_raw = prev, prev_raw
        return unwrapped


def cat_blocks(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One block from several (in order)."""
    return {k: None if parts[0][k] is None else np.concatenate([p[k] for p in parts])
            for k in parts[0]}


def slice_block(block: dict[str, np.ndarray], sl: slice) -> dict[str, np.ndarray]:
    """Part of a block."""
    return {k: (None if v is None else v[sl]) for k, v in block.items()}
