"""The public counters of the incremental trace writer and root attributes set after
finishing: what acquisition reads instead of the writer's datasets."""

from __future__ import annotations

import numpy as np

from labqc.io import TraceWriter, read_record_h5
from labqc.io.h5 import set_root_attrs


def test_writer_counts_invalid_samples_and_keeps_the_last_time(tmp_path):
    path = tmp_path / "w.h5"
    w = TraceWriter(path, sample_rate=100.0, raw=("distance",))
    assert (w.n, w.n_invalid, w.t_last) == (0, 0, None)
    valid = [np.array([1, 0, 1], np.uint8), np.array([0, 0], np.uint8)]
    t0 = 0.0
    for v in valid:
        t = t0 + np.arange(v.size) / 100.0
        w.append(time=t, position=np.where(v == 1, 0.01, np.nan), valid=v,
                 distance=np.arange(v.size, dtype=np.uint32))
        t0 = t[-1] + 0.01
    assert w.n == 5 and w.n_invalid == 3 and w.t_last == 0.04
    w.finish("complete", "test")
    rec = read_record_h5(path)
    assert rec.attrs["n_invalid"] == 3 == int(np.count_nonzero(~rec.valid))
    assert rec.time[-1] == w.t_last


def test_set_root_attrs_stores_dicts_as_json_and_skips_none(tmp_path):
    path = tmp_path / "a.h5"
    w = TraceWriter(path, sample_rate=100.0, raw=())
    w.finish("complete", "empty")
    set_root_attrs(path, {"quicklook_contact": {"t_start": 0.1, "method": "m"},
                          "skipped": None, "n": 3})
    a = read_record_h5(path).attrs
    assert a["quicklook_contact"] == {"t_start": 0.1, "method": "m"} and a["n"] == 3
    assert "skipped" not in a and a["status"] == "complete"
