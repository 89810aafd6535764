"""Refinement in the smooth solver mode (issue 15 items 1 and 2).

Oracles: synthetic rig traces of known materials (impact solver at tol 1e-5, noise, 16-bit
quantisation, rail friction, random sampling phase) analysed like measured ones, with and
without a surface reference; the adaptive-mode refinement of the same traces.
"""

from __future__ import annotations

import numpy as np
import pytest

from labqc.errors import LabqcError
from labqc.identify import ImpactData, Prior, RefineSettings, identify_library, refine
from labqc.identify.refinement import data_tolerance
from labqc.materials import SRKV
from labqc.solvers import Impactor, Specimen, simulate
from tests.test_identify_library import SETUP, identify_test_library, random_srkv


@pytest.fixture(scope="module")
def lib():
    from labqc.library import load_library

    return load_library(identify_test_library())


def _impact(mat, V, seed, surface):
    from labqc.signal import RigParams, analyse_impact
    from labqc.signal.synthetic import ContactHistory, synthetic_trace

    r = simulate(mat, SETUP.impactor(V), Specimen(), tol=1e-5)
    tr, _ = synthetic_trace(ContactHistory.from_result(r), V, SETUP.friction_force / SETUP.M,
                            seed=seed)
    rig = RigParams(M=SETUP.M, R=SETUP.R, surface_position=0.03 if surface else None)
    kin = analyse_impact(tr, rig)
    return ImpactData.from_kinematics(kin, tr, label=f"seed {seed}"), r


def test_refined_u_max_without_surface_reference_within_half_a_percent(lib):
    """Issue 15: without a surface reference the onset/surface are fitted with the material;
    the refined u_max (re-simulated at the fitted V) is within 0.5 % of the truth."""
    rng = np.random.default_rng(61)
    for k in range(3):
        mat, V = random_srkv(rng)
        imp, truth = _impact(mat, V, 70 + k, surface=False)
        assert imp.kinematics.onset_method != "surface reference"
        pri = [Prior("Y_eq", mat.Y_ref, 0.01 * mat.Y_ref)]
        lid = identify_library(imp, "SRKV", SETUP, priors=pri, library=lib)
        rid = refine(imp, "SRKV", lid, SETUP, priors=pri)
        nu = rid.refinement["nuisance"][0]
        assert "surface_position" in nu, "the surface is a fitted nuisance parameter"
        m = SRKV(**{p: rid.parameters[p] for p in ("E_inf", "gamma", "tau")})
        u = simulate(m, Impactor(R=SETUP.R, M=SETUP.M, V=nu["V"],
                                 friction=nu["friction_decel"] * SETUP.M), tol=1e-5).u_max
        err = u / truth.u_max - 1.0
        assert abs(err) <= 5e-3, f"case {k}: refined u_max off by {err:+.2%} (> 0.5 %)"
        assert rid.refinement["mode"] == "smooth"


def test_smooth_refinement_agrees_with_the_adaptive_one_and_needs_fewer_simulations(lib):
    """Same trace, both modes: parameters within a third of their uncertainty of each other,
    the smooth mode with fewer simulations (no secant passes for the covariance)."""
    mat = SRKV(E_inf=165e3, gamma=0.95, tau=0.5)
    imp, _ = _impact(mat, 0.3, 81, surface=True)
    pri = [Prior("Y_eq", mat.Y_ref, 0.01 * mat.Y_ref)]
    lid = identify_library(imp, "SRKV", SETUP, priors=pri, library=lib)
    rs = refine(imp, "SRKV", lid, SETUP, priors=pri)
    ra = refine(imp, "SRKV", lid, SETUP, priors=pri,
                settings=RefineSettings(smooth=False, tol=1e-4, diff_step=1e-3))
    for p in rs.parameters:
        d = abs(rs.parameters[p] - ra.parameters[p])
        assert d <= 0.34 * ra.confidence[p], f"{p}: modes differ by {d:.3g}"
        assert rs.confidence[p] == pytest.approx(ra.confidence[p], rel=0.2), f"sigma of {p}"
    assert rs.refinement["n_simulations"] < ra.refinement["n_simulations"]
    assert ra.refinement["mode"] == "adaptive"


def test_tolerance_tied_to_the_data():
    """2 noise / (u_max sqrt(n_contact)), clipped to [1e-5, 1e-3]."""
    class D:
        def __init__(self, sigma, u_max, n):
            self.sigma, self.u_max, self.n_contact = sigma, u_max, n

    assert data_tolerance([D(2e-6, 5e-3, 64)]) == pytest.approx(1e-4)
    assert data_tolerance([D(2e-6, 5e-3, 64), D(1e-6, 5e-3, 64)]) == pytest.approx(5e-5)
    assert data_tolerance([D(1e-3, 5e-3, 4)]) == 1e-3
    assert data_tolerance([D(1e-9, 5e-3, 10_000)]) == 1e-5
    with pytest.raises(LabqcError, match="fe_resolution"):
        RefineSettings(fe_resolution=4)
