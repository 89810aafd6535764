"""The library identification's error budget: each parameter's variance split into the
features' measurement uncertainty, the master curves' interpolation error, the model-error
floor and the auxiliary data. Oracle: the parts are cov·Jᵀ·W_k·J·cov with W_k the parts of
each residual's variance, so they must add up to the stated variance (the stated standard
uncertainty squared, to 1e-9 relative) and their fractions to 1; raising one part's input
(the model-error floor) must raise its share."""

from __future__ import annotations

import math

import pytest

from labqc.identify import ImpactData, LibrarySettings, Prior, RigSetup, identify_library
from labqc.identify.library_id import predict_features
from labqc.library import load_library

FRICTION = 0.42076
UNC = {"u_max": 1.3e-6, "t_u": 9e-5, "v_final": 1.5e-4}
BLOCK = RigSetup(friction_force=FRICTION, thickness=0.1, radius=0.4)


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _identify(lib, model_error):
    params = {"E_inf": 1.8e5, "gamma": 0.7, "tau": 0.3}
    V = 0.3
    f = predict_features("SRKV", params, ImpactData(V=V, u_max=1e-3, t_u=1e-2, v_final=0.1),
                         BLOCK)[0]
    imp = ImpactData(V=V, **dict(zip(("u_max", "t_u", "v_final"), f, strict=True)),
                     uncertainty=UNC, friction_decel=FRICTION / 6.28)
    return identify_library([imp], "SRKV", BLOCK, priors=[Prior("Y_eq", 1.8e5, 0.02 * 1.8e5)],
                            library=lib, settings=LibrarySettings(model_error=model_error))


@pytest.mark.parametrize("model_error", [0.002, 0.02])
def test_library_budget_adds_up_to_the_stated_uncertainty(lib, model_error):
    res = _identify(lib, model_error)
    b = res.error_budget
    assert b is not None and set(b["variance_fraction"]) == {"E_inf", "gamma", "tau"}
    for k, fr in b["variance_fraction"].items():
        assert sum(fr.values()) == pytest.approx(1.0, abs=1e-9), (k, fr)
        assert all(0.0 <= v <= 1.0 + 1e-12 for v in fr.values()), (k, fr)
        total = math.sqrt(sum(s ** 2 for s in b["std"][k].values()))
        assert total == pytest.approx(res.confidence[k], rel=1e-6), (k, total,
                                                                     res.confidence[k])


def test_a_larger_model_error_floor_takes_a_larger_share(lib):
    """gamma and tau come from the features: a 10x floor takes over their budget (measured
    0.06 -> 0.86). E_inf comes from the prior on Y_eq (share > 0.99 in both): noisier
    features pull it less, so its floor share need not grow and is not asserted."""
    small = _identify(lib, 0.002).error_budget["variance_fraction"]
    large = _identify(lib, 0.02).error_budget["variance_fraction"]
    for k in ("gamma", "tau"):
        assert small[k]["model-error floor"] < 0.2 < 0.5 < large[k]["model-error floor"], (
            k, small[k], large[k])
    assert small["E_inf"]["auxiliary data"] > 0.99 and large["E_inf"]["auxiliary data"] > 0.99
