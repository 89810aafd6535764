"""labqc qc on a Dask cluster started by the test as separate processes, each in a working
folder of its own: a relative lot path gives the same verdict and values as the local run;
a worker that cannot see the lot's files stops the run with one clear error (not an
INCOMPLETE lot); an unreachable scheduler fails within 5 s; provenance names the scheduler
and its workers."""

import json
import math
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.qc import evaluate_lot, parse_spec
from labqc.qc.synthetic import write_synthetic_lot

distributed = pytest.importorskip("distributed")

SPEC_TEXT = ("[product]\nname = 'x'\ncode = 'DSK'\n[conditions]\nR_m = 0.025\nM_kg = 6.28\n"
             "V_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n[sampling]\n"
             "specimens = 2\nimpacts_per_specimen = 2\n"
             "[measured]\nu_max = { min = 1e-3, max = 1e-2 }\n"
             "restitution = { min = 0.2, max = 0.9 }\n")
NOMINAL = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}
DASK = shutil.which("dask")


def _start(cmd, cwd, log):
    return subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _can_hide(path: Path) -> bool:
    """Can a process of this test get a private mount namespace (to hide a folder)?"""
    if not shutil.which("unshare"):
        return False
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                        f"mount -t tmpfs none {path}"], capture_output=True, timeout=20)
    return r.returncode == 0


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and one worker, each started in its own folder; yields (address, root)."""
    if DASK is None:
        pytest.skip("the dask command-line tool is not installed")
    root = tmp_path_factory.mktemp("dask")
    for d in ("scheduler", "worker", "client"):
        (root / d).mkdir()
    sched_file = root / "scheduler" / "scheduler.json"
    logs = open(root / "cluster.log", "ab")
    procs = [_start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--scheduler-file", str(sched_file)],
                    root / "scheduler", logs)]
    try:
        t0 = time.monotonic()
        while not sched_file.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.2)
        assert sched_file.exists(), (root / "cluster.log").read_text()
        addr = json.loads(sched_file.read_text())["address"]
        procs.append(_start([DASK, "worker", addr, "--nworkers", "1", "--nthreads", "1",
                             "--no-dashboard", "--no-nanny", "--name", "shared"],
                            root / "worker", logs))
        with distributed.Client(addr, timeout="30s") as c:
            c.wait_for_workers(1, timeout=90)
        yield addr, root, procs, logs
    finally:
        _stop(procs)
        logs.close()


def _values(res):
    return [(i.file, i.status, round(i.values.get("u_max", math.nan), 12),
             round(i.values.get("restitution", math.nan), 12)) for i in res.impacts]


def test_relative_lot_path_on_a_cluster_elsewhere_gives_the_local_verdict(cluster,
                                                                         monkeypatch):
    addr, root, _, _ = cluster
    client_dir = root / "client"
    write_synthetic_lot(client_dir / "lot", {"S1": NOMINAL, "S2": {**NOMINAL, "gamma": 0.965}},
                        velocities=(0.28, 0.29), lot_id="D-1")
    monkeypatch.chdir(client_dir)  # neither the scheduler's nor the worker's folder
    spec = parse_spec(SPEC_TEXT)
    local = evaluate_lot("lot", spec, workers=1)
    dask = evaluate_lot("lot", spec, scheduler=addr)
    assert local.verdict == "pass", local.reasons
    assert dask.verdict == local.verdict, dask.reasons
    assert _values(dask) == _values(local)
    assert all(i.valid for i in dask.impacts), [i.reason for i in dask.impacts]
    prov = dask.provenance
    assert prov["backend"] == "dask" and prov["workers"] == 1
    assert prov["cluster"]["scheduler"] == addr and len(prov["cluster"]["workers"]) == 1
    assert prov["cluster"]["workers"][0].startswith("tcp://127.0.0.1:")
    assert Path(prov["lot_folder"]).is_absolute()
    # the command line: same verdict, says where it ran
    (client_dir / "spec.toml").write_text(SPEC_TEXT)
    r = CliRunner().invoke(app, ["qc", "lot", "--spec", "spec.toml", "--scheduler", addr,
                                 "--no-pdf", "--register", "none", "--out", "r.pdf",
                                 "--strict"])
    assert r.exit_code == 0, r.output
    assert "verdict    PASS" in r.output and f"dask at {addr}, 1 worker(s)" in r.output


def test_a_worker_that_cannot_see_the_lot_stops_the_run(cluster, monkeypatch):
    addr, root, procs, logs = cluster
    hidden = root / "client" / "private"
    hidden.mkdir(exist_ok=True)
    if not _can_hide(hidden):
        pytest.skip("no private mount namespace here (unshare -m) to hide a folder")
    write_synthetic_lot(hidden / "lot", {"S1": NOMINAL}, velocities=(0.285,), lot_id="D-2")
    # a second worker for which the folder is an empty tmpfs (another machine without the
    # share mounted)
    p = _start(["unshare", "-m", "--propagation", "private", "sh", "-c",
                f"mount -t tmpfs none {hidden} && exec {DASK} worker {addr} --nworkers 1 "
                "--nthreads 1 --no-dashboard --no-nanny --name blind"], root / "worker", logs)
    procs.append(p)
    try:
        with distributed.Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=90)
            blind = [a for a, w in c.scheduler_info(n_workers=-1)["workers"].items()
                     if w.get("name") == "blind"]
        monkeypatch.chdir(root / "client")
        (root / "client" / "spec.toml").write_text(SPEC_TEXT)
        r = CliRunner().invoke(app, ["qc", "private/lot", "--spec", "spec.toml", "--scheduler",
                                     addr, "--no-pdf", "--register", "none", "--out", "r.pdf"])
        assert r.exit_code == 1, r.output
        want = (f"error: workers must share the lot folder: worker {blind[0]} cannot read "
                f"{hidden / 'lot'}/")
        assert want in r.output, r.output
        assert "INCOMPLETE" not in r.output
    finally:
        _stop([p])
        procs.remove(p)


def test_unreachable_scheduler_fails_within_5_s(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_TEXT)
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285,), lot_id="D-3")
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    refused = f"tcp://127.0.0.1:{closed.getsockname()[1]}"
    closed.close()  # nothing listens there any more
    silent = socket.socket()  # accepts connections (backlog) but never speaks Dask
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    try:
        for addr, msg in ((refused, "cannot connect to the Dask scheduler"),
                          (f"tcp://127.0.0.1:{silent.getsockname()[1]}",
                           "does not speak Dask's protocol")):
            args = ["qc", str(lot), "--spec", str(spec), "--scheduler", addr, "--no-pdf",
                    "--register", "none", "--out", str(tmp_path / "r.pdf")]
            t0 = time.monotonic()
            r = CliRunner().invoke(app, args)
            took = time.monotonic() - t0
            assert r.exit_code == 1 and msg in r.output, r.output
            assert took < 5.0, f"{addr}: labqc qc failed after {took:.1f} s (limit 5 s)"
            # a fresh process too (Python start-up and imports on a loaded machine add 1-3 s)
            t0 = time.monotonic()
            p = subprocess.run([sys.executable, "-m", "labqc.cli", *args], capture_output=True,
                               text=True, timeout=60)
            took = time.monotonic() - t0
            assert p.returncode == 1 and msg in p.stderr, p.stderr
            assert took < 10.0, f"{addr}: the command failed after {took:.1f} s"
    finally:
        silent.close()
    with pytest.raises(LabqcError, match="cannot connect"):
        evaluate_lot(lot, parse_spec(SPEC_TEXT), scheduler=refused)
