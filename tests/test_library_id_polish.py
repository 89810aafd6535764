"""The library identification's polish: second-order Levenberg-Marquardt steps (the default)
against the estimator before them (``LibrarySettings(polish_order=1)``: linear steps, the
same residuals, scan, corrections and covariance), on power-law cases whose three features
leave one parameter combination weakly determined (a long, curved chi2 valley).

Tolerances: every parameter within 0.1 of the earlier estimate's standard uncertainty, the
stated uncertainties within 5 % of the earlier ones, a misfit no worse than the earlier one
(+0.01 in chi2), and on the 100 mm layer tables at most half the look-up batches.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.identify import ImpactData, LibrarySettings, Prior, RigSetup, identify_library
from labqc.identify.library_id import predict_features
from labqc.library import load_library

FRICTION = 0.42076
UNC = {"u_max": 1.3e-6, "t_u": 9e-5, "v_final": 1.5e-4}
BLOCK = RigSetup(friction_force=FRICTION, thickness=0.1, radius=0.4)

#: Features of two cases from the impact solver: ``simulate(PowerLaw(**params),
#: BLOCK.impactor(0.3), BLOCK.specimen(), tol=1e-4)`` (finite elements, rail friction
#: 0.42076 N; 0.4-20 s each, so stored here as inputs): (u_max [m], t_u [s], v_final [m/s])
SOLVER_FEATURES = {
    (3e5, 0.4, 0.05): (0.011856654414313985, 0.05987843037238235, 0.20750945638886262),
    (1e6, 0.5, 0.05): (0.007078014269901211, 0.035709778022063814, 0.20644327234875215),
}

#: (material, V [m/s], specimen, features from, noise seed or None, beta prior or not);
#: the first is the benchmark's case (benchmarks/identify.py, library timing)
CASES = [
    ({"E0": 3e5, "beta": 0.4, "tau": 0.05}, 0.3, "block", "solver", None, False),
    ({"E0": 1e6, "beta": 0.5, "tau": 0.05}, 0.3, "block", "solver", None, False),
    ({"E0": 1e6, "beta": 0.5, "tau": 0.05}, 0.3, "block", "curves", None, False),
    ({"E0": 3.78e5, "beta": 0.35, "tau": 0.84}, 0.4, "block", "curves", 7, False),
    ({"E0": 1.14e5, "beta": 0.42, "tau": 0.30}, 0.3, "block", "curves", 11, False),
    ({"E0": 1e6, "beta": 0.5, "tau": 0.05}, 0.3, "block", "curves", 5, True),
    ({"E0": 3e5, "beta": 0.4, "tau": 0.05}, 0.3, "half-space", "curves", 3, False),
]


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _impact(params, V, setup, source, seed):
    """Features from the impact solver (:data:`SOLVER_FEATURES`) or from the master curves
    (no friction; exact curves leave the valley as the only difficulty), with white noise
    of the stated uncertainty if ``seed`` is given."""
    if source == "solver":
        f = SOLVER_FEATURES[(params["E0"], params["beta"], params["tau"])]
    else:
        f = predict_features("PL", params, ImpactData(V=V, u_max=1e-3, t_u=1e-2,
                                                      v_final=0.1), setup)[0]
    vals = dict(zip(("u_max", "t_u", "v_final"), f, strict=True))
    if seed is not None:
        g = np.random.default_rng(seed)
        vals = {k: v + UNC[k] * g.standard_normal() for k, v in vals.items()}
    return ImpactData(V=V, **vals, uncertainty=UNC, friction_decel=FRICTION / 6.28)


@pytest.mark.parametrize("case", CASES,
                         ids=lambda c: f"{c[2]}-{c[3]}-{c[0]['beta']}-{c[4]}-{c[5]}")
def test_second_order_polish_reproduces_the_earlier_estimate(lib, case):
    params, V, where, source, seed, with_prior = case
    setup = BLOCK if where == "block" else RigSetup(friction_force=FRICTION)
    imp = _impact(params, V, setup, source, seed)
    pri = [Prior("beta", params["beta"], 0.01)] if with_prior else []
    old = identify_library(imp, "PL", setup, priors=pri, library=lib,
                           settings=LibrarySettings(polish_order=1))
    new = identify_library(imp, "PL", setup, priors=pri, library=lib)
    for k, v in old.parameters.items():
        s = old.confidence[k]
        if k == "nu" or s == 0:
            continue
        assert math.isfinite(s) and s > 0
        assert abs(new.parameters[k] - v) <= 0.1 * s, (
            f"{k}: {new.parameters[k]:.6g} vs earlier {v:.6g} ± {s:.3g} (> 0.1 sigma)")
        assert new.confidence[k] == pytest.approx(s, rel=0.05), (
            f"{k}: stated uncertainty {new.confidence[k]:.4g} vs earlier {s:.4g} (> 5 %)")
    assert new.chi2 <= old.chi2 + 0.01, f"misfit {new.chi2:.4g} vs earlier {old.chi2:.4g}"
    calls_old = old.provenance["curve_calls_polish"]
    calls_new = new.provenance["curve_calls_polish"]
    if where == "block" and not with_prior:
        assert 2 * calls_new <= calls_old, (
            f"{calls_new} look-up batches vs {calls_old} before: not half")


def test_polish_order_must_be_one_or_two():
    with pytest.raises(LabqcError, match="polish_order must be 1"):
        LibrarySettings(polish_order=3)
