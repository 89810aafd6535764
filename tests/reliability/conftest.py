"""Shared fixtures of the reliability suite."""

import pytest
from typer.testing import CliRunner

from labqc.cli import app


@pytest.fixture(scope="session")
def shot(tmp_path_factory):
    """One simulated shot recorded by ``labqc acquire`` (complete): the file
    the malformed-file tests copy and damage."""
    out = tmp_path_factory.mktemp("shot") / "shot.h5"
    res = CliRunner().invoke(app, ["acquire", "--port", "sim://?realtime=0", "--rig",
                                   "calibration/rig-reference.toml", "--out", str(out),
                                   "--no-figure", "--quiet"])
    assert res.exit_code == 0, res.output
    return out
