"""Incomplete recordings are never analysed, identified or counted as complete impacts.

Issue 16 item 1: a shot cut by a disconnect after the rebound was analysed and identified with
exit 0 and no warning; one cut earlier said only "no rebound found"; a file still being
written (SWMR) was analysed as "no contact"; a lot with a cut trace passed QC.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.acquisition import AcquisitionError, acquire
from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io import TraceWriter, read_trace, write_trace
from labqc.io.h5 import recording_state, set_root_attrs
from labqc.qc import parse_spec, run_qc
from labqc.qc.lot import discover_lot
from labqc.qc.synthetic import simulate_features, write_synthetic_lot
from labqc.signal import analyse_impact
from tests.test_qc_lot import NOMINAL, spec_text

RIG = Path(__file__).resolve().parents[2] / "calibration" / "rig-reference.toml"
runner = CliRunner()


def _cut(folder: Path, at: float, name: str) -> Path:
    """A simulated shot whose sensor line dies ``at`` seconds after FIRE."""
    out = folder / name
    with pytest.raises(AcquisitionError, match="marked incomplete"):
        acquire(f"sim://laser?seed=3&disconnect={at}&realtime=0", RIG, out, figure=False,
                specimen_id="S1")
    return out


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    d = tmp_path_factory.mktemp("cut")
    return {"after_rebound": _cut(d, 0.21, "late.h5"), "before_rebound": _cut(d, 0.05,
                                                                              "early.h5")}


def test_cut_after_the_rebound_is_analysed_but_flagged(shots):
    path = shots["after_rebound"]
    tr = read_trace(path)
    assert tr.meta["status"] == "incomplete" and tr.complete is False
    kin = analyse_impact(tr)
    assert kin.complete is False and kin.end_reason.startswith("disconnect")
    assert kin.warnings[0].startswith("the recording is incomplete (disconnect")
    r = runner.invoke(app, ["analyse", str(path), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["complete"] is False and d["end_reason"].startswith("disconnect")
    r = runner.invoke(app, ["analyse", str(path)])
    assert "warning: the recording is incomplete (disconnect" in r.output


def test_complete_shot_says_complete(tmp_path):
    out = tmp_path / "ok.h5"
    acquire("sim://laser?seed=3&realtime=0", RIG, out, figure=False)
    d = json.loads(runner.invoke(app, ["analyse", str(out), "--json"]).output)
    assert d["complete"] is True and d["end_reason"] == "rebound settled"
    assert not any("incomplete" in w for w in d["warnings"])


def test_cut_before_the_rebound_says_the_file_is_incomplete(shots):
    r = runner.invoke(app, ["analyse", str(shots["before_rebound"])])
    assert r.exit_code == 1
    assert "no rebound found" in r.output
    assert "(the recording is incomplete: disconnect" in r.output


def test_identify_warns_about_an_incomplete_trace(shots):
    from labqc.identify.workflow import identify_traces

    res = identify_traces([shots["after_rebound"]], "SRKV", verification=False)
    notes = [w for w in res.identification.warnings if "recording is incomplete" in w]
    assert len(notes) == 1 and notes[0].startswith(str(shots["after_rebound"]))


def test_export_keeps_the_recording_incomplete(tmp_path, shots):
    """Re-exporting a cut trace (.h5 or .csv) does not make it a complete one."""
    tr = read_trace(shots["after_rebound"])
    back = read_trace(write_trace(tr, tmp_path / "export.h5"))
    assert back.meta["status"] == "incomplete" and not back.complete
    assert back.end_reason.startswith("exported from an incomplete recording (disconnect")
    assert not read_trace(write_trace(tr, tmp_path / "export.csv")).complete


# ------------------------------------------------------------- a file still being written
def _unfinished(path: Path, src: Path, n: int) -> TraceWriter:
    tr = read_trace(src)
    w = TraceWriter(path, sample_rate=tr.sample_rate, raw=(), attrs={"specimen_id": "S9"})
    w.append(time=tr.t[:n], position=np.where(tr.valid, tr.x, np.nan)[:n],
             valid=tr.valid[:n].astype(np.uint8))
    return w


def test_file_being_written_in_this_process_is_still_recording(tmp_path, shots):
    w = _unfinished(tmp_path / "live.h5", shots["after_rebound"], 200)
    try:
        with pytest.raises(LabqcError, match=rf"live.h5 is still recording \(open in process "
                                             rf"{os.getpid()}\)"):
            read_trace(tmp_path / "live.h5")
    finally:
        w.finish("complete", "test")
    assert read_trace(tmp_path / "live.h5").complete


WRITER = textwrap.dedent("""
    import sys, time, numpy as np
    from labqc.io import TraceWriter, read_trace
    src, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    tr = read_trace(src)
    w = TraceWriter(out, sample_rate=tr.sample_rate, raw=(), attrs={"specimen_id": "S9"})
    w.append(time=tr.t[:n], position=np.where(tr.valid, tr.x, np.nan)[:n],
             valid=tr.valid[:n].astype(np.uint8))
    print("ready", flush=True)
    time.sleep(60)
""")


def test_swmr_file_of_another_writer_is_refused_then_read_as_incomplete_once_it_died(
        tmp_path, shots):
    out = tmp_path / "swmr.h5"
    n = read_trace(shots["after_rebound"]).n
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(shots["after_rebound"]), str(out),
                          str(n)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        assert recording_state(out)[0] == "recording"
        r = runner.invoke(app, ["analyse", str(out)])
        assert r.exit_code == 1
        assert f"is still recording (open in process {p.pid})" in r.output
        assert "no contact" not in r.output and "no rebound" not in r.output
        # the lot sees its specimen through the SWMR open, QC calls it not analysable
        assert discover_lot(tmp_path).files[0].attrs["status"] == "recording"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    state, why = recording_state(out)
    assert state == "abandoned" and "stopped without finishing" in why
    tr = read_trace(out)
    assert tr.complete is False and tr.n == n and "stopped without finishing" in tr.end_reason
    kin = analyse_impact(tr)
    assert kin.complete is False and "recorder stopped without finishing" in kin.warnings[0]
    assert discover_lot(tmp_path).files[0].specimen == "S9"  # attribute read despite the kill


# --------------------------------------------------------------------------------- QC
@pytest.fixture(scope="module")
def nominal():
    return simulate_features("SRKV", NOMINAL, 0.285)


def test_incomplete_trace_makes_its_specimen_and_the_lot_incomplete(tmp_path, nominal):
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.28, 0.285, 0.29), lot_id="I-1")
    spec = parse_spec(spec_text(nominal, specimens=1, impacts=2))  # 3 files, 2 required
    res = run_qc(lot, spec, out=tmp_path / "r" / "x.pdf", pdf=False, workers=1)
    assert res.verdict == "pass", res.reasons
    set_root_attrs(lot / "S1_2.h5", {"status": "incomplete",
                                     "end_reason": "disconnect: test cut"})
    res = run_qc(lot, spec, out=tmp_path / "r" / "x.pdf", pdf=False, workers=1)
    assert res.verdict == "incomplete"
    s1 = res.specimen("S1")
    assert s1.status == "incomplete" and s1.n_valid == 2  # enough valid ones, still INCOMPLETE
    assert res.reasons[0] == ("S1_2.h5 (specimen S1): excluded: the recording is incomplete "
                              "(disconnect: test cut): not a valid impact")
    rec = [i for i in res.impacts if i.file == "S1_2.h5"][0]
    assert rec.exclusion == "incomplete" and not rec.complete
    assert res.summary()["counts"]["incomplete_recordings"] == 1
    assert not any(e["lot"] == "I-1" and e["verdict"] == "incomplete"
                   for e in [json.loads(x) for x in
                             (tmp_path / "r" / "register-SYN.jsonl").read_text().splitlines()])


def test_not_analysable_incomplete_trace_is_not_just_a_note(tmp_path, nominal, shots):
    """A cut trace that cannot even be analysed keeps the specimen INCOMPLETE too."""
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.28, 0.29), lot_id="I-2")
    tr = read_trace(shots["before_rebound"])
    write_trace(type(tr).from_arrays(tr.t, tr.x, tr.valid, meta={"specimen_id": "S1"}),
                lot / "S1_3.h5")
    set_root_attrs(lot / "S1_3.h5", {"status": "incomplete", "end_reason": "disconnect: x"})
    spec = parse_spec(spec_text(nominal, specimens=1, impacts=2))
    res = run_qc(lot, spec, out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                 register="none")
    assert res.verdict == "incomplete" and res.specimen("S1").n_valid == 2
    assert res.reasons[0].startswith("S1_3.h5 (specimen S1): not analysable: no rebound found")
    assert res.reasons[0].endswith("(the recording is incomplete: disconnect: x)")


def test_swmr_file_still_recording_in_a_lot(tmp_path, nominal, shots):
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.28, 0.29), lot_id="I-3")
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(shots["after_rebound"]),
                          str(lot / "S1_3.h5"), "300"], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        spec = parse_spec(spec_text(nominal, specimens=1, impacts=2))
        res = run_qc(lot, spec, out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                     register="none")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    assert res.verdict == "incomplete", res.reasons
    assert "S1_3.h5 (specimen S9): not analysable: the file cannot be read:" in res.reasons[0]
    assert "is still recording (open in process" in res.reasons[0]
