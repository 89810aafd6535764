"""The task runner (labqc.runner): same results in order on every backend, progress,
streaming, failure capture, interruption, workers that die with their parent."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

from labqc.errors import LabqcError
from labqc.runner import TaskRunner, resolve_workers
from tests.processes import alive as _alive


def _square_or_fail(x):
    if x == "bad":
        raise ValueError("not a number")
    return x * x


def _ppid_and_pid(_x):
    return os.getppid(), os.getpid()


CALLS = [(k,) for k in range(7)]
EXPECTED = [k * k for k in range(7)]


@pytest.mark.parametrize("workers", [1, 2])
def test_map_returns_results_in_call_order_with_progress_and_streaming(workers):
    seen, ticks = {}, []
    with TaskRunner(workers) as runner:
        out = runner.map(_square_or_fail, CALLS, progress=lambda d, t: ticks.append((d, t)),
                         on_result=lambda i, r: seen.__setitem__(i, r))
        assert runner.map(_square_or_fail, []) == []
    assert out == EXPECTED
    assert seen == dict(enumerate(EXPECTED)), "every result streamed once, with its index"
    assert ticks == [(k, 7) for k in range(1, 8)], "progress counts up to the total"
    assert runner.backend == ("serial" if workers == 1 else "local")
    assert runner.n_workers == workers


@pytest.mark.parametrize("workers", [1, 2])
def test_task_exception_is_captured_with_on_fail_and_raised_without(workers):
    calls = [(2,), ("bad",), (3,)]
    with TaskRunner(workers) as runner:
        out = runner.map(_square_or_fail, calls, on_fail=lambda args, why: f"{args[0]}: {why}")
        assert out == [4, "bad: ValueError: not a number", 9]
        with pytest.raises(ValueError, match="not a number"):
            runner.map(_square_or_fail, calls)
        # the runner is usable after a failure
        assert runner.map(_square_or_fail, [(5,), (6,)]) == [25, 36]


def test_interruption_from_the_callback_stops_the_run_and_the_pool():
    got = []

    def stop(i, r):
        got.append(r)
        if len(got) == 2:
            raise KeyboardInterrupt("enough")

    with TaskRunner(2) as runner:
        with pytest.raises(KeyboardInterrupt, match="enough"):
            runner.map(_square_or_fail, CALLS, on_result=stop)
        assert runner.pool is None, "the pool is stopped after an interruption"
        assert runner.map(_square_or_fail, [(4,), (5,)]) == [16, 25], "a new pool next time"
    assert len(got) == 2


def test_workers_run_in_child_processes_of_this_one():
    with TaskRunner(2) as runner:
        out = runner.map(_ppid_and_pid, [(k,) for k in range(4)])
    assert {ppid for ppid, _ in out} == {os.getpid()}
    assert all(pid != os.getpid() for _, pid in out)


def test_bad_workers_and_scheduler_are_clear_errors():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(LabqcError, match="workers must be an integer >= 1"):
            TaskRunner(bad)
    assert resolve_workers(None, 1) == 1 and resolve_workers(8, 3) == 3
    pytest.importorskip("distributed")
    with pytest.raises(LabqcError, match="cannot connect to the Dask scheduler"):
        with TaskRunner(scheduler="tcp://127.0.0.1:1"):
            pytest.fail("must not connect")
    with pytest.raises(LabqcError, match="tcp://HOST:PORT"):
        with TaskRunner(scheduler="tcp://nohost"):
            pytest.fail("must not connect")


def test_dask_backend_gives_the_same_results():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with TaskRunner(scheduler=cluster.scheduler_address) as runner:
            ticks = []
            out = runner.map(_square_or_fail, CALLS, progress=lambda d, t: ticks.append(d))
            failed = runner.map(_square_or_fail, [("bad",)], on_fail=lambda a, why: why)
    assert out == EXPECTED and sorted(ticks) == list(range(1, 8))
    assert failed == ["ValueError: not a number"]
    assert runner.backend == "dask" and runner.n_workers == 1


def test_importing_the_runner_does_not_import_dask():
    code = ("import sys, labqc.runner; "
            "print([m for m in ('dask', 'distributed') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
@pytest.mark.parametrize("mechanism", ["pdeathsig", "watcher", "forkserver"])
def test_workers_exit_when_their_parent_is_killed(mechanism):
    # the parent starts a pool, reports its workers' pids and blocks in a call; it is then
    # killed by SIGKILL (no clean-up code runs). "watcher": without the prctl; "forkserver":
    # workers that are children of the fork server, not of the parent
    setup = {"pdeathsig": "pass",
             "watcher": "labqc.runner._set_parent_death_signal = lambda: None",
             "forkserver": "multiprocessing.set_start_method('forkserver')"}[mechanism]
    script = textwrap.dedent(f"""
        import multiprocessing, os, sys, time
        import labqc.runner
        {setup}
        from labqc.runner import TaskRunner
        from tests.test_runner import _ppid_and_pid
        with TaskRunner(2) as r:
            pids = sorted({{p for _, p in r.map(_ppid_and_pid, [(k,) for k in range(8)])}})
            print(*pids, flush=True)
            time.sleep(60)
    """)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                            cwd=root)
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
    finally:
        proc.kill()
        proc.wait()
    assert 1 <= len(pids) <= 2, pids
    t_end = time.monotonic() + 5.0
    while any(_alive(p) for p in pids) and time.monotonic() < t_end:
        time.sleep(0.05)
    left = [p for p in pids if _alive(p)]
    for p in left:
        os.kill(p, 9)
    assert not left, f"{mechanism}: workers {left} outlived their killed parent by 5 s"
