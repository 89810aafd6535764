"""Batch QC of synthetic lots: verdicts, reasons, bad traces, test conditions, parallel
back-ends, the lot register and control charts, outputs and the CLI."""

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.qc import evaluate_lot, parse_spec, read_register, run_qc
from labqc.qc.files import atomic_path
from labqc.qc.spc import capability
from labqc.qc.synthetic import simulate_features, write_synthetic_lot

NOMINAL = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}
SOFT = {"E_inf": 165e3, "gamma": 0.95, "tau": 0.76}  # less damped: restitution ~ +12 %


@pytest.fixture(scope="module")
def nominal():
    """Solver values of the nominal foam at 0.285 m/s on a half-space (the band centres)."""
    return simulate_features("SRKV", NOMINAL, 0.285)


def spec_text(nom, *, identified=False, specimens=3, impacts=3, min_impacts=None,
              v_range=(0.26, 0.31)) -> str:
    """A half-space spec whose bands are +-10 % (u_max) and +-7 % (restitution) of nominal."""
    lines = ["[product]", 'name = "Synthetic SRKV foam"', 'code = "SYN"', "[conditions]",
             "R_m = 0.025", "M_kg = 6.28", f"V_min_m_s = {v_range[0]}",
             f"V_max_m_s = {v_range[1]}", "thickness_m = inf", "[sampling]",
             f"specimens = {specimens}", f"impacts_per_specimen = {impacts}"]
    if min_impacts is not None:
        lines.append(f"min_impacts_per_specimen = {min_impacts}")
    lines += ["[measured]",
              f"u_max = {{ min = {0.9 * nom['u_max']!r}, max = {1.1 * nom['u_max']!r} }}",
              f"restitution = {{ min = {0.93 * nom['restitution']!r}, "
              f"max = {1.07 * nom['restitution']!r} }}",
              f"peak_g = {{ min = {0.8 * nom['peak_g']!r} }}"]
    if identified:
        lines += ["[identification]", 'model = "SRKV"', "Y_Pa = 165e3", "Y_rel_std = 0.02",
                  "[identification.bands]", "gamma = { min = 0.96, max = 0.98 }",
                  "tau = { min = 0.5, max = 1.1 }"]
    return "\n".join(lines) + "\n"


def test_out_of_spec_specimen_fails_the_lot_and_is_named(tmp_path, nominal):
    lot = tmp_path / "lot-A"
    write_synthetic_lot(lot, {"S1": NOMINAL, "S2": SOFT, "S3": {**NOMINAL, "tau": 0.8}},
                        lot_id="A-1")
    spec = parse_spec(spec_text(nominal, identified=True), source="syn.toml")
    res = run_qc(lot, spec, out=tmp_path / "out" / "A.pdf", pdf=False, workers=1)
    assert res.verdict == "fail", res.reasons
    assert res.lot_id == "A-1" and len(res.impacts) == 9
    assert [s.status for s in res.specimens] == ["pass", "fail", "pass"]
    s2 = res.specimen("S2")
    failed = {c.quantity for c in s2.checks if not c.passed}
    assert failed == {"restitution", "gamma"}, f"S2 fails on {failed}"
    assert any("specimen S2" in r and "restitution" in r and "above the maximum" in r
               for r in res.reasons), res.reasons
    assert not any("S1" in r or "S3" in r for r in res.reasons), res.reasons
    # the identification recovers the simulated gamma of every specimen (oracle: the inputs)
    for s, g in (("S1", 0.97), ("S2", 0.95), ("S3", 0.97)):
        idn = res.specimen(s).identification
        lo, hi = idn.intervals["gamma"]
        assert lo <= g <= hi and abs(idn.parameters["gamma"] - g) < 2e-3, (
            f"{s}: gamma {idn.parameters['gamma']:.4f} [{lo:.4f}, {hi:.4f}] vs true {g}, "
            "tol 2e-3")
        assert idn.verification.passed, f"{s}: verification {idn.verification.failed}"
    # measured means against the solver values (analysis accuracy: u_max 0.5 %, Pi_rest 1 %)
    st = res.specimen("S1").stats
    true = [simulate_features("SRKV", NOMINAL, v) for v in (0.280, 0.285, 0.290)]
    for q, tol in (("u_max", 5e-3), ("restitution", 1e-2)):
        want = np.mean([t[q] for t in true])
        assert abs(st[q].mean / want - 1) < tol, f"S1 {q} mean {st[q].mean:.6g} vs {want:.6g}"
    # outputs: JSON with the contract-like keys, CSV with one row per file, the register
    js = json.loads(Path(res.outputs["json"]).read_text())
    assert js["verdict"] == "fail" and js["passed"] is False
    assert js["specimens"][1]["id"] == "S2" and js["specimens"][1]["status"] == "fail"
    raw = Path(res.outputs["csv"]).read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf"), "UTF-8 with a byte-order mark (Excel)"
    rows = list(csv.DictReader(Path(res.outputs["csv"]).open(encoding="utf-8-sig",
                                                             newline="")))
    assert len(rows) == 9 and rows[3]["specimen"] == "S2" and rows[3]["status"] == "ok"
    # units in the headers, SI values in full precision
    assert abs(float(rows[0]["u_max [m]"]) - res.impacts[0].values["u_max"]) < 1e-15
    assert float(rows[0]["u(u_max) [m]"]) == res.impacts[0].uncertainty["u_max"]
    assert {"V [m/s]", "restitution [1]", "t_u [s]", "peak_g [g]"} <= set(rows[0])
    reg = read_register(res.outputs["register"])
    assert len(reg) == 1 and reg[0]["lot"] == "A-1" and reg[0]["verdict"] == "fail"
    assert reg[0]["values"]["gamma"][1] == pytest.approx(s2.identification.parameters["gamma"])
    assert not list((tmp_path / "out").glob(".*.tmp")), "temporary files left behind"


def _flat_trace(path):
    """A sled at rest: no impact in the record."""
    from labqc.io import write_trace
    from labqc.trace import Trace

    t = np.arange(600) / 1200.0
    x = 0.002 + np.random.default_rng(0).normal(0, 2e-6, t.size)
    write_trace(Trace.from_arrays(t, x, meta={"specimen_id": "S3"}), path)


def test_bad_traces_are_reported_not_fatal(tmp_path, nominal, monkeypatch):
    import labqc.qc.tasks

    def no_identification(*a, **k):
        raise AssertionError("a measured-quantity spec must not run identification")

    monkeypatch.setattr(labqc.qc.tasks, "identify", no_identification)  # where tasks look it up
    lot = tmp_path / "lot-B"
    write_synthetic_lot(lot, {"S1": NOMINAL, "S2": NOMINAL}, velocities=(0.28, 0.29))
    good = lot / "S1_2.h5"
    data = good.read_bytes()
    good.write_bytes(data[: len(data) // 3])  # truncated (e.g. copied off a dying disk)
    (lot / "S2_3.h5").write_bytes(np.random.default_rng(1).bytes(4000))  # not HDF5 at all
    (lot / "S3_1.csv").write_text("time_s,position_m\n0,abc\n", encoding="utf-8")
    _flat_trace(lot / "S3_2.h5")
    spec = parse_spec(spec_text(nominal, specimens=2, impacts=2))
    res = evaluate_lot(lot, spec, workers=1)
    status = {i.file: i.status for i in res.impacts}
    assert status == {"S1_1.h5": "ok", "S1_2.h5": "not analysable", "S2_1.h5": "ok",
                      "S2_2.h5": "ok", "S2_3.h5": "not analysable",
                      "S3_1.csv": "not analysable", "S3_2.h5": "not analysable"}
    reason = {i.file: i.reason for i in res.impacts}
    assert reason["S1_2.h5"].startswith("the file is truncated"), reason["S1_2.h5"]
    assert "not a readable HDF5 file" in reason["S2_3.h5"], reason["S2_3.h5"]
    assert "abc" in reason["S3_1.csv"] or "number" in reason["S3_1.csv"], reason["S3_1.csv"]
    assert "contact" in reason["S3_2.h5"] or "rebound" in reason["S3_2.h5"], reason["S3_2.h5"]
    assert res.verdict == "incomplete", res.reasons
    assert any(r.startswith("S1_2.h5 (specimen S1): not analysable") for r in res.reasons)
    assert any("specimen S1: 1 valid impact(s); the spec requires 2" in r for r in res.reasons)
    # S2 still has its 2 impacts: its broken third file is a note, not a reason
    assert not any("S2_3.h5" in r for r in res.reasons)
    assert any("S2_3.h5" in n for n in res.notes)
    assert [s.identification_status for s in res.specimens] == ["not asked"] * 3
    assert res.provenance["identification_note"].startswith("not run")
    # one valid impact per specimen suffices: S1's truncated file becomes a note; "S3" (no
    # valid impact at all) still leaves the lot incomplete
    spec1 = parse_spec(spec_text(nominal, specimens=2, impacts=2, min_impacts=1))
    res1 = evaluate_lot(lot, spec1, workers=1)
    assert res1.verdict == "incomplete"
    assert res1.reasons and all("S3" in r for r in res1.reasons), res1.reasons
    assert any(n.startswith("S1_2.h5 (specimen S1): not analysable") for n in res1.notes)
    for f in ("S3_1.csv", "S3_2.h5"):
        (lot / f).unlink()
    res2 = evaluate_lot(lot, spec1, workers=1)
    assert res2.verdict == "pass", res2.reasons
    assert sum("not analysable" in n for n in res2.notes) == 2


def test_test_conditions_exclude_impacts(tmp_path, nominal):
    from labqc.qc.demo import DEMO_RIG_TOML

    lot = tmp_path / "lot-C"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285, 0.35))
    other_rig = DEMO_RIG_TOML.replace("M_kg = 6.28", "M_kg = 5.0")
    write_synthetic_lot(tmp_path / "tmp", {"S2": NOMINAL}, velocities=(0.285,),
                        rig_toml=other_rig)
    shutil.move(tmp_path / "tmp" / "S2_1.h5", lot / "S2_1.h5")
    res = evaluate_lot(lot, parse_spec(spec_text(nominal, specimens=2, impacts=1)), workers=1)
    st = {i.file: (i.status, i.reason) for i in res.impacts}
    assert st["S1_1.h5"][0] == "ok"
    assert st["S1_2.h5"][0] == "excluded" and "outside the test conditions [0.26, 0.31]" in (
        st["S1_2.h5"][1])
    assert st["S2_1.h5"][0] == "excluded" and "M = 5 kg" in st["S2_1.h5"][1]
    assert res.verdict == "incomplete"
    assert any("S2_1.h5 (specimen S2): excluded" in r for r in res.reasons)


@pytest.fixture(scope="module")
def tiny_lot(tmp_path_factory):
    lot = tmp_path_factory.mktemp("tiny") / "lot-T"
    write_synthetic_lot(lot, {"S1": NOMINAL, "S2": {**NOMINAL, "gamma": 0.965}},
                        velocities=(0.28, 0.29), lot_id="T-1")
    return lot


def _values(res):
    return [(i.file, i.status, round(i.values.get("u_max", math.nan), 12),
             round(i.values.get("restitution", math.nan), 12)) for i in res.impacts]


def test_local_processes_and_dask_give_the_same_result(tiny_lot, nominal):
    spec = parse_spec(spec_text(nominal, identified=True, specimens=2, impacts=2))
    serial = evaluate_lot(tiny_lot, spec, workers=1)
    local = evaluate_lot(tiny_lot, spec, workers=2)
    assert serial.provenance["backend"] == "serial" and local.provenance["backend"] == "local"
    assert _values(serial) == _values(local)
    assert serial.verdict == local.verdict == "pass", serial.reasons
    for a, b in zip(serial.specimens, local.specimens, strict=True):
        assert a.identification.parameters == pytest.approx(b.identification.parameters,
                                                            rel=1e-9)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        dask = evaluate_lot(tiny_lot, spec, scheduler=cluster.scheduler_address)
    assert dask.provenance["backend"] == "dask"
    assert _values(dask) == _values(serial)
    with pytest.raises(LabqcError, match="workers must be an integer"):
        evaluate_lot(tiny_lot, spec, workers=0)


def test_register_history_and_control_charts(tmp_path, tiny_lot, nominal):
    spec = parse_spec(spec_text(nominal, specimens=2, impacts=2))
    out = tmp_path / "r" / "x.pdf"
    reg = tmp_path / "r" / "register.jsonl"
    # three lots of their own impacts (other noise): the same traces under another lot ID
    # would be duplicates of the registered lot (tests/reliability/test_duplicates.py)
    lots = {"L1": tiny_lot}
    for k, lid in enumerate(("L2", "L3"), 1):
        lots[lid] = tmp_path / f"lot-{lid}"
        write_synthetic_lot(lots[lid], {"S1": NOMINAL, "S2": {**NOMINAL, "gamma": 0.965}},
                            velocities=(0.28, 0.29), lot_id="T-1", seed=10 * k)
    means = {}
    for lot_id in ("L1", "L2", "L3", "L1"):  # L1 again: replaced in place
        res = run_qc(lots[lot_id], spec, out=out, register=reg, pdf=False, workers=1,
                     lot_id=lot_id)
        assert res.verdict != "incomplete", res.reasons
        means[lot_id] = [s.value("u_max") for s in res.specimens]
    entries = read_register(reg)
    assert [e["lot"] for e in entries] == ["L1", "L2", "L3"]
    c = res.control["u_max"]
    ch = c["chart"]
    assert ch.kind == "xbar-r" and ch.labels == ("L1", "L2", "L3")
    assert np.allclose(ch.points, [np.mean(means[lid]) for lid in ("L1", "L2", "L3")],
                       rtol=0, atol=1e-15)
    band = c["band"]
    assert c["status"] == "provisional" and "provisional limits from 3 lots" in c["message"]
    # 3 lots x 2 specimens = 6 values: below the minimum-data rule, no Cpk, and it says why
    assert c["capability"]["cpk"] is None
    assert "insufficient data: 6 observation(s)" in c["capability"]["reason"]
    want = capability(ch.center, ch.sigma, band.min, band.max, n_obs=6, min_obs=2)
    assert want["cpk"] == pytest.approx(min(band.max - ch.center, ch.center - band.min)
                                        / (3 * ch.sigma), rel=1e-12)
    # within-lot sigma = R-bar/d2(2), R the range of each lot's two specimen means
    r = np.mean([abs(m[0] - m[1]) for m in means.values()])
    assert ch.sigma == pytest.approx(r / 1.1283791670955126, rel=1e-9)
    assert set(res.control) == {"u_max", "restitution", "peak_g"}
    # another product in the same register file is kept and ignored
    other = parse_spec(spec_text(nominal, specimens=2, impacts=2).replace('"SYN"', '"OTHER"'))
    res2 = run_qc(tiny_lot, other, out=out, register=reg, pdf=False, workers=1, lot_id="L9")
    assert res2.control["u_max"]["chart"].labels == ("L9",)
    assert len(read_register(reg)) == 4
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"format": "labqc-lot-register", "lot": "x"}\n')
    with pytest.raises(LabqcError, match="line 1: the entry has no 'product'"):
        read_register(bad)


def test_csv_traces_need_the_rig_for_the_calibrated_onset(tmp_path, nominal):
    from labqc.qc.demo import DEMO_RIG_TOML

    lot = tmp_path / "csv-lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285,), ext=".csv")
    rig = tmp_path / "rig.toml"
    rig.write_text(DEMO_RIG_TOML, encoding="utf-8")
    spec = parse_spec(spec_text(nominal, specimens=1, impacts=1))
    with_rig = evaluate_lot(lot, spec, rig=rig, workers=1)
    without = evaluate_lot(lot, spec, workers=1)
    k1, k2 = with_rig.impacts[0].kinematics, without.impacts[0].kinematics
    assert k1.onset_method.startswith("surface") and not k2.onset_method.startswith("surface")
    assert with_rig.impacts[0].rig_source == str(rig) and without.impacts[0].rig is None
    assert abs(k1.u_max / nominal["u_max"] - 1) < 5e-3, "calibrated onset: u_max within 0.5 %"
    with pytest.raises(LabqcError, match="does not exist"):
        evaluate_lot(lot, spec, rig=tmp_path / "missing.toml")


def test_identification_failure_is_incomplete_not_fatal(tiny_lot, nominal, monkeypatch):
    import labqc.qc.tasks

    def broken(*a, **k):
        raise LabqcError("outside the library range (test)")

    monkeypatch.setattr(labqc.qc.tasks, "identify", broken)
    spec = parse_spec(spec_text(nominal, identified=True, specimens=2, impacts=2))
    res = evaluate_lot(tiny_lot, spec, workers=1)
    assert res.verdict == "incomplete"
    assert [s.identification_status for s in res.specimens] == ["failed", "failed"]
    assert any("specimen S1: identification failed: outside the library range" in r
               for r in res.reasons), res.reasons


def test_lot_manifest_and_bad_folders(tmp_path, tiny_lot, nominal):
    lot = tmp_path / "m"
    shutil.copytree(tiny_lot, lot)
    (lot / "lot.toml").write_text('[lot]\nid = "M-7"\noperator = "A. Tester"\n'
                                  "date = 2026-05-01\n[auxiliary]\nY_Pa = 160e3\n",
                                  encoding="utf-8")
    spec = parse_spec(spec_text(nominal, specimens=2, impacts=2))
    res = evaluate_lot(lot, spec, workers=1)
    assert res.lot_id == "M-7" and res.operator == "A. Tester"
    assert res.lot.auxiliary == {"Y_Pa": 160e3}
    from labqc.cli import to_jsonable

    d = json.loads(json.dumps(to_jsonable(res.summary()), allow_nan=False))
    assert d["provenance"]["manifest"]["lot"]["date"] == "2026-05-01"
    (lot / "lot.toml").write_text("[lot]\ncolour = 1\n", encoding="utf-8")
    with pytest.raises(LabqcError, match="unknown key lot.colour"):
        evaluate_lot(lot, spec, workers=1)
    (tmp_path / "empty").mkdir()
    with pytest.raises(LabqcError, match="no trace files"):
        evaluate_lot(tmp_path / "empty", spec)
    with pytest.raises(LabqcError, match="does not exist"):
        evaluate_lot(tmp_path / "nope", spec)


def test_atomic_outputs_leave_no_partial_file(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("old", encoding="utf-8")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half", encoding="utf-8")
            raise RuntimeError("disk full")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == [
        "report.json"]


def test_cli_qc(tmp_path, tiny_lot, nominal):
    from typer.testing import CliRunner

    from labqc.cli import app

    spec = tmp_path / "spec.toml"
    spec.write_text(spec_text(nominal, specimens=2, impacts=2), encoding="utf-8")
    out = tmp_path / "cli" / "lot.pdf"
    r = CliRunner().invoke(app, ["qc", str(tiny_lot), "--spec", str(spec), "--out", str(out),
                                 "--no-pdf", "--workers", "1", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["verdict"] == "pass" and d["lot"] == "T-1" and d["counts"]["valid"] == 4
    assert Path(d["outputs"]["csv"]).exists() and "pdf" not in d["outputs"]
    r = CliRunner().invoke(app, ["qc", str(tiny_lot), "--spec", str(spec), "--out",
                                 str(tmp_path / "t.pdf"), "--workers", "1", "--register",
                                 "none", "--quiet"])
    assert r.exit_code == 0, r.output
    assert "verdict    PASS" in r.stdout and (tmp_path / "t.pdf").stat().st_size > 10_000
    spec.write_text("[product]\nname = 'x'\n", encoding="utf-8")
    r = CliRunner().invoke(app, ["qc", str(tiny_lot), "--spec", str(spec)])
    assert r.exit_code == 1
    assert r.output.strip().startswith("error:") and "[conditions] table is missing" in r.output
    assert len(r.output.strip().splitlines()) == 1
    spec.write_text(spec_text(nominal, specimens=2, impacts=2), encoding="utf-8")
    r = CliRunner().invoke(app, ["qc", str(tiny_lot), "--spec", str(spec), "--out", "x.txt"])
    assert r.exit_code == 1 and "must be a .pdf" in r.output


def _crash_or_hang(x):
    """A worker task that dies, hangs or answers (for the runner's robustness test)."""
    import os
    import time

    if x == "crash":
        os._exit(3)
    if x == "hang":
        time.sleep(60)
    return x * 2


def test_worker_crash_or_hang_never_aborts_the_run():
    from labqc.qc.tasks import run_tasks

    calls = [("a",), ("crash",), ("b",), ("hang",), ("c",)]
    with run_tasks(workers=2) as runner:
        out = runner.map(_crash_or_hang, calls, on_fail=lambda args, why: f"{args[0]}: {why}",
                         timeout=1.5)
        again = runner.map(_crash_or_hang, [("d",), ("e",)])  # the runner still works
    assert out[0] == "aa" and out[2] == "bb" and out[4] == "cc", out
    assert out[1].startswith("crash: the worker process died"), out[1]
    assert out[3].startswith("hang: did not finish within 1.5 s"), out[3]
    assert again == ["dd", "ee"]
