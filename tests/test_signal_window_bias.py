"""The smoothing-bias term of u_max and t_u (``labqc.signal.steps._window_bias``).

Oracles: the bias order of a centred local polynomial against the measured convergence of
the smoothing error of a smooth function (window doubled: error × 2^q); the noise gain of the
difference of two windows' estimates against the scatter of that difference on white noise;
the bias estimate on features that carry an exact bias C·k^q (returned exactly) and on
differences that are pure noise (returned as zero)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labqc.signal.smoothing import _savgol_unit, smooth
from labqc.signal.steps import _bias_order, _kernel_difference, _window_bias


@pytest.mark.parametrize("order,deriv", [(3, 0), (3, 1), (2, 0), (2, 1), (4, 1)])
def test_bias_order_is_the_measured_convergence_rate(order, deriv):
    q = _bias_order(order, deriv)
    dt = 1e-3
    t = np.arange(-400, 401) * dt
    x = np.exp(3.0 * t) * np.cos(7.0 * t + 0.3)  # smooth, every derivative nonzero at 0
    exact = [x[400], 3.0 * x[400] - 7.0 * np.exp(0.0) * math.sin(0.3)][deriv]
    errs = []
    for k in (41, 81):
        sm = smooth(t, x, k, order)
        est = (sm.x, sm.dx)[deriv][400]
        errs.append(abs(est - exact))
    rate = math.log(errs[1] / errs[0]) / math.log(81 / 41)
    assert abs(rate - q) < 0.15, (order, deriv, q, rate, errs)


def test_kernel_difference_is_the_noise_of_the_difference():
    rng = np.random.default_rng(1)
    k1, k2, order = 13, 29, 3
    n = 20000
    noise = rng.standard_normal((n, k2))
    a, b = _savgol_unit(k1, order, 1), _savgol_unit(k2, order, 1)
    off = (k2 - k1) // 2
    diff = noise[:, off:off + k1] @ a - noise @ b
    # 20000 draws: the sample std within 2 % (its own relative sd 0.5 %)
    assert np.std(diff) == pytest.approx(_kernel_difference(k1, k2, order, 1), rel=0.02)
    assert _kernel_difference(k2, k1, order, 1) == _kernel_difference(k1, k2, order, 1)
    assert _kernel_difference(k1, k1, order, 0) == 0.0


def test_window_bias_recovers_an_exact_bias_and_ignores_noise():
    C, q, k = 2e-9, 4, 19
    truth = 0.01
    f0 = {"t_u": truth + C * k ** q}
    others = {kk: {"t_u": truth + C * kk ** q} for kk in (13, 29)}
    got = _window_bias(f0, others, "t_u", k, 3, 1, noise_scale=0.0)
    assert got == pytest.approx(C * k ** q, rel=1e-12)
    # differences no larger than the noise of the difference: no bias term
    g = _kernel_difference(13, k, 3, 1)
    small = {13: {"t_u": 0.01 + 0.9 * g}, 29: {"t_u": math.nan}}
    assert _window_bias({"t_u": 0.01}, small, "t_u", k, 3, 1, noise_scale=1.0) == 0.0
