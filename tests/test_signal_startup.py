"""What a cold ``labqc analyse`` loads, and the numpy stand-ins that keep it light.

Issue 18: a cold ``labqc analyse`` should cost at most 2x the bare import of numpy, scipy,
h5py and numba. It used to import scipy.ndimage (a running median), scipy.optimize (one
Nelder-Mead), the numba cache of two smoothing kernels and labqc.identify (one warning
helper): ~1 s more than the bare import. The stand-ins are tested against scipy here; the
time itself is measured by benchmarks/rig.py (tests never assert wall time).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.ndimage import median_filter
from scipy.optimize import minimize

from labqc.signal.features import nelder_mead
from labqc.signal.steps import running_median


def test_running_median_equals_scipy_median_filter_nearest():
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 9, 15, 101, 1000):
        for size in (1, 3, 9, 15):
            v = rng.normal(size=n)
            assert np.array_equal(running_median(v, size),
                                  median_filter(v, size=size, mode="nearest")), (n, size)
    with pytest.raises(Exception, match="odd"):
        running_median(np.zeros(5), 4)


@pytest.mark.parametrize("case", ["rosenbrock", "bounded bowl"])
def test_nelder_mead_equals_scipy(case):
    if case == "rosenbrock":
        def f(v):
            return (1 - v[0]) ** 2 + 100 * (v[1] - v[0] ** 2) ** 2
        x0 = [-1.2, 1.0]
    else:
        def f(v):  # an infinite wall, as the departure fit's exponent bounds
            return np.inf if v[1] > 3 else (v[0] - 0.3) ** 2 + 3 * (v[1] - 2.1) ** 2 + 0.5 * v[0] * v[1]
        x0 = [0.0, 0.0]
    sim = [x0, [x0[0] + 0.5, x0[1]], [x0[0], x0[1] + 0.5]]
    x, fx = nelder_mead(f, sim, xatol=1e-6, fatol=1e-10, maxiter=2000)
    ref = minimize(f, x0, method="Nelder-Mead",
                   options=dict(xatol=1e-6, fatol=1e-10, maxiter=2000, initial_simplex=sim))
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-9)
    assert fx == pytest.approx(ref.fun, rel=1e-6, abs=1e-15)


def test_cold_analyse_loads_no_heavy_module(tmp_path):
    from labqc.signal.synthetic import hertz_contact, synthetic_trace
    from labqc.io.csvfile import write_trace_csv

    tr, _ = synthetic_trace(hertz_contact(1.5e5, 0.025, 6.28, 0.285), 0.285, 0.067, seed=1)
    path = write_trace_csv(tr, tmp_path / "shot.csv", meta=False)
    code = ("import sys, json; sys.argv = ['labqc', 'analyse', sys.argv[1], '--rig', "
            "'calibration/rig-reference.toml', '--json']\n"
            "import labqc.cli as c\n"
            "try:\n    c.main()\nexcept SystemExit:\n    pass\n"
            "heavy = ('numba', 'scipy.ndimage', 'scipy.optimize', 'scipy.signal', "
            "'scipy.interpolate', 'labqc.identify', 'matplotlib')\n"
            "print(json.dumps([m for m in heavy if m in sys.modules]), file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stderr.strip().splitlines()[-1])
    assert loaded == [], f"a cold analyse imported {loaded}"
    assert json.loads(out.stdout)["u_max"] > 0
