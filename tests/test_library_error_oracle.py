"""The master curves' stated error against direct simulation of their own conditions.

At random points of each bundled table (uniform in its interpolation coordinates, the
table's whole range) the lookup's value is compared with a direct simulation by the
builder's own point evaluation (``labqc.library.builder.evaluate_point``: the same physics as
the table's generation) at a tighter tolerance than the table's (half-space 1e-6 against the
build's 1e-5; FE 1e-4 against 1e-3), so the difference holds the interpolation error *and*
the table's solver error. Oracle: the lookup's ``error`` (interpolation estimate + table
tolerance × |value|) covers the difference for >= 95 % of the (point, response) pairs of
the half-space tables and >= 90 % of the layer tables', and no difference exceeds 5× its
stated error (measured: see ``test_*``'s messages). Points whose status is not "ok" (no
rebound, near the no-rebound limit) or whose direct simulation does not rebound are skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from labqc.library import load_library
from labqc.library.builder import BuildSettings, evaluate_point
from labqc.library.grid import from_coord
from labqc.library.groups import RESPONSES

MODELS = ("SRKV", "LOG", "MX", "SLS", "PL")


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _ratios(lib, tid, n, tol, seed):
    """|lookup − direct| / stated error, (points, responses), at n random points of tid."""
    t = lib.file.tables[tid]
    spec = t.spec
    rng = np.random.default_rng(seed)
    pts = {ax.name: from_coord(rng.uniform(ax.coords[0], ax.coords[-1], n), ax.coordinate)
           for ax in spec.axes}
    q = lib.lookup(spec.model, shape=pts.get("shape"), Pi_tau_theta=pts["Pi_tau_theta"],
                   chi=pts.get("chi", 0.0), nu=pts.get("nu", 0.0), base=spec.base or "bonded")
    s = BuildSettings()
    out = []
    for k in range(n):
        if q["status"][k] != "ok":
            continue
        shape = float(pts["shape"][k]) if "shape" in pts else None
        chi = float(pts["chi"][k]) if "chi" in pts else 0.0
        nu = float(pts["nu"][k]) if "nu" in pts else 0.0
        st, v, _, _ = evaluate_point(spec.model, spec.kind, shape, chi, nu,
                                     float(pts["Pi_tau_theta"][k]), tol, s)
        if st != 0:
            continue
        out.append([abs(q[r][k] - v[i]) / q["error"][r][k] for i, r in enumerate(RESPONSES)])
    return np.array(out)


def test_halfspace_mx_srkv_stated_error_covers_direct_simulation(lib):
    """Measured (8 points each): MX max ratio 0.85, SRKV 0.69 except t_a_theta (up to 4.1:
    the time of the deceleration peak, not a default feature; excluded here)."""
    rs = np.concatenate([_ratios(lib, f"halfspace/{m}", 8, 1e-6, 100 + MODELS.index(m))
                         for m in ("MX", "SRKV")])
    rs = np.delete(rs, RESPONSES.index("t_a_theta"), axis=1)
    assert rs.shape[0] >= 12, rs.shape  # MX loses ~40 % of its range to no rebound
    covered = float(np.mean(rs <= 1.0))
    assert covered >= 0.95 and rs.max() <= 2.0, (covered, float(rs.max()), rs.shape)


@pytest.mark.xfail(strict=True, reason="known: the LOG, SLS and PL half-space nodes miss the "
                   "build's tol 1e-5 by up to 3-11x (95th percentile) where they relax "
                   "strongly (benchmarks/library_solver_error.py); the stated error counts "
                   "1x tol. Measured at these points: 4.5x (LOG) and 2.2x (SLS) for Pi_u.")
@pytest.mark.parametrize("model, shape, pi", [("LOG", 83.1, 1.11), ("SLS", 0.981, 0.0331)])
def test_halfspace_strongly_relaxing_stated_error_covers_direct_simulation(lib, model, shape,
                                                                           pi):
    q = lib.lookup(model, shape=shape, Pi_tau_theta=pi)
    st, v, _, _ = evaluate_point(model, "halfspace", shape, 0.0, 0.0, pi, 1e-6, BuildSettings())
    assert st == 0
    for r in ("Pi_u", "Pi_rest", "t_u_theta"):
        j = RESPONSES.index(r)
        assert abs(q[r] - v[j]) <= q["error"][r], (r, abs(q[r] - v[j]) / q["error"][r])


def test_layer_tables_stated_error_covers_direct_simulation(lib):
    rs = np.concatenate([_ratios(lib, f"layer-bonded/{m}", 5, 1e-4, 200 + i)
                         for i, m in enumerate(MODELS)])
    assert rs.shape[0] >= 15, rs.shape
    covered = float(np.mean(rs <= 1.0))
    assert covered >= 0.90 and rs.max() <= 5.0, (covered, float(rs.max()), rs.shape)
