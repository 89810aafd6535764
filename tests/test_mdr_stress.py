"""Stress: extreme materials and impacts give ordered, finite results or a clear error."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labqc.errors import SimulationError
from labqc.materials import material
from labqc.solvers import Impactor, hertz_scales, simulate

SHAPE_RANGE = {"SLS": ("alpha", 0.01, 0.99), "PL": ("beta", 0.01, 1.0),
               "SRKV": ("gamma", 0.0, 0.999), "LOG": ("lam", 0.01, 1000.0)}
MODULUS_KEY = {"MX": "E", "SLS": "E0", "PL": "E0", "SRKV": "E_inf", "LOG": "E0"}


def check(mat, imp, tol=1e-3):
    try:
        r = simulate(mat, imp, tol=tol)
    except SimulationError as exc:
        assert str(exc), "a SimulationError must say why"
        return None
    scalars = np.array([r.u_max, r.t_u, r.a_max, r.t_a, r.v_final, r.t_contact])
    assert np.all(np.isfinite(scalars)), scalars
    for arr in (r.t, r.u, r.v, r.a, r.F):
        assert np.all(np.isfinite(arr))
    assert 0 < r.pi["Pi_rest"] <= 1 + tol, r.pi["Pi_rest"]  # energy is never created
    assert 0 < r.t_u < r.t_contact
    assert 0 < r.t_a <= r.t_contact
    assert r.u_max > 0 and r.a_max > 0
    assert np.all(np.asarray(r.F) >= 0)
    return r


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(model=st.sampled_from(["MX", "SLS", "PL", "SRKV", "LOG"]),
       shape_u=st.floats(0, 1), log_pi=st.floats(-4, 4), log_v=st.floats(-1.5, 1.5),
       log_r=st.floats(-1.5, 1.5))
def test_property_results_are_physical_or_clear_errors(model, shape_u, log_pi, log_v, log_r):
    V, R, M, E = 0.3 * 10**log_v, 0.025 * 10**log_r, 6.28, 165e3
    theta = hertz_scales(R, M, V, E).theta
    params = {MODULUS_KEY[model]: E, "tau": theta * 10**log_pi}
    if model in SHAPE_RANGE:
        key, lo, hi = SHAPE_RANGE[model]
        if key == "lam":
            params[key] = math.exp(math.log(lo) + shape_u * (math.log(hi) - math.log(lo)))
        else:
            params[key] = lo + shape_u * (hi - lo)
    check(material(model, **params), Impactor(R=R, M=M, V=V))


@pytest.mark.parametrize("model, shape", [("SRKV", 0.999), ("LOG", 1000.0), ("PL", 0.01),
                                          ("SLS", 0.99), ("MX", None), ("LOG", 0.01)])
@pytest.mark.parametrize("pi_tt", [1e-4, 1e-2, 1.0, 1e2, 1e4])
def test_extreme_corners(model, shape, pi_tt):
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    theta = hertz_scales(imp.R, imp.M, imp.V, 165e3).theta
    params = {MODULUS_KEY[model]: 165e3, "tau": pi_tt * theta}
    if shape is not None:
        params[SHAPE_RANGE[model][0]] = shape
    r = check(material(model, **params), imp)
    if model in ("SRKV", "SLS") and r is None:
        pytest.fail("a viscoelastic solid always rebounds without friction")


def test_maxwell_fluid_limit_is_not_ejected():
    """Thesis §4.3.2: for small τ the Maxwell sphere is not ejected."""
    imp = Impactor(R=0.025, M=6.28, V=0.285)
    theta = hertz_scales(imp.R, imp.M, imp.V, 165e3).theta
    with pytest.raises(SimulationError, match="no rebound"):
        simulate(material("MX", E=165e3, tau=0.1 * theta), imp)
    assert check(material("MX", E=165e3, tau=0.5 * theta), imp) is not None


def test_deep_penetration_is_flagged():
    """Stress matrix: an exact-sphere impact into a very soft, fast-relaxing LOG foam
    penetrates beyond R (u_max/R ≈ 1.3): flagged as not physical; u/R > 0.2 as large strain."""
    from labqc.materials import LogCreep
    from labqc.solvers import Impactor, simulate
    from labqc.solvers.hertz import hertz_scales

    th = hertz_scales(0.025, 6.28, 0.285, 165e3).theta
    r = simulate(LogCreep(E0=165e3, lam=1.0, tau=1e-4 * th), Impactor(V=0.285, shape="sphere"))
    assert r.u_max / 0.025 > 1.0
    assert any("buried" in v for v in r.validity), r.validity
    r2 = simulate(LogCreep(E0=2e6, lam=1.0, tau=1e-4 * th), Impactor(V=0.285, shape="sphere"))
    if 0.2 < r2.u_max / 0.025 < 1.0:
        assert any("large penetration" in v for v in r2.validity), r2.validity
    assert not any("buried" in v for v in r2.validity)


def test_params_from_q_saturates_instead_of_overflowing():
    from labqc.identify.models import model_spec

    p = model_spec("SLS").params_from_q(np.array([800.0, 0.0, 0.0]))
    assert p["E0"] == np.inf and np.isfinite(p["tau"])
