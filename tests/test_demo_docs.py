"""The user guides' commands, run as written: every ``bash`` block of docs/guide-*.md, in a
fresh folder holding a copy of the repository's calibration/ files. ``labqc`` commands run
in-process (typer's CliRunner: the same code as the console script, without a new
interpreter per command); other lines run in bash."""

import hashlib
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GUIDES = ("guide-acquisition.md", "guide-qc.md", "guide-replay.md")


def commands(md: str) -> list[str]:
    """The command lines of the ``bash`` blocks (continuation lines joined, comments out)."""
    out: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", md, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                out.append(line)
    return out


def run(line: str, cwd: Path, monkeypatch) -> str:
    """Run one documented command in ``cwd``; return its stdout; fail with its output."""
    from typer.testing import CliRunner

    from labqc.cli import app

    if line.startswith("labqc "):
        target = None
        m = re.match(r"^(.*?)\s+>\s+(\S+)$", line)
        if m:
            line, target = m.group(1), m.group(2)
        monkeypatch.chdir(cwd)
        r = CliRunner().invoke(app, shlex.split(line)[1:])
        assert r.exit_code == 0, f"`{line}` exited {r.exit_code}:\n{r.output}"
        if target:
            (cwd / target).write_text(r.stdout, encoding="utf-8")
        return r.stdout
    if line.startswith("python "):
        line = shlex.quote(sys.executable) + line[len("python"):]
    p = subprocess.run(["bash", "-c", line], cwd=cwd, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, f"`{line}` exited {p.returncode}:\n{p.stdout}\n{p.stderr}"
    return p.stdout


@pytest.fixture()
def workdir(tmp_path):
    shutil.copytree(ROOT / "calibration", tmp_path / "calibration")
    return tmp_path


def _run_guide(name, workdir, monkeypatch) -> list[str]:
    cmds = commands((ROOT / "docs" / name).read_text(encoding="utf-8"))
    assert cmds, f"docs/{name} has no bash commands"
    return [run(c, workdir, monkeypatch) for c in cmds]


def test_guide_acquisition(workdir, monkeypatch):
    outs = _run_guide("guide-acquisition.md", workdir, monkeypatch)
    assert (workdir / "shot.h5").exists() and (workdir / "shot.png").exists()
    shot = json.loads((workdir / "shot.json").read_text())
    assert 0.2 < shot["V"] < 0.35 and 0 < shot["restitution"] < 1
    assert sorted(p.name for p in (workdir / "lot-L1").iterdir()) == ["S1_1.h5", "S1_2.h5",
                                                                      "S2_1.h5"]
    res = json.loads((workdir / "lot-L1-check.json").read_text())
    assert res["verdict"] == "incomplete" and res["counts"]["valid"] == 3, res["reasons"]
    assert "verdict    INCOMPLETE" in outs[-1]


def test_guide_qc(workdir, monkeypatch):
    outs = _run_guide("guide-qc.md", workdir, monkeypatch)
    assert "verdict    PASS" in outs[0], outs[0]
    demo = workdir / "labqc-demo"
    assert len(list((demo / "lot-DEMO-001").glob("*.h5"))) == 9
    assert (demo / "report.pdf").read_bytes().startswith(b"%PDF")
    rep = workdir / "reports"
    d = json.loads((rep / "SR110D-DEMO-001.stdout.json").read_text())
    assert d["verdict"] == "pass" and d["lot"] == "DEMO-001", d["reasons"]
    assert json.loads((rep / "SR110D-DEMO-001.json").read_text())["verdict"] == "pass"
    assert (rep / "SR110D-DEMO-001.pdf").exists() and (rep / "SR110D-DEMO-001.csv").exists()
    second = json.loads((rep / "SR110D-2026-117.json").read_text())
    assert second["operator"] == "A. Tester" and second["verdict"] == "pass"
    lines = [json.loads(x) for x in (rep / "register-SR110D.jsonl").read_text().splitlines()]
    lots = [e["lot"] for e in lines if e.get("kind") != "baseline"]
    assert lots == ["DEMO-001", "2026-117"], "the register holds both lots, in order"
    assert [e["lots"] for e in lines if e.get("kind") == "baseline"] == [lots], "qc baseline"
    assert second["control"]["u_max"]["chart"]["labels"] == ["DEMO-001", "2026-117"]
    copy = json.loads((rep / "lot-copy.stdout.json").read_text())
    assert copy["verdict"] == "incomplete" and copy["counts"]["duplicates"] == 9, copy["reasons"]
    assert "a duplicate of S1_1.h5 of lot DEMO-001 (lot register)" in copy["reasons"][0]


def test_guide_replay(workdir, monkeypatch):
    outs = _run_guide("guide-replay.md", workdir, monkeypatch)
    from labqc.io import read_record_h5

    a, b = read_record_h5(workdir / "recorded.h5"), read_record_h5(workdir / "replayed.h5")
    assert b.attrs["kind"] == "replay" and b.attrs["replay_of_sha256"] == a.sha256
    assert (a.time == b.time).all() and (a.raw["distance"] == b.raw["distance"]).all()
    csv_json = json.loads(outs[4])
    assert csv_json["contact"]["onset_method"].startswith("surface")
    res = json.loads((workdir / "archive" / "lot-A.json").read_text())
    assert res["verdict"] == "incomplete" and res["counts"]["valid"] == 1, res["reasons"]
    assert res["counts"]["replays"] == 1 and res["reasons"][0] == (
        "S1_2.h5 (specimen S1): excluded: a replay of S1_1.h5 of this lot: not an independent "
        "impact")
    digest = hashlib.sha256((workdir / "archive/lot-A/S1_1.h5").read_bytes()).hexdigest()
    assert outs[-2].split()[0] == digest and outs[-1].strip() == digest


#: Guides with a test of their own module (not this one's parametrised run).
GUIDES_ELSEWHERE = {"guide-rig.md": "tests/test_rig_docs.py"}


def test_every_guide_is_covered():
    docs = sorted(p.name for p in (ROOT / "docs").glob("guide-*.md"))
    covered = sorted((*GUIDES, *GUIDES_ELSEWHERE))
    assert docs == covered, f"guides without a test: {set(docs) - set(covered)}"
    for test in GUIDES_ELSEWHERE.values():
        assert (ROOT / test).exists(), test
    assert (ROOT / "docs" / "report.md").exists()
