"""labqc.library builder and file format: local/Dask builds, resume, finite-specimen tables,
lookups on a freshly built tiny library, the CLI."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.library import BuildSettings, build_library, load_library
from labqc.library import builder as B
from labqc.library.grid import Axis, GridSpec, TableSpec, pi_axis
from labqc.library.groups import RESPONSES, elastic_scales, material_for, pi_groups
from labqc.library.store import SCHEMA_VERSION, read_library
from labqc.solvers import Impactor, Specimen, simulate
from tests.processes import alive as _alive
from tests.processes import children as _children

TOL = 1e-3


def tiny_grid(tol=TOL) -> GridSpec:
    return GridSpec("tiny", (
        TableSpec("MX", "halfspace", (pi_axis(4, -1.0, 1.5),), tol),
        TableSpec("SRKV", "halfspace", (Axis("shape", (0.5, 0.8, 0.9, 0.97), "log1m"),
                                        pi_axis(3, -1.0, 2.0)), tol),
        TableSpec("LOG", "halfspace", (Axis("shape", (1.0, 5.0, 25.0, 100.0), "log10"),
                                       pi_axis(3, -2.0, 2.0)), tol),
    ))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("lib") / "tiny.h5"
    rep = build_library(tiny_grid(), path, workers=2, progress=False)
    return path, rep


def _direct(model, shape, pi, tol=TOL):
    s = BuildSettings()
    m = material_for(model, shape, pi, R=s.R, M=s.M, V=s.V, E_ref=s.E_ref)
    return simulate(m, Impactor(R=s.R, M=s.M, V=s.V), tol=tol)


# ---------------------------------------------------------------------------------------------
def test_file_schema_units_and_provenance(tiny):
    path, rep = tiny
    assert rep.n_points == tiny_grid().size and rep.n_computed == rep.n_points
    assert rep.n_no_rebound > 0, "the MX table reaches below the no-rebound limit"
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "labqc-master-curves"
        assert int(f.attrs["schema_version"]) == SCHEMA_VERSION
        for key in ("labqc_version", "created_utc", "build_wall_time_s", "build_compute_time_s",
                    "grid_json", "settings_json", "numpy_version", "build_backend"):
            assert key in f.attrs, key
        assert json.loads(f.attrs["settings_json"])["R"] == 0.025
        g = f["tables/halfspace/SRKV"]
        assert list(g.attrs["axes"]) == ["shape", "Pi_tau_theta"]
        assert g.attrs["shape_key"] == "gamma" and g.attrs["modulus_key"] == "E_inf"
        assert g["axes/Pi_tau_theta"].attrs["coordinate"] == "log10"
        for name in RESPONSES:
            d = g["responses"][name]
            assert d.shape == (4, 10) and d.attrs["units"] == "1" and d.attrs["definition"]
            assert g["error"][name].shape == (3, 9)
        assert g["status"].dtype == np.int8 and "wall_time_s" in g["diagnostics"]


def test_nodes_hold_the_direct_simulation_bit_for_bit(tiny):
    lf = read_library(tiny[0])
    t = lf.tables["halfspace/LOG"]
    for i, j in ((0, 0), (2, 5), (3, 12)):
        lam = t.spec.axes[0].values[i]
        pi = t.spec.axes[1].values[j]
        r = _direct("LOG", lam, pi)
        for k in RESPONSES:
            assert t.responses[k][i, j] == r.pi[k], (k, lam, pi)


def test_lookup_at_nodes_and_between(tiny):
    lib = load_library(tiny[0])
    t = lib.table("SRKV")
    g, x = t.spec.axes[0].array, t.spec.axes[1].array
    G, X = np.meshgrid(g, x, indexing="ij")
    r = lib.lookup("SRKV", shape=G, Pi_tau_theta=X)
    for k in RESPONSES:
        np.testing.assert_allclose(r[k], t.responses[k], rtol=1e-13,
                                   err_msg=f"lookup at the nodes returns them ({k}, 1e-13)")
    assert r["Pi_u"].shape == G.shape and np.all(r["status"] == "ok")
    # off-grid, against direct simulation, within the reported error estimate
    for gam, pi in ((0.85, 2.0), (0.93, 20.0), (0.6, 0.3)):
        q = lib.lookup("SRKV", shape=gam, Pi_tau_theta=pi)
        d = _direct("SRKV", gam, pi).pi
        for k in ("Pi_u", "Pi_rest", "Pi_a"):
            assert abs(q[k] - d[k]) <= q["error"][k], (k, gam, pi, q[k], d[k], q["error"][k])
        assert isinstance(q["Pi_u"], float) and q["status"] == "ok"
    assert r["Pi_theta_tu"] == pytest.approx(1 / r["t_u_theta"])


def test_lookup_errors_name_the_range(tiny):
    lib = load_library(tiny[0])
    with pytest.raises(LabqcError, match=r"Pi_tau_theta = 1000 is outside the library range "
                                         r"\[0.1, 100\] of the halfspace table of SRKV"):
        lib.lookup("SRKV", shape=0.9, Pi_tau_theta=[1.0, 1e3])
    with pytest.raises(LabqcError, match=r"gamma = 0.3 is outside the library range \[0.5, 0.97\]"):
        lib.lookup("SRKV", shape=0.3, Pi_tau_theta=1.0)
    with pytest.raises(LabqcError, match="needs shape="):
        lib.lookup("LOG", Pi_tau_theta=1.0)
    with pytest.raises(LabqcError, match="no half-space table for SLS"):
        lib.lookup("SLS", shape=0.5, Pi_tau_theta=1.0)
    with pytest.raises(LabqcError, match=r"no finite-specimen \(chi > 0\) table for SRKV"):
        lib.lookup("SRKV", shape=0.9, Pi_tau_theta=1.0, chi=0.3)
    with pytest.raises(LabqcError, match="unknown model"):
        lib.lookup("XYZ", Pi_tau_theta=1.0)


def test_no_rebound_points_are_stored_and_reported(tiny):
    lib = load_library(tiny[0])
    t = lib.table("MX")
    assert np.all(t.status[:2] == 1) and np.all(np.isnan(t.responses["Pi_u"][:2]))
    assert all("rebound" in m for m in t.messages.values())
    lo, hi = float(t.rebound_limit_lower), float(t.rebound_limit)
    assert 0.15 < lo < hi < 0.3 and hi / lo <= 1 + 3.1e-3
    # the bracket is real: a rebound just above it, none just below
    assert _direct("MX", None, hi * 1.001).v_final > 0
    from labqc.errors import SimulationError

    with pytest.raises(SimulationError, match="rebound"):
        _direct("MX", None, lo / 1.001)
    r = lib.lookup("MX", Pi_tau_theta=[0.12, lo * 0.99, 0.5 * (hi + 0.316), 1.0])
    assert list(r["status"]) == ["no rebound", "no rebound", "near no-rebound limit", "ok"]
    assert np.isnan(r["Pi_u"][:3]).all() and np.isfinite(r["Pi_u"][3])
    assert r["rebound_limit"][0] == pytest.approx(hi)


def test_inverse_finds_every_root(tiny):
    lib = load_library(tiny[0])
    # a LOG restitution curve has a minimum: a value above it has two Pi_tau_theta roots
    roots = lib.inverse("LOG", "Pi_rest", 0.6, shape=5.0)
    assert roots.size == 2 and roots[0] < roots[1]
    for p in roots:
        assert lib.lookup("LOG", shape=5.0, Pi_tau_theta=p)["Pi_rest"] == pytest.approx(0.6,
                                                                                       abs=1e-9)
    assert lib.inverse("LOG", "Pi_rest", 0.01, shape=5.0).size == 0  # below the minimum
    assert lib.inverse("SRKV", "Pi_u", 0.7, shape=0.9).size == 1     # Pi_u is monotone
    sols = lib.solve("SRKV", {"Pi_u": 0.6, "Pi_rest": 0.55})
    assert sols, "the SRKV chart has a (gamma, Pi) pair for this point"
    for s in sols:
        r = lib.lookup("SRKV", shape=s["shape"], Pi_tau_theta=s["Pi_tau_theta"])
        assert r["Pi_u"] == pytest.approx(0.6, abs=1e-7)
        assert r["Pi_rest"] == pytest.approx(0.55, abs=1e-7)
    with pytest.raises(LabqcError, match="unknown response"):
        lib.inverse("LOG", "Pi_x", 0.5, shape=5.0)


# ---------------------------------------------------------------------------------------------
def test_interrupted_build_resumes_without_recomputing(tmp_path, monkeypatch):
    grid = GridSpec("resume", (TableSpec("SRKV", "halfspace", (
        Axis("shape", (0.5, 0.9), "log1m"), pi_axis(2, -1.0, 2.0)), TOL),))
    out = tmp_path / "r.h5"
    with pytest.raises(KeyboardInterrupt):
        build_library(grid, out, workers=1, progress=False, stop_after=5,
                      settings=BuildSettings(batch_size=2))
    ck = tmp_path / ("r.h5" + B.CHECKPOINT_SUFFIX)
    done = [json.loads(line) for line in ck.read_text().splitlines()[1:]]
    n_done = sum(1 for r in done if r["kind"] == "point")
    assert n_done >= 5 and not out.exists()

    calls = []
    real = B.simulate

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(B, "simulate", counting)
    rep = build_library(grid, out, workers=1, progress=False,
                        settings=BuildSettings(batch_size=2))
    assert len(calls) == grid.size - n_done, "finished points must not be recomputed"
    assert rep.n_reused == n_done and rep.n_computed == grid.size - n_done
    assert not ck.exists(), "the checkpoint is removed after success"
    # the resumed file equals an uninterrupted build
    monkeypatch.setattr(B, "simulate", real)
    ref = build_library(grid, tmp_path / "ref.h5", workers=1, progress=False,
                        settings=BuildSettings(batch_size=2))
    a, b = read_library(rep.path).tables, read_library(ref.path).tables
    for k in RESPONSES:
        np.testing.assert_array_equal(a["halfspace/SRKV"].responses[k],
                                      b["halfspace/SRKV"].responses[k])
    assert read_library(rep.path).attrs["build_sessions"] == 2


def test_killed_build_process_resumes(tmp_path, monkeypatch):
    """A build killed by SIGKILL (possibly mid-line) resumes from its checkpoint, and its
    worker processes do not compute on as orphans."""
    out = tmp_path / "k.h5"
    script = textwrap.dedent(f"""
        from labqc.library import build_library, BuildSettings
        from labqc.library.grid import Axis, GridSpec, TableSpec, pi_axis
        grid = GridSpec("kill", (TableSpec("LOG", "halfspace", (
            Axis("shape", (1.0, 3.0, 10.0, 30.0), "log10"), pi_axis(8, -2.0, 2.0)), 3e-5),))
        build_library(grid, {str(out)!r}, workers=2, progress=False,
                      settings=BuildSettings(batch_size=4))
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    ck = tmp_path / ("k.h5" + B.CHECKPOINT_SUFFIX)
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        if ck.exists() and ck.read_text().count('"kind": "point"') >= 24:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    linux = sys.platform.startswith("linux") and os.path.isdir("/proc")
    workers = _children(proc.pid) if linux else []
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if linux:
        assert proc.returncode == -signal.SIGKILL, "the build finished before it was killed"
        assert len(workers) == 2, f"expected the 2 pool workers, found {workers}"
        t_end = time.monotonic() + 10.0
        while any(_alive(p) for p in workers) and time.monotonic() < t_end:
            time.sleep(0.05)
        left = [p for p in workers if _alive(p)]
        for p in left:  # do not leave them to the rest of the suite
            os.kill(p, signal.SIGKILL)
        assert not left, f"worker processes {left} outlived the killed build by 10 s"
    assert not out.exists(), "killed before the end: no library file"
    lines = ck.read_text().splitlines()
    n_done = 0
    for line in lines[1:]:
        try:
            n_done += json.loads(line)["kind"] == "point"
        except json.JSONDecodeError:
            pass  # a line cut by the kill
    assert n_done >= 24
    calls = []
    real = B.simulate
    monkeypatch.setattr(B, "simulate", lambda *a, **k: calls.append(1) or real(*a, **k))
    grid = GridSpec("kill", (TableSpec("LOG", "halfspace", (
        Axis("shape", (1.0, 3.0, 10.0, 30.0), "log10"), pi_axis(8, -2.0, 2.0)), 3e-5),))
    rep = build_library(grid, out, workers=1, progress=False,
                        settings=BuildSettings(batch_size=4))
    assert len(calls) == grid.size - n_done and rep.n_reused == n_done


def test_checkpoint_of_another_grid_is_refused(tmp_path):
    g1 = GridSpec("a", (TableSpec("MX", "halfspace", (pi_axis(1, 0.0, 1.0),), TOL),))
    g2 = GridSpec("b", (TableSpec("MX", "halfspace", (pi_axis(1, 0.0, 2.0),), TOL),))
    ck = tmp_path / "c.jsonl"
    with pytest.raises(KeyboardInterrupt):
        build_library(g1, tmp_path / "a.h5", workers=1, checkpoint=ck, progress=False,
                      stop_after=1)
    with pytest.raises(LabqcError, match="belongs to another grid"):
        build_library(g2, tmp_path / "b.h5", workers=1, checkpoint=ck, progress=False)
    rep = build_library(g2, tmp_path / "b.h5", workers=1, checkpoint=ck, progress=False,
                        fresh=True)
    assert rep.n_reused == 0


def test_dask_local_cluster_equals_local_build(tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = GridSpec("dask", (
        TableSpec("SRKV", "halfspace", (Axis("shape", (0.5, 0.9), "log1m"),
                                        pi_axis(2, -1.0, 2.0)), TOL),
        TableSpec("MX", "halfspace", (pi_axis(3, -1.0, 1.0),), TOL)))
    local = build_library(grid, tmp_path / "local.h5", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        rep = build_library(grid, tmp_path / "dask.h5", scheduler=cluster.scheduler_address,
                            progress=False)
    assert rep.backend == "dask"
    a, b = read_library(local.path), read_library(rep.path)
    assert b.attrs["build_backend"].startswith("dask (tcp://")
    for tid in a.tables:
        ta, tb = a.tables[tid], b.tables[tid]
        np.testing.assert_array_equal(ta.status, tb.status)
        for k in RESPONSES:
            np.testing.assert_array_equal(ta.responses[k], tb.responses[k],
                                          err_msg=f"{tid} {k}: Dask must equal local bit for bit")
        np.testing.assert_array_equal(ta.rebound_limit, tb.rebound_limit)


def test_bad_scheduler_is_a_clear_error(tmp_path):
    pytest.importorskip("distributed")
    grid = GridSpec("x", (TableSpec("MX", "halfspace", (pi_axis(1, 0.0, 1.0),), TOL),))
    with pytest.raises(LabqcError, match="cannot connect to the Dask scheduler"):
        build_library(grid, tmp_path / "x.h5", scheduler="tcp://127.0.0.1:1", progress=False)


# ---------------------------------------------------------------------------------------------
# finite-specimen tables, with a stand-in for the FE solver
# ---------------------------------------------------------------------------------------------
def standin_layer(material, impactor, specimen, tol):
    """A smooth, known 'layer' response: the half-space impact on a material stiffened by
    (1 + 0.8 chi + 0.3 chi²)(1 + 0.2 nu) (bonded) or 0.7 of that extra (frictionless),
    reported in the groups of the real material (as a layer solver would)."""
    sc = elastic_scales(impactor.R, impactor.M, impactor.V, material=material)
    chi = math.sqrt(impactor.R * sc.u_el) / specimen.thickness
    extra = (0.8 * chi + 0.3 * chi**2) * (1 + 0.2 * material.nu)
    f = 1 + (extra if specimen.base == "bonded" else 0.7 * extra)
    p = dict(material.params)
    p["E_inf"] = p["E_inf"] * f
    from labqc.materials import material as make

    r = simulate(make(material.name, **p), impactor, tol=tol)
    pi = pi_groups(u_max=r.u_max, t_u=r.t_u, a_max=r.a_max, t_a=r.t_a, v_final=r.v_final,
                   t_contact=r.t_contact, scales=sc, tau=material.tau)
    return SimpleNamespace(pi=pi, settings=r.settings, solver="stand-in")


def _standin_direct(gam, pi, chi, nu, base):
    s = BuildSettings()
    u_el = (chi * s.layer_H) ** 2 / s.layer_R
    from labqc.library.groups import modulus_for_u_el

    E = modulus_for_u_el(u_el, s.layer_R, s.M, s.V) * (1 - nu**2)
    m = material_for("SRKV", gam, pi, R=s.layer_R, M=s.M, V=s.V, E_ref=E, nu=nu)
    return standin_layer(m, Impactor(R=s.layer_R, M=s.M, V=s.V),
                         Specimen(thickness=s.layer_H, base=base), TOL).pi


def test_finite_specimen_tables_with_an_injected_solver(tmp_path):
    ax = (Axis("shape", (0.7, 0.9, 0.97), "log1m"), Axis("chi", (0.0, 0.2, 0.4, 0.7), "linear"),
          Axis("nu", (0.0, 0.2, 0.4), "linear"), pi_axis(3, -1.0, 1.0))
    grid = GridSpec("layer", (TableSpec("SRKV", "layer-bonded", ax, TOL),
                              TableSpec("SRKV", "layer-frictionless", ax, TOL),
                              TableSpec("SRKV", "halfspace", (ax[0], ax[3]), TOL)))
    rep = build_library(grid, tmp_path / "l.h5", workers=2, progress=False,
                        layer_solver=standin_layer)
    assert rep.n_failed == 0
    lib = load_library(rep.path)
    info = lib.info()
    assert {t["id"] for t in info["tables"]} == {"layer-bonded/SRKV", "layer-frictionless/SRKV",
                                                "halfspace/SRKV"}
    # chi = 0 nodes are the half-space solution
    hs = lib.lookup("SRKV", shape=0.9, Pi_tau_theta=[0.3, 3.0])
    l0 = lib.lookup("SRKV", shape=0.9, Pi_tau_theta=[0.3, 3.0], chi=1e-14, nu=0.2)
    np.testing.assert_allclose(l0["Pi_u"], hs["Pi_u"], rtol=1e-10)
    # nodes hold the stand-in exactly; off-grid within the estimate (and within 1 %)
    t = lib.table("SRKV", chi=0.2, base="frictionless")
    d = _standin_direct(0.97, t.spec.axes[3].values[4], 0.4, 0.2, "frictionless")
    assert t.responses["Pi_u"][2, 2, 1, 4] == d["Pi_u"]
    for gam, pi, chi, nu, base in ((0.8, 2.0, 0.3, 0.1, "bonded"),
                                   (0.95, 0.5, 0.55, 0.3, "frictionless")):
        q = lib.lookup("SRKV", shape=gam, Pi_tau_theta=pi, chi=chi, nu=nu, base=base)
        d = _standin_direct(gam, pi, chi, nu, base)
        for k in ("Pi_u", "Pi_rest", "Pi_a"):
            assert abs(q[k] / d[k] - 1) < 0.01, (k, gam, pi, chi, nu, base)
            assert abs(q[k] - d[k]) <= q["error"][k], (k, q[k], d[k], q["error"][k])
    with pytest.raises(LabqcError, match=r"chi = 0.8 is outside the library range \[0, 0.7\]"):
        lib.lookup("SRKV", shape=0.9, Pi_tau_theta=1.0, chi=0.8)
    with pytest.raises(LabqcError, match=r"nu = 0.45 is outside"):
        lib.lookup("SRKV", shape=0.9, Pi_tau_theta=1.0, chi=0.3, nu=0.45)


def test_missing_layer_solver_is_reported(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_layer(name, *a, **k):
        if name == "labqc.solvers.layer":
            raise ImportError("not built yet")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_layer)
    monkeypatch.delitem(sys.modules, "labqc.solvers.layer", raising=False)
    ax = (Axis("shape", (0.7, 0.9), "log1m"), Axis("chi", (0.0, 0.2), "linear"),
          Axis("nu", (0.0, 0.2), "linear"), pi_axis(1, 0.0, 1.0))
    grid = GridSpec("l", (TableSpec("SRKV", "layer-bonded", ax, TOL),))
    with pytest.raises(LabqcError, match="finite-specimen tables need labqc.solvers.layer"):
        build_library(grid, tmp_path / "l.h5", workers=1, progress=False)


# ---------------------------------------------------------------------------------------------
runner = CliRunner()


def test_cli_build_info_plot(tmp_path, tiny):
    out = tmp_path / "q.h5"
    res = runner.invoke(app, ["library", "build", "--grid", "quick", "--models", "SRKV,MX",
                              "--out", str(out), "--workers", "2", "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["path"] == str(out) and rep["n_points"] == 9 * 3 + 7
    res = runner.invoke(app, ["library", "info", str(out), "--json"])
    assert res.exit_code == 0
    info = json.loads(res.output)
    assert info["models"] == ["MX", "SRKV"] and info["schema_version"] == 1
    res = runner.invoke(app, ["library", "info", str(tiny[0])])
    assert res.exit_code == 0 and "halfspace/LOG" in res.output and "lam [1, 100]" in res.output
    for kind, extra in (("family", ["--model", "LOG"]), ("au-plane", []), ("srkv-chart", []),
                        ("log-chart", [])):
        fig = tmp_path / f"{kind}.png"
        res = runner.invoke(app, ["library", "plot", kind, "--library", str(tiny[0]), "--out",
                                  str(fig), *extra])
        assert res.exit_code == 0, res.output
        assert fig.stat().st_size > 10_000
    pdf = tmp_path / "f.pdf"
    res = runner.invoke(app, ["library", "plot", "family", "--library", str(tiny[0]),
                              "--out", str(pdf), "--json"])
    assert res.exit_code == 0 and pdf.read_bytes()[:4] == b"%PDF"


def test_cli_errors_are_one_line(tmp_path, tiny):
    res = runner.invoke(app, ["library", "info", str(tmp_path / "none.h5")])
    assert res.exit_code == 1 and "library file not found" in res.output
    res = runner.invoke(app, ["library", "plot", "pie", "--library", str(tiny[0]), "--out",
                              str(tmp_path / "x.png")])
    assert res.exit_code == 1 and "allowed: family, au-plane" in res.output
    res = runner.invoke(app, ["library", "build", "--grid", "huge", "--out",
                              str(tmp_path / "x.h5")])
    assert res.exit_code == 1 and "unknown grid 'huge'" in res.output
    res = runner.invoke(app, ["library", "build", "--grid", "quick", "--models", "KV",
                              "--out", str(tmp_path / "x.h5")])
    assert res.exit_code == 1 and "unknown model" in res.output


def test_importing_the_library_is_light():
    code = ("import sys, labqc.library; print([m for m in ('dask', 'distributed', 'matplotlib') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ})
    assert out.stdout.strip() == "[]", out.stdout
