"""The exact-sphere correction of the library on a finite specimen with a layer table.

Oracle: the impact of the sphere on the reference 100 mm bonded block simulated directly
(FE, tol 1e-5). The layer table's paraboloid prediction plus the correction computed on the
specimen itself (FE sphere − FE paraboloid) must match it within 0.1 % in u_max and t_u (measured ≤ 0.06 %);
the half-space correction used before was 0.15-0.47 % low here (0.29-0.51 % on deep MX impacts of the coverage benchmark) (the sphere's
effect is larger on the block: u_max +2.8 % vs +2.4 % at u_max/R 0.7)."""

from __future__ import annotations

import numpy as np
import pytest

from labqc.identify import ImpactData, RigSetup
from labqc.identify.curves import default_curves
from labqc.identify.library_id import _corrections, _Problem
from labqc.identify.models import model_spec
from labqc.library import load_library
from labqc.rig import reference_rig
from labqc.solvers import simulate

FEATS = ("u_max", "t_u")


@pytest.mark.parametrize("params,V", [({"E": 1.2e5, "tau": 0.2}, 0.42),
                                      ({"E": 3e5, "tau": 0.05}, 0.3)])
def test_sphere_correction_on_the_block_matches_the_direct_simulation(params, V):
    setup = RigSetup.from_rig(reference_rig())  # sphere on the 100 mm bonded block
    assert setup.shape == "sphere" and not setup.is_halfspace
    spec = model_spec("MX")
    mat = spec.material(params, setup.nu)
    direct = simulate(mat, setup.impactor(V, 0.0), setup.specimen(), tol=1e-5)
    imp = ImpactData(V=V, u_max=direct.u_max, t_u=direct.t_u, v_final=direct.v_final,
                     friction_decel=0.0)
    pb = _Problem(spec, [imp], setup, default_curves(load_library()), FEATS, (), 0.0)
    assert pb.layered
    q = spec.q_from_params(params)
    corr, notes, info = _corrections(pb, q, 1e-3)
    assert not notes and "on the specimen" in info["what"][0], (notes, info)
    pred = pb.predict(q, with_corr=False)["pred"][0, 0] + corr[0]
    rel = pred / np.array([direct.u_max, direct.t_u]) - 1.0
    assert np.all(np.abs(rel) <= 1e-3), (params, V, rel, direct.u_max / setup.R)
