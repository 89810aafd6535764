"""Report numbers: decimals for consistent significant figures, fixed formatting in display
units, CV %, the energy curve E(t) = ∫M·a·v dt against its closed form, and the residual
reading on a planted drift and on pure noise."""

import math

import numpy as np
import pytest

from labqc.report.numbers import band_text, cv_percent, decimals, fixed
from labqc.report.specimen import energy_curve, residual_reading


def test_decimals_give_four_significant_figures_of_the_typical_value():
    assert decimals([5.257e-3, 5.364e-3], "m") == 3        # 5.257 mm
    assert decimals([0.285, 0.29], "m/s") == 4             # 0.2850
    assert decimals([29.89e-3], "s") == 2                  # 29.89 ms
    assert decimals([165.1e3], "Pa") == 1                  # 165.1 kPa
    assert decimals([85.3], "N") == 2
    assert decimals([], "m") == 0 and decimals([0.0, math.nan], "m") == 0
    assert decimals([1e-12], "1") == 6                     # capped


def test_fixed_and_cv():
    assert fixed(5.2574e-3, "m", 3) == "5.257"
    assert fixed(-0.1234, "m/s", 3) == "−0.123"
    assert fixed(-1e-9, "m/s", 3) == "0.000"               # no "−0.000"
    assert fixed(None, "m", 3) == "n/a" and fixed(math.inf, "m", 3) == "n/a"
    assert cv_percent(0.4314, 0.0041) == "0.95"
    assert cv_percent(0.0, 1.0) == "n/a"
    assert band_text(4.6e-3, None, "m", 3) == ("4.600", "–")


def test_energy_curve_against_closed_form():
    # constant deceleration a from V: v = V - a t, E(t) = M a (V t - a t²/2); the power is
    # linear in t, so the trapezoid rule is exact to rounding
    M, V, a = 6.28, 0.285, 12.0
    t = np.linspace(0.0, V / a, 201)
    v = V - a * t
    E = energy_curve(t, np.full_like(t, a), v, M)
    exact = M * a * (V * t - 0.5 * a * t ** 2)
    assert np.max(np.abs(E - exact)) <= 1e-12 * M * V ** 2
    assert E[-1] == pytest.approx(0.5 * M * V ** 2, rel=1e-12)  # all kinetic energy taken


def test_residual_reading():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 0.06, 73)
    sigma = 2e-6
    noise = rng.normal(0.0, sigma, t.size)
    line, ok = residual_reading([("a.h5", t, noise)], sigma, 5e-3)
    assert ok and line.startswith("residual within ±2σ of the noise (σ = 2 µm)"), line
    drift = noise - 30e-6 * (t / t[-1]) ** 2
    line, ok = residual_reading([("a.h5", t, noise), ("b.h5", t, drift)], sigma, 5e-3)
    assert not ok
    val = float(line.split("drifts to ")[1].split(" µm")[0].replace("+", ""))
    assert -31 <= val <= -24, line   # the moving mean of the last tenth: about -27 µm
    assert "(b.h5, at 5" in line and "% of u_max" in line, line
    assert residual_reading([], sigma, 5e-3)[1] is False
