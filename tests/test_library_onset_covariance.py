"""The contact onset's shared error in the library identification.

Without a surface reference u_max, t_u, t_a and t_contact share the onset's error (a late
onset lowers u_max by V·δt0 and the times by δt0); the analysis states each feature's signed
onset component c (``ImpactKinematics.uncertainty_onset``) and the library weighs the
features of an impact with C = diag(σ² − c²) + c cᵀ. Oracles:

* the analysis: over noise seeds the errors of u_max and t_u are correlated as the components
  say (regression slope of the u_max error on the t_u error ≈ V, correlation > 0.5);
* c = 0 gives the independent rows exactly (bit for bit), also beside an impact with c ≠ 0;
* a slow dense implementation (block covariance, ``numpy.linalg.solve``, generalised least
  squares by scipy's minimiser) gives the same misfit, estimate, covariance and budget;
* Monte Carlo: features with an injected shared onset error, the stated 95 % intervals cover
  the truth 91-98.5 % of the time (treating the features as independent: below 88 %).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.identify import ImpactData, LibrarySettings, RigSetup, identify_library
from labqc.identify.curves import default_curves
from labqc.identify.library_id import (
    _covariance,
    _error_budget,
    _polish,
    _Problem,
    predict_features,
)
from labqc.identify.models import model_spec
from labqc.library import load_library

FEATS = ("u_max", "t_u", "v_final", "t_contact")
PARAMS = {"E_inf": 1.8e5, "gamma": 0.7, "tau": 0.02}
SETUP = RigSetup()  # paraboloid on a half-space, no friction: no correction simulations


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _truth(V, model="SRKV", params=PARAMS):
    f = predict_features(model, params, ImpactData(V=V, u_max=1e-3, t_u=1e-2, v_final=0.1,
                                                    t_contact=2e-2),
                         SETUP, features=FEATS)[0]
    return dict(zip(FEATS, (float(v) for v in f), strict=True))


def _impact(V, values, rel=(0.004, 0.006, 0.005, 0.01), t0_std=None):
    """An impact with independent relative uncertainties ``rel`` and, if t0_std is given, an
    onset component (the std then includes it in quadrature)."""
    unc, comp = {}, {}
    for f, r in zip(FEATS, rel, strict=True):
        unc[f] = r * values[f]
    if t0_std is not None:
        comp = {"u_max": -V * t0_std, "t_u": -t0_std, "t_contact": -t0_std}
        for f, c in comp.items():
            unc[f] = math.hypot(unc[f], c)
    return ImpactData(V=V, **values, uncertainty=unc, onset_component=comp)


def _problem(lib, imps):
    return _Problem(model_spec("SRKV"), imps, SETUP, default_curves(lib), FEATS, (), 0.002)


# ------------------------------------------------------------------------------ analysis
def test_analysis_states_the_onset_components_and_they_match_the_scatter():
    from labqc.materials import material
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace
    from labqc.solvers import Impactor, simulate

    M, R, fric, V = 6.28, 0.025, 0.42076, 0.35
    r = simulate(material("SRKV", E_inf=1.8e5, gamma=0.7, tau=0.02),
                 Impactor(R=R, M=M, V=V, friction=fric), tol=1e-6)
    ch = ContactHistory.from_result(r)
    du, dt_u = [], []
    for seed in range(24):
        tr, truth = synthetic_trace(ch, V, fric / M, fs=1200.0, noise=2e-6, seed=seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=fric))
        c = k.uncertainty_onset
        assert set(c) == {"u_max", "t_u", "t_a", "t_contact"}, c
        assert c["t_u"] < 0 and c["t_u"] == c["t_a"] == c["t_contact"]
        assert c["u_max"] / c["t_u"] == pytest.approx(k.V, rel=1e-12)
        for f, v in c.items():
            assert abs(v) <= k.uncertainty[f] * (1 + 1e-12), (f, v, k.uncertainty[f])
        assert k.summary()["uncertainty_onset"] == c
        du.append(k.u_max - truth["u_max"])
        dt_u.append(k.t_u - truth["t_u"])
        if seed == 0:  # with the surface reference u_max does not depend on the onset
            ks = analyse_impact(tr, RigParams(M=M, R=R, friction_force=fric,
                                              surface_position=0.03))
            assert set(ks.uncertainty_onset) == {"t_u", "t_a", "t_contact"}
    du, dt_u = np.array(du), np.array(dt_u)
    # the onset dominates both errors without a surface reference at 1.2 kHz: they move
    # together, u_max by V per second of t_u (measured: correlation 0.9, slope 1.0 V)
    rho = float(np.corrcoef(du, dt_u)[0, 1])
    slope = float(np.polyfit(dt_u, du, 1)[0])
    assert rho > 0.5, rho
    assert 0.6 * V < slope < 1.4 * V, (slope, V)


def test_impact_data_checks_the_onset_components():
    v = _truth(0.3)
    with pytest.raises(LabqcError, match="must not exceed"):
        ImpactData(V=0.3, **v, uncertainty={"t_u": 1e-5}, onset_component={"t_u": -2e-5})
    with pytest.raises(LabqcError, match="allowed"):
        ImpactData(V=0.3, **v, uncertainty={"t_u": 1e-5}, onset_component={"x": 1e-6})
    imp = ImpactData(V=0.3, **v, uncertainty={"t_u": 1e-5}, onset_component={"t_u": -1e-5})
    assert imp.summary()["onset_component"] == {"t_u": -1e-5}


# ------------------------------------------------------------------- c = 0: as before
def test_zero_components_give_the_independent_rows_exactly(lib):
    a, b = _truth(0.25), _truth(0.4)
    mixed = [_impact(0.25, a), _impact(0.4, b, t0_std=2e-4)]
    # the same stds in both; only the second impact's correlation differs
    plain = [mixed[0], ImpactData(V=0.4, **b, uncertainty=mixed[1].uncertainty)]
    p0, p1 = _problem(lib, plain), _problem(lib, mixed)
    q = model_spec("SRKV").q_from_params({**PARAMS, "E_inf": 1.9e5})
    p0.set_sigma(q)
    p1.set_sigma(q)
    assert p0._white is None
    pred = p0.predict(q)["pred"][0]
    manual = ((pred - p0.meas) / p0.sigma).ravel()
    r0, r1 = p0.rows(q, penalties=False)[0], p1.rows(q, penalties=False)[0]
    assert np.array_equal(r0, manual)  # exactly today's (pred - meas) / sigma
    assert np.array_equal(r1[:4], r0[:4])  # the impact without a component: unchanged
    assert not np.allclose(r1[4:], r0[4:], rtol=1e-3)  # the other one is whitened
    # and identify_library: an all-zero component is no correlation, bit for bit
    zero = [ImpactData(V=0.25, **a, uncertainty=plain[0].uncertainty,
                       onset_component={"t_u": 0.0, "u_max": 0.0})]
    s = LibrarySettings(features=FEATS)
    ra = identify_library(plain[:1], "SRKV", SETUP, library=lib, settings=s)
    rb = identify_library(zero, "SRKV", SETUP, library=lib, settings=s)
    assert ra.q == rb.q and np.array_equal(ra.cov_q, rb.cov_q)


# ------------------------------------------------------------ slow dense oracle (GLS)
def _dense_cov(pb):
    """Block covariance of all feature rows, assembled element by element."""
    n_i, n_f = pb.meas.shape
    C = np.zeros((n_i * n_f, n_i * n_f))
    for i in range(n_i):
        for j in range(n_f):
            for k in range(n_f):
                c_jk = pb.onset_c[i, j] * pb.onset_c[i, k]
                C[i * n_f + j, i * n_f + k] = (pb.sigma[i, j] ** 2 if j == k else c_jk)
    return C


def _dense_chi2(pb, q, C):
    d = (pb.predict(q, full=False)["pred"][0] - pb.meas).ravel()
    return float(d @ np.linalg.solve(C, d))


def _raw_jac(pb, q, h=1e-6):
    q = np.asarray(q, float)
    cols = []
    for k in range(q.size):
        e = np.zeros(q.size)
        e[k] = h * max(1.0, abs(q[k]))
        fp = pb.predict(q + e, full=False)["pred"][0].ravel()
        fm = pb.predict(q - e, full=False)["pred"][0].ravel()
        cols.append((fp - fm) / (2 * e[k]))
    return np.column_stack(cols)


def test_whitened_rows_equal_dense_generalised_least_squares(lib):
    from scipy.optimize import minimize

    rng = np.random.default_rng(5)
    imps = []
    for V, t0 in ((0.25, 3e-4), (0.4, 1.5e-4)):
        v = _truth(V)
        noisy = {f: x * (1 + 0.004 * rng.standard_normal()) for f, x in v.items()}
        imps.append(_impact(V, noisy, t0_std=t0))
    pb = _problem(lib, imps)
    spec = model_spec("SRKV")
    q0 = spec.q_from_params(PARAMS)
    pb.set_sigma(q0)
    sig_fixed = pb.sigma.copy()
    C = _dense_cov(pb)
    for dq in (np.zeros(3), np.array([0.05, -0.1, 0.2]), np.array([-0.1, 0.3, -0.2])):
        assert pb.chi2(q0 + dq) == pytest.approx(_dense_chi2(pb, q0 + dq, C), rel=1e-10)
    # the estimate: LM on the whitened rows vs a generic minimiser of the dense misfit
    q_lm = _polish(pb, q0 + np.array([0.05, 0.1, -0.1]), set_sigma=False)
    res = minimize(lambda q: _dense_chi2(pb, q, C), q0, method="Nelder-Mead",
                   options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 20000})
    cov, _ = _covariance(pb, q_lm)
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(q_lm - res.x) <= 1e-3 * sd), (q_lm, res.x, sd)
    # same minimum: misfits within 1e-5 (the LM's stopping rule; 0.003 sigma of a step)
    assert abs(pb.chi2(q_lm) - res.fun) <= 1e-5, (pb.chi2(q_lm), res.fun)
    # the covariance: (J_raw' C^-1 J_raw)^-1 with the dense C
    J = _raw_jac(pb, q_lm)
    cov_dense = np.linalg.inv(J.T @ np.linalg.solve(C, J))
    np.testing.assert_allclose(cov, cov_dense, rtol=1e-5)
    # the budget: cov J' C^-1 C_k C^-1 J cov with dense C_k; parts add up to the variance
    assert np.array_equal(pb.sigma, sig_fixed)
    pb.set_sigma(q_lm)
    C = _dense_cov(pb)
    cov, _ = _covariance(pb, q_lm)
    J = _raw_jac(pb, q_lm)
    b = _error_budget(pb, q_lm, cov)
    e = np.nan_to_num(pb.predict(q_lm)["err"][0], nan=0.0).ravel()
    c = pb.onset_c.ravel()
    n_f = len(FEATS)
    blocks = np.kron(np.eye(len(imps)), np.ones((n_f, n_f)))
    C_meas = np.diag(pb.sig_meas.ravel() ** 2 - c ** 2) + np.outer(c, c) * blocks
    parts = {"measurement": C_meas, "library interpolation": np.diag(e ** 2),
             "model-error floor": np.diag((pb.model_error * pb.meas.ravel()) ** 2)}
    np.testing.assert_allclose(sum(parts.values()), C, rtol=1e-12, atol=1e-30)
    A = np.linalg.solve(C, J)  # C^-1 J
    dpar = np.diag(spec.jacobian_params(q_lm))
    for i, name in enumerate(spec.param_names):
        tot = 0.0
        for k, Ck in parts.items():
            v = float((cov @ A.T @ Ck @ A @ cov)[i, i])
            tot += v
            assert b["std"][name][k] == pytest.approx(abs(dpar[i]) * math.sqrt(v), rel=1e-5)
        assert tot == pytest.approx(cov[i, i], rel=1e-6)
        assert sum(b["variance_fraction"][name].values()) == pytest.approx(1.0, abs=1e-9)


# ------------------------------------------------------------------------ Monte Carlo
MC_MODEL, MC_PARAMS = "MX", {"E": 2.5e5, "tau": 0.05}


def _mc(lib, with_components, n=120, rel=(0.002, 0.003, 0.004, 0.006), onset=0.02):
    rng = np.random.default_rng(20261217)
    s = LibrarySettings(features=FEATS, model_error=0.0)
    spec = model_spec(MC_MODEL)
    names = spec.param_names
    q_true = spec.q_from_params(MC_PARAMS)
    zs = {k: [] for k in names}
    inside = []
    truth_V = (0.25, 0.4)
    truths = [_truth(V, MC_MODEL, MC_PARAMS) for V in truth_V]
    for _ in range(n):
        imps = []
        for V, tv in zip(truth_V, truths, strict=True):
            t0_std = onset * tv["t_u"]  # the onset dominates u_max, t_u and t_contact
            xi = rng.standard_normal()
            vals = {f: tv[f] * (1 + r * rng.standard_normal())
                    for f, r in zip(FEATS, rel, strict=True)}
            vals["u_max"] -= V * t0_std * xi
            vals["t_u"] -= t0_std * xi
            vals["t_contact"] -= t0_std * xi
            imp = _impact(V, vals, rel=rel, t0_std=t0_std)
            if not with_components:
                imp = ImpactData(V=V, **vals, uncertainty=imp.uncertainty)
            imps.append(imp)
        res = identify_library(imps, MC_MODEL, SETUP, library=lib, settings=s)
        sd = np.sqrt(np.diag(res.cov_q))
        for i, k in enumerate(names):
            lo, hi = res.intervals[k]
            inside.append(lo <= MC_PARAMS[k] <= hi)
            # z in the fit's coordinates q (where the covariance is stated; gamma's own std
            # is a linearisation of a strongly curved map near its bound)
            zs[k].append((res.q[i] - q_true[i]) / sd[i])
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in zs.items()}
    return float(np.mean(inside)), rms


def test_monte_carlo_intervals_cover_with_the_onset_covariance(lib):
    """MX (2 parameters) from two impacts, features with an injected shared onset error of
    2 % of t_u (measured: 95 % inside, rms z 1.04; weighed as independent: 75 %, 1.78)."""
    frac, rms = _mc(lib, True)
    # 240 intervals: binomial sd of a 95 % fraction 1.4 %; rms z of 120 draws within 15 %
    assert 0.91 <= frac <= 0.985, (frac, rms)
    for k, v in rms.items():
        assert 0.85 <= v <= 1.15, (k, rms)
    # the same data weighed as independent: the intervals are too narrow
    frac_i, rms_i = _mc(lib, False)
    assert frac_i < 0.88 and max(rms_i.values()) > 1.3, (frac_i, rms_i)
