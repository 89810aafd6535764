"""``labqc export``: trace files as CSV and Parquet tables for spreadsheets and pandas."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io import read_record_h5, read_trace_csv
from labqc.io.export import export_csv, export_parquet, trace_table

from .test_nexus import _record, write_v1

runner = CliRunner()
HEADER = "time_s,position_m,valid,raw_distance_counts,raw_counter"


@pytest.fixture
def shot(tmp_path):
    p = tmp_path / "shot.h5"
    _record(p)
    return p


def test_csv_holds_every_sample_exactly_with_units_in_the_header(shot, tmp_path):
    out = export_csv(shot, tmp_path / "s.csv")
    raw = out.read_bytes()
    lines = raw.decode("ascii").split("\r\n")
    assert lines[0] == HEADER and lines[-1] == ""  # one header row, CRLF line ends
    assert b"\n" not in raw.replace(b"\r\n", b"")
    rec = read_record_h5(shot)
    assert len(lines) - 2 == rec.time.size
    rows = [line.split(",") for line in lines[1:-1]]
    np.testing.assert_array_equal([float(r[0]) for r in rows], rec.time)  # 17 digits: exact
    for r, ok, x in zip(rows, rec.valid, rec.position, strict=True):
        assert (r[1] == "") == (not ok)  # an invalid sample: an empty cell
        if ok:
            assert float(r[1]) == x
    np.testing.assert_array_equal([int(r[3]) for r in rows], rec.raw["distance"])
    back = read_trace_csv(out)  # labqc reads its export back
    np.testing.assert_array_equal(back.t, rec.time)
    np.testing.assert_array_equal(back.valid, rec.valid)


def test_pandas_reads_the_csv(shot, tmp_path):
    pd = pytest.importorskip("pandas")
    out = export_csv(shot, tmp_path / "s.csv")
    df = pd.read_csv(out)
    rec = read_record_h5(shot)
    assert list(df.columns) == HEADER.split(",")
    np.testing.assert_array_equal(df["time_s"].to_numpy(), rec.time)
    np.testing.assert_array_equal(df["position_m"].to_numpy(), rec.position)  # NaN = NaN
    np.testing.assert_array_equal(df["raw_counter"].to_numpy(), rec.raw["counter"])


def test_parquet_has_units_and_the_file_attributes(shot, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    pd = pytest.importorskip("pandas")
    out = export_parquet(shot, tmp_path / "s.parquet")
    schema = pq.read_schema(out)
    assert schema.field("time_s").metadata[b"units"] == b"s"
    assert schema.field("position_m").metadata[b"units"] == b"m"
    assert str(schema.field("valid").type) == "bool"
    meta = json.loads(schema.metadata[b"labqc"])
    assert meta["specimen_id"] == "S-1" and meta["groups"]["sensor"]["model"] == "ILD1420-50"
    df = pd.read_parquet(out)
    rec = read_record_h5(shot)
    np.testing.assert_array_equal(df["time_s"].to_numpy(), rec.time)
    np.testing.assert_array_equal(df["position_m"].to_numpy(), rec.position)
    np.testing.assert_array_equal(df["valid"].to_numpy(), rec.valid)


def test_a_version_1_file_exports_the_same_table(tmp_path):
    v1 = trace_table(write_v1(tmp_path / "v1.h5"))
    _record(tmp_path / "v2.h5")
    v2 = trace_table(tmp_path / "v2.h5")
    assert list(v1.columns) == list(v2.columns)
    for name in v1.columns:
        np.testing.assert_array_equal(v1.columns[name], v2.columns[name], err_msg=name)


def test_parquet_without_pyarrow_says_what_to_install(shot, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    with pytest.raises(LabqcError, match=r"pip install 'labqc\[parquet\]'"):
        export_parquet(shot, tmp_path / "s.parquet")
    res = runner.invoke(app, ["export", str(shot), "--parquet", str(tmp_path / "s.parquet"),
                              "--csv", str(tmp_path / "s.csv")])
    assert res.exit_code == 1 and "needs pyarrow" in res.output, res.output
    assert not (tmp_path / "s.csv").exists()  # refused before any work


def test_cli_export(shot, tmp_path):
    out = tmp_path / "s.csv"
    res = runner.invoke(app, ["export", str(shot), "--csv", str(out), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["rows"] == 671 and info["columns"]["time_s"] == "s"
    assert out.read_text().startswith(HEADER)
    res = runner.invoke(app, ["export", str(shot), "--csv", str(out)])
    assert res.exit_code == 1 and "exists (--overwrite to replace it)" in res.output
    res = runner.invoke(app, ["export", str(shot), "--csv", str(out), "--overwrite"])
    assert res.exit_code == 0 and "671 rows" in res.output, res.output
    res = runner.invoke(app, ["export", str(shot)])
    assert res.exit_code == 1 and "give --csv FILE and/or --parquet FILE" in res.output
    res = runner.invoke(app, ["export", str(tmp_path / "no.h5"), "--csv",
                              str(tmp_path / "n.csv")])
    assert res.exit_code == 1 and "does not exist" in res.output, res.output
    res = runner.invoke(app, ["export", str(out), "--csv", str(tmp_path / "x.csv")])
    assert res.exit_code == 1 and "export reads labqc trace files" in res.output


def test_an_unfinished_recording_exports_with_a_warning(tmp_path):
    import subprocess
    import textwrap

    p = tmp_path / "killed.h5"
    code = textwrap.dedent(f"""
        import os, numpy as np
        from labqc.io import TraceWriter
        w = TraceWriter({str(p)!r}, sample_rate=1000.0, raw=("distance",))
        t = np.arange(300) / 1000.0
        w.append(time=t, position=t, valid=np.ones(300, np.uint8), distance=np.arange(300))
        os._exit(0)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    out = tmp_path / "k.csv"
    res = runner.invoke(app, ["export", str(p), "--csv", str(out)])
    assert res.exit_code == 0, res.output
    assert "warning: " in res.output
    assert "is not a complete recording (status 'recording')" in res.output
    res = runner.invoke(app, ["export", str(p), "--csv", str(out), "--overwrite", "-q"])
    assert res.exit_code == 0 and "warning" not in res.output, res.output
    lines = out.read_text().splitlines()
    assert lines[0] == "time_s,position_m,valid,raw_distance_counts" and len(lines) == 301
