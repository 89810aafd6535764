"""The HDF5 file format of the master-curve library (schema version 1, ``docs/library.md``).

Layout::

    /                          attrs: format, schema_version, provenance (labqc version,
                               created_utc, build times, backend, workers, grid and settings
                               as JSON, library versions, platform), responses
    /tables/<kind>/<MODEL>/    attrs: model, kind, base, shape_key, modulus_key, axes, solver,
                               tol, method, rig (JSON), counts
        axes/<name>            node values; attrs coordinate, units, description
        responses/<name>       float64, shape = node counts of the axes; NaN without result
        status                 int8: 0 ok, 1 no rebound, 2 solver failure
        failure_index/_message node indices and messages of the non-ok points
        diagnostics/<name>     solver diagnostics per node (wall time, steps, fit error, ...)
        rebound_limit          Pi_tau_theta of the no-rebound limit per column (NaN: none)
        rebound_limit_lower    the largest Pi_tau_theta found without rebound (bracket)
        error/<name>           estimated absolute interpolation error per grid cell

The ``axes/<name>`` datasets are HDF5 dimension scales (``CLASS = "DIMENSION_SCALE"``, named
after the axis) attached to the dimensions of every node array (responses, status,
diagnostics) and, without ``Pi_tau_theta``, of the per-column arrays (``rebound_limit*``);
each such dimension is also labelled with the axis name. Tools that follow the HDF5
dimension-scale convention (h5py ``dset.dims``, netCDF-4, HDFView, xarray via h5netcdf) then
know the coordinates of each array without the ``axes`` attribute. The per-cell ``error``
arrays (one less along every axis) have no scales.

Files are written to a temporary name and renamed, so a crash never leaves half a file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path
from labqc.library.grid import GridSpec, TableSpec
from labqc.library.groups import RESPONSE_DEFINITIONS, RESPONSES
from labqc.library.interp import LOG_RESPONSES
from labqc.materials.registry import model_info

__all__ = [
    "FORMAT",
    "SCHEMA_VERSION",
    "STATUS_CODES",
    "DIAGNOSTICS",
    "TableData",
    "LibraryFile",
    "write_library",
    "read_library",
]

FORMAT = "labqc-master-curves"
SCHEMA_VERSION = 1
STATUS_CODES = {0: "ok", 1: "no rebound", 2: "solver failure"}
#: Per-point solver diagnostics stored with every table (NaN when a solver does not report one).
DIAGNOSTICS = ("wall_time_s", "n_steps", "n_rejected", "prony_max_rel_error", "prony_terms")

_AXIS_DESCRIPTION = {
    "shape": "shape parameter of the model (see attribute shape_key)",
    "chi": RESPONSE_DEFINITIONS["chi"],
    "nu": "Poisson ratio (constant in time)",
    "Pi_tau_theta": RESPONSE_DEFINITIONS["Pi_tau_theta"],
}


@dataclass(frozen=True, eq=False)
class TableData:
    """The contents of one table.

    Attributes
    ----------
    spec : TableSpec
        Axes and tolerance.
    responses : dict
        Response name -> array of ``spec.shape`` (NaN where no result).
    status : ndarray of int8
        0 ok, 1 no rebound, 2 solver failure (:data:`STATUS_CODES`).
    diagnostics : dict
        Diagnostic name -> array of ``spec.shape``.
    messages : dict
        Flat node index -> solver message, for the non-ok nodes.
    rebound_limit, rebound_limit_lower : ndarray
        Per column (all axes but Pi_tau_theta): smallest Pi_tau_theta found with a rebound and
        largest without (a bracket of the no-rebound limit); NaN where the column has none.
    error : dict
        Response name -> estimated absolute interpolation error per cell.
    attrs : dict
        Table attributes (solver, rig, ...).
    """

    spec: TableSpec
    responses: dict[str, np.ndarray]
    status: np.ndarray
    diagnostics: dict[str, np.ndarray]
    messages: dict[int, str]
    rebound_limit: np.ndarray
    rebound_limit_lower: np.ndarray
    error: dict[str, np.ndarray]
    attrs: dict[str, Any] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        return {"n_points": int(self.status.size), "n_ok": int(np.sum(self.status == 0)),
                "n_no_rebound": int(np.sum(self.status == 1)),
                "n_failed": int(np.sum(self.status == 2))}


@dataclass(frozen=True, eq=False)
class LibraryFile:
    """A library file read into memory: root attributes and tables by id."""

    path: str
    attrs: dict[str, Any]
    tables: dict[str, TableData]

    @property
    def grid(self) -> GridSpec:
        return GridSpec.from_json(json.loads(self.attrs["grid_json"]))


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


def _attach_scales(d, scales) -> None:
    """Attach the axes' dimension scales ``scales`` (in order) to the dimensions of ``d``
    and label them, if ``d`` has one dimension of each axis' length; else leave it."""
    if d.shape != tuple(sc.shape[0] for sc in scales):
        return
    for i, sc in enumerate(scales):
        name = sc.name.rsplit("/", 1)[-1]
        d.dims[i].attach_scale(sc)
        d.dims[i].label = name


def write_library(path, tables: dict[str, TableData], attrs: dict[str, Any]) -> Path:
    """Write a library file atomically (temporary file + rename). Returns the path."""
    import h5py

    path = Path(path)
    comp = {"compression": "gzip", "compression_opts": 6, "shuffle": True}
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["responses"] = list(RESPONSES)
            for k, v in attrs.items():
                f.attrs[k] = _jsonable(v)
            root = f.create_group("tables")
            for tid, t in tables.items():
                g = root.create_group(tid)
                spec = t.spec
                g.attrs["model"] = spec.model
                g.attrs["kind"] = spec.kind
                g.attrs["base"] = spec.base or ""
                info = model_info(spec.model)
                g.attrs["shape_key"] = info.shape or ""
                g.attrs["modulus_key"] = info.modulus
                g.attrs["scaling_modulus"] = info.modulus_doc
                g.attrs["axes"] = [a.name for a in spec.axes]
                g.attrs["tol"] = spec.tol
                g.attrs["spec_json"] = json.dumps(spec.to_json())
                for k, v in {**t.attrs, **t.counts()}.items():
                    g.attrs[k] = _jsonable(v)
                ga = g.create_group("axes")
                scales = []
                for a in spec.axes:
                    d = ga.create_dataset(a.name, data=a.array)
                    d.make_scale(a.name)
                    scales.append(d)
                    d.attrs["coordinate"] = a.coordinate
                    if a.name in _AXIS_DESCRIPTION:
                        d.attrs["units"] = "1"
                        d.attrs["description"] = _AXIS_DESCRIPTION[a.name]
                    else:  # a fixed parameter of the model (registry declaration)
                        p = info.param(a.name)
                        d.attrs["units"] = p.unit or "1"
                        d.attrs["description"] = f"fixed parameter {p.name}: {p.doc}"
                gr = g.create_group("responses")
                for name in RESPONSES:
                    d = gr.create_dataset(name, data=t.responses[name], **comp)
                    d.attrs["units"] = "1"
                    d.attrs["definition"] = RESPONSE_DEFINITIONS[name]
                    d.attrs["interpolated_as"] = "log" if name in LOG_RESPONSES else "linear"
                    _attach_scales(d, scales)
                d = g.create_dataset("status", data=t.status.astype(np.int8), **comp)
                d.attrs["codes"] = json.dumps(STATUS_CODES)
                _attach_scales(d, scales)
                idx = np.array(sorted(t.messages), dtype=np.int64)
                g.create_dataset("failure_index", data=idx)
                g.create_dataset("failure_message", data=[t.messages[i] for i in idx],
                                 dtype=h5py.string_dtype())
                gd = g.create_group("diagnostics")
                for name, arr in t.diagnostics.items():
                    _attach_scales(gd.create_dataset(name, data=arr, **comp), scales)
                columns = [sc for sc, a in zip(scales, spec.axes, strict=True)
                           if a.name != "Pi_tau_theta"]
                for name, arr, what in (
                        ("rebound_limit", t.rebound_limit,
                         "smallest Pi_tau_theta found with a rebound below which the column has "
                         "none (NaN: rebound everywhere on the grid, or nowhere)"),
                        ("rebound_limit_lower", t.rebound_limit_lower,
                         "largest Pi_tau_theta found without rebound (lower end of the bracket)")):
                    d = g.create_dataset(name, data=arr)
                    d.attrs["units"] = "1"
                    d.attrs["description"] = what
                    _attach_scales(d, columns)
                ge = g.create_group("error")
                ge.attrs["description"] = (
                    "estimated absolute interpolation error per grid cell (h versus 2h "
                    "estimate, docs/library.md); add the solver tolerance for the total")
                for name in RESPONSES:
                    ge.create_dataset(name, data=t.error[name], **comp)
    return path


def read_library(path) -> LibraryFile:
    """Read a library file, checking its format and schema version."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise LabqcError(f"library file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise LabqcError(f"{path} is not a readable HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise LabqcError(f"{path} is not a labqc master-curve library "
                             f"(format attribute {f.attrs.get('format')!r})")
        ver = int(f.attrs.get("schema_version", -1))
        if ver != SCHEMA_VERSION:
            raise LabqcError(f"{path} has schema version {ver}; this labqc reads version "
                             f"{SCHEMA_VERSION}")
        attrs = {k: _jsonable(v) for k, v in f.attrs.items()}
        tables: dict[str, TableData] = {}
        for kind in f["tables"]:
            for model in f["tables"][kind]:
                g = f["tables"][kind][model]
                spec = TableSpec.from_json(json.loads(g.attrs["spec_json"]))
                idx = g["failure_index"][()]
                msgs = g["failure_message"].asstr()[()] if len(idx) else []
                tables[spec.table_id] = TableData(
                    spec=spec,
                    responses={n: g["responses"][n][()] for n in RESPONSES},
                    status=g["status"][()],
                    diagnostics={n: g["diagnostics"][n][()] for n in g["diagnostics"]},
                    messages={int(i): str(m) for i, m in zip(idx, msgs, strict=True)},
                    rebound_limit=g["rebound_limit"][()],
                    rebound_limit_lower=g["rebound_limit_lower"][()],
                    error={n: g["error"][n][()] for n in RESPONSES},
                    attrs={k: _jsonable(v) for k, v in g.attrs.items()},
                )
    return LibraryFile(path=str(path), attrs=attrs, tables=tables)
