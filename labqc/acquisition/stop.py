"""The stop rule: where, on the data, the recording of a shot ends.

The rebound is the first sample that is ``settle_distance_m`` behind the furthest position
reached, once the sled has moved that far forward from rest, or that says the sled left the
measuring range backward. Recording goes on ``post_rebound_s`` after it, at most
``max_duration_s`` after FIRE. The decision depends on the samples only (not on the wall
clock or on how they were chunked), so a replay of the kept samples stops at the same one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["StopRule"]


class StopRule:
    """Decides, chunk by chunk, where the recording ends.

    Parameters
    ----------
    x_rest : float
        Sled position at rest before FIRE [m].
    settings : AcquisitionSettings
        ``settle_distance_m``, ``post_rebound_s``, ``max_duration_s``.
    """

    def __init__(self, x_rest: float, settings):
        self.x_rest = x_rest
        self.s = settings
        self.x_max = -math.inf
        self.t_rebound: float | None = None
        self.reason = ""

    @property
    def rebound_seen(self) -> bool:
        """A rebound was found within the recording's longest duration."""
        return self.t_rebound is not None and self.t_rebound <= self.s.max_duration_s

    def cut(self, t: np.ndarray, x: np.ndarray, valid: np.ndarray, back: np.ndarray,
            rate: float) -> int | None:
        """Index (into this chunk) of the first sample *not* to keep, or None to go on.

        Parameters
        ----------
        t, x : arrays
            Times since FIRE [s] and positions [m] of the chunk's samples.
        valid, back : bool arrays
            Real measurements; values saying the sled left the measuring range backward.
        rate : float
            Nominal rate [Hz]: the last sample kept is measurement number
            floor(t_stop·rate) after t = 0, and the recording ends as soon as that sample (or
            a later one) has arrived.
        """
        s = self.s
        if self.t_rebound is None and t.size:
            xv = np.where(valid, x, -np.inf)
            runmax = np.maximum.accumulate(np.concatenate(([self.x_max], xv)))[1:]
            moved = runmax > self.x_rest + s.settle_distance_m
            behind = valid & (x < runmax - s.settle_distance_m)
            dep = np.flatnonzero(moved & (behind | back))
            if dep.size:
                self.t_rebound = float(t[dep[0]])
            self.x_max = float(runmax[-1])
        if self.rebound_seen:
            t_stop = min(self.t_rebound + s.post_rebound_s, s.max_duration_s)
            self.reason = ("rebound settled" if t_stop < s.max_duration_s else
                           f"timeout: {s.max_duration_s:g} s after FIRE (rebound seen)")
        else:
            t_stop = s.max_duration_s
            self.reason = f"timeout: no rebound within {s.max_duration_s:g} s after FIRE"
        k_last = math.floor(t_stop * rate + 1e-9)
        k = np.rint(t * rate).astype(np.int64)
        if not k.size or k[-1] < k_last:
            return None
        return int(np.searchsorted(k, k_last, side="right"))
