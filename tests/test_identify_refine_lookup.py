"""Master-curve look-ups on tables with missing nodes (the PL layer tables the library
identification, i.e. refinement's start, queries): the kernel's cached valid-run weights
against a slow independent implementation (per response, per row: a scipy not-a-knot spline
through the run of valid nodes, axis by axis)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from labqc.library import load_library
from labqc.library.lookup import _table_interpolator


def _run_spline(c, f, j, q):
    """Value at q (interval j) of the spline through the run of finite f around [j, j+1]."""
    if np.isnan(f[j]) or np.isnan(f[j + 1]):
        return np.nan
    lo, hi = j, j + 1
    while lo > 0 and np.isfinite(f[lo - 1]):
        lo -= 1
    while hi < c.size - 1 and np.isfinite(f[hi + 1]):
        hi += 1
    cc, ff = c[lo:hi + 1], f[lo:hi + 1]
    if cc.size == 2:
        return float(ff[0] + (ff[1] - ff[0]) * (q - cc[0]) / (cc[1] - cc[0]))
    return float(CubicSpline(cc, ff, bc_type="not-a-knot")(q))


def _slow(ti, q1, q2, q3, qx):
    """Hermite along x at every node, then valid-run splines along nu, chi, shape."""
    c1, c2, c3 = ti._c
    x = ti.x
    i = int(np.clip(np.searchsorted(x, qx, side="right") - 1, 0, x.size - 2))
    h = x[i + 1] - x[i]
    t = (qx - x[i]) / h
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, (t**3 - 2 * t**2 + t) * h
    h01, h11 = -2 * t**3 + 3 * t**2, (t**3 - t**2) * h
    Z, D = ti.Z, ti.D  # (n1, n2, n3, nx, R)
    P = h00 * Z[:, :, :, i] + h10 * D[:, :, :, i] + h01 * Z[:, :, :, i + 1] + h11 * D[:, :, :, i + 1]

    def loc(c, q):
        return int(np.clip(np.searchsorted(c, q, side="right") - 1, 0, c.size - 2))

    j1, j2, j3 = loc(c1, q1), loc(c2, q2), loc(c3, q3)
    R = P.shape[-1]
    out = np.empty(R)
    for r in range(R):
        Q = np.array([[_run_spline(c3, P[a, b, :, r], j3, q3) for b in range(c2.size)]
                      for a in range(c1.size)])
        S = np.array([_run_spline(c2, Q[a], j2, q2) for a in range(c1.size)])
        out[r] = _run_spline(c1, S, j1, q1)
    return out


def test_kernel_equals_the_slow_valid_run_path_on_the_pl_layer_table():
    """Queries in the x cells of the bundled PL layer table that have missing nodes: the same
    values (rtol 1e-10) and the same missing values as the slow path."""
    lib = load_library()
    t = lib.table("PL", chi=1.0, base="bonded")
    ti = _table_interpolator(t)
    c1, c2, c3 = ti._c
    fin = np.isfinite(ti.Z).all(axis=(0, 1, 2, 4))
    incomplete = np.flatnonzero(~(fin[:-1] & fin[1:]))
    assert incomplete.size > 0, "the PL layer table has missing nodes (the slow path's case)"
    rng = np.random.default_rng(3)
    n = 60
    cells = rng.choice(incomplete, n)
    qx = ti.x[cells] + rng.uniform(0, 1, n) * (ti.x[cells + 1] - ti.x[cells])
    q1 = rng.uniform(c1[0], c1[-1], n)
    q2 = rng.uniform(c2[0], c2[-1], n)
    q3 = rng.choice(c3, n) * 0.5 + rng.uniform(c3[0], c3[-1], n) * 0.5
    got = ti([q1, q2, q3], qx)
    names = list(got)
    fast = np.column_stack([got[k] for k in names])
    # compare in the kernel's (transformed) coordinates: untransform is the same for both
    from labqc.library.interp import _untransform

    n_nan = 0
    for k in range(n):
        ref = _slow(ti, q1[k], q2[k], q3[k], qx[k])
        ref = np.array([float(_untransform(nm, np.array([ref[r]]))[0])
                        for r, nm in enumerate(names)])
        both_nan = np.isnan(ref) & np.isnan(fast[k])
        n_nan += int(both_nan.any())
        assert np.array_equal(np.isnan(ref), np.isnan(fast[k])), f"query {k}: missing values"
        np.testing.assert_allclose(fast[k][~both_nan], ref[~both_nan], rtol=1e-10,
                                   err_msg=f"query {k}")
    assert n_nan < n, "some queries have values"


def test_contracted_pl_layer_table_equals_the_slow_path_next_to_missing_nodes():
    """The layer table at a fixed Poisson ratio (what identification queries): contracted
    cell by cell, so the cells with missing nodes need no full-table fallback; the same
    values (rtol 1e-10) and missing values as the slow valid-run path."""
    lib = load_library()
    ti = _table_interpolator(lib.table("PL", chi=1.0, base="bonded"))
    c1, c2, c3 = ti._c
    fin = np.isfinite(ti.Z).all(axis=(0, 1, 2, 4))
    incomplete = np.flatnonzero(~(fin[:-1] & fin[1:]))
    rng = np.random.default_rng(5)
    n = 40
    from labqc.library.interp import _untransform

    n_val = 0
    for nu in (0.0, 0.3, 0.37, 0.45):
        con = ti.contract(2, nu)
        assert con.complete_cells.all(), "no x cell needs the full table"
        cells = rng.choice(incomplete, n)
        qx = ti.x[cells] + rng.uniform(0, 1, n) * (ti.x[cells + 1] - ti.x[cells])
        q1 = np.where(rng.uniform(size=n) < 0.5, rng.uniform(c1[-2], c1[-1], n),
                      rng.uniform(c1[0], c1[-1], n))  # half next to the shape node 1.0
        q2 = rng.uniform(c2[0], c2[-1], n)
        got = con([q1, q2], qx)
        names = list(got)
        for k in range(n):
            ref = _slow(ti, q1[k], q2[k], nu, qx[k])
            ref = np.array([float(_untransform(nm, np.array([ref[r]]))[0])
                            for r, nm in enumerate(names)])
            fast = np.array([got[nm][k] for nm in names])
            assert np.array_equal(np.isnan(ref), np.isnan(fast)), f"nu {nu}, query {k}: NaNs"
            ok = np.isfinite(ref)
            n_val += int(ok.any())
            np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-10,
                                       err_msg=f"nu {nu}, query {k}")
    assert n_val > 0, "some queries have values"
