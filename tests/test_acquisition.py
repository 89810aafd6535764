"""Acquisition of simulated shots: values against the simulation's truth, faults, disconnect,
replay equality, the CLI commands."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.acquisition import (
    AcquisitionError,
    AcquisitionSettings,
    acquire,
    detect_contact,
    launcher_url_for,
)
from labqc.calibration import load_rig, reference_rig_path
from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io import read_record_h5, read_trace

RIG = reference_rig_path()
RATE = load_rig(RIG).sensor.sample_rate  # the reference rig's measuring rate [Hz]
FAST = "realtime=0&contact=hertz&foam=ELASTIC&E=165e3"  # quick elastic shots for most tests


def _shot(tmp_path, q, name="shot.h5", **kw):
    return acquire(f"sim://laser?{FAST}&{q}", RIG, tmp_path / name, **kw)


def test_clean_shot_against_simulation_truth(tmp_path):
    res = _shot(tmp_path, "seed=1&id=clean", specimen_id="S1", lot_id="L9", operator="ann")
    rec = read_record_h5(res.path)
    truth = rec.groups["simulation"]
    rig = load_rig(RIG)
    assert res.status == "complete" and res.end_reason == "rebound settled"
    assert res.n_lost == 0 and rec.attrs["n_lost"] == 0
    # the elastic rebound leaves the measuring range backward before recording stops: those
    # samples (and only those) are "peak before the measuring range" gaps at the very end
    bad = np.flatnonzero(~rec.valid)
    assert res.n_invalid == bad.size
    assert np.all(rec.raw["distance"][bad] == 262077)
    assert bad.size == 0 or (bad[0] > np.nanargmax(rec.position) and
                             np.all(np.diff(bad) == 1) and bad[-1] == rec.time.size - 1)
    n_pre = round(0.2 * RATE)
    assert res.fire_index == n_pre and rec.time[n_pre] == 0.0
    np.testing.assert_allclose(np.diff(rec.time), 1 / RATE, rtol=1e-9,
                               err_msg="uniform time base from the counter")
    c = rec.raw["counter"].astype(np.int64)
    assert np.all(np.diff(c) % (1 << 18) == 1), "counter-verified: no sample lost"
    # peak position: surface + u_max, to within one sample's travel near the peak + noise
    x_max = np.nanmax(rec.position)
    np.testing.assert_allclose(x_max, truth["x_surface"] + truth["u_max"], atol=2e-5,
                               err_msg="x_max vs simulated surface + u_max (20 um)")
    # the approach speed from the free run equals V (friction changes it by < 0.5 %)
    m = (rec.time > truth["t_contact_start"] - 0.04) & (rec.time < truth["t_contact_start"])
    v_free = np.polyfit(rec.time[m], rec.position[m], 1)[0]
    np.testing.assert_allclose(v_free, truth["V"], rtol=5e-3, err_msg="free-run speed vs V")
    a = rec.attrs
    assert (a["specimen_id"], a["lot_id"], a["operator"]) == ("S1", "L9", "ann")
    assert a["software"] == "labqc" and a["kind"] == "acquisition"
    cal = rec.groups["calibration"]
    assert cal["rig_toml"] == RIG.read_text() and cal["sha256"] == rig.sha256
    assert rec.groups["sensor"]["model"] == "ILD1420-50"
    assert "Measuring range: 50.00mm" in rec.groups["sensor"]["getinfo"]
    assert [e["name"] for e in rec.events][:3] == ["fire", "rebound", "stop"]
    assert res.quicklook is not None and res.quicklook.stat().st_size > 10_000
    assert res.contact is not None and abs(res.contact["V_in"] - truth["V"]) < 0.01
    assert [f["kind"] for f in rec.faults] == (["error_value"] if bad.size else [])


def test_viscoelastic_shot_uses_the_solver(tmp_path):
    pytest.importorskip("labqc.materials")
    res = acquire("sim://laser?realtime=0&seed=2&id=ve", RIG, tmp_path / "ve.h5", figure=False)
    rec = read_record_h5(res.path)
    truth = rec.groups["simulation"]
    assert truth["contact_source"].startswith("labqc.solvers.simulate")
    assert truth["v_final"] < 0.6 * truth["V"], "a viscoelastic foam keeps energy"
    np.testing.assert_allclose(np.nanmax(rec.position), truth["x_surface"] + truth["u_max"],
                               atol=2e-5)


def test_faults_are_counted_and_flagged_not_numbers(tmp_path):
    res = _shot(tmp_path, "seed=4&id=faults&dropout=0.02&garbage=0.02&lose=0.01")
    rec = read_record_h5(res.path)
    c = rec.raw["counter"].astype(np.int64)
    gaps = int(np.sum(np.diff(c) % (1 << 18) - 1))
    assert gaps > 0 and res.n_lost == gaps == rec.attrs["n_lost"]
    bad = ~rec.valid
    assert bad.sum() == res.n_invalid > 0
    assert np.all(np.isnan(rec.position[bad])), "error values become NaN gaps"
    assert np.all(np.isin(rec.raw["distance"][bad], [262076, 262077]))
    assert np.any(rec.raw["distance"][bad] == 262076)
    assert np.all(np.isfinite(rec.position[~bad]))
    assert res.resyncs > 0 and res.discarded_bytes > 0 and rec.attrs["resyncs"] == res.resyncs
    kinds = {f["kind"] for f in rec.faults}
    assert {"lost", "error_value", "resync"} <= kinds
    lost_logged = sum(int(f["detail"].split()[0]) for f in rec.faults if f["kind"] == "lost")
    assert lost_logged == gaps
    dt = np.diff(rec.time)
    np.testing.assert_allclose(dt[np.diff(c) == 1], 1 / RATE, rtol=1e-9)


def test_disconnect_mid_shot_keeps_partial_file(tmp_path):
    with pytest.raises(AcquisitionError) as exc:
        _shot(tmp_path, "seed=5&id=dc&disconnect=0.12", name="dc.h5")
    msg = str(exc.value)
    assert "\n" not in msg and "kept in" in msg and "marked incomplete" in msg
    assert "disconnect" in msg
    tr = read_trace(tmp_path / "dc.h5")
    assert tr.meta["status"] == "incomplete" and tr.meta["complete"] is False
    assert tr.meta["end_reason"].startswith("disconnect")
    # the line dies 0.12 s after FIRE; t = 0 is the first sample after the pre-trigger buffer,
    # within a few samples of FIRE
    assert 0.10 < tr.t[-1] <= 0.12 + 3 / RATE, "data up to the disconnect are kept"
    assert tr.n > 240


def test_cli_disconnect_exits_nonzero_with_one_line(tmp_path):
    r = CliRunner().invoke(app, ["acquire", "--port", f"sim://laser?{FAST}&id=clidc&"
                                 "disconnect=0.1", "--rig", str(RIG), "--out",
                                 str(tmp_path / "c.h5"), "--quiet", "--no-figure"])
    assert r.exit_code == 1
    lines = [s for s in r.output.splitlines() if s.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: recording stopped (disconnect")
    assert read_trace(tmp_path / "c.h5").meta["status"] == "incomplete"


def test_replay_reproduces_the_data_exactly(tmp_path):
    res = _shot(tmp_path, "seed=6&id=rp&dropout=0.01&lose=0.005&garbage=0.01", name="o.h5")
    again = acquire(f"replay://{res.path}?speed=max", RIG, tmp_path / "again.h5",
                    settings=AcquisitionSettings(), figure=False)
    a, b = read_record_h5(res.path), read_record_h5(again.path)
    for k in ("time", "position", "valid"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    for k in a.raw:
        np.testing.assert_array_equal(a.raw[k], b.raw[k], err_msg=f"raw/{k}")
    assert b.attrs["n_lost"] == a.attrs["n_lost"] and b.attrs["end_reason"] == "rebound settled"
    assert b.groups["simulation"]["u_max"] == a.groups["simulation"]["u_max"]


def test_cli_acquire_and_replay(tmp_path):
    out = tmp_path / "cli.h5"
    r = CliRunner().invoke(app, ["acquire", "--port", f"sim://laser?{FAST}&id=cli", "--rig",
                                 str(RIG), "--out", str(out), "--specimen", "A7", "--quiet"])
    assert r.exit_code == 0, r.output
    assert "complete: rebound settled" in r.output and out.with_suffix(".png").exists()
    r = CliRunner().invoke(app, ["replay", str(out), "--out", str(tmp_path / "re.h5"),
                                 "--json", "--no-figure"])
    assert r.exit_code == 0, r.output
    import json

    d = json.loads(r.output)
    assert d["status"] == "complete"
    a, b = read_trace(out), read_trace(tmp_path / "re.h5")
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x[a.valid], b.x[b.valid])
    assert b.meta["kind"] == "replay" and b.meta["specimen_id"] == "A7"
    assert b.meta["replay_of_sha256"] == a.meta["sha256"]


def test_replay_at_recorded_pace(tmp_path):
    res = _shot(tmp_path, "seed=8&id=pace", name="p.h5", figure=False)
    again = acquire(f"replay://{res.path}?speed=4", RIG, tmp_path / "p2.h5", figure=False)
    np.testing.assert_array_equal(read_record_h5(res.path).raw["distance"],
                                  read_record_h5(again.path).raw["distance"])


def test_sensor_model_mismatch_is_refused_before_firing(tmp_path):
    text = RIG.read_text().replace('model = "ILD1420-50"', 'model = "ILD1420-25"').replace(
        "measuring_range_m = 0.05    # 50 mm", "measuring_range_m = 0.025")
    (tmp_path / "rig25.toml").write_text(text)
    with pytest.raises(AcquisitionError, match="is 'ILD1420-50' but the rig file .* expects "
                                               "'ILD1420-25'"):
        # the simulated rig carries the reference rig's 50 mm sensor (calib=), the rig file
        # given to acquisition a 25 mm one
        acquire(f"sim://laser?{FAST}&id=mm&calib={RIG.resolve()}", tmp_path / "rig25.toml",
                tmp_path / "mm.h5")
    assert not (tmp_path / "mm.h5").exists()


def test_sensor_check_refuses_to_fire_without_a_target(tmp_path):
    with pytest.raises(AcquisitionError, match=r"sensor check failed, not fired: only 0 % .*"
                                               r"262076: no peak available"):
        _shot(tmp_path, "id=blind&dropout=1", name="blind.h5")
    assert not (tmp_path / "blind.h5").exists()


def test_timeout_without_rebound_is_complete_and_says_so(tmp_path):
    res = _shot(tmp_path, "seed=9&id=to", name="to.h5", figure=False,
                settings=AcquisitionSettings(max_duration_s=0.1))
    assert res.end_reason == "timeout: no rebound within 0.1 s after FIRE"
    tr = read_trace(res.path)
    np.testing.assert_allclose(tr.t[-1], 0.1, atol=1 / RATE + 1e-12)


def test_50khz_stream_without_loss(tmp_path):
    """A short 50 kHz stream (the 10 s run is in benchmarks/acquisition.py)."""
    rig = tmp_path / "rig50k.toml"
    rig.write_text(RIG.read_text().replace(f"sample_rate_Hz = {RATE}", "sample_rate_Hz = 50000.0"))
    # 50 kHz is no ILD1420 rate: strict=0 lets the twin take it
    res = acquire(f"sim://laser?{FAST}&seed=10&id=fast&baud=8000000&strict=0", rig,
                  tmp_path / "50k.h5",
                  figure=False, settings=AcquisitionSettings(pretrigger_s=0.02,
                                                             laser_baudrate=8000000))
    rec = read_record_h5(res.path)
    c = rec.raw["counter"].astype(np.int64)
    assert res.n_lost == 0 and np.all(np.diff(c) % (1 << 18) == 1)
    assert rec.time.size > 15_000
    np.testing.assert_allclose(np.diff(rec.time), 2e-5, rtol=1e-9)


def test_settings_and_ports_are_validated(tmp_path):
    with pytest.raises(LabqcError, match="pretrigger_s = -1 outside"):
        AcquisitionSettings(pretrigger_s=-1)
    with pytest.raises(LabqcError, match="must end in .h5"):
        acquire("sim://", RIG, tmp_path / "x.csv")
    with pytest.raises(LabqcError, match="give the launcher's port"):
        acquire("/dev/ttyUSB9", RIG, tmp_path / "x.h5")
    assert launcher_url_for("sim://laser?v=0.3") == "sim://launcher?v=0.3"
    assert launcher_url_for("sim://") == "sim://launcher"
    assert launcher_url_for("replay:///a/b.h5?speed=max") == \
        "replay:///a/b.h5?speed=max&device=launcher"


def test_detect_contact_on_a_synthetic_trace():
    """Approach at 0.3 m/s, constant deceleration 7 m/s^2 in contact (60 ms), rebound at
    0.12 m/s: plateaus and the surface crossing are found to one sample."""
    t = np.arange(0, 0.4, 1e-3)
    tc, te, a = 0.1, 0.16, 7.0
    tau = t - tc
    x = np.where(t < tc, 0.3 * tau, 0.3 * tau - 0.5 * a * tau**2)
    xe = 0.3 * (te - tc) - 0.5 * a * (te - tc) ** 2
    x = np.where(t >= te, xe - 0.12 * (t - te), x)
    c = detect_contact(t, x, np.ones(t.size, bool), surface=0.0)
    np.testing.assert_allclose(c["V_in"], 0.3, rtol=1e-9)
    np.testing.assert_allclose(c["V_out"], 0.12, rtol=1e-9)
    assert abs(c["t_start"] - tc) <= 1e-3 + 1e-12 and abs(c["t_end"] - te) <= 2e-3 + 1e-12
    c2 = detect_contact(t, x, np.ones(t.size, bool))
    # the velocity method starts where v < 0.95 V_in: 0.05 V / a = 2.1 ms after touch, + 1 sample
    assert c2["method"] == "velocity plateaus" and abs(c2["t_start"] - tc) <= 3.2e-3


def test_acquired_shot_analysed_gives_the_simulated_values(tmp_path):
    """End to end: simulated viscoelastic shot -> trace file -> ``labqc analyse``.

    The analysis window starts after the air push (``--t-start 0.06``; the sled is in free run
    from t_free_start ~ 0.05 s): see the final report on analysing whole traces."""
    import json

    pytest.importorskip("labqc.materials")
    if "analyse" not in [c.name for c in app.registered_commands]:
        pytest.skip("labqc analyse is not available yet")
    res = acquire("sim://laser?realtime=0&seed=22&id=an", RIG, tmp_path / "an.h5", figure=False)
    truth = read_record_h5(res.path).groups["simulation"]
    assert res.contact["t_free_start"] < 0.06
    r = CliRunner().invoke(app, ["analyse", str(res.path), "--t-start", "0.06", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for key, rtol in (("V", 5e-3), ("u_max", 5e-3), ("t_u", 1e-2), ("v_final", 2e-2)):
        np.testing.assert_allclose(d[key], truth[key], rtol=rtol,
                                   err_msg=f"analysed {key} vs simulated (rtol {rtol})")


class _TinySensor:
    """Just what the converter asks of a driver: a 12-bit counter, counts of 1 mm, values
    above 100 are errors, 101 says "before the measuring range"."""

    counter_modulus = 1 << 12

    @staticmethod
    def is_error(c):
        return np.asarray(c) > 100

    @staticmethod
    def counts_to_m(c):
        return np.where(np.asarray(c) > 100, np.nan, np.asarray(c) * 1e-3)

    @staticmethod
    def out_of_range(c):
        return -(np.asarray(c) == 101).astype(np.int8)


def test_converter_unwraps_the_drivers_counter_and_finds_gaps_glitches_jumps():
    """Known measurement numbers k, counters (c0 + k) mod 4096 wrapping in the first chunk:
    lost samples, a glitch (dropped) and a jump (followed) against the truth."""
    from drivers.sensor import Samples
    from labqc.acquisition.convert import Converter

    conv = Converter(_TinySensor(), load_rig(RIG), has_counter=True)
    c0, mod = 4090, 1 << 12

    def chunk(k, counters=None, counts=None):
        k = np.asarray(k)
        c = (c0 + k) % mod if counters is None else np.asarray(counters)
        return conv.process(Samples(counts=np.full(k.size, 50, np.uint32) if counts is None
                                    else np.asarray(counts, np.uint32),
                                    counter=c.astype(np.uint32)))

    k1 = np.array([k for k in range(20) if k not in (5, 6)])
    b1 = chunk(k1)
    np.testing.assert_array_equal(b1["seq"], c0 + k1)
    assert conv.lost == 2
    k2 = np.arange(20, 30)
    c2 = list((c0 + k2[:5]) % mod) + [(c0 + 24 + 2000) % mod] + list((c0 + k2[5:]) % mod)
    b2 = chunk(np.arange(11), counters=c2)
    np.testing.assert_array_equal(b2["seq"], c0 + k2, err_msg="glitch dropped")
    k3 = np.arange(30, 40)
    c3 = np.where(k3 < 35, (c0 + k3) % mod, (c0 + k3 + 3000) % mod)
    b3 = chunk(k3, counters=c3)
    np.testing.assert_array_equal(b3["seq"], np.where(k3 < 35, c0 + k3, c0 + k3 + 3000))
    assert conv.lost == 2, "a jump is not a gap"
    kinds = [f[1] for f in conv.faults]
    assert kinds == ["lost", "glitch", "counter"]
    b4 = chunk([40, 41, 42], counters=(c0 + np.array([40, 41, 42]) + 3000) % mod,
               counts=[50, 150, 101])
    np.testing.assert_array_equal(b4["valid"], [True, False, False])
    np.testing.assert_array_equal(b4["back"], [False, False, True])
    assert b4["position"][0] == 0.05 and np.all(np.isnan(b4["position"][1:]))
    assert b4["timestamp"] is None and b4["counter"].dtype == np.uint32


def test_stop_rule_uses_the_out_of_range_flag_and_ignores_chunking():
    """Forward 12 mm, then the sled runs back during a dropout and the sensor says "before the
    range" at t = 50 ms: the rebound is there, the last sample kept is floor((50 + 20) ms ·
    rate); the answer is the same for any chunk size."""
    from labqc.acquisition.stop import StopRule

    rate = 1000.0
    t = np.arange(200) / rate
    x = np.minimum(t, 0.012)  # 1 m/s forward, stops at 12 mm
    valid = t < 0.03
    back = t >= 0.05
    settings = AcquisitionSettings(post_rebound_s=0.02, max_duration_s=1.0)
    for size in (1, 7, 200):
        rule = StopRule(0.0, settings)
        for i in range(0, t.size, size):
            sl = slice(i, i + size)
            cut = rule.cut(t[sl], x[sl], valid[sl], back[sl], rate)
            if cut is not None:
                break
        assert rule.t_rebound == 0.05 and rule.reason == "rebound settled"
        assert i + cut - 1 == 70, f"last kept sample (chunks of {size})"
    rule = StopRule(0.0, settings)
    assert rule.cut(t, x, valid, np.zeros(t.size, bool), rate) is None, "no rebound: go on"
