"""The printed time of `labqc qc` includes the report (issue 17: it was left out)."""

from __future__ import annotations

import re

from labqc.qc import run_qc
from labqc.qc.console import qc_text
from labqc.qc.synthetic import write_synthetic_lot
from tests.test_qc_baseline import SPEC


def test_printed_time_is_evaluation_plus_report(tmp_path):
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="T1")
    res = run_qc(lot, SPEC, out=tmp_path / "r.pdf", register="none", pdf=False, workers=1)
    line = next(x for x in qc_text(res).splitlines() if x.startswith("time"))
    assert "report" not in line  # no PDF drawn: the evaluation alone
    res.provenance["timing"]["report_s"] = 2.5
    line = next(x for x in qc_text(res).splitlines() if x.startswith("time"))
    total, evaluation, report = (float(v) for v in re.findall(r"([\d.]+) s", line)[:3])
    assert report == 2.5 and abs(total - (evaluation + report)) <= 0.11, line
