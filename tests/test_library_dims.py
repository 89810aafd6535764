"""The library file's axes are HDF5 dimension scales attached to its node arrays."""

import h5py
import numpy as np

from labqc.library.grid import Axis, TableSpec, pi_axis
from labqc.library.groups import RESPONSES
from labqc.library.store import DIAGNOSTICS, TableData, read_library, write_library


def _table(spec: TableSpec) -> TableData:
    shape = spec.shape
    rng = np.random.default_rng(1)
    cells = tuple(n - 1 for n in shape)
    return TableData(
        spec=spec, responses={r: rng.random(shape) for r in RESPONSES},
        status=np.zeros(shape, np.int8), diagnostics={d: rng.random(shape) for d in DIAGNOSTICS},
        messages={}, rebound_limit=np.full(shape[:-1], np.nan),
        rebound_limit_lower=np.full(shape[:-1], np.nan),
        error={r: np.zeros(cells) for r in RESPONSES}, attrs={"solver": "test"})


def test_axes_are_dimension_scales_of_the_node_arrays(tmp_path):
    spec = TableSpec("SRKV", "halfspace", (Axis("shape", (0.5, 0.8, 0.9), "log1m"),
                                           pi_axis(4, -1.0, 1.5)), 1e-3)
    path = write_library(tmp_path / "lib.h5", {spec.table_id: _table(spec)}, {"grid_json": "{}"})
    with h5py.File(path, "r") as f:
        g = f["tables/halfspace/SRKV"]
        for name in ("shape", "Pi_tau_theta"):
            assert h5py.h5ds.is_scale(g["axes"][name].id)
            assert g["axes"][name].attrs["NAME"] == name.encode()
        for name in [f"responses/{r}" for r in RESPONSES] + ["status"] + [
                f"diagnostics/{d}" for d in DIAGNOSTICS]:
            d = g[name]
            assert [dim.label for dim in d.dims] == ["shape", "Pi_tau_theta"], name
            np.testing.assert_array_equal(d.dims[0][0][()], (0.5, 0.8, 0.9))
            np.testing.assert_array_equal(d.dims[1][0][()], g["axes/Pi_tau_theta"][()])
        # per column (no Pi_tau_theta axis): the shape scale only
        assert [dim.label for dim in g["rebound_limit"].dims] == ["shape"]
        assert g["rebound_limit"].dims[0][0] == g["axes/shape"]
        # per cell: one less along each axis, no node scale fits
        assert all(len(dim) == 0 for dim in g[f"error/{RESPONSES[0]}"].dims)
    back = read_library(path).tables[spec.table_id]  # the reader does not mind them
    np.testing.assert_array_equal(back.responses[RESPONSES[0]],
                                  _table(spec).responses[RESPONSES[0]])
