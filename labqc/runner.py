"""One task runner for the library build and QC: serial, local processes or Dask.

``with TaskRunner(workers, scheduler) as runner: runner.map(fn, calls, ...)`` runs
``fn(*args)`` for every ``args`` of ``calls`` and returns the results in the order of
``calls``:

* **serial** -- in this process (``workers=1``, or a single call and no pool yet);
* **local** -- a :class:`concurrent.futures.ProcessPoolExecutor`, reused by later ``map``
  calls of the same runner; before it is first forked, ``warm()`` runs once in this process
  so that the workers inherit its imports and caches. A call whose worker process dies (a
  crash in a C library) or that exceeds ``timeout`` gets ``on_fail(args, reason)`` as its
  result and the others go on (the broken or stuck pool is replaced; after a crash the rest
  run one at a time to find the one that kills). Workers exit when this process dies
  (they watch their parent, and on Linux ask the kernel for SIGTERM at its death), so a
  killed build or QC run leaves no orphan computing on;
* **dask** -- a Dask distributed scheduler (``scheduler="tcp://host:port"``); Dask is an
  optional extra, imported only then.

``progress(done, total)`` and ``on_result(index, result)`` are called in this process as
calls finish; an exception raised by either (e.g. KeyboardInterrupt) stops the run, cancels
what is left and stops the local workers. With ``on_fail`` an exception raised by a call is
captured as its result too; without it, it propagates.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from typing import Any

from labqc.errors import LabqcError

__all__ = ["TaskRunner", "resolve_workers", "forks"]

#: How often a worker process checks that its parent is alive [s].
PARENT_POLL_S = 0.5


def forks() -> bool:
    """Do new local worker processes start by fork (and so inherit this process' state)?"""
    import multiprocessing

    return multiprocessing.get_context().get_start_method() == "fork"


def resolve_workers(workers: int | None, n_tasks: int) -> int:
    """Worker processes to use: ``workers`` (1 = this process), default all CPUs, never more
    than the tasks."""
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise LabqcError(f"workers must be an integer >= 1, got {workers!r}")
    return max(1, min(workers, n_tasks))


def _reason(exc: BaseException) -> str:
    """One line: the message of a LabqcError, else the exception's type and message."""
    msg = " ".join(str(exc).split()) or exc.__class__.__name__
    return msg if isinstance(exc, LabqcError) else f"{exc.__class__.__name__}: {msg}"


# ------------------------------------------------------------------------ worker processes
def _set_parent_death_signal() -> None:
    """Linux: have the kernel send SIGTERM to this process when its parent thread dies."""
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _watch_parent(parent_pid: int, is_ppid: bool) -> None:
    while True:
        gone = os.getppid() != parent_pid if is_ppid else not _alive(parent_pid)
        if gone:
            os._exit(1)  # the parent is gone: nobody wants our results
        time.sleep(PARENT_POLL_S)


def _worker_init(parent_pid: int, pdeathsig: bool, method: str) -> None:
    """Initializer of every local worker process: exit when the parent dies.

    ``prctl(PR_SET_PDEATHSIG)`` fires when the *thread* that forked the worker ends, so it is
    used only when that is the parent's main thread; a daemon thread polling the parent pid
    covers the other cases, other platforms, and a parent that died before the prctl.
    Workers of the ``forkserver`` start method are children of the fork server, which
    outlives the parent while they run (they hold its liveness pipe): they watch the parent's
    pid itself.
    """
    forked_by_parent = method != "forkserver"
    if pdeathsig and forked_by_parent:
        _set_parent_death_signal()
    if (os.getppid() != parent_pid) if forked_by_parent else not _alive(parent_pid):
        os._exit(1)  # the parent died before this worker got here
    threading.Thread(target=_watch_parent, args=(parent_pid, forked_by_parent),
                     name="labqc-parent-watch", daemon=True).start()


def _check_reachable(scheduler) -> None:
    """Fail fast (instead of Dask's 20 s connect timeout) if a tcp:// scheduler is not there."""
    import socket
    from urllib.parse import urlsplit

    if not isinstance(scheduler, str) or not scheduler.startswith("tcp://"):
        return
    try:
        u = urlsplit(scheduler)
        host, port = u.hostname, u.port
    except ValueError:
        host = port = None
    if not host or not port:
        raise LabqcError(f"scheduler address must look like tcp://HOST:PORT, got {scheduler!r}")
    try:
        sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT)
    except OSError as exc:
        raise LabqcError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}") from None
    with sock:
        _check_dask_greeting(sock, scheduler)


#: How long a scheduler may take to accept a connection, and then to send its handshake [s]
#: (together under 5 s: an unreachable scheduler fails within 5 s).
CONNECT_TIMEOUT = 2.5
HANDSHAKE_TIMEOUT = 2.0


def _check_dask_greeting(sock, scheduler: str) -> None:
    """A Dask comm sends its handshake as soon as it accepts a connection: 8 bytes (uint64,
    little-endian) of message length, then 8 bytes of frame count. Anything else (silence,
    an HTTP or SSH banner) is no Dask scheduler; Dask's own client would read such bytes as
    a length and try to allocate it (3 EiB for "HTTP/1.1")."""
    import socket
    import struct

    sock.settimeout(HANDSHAKE_TIMEOUT)
    head = b""
    try:
        while len(head) < 16:
            chunk = sock.recv(16 - len(head))
            if not chunk:
                break
            head += chunk
    except (TimeoutError, socket.timeout):
        pass
    except OSError as exc:
        raise LabqcError(f"no Dask scheduler at {scheduler}: the connection failed "
                         f"({exc.strerror or exc})") from None
    if len(head) < 16:
        said = f"it sent {head[:40]!r} and stopped" if head else (
            f"it sent nothing within {HANDSHAKE_TIMEOUT:g} s")
        raise LabqcError(f"no Dask scheduler at {scheduler}: something accepts connections "
                         f"there but does not speak Dask's protocol ({said})")
    length, n_frames = struct.unpack("<QQ", head)
    if not (16 <= length <= 1 << 26 and 1 <= n_frames <= 1 << 12):
        raise LabqcError(f"no Dask scheduler at {scheduler}: something else answers there "
                         f"(it sent {head!r}...)")


# ------------------------------------------------------------------------------- runner
class TaskRunner:
    """Runs batches of calls: serial, local process pool or Dask (see module docstring).

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default: all CPUs; 1 = this process). Ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler.
    warm : callable, optional
        Called once in this process before a local pool is first forked (only where workers
        start by fork and so inherit what it loads).

    Attributes
    ----------
    backend : str
        ``"serial"``, ``"local"`` or ``"dask"`` (what actually ran).
    n_workers : int
        Worker processes used (Dask: the scheduler's workers).
    warm_s : float or None
        Time spent in ``warm`` [s] (None: not called).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 warm: Callable[[], Any] | None = None):
        if scheduler is None:
            resolve_workers(workers, 1)  # bad values fail now
        self.workers, self.scheduler = workers, scheduler
        self.warm = warm
        self.warm_s: float | None = None
        self.pool = None
        self.client = None
        self.backend = "dask" if scheduler else "serial"
        self.n_workers = 0

    def __enter__(self):
        if self.scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise LabqcError("a Dask scheduler needs the optional dependency "
                                 "dask[distributed] (pip install 'labqc[dist]')") from None
            _check_reachable(self.scheduler)
            try:
                self.client = Client(self.scheduler, timeout=f"{CONNECT_TIMEOUT + 2.5:g}s")
            except (OSError, TimeoutError) as exc:
                raise LabqcError(f"cannot connect to the Dask scheduler {self.scheduler!r}: "
                                 f"{exc}") from None
            self.n_workers = len(self.client.scheduler_info().get("workers", {}))
        return self

    def __exit__(self, *exc):
        self._close_pool(kill=bool(exc and exc[0]))
        if self.client is not None:
            self.client.close()
            self.client = None
        return False

    # -------------------------------------------------------------------- local pool
    def _new_pool(self, n: int):
        from concurrent.futures import ProcessPoolExecutor

        if self.warm is not None and self.warm_s is None and forks():
            t0 = time.perf_counter()
            self.warm()
            self.warm_s = time.perf_counter() - t0
        import multiprocessing

        main = threading.current_thread() is threading.main_thread()
        method = multiprocessing.get_start_method()
        self.pool = ProcessPoolExecutor(max_workers=n, initializer=_worker_init,
                                        initargs=(os.getpid(), main, method))
        self.backend, self.n_workers = "local", n

    def _close_pool(self, kill: bool = False) -> None:
        if self.pool is None:
            return
        if kill:  # stuck or unwanted workers: stop them, the pool cannot
            for proc in list((getattr(self.pool, "_processes", None) or {}).values()):
                proc.terminate()
        self.pool.shutdown(wait=not kill, cancel_futures=True)
        self.pool = None

    # --------------------------------------------------------------------------- map
    def map(self, fn: Callable, calls: list[tuple], progress: Callable | None = None,
            on_fail: Callable[[tuple, str], Any] | None = None, timeout: float | None = None,
            on_result: Callable[[int, Any], Any] | None = None) -> list:
        """``[fn(*args) for args in calls]``, in the order of ``calls``.

        Parameters
        ----------
        fn : callable
            A picklable top-level function (for processes and Dask).
        calls : list of tuple
            Positional arguments of every call.
        progress : callable, optional
            ``progress(done, total)`` after every finished call.
        on_fail : callable, optional
            ``on_fail(args, reason) -> result`` for a call that raised, whose worker died or
            that timed out; without it such a call raises (LabqcError for a dead or stuck
            worker).
        timeout : float, optional
            Longest time of one call in the local pool [s] (a batch gets its share of
            ``timeout`` × ceil(calls / workers)).
        on_result : callable, optional
            ``on_result(index, result)`` as each call finishes (e.g. to stream results to a
            checkpoint).
        """
        results: list[Any] = [None] * len(calls)
        if not calls:
            return results
        total = len(calls)
        done_n = 0

        def finish(i, value):
            nonlocal done_n
            results[i] = value
            done_n += 1
            if on_result is not None:
                on_result(i, value)
            if progress is not None:
                progress(done_n, total)

        if self.client is not None:
            self._map_dask(fn, calls, on_fail, finish)
            return results
        n = resolve_workers(self.workers, total)
        if n == 1 and self.pool is None:
            self.n_workers = max(self.n_workers, 1)
            for i, args in enumerate(calls):
                if on_fail is None:
                    value = fn(*args)
                else:
                    try:
                        value = fn(*args)
                    except Exception as exc:  # noqa: BLE001 - captured, as asked
                        value = on_fail(args, _reason(exc))
                finish(i, value)
            return results
        try:
            self._map_pool(fn, calls, on_fail, timeout, finish)
        except BaseException:
            self._close_pool(kill=True)
            raise
        return results

    def _map_dask(self, fn, calls, on_fail, finish) -> None:
        from distributed import as_completed

        futs = [self.client.submit(fn, *args, pure=False) for args in calls]
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for fut in as_completed(futs):
                i = index[fut.key]
                if on_fail is None:
                    value = fut.result()
                else:
                    try:
                        value = fut.result()
                    except Exception as exc:  # noqa: BLE001 - captured, as asked
                        value = on_fail(calls[i], _reason(exc))
                finish(i, value)
        except BaseException:
            self.client.cancel(futs)
            raise

    def _map_pool(self, fn, calls, on_fail, timeout, finish) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        size = resolve_workers(self.workers, 10**6)
        pending = list(range(len(calls)))
        solo = False  # after a crash: one call at a time, to find the one that kills
        while pending:
            if self.pool is None:
                self._new_pool(1 if solo else size)
            batch = pending[:1] if solo else pending
            futs = {self.pool.submit(fn, *calls[i]): i for i in batch}
            started = time.monotonic()
            broken = False
            while futs:
                budget = None if timeout is None else max(
                    timeout * math.ceil(len(batch) / self.n_workers) -
                    (time.monotonic() - started), 0.0)
                finished, _ = wait(futs, timeout=budget, return_when=FIRST_COMPLETED)
                if not finished:  # stuck: every unfinished call of the batch times out
                    self._close_pool(kill=True)
                    for i in sorted(futs.values()):
                        pending.remove(i)
                        finish(i, self._failed(on_fail, calls[i], f"did not finish within "
                                               f"{timeout:g} s (the worker was stopped)"))
                    futs = {}
                    break
                for f in finished:
                    i = futs.pop(f)
                    try:
                        value = f.result()
                    except BrokenProcessPool:
                        broken = True
                        if not solo:
                            continue
                        value = self._failed(
                            on_fail, calls[i], "the worker process died while handling it "
                            "(a crash, e.g. in a C library reading a corrupt file)")
                    except Exception as exc:
                        if on_fail is None:
                            raise
                        value = on_fail(calls[i], _reason(exc))
                    pending.remove(i)
                    finish(i, value)
                if broken:
                    self._close_pool(kill=True)
                    solo = True
                    break
        if solo:  # the next batch gets a full-size pool again
            self._close_pool()

    @staticmethod
    def _failed(on_fail, args, reason):
        if on_fail is None:
            raise LabqcError(f"a worker task failed: {reason}")
        return on_fail(args, reason)
