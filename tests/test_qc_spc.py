"""SPC: chart constants against closed forms and the published table, charts against the
textbook formulas written out by hand, capability against hand computations, Monte Carlo
unbiasedness of the sigma estimators."""

import math
import statistics

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.qc.spc import (
    MIN_CAPABILITY_OBSERVATIONS,
    RULES,
    capability,
    control_chart,
    describe,
    rule_flags,
    sigma_dof,
    sigma_from_ranges,
    sigma_from_std,
    spc_constants,
    x_mr_chart,
    xbar_r_chart,
)

# REFERENCES.md (SPC), n = 2..6: A2, D3, D4, d2, c4 as published (3-4 digits)
TABLE = {
    "A2": (1.880, 1.023, 0.729, 0.577, 0.483),
    "D3": (0.0, 0.0, 0.0, 0.0, 0.0),
    "D4": (3.267, 2.574, 2.282, 2.114, 2.004),
    "d2": (1.128, 1.693, 2.059, 2.326, 2.534),
    "c4": (0.7979, 0.8862, 0.9213, 0.9400, 0.9515),
}


@pytest.mark.parametrize("name", sorted(TABLE))
def test_constants_match_the_published_table(name):
    # the table's 3-decimal values were computed from rounded d2, d3 (e.g. D4(3) = 2.5746 is
    # printed 2.574), so allow one unit in the last printed digit
    tol = 1.5e-4 if name == "c4" else 1.0e-3
    for n, want in zip(range(2, 7), TABLE[name], strict=True):
        got = spc_constants(n)[name]
        assert abs(got - want) <= tol, f"{name}(n={n}) = {got:.6f}, table {want}, tol {tol}"


def test_constants_exact_small_n():
    # range of 2 normals: |X1 - X2| with X1 - X2 ~ N(0, 2): E = 2/sqrt(pi), E[R^2] = 2
    c2 = spc_constants(2)
    assert abs(c2["d2"] - 2 / math.sqrt(math.pi)) < 1e-10, "d2(2) = 2/sqrt(pi), tol 1e-10"
    assert abs(c2["d3"] - math.sqrt(2 - 4 / math.pi)) < 1e-9, "d3(2) = sqrt(2-4/pi), tol 1e-9"
    # n = 3: E[R] = 3/sqrt(pi) (expected range of three standard normals)
    assert abs(spc_constants(3)["d2"] - 3 / math.sqrt(math.pi)) < 1e-10, "d2(3), tol 1e-10"
    # c4(2) = sqrt(2/pi)
    assert abs(c2["c4"] - math.sqrt(2 / math.pi)) < 1e-12, "c4(2), tol 1e-12"
    for n in (2, 5, 10, 25):
        c = spc_constants(n)
        assert abs(c["A2"] - 3 / (c["d2"] * math.sqrt(n))) < 1e-14, f"A2 = 3/(d2 sqrt n), n={n}"
        assert abs(c["D4"] - (1 + 3 * c["d3"] / c["d2"])) < 1e-14, f"D4 definition, n={n}"


def test_constants_against_monte_carlo():
    rng = np.random.default_rng(7)
    for n in (2, 4, 7):
        x = rng.standard_normal((200_000, n))
        r = np.ptp(x, axis=1)
        s = np.std(x, axis=1, ddof=1)
        c = spc_constants(n)
        # standard errors of the means of 2e5 samples are ~2e-3: allow 5 sigma
        for name, sample, se in (("d2", r.mean(), r.std() / math.sqrt(r.size)),
                                 ("d3", r.std(), r.std() / math.sqrt(2 * r.size) * 2),
                                 ("c4", s.mean(), s.std() / math.sqrt(s.size))):
            assert abs(sample - c[name]) < 5 * se, (
                f"{name}({n}): quadrature {c[name]:.5f} vs Monte Carlo {sample:.5f} "
                f"(5 sigma = {5 * se:.2e})")


def test_constants_reject_bad_n():
    for bad in (1, 0, 101, 2.5, True, "3"):
        with pytest.raises(LabqcError, match="integer 2..100"):
            spc_constants(bad)


def _textbook_xbar_r(groups):
    """X-bar-R limits as the textbook writes them (equal subgroup sizes, table constants)."""
    n = len(groups[0])
    k = n - 2
    means = [sum(g) / n for g in groups]
    ranges = [max(g) - min(g) for g in groups]
    xbb = sum(means) / len(means)
    rbar = sum(ranges) / len(ranges)
    return {"center": xbb, "ucl": xbb + TABLE["A2"][k] * rbar, "lcl": xbb - TABLE["A2"][k] * rbar,
            "r_ucl": TABLE["D4"][k] * rbar, "r_lcl": TABLE["D3"][k] * rbar, "rbar": rbar,
            "sigma": rbar / TABLE["d2"][k], "means": means, "ranges": ranges}


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_xbar_r_chart_equals_textbook(n):
    rng = np.random.default_rng(n)
    groups = [list(rng.normal(10.0, 0.3, n)) for _ in range(12)]
    ch = xbar_r_chart(groups)
    ref = _textbook_xbar_r(groups)
    # table constants carry 3-4 digits: limits agree to ~1e-3 relative of R-bar
    tol = 2e-3 * ref["rbar"] + 1e-12
    assert abs(ch.center - ref["center"]) < 1e-12, "grand mean, tol 1e-12"
    assert np.allclose(ch.points, ref["means"], rtol=0, atol=1e-12), "subgroup means"
    assert np.allclose(ch.spread, ref["ranges"], rtol=0, atol=1e-12), "subgroup ranges"
    assert np.all(np.abs(ch.ucl - ref["ucl"]) < tol), f"UCL = X + A2 R, n={n}, tol {tol:.1e}"
    assert np.all(np.abs(ch.lcl - ref["lcl"]) < tol), f"LCL = X - A2 R, n={n}, tol {tol:.1e}"
    assert np.all(np.abs(ch.spread_ucl - ref["r_ucl"]) < tol), f"R UCL = D4 R, n={n}"
    assert np.all(np.abs(ch.spread_lcl - ref["r_lcl"]) < tol), f"R LCL = D3 R, n={n}"
    assert abs(ch.spread_center - ref["rbar"]) < 1e-12, "R-bar"
    assert abs(ch.sigma - ref["sigma"]) < 1e-3 * ref["sigma"], "sigma = R/d2, tol 0.1 %"


def test_xbar_r_flags_a_shifted_lot():
    rng = np.random.default_rng(3)
    groups = [list(rng.normal(5.0, 0.1, 3)) for _ in range(15)]
    groups[9] = [g + 1.0 for g in groups[9]]  # a 10-sigma shift of one lot's mean
    ch = xbar_r_chart(groups, labels=[f"L{k}" for k in range(15)])
    assert 9 in ch.out_of_control, f"lot 9 shifted by 10 sigma not flagged: {ch.out_of_control}"
    assert ch.labels[9] == "L9"


def test_xbar_r_unequal_sizes_and_singletons():
    groups = [[1.0, 1.2, 1.1], [1.05, 1.15], [1.1]]
    ch = xbar_r_chart(groups)
    d2_3, d2_2 = spc_constants(3)["d2"], spc_constants(2)["d2"]
    sigma = ((1.2 - 1.0) / d2_3 + (1.15 - 1.05) / d2_2) / 2
    assert abs(ch.sigma - sigma) < 1e-12, "sigma = mean(R_i/d2(n_i)) over subgroups of >= 2"
    center = (1.1 * 3 + 1.1 * 2 + 1.1) / 6
    assert abs(ch.center - center) < 1e-12, "n-weighted grand mean"
    assert abs(ch.ucl[2] - (center + 3 * sigma)) < 1e-12, "a single value: X + 3 sigma/sqrt(1)"
    assert math.isnan(ch.spread[2]), "a subgroup of one has no range"
    with pytest.raises(LabqcError):
        xbar_r_chart([[1.0], [2.0]])
    with pytest.raises(LabqcError):
        xbar_r_chart([])


def test_x_mr_chart_by_hand():
    x = [10.0, 10.4, 9.8, 10.1, 10.3]
    ch = x_mr_chart(x, labels=list("abcde"))
    mr = [0.4, 0.6, 0.3, 0.2]
    mrbar = sum(mr) / 4
    sigma = mrbar / 1.128  # table d2(2)
    assert abs(ch.sigma - sigma) < 1e-3 * sigma, "sigma = MR/d2(2), tol 0.1 %"
    assert abs(ch.center - statistics.fmean(x)) < 1e-12
    assert abs(ch.ucl[0] - (statistics.fmean(x) + 2.66 * mrbar)) < 2e-3 * mrbar, "X + 2.66 MR"
    assert abs(ch.spread_ucl[0] - 3.267 * mrbar) < 1e-3 * mrbar, "MR UCL = 3.267 MR"
    assert np.allclose(ch.spread[1:], mr, atol=1e-12) and math.isnan(ch.spread[0])
    one = x_mr_chart([3.0])
    assert math.isnan(one.sigma) and one.out_of_control == ()
    assert control_chart([[1.0], [1.2], [0.9]]).kind == "x-mr"
    assert control_chart([[1.0, 1.1], [1.2]]).kind == "xbar-r"


def test_capability_by_hand():
    c = capability(10.0, 0.5, lsl=8.0, usl=13.0)
    assert abs(c["cp"] - 5.0 / 3.0) < 1e-12, "Cp = (USL-LSL)/(6 sigma)"
    assert abs(c["cpu"] - 2.0) < 1e-12 and abs(c["cpl"] - 4.0 / 3.0) < 1e-12
    assert c["cpk"] == c["cpl"], "Cpk = min(Cpu, Cpl)"
    one = capability(10.0, 0.5, usl=11.0)
    assert one["cp"] is None and abs(one["cpk"] - 2.0 / 3.0) < 1e-12, "one-sided Cpk = Cpu"
    assert capability(10.0, float("nan"), 8.0, 12.0)["cpk"] is None
    assert capability(10.0, 0.0, 8.0, 12.0)["cpk"] is None


def test_sigma_estimators_unbiased():
    rng = np.random.default_rng(11)
    x = rng.normal(0.0, 2.0, (40_000, 5))
    r = np.ptp(x, axis=1)
    s = np.std(x, axis=1, ddof=1)
    for name, est in (("R/d2", sigma_from_ranges(r, 5)), ("s/c4", sigma_from_std(s, 5))):
        assert abs(est - 2.0) < 0.01, f"{name} = {est:.4f}, true sigma 2, tol 0.01 (~5 se)"


def test_describe_matches_statistics_module():
    v = [5.1, 4.9, 5.3, float("nan"), 5.0]
    st = describe(v)
    finite = [5.1, 4.9, 5.3, 5.0]
    assert st.n == 4
    assert abs(st.mean - statistics.fmean(finite)) < 1e-15
    assert abs(st.s - statistics.stdev(finite)) < 1e-15, "sample standard deviation (n-1)"
    assert abs(st.range - 0.4) < 1e-12 and st.min == 4.9 and st.max == 5.3
    one = describe([2.0])
    assert one.n == 1 and math.isnan(one.s) and one.range == 0.0
    assert describe([]).n == 0 and math.isnan(describe([]).mean)


# ------------------------------------------------------------------ run rules, capability CIs


def _z(points, sigma=1.0):
    return rule_flags(np.asarray(points, float) * sigma, 0.0, sigma)


def test_run_rules_each_pattern_and_its_near_miss():
    # WE1: beyond 3 sigma; 2.99 is not
    assert "WE1" in _z([0, 3.01])[1] and "WE1" not in _z([0, 2.99])[1]
    # WE2: 2 of 3 beyond 2 sigma on one side (the completing point flagged); opposite sides not
    f = _z([2.5, 0.0, 2.1])
    assert "WE2" in f[2] and f[1] == ()
    assert "WE2" not in _z([2.5, 0.0, -2.1])[2], "2 of 3 on opposite sides is no pattern"
    assert "WE2" not in _z([2.5, 0.0, 1.9])[2]
    # WE3: 4 of 5 beyond 1 sigma, same side
    assert "WE3" in _z([1.5, 1.2, 0.0, 1.1, 1.3])[4]
    assert "WE3" not in _z([1.5, 1.2, 0.0, 0.9, 1.3])[4], "3 of 5"
    # WE4: 8 in a row on one side; 7 are not
    assert "WE4" in _z([0.1] * 8)[7] and all("WE4" not in f for f in _z([0.1] * 7))
    assert "WE4" not in _z([0.1] * 7 + [-0.1])[7]
    # TREND: 6 steadily increasing (5 rises); a tie breaks it
    assert "TREND" in _z([-1, -0.6, -0.2, 0.1, 0.3, 0.5])[5]
    assert "TREND" not in _z([-1, -0.6, -0.2, -0.2, 0.3, 0.5])[5]
    assert "TREND" in _z([0.5, 0.3, 0.1, -0.2, -0.6, -1])[5], "decreasing too"
    # the sigma of each point scales z (subgroup means: sigma/sqrt(n))
    assert "WE1" in rule_flags([0.0, 1.0], 0.0, [1.0, 0.3])[1]
    assert "WE1" not in rule_flags([0.0, 1.0], 0.0, [1.0, 0.34])[1]
    # a missing point breaks runs; no finite sigma: no flags
    assert all("WE4" not in f for f in _z([0.1] * 4 + [math.nan] + [0.1] * 4))
    assert rule_flags([9.0, 9.0], 0.0, math.nan) == ((), ())
    assert set(RULES) == {"WE1", "WE2", "WE3", "WE4", "TREND"}


def test_run_rules_false_alarm_rates_match_their_known_values():
    """Oracle: the per-point probabilities of the patterns for in-control normal data, from
    the normal distribution (independent points): WE1 2·(1 − Φ(3)) = 0.0027; WE4 at a point
    after 7 others: 2·0.5^8 = 0.0078."""
    from scipy.stats import norm

    rng = np.random.default_rng(5)
    x = rng.standard_normal(200_000)
    f = rule_flags(x, 0.0, 1.0)
    n = len(f) - 7
    p1 = sum("WE1" in k for k in f[7:]) / n
    p4 = sum("WE4" in k for k in f[7:]) / n
    want1, want4 = 2 * norm.sf(3.0), 2 * 0.5 ** 8
    # binomial standard errors ~1.2e-4 and ~2e-4 (runs are correlated: allow 5x more)
    assert abs(p1 - want1) < 5 * math.sqrt(want1 / n) + 1e-4, f"WE1 rate {p1:.5f} vs {want1:.5f}"
    assert abs(p4 - want4) < 10 * math.sqrt(want4 / n), f"WE4 rate {p4:.5f} vs {want4:.5f}"
    # TREND: 6 points in a (strict) monotone run ending here: 2/6! for continuous data
    pt = sum("TREND" in k for k in f[7:]) / n
    assert abs(pt - 2 / 720) < 10 * math.sqrt(2 / 720 / n), f"TREND rate {pt:.5f} vs {2/720:.5f}"


def test_charts_flag_rules_per_point_and_take_frozen_limits():
    rng = np.random.default_rng(2)
    groups = [list(rng.normal(5.0, 0.1, 3)) for _ in range(12)]
    for k in range(4, 12):  # a sustained +3.5 sigma_mean shift: 8 in a row above
        groups[k] = [g + 0.2 for g in groups[k]]
    ch = xbar_r_chart(groups, center=5.0, sigma=0.1)
    assert ch.frozen and ch.center == 5.0 and ch.sigma == 0.1
    assert np.allclose(ch.ucl, 5.0 + 3 * 0.1 / math.sqrt(3), rtol=0, atol=1e-15)
    assert "WE4" in ch.flags[11], ch.flags
    # range chart of frozen sigma: centre d2(3)·sigma, limit D4(3)·d2(3)·sigma
    assert ch.spread_center == pytest.approx(spc_constants(3)["d2"] * 0.1, rel=1e-12)
    big = [list(g) for g in groups]
    big[2] = [4.0, 5.0, 6.0]  # range 2 >> D4·d2·sigma = 0.44
    assert "R" in xbar_r_chart(big, center=5.0, sigma=0.1).flags[2]
    one = x_mr_chart([5.0, 5.5], center=5.0, sigma=0.1)
    assert one.frozen and "WE1" in one.flags[1] and 1 in one.out_of_control
    # frozen limits need both numbers; a frozen sigma allows subgroups of one
    with pytest.raises(LabqcError, match="both center and sigma"):
        xbar_r_chart(groups, sigma=0.1)
    assert xbar_r_chart([[5.0], [5.1]], center=5.0, sigma=0.1).has_limits
    bare = xbar_r_chart(groups).without_limits()
    assert not bare.has_limits and bare.out_of_control == ()


def test_sigma_dof_against_monte_carlo():
    """ν = 1/(2 CV²(σ̂)) from the closed forms vs the CV of σ̂ in simulated charts."""
    rng = np.random.default_rng(9)
    for kind, shape in (("xbar-r", (20_000, 10, 3)), ("x-mr", (20_000, 25))):
        x = rng.standard_normal(shape)
        if kind == "xbar-r":
            est = np.ptp(x, axis=2).mean(axis=1) / spc_constants(3)["d2"]
            nu = sigma_dof(kind, [3] * 10)
        else:
            est = np.abs(np.diff(x, axis=1)).mean(axis=1) / spc_constants(2)["d2"]
            nu = sigma_dof(kind, 25)
        cv2 = np.var(est) / np.mean(est) ** 2
        # the CV² of 2e4 estimates is known to ~2 %: allow 6 %
        assert abs(1 / (2 * cv2) - nu) < 0.06 * nu, f"{kind}: MC nu {1 / (2 * cv2):.2f} vs {nu:.2f}"
    assert sigma_dof("xbar-r", [2] * 5) == pytest.approx(5 / (2 * (math.pi / 2 - 1)), rel=1e-9)


def test_cp_confidence_interval_reproduces_montgomery_example():
    """Montgomery, Introduction to Statistical Quality Control, example of the Cp interval:
    LSL 38, USL 62, n = 20, s = 1.75: Cp = 2.29, 95 % interval 1.57 <= Cp <= 3.01."""
    c = capability(50.0, 1.75, lsl=38.0, usl=62.0, n_obs=20, dof=19, min_obs=20)
    assert round(c["cp"], 2) == 2.29
    # the book scales its rounded Cp = 2.29 by sqrt(chi2/19): do the same, to its 2 decimals
    lo, hi = (2.29 * v / c["cp"] for v in c["cp_ci"])
    assert abs(lo - 1.57) < 0.005 and abs(hi - 3.01) < 0.005, c["cp_ci"]


def test_cpk_interval_is_bissells_and_covers_as_stated():
    # Bissell by hand: Cpk ± z sqrt(1/(9N) + Cpk²/(2 nu))
    c = capability(10.0, 0.5, lsl=8.0, usl=13.0, n_obs=50, dof=49)
    half = 1.959963984540054 * math.sqrt(1 / 450 + c["cpk"] ** 2 / 98)
    assert c["cpk_ci"] == pytest.approx((c["cpk"] - half, c["cpk"] + half), rel=1e-12)
    # Monte Carlo oracle: 95 % intervals from samples of 50 cover the true Cpk ~95 % of the
    # time (Bissell's approximation: within 1.5 %), the exact Cp interval to MC error
    rng = np.random.default_rng(4)
    mu, sd, lsl, usl = 10.3, 0.5, 8.0, 13.0
    true_cp = (usl - lsl) / (6 * sd)
    true_cpk = min(usl - mu, mu - lsl) / (3 * sd)
    hits_cp = hits_cpk = 0
    trials = 4000
    for _ in range(trials):
        x = rng.normal(mu, sd, 50)
        c = capability(float(x.mean()), float(x.std(ddof=1)), lsl, usl, n_obs=50, dof=49)
        hits_cp += c["cp_ci"][0] <= true_cp <= c["cp_ci"][1]
        hits_cpk += c["cpk_ci"][0] <= true_cpk <= c["cpk_ci"][1]
    se = math.sqrt(0.95 * 0.05 / trials)  # 0.34 %
    assert abs(hits_cp / trials - 0.95) < 4 * se, f"Cp coverage {hits_cp / trials:.3f}"
    assert abs(hits_cpk / trials - 0.95) < 0.015 + 3 * se, f"Cpk coverage {hits_cpk / trials:.3f}"


def test_capability_minimum_data_rule():
    c = capability(10.0, 0.5, lsl=8.0, usl=13.0, n_obs=MIN_CAPABILITY_OBSERVATIONS - 1, dof=20)
    assert c["cpk"] is None and c["cp"] is None and c["cpk_ci"] is None
    assert c["reason"] == (f"insufficient data: {MIN_CAPABILITY_OBSERVATIONS - 1} "
                           f"observation(s); Cp and Cpk need >= {MIN_CAPABILITY_OBSERVATIONS}")
    ok = capability(10.0, 0.5, lsl=8.0, usl=13.0, n_obs=MIN_CAPABILITY_OBSERVATIONS, dof=20)
    assert ok["cpk"] == pytest.approx(4 / 3, rel=1e-12) and ok["reason"] == ""
    with pytest.raises(LabqcError, match="confidence must be between 0 and 1"):
        capability(10.0, 0.5, 8.0, 13.0, confidence=95)
