"""Work a request does not need is skipped, and skipping it changes no result.

Each test fails if its skip is lost (the work is done again) or if the skip changes a
reported number. Timings are in ``benchmarks/profile_pipeline.py``, never asserted here.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import labqc.qc.tasks as tasks
import labqc.signal.kinematics as kin
from labqc.identify import RigSetup
from labqc.materials import SRKV
from labqc.signal import RigParams, analyse_impact
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Impactor, Specimen, simulate

FOAM = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
RIG = RigParams(M=6.28, R=0.025, friction_force=0.42076, surface_position=0.03)


def _trace(V: float, seed: int, specimen=None):
    r = simulate(FOAM, Impactor(R=0.025, M=6.28, V=V, friction=0.42076), specimen, tol=1e-4)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, 0.42076 / 6.28, seed=seed)
    return tr


@pytest.fixture(scope="module")
def traces():
    return [_trace(0.28, 1), _trace(0.29, 2)]


def test_hic_and_force_peak_only_at_the_chosen_window(traces, monkeypatch):
    orig = kin._features
    calls = []

    def recording(*a, **k):
        out = orig(*a, **k)
        calls.append((a[3], k.get("arrays", False), set(out)))
        return out

    monkeypatch.setattr(kin, "_features", recording)
    after = analyse_impact(traces[0], RIG)
    n_windows = len(calls)
    assert n_windows > 3, "the automatic window choice should try several windows"
    full = [c for c in calls if c[1]]
    assert len(full) == 1 and full[0][0] == after.window, [c[:2] for c in calls]
    # the skip: no candidate or sensitivity window computes the HIC or the force peak
    assert all({"hic", "force_peak"}.isdisjoint(keys) for _, arrays, keys in calls if not arrays)

    # the old work (force peak and HIC at every window) gives the same analysis, digit for digit
    def every_window(*a, **k):
        return orig(*a, **{**k, "arrays": True})

    monkeypatch.setattr(kin, "_features", every_window)
    before = analyse_impact(traces[0], RIG)
    assert json.dumps(before.summary(), default=str) == json.dumps(after.summary(), default=str)
    assert before.hic == after.hic and before.force_max == after.force_max
    assert np.array_equal(before.a, after.a)


def _impacts(traces):
    return [(f"impact {k + 1}", tr, analyse_impact(tr, RIG)) for k, tr in enumerate(traces)]


def _setup():
    return RigSetup(R=0.025, M=6.28, friction_force=0.42076).as_dict()


def test_qc_overlays_reuse_the_verification_simulations(traces, monkeypatch):
    import labqc.solvers as solvers

    impacts = _impacts(traces)
    n = {"sim": 0}
    orig = solvers.simulate

    def counting(*a, **k):
        n["sim"] += 1
        return orig(*a, **k)

    # patched where it is looked up: the verification's and the overlays' simulations
    import labqc.identify.verification as verification

    monkeypatch.setattr(verification, "simulate", counting)
    monkeypatch.setattr(tasks, "simulate", counting)
    aux = {"Y_Pa": 165e3, "Y_rel_std": 0.02}
    monkeypatch.setattr(tasks, "REUSE_VERIFICATION_SIMULATIONS", False)
    before = tasks.identify_specimen("S1", impacts, "SRKV", _setup(), aux)
    n_before, n["sim"] = n["sim"], 0
    monkeypatch.setattr(tasks, "REUSE_VERIFICATION_SIMULATIONS", True)
    after = tasks.identify_specimen("S1", impacts, "SRKV", _setup(), aux)
    n_after = n["sim"]
    assert before["status"] == after["status"] == "ok", (before["reason"], after["reason"])
    # one simulation per impact fewer: the overlays took the verification's
    assert n_before - n_after == len(impacts), (n_before, n_after)
    ver = after["identification"].verification
    assert len(ver.simulations) == len(impacts)
    assert all(res is not None for res, _ in ver.simulations)
    # and the overlays are the same numbers
    assert len(before["overlays"]) == len(after["overlays"]) == len(impacts)
    for a, b in zip(before["overlays"], after["overlays"], strict=True):
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], np.ndarray):
                assert np.array_equal(a[key], b[key]), key
            else:
                assert a[key] == b[key], key
    assert (before["identification"].summary()["parameters"]
            == after["identification"].summary()["parameters"])
    assert "simulations" not in ver.summary()  # not in the JSON results


def test_overlays_simulate_again_when_the_conditions_differ(traces, monkeypatch):
    """A verification run under other conditions (e.g. another tolerance) is not reused."""
    idn_like = type("I", (), {})()
    ver = type("V", (), {})()
    r = simulate(FOAM, Impactor(R=0.025, M=6.28, V=0.28), None, tol=1e-3)
    ver.simulations = ((r, (FOAM, Impactor(R=0.025, M=6.28, V=0.28), Specimen(), 1e-3)),)
    idn_like.verification = ver
    done = tasks._verified_simulations(idn_like, 1)
    same = (FOAM, Impactor(R=0.025, M=6.28, V=0.28), Specimen(), 1e-3)
    other_tol = (FOAM, Impactor(R=0.025, M=6.28, V=0.28), Specimen(), 1e-4)
    other_v = (FOAM, Impactor(R=0.025, M=6.28, V=0.29), Specimen(), 1e-3)
    assert tasks._same(done[0][1], same)
    assert not tasks._same(done[0][1], other_tol) and not tasks._same(done[0][1], other_v)
    assert tasks._verified_simulations(idn_like, 2) == {}  # impact count differs: no reuse


def test_pool_workers_are_warm_started_once_and_only_for_a_pool(monkeypatch):
    if not tasks._forks():
        pytest.skip("worker processes are not forked on this platform")
    calls = []
    with tasks.run_tasks(1, warm=lambda: calls.append("serial")) as runner:
        assert runner.map(abs, [(-1,), (-2,)]) == [1, 2]
    assert calls == [] and runner.warm_s is None  # no pool, no warm-up
    with tasks.run_tasks(2, warm=lambda: calls.append("pool")) as runner:
        assert runner.map(abs, [(-1,), (-2,), (-3,)]) == [1, 2, 3]
        assert runner.map(abs, [(-4,), (-5,)]) == [4, 5]  # the same pool: no second warm-up
    assert calls == ["pool"] and runner.backend == "local" and runner.warm_s is not None
    monkeypatch.setattr(tasks, "WARM_START_WORKERS", False)
    with tasks.run_tasks(2, warm=lambda: calls.append("off")) as runner:
        assert runner.map(abs, [(-1,), (-2,)]) == [1, 2]
    assert calls == ["pool"]


def test_warm_up_loads_what_the_tasks_need_and_never_raises(monkeypatch):
    import labqc.library as library
    import labqc.signal as signal
    import labqc.solvers as solvers

    seen = []

    def spy(mod, name):
        orig = getattr(mod, name)

        def f(*a, **k):
            seen.append(name)
            return orig(*a, **k)

        monkeypatch.setattr(mod, name, f)

    spy(tasks, "analyse_impact")  # the names as warm_up looks them up
    spy(tasks, "simulate")
    spy(tasks, "load_library")
    assert tasks.warm_up({"setup": {"R": 0.025, "M": 6.28}, "library": None}) > 0.0
    # a synthetic impact analysed (signal kernels), the library loaded, and the
    # identification's specimen simulated (its solver kernels / FE compliance)
    assert seen == ["analyse_impact", "load_library", "simulate"], seen
    seen.clear()
    assert tasks.warm_up() > 0.0 and seen == ["analyse_impact"]  # analysis only: no solver
    # bad identification settings: no exception (a failed warm-up only means cold workers)
    assert tasks.warm_up({"setup": {"R": -1.0}}) >= 0.0


def test_a_run_without_the_pdf_builds_no_report_and_imports_no_matplotlib(tmp_path,
                                                                          monkeypatch):
    import labqc.report
    from labqc.qc import run_qc
    from labqc.qc.synthetic import write_synthetic_lot

    code = ("import sys; from labqc.qc.evaluate import software_versions as v; "
            "print(v()['matplotlib'], 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    import matplotlib

    # the provenance still names matplotlib's version (the same string), without importing it
    assert out.stdout.split() == [matplotlib.__version__, "False"], out.stdout + out.stderr

    def no_report(*a, **k):
        raise AssertionError("the PDF report was built although pdf=False")

    monkeypatch.setattr(labqc.report, "write_report", no_report)
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="M-1")
    spec = tmp_path / "spec.toml"
    spec.write_text("[product]\nname = \"x\"\ncode = \"X\"\n[conditions]\nR_m = 0.025\n"
                    "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                    "[sampling]\nspecimens = 1\nimpacts_per_specimen = 1\n[measured]\n"
                    "u_max = { min = 1e-3, max = 1e-2 }\n")
    r = run_qc(lot, spec, out=tmp_path / "r.pdf", pdf=False, register=None, workers=1)
    assert r.verdict == "pass" and "pdf" not in r.outputs
    assert not (tmp_path / "r.pdf").exists() and (tmp_path / "r.json").exists()


def test_software_versions_match_the_imported_modules():
    import numpy
    import scipy

    from labqc.qc.evaluate import software_versions

    v = software_versions()
    assert v["numpy"] == numpy.__version__ and v["scipy"] == scipy.__version__
    assert set(v) >= {"labqc", "python", "numpy", "scipy", "numba", "h5py"}
    assert all(isinstance(x, str) and x and x != "?" for x in v.values()), v


def test_halfspace_solver_when_the_block_is_big_enough():
    """Already there (labqc/solvers/impact.py): no FE model when it cannot matter at tol."""
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    # finite-size effect of a 400 mm x 1.6 m block ~0.026: below tol = 0.03, above 1e-3
    from labqc.solvers.layer import finite_size_effect

    big = simulate(FOAM, imp, Specimen(thickness=0.4, radius=1.6), tol=0.03)
    assert big.settings["solver_choice"].startswith("half-space"), big.settings
    hs = simulate(FOAM, imp, None, tol=0.03)
    assert big.u_max == hs.u_max and big.v_final == hs.v_final
    # the same block at tol 1e-3, and the demo's 100 mm block at 0.03, need the FE model
    eps_big = finite_size_effect(FOAM, imp, Specimen(thickness=0.4, radius=1.6))
    eps_block = finite_size_effect(FOAM, imp, Specimen(thickness=0.1, radius=0.15))
    assert 1e-3 < eps_big < 0.03 < eps_block, (eps_big, eps_block)
    assert math.isfinite(hs.u_max)


def test_qc_with_worker_processes_warm_starts_them_and_gives_the_same_result(tmp_path):
    from labqc.qc import evaluate_lot, parse_spec
    from labqc.qc.synthetic import write_synthetic_lot

    if not tasks._forks():
        pytest.skip("worker processes are not forked on this platform")
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.28, 0.29), lot_id="W-1")
    spec = parse_spec("[product]\nname = \"x\"\ncode = \"X\"\n[conditions]\nR_m = 0.025\n"
                      "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                      "[sampling]\nspecimens = 1\nimpacts_per_specimen = 2\n[measured]\n"
                      "u_max = { min = 1e-3, max = 1e-2 }\n")
    pool = evaluate_lot(lot, spec, workers=2)
    serial = evaluate_lot(lot, spec, workers=1)
    assert pool.provenance["backend"] == "local" and serial.provenance["backend"] == "serial"
    assert pool.provenance["timing"]["warm_up_s"] > 0.0  # the parent warmed before forking
    assert "warm_up_s" not in serial.provenance["timing"]  # no pool, no warm-up
    assert [i.values for i in pool.impacts] == [i.values for i in serial.impacts]
