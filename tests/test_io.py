"""Trace files: HDF5 schema round trips, the crash-tolerant incremental writer, CSV."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.io import (
    FORMAT_VERSION,
    TraceWriter,
    read_record_h5,
    read_trace,
    read_trace_csv,
    write_trace,
    write_trace_h5,
)
from labqc.trace import Trace


def _trace(n=500, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1200.0 - 0.1
    x = 0.03 + 0.005 * np.sin(40 * t) + rng.normal(0, 1e-6, n)
    valid = np.ones(n, bool)
    valid[[5, 6, n // 5]] = False
    x[~valid] = np.nan
    meta = {"specimen_id": "S-12", "lot_id": "L-3", "operator": "ann", "note": "drop test",
            "sensor": {"model": "ILD1420-50"}, "numbers": [1.5, 2.5]}
    return Trace.from_arrays(t, x, valid=valid, meta=meta)


def test_h5_round_trip_is_exact(tmp_path):
    tr = _trace()
    write_trace_h5(tr, tmp_path / "a.h5")
    back = read_trace(tmp_path / "a.h5")
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.valid, tr.valid)
    np.testing.assert_array_equal(back.x[tr.valid], tr.x[tr.valid])
    assert np.all(np.isnan(back.x[~tr.valid]))
    m = back.meta
    assert (m["specimen_id"], m["lot_id"], m["operator"]) == ("S-12", "L-3", "ann")
    assert m["sensor"] == {"model": "ILD1420-50"} and m["meta"]["numbers"] == [1.5, 2.5]
    assert m["status"] == "complete" and m["complete"] is True and m["kind"] == "export"
    assert m["format_version"] == FORMAT_VERSION and m["software"] == "labqc"
    assert len(m["sha256"]) == 64


def test_units_are_attributes(tmp_path):
    write_trace_h5(_trace(), tmp_path / "a.h5")
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f["entry/data/time"].attrs["units"] == "s"
        assert f["entry/data/position"].attrs["units"] == "m"
        assert f.attrs["format"] == "labqc-trace"


def test_raw_datasets_round_trip(tmp_path):
    tr = _trace(50)
    raw = {"distance": np.arange(50, dtype=np.uint32) + 262000,
           "counter": (np.arange(50) + 262140) % 262144}
    write_trace_h5(tr, tmp_path / "r.h5", raw=raw)
    rec = read_record_h5(tmp_path / "r.h5")
    np.testing.assert_array_equal(rec.raw["distance"], raw["distance"])
    np.testing.assert_array_equal(rec.raw["counter"], raw["counter"])
    assert "timestamp" not in rec.raw


def test_incremental_writer_readable_while_recording(tmp_path):
    p = tmp_path / "live.h5"
    w = TraceWriter(p, sample_rate=1000.0, raw=("distance",), attrs={"specimen_id": "X"})
    for k in range(3):
        t = np.arange(k * 100, (k + 1) * 100) / 1000.0
        w.append(time=t, position=t * 0.1, valid=np.ones(100, np.uint8),
                 distance=np.full(100, 30000))
    w.fault(0.05, "lost", "2 sample(s) lost")
    rec = read_record_h5(p)  # SWMR read while the writer is open
    assert rec.attrs["status"] == "recording" and rec.time.size == 300
    assert rec.faults == [{"t": 0.05, "kind": "lost", "detail": "2 sample(s) lost"}]
    w.finish("complete", "done", attrs={"events": [{"t": 0.0, "name": "fire"}]})
    rec = read_record_h5(p)
    assert rec.attrs["status"] == "complete" and rec.attrs["n_samples"] == 300
    assert rec.events == [{"t": 0.0, "name": "fire"}]
    with pytest.raises(LabqcError, match="status must be 'complete' or 'incomplete'"):
        TraceWriter(tmp_path / "b.h5", sample_rate=1.0).finish("ok", "")


def test_exception_inside_writer_marks_incomplete(tmp_path):
    p = tmp_path / "e.h5"
    with pytest.raises(RuntimeError):
        with TraceWriter(p, sample_rate=1000.0, raw=()) as w:
            w.append(time=[0.0, 0.001], position=[0.0, 0.0], valid=[1, 1])
            raise RuntimeError("cable")
    tr = read_trace(p)
    assert tr.meta["status"] == "incomplete" and "cable" in tr.meta["end_reason"]
    assert tr.n == 2


def test_crash_keeps_what_was_recorded(tmp_path):
    """A process killed mid-recording (no close) leaves a readable file saying 'recording'."""
    p = tmp_path / "crash.h5"
    code = textwrap.dedent(f"""
        import os, numpy as np
        from labqc.io import TraceWriter
        w = TraceWriter({str(p)!r}, sample_rate=1000.0, raw=("distance",))
        for k in range(5):
            t = np.arange(k * 200, (k + 1) * 200) / 1000.0
            w.append(time=t, position=t, valid=np.ones(200, np.uint8),
                     distance=np.arange(200))
        os._exit(0)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    tr = read_trace(p)
    assert tr.meta["status"] == "recording" and tr.meta["complete"] is False
    assert tr.n == 1000
    np.testing.assert_array_equal(tr.t, np.arange(1000) / 1000.0)


def test_reader_refuses_other_files(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(LabqcError, match="is not a labqc trace file"):
        read_trace(tmp_path / "x.h5")
    write_trace_h5(_trace(), tmp_path / "v.h5")
    with h5py.File(tmp_path / "v.h5", "r+") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(LabqcError, match="format version 99 is not supported"):
        read_trace(tmp_path / "v.h5")
    with pytest.raises(LabqcError, match="does not exist"):
        read_trace(tmp_path / "nope.h5")
    with pytest.raises(LabqcError, match="unknown trace file type '.txt'"):
        read_trace(tmp_path / "t.txt")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(LabqcError, match="not a readable HDF5 file"):
        read_trace(tmp_path / "junk.h5")


# ------------------------------------------------------------------------------ CSV

def test_csv_round_trip_is_exact(tmp_path):
    tr = _trace()
    write_trace(tr, tmp_path / "a.csv")
    back = read_trace(tmp_path / "a.csv")
    np.testing.assert_array_equal(back.t, tr.t, err_msg="17 significant digits round trip")
    np.testing.assert_array_equal(back.x[tr.valid], tr.x[tr.valid])
    np.testing.assert_array_equal(back.valid, tr.valid)
    assert back.meta["specimen_id"] == "S-12" and back.meta["csv_units"]["time"] == "s"


def test_h5_to_csv_to_h5(tmp_path):
    tr = _trace()
    write_trace(tr, tmp_path / "a.h5")
    write_trace(read_trace(tmp_path / "a.h5"), tmp_path / "b.csv")
    back = read_trace(tmp_path / "b.csv")
    np.testing.assert_array_equal(back.t, tr.t)


def test_csv_units_from_header_and_options(tmp_path):
    p = tmp_path / "mm.csv"
    p.write_text("time_ms,position_mm\n0,1.5\n0.5,2.5\n1.0,\n")
    tr = read_trace(p)
    np.testing.assert_allclose(tr.t, [0, 5e-4, 1e-3], rtol=0, atol=1e-18)
    np.testing.assert_allclose(tr.x[:2], [1.5e-3, 2.5e-3], rtol=1e-15)
    assert not tr.valid[2], "an empty position cell is an invalid sample"
    q = tmp_path / "plain.csv"
    q.write_text("t;pos\n0;10\n1;20\n")
    tr = read_trace_csv(q, time_column="t", position_column="pos", time_unit="ms",
                        position_unit="um", delimiter=";")
    np.testing.assert_allclose(tr.x, [1e-5, 2e-5], rtol=1e-15)
    np.testing.assert_allclose(tr.t, [0, 1e-3], rtol=1e-15)


def test_csv_errors_name_the_line(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("# comment\ntime_s,position_m\n0,0\n0.001,abc\n")
    with pytest.raises(LabqcError, match=r"bad.csv:4: not a number"):
        read_trace(p)
    p.write_text("time_s,height_m\n0,0\n")
    with pytest.raises(LabqcError, match="no position column; expected columns time_s,"):
        read_trace(p)
    p.write_text("time_s,position_m\n0,0\n0,1\n")
    with pytest.raises(LabqcError, match="must increase strictly"):
        read_trace(p)
    p.write_text("time_s,position_m\n0,0\n1,1\n")
    with pytest.raises(LabqcError, match="time unit 'h' not known; allowed: s, ms, us"):
        read_trace(p, time_unit="h")
    with pytest.raises(LabqcError, match="apply to CSV files only"):
        read_trace(tmp_path / "x.h5", time_unit="s")


def test_truncated_h5_is_a_clear_error_not_a_hang(tmp_path):
    """A truncated file must not be retried in SWMR mode (h5py can loop forever there)."""
    from labqc.io import read_trace, write_trace_h5

    t = np.arange(2000) / 1200.0
    path = tmp_path / "shot.h5"
    write_trace_h5(Trace.from_arrays(t, 0.01 * np.sin(t)), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LabqcError, match="not a readable HDF5 file"):
        read_trace(path)
