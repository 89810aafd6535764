"""``labqc demo``: the simulated rig fires a lot through the real acquisition path into trace
files, QC analyses and identifies it and writes the report; with ``--defect`` the report
fails the lot and names the specimen and the quantities."""

import json

import pytest

from labqc.errors import LabqcError


def test_demo_with_a_defective_specimen(tmp_path):
    """A 2 x 2 demo lot (the full 3 x 3 demo runs in tests/test_demo_docs.py, guide 2)."""
    from typer.testing import CliRunner

    from labqc.cli import app
    from labqc.io import read_record_h5
    from labqc.qc.demo import run_demo

    out = tmp_path / "demo"
    lines = []
    d = run_demo(out, specimens=2, impacts=2, defect=True, progress=lines.append).summary()
    assert len(lines) == 5 and lines[0].startswith("shot S1_1")
    assert d["verdict"] == "fail"
    qc = d["qc"]
    assert [s["status"] for s in qc["specimens"]] == ["incomplete", "fail"]
    s2 = [c for c in qc["specimens"][1]["checks"] if not c["passed"]]
    assert {c["quantity"] for c in s2} >= {"restitution", "gamma"}, s2
    assert any(x.startswith("specimen S2: restitution") for x in qc["failures"]), qc["failures"]
    assert not any("S1" in x for x in qc["failures"]), qc["failures"]
    assert any("specimen S1: 2 valid impact(s); the spec requires 3" in x for x in qc["reasons"])
    # the identified gamma of the defective specimen is the simulated one (0.95)
    from labqc.qc.demo import DEFECT, DEMO_FOAMS

    for k, true in enumerate((DEMO_FOAMS["S1"], DEFECT[1])):
        ident = qc["specimens"][k]["identification"]
        for p, tol in (("gamma", 2e-3), ("tau", 0.05)):
            got, (lo, hi) = ident["parameters"][p], ident["intervals"][p]
            assert abs(got / true[p] - 1) < tol and lo <= true[p] <= hi, (
                f"S{k + 1} {p} = {got:.4g} [{lo:.4g}, {hi:.4g}], simulated {true[p]}, "
                f"rel. tol {tol}")
    # the traces came through the acquisition path: complete acquired files from sim://
    assert len(d["traces"]) == 4
    rec = read_record_h5(d["traces"][2])
    assert rec.attrs["kind"] == "acquisition" and rec.attrs["status"] == "complete"
    assert rec.attrs["port"].startswith("sim://laser?") and rec.attrs["specimen_id"] == "S2"
    assert rec.groups["simulation"]["foam_params"]["gamma"] == 0.95
    assert "counter" in rec.raw and rec.attrs["n_lost"] == 0
    for key in ("pdf", "json", "csv", "register"):
        assert (out / d["outputs"][key].split("/")[-1]).exists(), key
    assert (out / "report.pdf").read_bytes().startswith(b"%PDF")
    assert json.loads((out / "report.json").read_text())["verdict"] == "fail"
    # the demo's own rig and spec files work with labqc qc as printed
    r2 = CliRunner().invoke(app, ["qc", d["lot"], "--spec", d["spec"], "--out",
                                  str(out / "again.pdf"), "--no-pdf", "--register", "none",
                                  "--workers", "1", "--json"])
    assert r2.exit_code == 0, r2.output
    assert json.loads(r2.stdout)["verdict"] == "fail"


def test_demo_arguments():
    from labqc.qc.demo import run_demo

    with pytest.raises(LabqcError, match="1, 2 or 3"):
        run_demo("x", specimens=4)


def test_demo_quiet_silences_the_stage_lines(monkeypatch):
    """``labqc demo -q``: the result on stdout, no stage lines on stderr (without -q they are
    there)."""
    from typer.testing import CliRunner

    import labqc.qc.console
    import labqc.qc.demo
    from labqc.cli import app

    def fake_demo(out, defect=False, workers=None, progress=None):
        progress("shot S1_1: V = 0.28 m/s on specimen S1 (sim://laser)")
        return object()

    monkeypatch.setattr(labqc.qc.demo, "run_demo", fake_demo)
    monkeypatch.setattr(labqc.qc.console, "demo_text", lambda res: "verdict    PASS")
    runner = CliRunner()
    loud = runner.invoke(app, ["demo", "--out", "unused"])
    quiet = runner.invoke(app, ["demo", "--out", "unused", "-q"])
    assert loud.exit_code == 0 and quiet.exit_code == 0, (loud.output, quiet.output)
    assert "shot S1_1" in loud.stderr and loud.stdout.strip() == "verdict    PASS"
    assert quiet.stderr == "" and quiet.stdout.strip() == "verdict    PASS"
