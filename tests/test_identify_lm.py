"""The batched, bounded Levenberg-Marquardt (labqc.identify.lm) against closed forms.

Oracles: the normal-equation solution of a linear least-squares problem, the exact zero of
an exponential fit, the projected solution of a box-constrained linear problem (KKT
conditions checked by hand), and a single-start run for each start of a batch.
"""

from __future__ import annotations

import numpy as np
import pytest

from labqc.identify.lm import levenberg_marquardt, levenberg_marquardt_many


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


def test_batch_equals_single_starts():
    t = np.linspace(0.0, 1.0, 9)
    y = 0.3 + 2.0 * t - 1.5 * t ** 2 + 0.05 * np.sin(17 * t)

    def rows(Q):
        Q = np.atleast_2d(Q)
        return Q[:, :1] + Q[:, 1:2] * t + Q[:, 2:3] * np.tanh(t * Q[:, 1:2]) - y

    starts = [np.array([0.0, 1.0, 0.0]), np.array([1.0, 3.0, -1.0]), np.array([-1, 0.5, 2.0])]
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    batch, calls = levenberg_marquardt_many(rows, starts, [lo] * 3, [hi] * 3)
    for s, (qb, cb) in zip(starts, batch, strict=True):
        qs, cs, _ = levenberg_marquardt(rows, s, lo, hi)
        # starts do not interact: the batch only shares the calls of ``rows``
        np.testing.assert_array_equal(qb, qs, err_msg="batched start differs from alone")
        assert cb == cs
    assert calls >= 1


def test_no_starts():
    assert levenberg_marquardt_many(lambda Q: Q, [], [], []) == ([], 0)
