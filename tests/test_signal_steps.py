"""The named steps of analyse_impact (labqc.signal.steps) and its limits block.

Oracles: the closed-form Hertz impact (``hertz_contact``: V, friction, onset and v_final
are known exactly), analyse_impact itself (the steps chained by hand give the same result,
bit for bit) and the limits' documented meaning (moving one threshold moves the decision).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.rig import reference_rig
from labqc.signal import AnalysisSettings, RigParams, analyse_impact, steps
from labqc.signal.limits import LIMITS, AnalysisLimits
from labqc.signal.synthetic import hertz_contact, synthetic_trace

REF = reference_rig()
M, R, V, FRICTION = REF.M, REF.R, REF.impactor.V, REF.friction_force
RIG = RigParams(M=M, R=R, surface_position=REF.sensor.surface_position, friction_force=FRICTION)


@pytest.fixture(scope="module")
def shot():
    return synthetic_trace(hertz_contact(165e3, R, M, V, FRICTION, damping=1.0), V,
                           FRICTION / M, surface=RIG.surface_position, seed=3)


def _chain(trace, rig=RIG, s=AnalysisSettings(), lim=LIMITS):
    p = steps.prepare(trace, s, rig, lim)
    pl = steps.locate_contact(p, s, lim)
    ap = steps.free_run_before(p, pl, s, rig, lim)
    on = steps.contact_onset(p, pl, ap, s, rig, lim)
    rb = steps.rebound(p, pl, ap, on, s, lim)
    w = steps.smoothing_window(p, ap, on, rb, s, lim)
    wf = steps.window_features(p, ap, on, rb, w, s, lim)
    un = steps.uncertainties(p, ap, on, rb, w, wf, s, lim)
    en = steps.energies(ap, on, rb, wf, un, rig)
    ck = steps.validity_checks(p, ap, on, rb, wf, rig, lim)
    return p, pl, ap, on, rb, w, wf, un, en, ck


def test_steps_chained_by_hand_give_analyse_impact_bit_for_bit(shot):
    tr, truth = shot
    kin = analyse_impact(tr, RIG)
    p, pl, ap, on, rb, w, wf, un, en, ck = _chain(tr)
    assert on.t0 == kin.t_onset and on.V == kin.V and rb.v_final == kin.v_final
    assert w.k == kin.window and wf.at["u_max"] == kin.u_max and wf.at["a_max"] == kin.a_max
    assert {**un.values, **en.uncertainty} == kin.uncertainty
    assert {**ap.checks, **on.checks, **ck.checks} == kin.checks
    assert p.warnings + ap.warnings + on.warnings + rb.warnings + en.warnings + ck.warnings \
        == kin.warnings
    np.testing.assert_array_equal(wf.at["a"], kin.a)
    # against the closed-form truth (2 µm noise, 1.2 kHz): V to 0.1 %, onset within a
    # tenth of a sample, friction deceleration within 0.01 m/s²
    assert abs(on.V / truth["V"] - 1) < 1e-3
    assert abs(on.t0 - truth["t_onset"]) < 0.1 * p.dt
    assert abs(ap.friction - truth["friction_decel"]) < 0.01
    assert abs(rb.v_final / truth["v_final"] - 1) < 5e-3


def test_step_results_are_frozen(shot):
    p, pl, ap, on, *_ = _chain(shot[0])
    for res in (p, pl, ap, on):
        with pytest.raises(dataclasses.FrozenInstanceError):
            res.warnings = ()  # type: ignore[misc]  (Pilot has none: any field will do)


def test_limits_are_one_documented_frozen_block():
    fields = [f.name for f in dataclasses.fields(AnalysisLimits)]
    doc = AnalysisLimits.__doc__
    undocumented = [f for f in fields if f not in doc]
    assert not undocumented, f"limits without a docstring entry: {undocumented}"
    with pytest.raises(dataclasses.FrozenInstanceError):
        LIMITS.contact_sigma = 1.0  # type: ignore[misc]
    from labqc.signal import kinematics

    assert (kinematics.MIN_SAMPLE_RATE, kinematics.V_PLAUSIBLE, kinematics.MAX_CONTACT_TIME) \
        == (LIMITS.min_sample_rate, LIMITS.v_plausible, LIMITS.max_contact_time)


def test_a_limit_moves_its_decision(shot):
    tr, _ = shot
    s = AnalysisSettings()
    p = steps.prepare(tr, s, RIG)
    pl = steps.locate_contact(p, s)
    ratio = pl.peak_a / pl.sigma_a
    # the contact is found when the peak exceeds contact_sigma noise deviations: just
    # below the observed ratio it is, just above it is not
    steps.locate_contact(p, s, dataclasses.replace(LIMITS, contact_sigma=0.99 * ratio))
    with pytest.raises(LabqcError, match=r"less than .*x its noise"):
        steps.locate_contact(p, s, dataclasses.replace(LIMITS, contact_sigma=1.01 * ratio))
    # the scale checks: a sample rate limit above the trace's flags it
    kin_strict = _chain(tr, lim=dataclasses.replace(LIMITS, min_sample_rate=1.01 / p.dt))[-1]
    assert kin_strict.checks["plausible_scales"] is False
    assert "implausibly low" in " ".join(kin_strict.warnings)
    ap = steps.free_run_before(p, pl, s, RIG)
    on = steps.contact_onset(p, pl, ap, s, RIG)
    rb = steps.rebound(p, pl, ap, on, s)
    n_contact = (rb.t_sep - on.t0) / p.dt
    lim = dataclasses.replace(LIMITS, min_contact_samples=math.ceil(n_contact) + 1)
    ck = _chain(tr, lim=lim)[-1]
    assert ck.checks["contact_resolved"] is False


def test_energies_need_the_mass(shot):
    *_, en, _ = _chain(shot[0], rig=dataclasses.replace(RIG, M=None))
    assert en.energy_in is None and en.force_max is None and en.uncertainty == {}
    assert "sled mass unknown" in en.warnings[0]
    p, pl, ap, on, rb, w, wf, un, en, ck = _chain(shot[0])
    assert en.energy_in == pytest.approx(0.5 * M * on.V ** 2, rel=1e-15)
    # energy balance: what came in = what went out + absorbed + friction work on the
    # path in and out of the specimen
    work = M * ap.friction * (2.0 * wf.at["u_max"] - en.u_separation)
    assert en.energy_in == pytest.approx(en.energy_out + en.energy_absorbed + work, rel=1e-12)
