"""Recording survives kills, full disks and signals: every flushed sample stays readable, the
file says it is unfinished, the user gets one line.

A copy of the file taken right after an HDF5 write call holds what a SIGKILL at that moment
would leave (the page cache survives the process; HDF5's buffers in the process do not), so
one shot copied after each of its writes tries every kill point between two writes; real
SIGKILLs of recorder processes (at the start of the finish step, inside it, at delays during
a real-time shot) check the same on whole processes.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.acquisition import AcquisitionError, acquire
from labqc.cli import app
from labqc.errors import LabqcError
from labqc.io import TraceWriter, read_record_h5, read_trace
from labqc.io import h5 as h5mod
from labqc.io.h5 import TraceWriteError, lookup3

ROOT = Path(__file__).resolve().parents[2]
RIG = str(ROOT / "calibration" / "rig-reference.toml")
PORT = "sim://laser?realtime=0"
runner = CliRunner()


def _run(code: str, timeout: float = 120.0, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, **kw)


def _is_prefix(rec, ref) -> bool:
    n = rec.time.size
    return (n <= ref.time.size and np.array_equal(rec.time, ref.time[:n])
            and np.array_equal(rec.position, ref.position[:n], equal_nan=True)
            and np.array_equal(rec.valid, ref.valid[:n]))


def _consistent(rec) -> bool:
    """The samples of a simulated shot without loss: one every 1/rate from -pretrigger on
    (to 1e-9 s), a finite position exactly where a sample is valid."""
    rate = rec.attrs["sample_rate_Hz"]
    t = rec.time
    k = np.arange(t.size)
    return bool(t.size >= 2 and np.allclose(t, t[0] + k / rate, rtol=0, atol=1e-9)
                and abs(t[0] + rec.attrs["settings"]["pretrigger_s"]) < 1.0 / rate
                and np.array_equal(np.isfinite(rec.position), rec.valid))


# ------------------------------------------------------------------ the superblock checksum

def test_lookup3_reproduces_jenkins_vectors_and_hdf5_superblocks(tmp_path):
    # oracle 1: the test vectors of Bob Jenkins' lookup3.c driver
    assert lookup3(b"") == 0xDEADBEEF
    assert lookup3(b"Four score and seven years ago") == 0x17770551
    assert lookup3(b"Four score and seven years ago", 1) == 0xCD628161
    # oracle 2: the checksums HDF5 itself stored in version 3 superblocks (48 bytes, 8-byte
    # addresses), of files of different sizes
    for n in (0, 10, 5000):
        p = tmp_path / f"s{n}.h5"
        with h5py.File(p, "w", libver="latest") as f:
            f["x"] = np.arange(n)
        sb = p.read_bytes()[:48]
        assert sb[8] == 3, "a version 3 superblock"
        assert lookup3(sb[:44]) == int.from_bytes(sb[44:48], "little")


# ------------------------------------------------------------------ kills

def test_a_kill_between_any_two_writes_leaves_every_flushed_sample_readable(
        tmp_path, monkeypatch):
    """Snapshot the file after every HDF5 write call of one shot (creation, appends, faults,
    each final attribute, flushes, close): each snapshot reads, holds at least every sample
    appended before it, exactly the samples of the complete shot, and says 'complete' only
    once everything is there."""
    out = tmp_path / "shot.h5"
    snaps: list[tuple[Path, int]] = []
    state = {"writer": None, "flushed": 0}
    orig_init, orig_append = TraceWriter.__init__, TraceWriter.append

    def init(self, *a, **kw):
        state["writer"] = self
        orig_init(self, *a, **kw)

    def append(self, **kw):
        orig_append(self, **kw)
        state["flushed"] = self.n  # append returned: these samples are on disk

    def snap():
        if out.exists():
            p = tmp_path / f"snap{len(snaps):04d}.h5"
            shutil.copyfile(out, p)
            snaps.append((p, state["flushed"]))

    def wrap(cls, name):
        orig = getattr(cls, name)

        def w(self, *a, **kw):
            r = orig(self, *a, **kw)
            snap()
            return r
        monkeypatch.setattr(cls, name, w)

    monkeypatch.setattr(TraceWriter, "__init__", init)
    monkeypatch.setattr(TraceWriter, "append", append)
    for cls, name in ((h5py.Dataset, "flush"), (h5py.Dataset, "resize"),
                      (h5py.File, "flush"), (h5py.File, "close"),
                      (h5py.AttributeManager, "modify")):
        wrap(cls, name)
    orig_finish = TraceWriter.finish

    def finish(self, *a, **kw):
        state["finish_from"] = len(snaps)
        return orig_finish(self, *a, **kw)

    monkeypatch.setattr(TraceWriter, "finish", finish)
    acquire(PORT, RIG, out, figure=False)
    monkeypatch.undo()
    final = read_record_h5(out)
    assert final.attrs["status"] == "complete" and _consistent(final)
    assert not [f for f in final.faults if f["kind"] == "writer"], final.faults
    k0 = state["finish_from"]
    assert len(snaps) > 50 and len(snaps) - k0 >= 4, (len(snaps), k0)
    # every write point of the finish step, and every 6th one before it
    tried = [i for i in range(len(snaps)) if i >= k0 or i % 6 == 0]
    statuses = []
    for i in tried:
        p, flushed = snaps[i]
        rec = read_record_h5(p)  # never raises: every kill point leaves a readable file
        assert rec.time.size >= flushed, f"{p.name}: {rec.time.size} < {flushed} flushed"
        assert _is_prefix(rec, final), f"{p.name}: samples differ from the shot's"
        st = rec.attrs["status"]
        statuses.append(st)
        if st == "complete":
            assert rec.attrs["n_samples"] == rec.time.size == final.time.size
            assert rec.attrs["end_reason"] == "rebound settled" and rec.events
        else:
            assert st == "recording"
    k = statuses.index("complete")
    assert set(statuses[k:]) == {"complete"}, "'complete' before the end of the finish step"
    assert "recording" in statuses[tried.index(k0):], "no kill point inside the finish step"
    tr = read_trace(snaps[k0][0])  # nobody holds the copy open: its writer "died"
    assert tr.meta["complete"] is False and "without finishing" in tr.meta["end_reason"]


_KILL_HOOK = """
    import os, signal, sys
    from labqc.io import h5
    from labqc.acquisition import acquire
    where = sys.argv[1]
    calls = {"n": 0}
    def kill(*a, **kw):
        os.kill(os.getpid(), signal.SIGKILL)
    if where == "finish-start":
        h5.TraceWriter.finish = kill
    elif where == "finish-middle":  # after the first final attribute written in place
        orig = h5._write_in_place
        def w(*a, **kw):
            r = orig(*a, **kw)
            calls["n"] += 1
            if calls["n"] == 2:
                kill()
            return r
        h5._write_in_place = w
    elif where == "before-close":
        h5._close_quietly = kill
    acquire("sim://laser?realtime=0", sys.argv[2], sys.argv[3], figure=False)
"""


@pytest.mark.parametrize("where", ["finish-start", "finish-middle", "before-close"])
def test_sigkill_in_the_finish_step_leaves_a_readable_unfinished_file(tmp_path, where):
    out = tmp_path / "shot.h5"
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(_KILL_HOOK), where, RIG,
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    rec = read_record_h5(out)
    assert rec.time.size > 500 and _consistent(rec)  # the whole shot, 0.2 s before FIRE on
    tr = read_trace(out)
    if where == "before-close":  # the status was flushed: the file is complete, unclosed
        assert rec.attrs["status"] == "complete" and tr.meta["complete"] is True
        with pytest.raises(OSError, match="already open for write"):
            h5py.File(out, "r")  # HDF5's flag is still set: labqc reads it in SWMR mode
        return
    assert rec.attrs["status"] == "recording", "killed before the status was written"
    assert tr.meta["complete"] is False and "without finishing" in tr.meta["end_reason"]


def test_sigkill_at_delays_during_a_real_time_shot(tmp_path):
    """Recorders killed at 8 moments after their file appeared (pre-trigger 0.2 s, then the
    shot, about 0.4 s): every file reads, or holds no sample and says so in one message."""
    code = textwrap.dedent("""
        import sys
        from labqc.acquisition import acquire
        print("ready", flush=True)
        sys.stdin.readline()
        acquire("sim://laser?realtime=1", sys.argv[1], sys.argv[2], figure=False)
        print("done", flush=True)
    """)
    delays = [0.0, 0.1, 0.25, 0.3, 0.35, 0.45, 0.55, 0.9]
    outs = [tmp_path / f"k{i}.h5" for i in range(len(delays))]
    procs = [subprocess.Popen([sys.executable, "-c", code, RIG, str(o)], cwd=ROOT,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for o in outs]
    try:
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        for p, d, o in zip(procs, delays, outs):
            p.stdin.write("go\n")
            p.stdin.flush()
            t0 = time.monotonic()
            while not o.exists() and time.monotonic() - t0 < 60:
                time.sleep(0.002)
            time.sleep(d)
            p.kill()
            p.wait(timeout=30)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    seen = {"no file": 0, "no sample": 0, "partial": 0, "complete": 0}
    for o in outs:
        if not o.exists():
            seen["no file"] += 1
            continue
        rec = read_record_h5(o)  # readable whatever the kill point
        if rec.time.size < 2:
            seen["no sample"] += 1
            with pytest.raises(LabqcError, match="samples; at least 2 are needed"):
                read_trace(o)
            continue
        assert np.all(np.diff(rec.time) > 0)
        tr = read_trace(o)
        seen["complete" if tr.meta["complete"] else "partial"] += 1
    assert seen["partial"] >= 2, seen


def _old_writer(p: Path, ending: str) -> subprocess.CompletedProcess:
    """Record 500 samples (t = k ms) and, after each block, one fault line the way labqc's
    former writer did (variable-length strings), then end with the code ``ending``."""
    return _run(textwrap.dedent(f"""
        import os, signal, numpy as np, h5py
        f = h5py.File({str(p)!r}, "w", libver="latest")
        f.attrs.update({{"format": "labqc-trace", "format_version": 1, "status": "recording",
                        "sample_rate_Hz": 1000.0}})
        for n, dt in (("time", "f8"), ("position", "f8"), ("valid", "u1")):
            f.create_dataset(n, (0,), maxshape=(None,), chunks=(4096,), dtype=dt)
        fl = f.create_dataset("faults", (0,), maxshape=(None,), chunks=(64,),
                              dtype=h5py.string_dtype())
        f.swmr_mode = True
        for k in range(5):
            for n in ("time", "position", "valid"):
                d = f[n]; d.resize((100 * (k + 1),))
                d[100 * k:] = np.arange(100 * k, 100 * (k + 1)) / 1000 + (n == "valid")
                d.flush()
            fl.resize((k + 1,)); fl[k] = '{{"t": %g, "kind": "lost", "detail": "1"}}' % k
            fl.flush()
    """) + textwrap.dedent(ending).replace("PATH", repr(str(p))))


def test_a_file_killed_in_an_old_writers_final_reopen_is_recovered(tmp_path):
    """labqc's former writer reopened the file outside SWMR mode to finish it; killed there,
    the file opened neither normally nor in SWMR mode. It is read from a copy with HDF5's
    status flags cleared, says so, and the file itself is not touched."""
    p = tmp_path / "legacy.h5"
    proc = _old_writer(p, """
        f.close()
        g = h5py.File(PATH, "r+")  # the old finish step
        g.attrs["status"] = "complete"
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    for kw in ({}, {"swmr": True}):
        with pytest.raises(OSError):
            h5py.File(p, "r", **kw)
    before = hashlib.sha256(p.read_bytes()).hexdigest()
    tr = read_trace(p)
    assert tr.n == 500 and np.array_equal(tr.t, np.arange(500) / 1000)
    assert [x["t"] for x in tr.meta["faults"]] == [0, 1, 2, 3, 4]
    assert tr.meta["complete"] is False
    assert tr.meta["end_reason"].startswith(
        "recovered an unfinished recording: 500 samples, marked incomplete (HDF5 file "
        "status flags 0x01 cleared in memory"), tr.meta["end_reason"]
    assert hashlib.sha256(p.read_bytes()).hexdigest() == before, "the file was modified"


def test_an_old_writers_file_killed_after_a_fault_is_recovered(tmp_path):
    """The former /faults lines were variable-length strings in HDF5's global heap, written
    in SWMR mode beyond the end of allocation the superblock states: a SWMR read of such a
    killed recording failed on them (a traceback). It is read from a repaired copy."""
    p = tmp_path / "old.h5"
    proc = _old_writer(p, "os._exit(0)")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(p, "r", swmr=True) as f, pytest.raises(OSError, match="past end of alloc"):
        f["faults"][:]
    tr = read_trace(p)
    assert tr.n == 500 and np.array_equal(tr.t, np.arange(500) / 1000)
    assert [x["t"] for x in tr.meta["faults"]] == [0, 1, 2, 3, 4]
    assert tr.meta["complete"] is False
    assert tr.meta["end_reason"].startswith("recovered an unfinished recording: 500 samples")


def test_a_broken_file_is_not_recovered_into_garbage(tmp_path):
    """Only a superblock whose checksum is right is repaired: a damaged one stays an error."""
    p = tmp_path / "bad.h5"
    with h5py.File(p, "w", libver="latest") as f:
        f.attrs["format"] = "labqc-trace"
    data = bytearray(p.read_bytes())
    data[11] = 1  # "open for writing", without fixing the checksum
    p.write_bytes(bytes(data))
    with pytest.raises(LabqcError, match="not a readable HDF5 file"):
        read_trace(p)


# ------------------------------------------------------------------ a full disk

@pytest.fixture
def small_disk(tmp_path):
    """A 400 KiB tmpfs (needs the right to mount, e.g. root in a container)."""
    d = tmp_path / "disk"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", str(d)], check=True)


def test_a_full_disk_ends_the_shot_with_one_error_line(small_disk):
    out = small_disk / "shot.h5"
    proc = subprocess.run(["labqc", "acquire", "--port", PORT, "--rig", RIG, "--out",
                           str(out), "--no-figure", "--quiet", "--post", "20", "--timeout",
                           "30"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot write the trace file "
                                                   f"{out}: disk full"), proc.stderr
    assert "partial trace (" in lines[0] and "marked incomplete" in lines[0]
    rec = read_record_h5(out)
    assert rec.attrs["status"] == "incomplete" and "disk full" in rec.attrs["end_reason"]
    assert _consistent(rec) and rec.attrs["n_samples"] == rec.time.size


def test_no_space_left_inside_hdf5_keeps_the_samples_before_and_does_not_crash(small_disk):
    """With the free-space check off, HDF5 itself hits ENOSPC: the append raises
    TraceWriteError, the file keeps the samples of the earlier appends, the process exits
    normally (it segfaulted before)."""
    out = small_disk / "w.h5"
    proc = _run(f"""
        import numpy as np
        from labqc.io import TraceWriter
        from labqc.io.h5 import TraceWriteError
        w = TraceWriter({str(out)!r}, sample_rate=1000.0, raw=("distance",),
                        reserve_bytes=0, chunk=512)
        k = 0
        try:
            while True:
                t = np.arange(k * 100, (k + 1) * 100) / 1000.0
                w.append(time=t, position=t, valid=np.ones(100, np.uint8),
                         distance=np.arange(100))
                w.fault(t[0], "test", "block %d" % k)
                k += 1
        except TraceWriteError as exc:
            print("N", w.n, exc)
        try:
            w.finish("incomplete", "test")
        except TraceWriteError as exc:
            print("F", exc)
    """)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    n = int(proc.stdout.split()[1])
    assert "disk full (no space left on device)" in proc.stdout, proc.stdout
    rec = read_record_h5(out)
    assert rec.time.size == n > 0
    np.testing.assert_array_equal(rec.time, np.arange(n) / 1000.0)
    assert rec.attrs["status"] in ("incomplete", "recording")  # never "complete"


def test_an_injected_write_error_mid_shot_ends_it_cleanly(tmp_path, monkeypatch):
    """ENOSPC from HDF5 after some appends (injected: no mount needed), through the CLI."""
    calls = {"n": 0}
    orig = h5py.Dataset.flush

    def flush(self):
        calls["n"] += 1
        if calls["n"] > 12:
            raise RuntimeError("Unable to flush dataset (file write failed: errno = 28, "
                               "error message = 'No space left on device')")
        return orig(self)

    monkeypatch.setattr(h5py.Dataset, "flush", flush)
    out = tmp_path / "shot.h5"
    res = runner.invoke(app, ["acquire", "--port", PORT, "--rig", RIG, "--out", str(out),
                              "--no-figure", "--quiet"])
    monkeypatch.undo()
    assert res.exit_code == 1, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: cannot write the trace file {out}: "
                                                   "disk full"), res.output
    tr = read_trace(out)
    assert tr.meta["complete"] is False and tr.meta["status"] == "incomplete"
    assert tr.meta["end_reason"] == "write failed: disk full (no space left on device)"
    rec = read_record_h5(out)
    assert _consistent(rec) and rec.attrs["n_samples"] == rec.time.size
    assert rec.time[-1] < 0.3, "the shot went on after the write error"


# ------------------------------------------------------------------ signals

def _live_acquire(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(["labqc", "acquire", "--port", "sim://laser?realtime=1", "--rig",
                             RIG, "--out", str(out), "--no-figure", "--quiet", "--post", "5",
                             "--timeout", "10", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_samples(out: Path, proc, n: int) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and proc.poll() is None:
        try:
            m = read_record_h5(out).time.size  # a live SWMR read while it records
            if m > n:
                return m
        except LabqcError:
            pass  # not created yet
        time.sleep(0.05)
    raise AssertionError(f"no {n} samples recorded (exit {proc.poll()})")


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_print_interrupted_and_mark_the_file(tmp_path, sig, code):
    out = tmp_path / "shot.h5"
    proc = _live_acquire(out)
    try:
        seen = _wait_for_samples(out, proc, 600)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, (proc.returncode, stderr)
    lines = stderr.strip().splitlines()
    name = signal.Signals(sig).name
    assert len(lines) == 1 and lines[0] == (f"interrupted ({name}); what was recorded is kept "
                                            f"in {out}, marked incomplete"), stderr
    assert stdout == ""
    tr = read_trace(out)
    assert tr.meta["status"] == "incomplete" and tr.meta["complete"] is False
    assert tr.meta["end_reason"] == f"interrupted ({name})"
    assert tr.n >= seen


def test_a_reader_watching_the_recording_does_not_break_it(tmp_path):
    """The writer no longer reopens the file to finish it, so a SWMR reader holding it open
    (an operator's live view) cannot make the end of the shot fail ('unable to lock')."""
    out = tmp_path / "shot.h5"
    proc = subprocess.Popen(["labqc", "acquire", "--port", "sim://laser?realtime=1", "--rig",
                             RIG, "--out", str(out), "--no-figure", "--quiet"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    reads = 0
    try:
        while proc.poll() is None:
            try:
                with h5py.File(out, "r", swmr=True) as f:  # held open while it finishes
                    f["entry/data/time"].refresh()
                    time.sleep(0.02)
                reads += 1
            except OSError:
                time.sleep(0.01)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert reads > 5 and read_trace(out).meta["complete"] is True


def test_ctrl_c_inside_acquire_keeps_the_file_and_restores_the_handlers(tmp_path):
    out = tmp_path / "shot.h5"
    before = signal.getsignal(signal.SIGTERM)
    seen = {"n": 0}

    def progress(info):
        if info.get("phase") == "recording" and info["n"] > 400:
            seen["n"] = info["n"]
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        acquire(PORT, RIG, out, figure=False, progress=progress)
    assert signal.getsignal(signal.SIGTERM) is before
    tr = read_trace(out)
    assert tr.meta["end_reason"] == "interrupted (SIGINT)" and tr.meta["complete"] is False
    assert tr.n >= seen["n"] > 400


def test_an_application_sigterm_handler_is_left_alone(tmp_path):
    out = tmp_path / "shot.h5"
    called = []

    def mine(signum, frame):
        called.append(signum)

    old = signal.signal(signal.SIGTERM, mine)
    try:
        def progress(info):
            if info.get("phase") == "recording" and not called:
                os.kill(os.getpid(), signal.SIGTERM)

        res = acquire(PORT, RIG, out, figure=False, progress=progress)
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, old)
    assert called == [signal.SIGTERM] and res.status == "complete"


# ------------------------------------------------------------------ the writer's limits

def test_long_fault_lines_and_event_lists_are_cut_not_lost(tmp_path):
    p = tmp_path / "w.h5"
    w = TraceWriter(p, sample_rate=100.0, raw=())
    w.append(time=[0.0, 0.01], position=[0.0, 0.0], valid=[1, 1])
    w.fault(0.0, "resync", "é" * 2000)  # 4000 bytes of UTF-8
    events = [{"t": 0.001 * k, "name": "e", "detail": "x" * 100} for k in range(100)]
    w.finish("complete", "test", attrs={"events": events})
    rec = read_record_h5(p)
    f = rec.faults[0]
    assert f["kind"] == "resync" and f["detail"].startswith("é" * 100)
    assert f["detail"].endswith(" ...") and len(f["detail"]) < 1024
    assert rec.events[:5] == events[:5] and len(rec.events) < len(events)
    assert rec.events[-1] == {"name": "truncated",
                              "detail": f"{len(events) - len(rec.events) + 1} more item(s) "
                                        f"did not fit"}


def test_an_undeclared_final_attribute_goes_to_the_fault_log(tmp_path):
    p = tmp_path / "w.h5"
    w = TraceWriter(p, sample_rate=100.0, raw=(), final={"resyncs": 0})
    w.append(time=[0.0, 0.01], position=[0.0, 0.0], valid=[1, 1])
    w.finish("complete", "test", attrs={"resyncs": 3, "surprise": {"a": 1}})
    rec = read_record_h5(p)
    assert rec.attrs["resyncs"] == 3 and "surprise" not in rec.attrs
    assert rec.faults == [{"t": None, "kind": "writer", "detail":
                           'attribute surprise was not declared when the file was created; '
                           'its value: {"a": 1}'}]
    assert rec.attrs["status"] == "complete"


def test_a_write_error_is_a_trace_write_error_and_the_writer_stays_usable_for_finish(
        tmp_path, monkeypatch):
    p = tmp_path / "w.h5"
    w = TraceWriter(p, sample_rate=100.0, raw=())
    w.append(time=[0.0, 0.01], position=[0.0, 0.0], valid=[1, 1])
    monkeypatch.setattr(h5mod, "_write_failure", lambda exc: "device gone")
    orig = h5py.Dataset.flush
    monkeypatch.setattr(h5py.Dataset, "flush", lambda self: (_ for _ in ()).throw(
        OSError("boom")))
    with pytest.raises(TraceWriteError, match=f"cannot write the trace file {p}: device gone"):
        w.append(time=[0.02], position=[0.0], valid=[1])
    monkeypatch.setattr(h5py.Dataset, "flush", orig)
    with pytest.raises(TraceWriteError, match="device gone"):
        w.append(time=[0.03], position=[0.0], valid=[1])  # no second try on a broken file
    w.finish("complete", "test")
    rec = read_record_h5(p)
    assert rec.time.size == 2 and rec.attrs["status"] == "incomplete"
    assert rec.attrs["end_reason"] == "test; device gone"


def test_acquire_reports_a_write_error_as_an_acquisition_error(tmp_path, monkeypatch):
    monkeypatch.setattr(TraceWriter, "_check_space", lambda self, m: (_ for _ in ()).throw(
        TraceWriteError(f"cannot write the trace file {self.path}: disk full: test")))
    with pytest.raises(AcquisitionError, match=r"disk full: test; the partial trace \(0 "
                                               r"samples\) is kept in .*, marked incomplete"):
        acquire(PORT, RIG, tmp_path / "s.h5", figure=False)


def test_a_signal_after_the_file_is_finished_says_the_shot_is_complete(tmp_path, monkeypatch):
    """SIGTERM held during the finish step is delivered once the file is complete: the line
    says so instead of 'marked incomplete'."""
    import labqc.acquisition as acq
    from labqc.acquisition.settings import Terminated

    real = acq.acquire

    def acquire_then_terminated(*a, **kw):
        real(*a, **kw)
        raise Terminated(signal.SIGTERM)

    monkeypatch.setattr(acq, "acquire", acquire_then_terminated)
    out = tmp_path / "shot.h5"
    res = runner.invoke(app, ["acquire", "--port", PORT, "--rig", RIG, "--out", str(out),
                              "--no-figure", "--quiet"])
    assert res.exit_code == 143, res.output
    assert res.output.strip() == (f"interrupted (SIGTERM) after the shot was recorded: {out} "
                                  f"is complete")
    assert read_trace(out).meta["complete"] is True
