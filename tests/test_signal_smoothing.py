"""Local-polynomial smoothing: exactness, savgol equality, naive oracle, edges, gaps, errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.signal import savgol_filter

from labqc.errors import LabqcError
from labqc.signal import find_gaps, noise_gain, smooth
from tests.naive_signal import local_poly_naive

FS = 1200.0


def _poly(coef, t):
    """Value, first and second derivative of sum c_j t^j."""
    p = np.polynomial.Polynomial(coef)
    return p(t), p.deriv(1)(t), p.deriv(2)(t)


def _jittered(n, rng, jitter=0.3):
    return (np.arange(n) + rng.uniform(-jitter, jitter, n)) / FS


EPS = np.finfo(float).eps


def _tol(ref, x, dt, deriv):
    """1e-9 of the derivative's magnitude plus the round-off floor of differencing data of
    magnitude max|x| over steps dt (1e3·eps·max|x|/dt^deriv)."""
    return 1e-9 * np.abs(ref).max() + 1e3 * EPS * np.abs(x).max() / dt ** deriv


@pytest.mark.parametrize("method", ["savgol", "kernel"])
@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_polynomials_up_to_order_pass_unchanged_uniform(method, order):
    rng = np.random.default_rng(order)
    dt = 1 / FS
    t = np.arange(200) * dt
    coef = rng.normal(size=order + 1) * 10.0 ** -np.arange(order + 1) * 30
    x, d1, d2 = _poly(coef, t)
    for window in (order + 2 + (order % 2 == 0), 11, 21):
        s = smooth(t, x, window, order, method=method)
        msg = f"method={method} order={order} window={window}, tol 1e-9 + round-off floor"
        assert_allclose(s.x, x, rtol=0, atol=_tol(x, x, dt, 0), err_msg=msg + " value")
        assert_allclose(s.dx, d1, rtol=0, atol=_tol(d1, x, dt, 1), err_msg=msg + " d1")
        if order >= 2:
            assert_allclose(s.d2x, d2, rtol=0, atol=_tol(d2, x, dt, 2), err_msg=msg + " d2")


@pytest.mark.parametrize("order", [2, 3, 4])
def test_polynomials_exact_nonuniform(order):
    rng = np.random.default_rng(10 + order)
    t = _jittered(300, rng)
    coef = rng.normal(size=order + 1) * 5.0 ** -np.arange(order + 1)
    x, d1, d2 = _poly(coef, t)
    for window in (order + 3 if order % 2 == 0 else order + 2, 9, 17):
        s = smooth(t, x, window, order)
        assert s.method == "kernel"
        msg = f"non-uniform order={order} window={window}"
        assert_allclose(s.x, x, atol=1e-12 * np.abs(x).max(), rtol=0, err_msg=msg)
        assert_allclose(s.dx, d1, atol=1e-9 * np.abs(d1).max(), rtol=0, err_msg=msg)
        assert_allclose(s.d2x, d2, atol=1e-7 * np.abs(d2).max(), rtol=0,
                        err_msg=msg + " (tol 1e-7)")


def test_polynomial_of_higher_order_is_not_reproduced():
    """The test above can fail: a quartic is not passed unchanged by a quadratic filter."""
    t = np.arange(100) / FS
    x = (t - 0.04) ** 4
    s = smooth(t, x, 11, 2)
    assert np.max(np.abs(s.d2x - 12 * (t - 0.04) ** 2)) > 1e-6


def _noisy_uniform(seed, n=157):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    return t, np.sin(40 * t) * 1e-2 + rng.normal(0, 1e-5, n)


@pytest.mark.parametrize("order", [0, 1, 2, 3, 4])
def test_equals_savgol_filter(order):
    """Kernel on uniform data equals scipy's savgol_filter(mode='interp') to 1e-10."""
    t, x = _noisy_uniform(100 + order)
    dt = 1 / FS
    first = max(3, order + 1 + (order % 2 == 1))  # smallest odd window > order
    for window in range(first, 32, 2):
        s = smooth(t, x, window, order, method="kernel")
        for deriv, got in ((0, s.x), (1, s.dx), (2, s.d2x)):
            ref = savgol_filter(x, window, order, deriv=deriv, delta=dt, mode="interp")
            scale = max(np.abs(ref).max(), 1e-300)
            assert_allclose(got, ref, rtol=0, atol=1e-10 * scale,
                            err_msg=f"order={order} window={window} deriv={deriv} tol=1e-10")


@pytest.mark.parametrize("order,window", [(5, 31), (6, 15), (6, 9)])
def test_high_orders_against_40_digit_oracle(order, window):
    """Orders 5-6: the kernel agrees with an exact (40-digit) fit to 1e-11; scipy's
    savgol_filter itself is off by up to ~1e-9 relative there (round-off in its
    coefficients), so it is compared at 1e-7."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    t, x = _noisy_uniform(7 * order + window)
    dt = 1 / FS
    s = smooth(t, x, window, order, method="kernel")
    h = (window - 1) // 2
    A = mp.matrix([[mp.mpf(j) ** p for p in range(order + 1)] for j in range(-h, h + 1)])
    AtA = A.T * A
    for i in (h + 3, 70, t.size - h - 5):
        b = mp.matrix([mp.mpf(float(x[i + j])) for j in range(-h, h + 1)])
        c = mp.lu_solve(AtA, A.T * b)
        for deriv, got in ((0, s.x), (1, s.dx), (2, s.d2x)):
            exact = float(c[deriv] * mp.factorial(deriv) / mp.mpf(dt) ** deriv)
            scale = np.abs(savgol_filter(x, window, order, deriv=deriv, delta=dt)).max()
            assert abs(got[i] - exact) <= 1e-11 * scale, (
                f"order={order} window={window} i={i} deriv={deriv}: kernel vs exact, 1e-11")
    for deriv, got in ((0, s.x), (1, s.dx), (2, s.d2x)):
        ref = savgol_filter(x, window, order, deriv=deriv, delta=dt)
        assert_allclose(got, ref, rtol=0, atol=1e-7 * np.abs(ref).max(),
                        err_msg=f"order={order} window={window} deriv={deriv} vs scipy, 1e-7")


def test_auto_uses_savgol_on_uniform_data_and_matches_it():
    t = np.arange(400) / FS
    x = np.cos(30 * t)
    s = smooth(t, x, 15, 3)
    assert s.method == "savgol"
    assert_allclose(s.d2x, savgol_filter(x, 15, 3, deriv=2, delta=1 / FS), rtol=0,
                    atol=1e-10 * 900, err_msg="savgol path, tol 1e-10")


@pytest.mark.parametrize("order,window", [(2, 5), (3, 9), (4, 13), (2, 21)])
def test_kernel_equals_naive_polyfit_nonuniform_noisy(order, window):
    rng = np.random.default_rng(window)
    t = _jittered(120, rng, 0.45)
    x = np.sin(25 * t) + rng.normal(0, 1e-3, t.size)
    s = smooth(t, x, window, order)
    ref = local_poly_naive(t, x, window, order)
    for k, got in enumerate((s.x, s.dx, s.d2x)):
        assert_allclose(got, ref[k], rtol=1e-9, atol=1e-9 * np.abs(ref[k]).max(),
                        err_msg=f"naive polyfit oracle, order={order} window={window} d{k}")


def test_edges_use_the_shifted_window_fit():
    """At the ends the window is shifted inward: the edge values come from the edge fit."""
    rng = np.random.default_rng(5)
    t = np.arange(40) / FS
    x = rng.normal(size=40)
    s = smooth(t, x, 7, 2, method="kernel")
    p = np.polyfit(t[:7], x[:7], 2)
    assert_allclose(s.x[:4], np.polyval(p, t[:4]), rtol=1e-10, atol=1e-12,
                    err_msg="first 3 samples + centre from the first window, tol 1e-10")
    p = np.polyfit(t[-7:], x[-7:], 2)
    assert_allclose(s.dx[-3:], np.polyval(np.polyder(p), t[-3:]), rtol=1e-9,
                    err_msg="last samples' slope from the last window, tol 1e-9")


def test_short_gap_bridged_and_marked():
    rng = np.random.default_rng(7)
    t = np.arange(200) / FS
    coef = [0.01, 0.3, -5.0, 20.0]
    x, d1, d2 = _poly(coef, t)
    x = x.copy()
    x[50:53] = np.nan  # three invalid samples (sensor error values)
    valid = np.ones(200, bool)
    valid[120] = False
    s = smooth(t, x, 9, 3, valid=valid, max_gap=3)
    assert s.method == "kernel"
    assert list(np.flatnonzero(s.filled)) == [50, 51, 52, 120]
    xt, d1t, d2t = _poly(coef, t)
    assert_allclose(s.x, xt, atol=1e-13, rtol=0, err_msg="cubic through a bridged gap")
    assert_allclose(s.d2x, d2t, atol=1e-8 * np.abs(d2t).max(), rtol=0,
                    err_msg="cubic d2 through a gap, tol 1e-8")
    assert [g.n_missing for g in s.gaps] == [3, 1]
    # against the naive oracle with noise
    xn = xt + rng.normal(0, 1e-4, 200)
    xn[50:53] = np.nan
    s = smooth(t, xn, 9, 3, valid=valid)
    ref = local_poly_naive(t, xn, 9, 3, valid=valid)
    assert_allclose(s.x, ref[0], rtol=1e-10, err_msg="naive oracle with gaps, tol 1e-10")


def test_missing_timestamps_count_as_gap():
    t = np.delete(np.arange(100) / FS, [40, 41])  # two samples dropped by the acquisition
    x = t ** 2
    gaps = find_gaps(t)
    assert len(gaps) == 1 and gaps[0].n_missing == 2 and gaps[0].kind == "missing"
    s = smooth(t, x, 7, 2)
    assert_allclose(s.d2x, 2.0, rtol=1e-7, err_msg="quadratic across missing samples")
    with pytest.raises(LabqcError, match="gap too long"):
        smooth(t, x, 7, 2, max_gap=1)


def test_long_gap_refused_with_reason():
    t = np.arange(100) / FS
    x = t.copy()
    x[30:40] = np.nan
    with pytest.raises(LabqcError, match=r"10 invalid samples .* max_gap=3"):
        smooth(t, x, 7, 2)


def test_leading_and_trailing_invalid_not_extrapolated():
    t = np.arange(60) / FS
    x = t.copy()
    x[:5] = np.nan
    x[-2:] = np.nan
    s = smooth(t, x, 7, 2)
    assert np.all(np.isnan(s.x[:5])) and np.all(np.isnan(s.x[-2:]))
    assert np.all(np.isfinite(s.x[5:-2]))


@pytest.mark.parametrize("kwargs,match", [
    ({"window": 4}, "odd number"),
    ({"window": 1}, "odd number"),
    ({"window": 5, "order": 5}, "needs a window"),
    ({"window": 5.5}, "odd integer"),
    ({"window": 7, "order": 9}, "order must be an integer 0..6"),
    ({"window": 7, "method": "fast"}, "method must be"),
    ({"window": 7, "max_gap": -1}, "max_gap"),
])
def test_bad_arguments(kwargs, match):
    t = np.arange(50) / FS
    with pytest.raises(LabqcError, match=match):
        smooth(t, t, **kwargs)


def test_bad_times_and_lengths():
    t = np.arange(50) / FS
    with pytest.raises(LabqcError, match="increase strictly"):
        smooth(t[::-1], t, 7, 2)
    with pytest.raises(LabqcError, match="same length"):
        smooth(t, t[:-1], 7, 2)
    with pytest.raises(LabqcError, match="too few valid samples"):
        smooth(t[:5], t[:5], 7, 2)
    tn = t.copy()
    tn[3] = np.nan
    with pytest.raises(LabqcError, match="finite"):
        smooth(tn, t, 7, 2)
    with pytest.raises(LabqcError, match="uniform sampling"):
        smooth(np.delete(t, 10), np.delete(t, 10), 7, 2, method="savgol")


def test_noise_gain_closed_form_and_monte_carlo():
    """Quadratic SG second derivative: ‖w‖² = 4/(S4 − S2²/S0) (closed form)."""
    for n in range(2, 15):
        k = 2 * n + 1
        j = np.arange(-n, n + 1.0)
        S0, S2, S4 = k, (j ** 2).sum(), (j ** 4).sum()
        ref = np.sqrt(4.0 / (S4 - S2 ** 2 / S0))
        assert abs(noise_gain(k, 2, 2) - ref) <= 1e-12 * ref, f"k={k}"
        assert abs(noise_gain(k, 3, 2) - ref) <= 1e-12 * ref, f"order 3 = order 2, k={k}"
        assert abs(noise_gain(k, 1, 0) - 1 / np.sqrt(k)) < 1e-12, f"moving mean, k={k}"
    # Monte Carlo: interior d2 noise std = sigma * gain / dt² (2000 samples x 40 runs)
    rng = np.random.default_rng(3)
    t = np.arange(2000) / FS
    vals = np.concatenate([smooth(t, rng.normal(0, 1e-6, t.size), 13, 3).d2x[20:-20]
                           for _ in range(40)])
    expected = 1e-6 * noise_gain(13, 3, 2) * FS ** 2
    assert abs(vals.std() / expected - 1) < 0.03, "Monte Carlo noise gain within 3 %"
    assert noise_gain(9, 1, 2) == 0.0


@pytest.mark.parametrize("window,order", [(5, 2), (7, 3), (13, 3), (41, 3), (9, 4), (21, 5)])
def test_savgol_coefficients_equal_scipys(window, order):
    """labqc's own Savitzky–Golay coefficients (numpy, cached: no scipy.signal import in the
    analysis) against scipy.signal.savgol_coeffs, dot form, to 1e-12."""
    from scipy.signal import savgol_coeffs

    from labqc.signal.smoothing import savgol_coefficients

    for d in range(3):
        for delta in (1.0, 1 / 1200):
            ref = savgol_coeffs(window, order, deriv=d, delta=delta, use="dot")
            np.testing.assert_allclose(savgol_coefficients(window, order, d, delta), ref,
                                       rtol=1e-12, atol=1e-12 * np.abs(ref).max(),
                                       err_msg=f"k={window} p={order} d={d} dt={delta}")
