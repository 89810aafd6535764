"""The batched, bounded Levenberg-Marquardt (labqc.identify.lm) against closed forms.

Oracles: the normal-equation solution of a linear least-squares problem, the exact zero of
an exponential fit, the projected solution of a box-constrained linear problem (KKT
conditions checked by hand), a single-start run for each start of a batch, the exact zero at
the end of Rosenbrock's curved valley, and the closed-form Jacobian and Hessians of quadratic
residuals (the second-order stencil).
"""

from __future__ import annotations

import numpy as np
import pytest

from labqc.identify import _lm_kernels as LK
from labqc.identify.lm import SECOND_ORDER_STEP, levenberg_marquardt, levenberg_marquardt_many


def _linear_rows(A, b):
    """Residual rows A q - b for every parameter row of Q (vectorised like the look-ups)."""
    def rows(Q):
        Q = np.atleast_2d(Q)
        return Q @ A.T - b
    return rows


def test_linear_least_squares_matches_normal_equations():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(12, 3))
    b = rng.normal(size=12)
    q_ref = np.linalg.solve(A.T @ A, A.T @ b)
    big = np.full(3, 1e3)
    q, cost, calls = levenberg_marquardt(_linear_rows(A, b), np.zeros(3), -big, big,
                                         gn_tol=0.0)
    # forward-difference Jacobian (step 1e-6·max(1, |q|)) is exact for a linear model up to
    # rounding, so the solution agrees with the normal equations to 1e-7
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-7, err_msg="LM vs normal equations")
    r = A @ q_ref - b
    assert cost == pytest.approx(float(r @ r), rel=1e-10), "cost is the squared residual norm"
    assert 1 <= calls <= 200


def test_exponential_fit_reaches_exact_zero():
    t = np.linspace(0.0, 2.0, 15)
    a_true, k_true = 1.7, -0.8
    y = a_true * np.exp(k_true * t)

    def rows(Q):
        Q = np.atleast_2d(Q)
        return Q[:, :1] * np.exp(Q[:, 1:2] * t[None, :]) - y[None, :]

    q, cost, _ = levenberg_marquardt(rows, [1.0, 0.0], np.array([0.0, -5.0]),
                                     np.array([10.0, 5.0]), gn_tol=0.0)
    np.testing.assert_allclose(q, [a_true, k_true], rtol=0, atol=1e-6,
                               err_msg="noise-free exponential: exact parameters to 1e-6")
    assert cost < 1e-12, f"noise-free data leave no residual (cost {cost:.3g} >= 1e-12)"


def test_bounds_are_respected_and_kkt_holds():
    # min |q - c|² with c outside the box: the solution is the projection of c onto the box
    c = np.array([2.0, -3.0, 0.25])
    lo, hi = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    A = np.eye(3)
    q, cost, _ = levenberg_marquardt(_linear_rows(A, c), np.zeros(3), lo, hi, gn_tol=0.0)
    np.testing.assert_array_equal(q[:2], [1.0, -1.0], err_msg="held exactly at the bounds")
    # the free one: the stop rule accepts a misfit change of 1e-9 (chi2 units), i.e. a
    # parameter error of up to sqrt(1e-9) ~ 3e-5 at unit curvature
    assert abs(q[2] - c[2]) < 1e-4, f"free parameter {q[2]!r} vs {c[2]} (tol 1e-4)"
    assert np.all(q >= lo) and np.all(q <= hi)
    assert cost == pytest.approx(1.0 ** 2 + 2.0 ** 2, rel=1e-8)


def test_start_outside_box_is_clipped():
    A = np.eye(2)
    b = np.array([0.5, 0.5])
    q, _, _ = levenberg_marquardt(_linear_rows(A, b), [10.0, -10.0], np.zeros(2), np.ones(2),
                                  max_iter=1, gn_tol=0.0)
    assert np.all(q >= 0.0) and np.all(q <= 1.0), f"q {q} left the box [0, 1]²"


@pytest.mark.parametrize("second_order", [True, False])
def test_batch_equals_single_starts(second_order):
    t = np.linspace(0.0, 1.0, 9)
    y = 0.3 + 2.0 * t - 1.5 * t ** 2 + 0.05 * np.sin(17 * t)

    def rows(Q):
        Q = np.atleast_2d(Q)
        return Q[:, :1] + Q[:, 1:2] * t + Q[:, 2:3] * np.tanh(t * Q[:, 1:2]) - y

    starts = [np.array([0.0, 1.0, 0.0]), np.array([1.0, 3.0, -1.0]), np.array([-1, 0.5, 2.0])]
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    batch, calls = levenberg_marquardt_many(rows, starts, [lo] * 3, [hi] * 3,
                                            second_order=second_order)
    for s, (qb, cb) in zip(starts, batch, strict=True):
        qs, cs, _ = levenberg_marquardt(rows, s, lo, hi, second_order=second_order)
        # starts do not interact: the batch only shares the calls of ``rows``
        np.testing.assert_array_equal(qb, qs, err_msg="batched start differs from alone")
        assert cb == cs
    assert calls >= 1


def test_no_starts():
    assert levenberg_marquardt_many(lambda Q: Q, [], [], []) == ([], 0)


def _rosenbrock(Q):
    Q = np.atleast_2d(Q)
    return np.column_stack([10.0 * (Q[:, 1] - Q[:, 0] ** 2), 1.0 - Q[:, 0]])


@pytest.mark.parametrize("q0", [[-1.2, 1.0], [-2.0, 3.0], [2.5, -1.0]])
def test_second_order_steps_follow_a_curved_valley(q0):
    """Rosenbrock's valley (zero at (1, 1)): the quadratic model's steps follow the bend; the
    linear steps crawl along it (the power law's valley on the layer tables, in 2-D)."""
    lo, hi = np.full(2, -10.0), np.full(2, 10.0)
    q2, c2, n2 = levenberg_marquardt(_rosenbrock, q0, lo, hi, gn_tol=0.0)
    q1, c1, n1 = levenberg_marquardt(_rosenbrock, q0, lo, hi, gn_tol=0.0, second_order=False)
    for q, c, what in ((q2, c2, "second-order"), (q1, c1, "first-order")):
        np.testing.assert_allclose(q, [1.0, 1.0], rtol=0, atol=1e-6,
                                   err_msg=f"{what}: the exact zero to 1e-6")
        assert c < 1e-12, f"{what}: cost {c:.3g} at the exact zero (>= 1e-12)"
    assert n2 <= 8, f"second-order: {n2} calls (> 8)"
    assert 2 * n2 <= n1, f"second-order {n2} calls, first-order {n1}: not twice as few"


def test_second_order_stencil_gives_exact_derivatives_of_quadratic_residuals():
    """r_i(q) = a_i + b_i.q + q.C_i.q/2: the stencil's Jacobian and Hessians are exact for a
    quadratic (second-order forward differences), up to rounding: relative 1e-9 for the
    Jacobian, 1e-6 for the Hessians (rounding / step², steps 1e-4·max(1, |q|) at |q| ~ 3)."""
    rng = np.random.default_rng(8)
    n, m, k = 3, 5, 4
    a, B = rng.normal(size=m), rng.normal(size=(m, n))
    C = rng.normal(size=(m, n, n))
    C = C + np.transpose(C, (0, 2, 1))

    def rows(Q):
        return a + Q @ B.T + 0.5 * np.einsum("pi,kij,pj->pk", Q, C, Q)

    qs = rng.normal(size=(k, n)) * 3.0
    ns = 1 + 2 * n + n * (n - 1) // 2
    H, Q = np.empty((k, n)), np.empty((k * ns, n))
    LK._stencil_points(qs, SECOND_ORDER_STEP, H, Q)
    np.testing.assert_array_equal(H, SECOND_ORDER_STEP * np.maximum(1.0, np.abs(qs)))
    r, J, Hs = np.empty((k, m)), np.empty((k, m, n)), np.empty((k, m, n, n))
    LK._derivatives(rows(Q), H, r, J, Hs)
    for t in range(k):
        np.testing.assert_array_equal(r[t], rows(qs[t:t + 1])[0])
        J_ref = B + np.einsum("kij,j->ki", C, qs[t])
        np.testing.assert_allclose(J[t], J_ref, rtol=0, atol=1e-9 * np.abs(J_ref).max(),
                                   err_msg="Jacobian")
        np.testing.assert_allclose(Hs[t], C, rtol=0, atol=1e-6 * np.abs(C).max(),
                                   err_msg="Hessians")
