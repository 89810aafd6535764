"""What a recorded shot gives back (:class:`AcquisitionResult`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["AcquisitionResult"]


@dataclass(frozen=True)
class AcquisitionResult:
    """What :func:`labqc.acquisition.acquire` recorded.

    Attributes
    ----------
    path : Path
        The trace file.
    status : str
        ``complete`` (always, when ``acquire`` returns; failures raise).
    end_reason : str
        ``rebound settled``, ``timeout ...``.
    n_samples, n_lost, n_invalid : int
        Samples written, samples lost on the line (counter gaps), invalid samples (error
        values).
    sample_rate : float
        Nominal rate [Hz].
    fire_index : int
        Index of the first sample after the pre-trigger buffer (t = 0).
    contact : dict or None
        Quick-look contact detection (``t_start``, ``t_end``, ``x_max``, ``V_in``,
        ``V_out``, ``method``).
    quicklook : Path or None
        The figure beside the file.
    resyncs, discarded_bytes : int
        Decoder statistics (garbage on the line).
    sensor : dict
        The sensor's identification fields.
    """

    path: Path
    status: str
    end_reason: str
    n_samples: int
    n_lost: int
    n_invalid: int
    sample_rate: float
    fire_index: int
    contact: dict[str, Any] | None
    quicklook: Path | None
    resyncs: int
    discarded_bytes: int
    sensor: dict[str, str] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The result as a JSON-able dict (paths as text)."""
        d = asdict(self)
        d["path"] = str(self.path)
        d["quicklook"] = str(self.quicklook) if self.quicklook else None
        return d
