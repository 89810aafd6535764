"""Where time goes: a profile of ``labqc demo`` and of one ``labqc identify --refine``, and
before/after figures of every skip of work a request does not need.

Run: ``python benchmarks/profile_pipeline.py [--repeats 3] [--cold-repeats 3] [--quick]
[--out benchmarks/results/profile.md]`` (about 5 minutes; ``--quick``: about 2).

What is measured (the machine is a noisy shared 2-core VM: medians, ratios from one run):

* **warm, in process**: the CLI command run through the typer app in this process after one
  warm-up run (numba kernels, library, FE compliances loaded), ``labqc demo --workers 1`` so
  that all work happens in this process. Wall time per stage, median of ``--repeats`` runs;
  then one run under cProfile with one profile per stage, for the top own-time and cumulative
  functions of each stage.
* **cold, fresh process**: the same commands as a user runs them (``labqc demo`` with its
  default workers), in a new Python process each time (this script with ``--child``), wall
  time of the whole process and per stage including **import** (any module imported for the
  first time), median of ``--cold-repeats`` runs.

Stages (innermost wins, exclusive times): import; acquisition/sim (``labqc.acquisition.
acquire``: simulated rig, sensor protocol, HDF5 writing); analysis (``labqc.signal.
analyse_impact``); identification: library (``identify_library``), refinement (``refine``);
verification (``verify`` and the QC report's overlay re-simulations); QC evaluation
(``evaluate_lot`` outside the stages above: checks, statistics, waiting for worker
processes); report/PDF (``labqc.report.write_report``); I/O (trace reading, JSON/CSV/register
writing); other (CLI, output, the rest).

Skips (before/after back-to-back in this run, each with a check that the results are
unchanged): see ``SKIPS`` below and ``benchmarks/results/profile.md``.
"""

from __future__ import annotations

import argparse
import builtins
import contextlib
import cProfile
import functools
import importlib
import io
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_PROCESS = time.perf_counter()
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

STAGE_ORDER = ("import", "acquisition/sim", "analysis", "identification: library",
               "identification: refinement", "verification", "QC evaluation", "report/PDF",
               "I/O", "other")

#: (module, attribute, stage): the functions whose time (less nested stages) is the stage's.
PATCHES = (
    ("labqc.acquisition", "acquire", "acquisition/sim"),
    ("labqc.signal", "analyse_impact", "analysis"),
    ("labqc.identify.workflow", "identify_library", "identification: library"),
    ("labqc.identify.workflow", "refine", "identification: refinement"),
    ("labqc.identify.workflow", "verify", "verification"),
    # (in process only: a patched task function cannot be pickled to a worker process)
    ("labqc.qc.evaluate", "identify_specimen", "verification"),  # its rest: the overlays
    ("labqc.qc.evaluate", "evaluate_lot", "QC evaluation"),
    ("labqc.qc.run", "evaluate_lot", "QC evaluation"),
    ("labqc.report", "write_report", "report/PDF"),
    ("labqc.io", "read_trace", "I/O"),
    ("labqc.qc.run", "atomic_write_text", "I/O"),
    ("labqc.qc.run", "write_register", "I/O"),
    ("labqc.qc.run", "read_register", "I/O"),
    ("labqc.qc.files", "atomic_write_text", "I/O"),
)


# ------------------------------------------------------------------------ stage accounting

class Stages:
    """Exclusive wall time per stage (a stack: the innermost stage gets the time), and
    optionally one cProfile profile per stage."""

    def __init__(self, profile: bool = False):
        self.times: dict[str, float] = {}
        self.stack: list[str] = ["other"]
        self.last = time.perf_counter()
        self.profiles: dict[str, cProfile.Profile] | None = {} if profile else None

    def _switch(self, to: str | None) -> None:
        now = time.perf_counter()
        top = self.stack[-1]
        self.times[top] = self.times.get(top, 0.0) + now - self.last
        self.last = now
        if self.profiles is not None:
            self.profiles.setdefault(top, cProfile.Profile()).disable()
            if to is not None:
                self.profiles.setdefault(to, cProfile.Profile()).enable()

    def push(self, stage: str) -> None:
        self._switch(stage)
        self.stack.append(stage)

    def pop(self) -> None:
        self._switch(self.stack[-2] if len(self.stack) > 1 else None)
        self.stack.pop()

    def start(self) -> None:
        self.last = time.perf_counter()
        if self.profiles is not None:
            self.profiles.setdefault("other", cProfile.Profile()).enable()

    def stop(self) -> None:
        self._switch(None)


_ACTIVE: list[Stages] = []


def _wrap(fn, stage: str):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        st = _ACTIVE[-1] if _ACTIVE else None
        if st is None:
            return fn(*args, **kwargs)
        st.push(stage)
        try:
            return fn(*args, **kwargs)
        finally:
            st.pop()

    wrapper.__wrapped_stage__ = fn
    return wrapper


def install_patches(in_process: bool = True, loaded_only: bool = False) -> None:
    """Wrap the stage functions; ``loaded_only``: only in modules already imported (a cold
    run must not import modules its command would not import)."""
    for mod, attr, stage in PATCHES:
        if not in_process and attr == "identify_specimen":
            continue
        if loaded_only:
            m = sys.modules.get(mod)
            if m is None or not hasattr(m, attr):
                continue
        else:
            m = importlib.import_module(mod)
        fn = getattr(m, attr)
        if not hasattr(fn, "__wrapped_stage__"):
            setattr(m, attr, _wrap(fn, stage))


def install_import_hook() -> None:
    """Time spent importing a module for the first time goes to the "import" stage; the
    stage functions are wrapped as their modules arrive."""
    orig = builtins.__import__

    def hooked(name, globals=None, locals=None, fromlist=(), level=0):
        st = _ACTIVE[-1] if _ACTIVE else None
        if st is None or level or name in sys.modules or st.stack[-1] == "import":
            return orig(name, globals, locals, fromlist, level)
        st.push("import")
        try:
            return orig(name, globals, locals, fromlist, level)
        finally:
            st.pop()
            if st.stack[-1] != "import" and name.startswith("labqc"):
                install_patches(in_process=False, loaded_only=True)

    builtins.__import__ = hooked


def _invoke(args: list[str]) -> str:
    from labqc.cli import app

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            app(args, standalone_mode=False, prog_name="labqc")
        except SystemExit as exc:
            if exc.code:
                raise RuntimeError(f"labqc {' '.join(args)} failed: {err.getvalue()}"
                                   ) from None
    return out.getvalue()


def run_cli(args: list[str], stages: Stages | None = None) -> tuple[float, str]:
    """Run ``labqc ARGS`` through the typer app in this process; (wall time, stdout)."""
    if stages is not None:
        _ACTIVE.append(stages)
        stages.start()
    t0 = time.perf_counter()
    try:
        out = _invoke(args)
    finally:
        wall = time.perf_counter() - t0
        if stages is not None:
            stages.stop()
            _ACTIVE.pop()
    return wall, out


# ------------------------------------------------------------------------ the two requests

def demo_args(folder: Path, workers: int | None) -> list[str]:
    a = ["demo", "--out", str(folder)]
    return a + (["--workers", str(workers)] if workers else [])


def identify_args(trace: Path) -> list[str]:
    return ["identify", str(trace), "--model", "SRKV", "--Y", "165e3", "--refine", "--json"]


def child_main(name: str, args: list[str], out_json: str, setup: str | None) -> None:
    """Fresh process: time one CLI command per stage, including imports."""
    if setup == "import-matplotlib":  # the old run without the skip: matplotlib imported
        import matplotlib  # noqa: F401
    elif setup == "cold-workers":
        import labqc.qc.tasks as tasks

        tasks.WARM_START_WORKERS = False
    install_import_hook()
    st = Stages()
    _ACTIVE.append(st)
    st.start()
    t0 = time.perf_counter()
    _invoke(args)
    st.stop()
    wall = time.perf_counter() - t0
    res = {"name": name, "wall_s": wall, "since_start_s": time.perf_counter() - T_PROCESS,
           "stages": st.times,
           "matplotlib_imported": "matplotlib" in sys.modules}
    Path(out_json).write_text(json.dumps(res))


def cold(name: str, args: list[str], repeats: int, setup: str | None = None,
         cwd: Path | None = None) -> dict:
    """Median wall time of a fresh process running ``labqc ARGS`` and its stage times."""
    runs = []
    for _ in range(repeats):
        with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
            out = f.name
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", name, "--child-out",
               out] + (["--child-setup", setup] if setup else []) + ["--"] + args
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=cwd, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        r = json.loads(Path(out).read_text())
        os.unlink(out)
        r["process_s"] = wall
        runs.append(r)
    med = statistics.median(r["process_s"] for r in runs)
    stages = {k: statistics.median(r["stages"].get(k, 0.0) for r in runs)
              for k in {k for r in runs for k in r["stages"]}}
    return {"name": name, "process_s": med, "all_s": [r["process_s"] for r in runs],
            "stages": stages, "matplotlib_imported": runs[0]["matplotlib_imported"]}


def cold_interleaved(runs: list[tuple[str, list[str], str | None]], repeats: int) -> list[dict]:
    """:func:`cold` for several commands, run round-robin (before, after, before, ...), so
    that the machine's load drifts hit them alike."""
    got: list[list[dict]] = [[] for _ in runs]
    for _ in range(repeats):
        for k, (name, args, setup) in enumerate(runs):
            got[k].append(cold(name, args, 1, setup=setup))
    out = []
    for rs in got:
        out.append({"name": rs[0]["name"],
                    "process_s": statistics.median(r["process_s"] for r in rs),
                    "all_s": [r["process_s"] for r in rs],
                    "stages": {k: statistics.median(r["stages"].get(k, 0.0) for r in rs)
                               for k in {k for r in rs for k in r["stages"]}},
                    "matplotlib_imported": rs[0]["matplotlib_imported"]})
    return out


def warm(args: list[str], repeats: int) -> dict:
    """Median per-stage wall time of warm in-process runs, then one profiled run."""
    install_patches()
    run_cli(args)  # warm-up
    walls, per = [], []
    for _ in range(repeats):
        st = Stages()
        wall, _ = run_cli(args, st)
        walls.append(wall)
        per.append(st.times)
    stages = {k: statistics.median(p.get(k, 0.0) for p in per)
              for k in {k for p in per for k in p}}
    st = Stages(profile=True)
    wall_prof, _ = run_cli(args, st)
    return {"wall_s": statistics.median(walls), "all_s": walls, "stages": stages,
            "profiled_wall_s": wall_prof, "profiles": st.profiles}


def _fname(key) -> str:
    file, line, func = key
    p = Path(file)
    for base in (ROOT, Path(sys.prefix)):
        with contextlib.suppress(ValueError):
            p = p.relative_to(base)
            break
    s = str(p)
    if "site-packages/" in s:
        s = s.split("site-packages/", 1)[1]
    return f"{s}:{line}({func})" if line else func


def top_functions(profiles: dict, n_own: int = 4, n_cum: int = 3) -> dict[str, dict]:
    """Per stage: the top own-time functions and the top labqc cumulative entries."""
    out = {}
    for stage, prof in profiles.items():
        try:
            ps = pstats.Stats(prof)
        except TypeError:  # a profile that never ran
            continue
        rows = ps.stats  # key -> (cc, nc, tt, ct, callers)
        total = sum(v[2] for v in rows.values())
        own = sorted(rows.items(), key=lambda kv: -kv[1][2])[:n_own]
        cum = sorted(((k, v) for k, v in rows.items() if "/labqc/" in k[0]
                      or "/drivers/" in k[0]), key=lambda kv: -kv[1][3])[:n_cum]
        out[stage] = {"total_s": total,
                      "own": [(_fname(k), v[2], v[1]) for k, v in own],
                      "cum": [(_fname(k), v[3], v[1]) for k, v in cum]}
    return out


# ------------------------------------------------------------------------------ skips

def _best(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _pair(before, after, repeats: int) -> tuple[float, float]:
    """Medians of ``before()`` and ``after()`` timed alternately."""
    tb, ta = [], []
    for _ in range(repeats):
        for fn, ts in ((before, tb), (after, ta)):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return statistics.median(tb), statistics.median(ta)


def _strip_times(x):
    """A JSON result without the keys that hold wall times, dates or the process layout."""
    if isinstance(x, dict):
        return {k: _strip_times(v) for k, v in x.items()
                if not (k.endswith("_s") or k in ("timing", "timing_s", "created_utc",
                                                   "backend", "workers", "command",
                                                   "outputs", "report"))}
    if isinstance(x, list):
        return [_strip_times(v) for v in x]
    return x


def skip_hic(lot: Path, repeats: int) -> dict:
    """Force peak and HIC only at the chosen smoothing window, not at every candidate."""
    import labqc.signal.kinematics as kin
    from labqc.calibration import load_rig
    from labqc.io import read_trace
    from labqc.signal import RigParams, analyse_impact

    traces = [read_trace(p) for p in sorted(lot.glob("*.h5"))]
    rig = RigParams.from_calibration(load_rig(lot.parent / "rig-reference.toml"))
    orig = kin._features

    def before_features(*a, **k):  # the old work: every window computed force peak and HIC
        return orig(*a, **{**k, "arrays": True})

    def run_all():
        return [analyse_impact(tr, rig).summary() for tr in traces]

    def run_before():
        kin._features = before_features
        try:
            return run_all()
        finally:
            kin._features = orig

    after_res = run_all()
    before_res = run_before()
    before, after = _pair(run_before, run_all, repeats)
    n = len(traces)
    return {"skip": "force peak and HIC at the chosen smoothing window only (analysis)",
            "before": before / n, "after": after / n, "unit": "s per trace",
            "same": json.dumps(before_res, default=str) == json.dumps(after_res, default=str),
            "how": f"analyse_impact on the {n} demo traces, median of {repeats} "
                   f"alternating runs; before = every window computing them again"}


def skip_overlays(lot: Path, spec: Path, repeats: int) -> dict:
    """The QC overlays reuse the verification's re-simulations."""
    import labqc.qc.tasks as tasks
    import labqc.solvers as solvers
    from labqc.qc import evaluate_lot

    count = {"n": 0}
    orig_sim = solvers.simulate

    def counting(*a, **k):
        count["n"] += 1
        return orig_sim(*a, **k)

    def run():
        return evaluate_lot(lot, spec, workers=1)

    def ident_times():
        tb, ta = [], []
        for _ in range(repeats):
            for flag, ts in ((False, tb), (True, ta)):
                tasks.REUSE_VERIFICATION_SIMULATIONS = flag
                ts.append(run().provenance["timing"]["identification_s"])
        tasks.REUSE_VERIFICATION_SIMULATIONS = True
        return statistics.median(tb), statistics.median(ta)

    try:
        solvers.simulate = counting
        tasks.REUSE_VERIFICATION_SIMULATIONS = False
        count["n"] = 0
        r_before = run()
        n_before = count["n"]
        tasks.REUSE_VERIFICATION_SIMULATIONS = True
        count["n"] = 0
        r_after = run()
        n_after = count["n"]
    finally:
        solvers.simulate = orig_sim
    t_before, t_after = ident_times()
    same = (json.dumps(_strip_times(r_before.summary()), default=str)
            == json.dumps(_strip_times(r_after.summary()), default=str))
    ov = [[{k: (list(v) if hasattr(v, "tolist") else v) for k, v in o.items()}
           for o in s.overlays] for s in r_before.specimens]
    ov2 = [[{k: (list(v) if hasattr(v, "tolist") else v) for k, v in o.items()}
            for o in s.overlays] for s in r_after.specimens]
    return {"skip": "QC overlays reuse the verification's re-simulations (identification "
                    "stage of evaluate_lot)",
            "before": t_before, "after": t_after, "unit": "s per lot (3 specimens, 9 impacts)",
            "same": same and json.dumps(ov, default=str) == json.dumps(ov2, default=str),
            "how": f"evaluate_lot of the demo lot, workers=1, median of {repeats} "
                   f"alternating runs; "
                   f"simulate() calls {n_before} -> {n_after}"}


def skip_matplotlib(lot: Path, spec: Path, repeats: int, tmp: Path) -> dict:
    """``labqc qc --no-pdf`` does not import matplotlib (provenance versions from metadata)."""
    args = ["qc", str(lot), "--spec", str(spec), "--out", str(tmp / "nopdf.pdf"), "--no-pdf",
            "--register", "none", "--workers", "1", "--json"]
    b, a = cold_interleaved([("qc --no-pdf (matplotlib imported)", args, "import-matplotlib"),
                             ("qc --no-pdf", args, None)], repeats)
    # the skipped work itself, without the noise of a whole run: software_versions() in a
    # fresh process that has imported what a QC run has, with (before) and without (after)
    # the matplotlib import the old version did
    pre = ("import time, numpy, scipy, numba, h5py, labqc.qc.evaluate as e; "
           "t = time.perf_counter(); ")
    code_b = pre + "import matplotlib; e.software_versions(); print(time.perf_counter() - t)"
    code_a = pre + "e.software_versions(); print(time.perf_counter() - t)"
    tb, ta = [], []
    for _ in range(max(5, repeats)):
        for code, ts in ((code_b, tb), (code_a, ta)):
            ts.append(float(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                           text=True, check=True).stdout))
    imp_b, imp_a = statistics.median(tb), statistics.median(ta)
    # the old and new versions dictionaries agree
    from labqc.qc.evaluate import software_versions

    new = software_versions()
    import matplotlib  # noqa: F401  (the old code imported it)

    old = {k: str(getattr(sys.modules[k], "__version__", "?")) if k in sys.modules else None
           for k in new if k not in ("labqc", "python")}
    same = all(old[k] == new[k] for k in old)
    return {"skip": "no matplotlib import in runs without the PDF (software_versions() of "
                    "qc --no-pdf --json)",
            "before": imp_b, "after": imp_a, "unit": "s per process",
            "same": same and not a["matplotlib_imported"],
            "how": f"software_versions() in a fresh process (numpy, scipy, numba, h5py "
                   f"imported), median of {max(5, repeats)} alternating; before = with the "
                   f"matplotlib import the old version did. Whole `qc --no-pdf --json` "
                   f"process: {b['process_s']:.2f} s before, {a['process_s']:.2f} s after "
                   f"(median of {repeats}; the difference is within this machine's noise); "
                   f"matplotlib imported after: {a['matplotlib_imported']}"}


def skip_cold_workers(lot: Path, spec: Path, repeats: int, tmp: Path) -> dict:
    """Forked QC workers start warm: the parent loads kernels and library before forking."""
    def args(w):
        return ["qc", str(lot), "--spec", str(spec), "--out", str(tmp / f"w{w}.pdf"),
                "--no-pdf", "--register", "none", "--workers", str(w), "--json"]

    b, a, s = cold_interleaved([("qc --workers 2 (cold workers)", args(2), "cold-workers"),
                                ("qc --workers 2", args(2), None),
                                ("qc --workers 1", args(1), None)], repeats)
    r1 = json.loads((tmp / "w1.json").read_text())
    r2 = json.loads((tmp / "w2.json").read_text())
    return {"skip": "warm-started worker processes (qc --no-pdf --json, 2 workers, 9 traces)",
            "before": b["process_s"], "after": a["process_s"], "unit": "s per process",
            "same": _strip_times(r1) == _strip_times(r2),
            "how": f"fresh process each, median of {repeats} round-robin; the same run in this "
                   f"process "
                   f"(--workers 1): {s['process_s']:.2f} s; all runs [s]: before "
                   f"{_fmt_list(b['all_s'])}, after {_fmt_list(a['all_s'])}, serial "
                   f"{_fmt_list(s['all_s'])}"}


def _fmt_list(xs) -> str:
    return ", ".join(f"{x:.2f}" for x in xs)


def shown_halfspace(repeats: int) -> dict:
    """Already there: the half-space solver when the finite-size effect is below tol."""
    from labqc.materials import SRKV
    from labqc.solvers import Impactor, Specimen, simulate
    from labqc.solvers.layer import simulate_layer

    mat = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    spec = Specimen(thickness=0.4, radius=1.6)
    tol = 0.03  # the block's finite-size effect is ~0.026: below 0.03, far above 1e-3
    r = simulate(mat, imp, spec, tol=tol)
    simulate_layer(mat, imp, spec, tol=tol)
    fe = _best(lambda: simulate_layer(mat, imp, spec, tol=tol), repeats)
    hs = _best(lambda: simulate(mat, imp, spec, tol=tol), repeats)
    eps = r.settings.get("finite_size_effect")
    return {"skip": "half-space solver when the finite-size effect < tol (already in "
                    "labqc/solvers/impact.py)",
            "before": fe, "after": hs, "unit": "s per impact", "same": None,
            "how": f"400 mm x 1.6 m block, tol {tol:g}: simulate() chose "
                   f"{r.settings.get('solver_choice', r.solver)!r}; before = the FE model "
                   f"(simulate_layer) on the same block; median of {repeats}. The estimate "
                   f"falls only as ~1/H ({eps:.2g} here), so at tol 1e-3 the FE model runs "
                   f"for any block under ~10 m: this skip rarely applies to real specimens"}


def shown_fe_cache() -> dict:
    """Already there: FE compliances cached on disk and in memory (labqc/fe)."""
    code = ("import time; t=time.perf_counter(); from labqc.fe.compliance import "
            "surface_compliance as s; t1=time.perf_counter(); s(0.15,0.1,0.0,'bonded',0.02); "
            "t2=time.perf_counter(); s(0.15,0.1,0.0,'bonded',0.02); t3=time.perf_counter(); "
            "s(0.15,0.1,0.0,'bonded',0.02,cache=False); t4=time.perf_counter(); "
            "print(t2-t1, t3-t2, t4-t3)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    disk, memo, build = (float(x) for x in out)
    return {"skip": "FE surface compliance from the disk cache / in-process memo (already "
                    "in labqc/fe/compliance.py)",
            "before": build, "after": disk, "unit": "s per geometry", "same": None,
            "how": f"100 mm x 150 mm bonded block, zone 20 mm, fresh process: first call "
                   f"(disk cache) {disk:.4f} s, second call (memo) "
                   f"{1e3 * memo:.2f} ms, rebuilt with cache=False (warm) {build:.3f} s"}


def shown_help(repeats: int) -> dict:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "labqc.cli", "--help"], check=True,
                       stdout=subprocess.DEVNULL)
        ts.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(repeats):
        subprocess.run([sys.executable, "-c", "pass"], check=True)
    bare = (time.perf_counter() - t0) / repeats
    code = ("import sys, labqc.cli; print([m for m in ('numpy', 'scipy', 'numba', 'h5py', "
            "'matplotlib', 'dask') if m in sys.modules])")
    heavy = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.strip()
    return {"skip": "lazy imports: `labqc --help` (already in labqc/cli/)",
            "before": None, "after": statistics.median(ts), "unit": "s per process",
            "same": heavy == "[]",
            "how": f"median of {repeats}; bare `python -c pass` {bare:.3f} s; heavy modules "
                   f"imported by `import labqc.cli`: {heavy}"}


def not_skipped_window(lot: Path, repeats: int) -> dict:
    """Not skipped: the automatic window choice (its cost and why it stays)."""
    from labqc.calibration import load_rig
    from labqc.io import read_trace
    from labqc.signal import RigParams, analyse_impact

    traces = [read_trace(p) for p in sorted(lot.glob("*.h5"))]
    rig = RigParams.from_calibration(load_rig(lot.parent / "rig-reference.toml"))
    auto = [analyse_impact(tr, rig) for tr in traces]
    auto_t, fixed_t = _pair(lambda: [analyse_impact(tr, rig) for tr in traces],
                            lambda: [analyse_impact(tr, rig, window=k.window)
                                     for tr, k in zip(traces, auto, strict=True)], repeats)
    other = [analyse_impact(tr, rig, window=k.window + 4) for tr, k in zip(traces, auto,
                                                                           strict=True)]
    du = max(abs(o.u_max / k.u_max - 1) for o, k in zip(other, auto, strict=True))
    n = len(traces)
    return {"skip": "NOT skipped: the automatic (acceleration-driven) window choice",
            "before": auto_t / n, "after": fixed_t / n, "unit": "s per trace", "same": None,
            "how": f"before = automatic window, after = the same window given (no candidate "
                   f"loop), median of {repeats} alternating. Whatever it saves, the "
                   f"window is chosen by the deceleration's bias/noise balance and u_max "
                   f"depends on it (window + 4 samples changes u_max by up to "
                   f"{100 * du:.2f} %), so a u_max/v_final-only request cannot skip it "
                   f"without changing u_max"}


# ------------------------------------------------------------------------------ report

def _stage_table(warm_r: dict, cold_r: dict) -> list[str]:
    lines = ["| stage | warm, in process [s] | share | cold, fresh process [s] | share |",
             "|---|---|---|---|---|"]
    wt = sum(warm_r["stages"].values())
    ct = sum(cold_r["stages"].values())
    for k in STAGE_ORDER:
        w, c = warm_r["stages"].get(k, 0.0), cold_r["stages"].get(k, 0.0)
        if w < 5e-4 and c < 5e-4:
            continue
        lines.append(f"| {k} | {w:.3f} | {100 * w / wt:.0f} % | {c:.3f} | "
                     f"{100 * c / ct:.0f} % |")
    lines.append(f"| **total** | **{warm_r['wall_s']:.2f}** | | **{cold_r['process_s']:.2f}** "
                 f"(process) | |")
    return lines


def _top_lines(tops: dict, limit_stages: int = 8) -> list[str]:
    lines = ["| stage | top own time (profiled run) | top labqc cumulative |", "|---|---|---|"]
    order = sorted(tops.items(), key=lambda kv: -kv[1]["total_s"])[:limit_stages]
    for stage, t in order:
        if t["total_s"] < 1e-3:
            continue
        own = "; ".join(f"`{f}` {s:.3f} s ({n})" for f, s, n in t["own"])
        cum = "; ".join(f"`{f}` {s:.3f} s ({n})" for f, s, n in t["cum"]) or "-"
        lines.append(f"| {stage} ({t['total_s']:.2f} s own) | {own} | {cum} |")
    return lines


def _skip_table(skips: list[dict]) -> list[str]:
    lines = ["| skip | before | after | saving | results unchanged | how measured |",
             "|---|---|---|---|---|---|"]
    for s in skips:
        b, a = s["before"], s["after"]
        if b is not None and a is not None and b > 0:
            sav = f"{b - a:+.3g} {s['unit'].split(' per')[0]} ({100 * (b - a) / b:.0f} %)"
            bs = f"{b:.4g} {s['unit']}"
        else:
            sav, bs = "-", "-"
        same = {True: "yes", False: "**NO**", None: "n/a"}[s["same"]]
        lines.append(f"| {s['skip']} | {bs} | {a:.4g} {s['unit']} | {sav} | {same} | "
                     f"{s['how']} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cold-repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer repeats (2 warm, 1 cold)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "profile.md"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--child-out", help=argparse.SUPPRESS)
    ap.add_argument("--child-setup", help=argparse.SUPPRESS)
    ap.add_argument("rest", nargs="*", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child_main(a.child, a.rest, a.child_out, a.child_setup)
        return
    if a.quick:
        a.repeats, a.cold_repeats = 2, 1
    from _machine import machine

    mline = machine("scipy", "numba", "h5py", "matplotlib")
    print(mline, flush=True)
    with tempfile.TemporaryDirectory(prefix="labqc-profile-") as td:
        tmp = Path(td)
        # --- labqc demo
        print("demo: cold (fresh processes, default workers) ...", flush=True)
        demo_cold = cold("labqc demo", demo_args(tmp / "cold", None), a.cold_repeats)
        print(f"  {demo_cold['process_s']:.2f} s", flush=True)
        print("demo: warm in process (--workers 1) ...", flush=True)
        demo_warm = warm(demo_args(tmp / "warm", 1), a.repeats)
        print(f"  {demo_warm['wall_s']:.2f} s", flush=True)
        lot, spec = tmp / "warm" / "lot-DEMO-001", tmp / "warm" / "sylomer-sr110d.toml"
        trace = lot / "S1_1.h5"
        # --- labqc identify --refine
        print("identify --refine: cold ...", flush=True)
        id_cold = cold("labqc identify --refine", identify_args(trace), a.cold_repeats)
        print(f"  {id_cold['process_s']:.2f} s", flush=True)
        print("identify --refine: warm ...", flush=True)
        id_warm = warm(identify_args(trace), a.repeats)
        print(f"  {id_warm['wall_s']:.2f} s", flush=True)
        # --- skips
        print("skips ...", flush=True)
        skips = [skip_hic(lot, max(5, a.repeats)), skip_overlays(lot, spec, a.repeats),
                 skip_matplotlib(lot, spec, a.cold_repeats, tmp),
                 skip_cold_workers(lot, spec, a.cold_repeats, tmp),
                 shown_halfspace(max(5, a.repeats)), shown_fe_cache(),
                 shown_help(max(5, a.repeats)), not_skipped_window(lot, max(5, a.repeats))]
        for s in skips:
            print(f"  {s['skip']}: {s['before']} -> {s['after']} {s['unit']} same={s['same']}",
                  flush=True)
        # the demo's cold run without the warm-started workers, for the record
        demo_cold_before, demo_cold2, demo_serial = cold_interleaved(
            [("labqc demo (cold workers)", demo_args(tmp / "cold2", None), "cold-workers"),
             ("labqc demo", demo_args(tmp / "cold", None), None),
             ("labqc demo --workers 1", demo_args(tmp / "cold3", 1), None)], a.cold_repeats)
    lines = ["# Where time goes (benchmarks/profile_pipeline.py)", "", mline, "",
             f"Warm: median of {a.repeats} in-process runs after a warm-up; cold: median of "
             f"{a.cold_repeats} fresh processes. Stage times are exclusive (nested stages "
             "subtracted). Profiled runs are slower than the timed ones (cProfile overhead).",
             "", "## labqc demo", "",
             "Warm in process: `labqc demo --workers 1` (all work in this process). Cold: "
             "`labqc demo` as a user runs it (default workers: the QC analysis and "
             "identification run in worker processes, so their time shows as "
             "\"QC evaluation\" in the parent).", ""]
    lines += _stage_table(demo_warm, demo_cold)
    lines += ["", f"Cold `labqc demo` without the warm-started workers (before): "
                  f"{demo_cold_before['process_s']:.2f} s; with them (after): "
                  f"{demo_cold2['process_s']:.2f} s; `--workers 1`: "
                  f"{demo_serial['process_s']:.2f} s (all runs [s]: before "
                  f"{_fmt_list(demo_cold_before['all_s'])}; after "
                  f"{_fmt_list(demo_cold2['all_s'])}; serial {_fmt_list(demo_serial['all_s'])}; "
                  "round-robin).",
              "", f"Top costs, profiled warm run ({demo_warm['profiled_wall_s']:.2f} s; own "
                  "time per stage; (n) = calls):", ""]
    lines += _top_lines(top_functions(demo_warm["profiles"]))
    lines += ["", "## labqc identify TRACE --model SRKV --Y 165e3 --refine --json", "",
              "TRACE: the demo's S1_1.h5 (simulated rig, 100 mm block: FE model).", ""]
    lines += _stage_table(id_warm, id_cold)
    lines += ["", f"Top costs, profiled warm run ({id_warm['profiled_wall_s']:.2f} s):", ""]
    lines += _top_lines(top_functions(id_warm["profiles"]))
    lines += ["", "## Skips: before / after", ""]
    lines += _skip_table(skips)
    lines.append("")
    text = "\n".join(lines)
    print(text)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
    if any(s["same"] is False for s in skips):
        print("WARNING: a skip changed a result (see the table)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
