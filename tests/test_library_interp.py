"""labqc.library.interp: kernels against scipy oracles, exactness, NaN runs, error estimate."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline, PchipInterpolator

from labqc.library import _interp_kernels as K
from labqc.library.interp import TableInterpolator, pchip_slopes, subgrid_error

RNG = np.random.default_rng(20261212)


def _nodes(n, lo=0.0, hi=5.0):
    """Strictly increasing, non-uniform nodes."""
    return np.cumsum(RNG.uniform(0.3, 1.0, n)) * (hi - lo) / n + lo


@pytest.mark.parametrize("n", [2, 3, 4, 7, 15])
def test_pchip_slopes_equal_scipy(n):
    x = _nodes(n)
    for y in (np.sin(2 * x), np.exp(x), np.r_[np.ones(n - n // 2), np.zeros(n // 2)]):
        ref = PchipInterpolator(x, y).derivative()(x)
        np.testing.assert_allclose(pchip_slopes(x, y), ref, rtol=1e-13, atol=1e-13,
                                   err_msg=f"PCHIP slopes, n={n}, tol 1e-13")


def test_pchip_slopes_split_at_nan():
    x = _nodes(12)
    y = np.cos(x)
    y[[0, 5]] = np.nan
    m = pchip_slopes(x, y)
    assert np.isnan(m[[0, 5]]).all()
    for sl in (slice(1, 5), slice(6, 12)):
        ref = PchipInterpolator(x[sl], y[sl]).derivative()(x[sl])
        np.testing.assert_allclose(m[sl], ref, rtol=1e-13, err_msg="PCHIP per valid run")


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 11])
def test_spline_slopes_equal_scipy_not_a_knot(n):
    c = _nodes(n)
    f = np.exp(np.sin(c))
    s = np.zeros(n)
    work = [np.zeros(n) for _ in range(4)]
    K._spline_slopes(c, f, 0, n - 1, s, *work)
    ref = CubicSpline(c, f, bc_type="not-a-knot").derivative()(c)
    np.testing.assert_allclose(s, ref, rtol=1e-12, atol=1e-12,
                               err_msg=f"not-a-knot slopes, n={n}, tol 1e-12")


def test_two_axis_table_equals_composite_scipy():
    c1 = _nodes(8)
    x = np.linspace(-3, 3, 31)
    F = np.exp(0.4 * np.sin(c1[:, None]) + 0.3 * np.cos(1.3 * x[None, :]))
    ti = TableInterpolator([c1], x, {"Pi_u": F, "Pi_rest": 0.5 * F})
    qc = RNG.uniform(c1[0], c1[-1], 200)
    qx = RNG.uniform(-3, 3, 200)
    got = ti([qc], qx)
    cols = PchipInterpolator(x, np.log(F), axis=1)(qx)  # (8, 200): log for Pi_u
    ref_u = np.exp([CubicSpline(c1, cols[:, k])(qc[k]) for k in range(qc.size)])
    cols = PchipInterpolator(x, 0.5 * F, axis=1)(qx)    # linear for Pi_rest
    ref_r = np.array([CubicSpline(c1, cols[:, k])(qc[k]) for k in range(qc.size)])
    np.testing.assert_allclose(got["Pi_u"], ref_u, rtol=1e-12, err_msg="Pi_u vs scipy, 1e-12")
    np.testing.assert_allclose(got["Pi_rest"], ref_r, rtol=1e-12, err_msg="Pi_rest, 1e-12")


def test_four_axis_table_equals_nested_scipy():
    a, b, c = _nodes(4), _nodes(5), _nodes(3)
    x = np.linspace(-1, 1, 9)
    A, B, C, X = np.meshgrid(a, b, c, x, indexing="ij")
    F = 1.0 + 0.2 * np.sin(A) * np.cos(B) + 0.1 * C**2 + 0.05 * X
    ti = TableInterpolator([a, b, c], x, {"Pi_rest": F})
    q = [RNG.uniform(v[0], v[-1], 30) for v in (a, b, c, x)]
    got = ti(q[:3], q[3])["Pi_rest"]
    ref = []
    for k in range(30):
        P = PchipInterpolator(x, F, axis=3)(q[3][k])           # (4, 5, 3)
        Q = CubicSpline(c, P, axis=2)(q[2][k])                   # (4, 5)
        S = CubicSpline(b, Q, axis=1)(q[1][k])                   # (4,)
        ref.append(CubicSpline(a, S)(q[0][k]))
    np.testing.assert_allclose(got, ref, rtol=1e-12, err_msg="4-D vs nested scipy, 1e-12")


def test_exact_for_cubics_in_shape_and_lines_in_x():
    c1 = _nodes(6)
    x = np.linspace(-3, 3, 13)
    F = (1 + 0.3 * c1 - 0.2 * c1**2 + 0.05 * c1**3)[:, None] + 0.1 * x[None, :]
    ti = TableInterpolator([c1], x, {"Pi_rest": F})
    qc = RNG.uniform(c1[0], c1[-1], 100)
    qx = RNG.uniform(-3, 3, 100)
    exact = 1 + 0.3 * qc - 0.2 * qc**2 + 0.05 * qc**3 + 0.1 * qx
    np.testing.assert_allclose(ti([qc], qx)["Pi_rest"], exact, rtol=1e-12,
                               err_msg="a cubic in shape x a line in x is reproduced, 1e-12")


def test_monotone_data_give_monotone_curves():
    x = np.linspace(-3, 3, 25)
    y = 1.0 / (1.0 + np.exp(-6 * x))  # steep step: a cubic spline would overshoot
    ti = TableInterpolator([], x, {"Pi_rest": y})
    q = np.linspace(-3, 3, 2001)
    v = ti([], q)["Pi_rest"]
    assert np.all(np.diff(v) >= -1e-15), "PCHIP along Pi_tau_theta must stay monotone"
    assert v.min() >= y.min() - 1e-15 and v.max() <= y.max() + 1e-15, "no overshoot"


def test_nan_nodes_only_affect_their_cells():
    c1 = _nodes(6)
    x = np.linspace(-3, 3, 13)
    F = np.exp(0.1 * c1[:, None] + 0.2 * np.sin(x[None, :]))
    F[5, :4] = np.nan  # the last shape column has no result at small x (like PL beta = 1)
    ti = TableInterpolator([c1], x, {"Pi_u": F})
    # queries in the cells between shape nodes 0..4 use the valid run 0..4 only
    qc = RNG.uniform(c1[0], c1[4], 50)
    qx = RNG.uniform(-3, x[3], 50)
    got = ti([qc], qx)["Pi_u"]
    cols = PchipInterpolator(x, np.log(F[:5]), axis=1)(qx)
    ref = np.exp([CubicSpline(c1[:5], cols[:, k])(qc[k]) for k in range(50)])
    np.testing.assert_allclose(got, ref, rtol=1e-12, err_msg="valid-run spline, 1e-12")
    # queries in the last shape cell at small x have no value
    bad = ti([np.full(5, 0.5 * (c1[4] + c1[5]))], np.linspace(-3, x[3] - 1e-9, 5))["Pi_u"]
    assert np.isnan(bad).all()
    # the same cell is fine where the column is valid (x >= x[4] uses nodes 4, 5)
    ok = ti([np.full(5, 0.5 * (c1[4] + c1[5]))], np.linspace(x[4], 3, 5))["Pi_u"]
    assert np.isfinite(ok).all()


def test_error_estimate_is_zero_for_exact_data_and_scales_with_h():
    # exact data -> zero estimate
    c1 = _nodes(9)
    x = np.linspace(-3, 3, 25)
    lin = (1 + 0.1 * c1)[:, None] + 0.05 * x[None, :]
    err = subgrid_error([c1], x, {"Pi_rest": lin})["Pi_rest"]
    assert err.shape == (8, 24)
    assert np.nanmax(err) < 1e-12, "linear data must give a zero error estimate"

    # smooth data: the estimate bounds the true error at cell centres and falls with h
    def f(s, xx):
        return 0.5 + 0.3 * np.sin(1.5 * s)[..., None] * np.cos(0.8 * xx)

    est, true = [], []
    for n in (9, 17):
        s = np.linspace(0, 3, n)
        xx = np.linspace(-3, 3, 2 * n - 1)
        e = subgrid_error([s], xx, {"Pi_rest": f(s, xx)})["Pi_rest"]
        ti = TableInterpolator([s], xx, {"Pi_rest": f(s, xx)})
        sc = 0.5 * (s[1:] + s[:-1])
        xc = 0.5 * (xx[1:] + xx[:-1])
        S, X = np.meshgrid(sc, xc, indexing="ij")
        got = ti([S.ravel()], X.ravel())["Pi_rest"].reshape(S.shape)
        exact = 0.5 + 0.3 * np.sin(1.5 * S) * np.cos(0.8 * X)
        t = np.abs(got - exact)
        assert np.mean(t <= e) >= 0.95, f"estimate must cover >= 95 % of cell centres (n={n})"
        est.append(np.median(e))
        true.append(np.median(t))
    assert est[1] < est[0] / 3, f"estimate falls with h: {est}"
    assert true[1] < true[0], f"true error falls with h: {true}"


def test_contracted_axis_gives_the_same_interpolant():
    """TableInterpolator.contract: fixing one smooth axis first (its spline weights applied
    to node values and x-slopes) gives the full interpolant to rounding (1e-12). The last
    smooth axis (the one the kernel contracts first) is contracted cell by cell with the
    valid-run weights, so that holds in every x cell, also next to a missing node (same
    values, same missing values); for another axis complete_cells marks the x cells next to
    a missing node, where the full interpolant must be used."""
    rng = np.random.default_rng(11)
    c1, c2, x = np.linspace(0, 1, 6), np.array([0.0, 0.2, 0.3, 0.4, 0.45]), np.linspace(-2, 2, 9)
    vals = {"Pi_u": np.exp(rng.normal(0, 0.1, (6, 5, 9))), "Pi_rest": rng.uniform(0.1, 0.9,
                                                                                   (6, 5, 9))}
    vals["Pi_rest"][2, 3, 7] = np.nan  # one missing node
    vals["Pi_rest"][4, 1, 2] = np.nan  # and one whose neighbours in c2 leave a run of one
    vals["Pi_rest"][4, 0, 2] = np.nan
    full = TableInterpolator([c1, c2], x, vals)
    n = 400
    n_missing = 0
    for nu in (0.0, 0.3, 0.37, 0.45):
        con = full.contract(1, nu)
        assert con.complete_cells.all(), "the last axis is contracted in every cell"
        q1, qx = rng.uniform(0, 1, n), rng.uniform(-2, 2, n)
        qx[:100] = rng.uniform(x[6], x[8], 100)  # the cells next to the missing node
        qx[100:150] = rng.uniform(x[1], x[3], 50)
        a = con([q1], qx)
        b = full([q1, np.full(n, nu)], qx)
        for k in vals:
            assert np.array_equal(np.isnan(a[k]), np.isnan(b[k])), f"{k} at nu={nu}: NaNs"
            ok = np.isfinite(b[k])
            assert ok.sum() > n // 2
            np.testing.assert_allclose(a[k][ok], b[k][ok], rtol=1e-12,
                                       err_msg=f"{k} at nu={nu}")
        n_missing += int(np.isnan(b["Pi_rest"]).sum())
    assert n_missing > 0, "some queries' stencils need the missing nodes (no value)"
    for s1 in (0.0, 0.55):  # the first axis: exact where the table is complete
        con = full.contract(0, s1)
        q2, qx = rng.uniform(0, 0.45, n), rng.uniform(-2, 2, n)
        a = con([q2], qx)
        b = full([np.full(n, s1), q2], qx)
        cell = np.clip(np.searchsorted(x, qx, side="right") - 1, 0, x.size - 2)
        ok = con.complete_cells[cell]
        assert not con.complete_cells[6] and not con.complete_cells[7] and ok.any()
        for k in vals:
            np.testing.assert_allclose(a[k][ok], b[k][ok], rtol=1e-12,
                                       err_msg=f"{k} at shape={s1}")