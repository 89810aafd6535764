"""calibration/rig-highspeed.toml: the reference sled seen by an ILD2300 at 10 kHz.

The rig file repeats rig-reference.toml's sled and specimen (a rig file can share only its
sensor): checked here. ``labqc acquire --port sim:// --rig calibration/rig-highspeed.toml``
records a >= 10 kHz shot with no lost sample, and ``labqc analyse`` of it gives the
simulated values within the accuracy docs/analysis.md section 12 requires (V 0.5 %, u_max
1 %, t_u 1 sample, v_final 2 %, a_max 5 %).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from drivers.optoncdt.ild2300 import RATES_HZ
from labqc.cli import app
from labqc.io import read_record_h5
from labqc.rig import load_rig, reference_rig_path

ROOT = Path(__file__).resolve().parents[1]
HS = ROOT / "calibration" / "rig-highspeed.toml"


def test_same_sled_and_specimen_as_the_reference_rig():
    hs, ref = (tomllib.loads(p.read_text()) for p in (HS, reference_rig_path()))
    assert {k: v for k, v in hs["rig"].items() if k != "name"} == \
        {k: v for k, v in ref["rig"].items() if k != "name"}
    assert hs["specimen"] == ref["specimen"]
    a, b = load_rig(HS), load_rig(reference_rig_path())
    assert a.impactor == b.impactor and a.specimen == b.specimen
    assert a.sensor.surface_position == b.sensor.surface_position
    assert a.sensor.model == "ILD2300-50" and a.sensor.measuring_range == 0.05


def test_a_real_ild2300_rate_of_at_least_10_khz():
    rate = load_rig(HS).sensor.sample_rate
    assert rate >= 10_000 and rate in RATES_HZ


def test_acquire_and_analyse_a_10_khz_shot(tmp_path, monkeypatch):
    pytest.importorskip("labqc.materials")
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, ["acquire", "--port", "sim://", "--rig", str(HS),
                                 "--out", "hs.h5", "--json", "--no-figure"])
    assert r.exit_code == 0, r.output
    shot = json.loads(r.output)
    rec = read_record_h5(tmp_path / "hs.h5")
    assert shot["n_lost"] == 0 and rec.attrs["n_lost"] == 0 and rec.attrs["status"] == "complete"
    c = rec.raw["counter"].astype(np.int64)
    assert np.all(np.diff(c) % (1 << 18) == 1), "counter-verified: no sample lost"
    np.testing.assert_allclose(np.diff(rec.time), 1e-4, rtol=1e-9, err_msg="10 kHz")
    assert rec.groups["sensor"]["model"] == "ILD2300-50"
    assert rec.groups["sensor"]["outputs"] == ["DIST1", "COUNTER"]
    assert np.count_nonzero(rec.valid) == rec.time.size
    truth = rec.groups["simulation"]
    r = CliRunner().invoke(app, ["analyse", "hs.h5", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for key, rtol in (("V", 5e-3), ("u_max", 1e-2), ("v_final", 2e-2), ("a_max", 5e-2)):
        np.testing.assert_allclose(d[key], truth[key], rtol=rtol,
                                   err_msg=f"analysed {key} vs simulated (rtol {rtol})")
    assert abs(d["t_u"] - truth["t_u"]) < 1e-4, "t_u within 1 sample (0.1 ms)"
