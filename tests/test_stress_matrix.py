"""Regressions from the stress matrix (``benchmarks/stress.py``, issue 10 scope 3).

Wrong units, a wrong sign, a too weak impact and a truncated file must give a flagged result
or one clear error naming the likely cause, never a silently wrong result.
"""

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io import read_trace, write_trace_csv
from labqc.materials import SRKV
from labqc.signal import RigParams, analyse_impact
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Impactor, simulate
from labqc.trace import Trace

M, FRICTION = 6.28, 0.42076
RIG = RigParams(M=M, R=0.025, surface_position=0.03, friction_force=FRICTION)
RIG_RANGE = RigParams(M=M, R=0.025, surface_position=0.03, friction_force=FRICTION,
                      position_range=(-0.0005, 0.0505))
FOAM = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
runner = CliRunner()


def _shot(V=0.285, seed=11):
    r = simulate(FOAM, Impactor(V=V, friction=FRICTION), tol=1e-4)
    return synthetic_trace(ContactHistory.from_result(r), V, FRICTION / M, seed=seed)


@pytest.fixture(scope="module")
def shot():
    return _shot()


def _scaled(tr, t_factor=1.0, x_factor=1.0, x_offset=0.0):
    return Trace.from_arrays(np.asarray(tr.t) * t_factor,
                             np.asarray(tr.x) * x_factor + x_offset)


def test_clean_trace_has_plausible_scales(shot):
    tr, truth = shot
    kin = analyse_impact(tr, RIG)
    assert kin.checks["plausible_scales"] is True
    assert not [w for w in kin.warnings if "implausib" in w or "unit" in w]
    assert abs(kin.V / truth["V"] - 1) < 5e-3


def test_time_in_ms_is_flagged_not_silent(shot):
    tr, truth = shot
    kin = analyse_impact(_scaled(tr, t_factor=1e3), RIG)  # ms written as s
    # the analysis is scale-free, so the numbers are the consistent but absurd ones ...
    assert abs(kin.V / (truth["V"] / 1e3) - 1) < 5e-3
    # ... and the result says which unit is suspect
    assert kin.checks["plausible_scales"] is False
    text = " ".join(kin.warnings)
    assert "sample rate 1.2 Hz" in text and "ms" in text
    assert "impact velocity" in text and "contact time" in text


def test_positions_in_mm_without_range_name_the_unit(shot):
    tr, _ = shot
    with pytest.raises(LabqcError, match=r"positions in mm or µm"):
        analyse_impact(_scaled(tr, x_factor=1e3), RIG)


def test_positions_in_mm_with_range_name_the_data_span(shot):
    tr, _ = shot
    with pytest.raises(LabqcError, match=r"the positions span 7\.\d+\.\.35\.\d+ m: check the "
                                         r"sign, the units"):
        analyse_impact(_scaled(tr, x_factor=1e3), RIG_RANGE)


def test_reversed_sign_with_range_says_check_the_sign(shot):
    tr, _ = shot
    with pytest.raises(LabqcError, match=r"span -0\.0\d+\.\.-0\.0\d+ m: check the sign"):
        analyse_impact(_scaled(tr, x_factor=-1.0), RIG_RANGE)
    # without a range the orientation check speaks
    with pytest.raises(LabqcError, match="flip its sign"):
        analyse_impact(_scaled(tr, x_factor=-1.0), RIG)


def test_weak_impact_is_not_called_no_impact():
    # V = 0.02 m/s with the rig friction: the sled does rebound (solver), but the peak
    # deceleration (~0.5 m/s²) is below 8x the noise of the pilot deceleration
    r = simulate(FOAM, Impactor(V=0.02, friction=FRICTION), tol=1e-3)
    assert r.v_final > 0
    tr, _ = synthetic_trace(ContactHistory.from_result(r), 0.02, FRICTION / M, seed=5)
    with pytest.raises(LabqcError, match="too weak to be resolved"):
        analyse_impact(tr, RIG)


def test_slow_but_real_impact_is_plausible():
    tr, truth = _shot(V=0.05, seed=5)
    kin = analyse_impact(tr, RIG)
    assert kin.checks["plausible_scales"] is True
    assert abs(kin.u_max / truth["u_max"] - 1) < 0.03


def test_truncated_csv_says_truncated(shot, tmp_path):
    tr, _ = shot
    p = write_trace_csv(tr, tmp_path / "full.csv")
    text = p.read_text()
    lines = text.splitlines()
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(lines[:150]) + "\n" + lines[150][:10])  # mid-line, no newline
    with pytest.raises(LabqcError, match=r"cut\.csv:\d+: not a number .* looks truncated"):
        read_trace(cut)
    # a complete file that just lacks the final newline is read as it is
    whole = tmp_path / "whole.csv"
    whole.write_text(text.rstrip("\n"))
    assert read_trace(whole).t.size == tr.t.size
    # a bad cell in the middle is not called a truncation
    mid = tmp_path / "mid.csv"
    lines_mid = list(lines)
    lines_mid[100] = "0.1,abc,1"
    mid.write_text("\n".join(lines_mid) + "\n")
    with pytest.raises(LabqcError) as exc:
        read_trace(mid)
    assert "looks truncated" not in str(exc.value) and "not a number" in str(exc.value)


def test_cli_time_in_ms_warns_and_mm_fails_cleanly(shot, tmp_path):
    tr, _ = shot
    ms = write_trace_csv(_scaled(tr, t_factor=1e3), tmp_path / "ms.csv", meta=False)
    res = runner.invoke(app, ["analyse", str(ms), "--M", "6.28", "--surface", "0.03"])
    assert res.exit_code == 0, res.output
    assert "warning: sample rate 1.2 Hz is implausibly low" in res.output
    mm = write_trace_csv(_scaled(tr, x_factor=1e3), tmp_path / "mm.csv", meta=False)
    res = runner.invoke(app, ["analyse", str(mm)])
    assert res.exit_code == 1
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "mm" in lines[0]
    assert "Traceback" not in res.output


@pytest.mark.parametrize("where, height, n", [
    ("peak", 0.2e-3, 1), ("peak", -0.5e-3, 1), ("before onset", 0.1e-3, 1),
    ("before onset", 0.9e-3, 1), ("rebound", 0.5e-3, 1), ("peak", 0.1e-3, 2),
    ("peak", -0.1e-3, 3), ("before onset", 0.3e-3, 2), ("rebound", 0.9e-3, 3)])
def test_sub_threshold_spike_is_removed_not_propagated(shot, where, height, n):
    # below the 1 mm spike_threshold, but 15-450x the 2 µm noise: before the burst filter
    # a 0.2 mm spike at the peak moved a_max by +16 %, -0.5 mm by +186 %, 0.1 mm on 2 / 3
    # samples by +14 % / +31 % (all silently), one 13 samples before the onset gave "trace
    # too short before contact" and a 0.9 mm one "the position jumps"
    tr, truth = shot
    t, x = np.asarray(tr.t), np.array(tr.x)
    i_pk = int(np.searchsorted(t, truth["t_onset"] + truth["t_u"]))
    j = {"peak": i_pk, "before onset": i_pk - 50, "rebound": i_pk + 25}[where]
    clean = analyse_impact(tr, RIG)
    x[j:j + n] += height
    kin = analyse_impact(Trace.from_arrays(t, x), RIG)
    assert any(f"{n} sensor error value(s)/spike(s) removed" in w for w in kin.warnings)
    assert abs(kin.a_max / clean.a_max - 1) < 0.02
    assert abs(kin.u_max / clean.u_max - 1) < 2e-3
    assert abs(kin.V / clean.V - 1) < 1e-3
    assert abs(kin.v_final / clean.v_final - 1) < 5e-3


@pytest.mark.parametrize("noise, bits", [(0.0, None), (2e-6, 16)])
@pytest.mark.parametrize("V", [0.05, 0.5])
def test_small_spike_filter_leaves_clean_traces_alone(noise, bits, V):
    from labqc.signal.kinematics import _small_spikes

    r = simulate(SRKV(E_inf=1e6, gamma=0.99, tau=1e-3), Impactor(V=V, friction=FRICTION),
                 tol=1e-4)  # stiff and fast: sharp acceleration changes in few samples
    for fs in (500.0, 1200.0):
        tr, _ = synthetic_trace(ContactHistory.from_result(r), V, FRICTION / M, fs=fs,
                                noise=noise, bits=bits, seed=2, surface=0.01)
        idx = np.flatnonzero(np.isfinite(tr.x))
        assert _small_spikes(np.asarray(tr.t)[idx], np.asarray(tr.x)[idx]).size == 0
