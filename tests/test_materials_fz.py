"""Tests of the two-parameter Mittag-Leffler function and the Dirichlet fits keyed by a tuple
of shape values (the machinery the fractional Zener solid FZ needs).

Oracles (tests/naive_materials.py and here): the power series in mpmath with enough digits,
the large-argument expansion, closed forms for beta = 1/2 and beta = 1, adaptive quadrature.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import IntegrationWarning, quad
from scipy.special import erfcx

from labqc.errors import LabqcError
from labqc.materials import SRKV, LogCreep, PowerLaw, mittag_leffler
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
