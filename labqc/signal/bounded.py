"""Bounded analysis work: a trace sampled faster, or longer, than an impact analysis needs.

The analysis smooths with windows of fixed duration (the pilot: 10 ms; the automatic window
searches up to a fraction of the contact), so its work grows with the square of the sample
rate: 20 kHz 2.4 s, 50 kHz 8.5 s, 100 kHz 28 s for the same 0.23 s impact. The rule,
applied before the analysis (after cropping to ``t_start``/``t_end``):

* sampled at most at :data:`MAX_RATE` (25 kHz; the rig's laser: 1.2 kHz): analysed as
  recorded;
* faster: replaced by the means of blocks of ``q`` consecutive samples,
  ``q = ceil(rate / MAX_RATE)`` (a boxcar of at most 40 µs, far shorter than the 10 ms
  pilot window and a contact; the noise of a block mean is the sample noise / sqrt(q),
  which the analysis measures from the residuals as for any trace); a trailing part block
  is dropped;
* more than :data:`MAX_SAMPLES` samples after that (longer than 8 s at 25 kHz, 167 s at
  1.2 kHz): refused, naming the crop (``t_start``/``t_end``, ``--t-start``/``--t-end``)
  that lifts it.
"""

from __future__ import annotations

import math

import numpy as np

from labqc.errors import LabqcError
from labqc.trace import Trace

__all__ = ["MAX_SAMPLES", "MAX_RATE", "bound_trace"]

#: Most samples an analysis works on (after the reduction) [1].
MAX_SAMPLES = 200_000
#: Highest sample rate analysed as recorded; a faster trace is reduced to it [Hz].
MAX_RATE = 25e3


def bound_trace(trace, t_start: float | None = None, t_end: float | None = None
                ) -> tuple[Trace, tuple[str, ...]]:
    """The trace the analysis works on, cropped and reduced by the module's rule.

    Parameters
    ----------
    trace : labqc.trace.Trace
    t_start, t_end : float, optional
        Crop [s] (the analysis settings' ``t_start``/``t_end``).

    Returns
    -------
    trace : Trace
        The input when sampled at most at :data:`MAX_RATE`; else the block means (times: block means; positions: means of the valid samples; a block
        with no valid sample is invalid), same ``meta``.
    notes : tuple of str
        One warning saying what was done, or empty.

    Raises
    ------
    LabqcError
        More than :data:`MAX_SAMPLES` samples remain after the reduction.
    """
    t = np.asarray(trace.t, float)
    sel = slice(None)
    if t_start is not None or t_end is not None:
        i0 = 0 if t_start is None else int(np.searchsorted(t, t_start, side="left"))
        i1 = t.size if t_end is None else int(np.searchsorted(t, t_end, side="right"))
        sel = slice(i0, i1)
        t = t[sel]
    n = t.size
    if n < 2:
        return trace, ()  # the analysis says the crop leaves too little
    rate = (n - 1) / (t[-1] - t[0])
    q = max(1, math.ceil(rate / MAX_RATE * (1 - 1e-9)))
    if n // q > MAX_SAMPLES:
        raise LabqcError(
            f"the trace has {n} samples ({t[-1] - t[0]:.6g} s at {rate:.6g} Hz): more than "
            f"the {MAX_SAMPLES} an impact analysis works on (at most {MAX_RATE:g} Hz); crop "
            f"it to the impact with t_start/t_end (--t-start/--t-end)")
    if q == 1:
        return trace, ()
    m = (n // q) * q
    x = np.asarray(trace.x, float)[sel][:m]
    ok = (np.asarray(trace.valid, bool)[sel][:m] & np.isfinite(x)).reshape(-1, q)
    count = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        xb = np.where(ok, x.reshape(-1, q), 0.0).sum(axis=1) / count
    tb = t[:m].reshape(-1, q).mean(axis=1)
    reduced = Trace.from_arrays(tb, np.where(count > 0, xb, np.nan), valid=count > 0,
                                meta=dict(trace.meta))
    note = (f"the trace has {n} samples at {rate:.6g} Hz; analysed as the means of blocks of "
            f"{q} samples ({rate / q:.6g} Hz, {reduced.t.size} samples): a trace sampled "
            f"faster than {MAX_RATE:g} Hz is reduced to it")
    return reduced, (note,)
