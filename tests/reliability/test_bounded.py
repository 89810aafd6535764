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
