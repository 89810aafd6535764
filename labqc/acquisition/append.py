"""Writing converted blocks to the trace file, with the faults that lie inside them."""

from __future__ import annotations

from collections import Counter

import numpy as np

__all__ = ["append_block"]


def append_block(writer, blk: dict[str, np.ndarray], seq0: int, rate: float, conv,
                 error_codes) -> None:
    """Append a block; log the converter's pending faults and the error values in it.

    Parameters
    ----------
    writer : labqc.io.TraceWriter
    blk : block
        From :class:`labqc.acquisition.convert.Converter` (possibly cut).
    seq0 : int
        Sequence number of t = 0 (the first measurement after the pre-trigger buffer).
    rate : float
        Nominal rate [Hz]: t = (seq - seq0) / rate.
    conv : Converter
        Its faults up to the block's end are logged and cleared; its count of kept
        samples grows.
    error_codes : mapping
        The sensor's error values -> meaning.
    """
    seq = blk["seq"]
    lo, hi = (int(seq[0]), int(seq[-1])) if seq.size else (None, None)
    for c, kind, text in conv.faults:
        if c is None or (lo is not None and lo <= c <= hi):
            writer.fault((c - seq0) / rate if c is not None else None, kind, text)
    conv.faults.clear()
    if seq.size == 0:
        return
    bad = ~blk["valid"]
    if np.any(bad):
        for code, k in sorted(Counter(int(v) for v in blk["distance"][bad]).items()):
            first = int(seq[bad][blk["distance"][bad] == code][0])
            writer.fault((first - seq0) / rate, "error_value",
                         f"{k} x {code} ({error_codes.get(code, 'beyond the range')})")
    conv.kept(seq)
    writer.append(time=(seq - seq0) / rate, position=blk["position"],
                  valid=blk["valid"].astype(np.uint8), distance=blk["distance"],
                  counter=blk["counter"], timestamp=blk["timestamp"])
