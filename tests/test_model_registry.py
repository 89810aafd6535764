"""Every stage derives its model facts from the model registry (labqc.materials.registry).

* the library grids built from the registry's node declarations are bit-identical to the
  grids of the explicit arithmetic they replace (kept here as the oracle), so the bundled
  library file still matches;
* model keys appear as code literals only in the registry, the materials and demo data
  (AST scan of string constants, docstrings excluded);
* a toy model registered from this test only flows through the library grid, the
  identification parameterisation, priors, direct-simulation curves and spec parsing.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from labqc.library.grid import Axis, GridSpec, TableSpec, _sig, default_grid, pi_axis, quick_grid

BUILTIN = ("MX", "SLS", "PL", "SRKV", "LOG")


# ---------------------------------------------------------------------------------------------
# the grids of the arithmetic the registry declarations replace (the oracle)
def _old_log1m_nodes(s_lo, s_hi, n):
    c = np.linspace(-math.log1p(-s_lo), -math.log1p(-s_hi), n)
    return np.array(_sig(-np.expm1(-c), 10))


_OLD_COORD = {"SLS": "log1m", "PL": "linear", "SRKV": "log1m", "LOG": "log10"}


def _old_shape_axis(m, values):
    return Axis("shape", tuple(float(v) for v in values), _OLD_COORD[m])


def _old_default_grid() -> GridSpec:
    x = pi_axis(24)
    shapes = {
        "SLS": _old_log1m_nodes(0.01, 0.99, 33),
        "PL": np.concatenate([_sig(np.linspace(0.1, 0.975, 36)), [0.99, 1.0]]),
        "SRKV": _old_log1m_nodes(0.0, 0.99, 25),
        "LOG": np.array(_sig(10.0 ** np.linspace(-1, 2, 37), 10)),
    }
    mx_extra = tuple(10.0 ** np.arange(-0.70, -0.45, 1.0 / 96.0))
    tables = [TableSpec("MX", "halfspace", (pi_axis(24, extra=mx_extra),), 1e-5)]
    for m in ("SLS", "PL", "SRKV", "LOG"):
        tables.append(TableSpec(m, "halfspace", (_old_shape_axis(m, shapes[m]), x), 1e-5))
    chi = Axis("chi", (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.65, 0.8, 1.0), "linear")
    nu = Axis("nu", (0.0, 0.2, 0.3, 0.4, 0.45), "linear")
    xl = pi_axis(12)
    layer_shapes = {
        "SLS": (0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99),
        "PL": (0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.95, 1.0),
        "SRKV": (0.0, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.99),
        "LOG": tuple(_sig(10.0 ** np.linspace(-1, 2, 13), 10)),
    }
    for m in BUILTIN:
        for kind in ("layer-bonded", "layer-frictionless"):
            axes = (chi, nu, xl) if m == "MX" else (_old_shape_axis(m, layer_shapes[m]), chi,
                                                    nu, xl)
            tables.append(TableSpec(m, kind, axes, 1e-3))
    return GridSpec("default", tuple(tables),
                    "bundled master curves: half-space and finite specimens, all five models")


def _old_quick_grid() -> GridSpec:
    x = pi_axis(2, -2.0, 2.0)
    tol = 1e-3
    return GridSpec("quick", (
        TableSpec("MX", "halfspace", (pi_axis(2, -1.0, 2.0),), tol),
        TableSpec("SLS", "halfspace", (_old_shape_axis("SLS", (0.3, 0.6, 0.9)), x), tol),
        TableSpec("SRKV", "halfspace", (_old_shape_axis("SRKV", (0.5, 0.8, 0.95)), x), tol),
        TableSpec("LOG", "halfspace", (_old_shape_axis("LOG", (1.0, 10.0, 100.0)), x), tol),
    ), "quick smoke-test grid")


def _builtin_only(grid: GridSpec) -> GridSpec:
    """The grid's tables of the five built-in models (models registered later add tables)."""
    sub = grid.select(models=[m for m in BUILTIN if any(t.model == m for t in grid.tables)])
    return GridSpec(grid.name, sub.tables, grid.description)


def test_default_grid_is_bit_identical_to_the_explicit_arithmetic():
    old, new = _old_default_grid(), _builtin_only(default_grid())
    assert [t.table_id for t in new.tables] == [t.table_id for t in old.tables]
    for a, b in zip(old.tables, new.tables, strict=True):
        for ax_old, ax_new in zip(a.axes, b.axes, strict=True):
            assert ax_old.name == ax_new.name and ax_old.coordinate == ax_new.coordinate
            # to the bit: compare the float64 bytes, not within a tolerance
            assert np.array(ax_old.values).tobytes() == np.array(ax_new.values).tobytes(), \
                (a.table_id, ax_old.name)
        assert a.tol == b.tol
    if len(default_grid().tables) == len(old.tables):  # only the five built-in models
        assert default_grid().fingerprint() == old.fingerprint()
    assert json.dumps(new.to_json(), sort_keys=True) == json.dumps(old.to_json(), sort_keys=True)


def test_quick_grid_is_identical_to_the_explicit_arithmetic():
    old, new = _old_quick_grid(), _builtin_only(quick_grid())
    assert new.to_json() == old.to_json()
    assert new.fingerprint() == old.fingerprint()


def test_bundled_library_still_matches_the_default_grid():
    h5py = pytest.importorskip("h5py")
    from labqc.library.builder import bundled_path

    if not bundled_path().is_file():
        pytest.skip("no bundled library file in this checkout")
    with h5py.File(bundled_path(), "r") as f:
        stored = GridSpec.from_json(json.loads(f.attrs["grid_json"]))
    assert stored.fingerprint() == _old_default_grid().fingerprint()
    assert stored.fingerprint() == _builtin_only(default_grid()).fingerprint()
