"""The plan of a rig session: which lot, who fires, which specimens, how many shots.

A plan file (``labqc rig --plan PLAN.toml``) runs the session without questions::

    lot = "2026-117"              # lot ID, stored in every trace file
    operator = "A. Tester"        # stored in every trace file
    specimens = ["S1", "S2", "S3"]
    shots_per_specimen = 3        # valid shots wanted per specimen (1..1000)
    max_repeats = 2               # optional: a shot needing repeat is fired again at most
                                  # this often (0..100, default 2); then the session goes on

    [sim]                         # optional, sim:// ports only (fault rehearsal): extra
    "S1_2" = "disconnect=0.1"     # sim:// options for one attempt, named by its file stem

Without a plan, :func:`interactive_plan` builds the same object from the command's options
and the spec's sampling (specimens ``S1..Sn``, ``impacts_per_specimen`` shots each).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from labqc._toml import read_limited
from labqc.errors import LabqcError

__all__ = ["Plan", "load_plan", "parse_plan", "interactive_plan", "SPECIMEN_ID_RE"]

#: Allowed specimen IDs: they become file names ``<specimen>_<n>.h5``.
SPECIMEN_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9.-]{0,63}$")
_KEYS = {"lot", "operator", "specimens", "shots_per_specimen", "max_repeats", "sim"}
_SIM_KEY_RE = re.compile(r"^(?P<specimen>.+)_(?P<n>\d+)$")


@dataclass(frozen=True)
class Plan:
    """What a rig session is to fire.

    Attributes
    ----------
    lot : str
        Lot ID (stored in every trace file as ``lot_id``).
    operator : str
        Operator name (stored as ``operator``).
    specimens : tuple of str
        Specimen IDs in firing order.
    shots_per_specimen : int
        Valid shots wanted per specimen.
    max_repeats : int
        Plan mode: how often a shot that needs repeating is fired again before the session
        moves on (the last attempt is then left in the lot for QC to judge).
    sim : dict
        ``{"S1_2": "disconnect=0.1"}``: extra ``sim://`` options for one attempt (file stem).
    source : str
        Where the plan came from (file path, or ``options``).
    interactive : bool
        The operator is asked before every shot (no plan file).
    """

    lot: str
    operator: str
    specimens: tuple[str, ...]
    shots_per_specimen: int
    max_repeats: int = 2
    sim: dict[str, str] = field(default_factory=dict)
    source: str = "options"
    interactive: bool = False

    def __post_init__(self):
        src = self.source
        if not isinstance(self.lot, str) or not self.lot.strip():
            raise LabqcError(f"{src}: lot must be a non-empty string, got {self.lot!r}")
        if not isinstance(self.operator, str):
            raise LabqcError(f"{src}: operator must be a string, got {self.operator!r}")
        if not self.specimens:
            raise LabqcError(f"{src}: specimens must list at least one specimen ID")
        for s in self.specimens:
            if not isinstance(s, str) or not SPECIMEN_ID_RE.match(s):
                raise LabqcError(f"{src}: specimen ID {s!r} is not allowed: 1-64 letters, "
                                 "digits, '.' or '-', starting with a letter or digit (it "
                                 "becomes the file name <specimen>_<n>.h5)")
        if len(set(self.specimens)) != len(self.specimens):
            raise LabqcError(f"{src}: specimens lists a specimen twice: {list(self.specimens)}")
        for name, v, hi in (("shots_per_specimen", self.shots_per_specimen, 1000),
                            ("max_repeats", self.max_repeats, 100)):
            lo = 1 if name == "shots_per_specimen" else 0
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise LabqcError(f"{src}: {name} must be an integer in [{lo}, {hi}], got {v!r}")
        for key, opts in self.sim.items():
            m = _SIM_KEY_RE.match(str(key))
            if not m or m.group("specimen") not in self.specimens:
                raise LabqcError(f"{src}: [sim] key {key!r} must name an attempt "
                                 "<specimen>_<n> of a planned specimen, e.g. \"S1_2\"")
            if not isinstance(opts, str) or not opts or opts.startswith(("?", "&")):
                raise LabqcError(f"{src}: [sim] {key} must be sim:// options like "
                                 f"\"disconnect=0.1\" (no leading ? or &), got {opts!r}")

    def as_dict(self) -> dict:
        return {"lot": self.lot, "operator": self.operator, "specimens": list(self.specimens),
                "shots_per_specimen": self.shots_per_specimen, "max_repeats": self.max_repeats,
                "sim": dict(self.sim), "source": self.source, "interactive": self.interactive}

    @classmethod
    def from_dict(cls, d: dict) -> Plan:
        """The inverse of :meth:`as_dict` (a resumed session's stored plan)."""
        return cls(lot=d["lot"], operator=d["operator"], specimens=tuple(d["specimens"]),
                   shots_per_specimen=d["shots_per_specimen"], max_repeats=d["max_repeats"],
                   sim=dict(d.get("sim") or {}), source=d.get("source", "state file"),
                   interactive=bool(d.get("interactive", False)))


def parse_plan(text: str, source: str = "<plan>") -> Plan:
    """Validate plan TOML text (layout in the module docstring).

    Raises
    ------
    LabqcError
        Not TOML, an unknown key, a missing or bad value (the message names the key and
        what is allowed).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LabqcError(f"{source}: not valid TOML ({exc})") from None
    bad = sorted(set(data) - _KEYS)
    if bad:
        raise LabqcError(f"{source}: unknown key {bad[0]!r}; allowed: {', '.join(sorted(_KEYS))}")
    for key in ("lot", "specimens", "shots_per_specimen"):
        if key not in data:
            raise LabqcError(f"{source}: missing key {key!r} (a plan needs lot, specimens, "
                             "shots_per_specimen; operator is optional)")
    specimens = data["specimens"]
    if not isinstance(specimens, list):
        raise LabqcError(f"{source}: specimens must be a list of IDs like [\"S1\", \"S2\"], "
                         f"got {specimens!r}")
    sim = data.get("sim", {})
    if not isinstance(sim, dict):
        raise LabqcError(f"{source}: sim must be a table [sim] of \"<specimen>_<n>\" = "
                         "\"options\"")
    return Plan(lot=data["lot"], operator=data.get("operator", ""), specimens=tuple(specimens),
                shots_per_specimen=data["shots_per_specimen"],
                max_repeats=data.get("max_repeats", 2), sim=dict(sim), source=source)


def load_plan(path: str | Path) -> Plan:
    """Load a plan file (see :func:`parse_plan`)."""
    raw = read_limited(path, "plan file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LabqcError(f"{path}: not a UTF-8 text file") from None
    return parse_plan(text, source=str(path))


def interactive_plan(lot: str, operator: str, specimens: list[str] | None,
                     shots: int | None, sampling) -> Plan:
    """The plan of an interactive session: the options, else the spec's ``sampling``
    (:class:`labqc.qc.Sampling`: ``S1..S<specimens>``, ``impacts_per_specimen`` shots)."""
    ids = tuple(specimens) if specimens else tuple(f"S{k + 1}" for k in range(
        sampling.specimens))
    return Plan(lot=lot, operator=operator, specimens=ids,
                shots_per_specimen=shots if shots is not None else sampling.impacts_per_specimen,
                max_repeats=0, source="options", interactive=True)
