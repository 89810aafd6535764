"""The ophyd devices under Bluesky's RunEngine against the simulated rig (sim://): a triggered
position read (``count``) whose documents carry units, against the simulated rest position;
one shot as a flyer (``fly``), whose events are the trace file's samples. Skipped without the
extra (``pip install 'labqc[bluesky]'``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ophyd")
pytest.importorskip("bluesky")

from bluesky import RunEngine  # noqa: E402
from bluesky.plans import count, fly  # noqa: E402
from bluesky.utils import FailedStatus  # noqa: E402

from drivers.errors import DriverError  # noqa: E402
from drivers.frameworks.ophyd import (  # noqa: E402
    ImpactShot,
    LaserPosition,
    step_precision,
)
from labqc.io import read_record_h5  # noqa: E402
from labqc.rig import reference_rig  # noqa: E402

SIM = "sim://laser?realtime=0&contact=hertz&foam=ELASTIC&E=165e3"
MR = 0.05  # the reference rig's ILD1420-50 [m]
STEP = 1.02 * MR / 65520  # one count [m] (the manual's scaling), 0.78 µm
HIGHSPEED = Path(__file__).resolve().parent.parent / "calibration" / "rig-highspeed.toml"


def _run(plan):
    docs: list[tuple[str, dict]] = []
    RE = RunEngine({})
    RE.subscribe(lambda name, doc: docs.append((name, doc)))
    RE(plan)
    return docs


def _of(docs, kind):
    return [d for n, d in docs if n == kind]


def test_step_precision_closed_form():
    assert step_precision(STEP) == 7 == math.ceil(-math.log10(7.78e-7))
    assert (step_precision(1e-3), step_precision(0.5), step_precision(2.0)) == (3, 1, 0)
    for bad in (0.0, -1e-6, math.nan, math.inf):
        with pytest.raises(DriverError, match="positive finite"):
            step_precision(bad)


def test_bad_arguments_and_trigger_before_stage():
    with pytest.raises(DriverError, match="n_average must be an integer >= 1; got 0"):
        LaserPosition(SIM, n_average=0)
    with pytest.raises(DriverError, match="timeout must be > 0 s"):
        LaserPosition(SIM, timeout=0)
    with pytest.raises(DriverError, match="stage the device before triggering"):
        LaserPosition(SIM).trigger()
    shot = ImpactShot(SIM, out_dir=".")
    with pytest.raises(DriverError, match="kickoff"):
        shot.complete()
    with pytest.raises(DriverError, match="no finished shot to collect"):
        list(shot.collect())


def test_count_reads_the_rest_position_with_units():
    """RE(count([laser], num=3)): three events at the simulated rest position; with no
    noise every reading is the rest position quantised, so mean within one count step
    and spread 0 (to rounding)."""
    rest = 0.0153
    laser = LaserPosition(f"{SIM}&noise=0&rest={rest}&id=oph-count", rate_hz=1000.0,
                          n_average=20, name="laser")
    docs = _run(count([laser], num=3))
    (desc,) = _of(docs, "descriptor")
    keys = desc["data_keys"]
    assert keys["laser_sled_position"]["units"] == "m"
    assert keys["laser_sled_position"]["precision"] == 7, "0.78 µm count step (ILD1420-50)"
    assert keys["laser_spread"]["units"] == "m"
    conf = desc["configuration"]["laser"]
    assert conf["data_keys"]["laser_rate"]["units"] == "Hz"
    assert conf["data"]["laser_rate"] == 1000.0
    assert conf["data"]["laser_measuring_range"] == pytest.approx(MR, rel=1e-12)
    assert conf["data"]["laser_model"] == reference_rig().sensor.model
    events = _of(docs, "event")
    assert len(events) == 3
    for ev in events:
        x = ev["data"]["laser_sled_position"]
        assert abs(x - rest) <= STEP, f"{x} vs rest {rest} (tolerance one count, {STEP:.3g} m)"
        assert ev["data"]["laser_spread"] <= 1e-15, "identical readings (rounding only)"
        assert ev["data"]["laser_n_valid"] == 20
    assert laser.sensor is None, "unstaged: port closed"


def test_triggered_read_averages_noise_down():
    """With the simulator's noise σ: the spread of 400 readings is σ within 20 % (a χ²
    bound, ±5 standard errors of s at n = 400 is ±18 %) and the mean is the rest position
    within 5 σ/√n plus one count step."""
    sigma, n, rest = 5e-6, 400, 0.0153
    laser = LaserPosition(f"{SIM}&noise={sigma}&rest={rest}&seed=7&id=oph-noise",
                          rate_hz=4000.0, n_average=n)
    laser.stage()
    try:
        laser.trigger().wait(10)
        got = {k: v["value"] for k, v in laser.read().items()}
    finally:
        laser.unstage()
    assert got["laser_n_valid"] == n
    assert got["laser_spread"] == pytest.approx(sigma, rel=0.2)
    assert abs(got["laser_sled_position"] - rest) <= 5 * sigma / math.sqrt(n) + STEP


def test_the_rig_files_sensor_picks_the_driver():
    """rig-highspeed.toml names an ILD2300-50: the device reads it at the file's 10 kHz."""
    laser = LaserPosition(f"{SIM}&noise=0&rest=0.0153&id=oph-2300", rig=HIGHSPEED,
                          n_average=50, name="fast")
    docs = _run(count([laser], num=1))
    (desc,) = _of(docs, "descriptor")
    conf = desc["configuration"]["fast"]["data"]
    assert (conf["fast_model"], conf["fast_rate"]) == ("ILD2300-50", 10000.0)
    assert desc["data_keys"]["fast_sled_position"]["precision"] == 7
    (ev,) = _of(docs, "event")
    assert abs(ev["data"]["fast_sled_position"] - 0.0153) <= STEP


def test_fly_one_shot_events_are_the_trace_samples(tmp_path):
    shot = ImpactShot(f"{SIM}&seed=4&id=oph-fly", out_dir=tmp_path, specimen_id="S7",
                      name="shot")
    docs = _run(fly([shot]))
    assert [n for n, _ in docs][0] == "start" and docs[-1][0] == "stop"
    assert docs[-1][1]["exit_status"] == "success"
    (desc,) = _of(docs, "descriptor")
    keys = desc["data_keys"]
    assert keys["shot_position"]["units"] == "m" and keys["shot_time"]["units"] == "s"
    assert keys["shot_position"]["precision"] == 7
    assert desc["configuration"]["shot"]["data"]["shot_trace"] == str(tmp_path / "shot-1.h5")
    pages = _of(docs, "event_page") + [
        {"data": {k: [v] for k, v in e["data"].items()}} for e in _of(docs, "event")]
    x = np.concatenate([p["data"]["shot_position"] for p in pages])
    t = np.concatenate([p["data"]["shot_time"] for p in pages])
    ok = np.concatenate([p["data"]["shot_valid"] for p in pages])
    rec = read_record_h5(tmp_path / "shot-1.h5")
    assert rec.attrs["status"] == "complete" and rec.attrs["specimen_id"] == "S7"
    assert shot.result.n_samples == rec.time.size == x.size > 100
    np.testing.assert_array_equal(x, rec.position)
    np.testing.assert_array_equal(t, rec.time)
    np.testing.assert_array_equal(ok, rec.valid)
    # the sled went toward the specimen and came back: the deepest point is inside the shot
    assert 0 < int(np.nanargmax(np.where(ok, x, np.nan))) < x.size - 1


def test_a_shot_that_cannot_start_fails_the_plan(tmp_path):
    """kickoff's status fails with the acquisition's message; no trace file is left."""
    shot = ImpactShot(f"{SIM}&v=99&id=oph-bad", out_dir=tmp_path)
    with pytest.raises(FailedStatus) as exc:
        _run(fly([shot]))
    cause = exc.value.__cause__
    assert isinstance(cause, DriverError), repr(cause)
    assert "v='99' outside the allowed range [0.01, 5]" in str(cause)
    assert not (tmp_path / "shot-1.h5").exists()
