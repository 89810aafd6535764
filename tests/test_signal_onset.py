"""Contact onset without a surface reference on soft, slow-rising contacts.

Oracle: the impact solver's contact history (half-space MDR, tol 1e-6) embedded in a
synthetic trace; the onset and u_max are known exactly. Before the exponent of the
departure law was bounded by the physics (s^3 .. s^3.5 for a sphere on a linear
viscoelastic specimen), these traces were analysed with u_max 10-20 % off (the fit took a
p ~ 2 kink several samples late) and, on the 100 mm block, with a stated uncertainty 25x
too small (benchmarks/coverage.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from labqc.materials import material
from labqc.signal import RigParams, analyse_impact
from labqc.signal.features import fit_departure
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Impactor, simulate

M, R, FRICTION = 6.28, 0.025, 0.42076


@pytest.fixture(scope="module")
def soft_maxwell():
    """A held-out soft Maxwell foam of the coverage benchmark (a_max ~ 3 m/s^2)."""
    r = simulate(material("MX", E=275697.0, tau=1.00008),
                 Impactor(R=R, M=M, V=0.43352, friction=FRICTION, shape="sphere"), tol=1e-6)
    return ContactHistory.from_result(r)


@pytest.mark.parametrize("fs", [1200.0, 5000.0])
def test_soft_onset_without_surface_reference(soft_maxwell, fs):
    errs, zs = [], []
    for seed in range(4):
        tr, truth = synthetic_trace(soft_maxwell, 0.43352, FRICTION / M, fs=fs, noise=2e-6,
                                    seed=15956796 + seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                         surface_position=None, profile="sphere"))
        p = k.provenance["onset_fit"]["p"]
        assert 2.5 <= p <= 5.0, p
        errs.append(k.u_max / truth["u_max"] - 1)
        zs.append((k.u_max - truth["u_max"]) / k.uncertainty["u_max"])
    # accuracy: within 5 % at 1.2 kHz, 3 % at 5 kHz (the unbounded fit: 3.5 % and 5.4 %);
    # honesty: within 4 of its own sigmas
    assert np.max(np.abs(errs)) <= (0.05 if fs < 2e3 else 0.03), errs
    assert np.max(np.abs(zs)) <= 4.0, zs


def test_departure_exponent_bounds_are_respected_and_checked():
    rng = np.random.default_rng(3)
    t = np.arange(200) * 1e-3
    s = np.maximum(t - 0.1, 0.0) / 1e-3
    x = 0.3 * t - 2e-9 * s ** 3.5 + rng.normal(0.0, 1e-7, t.size)
    free = fit_departure(t, x, 0.1, 1, n_terms=1)
    bounded = fit_departure(t, x, 0.1, 1, n_terms=1, p_bounds=(3.0, 3.2))
    assert 3.0 <= bounded.p <= 3.2
    assert abs(free.p - 3.5) < 0.3, free.p  # the exact law is found without bounds
    assert bounded.sigma >= free.sigma  # a narrower admissible range cannot fit better
    with pytest.raises(Exception, match="p_bounds"):
        fit_departure(t, x, 0.1, 1, p_bounds=(4.0, 3.0))


@pytest.fixture(scope="module")
def slow_sls():
    """A held-out SLS foam of the coverage benchmark (seed set 2): soft and slow, loading
    60 ms, u_max/R = 0.43."""
    r = simulate(material("SLS", E0=221518.3, alpha=0.25052, tau=0.72042),
                 Impactor(R=R, M=M, V=0.264098, friction=FRICTION, shape="sphere"), tol=1e-6)
    return ContactHistory.from_result(r)


def test_late_first_departure_at_5khz_is_searched_back(slow_sls):
    """At 5 kHz the trace leaves the free run by 4 sigma some 30-50 samples after the onset
    (the deviation grows as s^3.5); a grid search of +-8 samples around that first
    departure left the fit at the lower exponent bound 12-22 samples late (u_max -11 %,
    2.5-3 stated sigmas). The search width follows the lag a s^p departure can have."""
    import labqc.signal.steps as steps

    dt = 1 / 5000.0
    seen = []
    orig = steps.fit_departure

    def spy(t, x, t_guess, *a, **k):
        seen.append((t_guess, k.get("search")))
        return orig(t, x, t_guess, *a, **k)

    for seed in (25907478, 1, 2):
        tr, truth = synthetic_trace(slow_sls, 0.264098, FRICTION / M, fs=5000.0, noise=2e-6,
                                    seed=seed)
        seen.clear()
        steps.fit_departure = spy
        try:
            k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                             surface_position=None, profile="sphere"))
        finally:
            steps.fit_departure = orig
        lag = (seen[0][0] - truth["t_onset"]) / dt
        assert lag > 16.0, lag  # the case the default +-8 samples cannot reach
        assert seen[0][1] >= lag, seen[0]
        err = (k.t_onset - truth["t_onset"]) / dt
        assert abs(err) <= 4.0, err  # samples (before: +22)
        assert abs(k.u_max / truth["u_max"] - 1) <= 0.02, k.u_max / truth["u_max"]
        assert 3.0 <= k.provenance["onset_fit"]["p"] <= 4.5


def test_exponent_trade_off_enters_the_onset_uncertainty():
    """A deep, soft Maxwell impact (u_max/R = 0.54) sampled at 5 kHz: the departure fit
    takes p ~ 3.8 and the onset ~1 ms early (u_max +2-3 %); the fit statistics alone said
    0.7 % (4.6 sigma). Holding p at the instantaneous-elastic 3.5 moves t0 back; that
    change, as a rectangular uncertainty, covers the error."""
    r = simulate(material("MX", E=246592.5, tau=0.910406),
                 Impactor(R=R, M=M, V=0.386342, friction=FRICTION, shape="sphere"), tol=1e-5)
    ch = ContactHistory.from_result(r)
    zs = []
    for seed in (18772459, 5, 6):
        tr, truth = synthetic_trace(ch, 0.386342, FRICTION / M, fs=5000.0, noise=2e-6,
                                    seed=seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                         surface_position=None, profile="sphere"))
        zs.append((k.u_max - truth["u_max"]) / k.uncertainty["u_max"])
        assert abs(k.u_max / truth["u_max"] - 1) <= 0.04  # accuracy as before
    assert np.max(np.abs(zs)) <= 2.5, zs
