"""The in-memory displacement trace shared by acquisition, files and analysis."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from labqc.errors import LabqcError

__all__ = ["Trace"]


@dataclass(frozen=True, eq=False)
class Trace:
    """A sled-position record.

    Attributes
    ----------
    t : ndarray
        Sample times [s], strictly increasing (not necessarily uniform).
    x : ndarray
        Calibrated sled position [m], increasing toward the specimen. Invalid samples
        (sensor error values, dropouts) may hold NaN; ``valid`` says which are good.
    valid : ndarray of bool
        True where the sample is a real measurement.
    meta : dict
        Provenance and context: source file and hash, rig/calibration, sensor info,
        specimen/lot/operator, software version, fault log. Free-form, JSON-able values.
    """

    t: np.ndarray
    x: np.ndarray
    valid: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, t, x, valid=None, meta: dict[str, Any] | None = None) -> Trace:
        """Build a validated trace from time [s] and position [m] arrays.

        Non-finite positions are marked invalid. Raises :class:`LabqcError` when the
        arrays differ in length, are not 1-D, hold fewer than 2 samples, or when the
        times are not finite and strictly increasing.
        """
        t = np.array(t, dtype=float)  # copies: the trace owns read-only data
        x = np.array(x, dtype=float)
        if t.ndim != 1 or x.ndim != 1:
            raise LabqcError("trace time and position must be 1-D arrays")
        if t.shape != x.shape:
            raise LabqcError(
                f"trace time and position differ in length ({t.size} vs {x.size} samples)"
            )
        if t.size < 2:
            raise LabqcError(f"trace too short: {t.size} samples, at least 2 are needed")
        if not np.all(np.isfinite(t)):
            raise LabqcError("trace timestamps must all be finite numbers")
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise LabqcError(
                f"trace timestamps must increase strictly; sample {i + 1} "
                f"(t={float(t[i + 1]):.9g} s) does not follow t={float(t[i]):.9g} s"
            )
        ok = np.isfinite(x)
        if valid is not None:
            valid = np.asarray(valid, dtype=bool)
            if valid.shape != x.shape:
                raise LabqcError("trace validity mask must have one entry per sample")
            ok &= valid
        t.setflags(write=False)
        x.setflags(write=False)
        ok.setflags(write=False)
        return cls(t=t, x=x, valid=ok, meta=dict(meta or {}))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def sample_rate(self) -> float:
        """Median sampling rate [Hz]."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def complete(self) -> bool:
        """False when the file says the recording did not finish normally.

        ``meta["complete"]`` if the reader set it, else ``meta["status"]`` (``complete``,
        ``incomplete`` or ``recording``, see ``docs/trace-format.md``); a trace without
        either (a bare CSV, arrays) counts as complete: nothing says otherwise.
        """
        c = self.meta.get("complete")
        if isinstance(c, bool):
            return c
        return self.meta.get("status") in (None, "", "complete")

    @property
    def end_reason(self) -> str:
        """Why the recording ended (``meta["end_reason"]``; "" if unknown)."""
        return str(self.meta.get("end_reason") or "")

    @property
    def acquisition_id(self) -> str:
        """The acquisition's identity: ``meta["acquisition_id"]`` (written by
        ``labqc acquire``; an export keeps it in ``meta["meta"]``), "" if the trace has
        none."""
        aid = self.meta.get("acquisition_id")
        inner = self.meta.get("meta")
        if not aid and isinstance(inner, dict):
            aid = inner.get("acquisition_id")
        return str(aid or "")

    def samples_sha256(self) -> str:
        """SHA-256 (hex) of the samples: the times [s] and the positions [m] as little-endian
        float64, invalid samples as one canonical NaN. Two traces with the same samples have
        the same hash whatever their files' attributes (copies, replays, re-exports)."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.t, dtype="<f8").tobytes())
        x = np.where(self.valid, self.x, np.nan)
        h.update(np.ascontiguousarray(x, dtype="<f8").tobytes())
        return h.hexdigest()
