"""Separation (end of contact) on a soft tail sampled fast.

Oracle: the impact solver's contact history (half-space MDR, tol 1e-6) embedded in a
synthetic trace; separation and v_final are known exactly. The case is the one round trip of
the coverage benchmark's seed set 4 beyond 5 sigma (LOG, 5 kHz): its contact force fades as
s^1.5 over the last 30 samples, which stay within the noise of the rebound free run, and a
separation fit with a free exponent followed a flat p - t_sep valley to p ~ 5 with the
separation 27-34 samples late (t_contact 6.5-13 sigma, v_final 5.8-11.6 sigma off on 2 of
12 noise seeds, +3 to +12 samples late on the others).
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
V = 0.3826276


@pytest.fixture(scope="module")
def soft_tail():
    """The LOG foam of coverage seed set 4 (E0 3.0 MPa, lambda/E0 3.5, tau 12 ms)."""
    r = simulate(material("LOG", E0=3025022.69168, lam=3.50062, tau=0.01229),
                 Impactor(R=R, M=M, V=V, friction=FRICTION, shape="sphere"), tol=1e-6)
    return ContactHistory.from_result(r)


def test_contact_force_vanishes_as_s_to_the_1_5(soft_tail):
    """The physics the fixed separation exponent rests on: force ~ s^q, q = 1.5 +- 0.1
    over the last 1-5 % of the contact (an elastic-like last unloading; departure s^3.5)."""
    t, a = np.asarray(soft_tail.t), np.asarray(soft_tail.a)
    s = t[-1] - t
    f = a + FRICTION / M  # a includes the friction during the rebound
    m = (s >= 0.01 * t[-1]) & (s <= 0.05 * t[-1]) & (f > 0)
    q = np.polyfit(np.log(s[m]), np.log(f[m]), 1)[0]
    assert abs(q - 1.5) <= 0.1, q


def test_soft_separation_at_5khz_is_found_and_honestly_stated(soft_tail):
    zs_t, zs_v, errs = [], [], []
    for seed in range(12):  # seeds 9 and 10 were the 10-13 sigma misses
        tr, truth = synthetic_trace(soft_tail, V, FRICTION / M, fs=5000.0, noise=2e-6,
                                    seed=1000 + seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                         surface_position=0.03, profile="sphere"))
        errs.append((k.t_contact - truth["t_contact"]) * 5000.0)
        zs_t.append((k.t_contact - truth["t_contact"]) / k.uncertainty["t_contact"])
        zs_v.append((k.v_final - truth["v_final"]) / k.uncertainty["v_final"])
    # accuracy: the separation within 12 samples (the free exponent: up to 34 late);
    # honesty: t_contact and v_final within 3 of their stated sigmas (were 13.4 and 11.6)
    assert np.max(np.abs(errs)) <= 12.0, errs
    assert np.max(np.abs(zs_t)) <= 3.0, zs_t
    assert np.max(np.abs(zs_v)) <= 3.0, zs_v


def test_fixed_exponent_fit_and_its_prior():
    """Equal p bounds fix the exponent; the prior on it widens t_dep_std, never narrows it,
    and p_std -> 0 gives the fixed-p std (oracle: a noisy s^3.5 separation, known t_dep)."""
    rng = np.random.default_rng(5)
    t = np.arange(300) * 2e-4
    s = np.maximum(0.03 - t, 0.0) / 2e-4
    x = 0.01 - 0.2 * (t - 0.03) - 1e-9 * s ** 3.5 + rng.normal(0.0, 2e-6, t.size)
    fixed = fit_departure(t, x, 0.029, -1, n_terms=1, p_bounds=(3.5, 3.5))
    prior = fit_departure(t, x, 0.029, -1, n_terms=1, p_bounds=(3.5, 3.5), p_std=0.15)
    free = fit_departure(t, x, 0.029, -1, n_terms=1)
    assert fixed.p == 3.5 and prior.p == 3.5
    assert fixed.t_dep == prior.t_dep  # the prior enters the uncertainty only
    assert abs(fixed.t_dep - 0.03) <= 3.0 * fixed.t_dep_std, (fixed.t_dep, fixed.t_dep_std)
    assert fixed.t_dep_std < prior.t_dep_std <= free.t_dep_std * (1 + 1e-6)
    tiny = fit_departure(t, x, 0.029, -1, n_terms=1, p_bounds=(3.5, 3.5), p_std=1e-9)
    assert tiny.t_dep_std == pytest.approx(fixed.t_dep_std, rel=1e-6)


def test_t_u_uncertainty_with_a_surface_reference_is_not_a_flat_floor(soft_tail):
    """t_u with a surface reference: its stated std (window spread and the velocity noise
    over the deceleration at t_u) against the actual scatter over 16 noise seeds at
    1.2 kHz. The flat 0.1-sample floor it replaced gave rms z 0.39 here (now 0.62; t_u 98-99 %
    covered in the benchmark); allowed: rms z in [0.45, 1.6], no |z| beyond 3."""
    zs = []
    for seed in range(16):
        tr, truth = synthetic_trace(soft_tail, V, FRICTION / M, fs=1200.0, noise=2e-6,
                                    seed=2000 + seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                         surface_position=0.03, profile="sphere"))
        zs.append((k.t_u - truth["t_u"]) / k.uncertainty["t_u"])
    rms = float(np.sqrt(np.mean(np.square(zs))))
    assert 0.45 <= rms <= 1.6, (rms, zs)
    assert np.max(np.abs(zs)) <= 3.0, zs
