"""Trace files, format version 2 (NeXus): layout, units, compression, readers of version 1,
and what other tools (nexusformat, punx, h5dump) make of them."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from labqc.io import TraceWriter, read_record_h5, read_trace, write_trace_h5
from labqc.io import repack as repack_mod
from labqc.io.nexus import (
    ATTR_UNITS,
    NX_DEFINITIONS_CHECKED,
    V1_PATHS,
    V2_PATHS,
    shot_chunk,
)
from labqc.trace import Trace

RATE = 1200.0
SIM_TRUTH = {"V": 0.285, "u_max": 0.0052, "t_u": 0.0298, "v_final": 0.123,
             "t_contact": 0.0564, "t_contact_start": 0.129, "x_surface": 0.03, "M": 6.28,
             "R": 0.025, "foam": "SRKV", "foam_params": {"E_inf": 1.65e5, "tau": 0.76},
             "specimen": {"thickness": 0.1, "radius": 0.2, "base": "bonded", "nu": 0.0}}
RIG = {"rig": {"name": "reference", "M_kg": 6.28},
       "specimen": {"thickness_m": 0.1, "radius_m": 0.2, "nu": 0.0, "base": "bonded"}}
GROUPS = {
    "sensor": {"getinfo": "Name: ILD1420-50\nSerial: S1", "model": "ILD1420-50",
               "serial": "S1", "measuring_range_m": 0.05, "measrate_Hz": RATE,
               "outputs": ["DIST1", "COUNTER"], "baudrate": 921600, "driver": "x",
               "scaling": "d = (1.02*x/65520 - 0.01)*MR"},
    "calibration": {"rig_toml": "[rig]\nname = \"reference\"\n", "sha256": "ab" * 32,
                    "source": "rig.toml", "rig": RIG, "formula": "x = sign*scale*d + offset"},
    "launcher": {"idn": {"model": "sim"}},
    "simulation": SIM_TRUTH,
}


def _samples(n=671, seed=0):
    rng = np.random.default_rng(seed)
    t = (np.arange(n) - 240) / RATE
    x = 0.02 + 0.01 * np.sin(t * 7.0) + 1e-6 * rng.standard_normal(n)
    valid = np.ones(n, np.uint8)
    valid[[5, 77, 300]] = 0
    x[valid == 0] = np.nan
    dist = (np.arange(n) + 3000).astype(np.uint32)
    counter = ((np.arange(n) + 262000) % 262144).astype(np.uint32)
    return t, x, valid, dist, counter


def _record(path, *, n=671, faults=(), compress=True, chunk=None):
    t, x, valid, dist, counter = _samples(n)
    w = TraceWriter(path, sample_rate=RATE, raw=("distance", "counter"),
                    attrs={"specimen_id": "S-1", "lot_id": "L-7", "operator": "ann",
                           "acquisition_id": "f" * 32, "settings": {"pretrigger_s": 0.2,
                                                                    "post_rebound_s": 0.15}},
                    groups=GROUPS, final={"discarded_bytes": 0, "quicklook_contact": {}},
                    compress=compress, chunk=chunk)
    for k in range(0, n, 37):  # the acquisition appends small blocks
        w.append(time=t[k:k + 37], position=x[k:k + 37], valid=valid[k:k + 37],
                 distance=dist[k:k + 37], counter=counter[k:k + 37])
    for item in faults:
        w.fault(*item)
    w.finish("complete", "rebound settled",
             attrs={"discarded_bytes": 12, "quicklook_contact": {"t_start": 0.13},
                    "events": [{"t": 0.0, "name": "fire"}]},
             groups={"simulation": {**SIM_TRUTH, "t_contact": 0.0565}})
    return w


def write_v1(path, n=671, *, chunk=4096):
    """A version-1 trace file as the version-1 writer laid it out (docs/trace-format.md of
    labqc <= the NeXus change): datasets and attribute groups at the root, uncompressed
    chunks of 4096 samples."""
    t, x, valid, dist, counter = _samples(n)
    with h5py.File(path, "w", libver="latest") as f:
        root = {"format": "labqc-trace", "format_version": 1, "status": "complete",
                "end_reason": "rebound settled", "created_utc": "2025-01-02T03:04:05.000000Z",
                "finished_utc": "2025-01-02T03:04:06.000000Z", "software": "labqc",
                "software_version": "0.0.9", "kind": "acquisition", "specimen_id": "S-1",
                "lot_id": "L-7", "operator": "ann", "sample_rate_Hz": RATE,
                "n_samples": n, "n_lost": 0, "n_invalid": int(n - valid.sum()),
                "fire_index": 240, "discarded_bytes": 12,
                "quicklook_contact": json.dumps({"t_start": 0.13}),
                "events": json.dumps([{"t": 0.0, "name": "fire"}]),
                "settings": json.dumps({"pretrigger_s": 0.2})}
        f.attrs.update(root)
        ck = (chunk,)
        for name, data, dt, units in (("time", t, "f8", "s"), ("position", x, "f8", "m"),
                                      ("valid", valid, "u1", "1")):
            d = f.create_dataset(name, data=data, maxshape=(None,), chunks=ck, dtype=dt)
            d.attrs["units"] = units
        g = f.create_group("raw")
        for name, data, units in (("distance", dist, "counts"), ("counter", counter, "1")):
            d = g.create_dataset(name, data=data, maxshape=(None,), chunks=ck, dtype="u4")
            d.attrs["units"] = units
        lines = [json.dumps({"t": 0.01, "kind": "lost", "detail": "2 sample(s) lost"})]
        dt = h5py.string_dtype("utf-8", 1024)
        f.create_dataset("faults", data=np.array([s.encode() for s in lines], dtype=dt),
                         maxshape=(None,), chunks=(64,), dtype=dt)
        for name, attrs in GROUPS.items():
            grp = f.create_group(name)
            for k, v in attrs.items():
                grp.attrs[k] = v if isinstance(v, str | int | float) else json.dumps(v)
    return path


# ------------------------------------------------------------------ the layout


def test_version_2_is_a_nexus_tree_with_plottable_data(tmp_path):
    p = tmp_path / "shot.h5"
    _record(p)
    with h5py.File(p, "r") as f:
        assert f.attrs["format_version"] == 2 and f.attrs["NX_class"] == "NXroot"
        assert f.attrs["default"] == "entry" and f.attrs["file_name"] == "shot.h5"
        assert f.attrs["creator"].startswith("labqc ")
        assert f.attrs["HDF5_Version"] == h5py.version.hdf5_version
        entry = f["entry"]
        assert entry.attrs["NX_class"] == "NXentry" and entry.attrs["default"] == "data"
        data = entry["data"]
        assert data.attrs["NX_class"] == "NXdata"
        assert data.attrs["signal"] == "position" and data.attrs["axes"] == "time"
        aux = [a.decode() if isinstance(a, bytes) else a for a in data.attrs["auxiliary_signals"]]
        assert aux == ["valid", "raw_distance", "raw_counter"]
        assert entry["start_time"][()].decode() == f.attrs["created_utc"]
        assert entry["end_time"][()].decode() == f.attrs["finished_utc"] != ""
        assert entry["program_name"].attrs["version"] == f.attrs["software_version"]
        classes = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Group):
                classes[name] = obj.attrs.get("NX_class")
        f.visititems(visit)
        assert classes == {"entry": "NXentry", "entry/data": "NXdata",
                           "entry/instrument": "NXinstrument",
                           "entry/instrument/sensor": "NXdetector",
                           "entry/instrument/launcher": "NXnote",
                           "entry/instrument/calibration": "NXnote",
                           "entry/sample": "NXsample", "entry/user": "NXuser",
                           "entry/simulation": "NXnote"}
        s = entry["instrument/sensor"]
        assert s["model"][()].decode() == "ILD1420-50" and s["serial_number"][()] == b"S1"
        assert s["measuring_rate"][()] == RATE and s["measuring_rate"].attrs["units"] == "Hz"
        assert s["measuring_range"][()] == 0.05 and s["measuring_range"].attrs["units"] == "m"
        sample = entry["sample"]
        assert sample["name"][()] == b"S-1" and sample["lot_id"][()] == b"L-7"
        assert sample["thickness"][()] == 0.1 and sample["thickness"].attrs["units"] == "m"
        assert entry["user/name"][()] == b"ann"
        cal = entry["instrument/calibration"]
        assert cal["data"][()].decode() == GROUPS["calibration"]["rig_toml"]


def test_every_number_has_its_units(tmp_path):
    """Every numeric dataset has a units attribute; every numeric attribute the format gives a
    unit (ATTR_UNITS) has its `<name>_units` companion, also the simulated truth."""
    p = tmp_path / "shot.h5"
    _record(p)
    missing = []
    with h5py.File(p, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "iuf" \
                    and "units" not in obj.attrs:
                missing.append(name)
        f.visititems(visit)
        for group, table in ATTR_UNITS.items():
            obj = f if group is None else f[V2_PATHS[group]]
            for name, units in table.items():
                if name in obj.attrs:
                    assert obj.attrs[f"{name}_units"] == units, (group, name)
        assert f["entry/simulation"].attrs["t_contact_units"] == "s"
        assert f["entry/simulation"].attrs["V_units"] == "m/s"
    assert missing == []


def test_readers_give_the_same_record_as_before(tmp_path):
    """read_record_h5 hides the layout: same groups, attributes and samples as written (the
    `<name>_units` companions and NeXus' own attributes stay out of the record)."""
    p = tmp_path / "shot.h5"
    _record(p, faults=[(0.01, "lost", "2 sample(s) lost")])
    rec = read_record_h5(p)
    t, x, valid, dist, counter = _samples()
    np.testing.assert_array_equal(rec.time, t)
    np.testing.assert_array_equal(rec.position, x)  # NaN at the same places
    np.testing.assert_array_equal(rec.valid, valid.astype(bool))
    np.testing.assert_array_equal(rec.raw["distance"], dist)
    np.testing.assert_array_equal(rec.raw["counter"], counter)
    assert set(rec.groups) == {"sensor", "calibration", "launcher", "simulation"}
    assert rec.groups["sensor"]["measrate_Hz"] == RATE
    assert not any(k.endswith("_units") or k == "NX_class"
                   for g in rec.groups.values() for k in g)
    assert "NX_class" not in rec.attrs and "sample_rate_Hz_units" not in rec.attrs
    assert rec.groups["simulation"]["t_contact"] == 0.0565  # written in place at the end
    assert rec.attrs["discarded_bytes"] == 12
    assert rec.attrs["quicklook_contact"] == {"t_start": 0.13}
    assert rec.faults == [{"t": 0.01, "kind": "lost", "detail": "2 sample(s) lost"}]
    assert rec.events == [{"t": 0.0, "name": "fire"}]


# ------------------------------------------------------------------ version 1


def test_a_version_1_file_reads_as_before(tmp_path):
    p = write_v1(tmp_path / "v1.h5")
    rec = read_record_h5(p)
    t, x, valid, dist, counter = _samples()
    np.testing.assert_array_equal(rec.time, t)
    np.testing.assert_array_equal(rec.position, x)
    np.testing.assert_array_equal(rec.raw["distance"], dist)
    assert rec.attrs["format_version"] == 1 and rec.complete
    assert rec.groups["sensor"]["model"] == "ILD1420-50"
    assert rec.groups["simulation"]["foam_params"] == SIM_TRUTH["foam_params"]
    assert rec.faults == [{"t": 0.01, "kind": "lost", "detail": "2 sample(s) lost"}]
    tr = read_trace(p)
    assert tr.n == 671 and tr.meta["complete"] is True and tr.meta["specimen_id"] == "S-1"


def test_a_version_1_file_and_its_version_2_copy_hold_the_same_samples(tmp_path):
    v1 = read_trace(write_v1(tmp_path / "v1.h5"))
    write_trace_h5(v1, tmp_path / "v2.h5")
    v2 = read_trace(tmp_path / "v2.h5")
    assert v2.meta["format_version"] == 2 and v2.samples_sha256() == v1.samples_sha256()


def test_version_1_paths_and_version_2_paths_name_the_same_items():
    assert set(V1_PATHS) == set(V2_PATHS)
    assert all(not v.startswith("entry/") for v in V1_PATHS.values())
    assert all(v.startswith("entry/") for v in V2_PATHS.values())


# ------------------------------------------------------------------ size, compression


def test_finished_file_has_one_compressed_chunk_per_dataset_and_is_smaller(tmp_path):
    n = 671
    w = _record(tmp_path / "v2.h5", n=n)
    assert w.repacked
    with h5py.File(tmp_path / "v2.h5", "r") as f:
        for name in ("time", "position", "valid", "raw/distance", "raw/counter"):
            d = f[V2_PATHS[name]]
            assert d.chunks == (n,) and d.compression == "gzip" and d.shuffle, name
    v1 = write_v1(tmp_path / "v1.h5", n)
    _record(tmp_path / "plain.h5", n=n, compress=False)
    s2, s1 = os.path.getsize(tmp_path / "v2.h5"), os.path.getsize(v1)
    plain = os.path.getsize(tmp_path / "plain.h5")
    # the samples alone are 671 * (8 + 8 + 1 + 4 + 4) = 16.8 kB; v1 stored 4096-sample chunks
    assert s2 < 0.5 * s1, (s2, s1)
    assert s2 < plain, (s2, plain)
    assert not [q for q in os.listdir(tmp_path) if q.startswith(".")]  # no leftovers


def test_a_failed_repack_leaves_the_finished_file(tmp_path, monkeypatch):
    monkeypatch.setattr(repack_mod, "_same", lambda a, b: False)  # as if the copy differed
    w = _record(tmp_path / "a.h5")
    assert not w.repacked
    rec = read_record_h5(tmp_path / "a.h5")
    assert rec.complete and rec.time.size == 671
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f[V2_PATHS["time"]].compression is None
    assert os.listdir(tmp_path) == ["a.h5"]


def test_a_copy_that_differs_is_not_renamed_over_the_file(tmp_path, monkeypatch):
    """The repack compares the copy with the file, attribute values included, before it
    replaces it: a copy with one wrong attribute value leaves the file as it was."""
    copy_attrs = repack_mod._copy_attrs

    def corrupting(src, dst):
        copy_attrs(src, dst)
        if "n_samples" in dst.attrs:
            dst.attrs["n_samples"] = 1
    monkeypatch.setattr(repack_mod, "_copy_attrs", corrupting)
    w = _record(tmp_path / "a.h5")
    assert not w.repacked
    assert read_record_h5(tmp_path / "a.h5").attrs["n_samples"] == 671
    monkeypatch.undo()
    assert repack_mod.repack(tmp_path / "a.h5")  # the real copy is the same: replaced
    assert read_record_h5(tmp_path / "a.h5").attrs["n_samples"] == 671


def test_shot_chunk_is_about_one_shot_within_bounds():
    # 1200 Hz * (0.2 + 0.15 + 0.25) s = 720 samples -> 768 (a multiple of 256)
    assert shot_chunk(1200.0, {"pretrigger_s": 0.2, "post_rebound_s": 0.15}) == 768
    assert shot_chunk(100.0, None) == 256
    assert shot_chunk(49020.0, {}) == 4096
    assert shot_chunk(float("nan"), {}) == 4096


def test_a_killed_recording_stays_readable_and_unfinished(tmp_path):
    p = tmp_path / "crash.h5"
    code = textwrap.dedent(f"""
        import os, numpy as np
        from labqc.io import TraceWriter
        w = TraceWriter({str(p)!r}, sample_rate=1000.0, raw=("distance",), chunk=256)
        for k in range(7):
            t = np.arange(k * 100, (k + 1) * 100) / 1000.0
            w.append(time=t, position=t, valid=np.ones(100, np.uint8),
                     distance=np.arange(100))
        w.fault(0.1, "lost", "1 sample(s) lost")
        os._exit(0)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    tr = read_trace(p)
    assert tr.meta["status"] == "recording" and tr.meta["complete"] is False
    assert tr.n == 700 and tr.meta["faults"][0]["kind"] == "lost"
    np.testing.assert_array_equal(tr.t, np.arange(700) / 1000.0)


def test_an_export_is_a_version_2_file_with_one_chunk(tmp_path):
    t = np.arange(1000) / 1e3
    tr = Trace.from_arrays(t, 0.01 * t, meta={"specimen_id": "E-1"})
    write_trace_h5(tr, tmp_path / "e.h5")
    with h5py.File(tmp_path / "e.h5", "r") as f:
        assert f["entry/data/time"].chunks == (1000,)
        assert f["entry/sample/name"][()] == b"E-1"
        assert "user" not in f["entry"]  # no operator given: no NXuser
    back = read_trace(tmp_path / "e.h5")
    np.testing.assert_array_equal(back.t, t)


# ------------------------------------------------------------------ other tools


def test_nexusformat_finds_the_plottable_data(tmp_path):
    nexus = pytest.importorskip("nexusformat.nexus")
    _record(tmp_path / "shot.h5")
    root = nexus.nxload(str(tmp_path / "shot.h5"))
    data = root.plottable_data
    assert data.nxpath == "/entry/data"
    assert data.nxsignal.nxname == "position" and data.nxsignal.attrs["units"] == "m"
    assert [a.nxname for a in data.nxaxes] == ["time"]
    assert data.nxaxes[0].attrs["units"] == "s"
    np.testing.assert_array_equal(data.nxaxes[0].nxvalue, _samples()[0])


def test_punx_finds_no_error_and_no_warning(tmp_path):
    pytest.importorskip("punx")
    if shutil.which("punx") is None:
        pytest.skip("the punx command is not on PATH")
    _record(tmp_path / "shot.h5")
    res = subprocess.run(["punx", "validate", "-f", NX_DEFINITIONS_CHECKED,
                          str(tmp_path / "shot.h5")], capture_output=True, text=True,
                         timeout=300)
    out = res.stdout + res.stderr
    if "is not available locally" in out:
        pytest.skip(f"punx has no NeXus definitions {NX_DEFINITIONS_CHECKED} here")
    counts = dict(re.findall(r"^(ERROR|WARN)\s+(\d+)\s", out, flags=re.M))
    assert counts == {"ERROR": "0", "WARN": "0"}, out[-3000:]
    assert f"NeXus definitions version: {NX_DEFINITIONS_CHECKED}" in out


def test_h5dump_reads_the_compressed_samples(tmp_path):
    if shutil.which("h5dump") is None:
        pytest.skip("h5dump (hdf5-tools) is not installed")
    _record(tmp_path / "shot.h5")
    res = subprocess.run(["h5dump", "-d", "/entry/data/raw_distance", "-s", "0", "-c", "3",
                          str(tmp_path / "shot.h5")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert "(0): 3000, 3001, 3002" in res.stdout, res.stdout



def test_a_file_written_by_the_version_1_writer_reads(tmp_path):
    """tests/data/trace-v1.h5.gz: written by labqc's version-1 TraceWriter (labqc/io/h5.py of
    git b23c7f0, chunk=64): 120 samples at 1 kHz from t = -24 ms, x = 0.02 m + 0.1 mm per
    sample, samples 7 and 50 invalid (raw 262076), one fault line, then finished."""
    import gzip
    from pathlib import Path

    p = tmp_path / "v1.h5"
    p.write_bytes(gzip.decompress((Path(__file__).parent / "data" / "trace-v1.h5.gz")
                                  .read_bytes()))
    with h5py.File(p, "r") as f:  # it is the old layout
        assert f.attrs["format_version"] == 1 and "time" in f and "entry" not in f
    rec = read_record_h5(p)
    n = 120
    np.testing.assert_array_equal(rec.time, (np.arange(n) - 24) / 1000.0)
    ok = np.ones(n, bool)
    ok[[7, 50]] = False
    np.testing.assert_array_equal(rec.valid, ok)
    np.testing.assert_array_equal(rec.position[ok], (0.02 + 1e-4 * np.arange(n))[ok])
    assert np.all(np.isnan(rec.position[~ok]))
    assert rec.raw["distance"][7] == 262076 and rec.raw["counter"][0] == 262100
    assert rec.groups["sensor"]["model"] == "ILD1420-50"
    assert rec.groups["simulation"]["t_contact"] == 0.0561
    assert rec.attrs["discarded_bytes"] == 5 and rec.attrs["quicklook_contact"] == {
        "t_start": 0.03}
    assert rec.faults == [{"t": 0.026, "kind": "error_value",
                           "detail": "1 sample(s) not valid"}]
    assert rec.events == [{"t": 0.0, "name": "fire"}] and rec.complete
    tr = read_trace(p)
    assert tr.meta["specimen_id"] == "S-1" and tr.acquisition_id == "ab" * 16
