"""Terminal output of ``labqc qc`` and ``labqc demo``: the verdict, the reasons, where files are."""

from __future__ import annotations

import sys
import time
from typing import Any

from labqc.qc.result import LotResult, display
from labqc.qc.spc import RULES
from labqc.qc.spec import MEASURED_QUANTITIES, MODEL_PARAMETERS

__all__ = ["qc_text", "demo_text", "progress_printer", "PLAIN_INTERVAL_S"]


def qc_text(r: LotResult) -> str:
    """A few lines: verdict, reasons, per-specimen values, output files."""
    lines = [f"lot        {r.lot_id} of {r.spec.name} ({r.spec.code}): {len(r.impacts)} trace "
             f"file(s), {sum(i.valid for i in r.impacts)} valid, {len(r.not_analysable)} not "
             f"analysable, {len(r.excluded)} excluded",
             f"verdict    {r.verdict.upper()}"]
    for reason in r.reasons:
        lines.append(f"  - {reason}")
    qs = [b.quantity for b in r.spec.measured]
    ident = r.spec.identification
    for s in r.specimens:
        vals = []
        for q in qs:
            vals.append(f"{q} {display(s.value(q), MEASURED_QUANTITIES[q][0])}")
        if ident is not None and s.identification is not None:
            for p in ident.parameter_names:
                vals.append(f"{p} {display(s.value(p), MODEL_PARAMETERS[ident.model][p])}")
        elif ident is not None:
            vals.append(f"identification {s.identification_status}")
        lines.append(f"specimen   {s.id:<6} {s.status.upper():<10} "
                     f"({s.n_valid}/{len(s.impacts)} valid) " + ", ".join(vals))
    if r.control:
        first = next(iter(r.control.values()))
        lines.append(f"control    {first.get('message') or first.get('status')}")
        for q, c in r.control.items():
            ch = c["chart"]
            here = [k for k, lab in enumerate(ch.labels) if lab == r.lot_id]
            flags = sorted({f for k in here for f in ch.flags[k]}) if ch.flags else []
            if flags:
                lines.append(f"           {q}: this lot breaks {', '.join(flags)} ("
                             + "; ".join(RULES.get(f, "range beyond its limit") for f in flags)
                             + ")")
    if r.notes:
        lines.append(f"notes      {len(r.notes)} (in the report and the JSON results)")
    t = r.provenance.get("timing", {})
    cl = r.provenance.get("cluster") or {}
    where = f"dask at {cl['scheduler']}" if cl.get("scheduler") else r.provenance.get("backend")
    total = t.get("total_s", float("nan"))
    report = t.get("report_s")
    if report is not None:  # the evaluation and the PDF, as the user waited for them
        lines.append(f"time       {total + report:.1f} s ({total:.1f} s evaluation on {where}, "
                     f"{r.provenance.get('workers')} worker(s); {report:.1f} s report)")
    else:
        lines.append(f"time       {total:.1f} s "
                     f"({where}, {r.provenance.get('workers')} worker(s))")
    for key in ("pdf", "json", "csv", "register"):
        if key in r.outputs:
            lines.append(f"{key:<10} {r.outputs[key]}")
    return "\n".join(lines)


def demo_text(d) -> str:
    """Where the demo put everything, the verdict, and the next commands to try."""
    r = d.qc
    lines = [f"rig file   {d.rig}", f"spec       {d.spec}",
             f"lot        {d.lot} ({len(d.traces)} trace files from the simulated rig, "
             f"{d.acquisition_s:.1f} s)", "", qc_text(r), "",
             "next:      labqc qc " + str(d.lot) + " --spec " + str(d.spec) + " --out "
             + str(d.folder / "again.pdf"),
             "           labqc analyse " + str(d.traces[0])]
    return "\n".join(lines)


#: Without a terminal, the longest time between two plain progress lines [s].
PLAIN_INTERVAL_S = 5.0


def progress_printer(enabled: bool = True, stream=None, terminal: bool | None = None):
    """``(callback(stage, done, total), finish())`` showing progress on stderr.

    On a terminal one line is rewritten in place (``\\r``, throttled to 5 per second).
    Otherwise (a redirected log, a pipe, CI) whole lines are written, no ``\\r``: one when
    a stage finishes and at most one every :data:`PLAIN_INTERVAL_S` seconds meanwhile.

    Parameters
    ----------
    enabled : bool
        False: show nothing.
    stream : file, optional
        Where to write (default ``sys.stderr`` at each call).
    terminal : bool, optional
        Force the terminal (True) or plain-line (False) form; default: ``stream.isatty()``.
    """
    state: dict[str, Any] = {"last": 0.0, "shown": False, "stage": None}

    def out():
        return stream if stream is not None else sys.stderr

    def is_tty() -> bool:
        if terminal is not None:
            return terminal
        try:
            return bool(out().isatty())
        except (AttributeError, ValueError):
            return False

    def show(stage: str, done: int, total: int) -> None:
        if not enabled:
            return
        now = time.monotonic()
        f = out()
        if is_tty():
            if done < total and now - state["last"] < 0.2:
                return
            state["last"], state["shown"] = now, True
            f.write(f"\r{stage:<15} {done}/{total}".ljust(40))
        else:
            new_stage = stage != state["stage"]
            if done < total and not new_stage and now - state["last"] < PLAIN_INTERVAL_S:
                return
            if done < total and new_stage:  # a stage's first line waits for some progress
                state["stage"], state["last"] = stage, now
                return
            state["last"], state["stage"] = now, stage
            f.write(f"{stage} {done}/{total}\n")
        f.flush()

    def finish() -> None:
        if state["shown"]:
            out().write("\n")
            out().flush()
            state["shown"] = False

    return show, finish
