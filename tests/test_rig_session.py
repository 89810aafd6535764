"""labqc rig: a lot on the simulated rig, shot by shot, and the same verdicts as labqc qc.

The oracle of every verdict is ``labqc qc`` run afterwards on the same folder: the rig's
per-shot and lot verdicts must equal it exactly (same strings), and every trace file must be a
normal lot file (specimen, lot, operator stored in it).
"""

from __future__ import annotations

import io
import json
import zlib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io.h5 import read_root_attrs
from labqc.station import load_plan, parse_plan
from labqc.station.judge import shot_verdict
from labqc.station.session import _attempt_port
from labqc.station.state import STATE_NAME, load_state

ROOT = Path(__file__).resolve().parent.parent
RIG = ROOT / "calibration" / "rig-reference.toml"
SPEC = ROOT / "calibration" / "specs" / "sylomer-sr110d.toml"
PORT = "sim://laser?realtime=0"
runner = CliRunner()


def _spec_2x2(tmp_path: Path) -> Path:
    """The repository's spec with a 2 x 2 sampling plan (so a 2 x 2 lot can pass)."""
    text = SPEC.read_text(encoding="utf-8")
    text = text.replace("specimens = 3\n", "specimens = 2\n").replace(
        "impacts_per_specimen = 3\n", "impacts_per_specimen = 2\n")
    assert "specimens = 2\n" in text and "impacts_per_specimen = 2\n" in text
    p = tmp_path / "spec-2x2.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _plan(tmp_path: Path, body: str = "", name: str = "plan.toml") -> Path:
    p = tmp_path / name
    p.write_text('lot = "L1"\noperator = "A. Tester"\nspecimens = ["S1", "S2"]\n'
                 "shots_per_specimen = 2\n" + body, encoding="utf-8")
    return p


def _rig(tmp_path, spec, plan, lot="lot", *extra, stdin=None):
    res = runner.invoke(app, ["rig", "--port", PORT, "--rig", str(RIG), "--spec", str(spec),
                              "--lot-dir", str(tmp_path / lot), *(["--plan", str(plan)] if plan
                                                                  else []), "--json", *extra],
                        input=stdin)
    assert res.exit_code == 0, res.output + res.stderr
    lines = [json.loads(line) for line in res.stdout.splitlines() if line.strip()]
    return lines, res.stderr


def _qc(tmp_path, spec, lot="lot"):
    res = runner.invoke(app, ["qc", str(tmp_path / lot), "--spec", str(spec), "--register",
                              "none", "--no-pdf", "--workers", "1", "--out",
                              str(tmp_path / f"{lot}-qc.pdf"), "--json", "--quiet"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def _assert_equal_to_qc(lines, qc):
    """Every shot's impact status and values, each complete specimen's verdict and the lot
    verdict equal labqc qc's on the folder."""
    shots = [r for r in lines if r["type"] == "shot"]
    lot = [r for r in lines if r["type"] == "lot"]
    assert len(lot) == 1 and lines[-1] is lot[0]
    assert lot[0]["verdict"] == qc["verdict"].upper()
    assert lot[0]["reasons"] == qc["reasons"]
    impacts = {i["file"]: i for i in qc["impacts"]}
    for r in shots:
        if r["file"] is None or Path(r["file"]).name not in impacts:
            continue  # set aside (excluded/) or no file: not in the lot QC sees
        i = impacts[Path(r["file"]).name]
        assert r["impact_status"] == i["status"]
        # the same analysis: the same numbers to the last bit
        assert {k: f["value"] for k, f in r["features"].items()} == i["values"]
    specimens = {s["id"]: s for s in qc["specimens"]}
    for sid, s in specimens.items():
        last = [r for r in shots if r["specimen"] == sid and r["file"]
                and Path(r["file"]).name in impacts][-1]
        assert last["specimen_complete"]
        assert last["verdict"] == s["status"].upper(), (sid, last["reasons"], s["reasons"])
        assert last["reasons"] == s["reasons"]
        ident = s["identification"]
        if ident is not None:  # the same identification: the same parameters exactly
            assert {k: p["value"] for k, p in last["parameters"].items()} == ident["parameters"]


def test_plan_2x2_on_sim_equals_qc(tmp_path):
    """The issue's must-show: 2 specimens x 2 shots, 4 files, 4 shot lines + 1 lot line, the
    verdicts those of labqc qc afterwards; S2 is a less damped foam (gamma 0.95) and fails."""
    spec = _spec_2x2(tmp_path)
    soft = "foam=SRKV&E_inf=165e3&gamma=0.95&tau=0.76"
    plan = _plan(tmp_path, f'[sim]\n"S2_1" = "{soft}"\n"S2_2" = "{soft}"\n')
    lines, err = _rig(tmp_path, spec, plan)
    assert "warming up" in err and "ready in" in err
    assert [r["type"] for r in lines] == ["shot"] * 4 + ["lot"]
    files = sorted(p.name for p in (tmp_path / "lot").glob("*.h5"))
    assert files == ["S1_1.h5", "S1_2.h5", "S2_1.h5", "S2_2.h5"]
    for name in files:
        attrs = read_root_attrs(tmp_path / "lot" / name)
        assert attrs["specimen_id"] == name[:2]
        assert attrs["lot_id"] == "L1" and attrs["operator"] == "A. Tester"
        assert attrs["status"] == "complete"
    shots = lines[:4]
    for r in shots:
        for key in ("specimen", "shot", "file", "features", "parameters", "verdict", "reasons",
                    "latency_s"):
            assert key in r
        assert r["features"]["u_max"]["uncertainty"] > 0
        assert set(r["parameters"]) == {"E_inf", "gamma", "tau"}
        assert 0 < r["latency_s"] < 30
    assert [r["verdict"] for r in shots] == ["PASS", "PASS", "PASS", "FAIL"]
    assert any("restitution" in x for x in shots[3]["reasons"])
    assert lines[-1]["verdict"] == "FAIL"
    _assert_equal_to_qc(lines, _qc(tmp_path, spec))


def test_repository_spec_gives_incomplete_like_qc(tmp_path):
    """With the repository's 3 x 3 spec a 2 x 2 lot is INCOMPLETE, at the rig as in qc."""
    lines, _ = _rig(tmp_path, SPEC, _plan(tmp_path))
    assert [r["type"] for r in lines] == ["shot"] * 4 + ["lot"]
    assert [r["verdict"] for r in lines] == ["PASS", "INCOMPLETE", "PASS", "INCOMPLETE",
                                             "INCOMPLETE"]
    assert "specimen S1: 2 valid impact(s); the spec requires 3" in lines[1]["reasons"]
    _assert_equal_to_qc(lines, _qc(tmp_path, SPEC))


def test_fault_rehearsal_keeps_running(tmp_path):
    """Disconnect mid-shot, open interlock, a dropout burst: each shot is marked, says why,
    and the session goes on; the disconnected file is kept (excluded/), not deleted."""
    spec = _spec_2x2(tmp_path)
    plan = _plan(tmp_path, 'max_repeats = 1\n[sim]\n"S1_2" = "disconnect=0.1"\n'
                 '"S2_1" = "interlock=open"\n"S2_3" = "seed=1&dropout=0.05&dropout_len=10"\n')
    lines, err = _rig(tmp_path, spec, plan)
    by = {(r["specimen"], r["attempt"]): r for r in lines if r["type"] == "shot"}
    # disconnect: partial file kept, marked incomplete, set aside, the shot fired again
    cut = by[("S1", 2)]
    assert cut["verdict"] == "REPEAT" and "disconnect" in cut["fault"]
    assert "marked incomplete" in cut["reasons"][0]
    kept = tmp_path / "lot" / "excluded" / "S1_2.h5"
    assert read_root_attrs(kept)["status"] == "incomplete"
    assert by[("S1", 3)]["verdict"] == "PASS"
    # interlock: nothing fired, no file, a clear message, then the shot again
    lock = by[("S2", 1)]
    assert lock["verdict"] == "REPEAT" and lock["file"] is None
    assert "INTERLOCK OPEN" in lock["reasons"][0] and "INTERLOCK OPEN" in err
    # dropout burst: invalid samples in the recording, the shot marked
    burst = by[("S2", 3)]
    assert burst["recording"]["n_invalid"] > 0 and burst["recording"]["status"] == "complete"
    assert burst["verdict"] == "REPEAT" and burst["impact_status"] == "not analysable"
    assert any("gap too long" in x for x in burst["reasons"])
    assert (tmp_path / "lot" / "excluded" / "S2_3.h5").is_file()
    assert by[("S2", 4)]["verdict"] == "PASS"
    assert lines[-1]["type"] == "lot"
    state = load_state(tmp_path / "lot")
    assert [a.outcome for a in state.attempts] == ["kept", "excluded", "kept", "no file", "kept",
                                                   "excluded", "kept"]
    _assert_equal_to_qc(lines, _qc(tmp_path, spec))


def test_interactive_repeat_note_skip(tmp_path):
    """Prompts on stdin: fire, repeat (the first file set aside in excluded/), a note, skip
    the second specimen; the lot verdict is qc's."""
    spec = _spec_2x2(tmp_path)
    lines, err = _rig(tmp_path, spec, None, "lot", "--lot", "L2", "--specimens", "S1,S2",
                      "--shots", "1", stdin="\nr\nn chipped corner\ns\n")
    assert "S1 shot 1/1" in err and "[Enter] fire" in err
    shots = [r for r in lines if r["type"] == "shot"]
    assert [(r["specimen"], r["attempt"]) for r in shots] == [("S1", 1), ("S1", 2)]
    assert (tmp_path / "lot" / "excluded" / "S1_1.h5").is_file()
    assert sorted(p.name for p in (tmp_path / "lot").glob("*.h5")) == ["S1_2.h5"]
    state = load_state(tmp_path / "lot")
    assert state.attempts[0].outcome == "excluded"
    assert state.attempts[0].excluded_why == "repeated by the operator"
    assert state.attempts[1].notes == ["chipped corner"]
    assert state.skipped == ["S2"]
    lot = lines[-1]
    assert lot["type"] == "lot" and lot["skipped"] == ["S2"]
    assert lot["verdict"] == "INCOMPLETE"  # one specimen of the two the spec requires
    _assert_equal_to_qc(lines, _qc(tmp_path, spec))


def test_resume_and_finished_lot(tmp_path):
    """A second run on the folder resumes from the state file (no shot fired twice)."""
    spec = _spec_2x2(tmp_path)
    plan1 = tmp_path / "p1.toml"
    plan1.write_text('lot = "L3"\nspecimens = ["S1"]\nshots_per_specimen = 1\n')
    lines, _ = _rig(tmp_path, spec, plan1)
    assert [r["type"] for r in lines] == ["shot", "lot"]
    lines, err = _rig(tmp_path, spec, plan1)
    assert "was finished" in err and [r["type"] for r in lines] == ["lot"]
    # a state whose plan is not finished: the session fires only what is missing
    st = json.loads((tmp_path / "lot" / STATE_NAME).read_text())
    st["plan"]["shots_per_specimen"], st["finished"] = 2, False
    (tmp_path / "lot" / STATE_NAME).write_text(json.dumps(st))
    spec.write_text(spec.read_text() + "# edited\n")  # the spec changed since the lot began
    lines, err = _rig(tmp_path, spec, plan1)
    assert "resuming lot L3" in err
    assert "warning: the spec file" in err and "differs from the one the lot was started" in err
    assert [(r["type"], r.get("attempt")) for r in lines] == [("shot", 2), ("lot", None)]


def test_refusals(tmp_path):
    spec = _spec_2x2(tmp_path)
    lot = tmp_path / "lot"
    lot.mkdir()
    (lot / "other.h5").write_bytes(b"")
    res = runner.invoke(app, ["rig", "--port", PORT, "--rig", str(RIG), "--spec", str(spec),
                              "--lot-dir", str(lot), "--plan", str(_plan(tmp_path))])
    assert res.exit_code == 1 and "already holds trace files" in res.stderr
    (lot / "other.h5").unlink()
    (lot / STATE_NAME).write_text("{not json")
    res = runner.invoke(app, ["rig", "--port", PORT, "--rig", str(RIG), "--spec", str(spec),
                              "--lot-dir", str(lot), "--plan", str(_plan(tmp_path))])
    assert res.exit_code == 1 and "not a labqc rig session state" in res.stderr
    res = runner.invoke(app, ["rig", "--port", PORT, "--rig", str(RIG), "--spec", str(spec),
                              "--lot-dir", str(tmp_path / "new"), "--plan",
                              str(_plan(tmp_path)), "--lot", "X"])
    assert res.exit_code == 1 and "--lot" in res.stderr
    heavy = tmp_path / "heavy-rig.toml"
    heavy.write_text(RIG.read_text().replace("M_kg = 6.28", "M_kg = 7.0"))
    res = runner.invoke(app, ["rig", "--port", PORT, "--rig", str(heavy), "--spec", str(spec),
                              "--lot-dir", str(tmp_path / "new"), "--plan",
                              str(_plan(tmp_path))])
    assert res.exit_code == 1 and "M = 7 kg" in res.stderr
    assert "every shot would be excluded" in res.stderr and not (tmp_path / "new").exists()
    res = runner.invoke(app, ["rig", "--port", "/dev/ttyUSB0", "--rig", str(RIG), "--spec",
                              str(spec), "--lot-dir", str(tmp_path / "new"), "--plan",
                              str(_plan(tmp_path, '[sim]\n"S1_2" = "disconnect=0.1"\n'))])
    assert res.exit_code == 1 and "simulated rig only" in res.stderr
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("body, words", [
    ('lot = "L"\nspecimens = ["S1"]\n', "missing key 'shots_per_specimen'"),
    ('lot = "L"\nspecimens = ["S 1"]\nshots_per_specimen = 1\n', "specimen ID 'S 1'"),
    ('lot = "L"\nspecimens = ["S1", "S1"]\nshots_per_specimen = 1\n', "twice"),
    ('lot = "L"\nspecimens = ["S1"]\nshots_per_specimen = 0\n', "[1, 1000]"),
    ('lot = "L"\nspecimens = ["S1"]\nshots_per_specimen = 1\ncolour = 1\n', "unknown key"),
    ('lot = "L"\nspecimens = ["S1"]\nshots_per_specimen = 1\n[sim]\n"S9_1" = "v=0.3"\n',
     "[sim] key 'S9_1'"),
    ('lot = ""\nspecimens = ["S1"]\nshots_per_specimen = 1\n', "non-empty"),
])
def test_plan_errors_name_the_key(body, words):
    with pytest.raises(LabqcError) as exc:
        parse_plan(body, source="p.toml")
    assert words in str(exc.value) and "p.toml" in str(exc.value)


def test_plan_file_round_trip(tmp_path):
    p = _plan(tmp_path, '[sim]\n"S1_2" = "disconnect=0.1"\n')
    plan = load_plan(p)
    assert plan.specimens == ("S1", "S2") and plan.shots_per_specimen == 2
    assert plan.max_repeats == 2 and plan.sim == {"S1_2": "disconnect=0.1"}
    assert type(plan).from_dict(plan.as_dict()) == plan


def test_attempt_port_gives_each_shot_its_seed():
    assert _attempt_port("/dev/ttyUSB0", "L/S1_1", "") == "/dev/ttyUSB0"
    a = _attempt_port("sim://laser?realtime=0", "L/S1_1", "")
    b = _attempt_port("sim://laser?realtime=0", "L/S1_2", "disconnect=0.1")
    assert a == f"sim://laser?realtime=0&seed={zlib.crc32(b'L/S1_1')}"
    assert b == f"sim://laser?realtime=0&seed={zlib.crc32(b'L/S1_2')}&disconnect=0.1"
    c = _attempt_port("sim://laser?seed=10", "M/S1_1", "")  # another lot: other samples
    assert c == f"sim://laser?seed={10 + zlib.crc32(b'M/S1_1')}"
    assert _attempt_port("sim://laser?seed=10", "L/S1_1", "seed=99") == "sim://laser?seed=99"
    with pytest.raises(LabqcError, match="not an integer"):
        _attempt_port("sim://laser?seed=x", "L/S1_1", "")


def test_shot_verdict_rules():
    judged = {"status": "fail", "reasons": ["specimen S1: tau ..."], "impacts": {
        "S1_1.h5": {"status": "ok", "reason": "", "checks": []},
        "S1_2.h5": {"status": "excluded", "reason": "impact velocity V = 0.2 m/s ...",
                    "checks": []},
        "S1_3.h5": {"status": "ok", "reason": "", "checks": [
            {"passed": False, "message": "impact S1_3.h5 (specimen S1): peak_g ..."}]}}}
    assert shot_verdict(judged, "S1_1.h5", complete=False) == ("PASS", [])
    assert shot_verdict(judged, "S1_1.h5", complete=True) == ("FAIL", ["specimen S1: tau ..."])
    v, why = shot_verdict(judged, "S1_2.h5", complete=True)
    assert v == "REPEAT" and why == ["S1_2.h5: excluded: impact velocity V = 0.2 m/s ..."]
    assert shot_verdict(judged, "S1_3.h5", complete=False) == (
        "FAIL", ["impact S1_3.h5 (specimen S1): peak_g ..."])


def test_record_text_shows_what_the_operator_needs():
    from labqc.station.console import record_text

    shot = {"type": "shot", "file": "/x/lot/S1_2.h5", "specimen": "S1", "shot": 2, "of": 3,
            "attempt": 2, "verdict": "PASS", "latency_s": 0.4, "reasons": [],
            "features": {"u_max": {"value": 5.254e-3, "uncertainty": 1.3e-6, "unit": "m"}},
            "parameters": {"tau": {"value": 0.75, "interval": [0.68, 0.83], "unit": "s"}},
            "verification": {"passed": True, "failed": []}, "specimen_status": "incomplete",
            "specimen_reasons": ["specimen S1: 2 valid impact(s); the spec requires 3"],
            "specimen_complete": False, "warnings": [], "recording": None}
    text = record_text(shot)
    assert text.splitlines()[0].startswith("PASS       S1_2.h5  specimen S1 shot 2/3")
    assert "u_max 5.254 ± 0.0013 mm" in text and "tau 750 ms [680 ms .. 830 ms]" in text
    assert "so far: nothing out of spec (2 of 3 shots)" in text and "verified" in text
    bad = dict(shot, specimen_status="fail", specimen_reasons=[
        "specimen S1: restitution = 0.49 is above the maximum 0.47 (band [0.4, 0.47])"])
    assert "so far: FAIL\n    specimen S1: restitution = 0.49" in record_text(bad)
    rep = dict(shot, verdict="REPEAT", file=None, shot=None, features={}, parameters={},
               reasons=["S1_2.h5: no file: rig not ready: ... INTERLOCK OPEN"])
    text = record_text(rep)
    assert "S1_2 (no file)" in text and "INTERLOCK OPEN" in text
    assert "-> repeat this shot" in text


def test_an_unforeseen_failure_of_one_shot_does_not_end_the_lot(tmp_path, monkeypatch):
    """A driver raising something labqc did not foresee: that shot is REPEAT with the
    exception named, the session repeats it and goes on to the lot verdict."""
    import labqc.station.session as session_mod
    from labqc.station import Plan, RigSession, SessionConfig
    from labqc.station.console import Console

    real, calls = session_mod.acquire, []

    def flaky(*args, **kwargs):
        calls.append(args[2])
        if len(calls) == 1:
            raise RuntimeError("USB adapter vanished")
        return real(*args, **kwargs)

    monkeypatch.setattr(session_mod, "acquire", flaky)

    out = Console(quiet=True, stdout=io.StringIO())  # keeps the records, shows nothing
    plan = Plan(lot="L5", operator="", specimens=("S1",), shots_per_specimen=1)
    RigSession(SessionConfig(port=PORT, rig=RIG, spec=_spec_2x2(tmp_path),
                             lot_dir=tmp_path / "lot", plan=plan), out).run()
    first, second, lot = out.records
    assert first["verdict"] == "REPEAT" and "RuntimeError: USB adapter vanished" in first["fault"]
    assert second["verdict"] == "INCOMPLETE" and second["attempt"] == 2  # 1 shot; the spec asks 2
    assert lot["type"] == "lot" and len(calls) == 2
