"""Replays and duplicate traces are named and never counted as independent impacts.

Issue 16 item 2: ``labqc qc`` accepted 3 real shots plus 6 replays of them as a full 3x3 lot,
and the same 9 traces entered the register as two lots.
"""

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.acquisition import acquire
from labqc.cli import app
from labqc.io import read_trace, read_record_h5
from labqc.io.h5 import set_root_attrs
from labqc.qc import parse_spec, read_register, run_qc
from labqc.qc.synthetic import simulate_features, write_synthetic_lot
from labqc.trace import Trace
from tests.test_qc_lot import NOMINAL, spec_text

RIG = Path(__file__).resolve().parents[2] / "calibration" / "rig-reference.toml"
runner = CliRunner()


@pytest.fixture(scope="module")
def nominal():
    return simulate_features("SRKV", NOMINAL, 0.285)


@pytest.fixture(scope="module")
def lot3(tmp_path_factory):
    """A good lot: 2 specimens x 2 impacts (synthetic, distinct noise)."""
    lot = tmp_path_factory.mktemp("dup") / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL, "S2": NOMINAL}, velocities=(0.28, 0.29),
                        lot_id="D-1")
    return lot


def _spec(nominal):
    return parse_spec(spec_text(nominal, specimens=2, impacts=2))


def _copy_lot(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ------------------------------------------------------------------- the sample hash
def test_samples_hash_against_an_independent_digest():
    t = np.arange(6) / 1000.0
    x = np.array([0.0, 1e-3, np.nan, 3e-3, 4e-3, 5e-3])
    tr = Trace.from_arrays(t, x)
    want = hashlib.sha256(t.astype("<f8").tobytes()
                          + np.where(np.isfinite(x), x, np.nan).astype("<f8").tobytes())
    assert tr.samples_sha256() == want.hexdigest()
    # metadata does not matter; one sample one ulp off does
    assert Trace.from_arrays(t, x, meta={"kind": "replay"}).samples_sha256() == want.hexdigest()
    x2 = x.copy()
    x2[4] = np.nextafter(x2[4], 1.0)
    assert Trace.from_arrays(t, x2).samples_sha256() != want.hexdigest()
    # an invalid sample is one canonical NaN, whatever the position held
    assert Trace.from_arrays(t, np.where(np.isnan(x), 7.0, x),
                             valid=np.isfinite(x)).samples_sha256() == want.hexdigest()


def test_acquisition_writes_a_distinct_acquisition_id(tmp_path):
    ids = []
    for k in (1, 2):
        out = tmp_path / f"s{k}.h5"
        acquire(f"sim://laser?seed={k}&realtime=0", RIG, out, figure=False)
        ids.append(read_record_h5(out).attrs["acquisition_id"])
    assert all(len(i) == 32 and int(i, 16) >= 0 for i in ids) and ids[0] != ids[1]
    assert read_trace(tmp_path / "s1.h5").acquisition_id == ids[0]


# -------------------------------------------------------------------- within one lot
def test_three_shots_and_six_replays_are_not_a_full_lot(tmp_path, nominal):
    """The issue's case, with real replays through the acquisition path."""
    lot = tmp_path / "lot-R"
    lot.mkdir()
    for s in (1, 2, 3):
        acquire(f"sim://laser?seed={s}&v=0.28&realtime=0", RIG, lot / f"S{s}_1.h5",
                figure=False, specimen_id=f"S{s}", lot_id="R")
        for k in (2, 3):
            r = runner.invoke(app, ["replay", str(lot / f"S{s}_1.h5"), "--out",
                                    str(lot / f"S{s}_{k}.h5"), "--quiet", "--no-figure"])
            assert r.exit_code == 0, r.output
    spec = parse_spec(spec_text(nominal, specimens=3, impacts=3, v_range=(0.2, 0.4)))
    res = run_qc(lot, spec, out=tmp_path / "r" / "R.pdf", pdf=False, workers=1)
    assert res.verdict == "incomplete"
    assert sum(i.valid for i in res.impacts) == 3
    assert res.summary()["counts"]["replays"] == 6
    for s in (1, 2, 3):
        for k in (2, 3):
            assert (f"S{s}_{k}.h5 (specimen S{s}): excluded: a replay of S{s}_1.h5 of this "
                    f"lot: not an independent impact") in res.reasons
    assert not (tmp_path / "r" / "register-SYN.jsonl").exists()  # INCOMPLETE: not registered


def test_copied_file_is_a_duplicate_of_the_first(tmp_path, lot3, nominal):
    lot = _copy_lot(lot3, tmp_path / "lot")
    shutil.copy(lot / "S1_1.h5", lot / "S1_3.h5")
    res = run_qc(lot, _spec(nominal), out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                 register="none")
    assert res.verdict == "incomplete"
    assert res.specimen("S1").n_valid == 2 and res.specimen("S1").status == "incomplete"
    assert res.reasons[0] == ("S1_3.h5 (specimen S1): excluded: a duplicate of S1_1.h5: "
                              "identical samples (times and positions); not an independent "
                              "impact")
    assert res.summary()["counts"]["duplicates"] == 1


def test_edited_copy_is_found_by_its_samples(tmp_path, lot3, nominal):
    """Other attributes (another specimen, no longer the same file bytes): same samples."""
    lot = _copy_lot(lot3, tmp_path / "lot")
    shutil.copy(lot / "S1_1.h5", lot / "S2_3.h5")
    set_root_attrs(lot / "S2_3.h5", {"specimen_id": "S2", "operator": "someone else"})
    res = run_qc(lot, _spec(nominal), out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                 register="none")
    rec = [i for i in res.impacts if i.file == "S2_3.h5"][0]
    assert rec.status == "excluded" and rec.exclusion == "duplicate"
    assert rec.duplicate_of == "S1_1.h5" and rec.sha256 != res.impacts[0].sha256
    assert res.specimen("S2").status == "incomplete"


def test_same_acquisition_id_is_a_duplicate(tmp_path, lot3, nominal):
    lot = _copy_lot(lot3, tmp_path / "lot")
    for name in ("S1_1.h5", "S2_2.h5"):
        set_root_attrs(lot / name, {"acquisition_id": "0123abcd" * 4})
    res = run_qc(lot, _spec(nominal), out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                 register="none")
    assert res.verdict == "incomplete"
    assert ("S2_2.h5 (specimen S2): excluded: a duplicate of S1_1.h5: the same acquisition "
            f"(acquisition_id {'0123abcd' * 4}); not an independent impact") in res.reasons


def test_distinct_good_lot_passes(tmp_path, lot3, nominal):
    res = run_qc(lot3, _spec(nominal), out=tmp_path / "r" / "x.pdf", pdf=False, workers=1,
                 register="none")
    assert res.verdict == "pass", res.reasons
    assert {i.exclusion for i in res.impacts} == {""}
    assert len({i.samples_sha256 for i in res.impacts}) == 4


# ------------------------------------------------------------- against the register
def test_same_traces_under_another_lot_id_are_duplicates_of_the_registered_lot(
        tmp_path, lot3, nominal):
    reg = tmp_path / "register.jsonl"
    spec = _spec(nominal)
    a = run_qc(lot3, spec, out=tmp_path / "r" / "a.pdf", pdf=False, workers=1, register=reg,
               lot_id="A")
    assert a.verdict == "pass", a.reasons
    entry = read_register(reg)[0]
    assert [t["samples_sha256"] for t in entry["traces"]] == [
        i.samples_sha256 for i in a.impacts]
    b = run_qc(lot3, spec, out=tmp_path / "r" / "b.pdf", pdf=False, workers=1, register=reg,
               lot_id="B")
    assert b.verdict == "incomplete"
    assert ("S1_1.h5 (specimen S1): excluded: a duplicate of S1_1.h5 of lot A (lot register): "
            "identical samples (times and positions); not an independent impact") in b.reasons
    assert all(i.exclusion == "duplicate" for i in b.impacts)
    assert [e["lot"] for e in read_register(reg)] == ["A"]  # B did not enter the register
    # re-running lot A itself replaces its entry: not a duplicate of itself
    again = run_qc(lot3, spec, out=tmp_path / "r" / "a.pdf", pdf=False, workers=1,
                   register=reg, lot_id="A")
    assert again.verdict == "pass", again.reasons


def test_register_entries_without_traces_are_still_read(tmp_path, lot3, nominal):
    """Entries written before the trace hashes existed (version 1, no 'traces')."""
    reg = tmp_path / "register-SYN.jsonl"
    old = {"format": "labqc-lot-register", "version": 1, "product": "SYN", "lot": "OLD",
           "created_utc": "2026-01-01T00:00:00Z", "verdict": "pass", "specimens": ["S1"],
           "values": {"u_max": [0.0052]}, "report": None}
    reg.write_text(json.dumps(old) + "\n", encoding="utf-8")
    res = run_qc(lot3, _spec(nominal), out=tmp_path / "x.pdf", pdf=False, workers=1,
                 register=reg, lot_id="NEW")
    assert res.verdict == "pass", res.reasons
    entries = read_register(reg)
    assert [e["lot"] for e in entries] == ["OLD", "NEW"] and "traces" not in entries[0]
    assert entries[1]["version"] == 1 and len(entries[1]["traces"]) == 4


# ------------------------------------------------------------ generated lots (hypothesis)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from labqc.qc.evaluate import _independence  # noqa: E402
from labqc.qc.lot import LotFile  # noqa: E402
from labqc.qc.result import ImpactRecord  # noqa: E402


def _components(ids):
    """Connected components of the files under 'same samples or same acquisition ID'
    (union-find: the slow independent oracle)."""
    parent = list(range(len(ids)))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(ids)):
        for j in range(i):
            (hi, ai), (hj, aj) = ids[i], ids[j]
            if hi == hj or (ai and ai == aj):
                parent[find(i)] = find(j)
    return [find(i) for i in range(len(ids))]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from("abcde"), st.sampled_from(["", "", "p", "q", "r"])),
                min_size=1, max_size=12),
       st.lists(st.sampled_from("abcxyz"), max_size=3))
def test_independence_never_counts_one_shot_twice(ids, registered):
    files = [LotFile(path=Path(f"f{k}.h5"), name=f"f{k}.h5", sha256=f"bytes{k}", size=1,
                     specimen="S1", impact=k, specimen_source="file name")
             for k in range(len(ids))]
    recs = [ImpactRecord(file=f.name, path=str(f.path), sha256=f.sha256, size=1,
                         specimen="S1", impact=f.impact, status="ok", samples_sha256=h,
                         acquisition_id=a) for f, (h, a) in zip(files, ids)]
    earlier = [{"product": "P", "lot": "OLD",
                "traces": [{"file": "old.h5", "samples_sha256": h} for h in registered]}]
    out = _independence(files, recs, earlier)
    comp = _components(ids)

    def linked(i, j):
        return ids[i][0] == ids[j][0] or bool(ids[i][1] and ids[i][1] == ids[j][1])

    # one shot (a component) counts once, or not at all if a registered trace is part of it
    for c in set(comp):
        members = [k for k in range(len(ids)) if comp[k] == c]
        kept = [k for k in members if out[k].valid]
        touches = bool({ids[k][0] for k in members} & set(registered))
        assert kept == ([] if touches else [members[0]]), (ids, registered, kept)
    # every excluded file names a file it is directly linked to, or the registered trace
    names = {r.file: k for k, r in enumerate(out)}
    for k, r in enumerate(out):
        if not r.valid:
            assert r.exclusion == "duplicate" and r.reason.startswith(
                f"a duplicate of {r.duplicate_of}: ")
            if r.duplicate_of in names:
                assert linked(k, names[r.duplicate_of]) and names[r.duplicate_of] != k
            else:
                assert r.duplicate_of == "old.h5 of lot OLD (lot register)"
                assert ids[k][0] in registered
