"""Impact kinematics on analytic traces (Hertz closed forms, Hunt–Crossley), bad traces."""

import math

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.signal import RigParams, analyse_impact, apply_sensor_calibration
from labqc.signal.kinematics import CONTRACT_KEYS
from labqc.signal.synthetic import hertz_contact, synthetic_trace
from labqc.trace import Trace

FS = 1200.0
DT = 1 / FS
R, M, V = 0.025, 6.28, 0.285
Y = 2.0e6  # indentation modulus [Pa]: u_el ≈ 4.6 mm, contact ≈ 48 ms ≈ 57 samples
FRICTION = 0.42  # N, the reference rig's 6.28 kg x 0.067 m/s²


def hertz_closed_form(Y, R, M, V):
    """PHYSICS.md §3: u_el, a_el, θ (half contact time)."""
    u_el = (15 / 16) ** 0.4 * R ** -0.2 * M ** 0.4 * V ** 0.8 * Y ** -0.4
    a_el = 4 / 3 * (15 / 16) ** 0.6 * R ** 0.2 * M ** -0.4 * V ** 1.2 * Y ** 0.4
    from scipy.special import beta

    theta = 0.4 * beta(0.4, 0.5) * u_el / V
    return u_el, a_el, theta


@pytest.fixture(scope="module")
def elastic():
    return hertz_contact(Y, R, M, V)


@pytest.fixture(scope="module")
def damped():
    """Hunt–Crossley damped contact with rail friction: restitution ≈ 0.6, t_a < t_u."""
    return hertz_contact(Y, R, M, V, friction_force=FRICTION, damping=4.0)


def test_generator_matches_hertz_closed_form(elastic):
    u_el, a_el, theta = hertz_closed_form(Y, R, M, V)
    assert elastic.u_max == pytest.approx(u_el, rel=1e-7), "u_max = u_el"
    assert elastic.a_max == pytest.approx(a_el, rel=1e-6), "a_max = a_el"
    assert elastic.t_u == pytest.approx(theta, rel=1e-6), "t_u = θ"
    assert elastic.t_contact == pytest.approx(2 * theta, rel=1e-7), "contact = 2θ"
    assert elastic.v_final == pytest.approx(V, rel=1e-7), "elastic rebound"
    assert elastic.u_max * elastic.a_max == pytest.approx(1.25 * V ** 2, rel=1e-6)


def test_elastic_impact_against_closed_form(elastic):
    """Frictionless Hertz impact, 2 µm noise, 16-bit/50 mm quantisation, surface known."""
    u_el, a_el, theta = hertz_closed_form(Y, R, M, V)
    tr, truth = synthetic_trace(elastic, V, 0.0, seed=11)
    r = analyse_impact(tr, surface_position=truth["surface"], M=M, R=R)
    assert r.V == pytest.approx(V, rel=5e-4), "V within 0.05 %"
    assert abs(r.friction_decel) < 4 * r.uncertainty["friction_decel"] + 1e-3
    assert r.u_max == pytest.approx(u_el, rel=5e-3), "u_max within 0.5 % of u_el"
    assert abs(r.t_u - theta) < DT, "t_u within one sample of θ"
    assert r.a_max == pytest.approx(a_el, rel=0.03), "a_max within 3 % of a_el"
    assert r.v_final == pytest.approx(V, rel=5e-3), "v_final within 0.5 % of V"
    assert abs(r.t_contact - 2 * theta) < 3 * DT, "contact time within 3 samples of 2θ"
    assert r.restitution == pytest.approx(1.0, abs=5e-3)
    assert r.energy_return == pytest.approx(100.0, abs=1.0)
    assert r.peak_g == pytest.approx(r.a_max / 9.80665, rel=1e-12)
    assert abs(r.energy_absorbed) < 3 * r.uncertainty["energy_absorbed"] + 1e-4
    assert r.energy_in == pytest.approx(0.5 * M * V ** 2, rel=1e-3)
    assert r.force_max == pytest.approx(M * a_el, rel=0.03)
    assert r.onset_method == "surface reference"
    assert r.window_auto and r.window_rule in ("min-rmse", "noise-target")
    assert r.checks["free_run_quadratic"] and r.checks["rebound"]
    # the penetration history passes the closed-form loading branch
    assert r.u.max() == pytest.approx(u_el, rel=1e-2)


def test_damped_impact_with_friction(damped):
    tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=3)
    r = analyse_impact(tr, surface_position=truth["surface"], M=M)
    d = FRICTION / M
    assert abs(r.friction_decel - d) < 4 * r.uncertainty["friction_decel"], (
        f"friction {r.friction_decel:.4f} vs {d:.4f} m/s² within 4σ")
    assert r.V == pytest.approx(V, rel=5e-3)
    assert r.u_max == pytest.approx(damped.u_max, rel=1e-2)
    assert abs(r.t_u - damped.t_u) < DT
    assert r.v_final == pytest.approx(damped.v_final, rel=2e-2)
    assert r.a_max == pytest.approx(damped.a_max, rel=0.05)
    assert r.t_a < r.t_u, "deceleration peak before the penetration peak"
    assert r.restitution == pytest.approx(damped.v_final / V, rel=2e-2)
    assert r.friction_decel_after == pytest.approx(d, abs=0.05)


def test_friction_correction_of_v_final(damped):
    """Over a long rebound run the sled slows noticeably; extrapolating the friction-
    decelerated free run back to separation recovers v_final within 1 %, while the mean
    speed of the run (no correction) is off by more than three times that."""
    d = FRICTION / M
    tr, truth = synthetic_trace(damped, V, d, seed=3, post=0.3)
    r = analyse_impact(tr, surface_position=truth["surface"])
    assert r.v_final == pytest.approx(damped.v_final, rel=1e-2)
    t_sep = truth["t_onset"] + truth["t_contact"]
    tail = (tr.t > t_sep + 0.01) & np.isfinite(tr.x)  # the sled leaves the range at the end
    mean_speed = -np.polyfit(tr.t[tail], tr.x[tail], 1)[0]  # no friction correction
    assert abs(mean_speed / damped.v_final - 1) > 0.03, "the correction is not negligible"


def test_without_surface_reference_errors_within_uncertainty(damped):
    """The onset is then fitted: less accurate, but the reported uncertainty covers it."""
    for seed in range(4):
        tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=seed)
        r = analyse_impact(tr)
        assert r.onset_method == "departure fit"
        assert abs(r.t_onset - truth["t_onset"]) < 3 * r.uncertainty["t_contact"] + 0.5 * DT
        for key in ("u_max", "t_u", "v_final", "V"):
            err = abs(getattr(r, key) - truth[key])
            assert err <= 3 * r.uncertainty[key], (
                f"seed {seed}: {key} error {err:.3g} > 3 x uncertainty "
                f"{r.uncertainty[key]:.3g}")
        assert r.u_max == pytest.approx(damped.u_max, rel=0.06)


def test_uncertainties_cover_errors_with_reference(damped):
    misses = 0
    for seed in range(6):
        tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=100 + seed)
        r = analyse_impact(tr, surface_position=truth["surface"])
        for key in ("V", "u_max", "t_u", "a_max", "v_final"):
            if abs(getattr(r, key) - truth[key]) > 3 * r.uncertainty[key]:
                misses += 1
    assert misses <= 1, f"{misses} of 30 feature errors exceed 3 x their uncertainty"


def test_nonuniform_timestamps_and_short_gaps(damped):
    """Jittered sampling (exact timestamps) and a few dropouts: same accuracy."""
    rng = np.random.default_rng(5)
    tr, truth = synthetic_trace(damped, V, FRICTION / M, fs=20 * FS, noise=2e-6, seed=5)
    # resample: keep every 20th sample with a random offset of up to ±6 (±0.25 period)
    pick = np.arange(10, tr.n - 10, 20) + rng.integers(-6, 7, size=(tr.n - 20 + 19) // 20)
    pick = np.unique(pick[(pick >= 0) & (pick < tr.n)])
    t, x = tr.t[pick], tr.x[pick].copy()
    x[[40, 41, 90, 130]] = np.nan  # sensor error values, one inside the contact
    r = analyse_impact(Trace.from_arrays(t, x), surface_position=truth["surface"])
    assert any("short gap" in w for w in r.warnings)
    assert r.V == pytest.approx(V, rel=5e-3)
    assert r.u_max == pytest.approx(damped.u_max, rel=1e-2)
    assert abs(r.t_u - damped.t_u) < DT
    assert r.v_final == pytest.approx(damped.v_final, rel=2e-2)
    assert r.a_max == pytest.approx(damped.a_max, rel=0.05)


def test_user_window_wins_and_summary_keys(damped):
    tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=8)
    r = analyse_impact(tr, surface_position=truth["surface"], window=9, order=2)
    assert r.window == 9 and r.order == 2 and not r.window_auto and r.window_rule == "user"
    s = r.summary()
    for key in CONTRACT_KEYS:
        assert key in s and key in s["uncertainty"], key
        assert math.isfinite(s[key]) and math.isfinite(s["uncertainty"][key])
    assert s["smoothing"]["window"] == 9 and s["smoothing"]["order"] == 2
    assert s["smoothing"]["window_s"] == pytest.approx(9 * DT, rel=1e-9)
    assert s["provenance"]["version"]
    assert set(r.sensitivity["a_max"]) >= {"9"}
    # coarse smoothing gives a larger, noisier peak deceleration than the automatic window
    r_auto = analyse_impact(tr, surface_position=truth["surface"])
    assert r_auto.window > 9
    assert r_auto.uncertainty["a_max"] < r.uncertainty["a_max"]


def test_rig_params_from_reference_calibration():
    cal = pytest.importorskip("labqc.calibration")
    rig = cal.load_rig(cal.reference_rig_path())
    p = RigParams.from_calibration(rig)
    assert p.M == pytest.approx(6.28) and p.R == pytest.approx(0.025)
    assert p.surface_position == pytest.approx(rig.sensor.surface_position)
    lo, hi = p.position_range
    assert lo == pytest.approx(-0.0005) and hi == pytest.approx(0.0505)


def test_sensor_calibration_applied_to_readings(damped):
    """A trace of readings from a sensor mounted the other way (sign −1, offset) gives the
    same result once the sensor calibration is applied."""
    cal = pytest.importorskip("labqc.calibration")
    sensor = cal.SensorCalibration(model="ILD1420-50", measuring_range=0.05, sign=-1,
                                   offset=0.06)
    tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=9)
    readings = Trace.from_arrays(tr.t, sensor.to_reading(tr.x))
    with pytest.raises(LabqcError, match="sign"):
        analyse_impact(readings)
    r = analyse_impact(apply_sensor_calibration(readings, sensor),
                       surface_position=truth["surface"])
    r0 = analyse_impact(tr, surface_position=truth["surface"])
    assert r.u_max == pytest.approx(r0.u_max, rel=1e-9)
    assert r.v_final == pytest.approx(r0.v_final, rel=1e-9)


def test_launch_phase_and_rest_are_excluded(damped):
    """A record that starts with the sled at rest and the air launch (8 m/s² for ~36 ms)
    before the free run: the free run is found after the launch; V and friction are right."""
    from labqc.signal.synthetic import ild_quantise

    d = FRICTION / M
    tr, truth = synthetic_trace(damped, V, d, seed=12, bits=None, noise=0.0, pre=0.08,
                                surface=0.04)
    x0, v0 = tr.x[0], V + d * truth["t_onset"]  # state at the first free-run sample
    A = 8.0
    t_launch = v0 / A
    n_launch = int(np.ceil(t_launch * FS))
    n_rest = 120
    tl = -(np.arange(n_launch + n_rest, 0, -1)) / FS  # times before the first sample
    launch_start = -t_launch
    xl = np.where(tl < launch_start, x0 - 0.5 * A * t_launch ** 2,
                  x0 - 0.5 * A * t_launch ** 2 + 0.5 * A * (tl - launch_start) ** 2)
    t = np.concatenate([tl, tr.t]) - tl[0]
    rng = np.random.default_rng(12)
    x = ild_quantise(np.concatenate([xl, tr.x]) + rng.normal(0, 2e-6, t.size))
    r = analyse_impact(Trace.from_arrays(t, x), surface_position=truth["surface"])
    t_free0 = r.provenance["free_run_before"][0]
    launch_end = -tl[0]  # the launch runs from -tl[0] + launch_start to here
    assert launch_end <= t_free0 < launch_end + 0.015, (
        f"free run from {t_free0:.4f} s: after the launch end {launch_end:.4f} s, "
        f"within 15 ms")
    assert r.V == pytest.approx(V, rel=2e-3)
    assert abs(r.friction_decel - d) < 4 * r.uncertainty["friction_decel"]
    assert r.checks["free_run_quadratic"]
    assert r.u_max == pytest.approx(damped.u_max, rel=1e-2)
    assert r.v_final == pytest.approx(damped.v_final, rel=2e-2)


def test_disturbance_far_after_rebound_ends_the_free_run(damped):
    """The sled is stopped by a buffer 60 ms after separation: the rebound free run ends
    there (warning) and the impact is still analysed."""
    tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=13, post=0.15)
    ib = int(np.searchsorted(tr.t, truth["t_onset"] + truth["t_contact"] + 0.06))
    x = tr.x.copy()
    x[ib:] = x[ib] + np.random.default_rng(13).normal(0, 2e-6, x.size - ib)
    r = analyse_impact(Trace.from_arrays(tr.t, x), surface_position=truth["surface"])
    assert any("disturbed" in w for w in r.warnings)
    assert r.provenance["free_run_after"][1] < tr.t[ib]
    assert r.v_final == pytest.approx(damped.v_final, rel=2e-2)


def test_free_run_that_is_not_constant_deceleration_is_flagged(damped):
    """Friction that grows during the approach (a jerk of the free run) is reported."""
    tr, truth = synthetic_trace(damped, V, FRICTION / M, seed=14)
    tau = tr.t - truth["t_onset"]
    x = tr.x + np.where(tau < 0, 2.0 * tau ** 3, 0.0)  # up to 1 µm·(tau/8 ms)^3
    r = analyse_impact(Trace.from_arrays(tr.t, x), surface_position=truth["surface"])
    assert not r.checks["free_run_quadratic"]
    assert any("not a constant-deceleration motion" in w for w in r.warnings)
    r0 = analyse_impact(tr, surface_position=truth["surface"], M=M)
    assert r0.checks["free_run_quadratic"] and not r0.warnings


# --------------------------------------------------------------------- bad traces

@pytest.fixture(scope="module")
def base_trace(damped):
    return synthetic_trace(damped, V, FRICTION / M, seed=21)


def _with(tr, x=None, t=None):
    return Trace.from_arrays(tr.t if t is None else t, tr.x if x is None else x)


def test_bad_too_short(base_trace):
    tr, _ = base_trace
    with pytest.raises(LabqcError, match="too short"):
        analyse_impact(Trace.from_arrays(tr.t[:20], tr.x[:20]))
    on = int(np.searchsorted(tr.t, base_trace[1]["t_onset"]))
    with pytest.raises(LabqcError, match="too short before contact"):
        analyse_impact(Trace.from_arrays(tr.t[on - 3:], tr.x[on - 3:]))
    sep = int(np.searchsorted(tr.t, base_trace[1]["t_onset"] + base_trace[1]["t_contact"]))
    with pytest.raises(LabqcError, match="too short after rebound|no rebound"):
        analyse_impact(Trace.from_arrays(tr.t[:sep + 4], tr.x[:sep + 4]))


def test_bad_no_contact():
    t = np.arange(300) / FS
    # free run decelerated by friction only, ends still moving: no turning point
    x = 0.01 + 0.1 * t - 0.5 * 0.067 * t ** 2
    with pytest.raises(LabqcError, match="no rebound found"):
        analyse_impact(Trace.from_arrays(t, x))
    # a slow sled stopped by friction, no impact
    ts = np.minimum(t, 0.15)
    x = 0.01 + 0.01 * ts - 0.5 * 0.0667 * ts ** 2 + np.random.default_rng(1).normal(0, 2e-6,
                                                                                     t.size)
    with pytest.raises(LabqcError, match="no contact found"):
        analyse_impact(Trace.from_arrays(t, x))
    # wrong orientation: moving away from the start
    with pytest.raises(LabqcError, match="sign"):
        analyse_impact(Trace.from_arrays(t, -x))


def test_bad_sensor_errors_and_nan_runs(base_trace):
    tr, truth = base_trace
    i = int(np.searchsorted(tr.t, truth["t_onset"] + truth["t_u"]))
    x = tr.x.copy()
    x[i - 5:i + 5] = np.nan  # the sensor lost the target at the peak
    with pytest.raises(LabqcError, match=r"gap too long.*sensor out of range / error codes"):
        analyse_impact(_with(tr, x))
    x = tr.x.copy()
    x[i - 3:i + 2] = 0.2035  # error values (5 samples, e.g. 262078 'peak after range')
    with pytest.raises(LabqcError, match="gap too long"):
        analyse_impact(_with(tr, x))
    x = tr.x.copy()
    x[i:i + 20] = 0.2035  # a long run of error values is a jump
    with pytest.raises(LabqcError, match="jumps"):
        analyse_impact(_with(tr, x))
    x = tr.x.copy()
    x[i - 40] = 0.2035  # one error value: removed and reported, result unchanged
    r = analyse_impact(_with(tr, x), surface_position=truth["surface"])
    assert any("spike" in w for w in r.warnings)
    # out of the calibrated measuring range
    rig = RigParams(position_range=(0.0, 0.032))
    with pytest.raises(LabqcError, match="sensor out of range: positions outside the calib"):
        analyse_impact(tr, rig)


def test_bad_saturation(base_trace):
    tr, truth = base_trace
    clip = truth["surface"] + 0.8 * truth["u_max"]
    with pytest.raises(LabqcError, match="saturation"):
        analyse_impact(_with(tr, np.minimum(tr.x, clip)))
    rig = RigParams(position_range=(-0.0005, float(tr.x.max()) + 1e-6))
    with pytest.raises(LabqcError, match="saturation.*end of the sensor's range"):
        analyse_impact(tr, rig)


def test_bad_second_impact(base_trace):
    tr, truth = base_trace
    # the sled bounces back at t_b and retraces its path: it hits the specimen again
    t_b = truth["t_onset"] + truth["t_contact"] + 0.05
    ib = int(np.searchsorted(tr.t, t_b))
    n_extra = 250
    x = np.concatenate([tr.x[:ib], tr.x[ib - 1::-1][:n_extra]])
    t = np.arange(x.size) / FS
    with pytest.raises(LabqcError, match="second impact.*t_end="):
        analyse_impact(Trace.from_arrays(t, x))
    # cropping before the bounce analyses the first impact
    r = analyse_impact(Trace.from_arrays(t, x), t_end=t_b - 0.005,
                       surface_position=truth["surface"])
    assert r.u_max == pytest.approx(truth["u_max"], rel=1e-2)


def test_bad_timestamps_and_settings(base_trace):
    tr, _ = base_trace
    t = tr.t.copy()
    t[50] = t[49]
    with pytest.raises(LabqcError, match="increase strictly"):
        analyse_impact(Trace.from_arrays(t, tr.x))
    with pytest.raises(LabqcError, match="window must be an odd"):
        analyse_impact(tr, window=8)
    with pytest.raises(LabqcError, match="order must be"):
        analyse_impact(tr, order=1)
    with pytest.raises(LabqcError, match="unknown analysis option"):
        analyse_impact(tr, smoothness=3)
    with pytest.raises(LabqcError, match="surface reference .* not crossed"):
        analyse_impact(tr, surface_position=0.2)


def test_candidate_windows_dense_then_geometric():
    """All odd windows while there are at most 40 (the rig's 1.2 kHz traces: unchanged), a
    geometric grid of 40 beyond (fast sampling: the full sweep costs O(n²) in the contact's
    samples; 84 s at 50 kHz before)."""
    from labqc.signal.window import candidate_windows

    assert candidate_windows(5, 47) == list(range(5, 48, 2))
    c = candidate_windows(5, 2001)
    assert len(c) <= 40 and c[0] == 5 and c[-1] == 2001
    assert all(k % 2 == 1 for k in c) and c == sorted(set(c))
    ratios = np.diff(np.log(c[10:]))
    assert ratios.max() < 1.5 * ratios.min() + 0.05, "roughly geometric"
