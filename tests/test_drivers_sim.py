"""The simulated rig: physics against closed forms, the sensor firmware byte for byte, faults,
and the driver on a real pseudo-terminal fed by the simulator in another thread."""

from __future__ import annotations

import math

import numpy as np
import pytest
import serial
from scipy.special import beta

import drivers.sim  # noqa: F401
from drivers.optoncdt.codec import RAW_MAX, StreamDecoder, counts_to_m, m_to_counts
from drivers.optoncdt.ild1420 import ILD1420
from drivers.sim.physics import RigPhysics, Trajectory, hertz_contact
from drivers.sim.rig import SimConfig
from labqc.rig import reference_rig

REF = reference_rig().impactor  # the reference rig's sled: M [kg], R [m], friction [N], V [m/s]

ELASTIC = (("E", 165e3),)


# ------------------------------------------------------------------------------ physics

def test_hertz_contact_matches_closed_form_without_friction():
    p = RigPhysics(M=REF.M, R=REF.R, friction=0.0, V=REF.V, foam="ELASTIC", foam_params=ELASTIC)
    c = hertz_contact(p)
    Y = 165e3
    u_el = (15 / 16) ** 0.4 * p.R**-0.2 * p.M**0.4 * p.V**0.8 * Y**-0.4
    theta = 0.4 * beta(0.4, 0.5) * u_el / p.V
    np.testing.assert_allclose(c.u_max, u_el, rtol=1e-7, err_msg="u_max = u_el (Hertz)")
    np.testing.assert_allclose(c.t_u, theta, rtol=1e-6, err_msg="t_u = theta")
    np.testing.assert_allclose(c.t_contact, 2 * theta, rtol=1e-6, err_msg="contact = 2 theta")
    np.testing.assert_allclose(c.v_final, p.V, rtol=1e-8, err_msg="elastic: rebound at V")


def test_hertz_contact_with_friction_balances_energy():
    p = RigPhysics(friction=REF.friction, foam="ELASTIC", foam_params=ELASTIC)
    assert p.friction > 0
    c = hertz_contact(p)
    lost = 0.5 * p.M * (p.V**2 - c.v_final**2)
    np.testing.assert_allclose(lost, p.friction * 2 * c.u_max, rtol=1e-6,
                               err_msg="kinetic energy lost = friction x path in contact")


def test_trajectory_pieces_join_and_hit_at_V():
    c = hertz_contact(RigPhysics(foam="ELASTIC", foam_params=ELASTIC))
    tr = Trajectory(c, V=REF.V, M=REF.M, friction=REF.friction, x_rest=0.002, x_surface=0.03)
    eps = 1e-9
    for tb in (tr.latency, tr.t_launch_end, tr.t_contact_start, tr.t_separation):
        a, b = tr.position([tb - eps, tb + eps])
        assert abs(a - b) < 1e-9, f"position jumps at t={tb}"
    h = 1e-7
    v = (tr.position([tr.t_contact_start])[0] - tr.position([tr.t_contact_start - h])[0]) / h
    np.testing.assert_allclose(v, REF.V, rtol=1e-5, err_msg="impact velocity at the surface")
    np.testing.assert_allclose(tr.position([tr.t_contact_start])[0], 0.03, atol=1e-12)
    assert tr.position([0.0, tr.latency])[0] == 0.002
    x_end = tr.position([tr.t_separation + 10.0])[0]
    np.testing.assert_allclose(x_end, tr.x_final, atol=1e-12, err_msg="comes to rest")


def test_sim_options_are_validated():
    with pytest.raises(ValueError, match="v='fast' is not a number"):
        SimConfig.from_query("v=fast")
    with pytest.raises(ValueError, match=r"dropout=.* outside the allowed range \[0, 1\]"):
        SimConfig.from_query("dropout=2")
    with pytest.raises(ValueError, match="contact='fem'"):
        SimConfig.from_query("contact=fem")
    with pytest.raises(ValueError, match="unknown option 'colour'"):
        SimConfig.from_query("colour=red")
    assert SimConfig.from_query("E_inf=2e5").foam_params == {"E_inf": 2e5}


# ------------------------------------------------------------------------------ sensor firmware

def _port(q: str):
    return serial.serial_for_url(f"sim://laser?realtime=0&contact=hertz&{q}", timeout=0.01)


def _ask(p, line: bytes) -> bytes:
    p.write(line + b"\r\n")
    out = b""
    for _ in range(200):
        out += p.read(4096)
        if out.endswith(b"->"):
            return out
    raise AssertionError(f"no prompt after {line!r}: {out[-50:]!r}")


def test_firmware_replies_byte_exact():
    with _port("id=fw1") as p:
        assert _ask(p, b"OUTPUT NONE").endswith(b"->")  # quiet line from here on
        assert _ask(p, b"GETINFO") == (
            b"Name: ILD1420-50\r\nSerial: SIM00001\r\nOption: 000\r\nArticle: 0000000\r\n"
            b"Cable head: Wire\r\nMeasuring range: 50.00mm\r\nVersion: sim.001\r\n"
            b"Hardware-rev: 00\r\nBoot-version: 000.000\r\n->")
        rate = reference_rig().sensor.sample_rate
        assert _ask(p, b"MEASRATE") == f"MEASRATE {rate / 1e3:.3f}\r\n->".encode()
        assert _ask(p, b"MEASRATE 4") == b"->"
        assert _ask(p, b"MEASRATE") == b"MEASRATE 4.000\r\n->"
        assert _ask(p, b"OUTADD_RS422 TIMESTAMP COUNTER") == b"->"
        assert _ask(p, b"OUTADD_RS422") == b"OUTADD_RS422 COUNTER TIMESTAMP\r\n->"
        assert _ask(p, b"GETOUTINFO_RS422") == b"GETOUTINFO_RS422 DIST1 COUNTER TIMESTAMP\r\n->"
        assert _ask(p, b"TRIGGERSW") == b"E213 Trigger mode is not SOFTWARE\r\n->"
        assert _ask(p, b"TRIGGER SOFTWARE") == b"->"
        assert _ask(p, b"TRIGGERCOUNT 20000") == b"E211 Value out of range\r\n->"
        assert _ask(p, b"OUTPUT USB") == b"E210 Wrong parameter USB, allowed NONE | RS422 | " \
                                         b"ANALOG\r\n->"
        assert _ask(p, b"FOO") == b"E200 Unknown command FOO\r\n->"
        assert _ask(p, b"ECHO ON") == b"ECHO ON\r\n->"
        assert _ask(p, b"OUTPUT") == b"OUTPUT\r\nOUTPUT NONE\r\n->"


def test_strict_rates_refuse_what_an_ild1420_cannot_do():
    with _port("id=fw2") as p:  # strict by default
        _ask(p, b"OUTPUT NONE")
        assert _ask(p, b"MEASRATE 1.2").startswith(b"E211 Value out of range, allowed 0.25")
        assert _ask(p, b"MEASRATE 2") == b"->"
    with _port("id=fw3&strict=0") as p:
        _ask(p, b"OUTPUT NONE")
        assert _ask(p, b"MEASRATE 1.2") == b"->"


def _stream(q: str, n: int, outputs=("COUNTER", "TIMESTAMP"), fire=False):
    """n samples from a fresh sim port through the real driver."""
    port = _port(q)
    s = ILD1420(port)
    s.output = "NONE"
    s.get_info()
    s.configure_outputs(outputs)
    if fire:
        port.rig._fire()
    s.start_stream()
    parts, got = [], 0
    while got < n:
        x = s.read_samples(timeout=0.05)
        parts.append(x)
        got += x.n
    return s, port, parts


def _cat(parts, field):
    return np.concatenate([getattr(p, field) for p in parts])


def test_quantisation_and_noise_at_rest():
    s, port, parts = _stream("id=q0&noise=0", 500)
    counts = _cat(parts, "counts")
    expect = m_to_counts(port.rig.trajectory.x_rest, 0.05)
    assert np.all(counts == expect), "no noise: every count equals the rest reading's count"
    port.close()
    s, port, parts = _stream("id=q1&noise=2e-6&seed=4", 20000)
    d = counts_to_m(_cat(parts, "counts"), 0.05)
    step = 1.02 * 0.05 / RAW_MAX
    want = math.sqrt(2e-6**2 + step**2 / 12)
    np.testing.assert_allclose(np.std(d), want, rtol=0.03,
                               err_msg="std = sqrt(noise^2 + step^2/12) within 3 % (n=20000)")
    port.close()


def test_counter_and_timestamp_follow_the_rate():
    s, port, parts = _stream("id=ct&rate=2000", 3000)
    c = _cat(parts, "counter").astype(np.int64)
    ts = _cat(parts, "timestamp").astype(np.int64)
    assert np.all(np.diff(c) == 1)
    np.testing.assert_allclose(np.diff(ts), 1e5 / 2000, atol=1.0,
                               err_msg="timestamp step = 10 us ticks per 1/2000 s (+-1 tick)")
    port.close()


def test_out_of_range_gives_error_values():
    s, port, parts = _stream("id=or1&rest=-0.01", 100)
    assert np.all(_cat(parts, "counts") == 262077), "before the range: 262077"
    port.close()
    # a very soft elastic foam: the sled runs past the end of the range at the deepest point
    s, port, parts = _stream("id=or2&foam=ELASTIC&E=5e3", 1200, fire=True)
    counts = _cat(parts, "counts")
    assert np.any(counts == 262078), "after the range: 262078"
    assert np.all((counts <= RAW_MAX) | (counts == 262078) | (counts == 262077))
    port.close()


def test_dropouts_are_error_values_at_the_requested_rate():
    s, port, parts = _stream("id=do&dropout=0.05&dropout_len=3&seed=7", 30000)
    counts = _cat(parts, "counts")
    frac = np.mean(counts == 262076)
    # bursts start with q = 1 - (1 - p)^(1/3): a sample is clean with prob (1 - q)^3 = 1 - p;
    # binomial-like spread with bursts of 3: sigma ~ sqrt(3 p / n) = 0.0022
    assert abs(frac - 0.05) < 0.007, f"dropout fraction {frac:.4f}, expected 0.05 +- 0.007"
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate(([0], counts == 262076, [0])))))[::2]
    # bursts of dropout_len (3) samples; only those cut by a generation chunk are shorter
    assert np.median(runs) == 3 and np.mean(runs < 3) < 0.05, "dropouts come in bursts of 3"
    assert np.all(np.diff(_cat(parts, "counter").astype(np.int64)) == 1), "nothing lost"
    port.close()


def test_baud_limit_drops_blocks_and_flags_262075():
    # 4 kHz x 12 bytes = 48 kB/s needs 480 kBd; at 115200 Bd only 24 % of blocks fit
    s, port, parts = _stream("id=bd&rate=4000&baud=115200", 2000)
    c = _cat(parts, "counter").astype(np.int64)
    counts = _cat(parts, "counts")
    kept = c.size / (c[-1] - c[0] + 1)
    np.testing.assert_allclose(kept, 115200 / 10 / 12 / 4000, rtol=0.02,
                               err_msg="fraction of blocks that fit the baud rate")
    after_gap = np.concatenate(([False], np.diff(c) > 1))
    assert np.all(counts[after_gap] == 262075), "the block after a skip carries 262075"
    port.close()


def test_lost_blocks_show_as_counter_gaps():
    s, port, parts = _stream("id=lo&lose=0.01&seed=3", 20000)
    c = _cat(parts, "counter").astype(np.int64)
    gaps = int(np.sum(np.diff(c) - 1))
    emu = port.rig.sensor
    assert gaps > 100
    # every block the line lost before the last one decoded shows as a gap
    assert gaps <= emu.blocks_lost and emu.blocks_lost - gaps < 10
    port.close()


def test_garbage_bytes_resynchronise_without_losing_blocks():
    s, port, parts = _stream("id=gb&garbage=0.02&seed=5", 20000)
    c = _cat(parts, "counter").astype(np.int64)
    assert np.all(np.diff(c) == 1), "garbage between blocks must not cost a single block"
    assert sum(p.resyncs for p in parts) > 200
    assert port.rig.sensor.garbage_bytes > 0
    port.close()


def test_disconnect_raises_like_a_pulled_adapter():
    port = _port("id=dc&disconnect=0.05")
    port.rig._fire()
    port.write(b"TRIGGER NONE\r\n")
    with pytest.raises(serial.SerialException, match="device disconnected"):
        for _ in range(1000):
            port.read(4096)
    port.close()


def test_decoder_sees_replies_inside_the_simulated_stream():
    """The simulator interleaves replies with values; the decoder must recover both."""
    with _port("id=mid") as p:
        p.write(b"OUTADD_RS422 COUNTER\r\n")
        data = p.read(1000)
        p.write(b"MEASRATE\r\n")
        for _ in range(50):
            data += p.read(1000)
        dec = StreamDecoder(1)
        r = dec.feed(data)
        assert r.n > 0
        reply = f"MEASRATE {reference_rig().sensor.sample_rate / 1e3:.3f}".encode()
        assert reply + b"\r\n->" in r.text
        i = data.index(reply)
        assert i > 6 and data[i - 1] >= 0x80, "reply preceded by binary values"


def test_driver_over_a_real_pty_fed_by_the_simulator_thread(tmp_path):
    """The real OS serial path: termios, a pty, the simulator in another thread, and a whole
    acquisition through it."""
    from drivers.sim.pty import PtyBridge
    from labqc.acquisition import acquire
    from labqc.calibration import reference_rig_path
    from labqc.io import read_trace

    q = "realtime=1&seed=11&id=pty"
    with PtyBridge(f"sim://laser?{q}") as bridge:
        assert bridge.path.startswith("/dev/")
        res = acquire(bridge.path, reference_rig_path(), tmp_path / "pty.h5",
                      launcher=f"sim://launcher?{q}", figure=False)
        truth = bridge.port.sim_truth
    assert res.status == "complete" and res.n_lost == 0
    tr = read_trace(tmp_path / "pty.h5")
    x_max = np.nanmax(tr.x)
    np.testing.assert_allclose(x_max, truth["x_surface"] + truth["u_max"], atol=2e-5,
                               err_msg="peak position through the pty (sampling + noise 20 um)")
