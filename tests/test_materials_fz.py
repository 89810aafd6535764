"""Tests of the fractional Zener solid FZ and of its machinery: the two-parameter
Mittag-Leffler function and the Dirichlet fits keyed by a tuple of shape values.

Oracles (tests/naive_materials.py and here): the power series in mpmath with enough digits,
the large-argument expansion and the spectral integral, closed forms for q = 1/2 and q = 1
(the SLS), adaptive quadrature of J, graded Gauss-Legendre quadrature of the interconversion
identities, QUADPACK Fourier integrals of R(t) for R*, dense-grid errors of the Dirichlet
series, solver convergence, and an identification round trip.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import IntegrationWarning, quad
from scipy.special import erfcx

from labqc.errors import LabqcError
from labqc.materials import (
    MODEL_NAMES,
    SLS,
    SRKV,
    FractionalZener,
    LogCreep,
    PowerLaw,
    material,
    mittag_leffler,
)
from labqc.materials import models as models_mod
from labqc.materials import dirichlet as dmod
from labqc.materials.mittag_leffler import _ml2_neg
from tests import naive_materials as nv


# =============================================================================================
# E_{beta,b}
# =============================================================================================
def _xs(q: float) -> list[float]:
    """Arguments where the mpmath series stays affordable (x^(1/q) <= 200)."""
    return [x for x in (1e-10, 1e-3, 0.3, 1.0, 3.0, 10.0, 30.0) if x ** (1.0 / q) <= 200.0]


@pytest.mark.parametrize("q", [0.1, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("b", [0.5, 1.5, 2.0, 3.0])
def test_ml2_against_the_power_series(q, b):
    for x in _xs(q):
        ref = nv.ml2_series_mp(x, q, b)
        got = mittag_leffler(-x, q, b)
        assert got == pytest.approx(ref, rel=1e-11, abs=0.0), (
            f"E_{{{q},{b}}}(-{x:g}) vs the power series in mpmath (1e-11)")


@pytest.mark.parametrize("q", [0.1, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("b", [1.0, 2.0])
def test_ml2_complement_against_the_power_series(q, b):
    """1/Gamma(b) - E_{q,b}(-x) without cancellation, also where it is ~1e-10."""
    for x in _xs(q):
        ref = nv.ml2_series_mp(x, q, b, complement=True)
        got = float(_ml2_neg(np.array(x), q, b, complement=True))
        assert got == pytest.approx(ref, rel=3e-12, abs=0.0), (
            f"1/Gamma({b}) - E_{{{q},{b}}}(-{x:g}) vs mpmath series (3e-12)")
        plain = float(_ml2_neg(np.array(x), q, b))
        assert plain + got == pytest.approx(1.0 / math.gamma(b), rel=0.0, abs=1e-13), (
            "E + complement = 1/Gamma(b) (1e-13 absolute)")


@pytest.mark.parametrize("q", [0.3, 0.5, 0.9, 0.999])
def test_ml2_large_argument_expansion(q):
    for x in (1e4, 1e6, 1e10, 1e100):
        ref = nv.ml_asymptotic(x, q, K=10, b=2.0)
        assert mittag_leffler(-x, q, 2.0) == pytest.approx(ref, rel=1e-12, abs=0.0), (
            f"E_{{{q},2}}(-{x:g}) vs the asymptotic expansion (1e-12)")
        got = float(_ml2_neg(np.array(x), q, 2.0, complement=True))
        assert got == pytest.approx(1.0 - ref, rel=1e-13, abs=0.0), "complement (1e-13)"


def test_ml2_half_closed_form_and_quadrature():
    """E_{1/2,2}(-x) = 2/(sqrt(pi) x) - (1 - erfcx(x))/x^2 (from E_{a,b}(z) = z E_{a,a+b}(z)
    + 1/Gamma(b) and E_{1/2} = erfcx), and t E_{1/2,2}(-sqrt t) = int_0^t erfcx(sqrt s) ds."""
    x = np.logspace(0, 6, 25)  # the closed form cancels below x ~ 1
    ref = 2.0 / (math.sqrt(math.pi) * x) - (1.0 - erfcx(x)) / x**2
    assert_allclose(mittag_leffler(-x, 0.5, 2.0), ref, rtol=1e-12,
                    err_msg="E_{1/2,2} vs its erfcx closed form (1e-12)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        for t in (1e-8, 1e-3, 0.5, 4.0, 300.0):
            v = quad(lambda s: float(erfcx(math.sqrt(s))), 0.0, t, epsabs=0.0, epsrel=1e-13,
                     limit=400)[0]
            got = t * mittag_leffler(-math.sqrt(t), 0.5, 2.0)
            assert got == pytest.approx(v, rel=1e-12, abs=0.0), (
                f"t E_{{1/2,2}}(-sqrt t) = int erfcx(sqrt s) ds at t={t:g} (1e-12)")


def test_ml2_beta_one_closed_forms():
    x = np.concatenate(([0.0, 1e-300, 1e-120], np.logspace(-12, 2.5, 60), [1e300, np.inf]))
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = np.where(x > 0, -np.expm1(-x) / x, 1.0)
    ref[-1] = 0.0
    assert_allclose(mittag_leffler(-x, 1.0, 2.0), ref, rtol=1e-15, err_msg="(1-e^-x)/x")
    comp = _ml2_neg(x, 1.0, 2.0, complement=True)
    for xv, c in zip(x[1:-2], comp[1:-2], strict=True):
        if xv > 1e-100:
            ref_c = nv.ml2_series_mp(float(xv), 1.0, 2.0, complement=True)
        else:  # 1 - (1 - e^-x)/x = x/2 - x^2/6 + ...
            ref_c = 0.5 * xv
        assert c == pytest.approx(ref_c, rel=1e-14, abs=0.0), f"1 - (1-e^-x)/x at {xv:g}"
    assert comp[0] == 0.0 and comp[-1] == 1.0
    assert_allclose(_ml2_neg(x, 1.0, 1.0, complement=True), -np.expm1(-x), rtol=0.0, atol=0.0)


def test_ml2_limits_and_errors():
    for q, b in ((0.3, 2.0), (0.7, 0.5), (1.0, 2.0)):
        assert mittag_leffler(0.0, q, b) == pytest.approx(1.0 / math.gamma(b), rel=1e-15)
        assert mittag_leffler(-math.inf, q, b) == 0.0
    assert mittag_leffler(-0.7, 0.4) == mittag_leffler(-0.7, 0.4, 1.0), "b = 1 is E_beta"
    with pytest.raises(LabqcError, match=r"b must be in \(0, 3\]"):
        mittag_leffler(-1.0, 0.5, 0.0)
    with pytest.raises(LabqcError, match=r"b must be in \(0, 3\]"):
        mittag_leffler(-1.0, 0.5, 3.5)
    with pytest.raises(LabqcError, match="b must be 1 or 2"):
        mittag_leffler(-1.0, 1.0, 1.5)
    with pytest.raises(LabqcError, match="z <= 0"):
        mittag_leffler(1.0, 0.5, 2.0)


# =============================================================================================
# Dirichlet fits keyed by the tuple of shape values, facts from the registry
# =============================================================================================
def test_fit_cache_keyed_by_shape_values():
    dmod.clear_cache()
    for m in (PowerLaw(E0=2e5, beta=0.3, tau=0.5), SRKV(E_inf=1e5, gamma=0.9, tau=0.5),
              LogCreep(E0=1e6, lam=3.0, tau=0.1)):
        assert dmod.shape_values(m) == (m.shape,)
        m.dirichlet(1e-4, 1.0, rtol=1e-4)
    assert dmod._fit_cached.cache_info().currsize == 3
    # the same fit through the scalar and the tuple form of relaxation_from_fit
    x = np.logspace(-3, 2, 7)
    assert_allclose(dmod.relaxation_from_fit("SRKV", 0.9, x),
                    dmod.relaxation_from_fit("SRKV", (0.9,), x), rtol=0.0, atol=0.0)


def test_fit_needs_a_declared_dimensionless_J():
    with pytest.raises(LabqcError, match="declares no dimensionless creep compliance"):
        dmod._fit_cached("SLS", (0.5,), -2, 2, 1e-4)


def test_extra_retardation_times_enter_the_basis():
    """J = 1 + (1 - e^{-x/l0}) with l0 between the log-spaced times: with l0 in lam_extra the
    fit is exact (rounding), without it 8 terms per decade leave a visible error."""
    l0 = 10.0**0.37

    def jf(x):
        return 1.0 - np.expm1(-x / l0)

    fit = dmod.fit_dirichlet(jf, 1.0, 1e-2, 1e2, 1e-12, fluid=False, lam_extra=(l0,))
    assert fit.max_rel_error <= 1e-12 and fit.terms_per_decade == 1
    assert_allclose(fit.lam_i[np.argmax(fit.J_i)], l0, rtol=1e-15)
    *_, err = dmod._fit_once(jf, 1.0, 1e-2, 1e2, 8, False, 0.0)
    assert err > 1e-12, f"without the extra time the 8/decade error is {err:.2g}"



# =============================================================================================
# the fractional Zener solid
# =============================================================================================
FZ_CASES = [
    FractionalZener(E0=2.0e5, alpha=0.6, q=0.5, tau=0.02),
    FractionalZener(E0=2.0e5, alpha=0.9, q=0.3, tau=0.02),
    FractionalZener(E0=2.0e5, alpha=0.05, q=0.8, tau=0.02),
    FractionalZener(E0=2.0e5, alpha=0.99, q=0.95, tau=0.02),
]
FZ_IDS = [repr(m) for m in FZ_CASES]


def _J_series(m: FractionalZener, t: float) -> float:
    """J(t) = 1/E0 + (alpha/E_inf)(1 - E_q(-y)), y = (t/tau_eps)^q, E_q by the mpmath series."""
    y = (t / m.tau_eps) ** m.q
    return 1.0 / m.E0 + m.alpha / m.E_inf * nv.ml2_series_mp(y, m.q, 1.0, complement=True)


def test_fz_registry_factory_and_validation():
    assert "FZ" in MODEL_NAMES and "FZ" in models_mod.MODEL_NAMES
    m = material("FZ", E0=2e5, alpha=0.6, q=0.5, tau=0.02, nu=0.3)
    assert isinstance(m, FractionalZener) and material(m.name, **m.params) == m
    assert m.params == {"E0": 2e5, "alpha": 0.6, "q": 0.5, "tau": 0.02, "nu": 0.3}
    assert (m.E_ref, m.J0, m.shape, m.is_fluid) == (2e5, 1.0 / 2e5, 0.6, False)
    assert m.E_inf == pytest.approx(0.4 * 2e5, rel=1e-15)
    assert m.tau_eps == pytest.approx(0.02 * 0.4**-2.0, rel=1e-15)
    info = m.info
    assert info.key == "FZ" and info.fixed == ("q",) and info.shape == "alpha"
    assert info.kernel is None and info.modulus == "E0" and not info.fluid
    assert info.aux["Y_eq"](2e5, 0.6) == pytest.approx(0.4 * 2e5, rel=1e-15)
    for kw, msg in (({"q": 0.0}, r"q must be in \(0, 1\]"), ({"q": 1.2}, r"q must be in"),
                    ({"alpha": 1.0}, r"alpha must be in \(0, 1\)"),
                    ({"tau": -1.0}, "tau must be > 0"), ({"E0": 0.0}, "E0 must be > 0")):
        with pytest.raises(LabqcError, match=msg):
            material("FZ", **{"E0": 2e5, "alpha": 0.6, "q": 0.5, "tau": 0.02, **kw})
    with pytest.raises(LabqcError, match="missing parameter"):
        material("FZ", E0=2e5, alpha=0.6, tau=0.02)


@pytest.mark.parametrize("m", FZ_CASES, ids=FZ_IDS)
def test_fz_creep_against_the_series(m):
    for x in (1e-9, 1e-5, 1e-2, 0.3, 1.0, 3.0, 10.0, 100.0):
        t = x * m.tau
        if (t / m.tau_eps) ** (1.0 / m.q) > 200.0:  # the mpmath series would be too long
            continue
        assert m.J(t) == pytest.approx(_J_series(m, t), rel=1e-12, abs=0.0), (
            f"{m}: J at t/tau={x:g} vs mpmath series (1e-12)")
    assert m.J(0.0) == 1.0 / m.E0
    # long times: J -> 1/E_inf with the tail (1/E_inf - 1/E0) y^-1/Gamma(1-q)
    t = m.tau_eps * 1e12 ** (1.0 / m.q)
    tail = (1.0 / m.E_inf - 1.0 / m.E0) / (1e12 * math.gamma(1.0 - m.q))
    assert m.J(t) == pytest.approx(1.0 / m.E_inf - tail, rel=1e-13, abs=0.0)


@pytest.mark.parametrize("m", FZ_CASES, ids=FZ_IDS)
def test_fz_relaxation_against_the_spectral_integral(m):
    for x in (1e-6, 1e-3, 0.1, 1.0, 10.0, 1e3, 1e6):
        ref = m.E0 * (1.0 - m.alpha + m.alpha * nv.ml_spectral(x**m.q, m.q))
        assert m.R(x * m.tau) == pytest.approx(ref, rel=1e-11, abs=0.0), (
            f"{m}: R at t/tau={x:g} vs the spectral integral of E_q (1e-11)")
    assert m.R(0.0) == m.E0


@pytest.mark.parametrize("m", FZ_CASES, ids=FZ_IDS)
def test_fz_creep_integral_against_quadrature(m):
    for x in (1e-12, 1e-6, 1e-3, 0.1, 1.0, 30.0, 1e3):
        t = x * m.tau
        ref = nv.quad_J_integral(m.J, t, m.tau)
        assert m.J_integral(t) == pytest.approx(ref, rel=1e-11, abs=0.0), (
            f"{m}: int_0^t J at t/tau={x:g} vs QUADPACK (1e-11)")
    assert m.J_integral(0.0) == 0.0


@pytest.mark.parametrize("m", FZ_CASES, ids=FZ_IDS)
def test_fz_interconversion_identities(m):
    """L[R] L[J] = 1/s^2, i.e. int_0^t R(t-s) J(s) ds = t (graded Gauss-Legendre quadrature,
    tests/naive_materials.convolution_identity), and its derivative
    R(t) J(0+) + int_0^t R(t-s) J'(s) ds = 1 by QUADPACK in u = s^q, where
    J'(s) ds = (alpha/E_inf) tau_eps^-q / q * E_{q,q}(-u tau_eps^-q) du has no singularity."""
    q, c = m.q, m.tau_eps ** -m.q

    def integrand(u):
        s_ = min(u ** (1.0 / q), t)
        return (float(m.R(t - s_)) * m.alpha / m.E_inf * c / q
                * mittag_leffler(-u * c, q, q))

    for x in (1e-3, 0.1, 1.0, 10.0, 1e3):
        t = x * m.tau
        v = nv.convolution_identity(m.R, m.J, t)
        assert v == pytest.approx(1.0, rel=1e-9, abs=0.0), (
            f"{m}: int R(t-s) J(s) ds / t at t/tau={x:g} (1e-9; requirement 1e-4)")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IntegrationWarning)
            tq = t**q
            pts = [tq * f for f in (1e-6, 1e-3, 0.1, 0.5, 0.9, 0.999, 1.0 - 1e-6)]
            edges = [0.0, *pts, tq]
            dj = math.fsum(quad(integrand, a, b, epsabs=0.0, epsrel=1e-13, limit=400)[0]
                           for a, b in zip(edges[:-1], edges[1:], strict=True))
        d = m.R(t) * m.J0 + dj
        assert d == pytest.approx(1.0, rel=1e-9, abs=0.0), (
            f"{m}: R(t) J(0) + int R(t-s) J'(s) ds at t/tau={x:g} (1e-9; requirement 1e-4)")


@pytest.mark.parametrize("m", FZ_CASES[:3], ids=FZ_IDS[:3])
def test_fz_complex_modulus_against_the_fourier_integral_of_R(m):
    for wt in (1e-2, 1.0, 1e2):
        w = wt / m.tau
        ref = nv.fourier_modulus(m.R, m.E_inf, w)
        got = m.complex_modulus(w)
        assert abs(got / ref - 1.0) < 1e-10, f"{m}: R* at w tau={wt:g} vs Fourier of R (1e-10)"
    assert m.complex_modulus(0.0) == pytest.approx(m.E_inf, rel=1e-15)
    assert abs(m.complex_modulus(1e12 / m.tau) / m.E0 - 1.0) < 1e-12 ** m.q * 10.0


@pytest.mark.parametrize("alpha", [0.01, 0.6, 0.99])
def test_fz_q_one_is_the_sls(alpha):
    fz = FractionalZener(E0=2e5, alpha=alpha, q=1.0, tau=0.02)
    sls = SLS(E0=2e5, alpha=alpha, tau=0.02)
    t = 0.02 * np.concatenate(([0.0], np.logspace(-10, 4, 141)))
    assert_allclose(fz.J(t), sls.J(t), rtol=1e-14, err_msg="J (1e-14)")
    assert_allclose(fz.J_integral(t), sls.J_integral(t), rtol=1e-14, err_msg="int J (1e-14)")
    assert_allclose(fz.R(t), sls.R(t), rtol=1e-15, err_msg="R (1e-15)")
    w = np.concatenate(([0.0], np.logspace(-4, 4, 33) / 0.02))
    assert_allclose(fz.complex_modulus(w), sls.complex_modulus(w), rtol=1e-15, err_msg="R*")
    a, b = fz.dirichlet(1e-5, 1.0), sls.dirichlet(1e-5, 1.0)
    assert a.exact and b.exact and a.model == "FZ"
    assert (a.J0, a.inv_eta) == (b.J0, b.inv_eta)
    assert_allclose(a.J_i, b.J_i, rtol=0.0, atol=0.0)
    assert_allclose(a.lam_i, b.lam_i, rtol=0.0, atol=0.0)
    assert a.max_rel_error < 1e-14


def _dense_error(series, m, per_decade: int = 400) -> float:
    lo, hi = math.log10(series.t_min), math.log10(series.t_max)
    t = np.logspace(lo, hi, int(math.ceil((hi - lo) * per_decade)) + 1)
    return float(np.max(np.abs(series.J(t) / m.J(t) - 1.0)))


@pytest.mark.parametrize("rtol", [1e-3, 1e-4, 1e-6])
@pytest.mark.parametrize("m", [
    *FZ_CASES,
    FractionalZener(E0=2.0e5, alpha=0.5, q=0.05, tau=0.02),
    FractionalZener(E0=2.0e5, alpha=0.9, q=0.99, tau=0.02),
    FractionalZener(E0=2.0e5, alpha=0.9999, q=0.999, tau=0.02),
], ids=repr)
def test_fz_dirichlet_error_bound(m, rtol):
    """The fitted series meets rtol on its window, checked on a 400-per-decade grid
    (1 % sampling slack as for PL/SRKV/LOG), for windows far below, around and above tau."""
    for t_min, t_max in ((1e-9, 1e-5), (1e-6, 1e-2), (1e-5, 1.0), (1e-3, 1e3), (1.0, 1e6)):
        d = m.dirichlet(t_min, t_max, rtol=rtol)
        assert not d.exact and d.model == "FZ" and d.J0 == m.J0 and d.inv_eta == 0.0
        assert np.all(d.J_i >= 0.0) and np.all(d.lam_i > 0.0)
        assert d.t_min <= t_min * (1 + 1e-12) and d.t_max >= t_max * (1 - 1e-12)
        assert d.max_rel_error <= rtol, f"{m}: reported {d.max_rel_error:.2g} > {rtol:g}"
        dense = _dense_error(d, m)
        assert dense <= 1.01 * d.max_rel_error + 1e-14, (
            f"{m}: dense error {dense:.3g} > reported {d.max_rel_error:.3g} on "
            f"{d.t_min:g}..{d.t_max:g} s")


def test_fz_dirichlet_cache_key_holds_both_shape_values():
    dmod.clear_cache()
    a = FractionalZener(E0=1e5, alpha=0.6, q=0.5, tau=0.1)
    b = FractionalZener(E0=3e3, alpha=0.6, q=0.5, tau=1.0)  # same (alpha, q): a cache hit
    c = FractionalZener(E0=1e5, alpha=0.6, q=0.7, tau=0.1)  # another q: a new fit
    assert dmod.shape_values(a) == (0.6, 0.5)
    da = a.dirichlet(1e-4, 1e-1)
    db = b.dirichlet(1e-3, 1.0)
    info = dmod._fit_cached.cache_info()
    assert (info.hits, info.misses) == (1, 1)
    assert_allclose(db.lam_i, da.lam_i * 10.0, rtol=1e-15)
    dc = c.dirichlet(1e-4, 1e-1)
    assert dmod._fit_cached.cache_info().misses == 2
    assert not np.array_equal(dc.J_i, da.J_i)


# =============================================================================================
# FZ through the solver and the identification
# =============================================================================================
def test_fz_q_one_simulates_as_the_sls():
    from labqc.solvers import Impactor, Specimen, simulate

    imp = Impactor(R=0.025, M=6.28, V=0.3)
    a = simulate(FractionalZener(E0=2e5, alpha=0.6, q=1.0, tau=0.02), imp, Specimen(),
                 tol=1e-5)
    b = simulate(SLS(E0=2e5, alpha=0.6, tau=0.02), imp, Specimen(), tol=1e-5)
    assert a.solver == b.solver == "mdr"
    assert a.u_max == pytest.approx(b.u_max, rel=1e-4), "u_max: FZ(q=1) = SLS (1e-4)"
    assert a.v_final == pytest.approx(b.v_final, rel=1e-4), "v_final: FZ(q=1) = SLS (1e-4)"


def test_fz_fractional_simulation_converges():
    """q = 1/2 runs on the Dirichlet fast path; it has no closed-form kernel for the
    convolution path, so check convergence instead: the tol = 1e-4 and 1e-5 runs agree with
    a tol = 1e-6 run within their tolerances."""
    from labqc.solvers import Impactor, Specimen, simulate

    m = FractionalZener(E0=2e5, alpha=0.6, q=0.5, tau=0.02)
    imp = Impactor(R=0.025, M=6.28, V=0.3)
    with pytest.raises(LabqcError, match="method='prony'"):
        simulate(m, imp, Specimen(), method="convolution")
    ref = simulate(m, imp, Specimen(), tol=1e-6)
    assert ref.settings["prony_max_rel_error"] <= 1e-7
    assert not ref.settings["prony_exact"]
    for tol in (1e-4, 1e-5):
        r = simulate(m, imp, Specimen(), tol=tol)
        for key in ("u_max", "v_final", "a_max", "t_contact"):
            assert getattr(r, key) == pytest.approx(getattr(ref, key), rel=tol), (
                f"{key} at tol={tol:g} vs tol=1e-6 (within tol)")
    # creep makes it softer and lossier than the elastic limit with E0 (alpha = 0.6 relaxes)
    el = simulate(material("ELASTIC", E=2e5), imp, Specimen(), tol=1e-5)
    assert ref.u_max > el.u_max and ref.v_final < el.v_final


def test_fz_identify_round_trip():
    """identify(..., library="simulate", fixed={"q": 0.5}) on an analysed synthetic trace of
    an FZ foam finds alpha, E0 and tau again (within a few sigma of the trace noise), with q
    carried through unchanged, and the re-simulation verifies."""
    from labqc.identify import ImpactData, RigSetup, identify
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace
    from labqc.solvers import Specimen, simulate

    setup = RigSetup(friction_force=0.0)
    mat = material("FZ", E0=2e5, alpha=0.6, q=0.5, tau=0.02)
    r = simulate(mat, setup.impactor(0.3), Specimen(), tol=1e-5)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), 0.3, 0.0, seed=3)
    kin = analyse_impact(tr, RigParams(M=setup.M, R=setup.R, surface_position=0.03))
    imp = ImpactData.from_kinematics(kin, tr, label="fz")
    with pytest.raises(LabqcError, match="needs the fixed parameter"):
        identify([imp], "FZ", setup, library="simulate")
    idn = identify([imp], "FZ", setup, library="simulate", fixed={"q": 0.5},
                   refine_traces=True)
    assert idn.parameters["q"] == 0.5 and idn.confidence["q"] == 0.0
    assert idn.verification.passed
    assert idn.parameters["alpha"] == pytest.approx(0.6, abs=5 * idn.confidence["alpha"] + 1e-3)
    assert idn.parameters["E0"] == pytest.approx(2e5, abs=5 * idn.confidence["E0"] + 2e3)
    assert idn.parameters["tau"] == pytest.approx(0.02, abs=5 * idn.confidence["tau"] + 2e-4)
    assert isinstance(idn.material, FractionalZener) and idn.material.q == 0.5


def test_fz_library_tables_build_from_the_declaration(tmp_path):
    """``labqc library build --grid quick --models FZ`` builds the table the registry
    declares (axes alpha, q, Pi_tau_theta); its look-up at a node is that node's simulation."""
    from typer.testing import CliRunner

    from labqc.cli import app
    from labqc.library import load_library
    from labqc.library.builder import BuildSettings, evaluate_point
    from labqc.library.grid import default_grid

    assert [t.axes[1].name for t in default_grid().tables if t.model == "FZ"] == ["q"]
    out = tmp_path / "fz.h5"
    res = CliRunner().invoke(app, ["library", "build", "--grid", "quick", "--models", "FZ",
                                   "--out", str(out), "--workers", "1", "--quiet",
                                   "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["n_points"] == 3 * 2 * 9 and rep["n_failed"] == 0
    lib = load_library(out)
    assert list(lib.models) == ["FZ"]
    x = lib.table("FZ").spec.axes[-1].values[4]
    r = lib.lookup("FZ", shape=0.6, Pi_tau_theta=x, fixed={"q": 0.5})
    st, v, _, _ = evaluate_point("FZ", "halfspace", 0.6, 0.0, 0.0, x, 1e-3, BuildSettings(),
                                 fixed={"q": 0.5})
    assert st == 0 and r["Pi_u"] == pytest.approx(v[0], rel=1e-12), "node = its simulation"


def test_fz_product_spec():
    """A product spec for an FZ foam: q is given under [identification.fixed], alpha bands
    are accepted; a spec without q says what is missing."""
    from pathlib import Path

    from labqc.qc.spec import parse_spec

    text = (Path(__file__).resolve().parent.parent / "calibration" / "specs"
            / "sylomer-sr110d.toml").read_text(encoding="utf-8")
    head = text[: text.index("[identification]")]
    ident = ('[identification]\nmodel = "FZ"\nrefine = false\nverify = true\n\n'
             '[identification.bands]\nalpha = { min = 0.5, max = 0.7 }\n'
             'tau = { min = 0.01, max = 0.03 }\n')
    with pytest.raises(LabqcError, match=r"identification\.fixed\.q is missing"):
        parse_spec(head + ident)
    spec = parse_spec(head + ident + "\n[identification.fixed]\nq = 0.5\n")
    assert spec.identification.model == "FZ" and spec.identification.fixed == {"q": 0.5}
    with pytest.raises(LabqcError, match="q"):
        parse_spec(head + ident + "\n[identification.fixed]\nq = 1.5\n")
