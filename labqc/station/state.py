"""The lot state of a rig session: a small JSON file in the lot folder, written atomically.

``rig-session.json`` records the plan, the spec and rig files (path and SHA-256) and every
attempt (specimen, number, file, outcome, verdict, reasons, notes). It is rewritten
(:func:`labqc.io.atomic.atomic_write_text`: complete or the previous version, never half)
after every attempt and action, so a session stopped by Ctrl-C, a closed terminal or a
crash is resumed by running ``labqc rig`` again on the same folder. QC ignores the file
(it is no trace file), and the folder ``excluded/`` where repeated shots are kept.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_write_text

__all__ = ["Attempt", "LotState", "STATE_NAME", "EXCLUDED_DIR", "KEPT", "load_state"]

STATE_NAME = "rig-session.json"
#: Sub-folder of the lot where a repeated shot's file is kept (QC does not search it).
EXCLUDED_DIR = "excluded"
#: Attempt outcomes whose file stays in the lot folder (counted towards the plan).
KEPT = ("kept",)
_OUTCOMES = ("kept", "excluded", "no file", "interrupted")
_VERSION = 1


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


@dataclass
class Attempt:
    """One firing of the rig (mutable while the session runs; stored as JSON).

    Attributes
    ----------
    specimen : str
    n : int
        Attempt number within the specimen (the file is ``<specimen>_<n>.h5``).
    file : str
        File name in the lot folder ("" if no file was written).
    outcome : {"kept", "excluded", "no file", "interrupted"}
        ``kept``: the file is in the lot folder; ``excluded``: moved to ``excluded/`` (a
        repeat, a fault or an interruption, kept, not deleted); ``no file``: nothing was
        recorded (a failed sensor check, an open interlock).
    verdict : str
        ``PASS``, ``FAIL``, ``REPEAT``, ``INCOMPLETE`` ("" until judged).
    reasons, notes : list of str
    excluded_why : str
        Why the file was moved to ``excluded/``.
    latency_s : float or None
        End of recording -> verdict [s].
    """

    specimen: str
    n: int
    file: str = ""
    outcome: str = "kept"
    verdict: str = ""
    reasons: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    excluded_why: str = ""
    latency_s: float | None = None
    utc: str = ""

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class LotState:
    """Everything a session needs to resume (see the module docstring)."""

    lot_dir: Path
    plan: dict[str, Any]
    spec: dict[str, str]
    rig: dict[str, str]
    attempts: list[Attempt] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    finished: bool = False
    started_utc: str = field(default_factory=utc_now)

    @property
    def path(self) -> Path:
        return self.lot_dir / STATE_NAME

    def kept(self, specimen: str) -> list[Attempt]:
        """The specimen's attempts whose file is in the lot folder, in order."""
        return [a for a in self.attempts if a.specimen == specimen and a.outcome in KEPT]

    def next_n(self, specimen: str) -> int:
        """The next attempt number (never re-used: a file name is never written twice)."""
        used = [a.n for a in self.attempts if a.specimen == specimen]
        n = max(used, default=0) + 1
        while (self.lot_dir / f"{specimen}_{n}.h5").exists() or (
                self.lot_dir / EXCLUDED_DIR / f"{specimen}_{n}.h5").exists():
            n += 1
        return n

    def exclude(self, att: Attempt, why: str) -> str:
        """Move the attempt's file (and its figures) to ``excluded/`` and mark it; returns
        the new relative path."""
        src = self.lot_dir / att.file
        dest_dir = self.lot_dir / EXCLUDED_DIR
        dest_dir.mkdir(exist_ok=True)
        if src.exists():
            src.replace(dest_dir / att.file)
        for extra in self.lot_dir.glob(f"{Path(att.file).stem}.*png"):
            extra.replace(dest_dir / extra.name)
        att.outcome, att.excluded_why = "excluded", why
        self.save()
        return f"{EXCLUDED_DIR}/{att.file}"

    def save(self) -> None:
        data = {"version": _VERSION, "plan": self.plan, "spec": self.spec, "rig": self.rig,
                "started_utc": self.started_utc, "updated_utc": utc_now(),
                "finished": self.finished, "skipped": list(self.skipped),
                "notes": list(self.notes), "attempts": [a.as_dict() for a in self.attempts]}
        atomic_write_text(self.path, json.dumps(data, indent=1, ensure_ascii=False) + "\n")


def load_state(lot_dir: str | Path) -> LotState | None:
    """The saved state of the lot folder, or None if it has none.

    Raises
    ------
    LabqcError
        The state file exists but is not one labqc rig wrote.
    """
    lot_dir = Path(lot_dir)
    path = lot_dir / STATE_NAME
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("version") != _VERSION:
            raise ValueError(f"version {data.get('version')!r}, expected {_VERSION}")
        attempts = [Attempt(**a) for a in data["attempts"]]
        for a in attempts:
            if a.outcome not in _OUTCOMES:
                raise ValueError(f"attempt outcome {a.outcome!r}")
        return LotState(lot_dir=lot_dir, plan=data["plan"], spec=data["spec"], rig=data["rig"],
                        attempts=attempts, skipped=list(data.get("skipped", [])),
                        notes=list(data.get("notes", [])), finished=bool(data["finished"]),
                        started_utc=data.get("started_utc", ""))
    except (ValueError, KeyError, TypeError) as exc:
        raise LabqcError(f"{path}: not a labqc rig session state ({exc}); move it away to "
                         "start a new session in this folder") from None
