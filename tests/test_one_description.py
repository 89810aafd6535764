"""One description of the test: the rig file is read by every stage, the simulated rig too.

The README's rig journey (acquire on ``sim://`` with the reference rig file, then identify
with no other option) must find the simulated tau, because the simulator and the
identification read the impactor profile and the specimen from the same rig file; a trace
simulated on another specimen than the one identification assumes must be named.
"""

import ast
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.rig import Impactor, Rig, Specimen, load_rig, parse_rig, reference_rig

ROOT = Path(__file__).resolve().parent.parent
REF_FILE = ROOT / "calibration" / "rig-reference.toml"
runner = CliRunner()

#: The simulator's default foam (drivers/sim/rig.py) -- the truth of the journey.
TRUE_TAU = 0.76


def test_reference_rig_is_the_shipped_file():
    rig = reference_rig()
    assert isinstance(rig, Rig)
    assert rig == load_rig(REF_FILE)
    assert rig.impactor.shape == "sphere", "the reference impactor is a hemisphere"
    assert rig.specimen.thickness == 0.1 and rig.specimen.radius == 0.2
    assert rig.M == rig.impactor.M and rig.friction_force == rig.impactor.friction
    # the defaults of the solvers' Impactor come from the file, not from code
    assert (Impactor().R, Impactor().M, Impactor().V) == (rig.R, rig.M, rig.impactor.V)


def test_no_reference_rig_number_in_library_code():
    """6.28 kg and 0.42076 N are stated in the rig file only (string data excepted)."""
    banned = {6.28, 0.42076}
    hits = []
    for base in ("labqc", "drivers"):
        for path in sorted((ROOT / base).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, ast.Constant) and isinstance(node.value, float) \
                        and node.value in banned:
                    hits.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value}")
    assert not hits, "reference-rig numbers restated in code:\n" + "\n".join(hits)


def test_rig_file_profile_and_velocity_keys(tmp_path):
    text = REF_FILE.read_text(encoding="utf-8")
    rig = parse_rig(text.replace('profile = "sphere"', 'profile = "paraboloid"'))
    assert rig.impactor.shape == "paraboloid"
    with pytest.raises(LabqcError, match=r"rig.profile = 'cone' is not allowed; allowed: "
                                          r"paraboloid \| sphere"):
        parse_rig(text.replace('profile = "sphere"', 'profile = "cone"'))
    no_profile = "\n".join(ln for ln in text.splitlines() if not ln.startswith("profile"))
    assert parse_rig(no_profile).impactor.shape == "sphere", "default: the impactor as it is"
    with pytest.raises(LabqcError, match="rig.V_m_s = -1.0 is outside"):
        parse_rig(text.replace("V_m_s = 0.285", "V_m_s = -1"))


def test_one_half_space_rule():
    with pytest.raises(LabqcError, match="infinite thickness"):
        Specimen(thickness=math.inf, radius=0.2)
    block = Specimen(thickness=0.1, radius=0.2)
    hs = block.with_changes(thickness=math.inf)  # "--thickness inf" on a block rig
    assert hs.is_halfspace and math.isinf(hs.radius)
    assert block.with_changes(thickness=0.05).radius == 0.2
    with pytest.raises(LabqcError, match="nu must lie in"):
        Specimen(nu=0.5)


def _acquire(tmp_path, name, query=""):
    out = tmp_path / name
    q = "realtime=0" + (f"&{query}" if query else "")
    res = runner.invoke(app, ["acquire", "--port", f"sim://?{q}", "--rig", str(REF_FILE),
                              "--out", str(out), "--no-figure", "--quiet"])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def journey(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("journey")
    shot = _acquire(tmp, "shot.h5")
    res = runner.invoke(app, ["identify", str(shot), "--model", "SRKV", "--Y", "165e3",
                              "--json"])
    assert res.exit_code == 0, res.output
    return shot, json.loads(res.output)


def test_simulated_rig_simulates_the_rig_file(journey):
    from labqc.io import read_trace

    shot, _ = journey
    sim = read_trace(shot).meta["simulation"]
    assert sim["specimen"]["thickness"] == 0.1 and sim["specimen"]["radius"] == 0.2
    assert sim["impactor"]["shape"] == "sphere"
    assert sim["material"] == {"model": "SRKV", "E_inf": 165e3, "gamma": 0.97, "tau": 0.76}


def test_rig_journey_finds_the_simulated_tau(journey):
    _, idn = journey
    tau = idn["parameters"]["tau"]
    lo, hi = idn["intervals"]["tau"]
    assert abs(tau / TRUE_TAU - 1) < 0.05, f"tau {tau:.4f} s vs simulated {TRUE_TAU} (5 %)"
    assert lo <= TRUE_TAU <= hi, f"simulated tau {TRUE_TAU} outside the 95 % interval [{lo}, {hi}]"
    assert idn["setup"]["shape"] == "sphere" and idn["setup"]["thickness"] == 0.1
    assert not any("simulated on" in w for w in idn["warnings"]), idn["warnings"]
    assert not any("shape='sphere'" in w or "paraboloid" in w for w in idn["warnings"])


def test_half_space_shot_identified_as_block_is_named(tmp_path):
    shot = _acquire(tmp_path, "hs.h5", "thickness=inf")
    res = runner.invoke(app, ["identify", str(shot), "--model", "SRKV", "--Y", "165e3",
                              "--no-verify"])
    assert res.exit_code == 0, res.output
    assert ("warning: the trace was simulated on a half-space; identification assumes a "
            "100 mm thick 400 mm wide block, bonded base") in res.output, res.output
    # told the truth, it is quiet about the specimen
    res = runner.invoke(app, ["identify", str(shot), "--model", "SRKV", "--Y", "165e3",
                              "--no-verify", "--thickness", "inf"])
    assert res.exit_code == 0 and "simulated on" not in res.output, res.output


def test_profile_mismatch_is_named(tmp_path):
    shot = _acquire(tmp_path, "par.h5", "profile=paraboloid&thickness=inf")
    res = runner.invoke(app, ["identify", str(shot), "--model", "SRKV", "--Y", "165e3",
                              "--no-verify", "--thickness", "inf"])
    assert res.exit_code == 0, res.output
    assert "simulated with a paraboloid impactor; identification assumes a sphere" in res.output
