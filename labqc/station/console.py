"""What the operator sees: status lines and prompts on stderr, one verdict per shot on stdout.

:class:`Console` is the ``out`` object of :class:`labqc.station.RigSession`: with ``as_json``
every record is one JSON object on one line of stdout (``type`` = ``shot``, ``refinement`` or
``lot``); otherwise :func:`record_text` prints a compact summary. Status lines (warming up,
firing, faults, figures) go to stderr, so stdout stays machine-readable.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any

from labqc._json import to_jsonable
from labqc.qc.result import display

__all__ = ["Console", "record_text", "FEATURES_SHOWN"]

#: Measured quantities on the summary line, in this order.
FEATURES_SHOWN = ("V", "u_max", "restitution", "peak_g", "energy_return", "t_contact")


def _show(value, unit: str, unc=None) -> str:
    txt = display(value, unit)
    if unc is not None and value is not None:
        u = display(unc, unit, digits=2).split(" ")[0]
        num, _, rest = txt.partition(" ")
        txt = f"{num} ± {u}" + (f" {rest}" if rest else "")
    return txt


def _features(feats: dict[str, Any]) -> str:
    parts = []
    for q in FEATURES_SHOWN:
        f = feats.get(q)
        if f and f.get("value") is not None:
            parts.append(f"{q} {_show(f['value'], f.get('unit', ''), f.get('uncertainty'))}")
    return "  ".join(parts)


def _parameters(params: dict[str, Any]) -> str:
    parts = []
    for k, p in params.items():
        lo, hi = (p.get("interval") or [None, None])[:2]
        unit = p.get("unit", "")
        band = f" [{display(lo, unit)} .. {display(hi, unit)}]" if lo is not None else ""
        parts.append(f"{k} {display(p.get('value'), unit)}{band}")
    return "  ".join(parts)


def _so_far(rec: dict[str, Any]) -> list[str]:
    """The specimen before its last shot: missing shots are expected, anything else is
    shown (a band already failing on the shots so far, an identification that failed)."""
    sid, status = rec["specimen"], rec["specimen_status"]
    others = [r for r in rec.get("specimen_reasons") or ()
              if not (r.startswith(f"specimen {sid}: ") and "valid impact(s); the spec "
                      "requires" in r)]
    if status == "pass" or (status == "incomplete" and not others):
        return [f"  specimen {sid} so far: nothing out of spec ({rec['shot'] or 0} of "
                f"{rec['of']} shots)"]
    return [f"  specimen {sid} so far: {status.upper()}"] + [f"    {r}" for r in others]


def record_text(rec: dict[str, Any]) -> str:
    """The compact text of one record (shot, refinement or lot)."""
    kind = rec.get("type")
    lines: list[str] = []
    if kind == "shot":
        name = rec["file"].rsplit("/", 1)[-1] if rec.get("file") else (
            f"{rec['specimen']}_{rec['attempt']} (no file)")
        shot = f"shot {rec['shot']}/{rec['of']}" if rec.get("shot") else "not counted"
        lat = rec.get("latency_s")
        lines.append(f"{rec['verdict']:<10} {name}  specimen {rec['specimen']} {shot}"
                     + (f"  (verdict {lat:.2f} s after the recording)" if lat is not None
                        else ""))
        feats = _features(rec.get("features") or {})
        if feats:
            lines.append(f"  measured   {feats}")
        rd = rec.get("recording")
        if rd and (rd.get("n_lost") or rd.get("n_invalid") or rd.get("status") != "complete"):
            lines.append(f"  recording  {rd['status']} ({rd['end_reason']}), {rd['n_samples']} "
                         f"samples, lost {rd['n_lost']}, invalid {rd['n_invalid']}")
        params = _parameters(rec.get("parameters") or {})
        if params:
            ver = rec.get("verification")
            vt = "" if ver is None else ("  verified" if ver["passed"] else
                                         f"  verification FAILED ({', '.join(ver['failed'])})")
            lines.append(f"  identified {params}{vt}")
        if rec.get("specimen_status") and not rec.get("specimen_complete"):
            lines.extend(_so_far(rec))
        for r in rec.get("reasons") or ():
            lines.append(f"  reason     {r}")
        for w in rec.get("warnings") or ():
            lines.append(f"  warning    {w}")
        if rec["verdict"] == "REPEAT":
            lines.append("  -> repeat this shot")
        if rec.get("refinement"):
            lines.append(f"  refinement {rec['refinement']}")
    elif kind == "refinement":
        name = rec["file"].rsplit("/", 1)[-1]
        lines.append(f"{rec['verdict']:<10} {name}  specimen {rec['specimen']} refined "
                     f"({rec['latency_s']:.1f} s after the recording)")
        params = _parameters(rec.get("parameters") or {})
        if params:
            lines.append(f"  refined    {params}")
        for r in rec.get("reasons") or ():
            lines.append(f"  reason     {r}")
    elif kind == "lot":
        lines.append(f"LOT {rec['lot']}: {rec['verdict']}  ({rec['counts']['files']} files, "
                     f"{rec['counts']['valid']} valid; as labqc qc judges {rec['lot_dir']})")
        for s in rec.get("specimens") or ():
            lines.append(f"  specimen {s['specimen']:<8} {s['status']:<10} {s['n_valid']} valid "
                         f"of {len(s['files'])} files")
        for r in rec.get("reasons") or ():
            lines.append(f"  reason     {r}")
        for e in rec.get("excluded") or ():
            lines.append(f"  kept aside {e['file']}: {e['why']}")
    else:
        lines.append(json.dumps(rec))
    return "\n".join(lines)


class Console:
    """Output of a rig session (see the module docstring).

    Parameters
    ----------
    as_json : bool
        One JSON object per record on stdout.
    quiet : bool
        No status lines and no live line.
    live : callable, optional
        ``live()`` -> ``(show(info), done())``: the one-line live display while recording
        (the acquisition's progress printer); default none.
    stdin, stdout, stderr : file objects, optional
    """

    def __init__(self, as_json: bool = False, quiet: bool = False,
                 live: Callable[[], tuple[Callable, Callable]] | None = None,
                 stdin=None, stdout=None, stderr=None):
        self.as_json, self.quiet = as_json, quiet
        self._live = live
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout
        self.stderr = stderr or sys.stderr
        self.records: list[dict[str, Any]] = []

    def status(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stderr, flush=True)

    def record(self, rec: dict[str, Any]) -> None:
        rec = to_jsonable(rec)
        self.records.append(rec)
        text = json.dumps(rec, ensure_ascii=False) if self.as_json else record_text(rec)
        print(text, file=self.stdout, flush=True)

    def live(self):
        if self._live is None or self.quiet:
            return (lambda _info: None), (lambda: None)
        return self._live()

    def ask(self, prompt: str) -> str | None:
        print(prompt, end="", file=self.stderr, flush=True)
        line = self.stdin.readline()
        if not line:
            print("", file=self.stderr, flush=True)
            return None
        return line.rstrip("\n")
