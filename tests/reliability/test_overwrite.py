"""Nothing recorded is replaced by accident: acquire/replay/library build refuse to overwrite."""

from typer.testing import CliRunner

from labqc.cli import app

runner = CliRunner()
RIG = "calibration/rig-reference.toml"


def _acquire(out, *extra):
    return runner.invoke(app, ["acquire", "--port", "sim://?realtime=0", "--rig", RIG,
                               "--out", str(out), "--no-figure", "--quiet", *extra])


def test_acquire_refuses_an_existing_trace_unless_overwrite(tmp_path):
    out = tmp_path / "shot.h5"
    assert _acquire(out).exit_code == 0
    before = out.read_bytes()
    res = _acquire(out)
    assert res.exit_code == 1
    assert res.output.startswith("error: ") and "exists; a recorded trace is not replaced" \
        in res.output and "--overwrite" in res.output, res.output
    assert out.read_bytes() == before, "the recorded trace was touched"
    assert _acquire(out, "--overwrite").exit_code == 0


def test_acquire_refuses_a_folder_as_out_before_recording(tmp_path):
    res = _acquire(tmp_path)
    assert res.exit_code == 1 and "is a folder" in res.output, res.output


def test_replay_refuses_an_existing_output(tmp_path):
    out = tmp_path / "shot.h5"
    assert _acquire(out).exit_code == 0
    again = tmp_path / "again.h5"
    again.write_bytes(b"keep me")
    res = runner.invoke(app, ["replay", str(out), "--out", str(again), "--no-figure",
                              "--quiet"])
    assert res.exit_code == 1 and "not replaced" in res.output, res.output
    assert again.read_bytes() == b"keep me"


def test_library_build_needs_an_explicit_out():
    res = runner.invoke(app, ["library", "build", "--grid", "quick", "--models", "MX"])
    assert res.exit_code == 1
    assert "give --out FILE" in res.output and "--overwrite-bundled" in res.output, res.output
