"""Bounded work: large CSV traces are read and analysed within time and memory limits."""

import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labqc.errors import LabqcError
from labqc.io import read_trace
from labqc.io.csvfile import _read_columns_fast, read_trace_csv, write_trace_csv
from labqc.signal.synthetic import hertz_contact, synthetic_trace


def _slow_read(path):
    """The line-by-line reader alone (the fast path switched off): the oracle."""
    import labqc.io.csvfile as csvfile

    saved = csvfile._read_columns_fast
    csvfile._read_columns_fast = lambda *a: None
    try:
        return read_trace_csv(path)
    finally:
        csvfile._read_columns_fast = saved


def _trace(**kw):
    return synthetic_trace(hertz_contact(165e3, 0.025, 6.28, 0.285, 0.42, damping=1.0), 0.285,
                           0.067, noise=2e-6, surface=0.03, seed=1, **kw)


def test_fast_csv_reader_gives_the_same_floats_as_the_line_reader(tmp_path):
    tr, _ = _trace()
    valid = np.ones(tr.n, bool)
    valid[[5, 17]] = False
    tr = type(tr).from_arrays(tr.t, tr.x, valid=valid, meta={"lot_id": "L1"})
    path = write_trace_csv(tr, tmp_path / "t.csv")
    assert _read_columns_fast(path, ",") is not None, "a labqc CSV must take the fast path"
    a, b = read_trace(path), _slow_read(path)
    np.testing.assert_array_equal(a.t, b.t)  # exact: 17 digits read back round-trip
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert not a.valid[5] and not a.valid[17] and a.meta["lot_id"] == "L1"


@pytest.mark.parametrize("bad, needle", [
    ("0.5,abc,1", ":9: not a number"),
    ("0.5", ":9: not a number"),
    ("0.5,,1,7", None),  # an extra cell and an empty position: accepted as before (NaN)
])
def test_a_bad_row_is_still_named_by_its_line(tmp_path, bad, needle):
    lines = ["# labqc-trace csv format_version 1", "time_s,position_m,valid"]
    lines += [f"{0.001 * k:.3f},{0.03 + 1e-4 * k:.6f},1" for k in range(6)]
    lines.append(bad)
    lines += [f"{0.001 * k:.3f},{0.03 + 1e-4 * k:.6f},1" for k in range(600, 610)]
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    if needle is None:
        assert np.isnan(read_trace(path).x[6])
        return
    with pytest.raises(LabqcError, match=needle):
        read_trace(path)


_cells = st.text(alphabet=string.digits + ".,-e#n a\t;", max_size=12)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(_cells, min_size=1, max_size=12))
def test_csv_garbage_gives_a_trace_or_a_labqc_error_and_both_readers_agree(tmp_path, rows):
    path = tmp_path / "g.csv"
    path.write_text("time_s,position_m\n" + "\n".join(rows) + "\n")

    def outcome(read):
        try:
            tr = read(path)
        except LabqcError as exc:
            return "error", str(exc)
        return "trace", (tr.t.tolist(), np.where(np.isnan(tr.x), -99.0, tr.x).tolist())

    assert outcome(read_trace) == outcome(_slow_read)


# ------------------------------------------------------------------ analysis of long traces

def test_block_means_by_hand(monkeypatch):
    import labqc.signal.bounded as bounded
    from labqc.trace import Trace

    monkeypatch.setattr(bounded, "MAX_RATE", 0.5)  # 1 Hz sampling -> blocks of q = 2
    x = np.array([1.0, 3.0, 5.0, 100.0, 7.0, 9.0, np.nan, np.nan, 11.0])
    valid = np.array([1, 1, 1, 0, 1, 1, 1, 1, 1], bool)
    tr = Trace.from_arrays(np.arange(9.0), x, valid=valid, meta={"k": 1})
    red, notes = bounded.bound_trace(tr)
    np.testing.assert_array_equal(red.t, [0.5, 2.5, 4.5, 6.5])  # the 9th sample is dropped
    np.testing.assert_array_equal(red.x[[0, 1, 2]], [2.0, 5.0, 8.0])  # invalid 100 left out
    np.testing.assert_array_equal(red.valid, [True, True, True, False])
    assert red.meta == {"k": 1} and "blocks of 2 samples" in notes[0]
    red, _ = bounded.bound_trace(tr, t_start=2.0, t_end=5.0)  # crop first: 2..5 s
    np.testing.assert_array_equal(red.t, [2.5, 4.5])
    np.testing.assert_array_equal(red.x, [5.0, 8.0])
    monkeypatch.setattr(bounded, "MAX_RATE", 1.0)
    assert bounded.bound_trace(tr) == (tr, ())  # not faster than the limit: unchanged


def test_a_trace_too_long_even_at_the_reduced_rate_is_refused_with_the_crop(monkeypatch):
    import labqc.signal.bounded as bounded
    from labqc.signal import analyse_impact

    tr, _ = _trace()  # 1200 Hz, ~300 samples: below MAX_RATE, nothing to average
    monkeypatch.setattr(bounded, "MAX_SAMPLES", 100)
    with pytest.raises(LabqcError, match=r"more than the 100 .*crop it to the impact with "
                                         r"t_start/t_end \(--t-start/--t-end\)"):
        analyse_impact(tr)


def test_reduced_fast_trace_gives_the_features_within_their_uncertainty(monkeypatch):
    """Oracle: the Hertz-damped contact's features, and the analysis of the same trace as
    recorded. A 12 kHz trace reduced to 3 kHz (blocks of 4): u_max and a_max within 4
    stated standard uncertainties of the reference at both rates; V and v_final no further
    from the reference than the full-rate analysis plus 4 uncertainties."""
    import labqc.signal.bounded as bounded
    from labqc.signal import analyse_impact

    tr, truth = _trace(fs=12e3)
    full = analyse_impact(tr, surface_position=0.03)
    monkeypatch.setattr(bounded, "MAX_RATE", 3e3)
    red = analyse_impact(tr, surface_position=0.03)
    assert red.provenance["n_samples"] == tr.n // 4
    assert any("blocks of 4 samples" in w for w in red.warnings), red.warnings
    for res in (full, red):
        for key in ("u_max", "a_max"):
            err = abs(getattr(res, key) - truth[key])
            assert err <= 4 * res.uncertainty[key], (key, getattr(res, key), truth[key],
                                                     res.uncertainty[key])
    for key in ("V", "v_final"):  # the full-rate V is itself off by ~10 of its sigmas here
        err_full = abs(getattr(full, key) - truth[key])
        err_red = abs(getattr(red, key) - truth[key])
        assert err_red <= err_full + 4 * red.uncertainty[key], (key, err_red, err_full)


def test_one_million_sample_csv_is_analysed_within_1_GB(tmp_path):
    """Memory is asserted; the wall time (about 5 s on the quiet 2-core VM) is measured by
    benchmarks/ (tests never fail on wall-clock: the machine is shared and noisy)."""
    import resource
    import subprocess
    import sys
    import time

    tr, truth = _trace(fs=4.3e6, pre=0.05, post=0.05)  # 0.235 s of a 4.3 MHz laser
    assert tr.n >= 1_000_000
    path = write_trace_csv(tr, tmp_path / "big.csv", meta=False)
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "labqc.cli", "analyse", str(path),
                          "--rig", "calibration/rig-reference.toml", "--json"],
                         capture_output=True, text=True, timeout=120)
    wall = time.monotonic() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # kB on Linux
    assert out.returncode == 0, out.stderr
    import json

    res = json.loads(out.stdout)
    print(f"analysis of {tr.n} samples: {wall:.1f} s wall (not asserted)")
    assert peak_mb <= 1024, f"peak RSS {peak_mb:.0f} MB (limit 1 GB)"
    assert abs(res["u_max"] - truth["u_max"]) <= 4 * res["uncertainty"]["u_max"]
    assert any("faster than 25000 Hz is reduced" in w for w in res["warnings"])


# ------------------------------------------------------- plausibility before any allocation

@pytest.mark.parametrize("extra, needle", [
    (["-p", "E_inf=1e300", "--thickness", "0.1"],
     "-p E_inf (a modulus) must be a finite number in [1, 1e+12] Pa, got 1e+300"),
    (["-p", "E_inf=0.5"], "-p E_inf (a modulus) must be a finite number in [1, 1e+12] Pa"),
    (["-p", "E_inf=165e3", "--V", "1e-6"], "--V must be a finite number in [0.0001, 100] m/s"),
    (["-p", "E_inf=165e3", "--V", "1e3"], "--V must be a finite number in [0.0001, 100] m/s"),
    (["-p", "E_inf=165e3", "--R", "2"], "--R must be a finite number in (0, 1] m, got 2"),
    (["-p", "E_inf=165e3", "--M", "1e6"], "--M must be a finite number in (0, 1000] kg"),
    (["-p", "E_inf=165e3", "--thickness", "1e3"], "--thickness must be a finite number in "
                                                   "(0, 10] m (or inf), got 1000"),
    (["-p", "E_inf=165e3", "--tol", "1e-9"], "--tol must be a finite number in [1e-07, 0.1]"),
])
def test_simulate_refuses_implausible_numbers_before_the_solver(extra, needle):
    from typer.testing import CliRunner

    from labqc.cli import app

    res = CliRunner().invoke(app, ["simulate", "SRKV", "-p", "gamma=0.97", "-p", "tau=0.76",
                                   *extra])
    assert res.exit_code == 1 and needle in res.output, res.output
    assert res.output.count("\n") == 1 and "Traceback" not in res.output


# --------------------------------------------------- long computations: progress, time limit

def test_design_by_simulation_shows_progress_and_stops_at_the_time_limit():
    import re
    import time

    from labqc.design import design_protector

    calls = []

    def slow_progress(n, x, elapsed):
        calls.append((n, x, elapsed))
        time.sleep(0.2)  # makes the limit pass after a few simulations, whatever the machine

    with pytest.raises(LabqcError, match=r"stopped at the time limit of 0\.5 s after (\d+) "
                                         r"simulations .*raise --time-limit") as err:
        design_protector("SRKV", 0.97, source="simulate", tol=1e-3, time_limit=0.5,
                         progress=slow_progress)
    n = int(re.search(r"after (\d+) simulations", str(err.value)).group(1))
    assert 1 <= n == len(calls) and [c[0] for c in calls] == list(range(1, n + 1))
    assert all(c[2] <= 0.5 + 0.2 * n + 30 for c in calls)  # elapsed grows, is finite


def test_design_cli_time_limit_is_checked_and_names_the_option():
    from typer.testing import CliRunner

    from labqc.cli import app

    res = CliRunner().invoke(app, ["design", "--model", "SRKV", "--shape-param", "0.97",
                                   "--source", "simulate", "--time-limit", "-1"])
    assert res.exit_code == 1 and "--time-limit must be a finite number in (0, 1e+07] s" in \
        res.output, res.output
