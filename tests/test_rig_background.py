"""labqc rig: Ctrl-C during a shot (lot state kept, resumed), background refinement, --plot.

Oracles: the files and the state on disk after a real SIGINT in a separate process; labqc qc
--refine on the same folder for the refined verdicts and parameters; the PNG signature and
size for the figures.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from labqc.cli import app
from labqc.io.h5 import read_root_attrs
from labqc.station.state import load_state

ROOT = Path(__file__).resolve().parent.parent
RIG = ROOT / "calibration" / "rig-reference.toml"
SPEC = ROOT / "calibration" / "specs" / "sylomer-sr110d.toml"
runner = CliRunner()


def _spec(tmp_path: Path, specimens: int, impacts: int) -> Path:
    text = SPEC.read_text(encoding="utf-8").replace(
        "specimens = 3\n", f"specimens = {specimens}\n").replace(
        "impacts_per_specimen = 3\n", f"impacts_per_specimen = {impacts}\n")
    p = tmp_path / "spec.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _plan(tmp_path: Path, shots: int) -> Path:
    p = tmp_path / "plan.toml"
    p.write_text(f'lot = "L9"\noperator = "B"\nspecimens = ["S1"]\nshots_per_specimen = {shots}\n')
    return p


def test_ctrl_c_during_a_shot_keeps_the_lot_and_resumes(tmp_path):
    spec, plan, lot = _spec(tmp_path, 1, 2), _plan(tmp_path, 2), tmp_path / "lot"
    cmd = [sys.executable, "-m", "labqc.cli", "rig", "--rig", str(RIG), "--spec", str(spec),
           "--lot-dir", str(lot), "--plan", str(plan), "--json"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([*cmd, "--port", "sim://laser?realtime=1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    t0 = time.monotonic()
    seen = ""
    while "recording t=" not in seen:  # warm-up, firing, then the live line of the recording
        ch = p.stderr.read(1)
        assert ch or p.poll() is None, seen
        seen += ch
        assert time.monotonic() - t0 < 240, seen
    p.send_signal(signal.SIGINT)  # during the recording of the first shot
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, seen + err
    assert "interrupted" in err and "run the same command again to resume" in err
    assert "is kept as excluded/S1_1.h5" in err
    assert out.strip() == ""  # no verdict for an interrupted shot
    state = load_state(lot)
    att = state.attempts[0]
    assert att.verdict == "REPEAT" and att.reasons == ["interrupted during the shot"]
    assert not list(lot.glob("*.h5"))  # nothing half-recorded left in the lot
    # the file was being recorded: kept, marked incomplete by the acquisition, set aside
    assert att.outcome == "excluded" and "interrupted" in att.excluded_why
    rec = read_root_attrs(lot / "excluded" / "S1_1.h5")
    assert rec["status"] == "incomplete" and "SIGINT" in rec["end_reason"]
    # the same command again: resumes, fires the two shots still missing
    r = subprocess.run([*cmd, "--port", "sim://laser?realtime=0"], capture_output=True,
                       text=True, env=env, timeout=240)
    assert r.returncode == 0, r.stderr
    assert "resuming lot L9" in r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert [(x["type"], x.get("attempt")) for x in lines] == [("shot", 2), ("shot", 3),
                                                               ("lot", None)]
    assert sorted(x.name for x in lot.glob("*.h5")) == ["S1_2.h5", "S1_3.h5"]


def test_background_refinement_reports_and_equals_qc_refine(tmp_path):
    spec, plan = _spec(tmp_path, 1, 2), _plan(tmp_path, 2)
    res = runner.invoke(app, ["rig", "--port", "sim://laser?realtime=0", "--rig", str(RIG),
                              "--spec", str(spec), "--lot-dir", str(tmp_path / "lot"),
                              "--plan", str(plan), "--json", "--refine", "--plot"])
    assert res.exit_code == 0, res.output + res.stderr
    assert "refinement runs in a background process" in res.stderr
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    kinds = [x["type"] for x in lines]
    assert kinds.count("shot") == 2 and kinds.count("refinement") == 2 and kinds[-1] == "lot"
    shots = [x for x in lines if x["type"] == "shot"]
    assert all(x["refinement"] == "running in the background" for x in shots)
    refined = [x for x in lines if x["type"] == "refinement"]
    assert all(x["refined"] for x in refined)
    assert all(x["latency_s"] > 0 for x in refined)
    q = runner.invoke(app, ["qc", str(tmp_path / "lot"), "--spec", str(spec), "--refine",
                            "--register", "none", "--no-pdf", "--workers", "1", "--quiet",
                            "--out", str(tmp_path / "q.pdf"), "--json"])
    assert q.exit_code == 0, q.output
    qc = json.loads(q.stdout)
    s1 = qc["specimens"][0]
    last = [x for x in refined if x["files"] == ["S1_1.h5", "S1_2.h5"]][0]
    assert last["verdict"] == s1["status"].upper() and last["reasons"] == s1["reasons"]
    # the refined parameters are qc --refine's, to the last bit
    assert {k: p["value"] for k, p in last["parameters"].items()} == \
        s1["identification"]["parameters"]
    assert lines[-1]["verdict"] == qc["verdict"].upper()
    # --plot: one PNG per kept shot beside its trace
    for name in ("S1_1", "S1_2"):
        png = tmp_path / "lot" / f"{name}.rig.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
