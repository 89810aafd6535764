"""At the rig: one warm process runs a lot, every shot's verdict right after the rebound.

``plan`` (:class:`Plan`, :func:`load_plan`: lot, operator, specimens, shots per specimen),
``session`` (:class:`RigSession`: warm-up, the shot loop, operator actions, faults, background
refinement, the lot verdict), ``judge`` (verdicts by ``labqc qc``'s own evaluation), ``state``
(the lot state file, resume), ``console`` (what is printed), ``plot`` (a PNG per shot).
The command is ``labqc rig`` (``docs/guide-rig.md``).
"""

from labqc.station.plan import Plan, interactive_plan, load_plan, parse_plan
from labqc.station.session import RigSession, SessionConfig

__all__ = ["Plan", "load_plan", "parse_plan", "interactive_plan", "RigSession",
           "SessionConfig"]
