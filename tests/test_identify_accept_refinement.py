"""The workflow reports a refinement only when its simulation follows the trace.

Oracle: an Identification pair built here; the rule is chi2/dof <= REFINE_CHI2_LIMIT
(benchmarks/uncertainty_coverage.py --refine: good refinements <= 1.34, the wrong minima
2.3-1600).
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from labqc.identify import ImpactData, RigSetup, identify_library
from labqc.identify.workflow import REFINE_CHI2_LIMIT, accept_refinement
from labqc.materials import SRKV
from labqc.solvers import simulate


@pytest.fixture(scope="module")
def lib_id():
    setup = RigSetup()
    r = simulate(SRKV(E_inf=165e3, gamma=0.9, tau=0.1), setup.impactor(0.3), tol=1e-5)
    imp = ImpactData(V=0.3, u_max=r.u_max, t_u=r.t_u, v_final=r.v_final,
                     uncertainty={"u_max": 2e-6, "t_u": 1e-4, "v_final": 1e-4})
    return identify_library(imp, "SRKV", setup)


def _refined(lib, s2):
    return replace(lib, method="refine", parameters={**lib.parameters, "tau": 0.2},
                   refinement={"chi2_red": s2, "status": "converged"})


def test_a_refinement_that_fits_is_reported(lib_id):
    ref = _refined(lib_id, 1.1)
    assert accept_refinement(lib_id, ref) is ref


def test_a_refinement_that_misses_the_trace_falls_back_to_the_library(lib_id):
    out = accept_refinement(lib_id, _refined(lib_id, REFINE_CHI2_LIMIT * 1.3))
    assert out.method == lib_id.method and out.parameters == lib_id.parameters
    assert any("refinement rejected" in w for w in out.warnings), out.warnings
    rej = out.provenance["refinement_rejected"]
    assert rej["chi2_red"] == pytest.approx(REFINE_CHI2_LIMIT * 1.3)
    assert rej["parameters"]["tau"] == 0.2
