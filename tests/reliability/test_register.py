"""The lot register under concurrency: no run loses another's lot; INCOMPLETE lots stay out."""

import json
import multiprocessing as mp
import time

from labqc.qc.register import (
    REGISTER_FORMAT,
    read_register,
    register_lock,
    update_register,
)


def _entry(lot: str) -> dict:
    return {"format": REGISTER_FORMAT, "version": 1, "product": "P", "lot": lot,
            "verdict": "pass", "specimens": ["S1"], "values": {"u_max": [0.005]}}


def _slow_update(args):
    path, lot, barrier = args
    barrier.wait()  # all start the read-merge-write together
    with register_lock(path):
        entries = read_register(path)
        time.sleep(0.05)  # widen the window a lost update needs
        entries.append(_entry(lot))
        path_text = "".join(json.dumps(e) + "\n" for e in entries)
        with open(path, "w", encoding="utf-8") as f:
            f.write(path_text)
    return lot


def _update(args):
    path, lot, barrier = args
    barrier.wait()
    update_register(path, _entry(lot))
    return lot


def _run(fn, path, n):
    ctx = mp.get_context("spawn")
    with ctx.Manager() as mgr:
        barrier = mgr.Barrier(n)
        with ctx.Pool(n) as pool:
            return pool.map(fn, [(str(path), f"L{k}", barrier) for k in range(n)])


def test_eight_concurrent_updates_keep_all_eight_lots(tmp_path):
    reg = tmp_path / "register-P.jsonl"
    _run(_update, reg, 8)
    lots = sorted(e["lot"] for e in read_register(reg))
    assert lots == [f"L{k}" for k in range(8)], f"lost updates: register holds {lots}"


def test_lock_serialises_a_slow_read_merge_write(tmp_path):
    """The lock itself (not luck): a deliberately slow critical section keeps all 8 lots."""
    reg = tmp_path / "register-P.jsonl"
    _run(_slow_update, reg, 8)
    assert len(read_register(reg)) == 8


def test_incomplete_lot_stays_out_of_the_register_unless_asked(tmp_path):
    from labqc.qc import parse_spec, run_qc
    from labqc.qc.synthetic import write_synthetic_lot

    lot = tmp_path / "lot"
    # one specimen where the spec asks for two: the lot is INCOMPLETE
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="INC-1")
    spec = parse_spec("[product]\nname = 'x'\ncode = 'INC'\n[conditions]\nR_m = 0.025\n"
                      "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                      "[sampling]\nspecimens = 2\nimpacts_per_specimen = 1\n"
                      "[measured]\nu_max = { min = 1e-3, max = 1e-2 }\n", source="inc.toml")
    reg = tmp_path / "register.jsonl"
    res = run_qc(lot, spec, out=tmp_path / "a.pdf", register=reg, pdf=False, workers=1)
    assert res.verdict == "incomplete"
    assert not reg.exists() or read_register(reg) == []
    assert any("not entered into the register" in n for n in res.notes), res.notes
    res = run_qc(lot, spec, out=tmp_path / "b.pdf", register=reg, pdf=False, workers=1,
                 register_incomplete=True)
    assert [e["lot"] for e in read_register(reg)] == ["INC-1"]


def test_eight_concurrent_labqc_qc_runs_keep_all_eight_lots(tmp_path):
    """The must-show of the issue, as a lab meets it: 8 ``labqc qc`` processes at once, one
    register. (Each lot is one synthetic trace with a measured-quantity spec.)"""
    import subprocess
    import sys

    from labqc.qc.synthetic import write_synthetic_lot

    spec = tmp_path / "spec.toml"
    spec.write_text("[product]\nname = 'x'\ncode = 'CON'\n[conditions]\nR_m = 0.025\n"
                    "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                    "[sampling]\nspecimens = 1\nimpacts_per_specimen = 1\n"
                    "[measured]\nu_max = { min = 1e-3, max = 1e-2 }\n")
    reg = tmp_path / "register.jsonl"
    procs = []
    for k in range(8):
        lot = tmp_path / f"lot{k}"
        # a distinct foam per lot: identical samples would be refused as duplicates
        write_synthetic_lot(lot, {"S1": {"E_inf": 165e3 * (1 + 0.01 * k), "gamma": 0.97,
                                         "tau": 0.76}}, velocities=(0.285,), lot_id=f"C{k}")
    for k in range(8):
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "labqc", "qc", str(tmp_path / f"lot{k}"), "--spec",
             str(spec), "--register", str(reg), "--no-pdf", "--workers", "1", "--quiet",
             "--out", str(tmp_path / f"r{k}.pdf")], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True))
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    lots = sorted(e["lot"] for e in read_register(reg))
    assert lots == [f"C{k}" for k in range(8)], f"register holds {lots}"
