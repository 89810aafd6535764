"""Stated feature uncertainties cover the errors of held-out synthetic traces.

A small in-suite version of ``benchmarks/uncertainty_coverage.py`` (which runs 200 round
trips per seed set, both specimens): 4 foams x 2 rates x 2 surface references x 2 seeds on a
half-space. Oracle: the impact solver's features (tol 1e-6) of the embedded contact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labqc.materials import material
from labqc.signal import RigParams, analyse_impact
from labqc.signal.steps import _a_max_bias
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Impactor, simulate

M, R, FRICTION = 6.28, 0.025, 0.42076
FOAMS = [("SRKV", dict(E_inf=165e3, gamma=0.8, tau=0.05), 0.3),
         ("MX", dict(E=3e5, tau=0.5), 0.4),
         ("SLS", dict(E0=3e5, alpha=0.4, tau=0.03), 0.35),
         ("LOG", dict(E0=3e6, lam=2.0, tau=5e-3), 0.4)]
KEYS = ("u_max", "t_u", "v_final", "a_max", "t_contact")


@pytest.fixture(scope="module")
def z_scores():
    z = {k: [] for k in KEYS}
    for model, params, V in FOAMS:
        r = simulate(material(model, **params),
                     Impactor(R=R, M=M, V=V, friction=FRICTION, shape="sphere"), tol=1e-6)
        ch = ContactHistory.from_result(r)
        for fs in (1200.0, 5000.0):
            for surface in (0.03, None):
                for seed in (1, 2):
                    tr, truth = synthetic_trace(ch, V, FRICTION / M, fs=fs, noise=2e-6,
                                                seed=seed)
                    k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=FRICTION,
                                                     surface_position=surface,
                                                     profile="sphere"))
                    for q in KEYS:
                        z[q].append((getattr(k, q) - truth[q]) / k.uncertainty[q])
    return {q: np.asarray(v) for q, v in z.items()}


@pytest.mark.parametrize("q", KEYS)
def test_feature_uncertainty_covers_errors(z_scores, q):
    z = z_scores[q]
    assert np.all(np.isfinite(z))
    # 32 traces: no error beyond 5 sigma; at least 80 % inside the 95 % interval (the
    # benchmark's 200-trace sets give 92-98 %); and not grossly inflated (rms z > 0.3)
    assert np.abs(z).max() < 5.0, z
    assert np.mean(np.abs(z) <= 1.96) >= 0.8, z
    assert math.sqrt(np.mean(z ** 2)) > 0.3, z


def test_a_max_bias_is_the_window_choice_estimate():
    from labqc.signal.steps import Window
    from labqc.signal.window import WindowChoice

    table = ((9, 10.0, 0.5, -0.2, 0.54), (11, 9.9, 0.3, -0.3, 0.42))
    auto = Window(k=11, choice=WindowChoice(window=11, rule="min-rmse", table=table,
                                            beta=-1.0), rule="min-rmse")
    assert _a_max_bias(auto, spread=1.7) == pytest.approx(0.3)
    user = Window(k=11, choice=None, rule="user")
    assert _a_max_bias(user, spread=1.7) == 1.7
    fallback = Window(k=11, choice=WindowChoice(window=11, rule="noise-target", table=table,
                                                beta=float("nan")), rule="noise-target")
    assert _a_max_bias(fallback, spread=1.7) == 1.7


def test_contact_tail_at_the_rebound_start_is_not_a_disturbance():
    """A held-out trace the analysis used to refuse ("trace too short after rebound: 0
    valid samples"): the pilot separation came a sample early, the contact's tail at the
    start of the rebound looked like a disturbance and ended the free run at once."""
    r = simulate(material("SLS", E0=3e5, alpha=0.6, tau=0.02),
                 Impactor(R=R, M=M, V=0.25, friction=0.42, shape="sphere"), tol=1e-6)
    ch = ContactHistory.from_result(r)
    for seed in range(6):  # seed 2 was the refused one
        tr, truth = synthetic_trace(ch, 0.25, 0.42 / M, fs=1200.0, noise=2e-6, seed=seed)
        k = analyse_impact(tr, RigParams(M=M, R=R, friction_force=0.42, surface_position=0.03,
                                         profile="sphere"))
        assert abs(k.v_final - truth["v_final"]) <= 4 * k.uncertainty["v_final"], seed
        assert not any("disturbed" in w for w in k.warnings), (seed, k.warnings)
