"""No traceback reaches the user: malformed trace files, a non-Dask server at the scheduler
address, unforeseen exceptions and numpy warnings all end in one ``error:`` line (or none)."""

import shutil
import socket
import threading
import time

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.io.nexus import V2_PATHS  # where a version-2 trace keeps each item

runner = CliRunner()


def _compound(name):
    name = V2_PATHS.get(name, name)

    def edit(f):
        v = f[name][()]
        del f[name]
        f[name] = np.array([(a, 1) for a in v], dtype=[("a", "f8"), ("b", "i4")])
    return edit


def _replace(name, value):
    name = V2_PATHS.get(name, name)

    def edit(f):
        del f[name]
        f[name] = value
    return edit


def _replace_by_group(name):
    name = V2_PATHS.get(name, name)

    def edit(f):
        del f[name]
        f.create_group(name)
    return edit


def _attr(group, key, value):
    def edit(f):
        (f[V2_PATHS.get(group, group)] if group else f).attrs[key] = value
    return edit


def _n_samples(shot) -> int:
    """Samples in the undamaged shot."""
    from labqc.io import read_trace

    return read_trace(shot).n


@pytest.mark.parametrize("edit, needle", [
    (_replace_by_group("time"), "/time is a group, not a dataset"),
    (_compound("time"), "/time has shape ({n},) and type [('a', '<f8'), ('b', '<i4')]"),
    (_compound("position"), "/position has shape ({n},) and type"),
    (_replace("time", 1.0), "/time has shape () and type float64"),
    (_replace("time", np.zeros((2, 671))), "/time has shape (2, 671)"),
    (_replace("time", np.array([b"x"] * 671)), "/time has shape (671,) and type |S1"),
    (_attr("calibration", "rig_toml", 12.5), "the rig calibration is not TOML text (a float)"),
])
def test_malformed_trace_file_gives_one_error_line(shot, tmp_path, edit, needle):
    needle = needle.format(n=_n_samples(shot))  # {n}: the shot's own length
    path = tmp_path / "bad.h5"
    shutil.copy(shot, path)
    with h5py.File(path, "r+") as f:
        edit(f)
    res = runner.invoke(app, ["analyse", str(path)])
    assert res.exit_code == 1, res.output
    assert res.output.startswith("error: ") and needle in res.output, res.output
    assert res.output.count("\n") == 1 and str(path) in res.output


@pytest.mark.parametrize("edit", [
    _replace("faults", np.arange(5.0)),  # a numeric fault log
    _replace("faults", np.array([b"{not json", b"\xff\xfe", b"[1, 2]"], dtype="S16")),
    _replace_by_group("faults"),
    _attr(None, "status", np.arange(3)),  # an array where a word is expected
])
def test_malformed_fault_log_or_status_is_read_not_fatal(shot, tmp_path, edit):
    from labqc.io import read_trace

    path = tmp_path / "odd.h5"
    shutil.copy(shot, path)
    with h5py.File(path, "r+") as f:
        edit(f)
    tr = read_trace(path)
    assert tr.n == _n_samples(shot)
    assert all(isinstance(e, dict) for e in tr.meta["faults"])
    res = runner.invoke(app, ["analyse", str(path)])
    assert "Traceback" not in res.output and res.exit_code == 0, res.output


class _FakeServer:
    """A TCP server on 127.0.0.1 that is no Dask scheduler: it greets with ``greeting``
    (an HTTP answer) or says nothing."""

    def __init__(self, greeting: bytes):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.greeting = greeting
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if self.greeting:
                conn.sendall(self.greeting)
            threading.Timer(20.0, conn.close).start()


@pytest.mark.parametrize("greeting, needle", [
    (b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n", "something else answers"),
    (b"", "it sent nothing within"),
    (b"SSH-2.0\r\n", "sent b'SSH-2.0\\r\\n' and stopped"),
])
def test_library_build_to_a_non_dask_server_fails_within_seconds(tmp_path, monkeypatch,
                                                                 greeting, needle):
    import labqc.runner

    monkeypatch.setattr(labqc.runner, "HANDSHAKE_TIMEOUT", 1.0)
    srv = _FakeServer(greeting)
    addr = f"tcp://127.0.0.1:{srv.port}"
    t0 = time.monotonic()
    res = runner.invoke(app, ["library", "build", "--grid", "quick", "--models", "MX",
                              "--out", str(tmp_path / "lib.h5"), "--scheduler", addr,
                              "--quiet"])
    assert time.monotonic() - t0 < 10.0
    assert res.exit_code == 1, res.output
    assert res.output.startswith(f"error: no Dask scheduler at {addr}") and needle in \
        res.output, res.output
    assert res.output.count("\n") == 1


def test_an_unforeseen_exception_is_one_error_line(monkeypatch):
    import labqc.solvers

    def boom(*a, **k):
        raise RuntimeError("solver state broken\nsecond line")

    monkeypatch.setattr(labqc.solvers, "simulate", boom)
    res = runner.invoke(app, ["simulate", "SRKV", "-p", "E_inf=165e3", "-p", "gamma=0.97",
                              "-p", "tau=0.76"])
    assert res.exit_code == 1
    assert res.output.startswith("error: RuntimeError: solver state broken (unexpected;"), \
        res.output
    assert res.output.count("\n") == 1 and "Traceback" not in res.output


def test_no_numpy_runtime_warning_reaches_stderr():
    import subprocess
    import sys

    code = ("import numpy as np, sys, labqc.cli as c; sys.argv = ['labqc', 'library', 'info'];"
            "import labqc.library as L; orig = L.load_library\n"
            "def noisy(*a, **k):\n    np.float64(1e308) * 10; np.log(np.zeros(2)); "
            "return orig(*a, **k)\n"
            "L.load_library = noisy\nc.main()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "RuntimeWarning" not in out.stderr and out.stderr.strip() == "", out.stderr


# ---------------------------------------------------------------------------- messages

def test_timestamps_print_as_plain_numbers_with_the_csv_line(tmp_path):
    from labqc.errors import LabqcError
    from labqc.trace import Trace

    lines = ["time_s,position_m"] + [f"{0.001 * k:.4f},0.03" for k in range(10)]
    lines[6] = "0.0475,0.03"  # line 7 jumps ahead; line 8 (0.0060) then goes back
    path = tmp_path / "back.csv"
    path.write_text("\n".join(lines) + "\n")
    res = runner.invoke(app, ["analyse", str(path)])
    assert res.exit_code == 1 and "np.float64" not in res.output, res.output
    assert f"{path}:8: time 0.006 does not follow 0.0475 on the line before" in res.output
    with pytest.raises(LabqcError, match=r"sample 2 \(t=0\.5 s\) does not follow t=1 s$"):
        Trace.from_arrays(np.array([0.0, 1.0, 0.5]), np.zeros(3))


@pytest.mark.parametrize("argv, needle", [
    (["library", "plot", "family", "--out", "{dir}/fig.png"], "--out {dir}/fig.png is a folder"),
    (["library", "plot", "family", "--out", "{file}/fig.png"], "{file} is a file, not a folder"),
    (["design", "--model", "SRKV", "--shape-param", "0.97", "--plot", "{dir}/fig.png"],
     "--plot {dir}/fig.png is a folder"),
    (["qc", "{dir}", "--spec", "calibration/specs/sylomer-sr110d.toml", "--out",
      "{dir}/fig.pdf"], "--out {dir}/fig.pdf is a folder"),
])
def test_output_path_that_cannot_be_a_file_is_refused_before_the_work(tmp_path, argv, needle):
    (tmp_path / "fig.png").mkdir()
    (tmp_path / "fig.pdf").mkdir()
    (tmp_path / "plain").write_text("x")
    subst = {"dir": str(tmp_path), "file": str(tmp_path / "plain")}
    t0 = time.monotonic()
    res = runner.invoke(app, [a.format(**subst) for a in argv])
    assert res.exit_code == 1 and needle.format(**subst) in res.output, res.output
    assert res.output.count("\n") == 1 and time.monotonic() - t0 < 5.0
