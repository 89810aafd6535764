"""Command-line conventions: ``python -m labqc``, shell completion, ``-v/--verbose`` and
``-q/--quiet`` on every command (logging underneath), one option name per concept with the
old names kept as deprecated aliases, warnings that name CLI flags."""

import json
import logging
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

from labqc.cli import app
from labqc.cli.common import LOGGER_NAME, configure_logging, with_log_options

runner = CliRunner()
SRKV = ["-p", "E_inf=165e3", "-p", "gamma=0.97", "-p", "tau=0.76"]


def _commands(group, prefix=()):
    """Every leaf command of the click tree, as (path, command)."""
    for name, cmd in group.commands.items():
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, (*prefix, name))
        else:
            yield (*prefix, name), cmd


def test_every_command_has_verbose_and_quiet():
    root = typer.main.get_command(app)
    found = list(_commands(root))
    assert len(found) >= 12, [p for p, _ in found]  # simulate ... library plot, qc, demo
    for path, cmd in found:
        opts = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)}
        assert {"-v", "--verbose", "-q", "--quiet"} <= opts, (path, sorted(opts))


def test_help_of_each_command_shows_the_options():
    for args in (["simulate"], ["library", "build"], ["acquire"]):
        res = runner.invoke(app, [*args, "--help"])
        assert res.exit_code == 0, res.output
        assert "-v, --verbose" in res.output and "-q, --quiet" in res.output, res.output


def test_python_dash_m_labqc_runs_a_command():
    out = subprocess.run([sys.executable, "-m", "labqc", "simulate", "ELASTIC", "-p", "E=165e3",
                          "--json"], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["material"]["model"] == "ELASTIC"


def test_show_completion_prints_a_bash_script():
    # typer detects the user's shell from the parent process (shellingham), which under
    # pytest or CI is no shell at all; its own tests name the shell this way instead
    import os

    env = {**os.environ, "_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"}
    out = subprocess.run([sys.executable, "-m", "labqc.cli", "--show-completion", "bash"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr + out.stdout
    assert "=complete_bash" in out.stdout and "complete -o default" in out.stdout, out.stdout
    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.output and "--show-completion" in res.output


def test_completion_completes_command_names():
    env = {"_LABQC_COMPLETE": "complete_bash", "COMP_WORDS": "labqc sim", "COMP_CWORD": "1"}
    res = runner.invoke(app, [], env=env, prog_name="labqc")
    assert "simulate" in res.output.split(), res.output


def test_verbose_levels_and_quiet():
    base = ["simulate", "ELASTIC", "-p", "E=165e3"]
    plain = runner.invoke(app, base)
    assert plain.exit_code == 0 and plain.stderr == "", plain.stderr  # default WARNING
    info = runner.invoke(app, [*base, "-v"])
    assert info.exit_code == 0
    assert "info: simulating Elastic(E=1.65e+05 Pa" in info.stderr, info.stderr
    assert "debug" not in info.stderr
    debug = runner.invoke(app, [*base, "-vv"])
    assert "debug [labqc.cli]: simulate finished after" in debug.stderr, debug.stderr
    assert info.stdout == plain.stdout == debug.stdout  # the results do not change
    quiet = runner.invoke(app, [*base, "--shape", "paraboloid", "-q", "-v"])
    assert quiet.exit_code == 0 and quiet.stderr == "", quiet.stderr  # -q wins, no warning


def test_a_command_s_own_quiet_is_shared_and_gains_dash_q():
    root = typer.main.get_command(app)
    acquire = root.commands["acquire"]
    q = [p for p in acquire.params if p.name == "quiet"]
    assert len(q) == 1 and set(q[0].opts) == {"--quiet", "-q"}, [p.opts for p in q]
    assert "no progress display" in q[0].help  # its own help text is kept


def test_decorator_adds_parameters_and_passes_shared_quiet():
    seen = {}

    def cmd(x: int = 1, quiet: bool = False):
        seen.update(x=x, quiet=quiet,
                    level=logging.getLogger(LOGGER_NAME).getEffectiveLevel())

    wrapped = with_log_options(cmd)
    assert with_log_options(wrapped) is wrapped  # idempotent
    wrapped(x=2, quiet=True, verbose=2)
    assert seen == {"x": 2, "quiet": True, "level": logging.ERROR}

    def cmd2(x: int = 1):
        seen.update(x=x, level=logging.getLogger(LOGGER_NAME).getEffectiveLevel())

    with_log_options(cmd2)(x=3, quiet=False, verbose=1)  # added ones are not passed on
    assert seen["x"] == 3 and seen["level"] == logging.INFO
    configure_logging()


def test_configure_logging_has_one_handler():
    for v in (0, 1, 2, 0):
        configure_logging(v)
    handlers = logging.getLogger(LOGGER_NAME).handlers
    assert len(handlers) == 1
    assert logging.getLogger(LOGGER_NAME).level == logging.WARNING


def test_profile_replaces_shape_in_simulate_and_the_old_name_warns():
    new = runner.invoke(app, ["simulate", "SRKV", *SRKV, "--profile", "sphere", "--json"])
    old = runner.invoke(app, ["simulate", "SRKV", *SRKV, "--shape", "sphere", "--json"])
    assert new.exit_code == 0 and old.exit_code == 0, (new.output, old.output)
    a, b = json.loads(new.stdout), json.loads(old.stdout)
    assert a["impactor"]["shape"] == b["impactor"]["shape"] == "sphere"
    assert a["u_max"] == b["u_max"]
    assert new.stderr == ""
    assert old.stderr.count("--shape is deprecated") == 1, old.stderr
    assert "use --profile" in old.stderr
    res = runner.invoke(app, ["simulate", "SRKV", *SRKV, "--shape", "sphere",
                              "--profile", "paraboloid"])
    assert res.exit_code == 1 and "disagree" in res.output, res.output
    helptext = runner.invoke(app, ["simulate", "--help"]).output
    assert "--profile" in helptext and "--shape" not in helptext  # the alias is hidden


def test_identify_has_profile_and_hides_shape():
    helptext = runner.invoke(app, ["identify", "--help"]).output
    assert "--profile" in helptext and "--shape " not in helptext


def test_design_shape_param_and_the_old_name():
    new = runner.invoke(app, ["design", "--model", "SLS", "--shape-param", "0.9", "--json"])
    old = runner.invoke(app, ["design", "--model", "SLS", "--shape", "0.9", "--json"])
    assert new.exit_code == 0 and old.exit_code == 0, (new.output, old.output)
    assert json.loads(new.stdout)["optimum"] == json.loads(old.stdout)["optimum"]
    assert "--shape is deprecated" in old.stderr and "--shape-param" in old.stderr
    res = runner.invoke(app, ["design", "--model", "MX", "--shape-param", "0.5"])
    assert res.exit_code == 1 and "omit --shape-param" in res.output, res.output


def test_library_build_no_progress_is_a_deprecated_quiet(tmp_path, monkeypatch):
    import labqc.library.builder as builder

    calls = []

    class Rep:  # what the CLI prints from the build report
        path, size_bytes, n_points, n_computed, n_reused = tmp_path / "x.h5", 1, 1, 1, 0
        n_no_rebound = n_failed = 0
        wall_time_s, backend = 0.0, "test"

    def fake_build(grid, out, **kw):
        calls.append(kw["progress"])
        return Rep()

    monkeypatch.setattr(builder, "build_library", fake_build)
    out = str(tmp_path / "x.h5")
    for args, progress, warned in ((["--no-progress"], False, True), (["--quiet"], False, False),
                                   (["-q"], False, False), ([], True, False)):
        res = runner.invoke(app, ["library", "build", "--grid", "quick", "--out", out, *args])
        assert res.exit_code == 0, (args, res.output)
        assert calls[-1] is progress, args
        assert ("--no-progress is deprecated" in res.stderr) is warned, (args, res.stderr)
    assert "--no-progress" not in runner.invoke(app, ["library", "build", "--help"]).output


@pytest.mark.parametrize("module, needle", [
    ("labqc/identify/conditions.py", "--shape {"),
    ("labqc/identify/library_id.py", "command line: --shape"),
    ("labqc/solvers/mdr.py", "(--shape sphere"),
    ("labqc/design/curves.py", "--shape/shape"),
    ("labqc/identify/relaxation.py", "--geometry sphere"),
])
def test_user_facing_messages_name_the_current_flags(module, needle):
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / module).read_text(encoding="utf-8")
    assert needle not in text, f"{module} still names the old flag ({needle!r})"


def test_simulated_profile_warning_names_the_flag_and_the_keyword():
    from labqc.identify import RigSetup
    from labqc.identify.conditions import condition_warnings

    meta = {"simulation": {"impactor": {"shape": "sphere"}, "specimen": {}}}
    out = [w for w in condition_warnings(RigSetup(), meta, what="identification")
           if "impactor" in w]
    assert out and "--profile sphere" in out[0] and "RigSetup(shape='sphere')" in out[0], out


def test_identify_relaxation_profile_and_the_old_geometry(tmp_path):
    import numpy as np

    from labqc.identify import RelaxationRecord, write_relaxation

    t = np.linspace(1.0, 600.0, 600)
    rec = write_relaxation(RelaxationRecord.from_arrays(t, np.full(t.size, 12.3),
                                                        np.full(t.size, 0.005)),
                           tmp_path / "relax.csv")
    base = ["identify-relaxation", str(rec), "--R", "0.025", "--json"]
    para = runner.invoke(app, base)
    new = runner.invoke(app, [*base, "--profile", "sphere"])
    old = runner.invoke(app, [*base, "--geometry", "sphere"])
    assert para.exit_code == new.exit_code == old.exit_code == 0, (new.output, old.output)
    Y0, Y1, Y2 = (json.loads(r.stdout)["Y"] for r in (para, new, old))
    # the exact sphere at u/R = 0.2 carries less force than Hertz's paraboloid: a higher Y
    assert Y1 == Y2 and Y1 > 1.01 * Y0, (Y0, Y1, Y2)
    assert "--geometry is deprecated" in old.stderr and new.stderr == ""


_NO_CLICK = """
import sys
sys.modules["click"] = None  # as on a minimal install: typer >= 0.2x does not install click
from labqc.cli import main
sys.argv = ["labqc", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("args, status, text", [
    (["analyse", "no-such-trace.h5"], 1, "error:"),  # bad input: one line, status 1
    (["simulate", "SRKV", "-p", "E_inf=165e3", "-p", "gamma=0.97", "-p", "tau=0.76",
      "--R", "0.025", "--M", "6.28", "--V", "0.285"], 0, "u_max"),  # a command that works
])
def test_commands_run_without_click(args, status, text):
    """The commands' error handling must not need click: typer vendors it and no longer
    installs it, and `pip install . && labqc demo` on a fresh machine failed with
    ModuleNotFoundError: click (the CI's extras had installed click)."""
    run = subprocess.run([sys.executable, "-c", _NO_CLICK, *args], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == status, run.stderr[-2000:]
    assert "Traceback" not in run.stderr and "click" not in run.stderr, run.stderr[-2000:]
    assert text in run.stdout + run.stderr
