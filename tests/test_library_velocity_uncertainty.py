"""The measured impact velocity's uncertainty in the library identification.

The master curves are scaled with the measured V (u_el ~ V^0.8, theta ~ V^-0.2,
v_final = Pi_rest·V), so an error of V moves every predicted feature of an impact together:
the library adds the velocity component g (the change of the predictions for V one stated
standard uncertainty higher) to each impact's covariance, C = diag(σ² − c² − g²) + c cᵀ + g gᵀ.
With a surface reference u_max is stated to ~0.003 % while V's uncertainty (~0.004 %) moves
u_max by ~0.003 %: left out, it made the library's intervals too narrow. Oracles:

* g equals the difference of two independent predictions (``predict_features`` at V + σ_V
  and at V);
* no stated V uncertainty: g = 0 and the rows are the rank-one (onset) ones;
* the whitened misfit equals dᵀC⁻¹d with the dense C (``numpy.linalg.solve``), and the error
  budget's parts (now with ``impact velocity``) add up to the stated variance;
* Monte Carlo: a velocity error injected as stated, the 95 % intervals cover 91-98.5 %
  (measured 92.7 %, rms z 1.06); with V's uncertainty not stated 47 %, rms z 3.8.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labqc.identify import ImpactData, LibrarySettings, RigSetup, identify_library
from labqc.identify.curves import default_curves
from labqc.identify.library_id import _covariance, _error_budget, _Problem, predict_features
from labqc.identify.models import model_spec
from labqc.library import load_library

FEATS = ("u_max", "t_u", "v_final")
SETUP = RigSetup()  # paraboloid on a half-space, no friction: no correction simulations
MODEL, PARAMS = "MX", {"E": 2.5e5, "tau": 0.05}


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _truth(V):
    f = predict_features(MODEL, PARAMS, ImpactData(V=V, u_max=1e-3, t_u=1e-2, v_final=0.1),
                         SETUP, features=FEATS)[0]
    return dict(zip(FEATS, (float(v) for v in f), strict=True))


def _impact(V, values, rel=(3e-5, 2e-4, 2e-4), V_std=None, t0_std=None):
    unc = {f: r * values[f] for f, r in zip(FEATS, rel, strict=True)}
    comp = {}
    if t0_std is not None:
        comp = {"u_max": -V * t0_std, "t_u": -t0_std}
        for f, c in comp.items():
            unc[f] = math.hypot(unc[f], c)
    if V_std is not None:
        unc["V"] = V_std
    return ImpactData(V=V, **values, uncertainty=unc, onset_component=comp)


def _problem(lib, imps, model_error=0.0):
    return _Problem(model_spec(MODEL), imps, SETUP, default_curves(lib), FEATS, (), model_error)


def test_velocity_component_is_the_change_of_an_independent_prediction(lib):
    V, sV = 0.3, 4e-4
    imps = [_impact(V, _truth(V), V_std=sV), _impact(0.4, _truth(0.4))]
    pb = _problem(lib, imps)
    q = model_spec(MODEL).q_from_params(PARAMS)
    g = pb.velocity_component(q)
    want = (predict_features(MODEL, PARAMS, ImpactData(V=V + sV, u_max=1, t_u=1, v_final=0.1),
                             SETUP, features=FEATS)[0]
            - predict_features(MODEL, PARAMS, imps[0], SETUP, features=FEATS)[0])
    np.testing.assert_allclose(g[0], want, rtol=1e-9, atol=0)
    assert np.all(g[1] == 0.0)  # the second impact states no V uncertainty
    # sizes: u_max grows with V (~V^0.8 at fixed Pi, Pi ~ V^0.2), v_final ~ V, t_u falls
    rel = g[0] / np.array([imps[0].value(f) for f in FEATS]) / (sV / V)
    assert 0.6 < rel[0] < 1.0 and 0.7 < rel[2] < 1.3 and -0.5 < rel[1] < 0.0, rel


def test_without_a_velocity_uncertainty_the_rows_are_the_old_ones(lib):
    vals = _truth(0.3)
    a = _problem(lib, [_impact(0.3, vals, t0_std=2e-4)])
    q = model_spec(MODEL).q_from_params(PARAMS) + np.array([0.01, -0.02])
    a.set_sigma(q)
    assert np.all(a.v_comp == 0.0) and len(a._white) == 3  # the rank-one whitening
    b = _problem(lib, [_impact(0.3, vals, t0_std=2e-4, V_std=0.0)])
    b.set_sigma(q)
    assert np.array_equal(a.rows(q), b.rows(q))


def _dense_cov(pb):
    n_i, n_f = pb.meas.shape
    C = np.zeros((n_i * n_f, n_i * n_f))
    for i in range(n_i):
        c, g = pb.onset_c[i], pb.v_comp[i]
        blk = np.diag(pb.sigma[i] ** 2 - c ** 2 - g ** 2) + np.outer(c, c) + np.outer(g, g)
        C[i * n_f:(i + 1) * n_f, i * n_f:(i + 1) * n_f] = blk
    return C


def test_whitened_rows_and_budget_equal_the_dense_covariance(lib):
    rng = np.random.default_rng(7)
    imps = []
    for V, t0 in ((0.25, 2e-4), (0.4, None)):
        noisy = {f: x * (1 + 1e-4 * rng.standard_normal()) for f, x in _truth(V).items()}
        imps.append(_impact(V, noisy, V_std=5e-5 * V / 0.25, t0_std=t0))
    pb = _problem(lib, imps, model_error=1e-4)
    spec = model_spec(MODEL)
    q = spec.q_from_params(PARAMS)
    pb.set_sigma(q)
    assert np.all(pb.v_comp != 0.0)
    C = _dense_cov(pb)
    for dq in (np.zeros(2), np.array([1e-3, -2e-3]), np.array([-4e-3, 1e-2])):
        d = (pb.predict(q + dq, full=False)["pred"][0] - pb.meas).ravel()
        assert pb.chi2(q + dq) == pytest.approx(float(d @ np.linalg.solve(C, d)), rel=1e-9)
    cov, _ = _covariance(pb, q)
    b = _error_budget(pb, q, cov)
    assert "impact velocity" in b["terms"]
    for i, name in enumerate(spec.param_names):
        fr = b["variance_fraction"][name]
        assert sum(fr.values()) == pytest.approx(1.0, abs=1e-9), fr
        assert fr["impact velocity"] > 0.05, fr  # V's part matters here (u_max to 3e-5)
        dpar = abs(np.diag(spec.jacobian_params(q))[i])
        total = math.sqrt(sum(s ** 2 for s in b["std"][name].values()))
        assert total == pytest.approx(dpar * math.sqrt(cov[i, i]), rel=1e-6)


def _mc(lib, state_V, n=150, rel_V=2e-4):
    rng = np.random.default_rng(20261218)
    s = LibrarySettings(features=FEATS, model_error=0.0)
    spec = model_spec(MODEL)
    q_true = spec.q_from_params(PARAMS)
    truth_V = (0.25, 0.4)
    truths = [_truth(V) for V in truth_V]
    rel = (3e-5, 2e-4, 2e-4)
    inside, zs = [], []
    for _ in range(n):
        imps = []
        for V, tv in zip(truth_V, truths, strict=True):
            vals = {f: tv[f] * (1 + r * rng.standard_normal())
                    for f, r in zip(FEATS, rel, strict=True)}
            V_meas = V * (1 + rel_V * rng.standard_normal())
            imps.append(_impact(V_meas, vals, rel=rel,
                                V_std=V * rel_V if state_V else None))
        res = identify_library(imps, MODEL, SETUP, library=lib, settings=s)
        sd = np.sqrt(np.diag(res.cov_q))
        for i, k in enumerate(spec.param_names):
            lo, hi = res.intervals[k]
            inside.append(lo <= PARAMS[k] <= hi)
            zs.append((res.q[i] - q_true[i]) / sd[i])
    return float(np.mean(inside)), float(np.sqrt(np.mean(np.square(zs))))


def test_monte_carlo_intervals_cover_with_the_velocity_uncertainty(lib):
    """MX from two impacts, u_max to 0.003 % and V to 0.02 % (the velocity's part of u_max
    ~5x the measurement's); measured 92.7 % inside, rms z 1.06; with V's uncertainty not
    stated 47 %, rms z 3.8."""
    frac, rms = _mc(lib, True)
    # 300 intervals: binomial sd of a 95 % fraction 1.3 %; rms z of 300 within 15 %
    assert 0.91 <= frac <= 0.985 and 0.85 <= rms <= 1.15, (frac, rms)
    frac_i, rms_i = _mc(lib, False)
    assert frac_i < 0.8 and rms_i > 2.0, (frac_i, rms_i)
