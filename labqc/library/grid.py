"""Grids of the master-curve library: axes, tables and the bundled/quick grid definitions.

A *table* holds the responses of one model for one kind of specimen on a tensor grid whose
last axis is always ``Pi_tau_theta``:

* ``halfspace``: axes (shape, Pi_tau_theta), or (Pi_tau_theta,) for MX;
* ``layer-bonded`` / ``layer-frictionless``: axes (shape, chi, nu, Pi_tau_theta), with
  chi = sqrt(R*u_el)/H (chi = 0 is the half-space) and the Poisson ratio nu.

A model with *fixed* parameters (given, not identified: the fractional order q of FZ) has one
more axis per fixed parameter after ``shape``, named after the parameter. Which models have
tables, their shape and fixed-parameter nodes and coordinates are the declarations of the
model registry (``ModelInfo.library``, ``fixed_nodes``, :mod:`labqc.materials.registry`).

Each axis has a *coordinate* in which it is interpolated: ``log10`` (Pi_tau_theta, LOG lam),
``log1m`` = -ln(1 - s) (SLS alpha, SRKV gamma: the responses behave like powers of 1 - s)
or ``linear`` (PL beta, chi, nu).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from labqc.errors import LabqcError
from labqc.library.groups import check_model
from labqc.materials.registry import COORDINATES, ShapeNodes, master_curve_models, model_info

__all__ = [
    "Axis",
    "TableSpec",
    "GridSpec",
    "KINDS",
    "COORDINATES",
    "SHAPE_COORDINATE",
    "to_coord",
    "from_coord",
    "default_grid",
    "quick_grid",
    "grid_by_name",
    "GRID_NAMES",
    "pi_axis",
]

KINDS = ("halfspace", "layer-bonded", "layer-frictionless")



def _shape_coordinates() -> dict[str, str]:
    return {k: model_info(k).shape_coordinate for k in master_curve_models()
            if model_info(k).shape is not None}


def __getattr__(name: str):
    # SHAPE_COORDINATE: interpolation coordinate of each model's shape parameter, from the
    # registry at each access (so that models registered later are included)
    if name == "SHAPE_COORDINATE":
        return _shape_coordinates()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

_AXIS_COORD = {"Pi_tau_theta": "log10", "chi": "linear", "nu": "linear"}


def to_coord(values, coordinate: str) -> np.ndarray:
    """Map axis values to their interpolation coordinate."""
    v = np.asarray(values, dtype=float)
    if coordinate == "log10":
        return np.log10(v)
    if coordinate == "log1m":
        return -np.log1p(-v)
    if coordinate == "linear":
        return v.copy() if v.ndim else v
    raise LabqcError(f"unknown axis coordinate {coordinate!r}; allowed: {', '.join(COORDINATES)}")


def from_coord(c, coordinate: str) -> np.ndarray:
    """Inverse of :func:`to_coord`."""
    c = np.asarray(c, dtype=float)
    if coordinate == "log10":
        return 10.0**c
    if coordinate == "log1m":
        return -np.expm1(-c)
    if coordinate == "linear":
        return c.copy() if c.ndim else c
    raise LabqcError(f"unknown axis coordinate {coordinate!r}; allowed: {', '.join(COORDINATES)}")


@dataclass(frozen=True)
class Axis:
    """One grid axis: its name, node values (strictly increasing) and coordinate."""

    name: str
    values: tuple[float, ...]
    coordinate: str

    def __post_init__(self):
        vals = tuple(float(v) for v in self.values)
        object.__setattr__(self, "values", vals)
        if self.coordinate not in COORDINATES:
            raise LabqcError(f"axis {self.name}: coordinate must be one of "
                             f"{', '.join(COORDINATES)}, got {self.coordinate!r}")
        if len(vals) < 1 or not all(math.isfinite(v) for v in vals):
            raise LabqcError(f"axis {self.name} needs finite node values")
        c = to_coord(np.array(vals), self.coordinate)
        if not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
            raise LabqcError(f"axis {self.name}: nodes must be strictly increasing and valid for "
                             f"the {self.coordinate} coordinate")

    @property
    def array(self) -> np.ndarray:
        """Node values as an array."""
        return np.array(self.values)

    @property
    def coords(self) -> np.ndarray:
        """Node values in the interpolation coordinate."""
        return to_coord(self.array, self.coordinate)

    def to_json(self) -> dict:
        return {"name": self.name, "values": list(self.values), "coordinate": self.coordinate}


@dataclass(frozen=True)
class TableSpec:
    """Grid of one table: model, specimen kind, axes (last: Pi_tau_theta), solver tolerance."""

    model: str
    kind: str
    axes: tuple[Axis, ...]
    tol: float

    def __post_init__(self):
        object.__setattr__(self, "model", check_model(self.model))
        if self.kind not in KINDS:
            raise LabqcError(f"table kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        names = tuple(a.name for a in self.axes)
        expected = self.expected_axes(self.model, self.kind)
        if names != expected:
            raise LabqcError(
                f"table {self.model}/{self.kind}: axes must be {expected}, got {names}")
        if not (1e-7 <= float(self.tol) <= 0.1):
            raise LabqcError(f"table tol must lie in [1e-7, 0.1], got {self.tol!r}")
        for a in self.axes:
            if a.name == "chi" and (a.values[0] < 0):
                raise LabqcError("chi nodes must be >= 0")
            if a.name == "nu" and not (0 <= a.values[0] and a.values[-1] < 0.5):
                raise LabqcError("nu nodes must lie in [0, 0.5)")

    @staticmethod
    def expected_axes(model: str, kind: str) -> tuple[str, ...]:
        info = model_info(model)
        shape = () if info.shape is None else ("shape",)
        if kind == "halfspace":
            return (*shape, *info.fixed, "Pi_tau_theta")
        return (*shape, *info.fixed, "chi", "nu", "Pi_tau_theta")

    @property
    def table_id(self) -> str:
        return f"{self.kind}/{self.model}"

    @property
    def base(self) -> str | None:
        return None if self.kind == "halfspace" else self.kind.split("-", 1)[1]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def axis(self, name: str) -> Axis | None:
        for a in self.axes:
            if a.name == name:
                return a
        return None

    def to_json(self) -> dict:
        return {"model": self.model, "kind": self.kind, "tol": self.tol,
                "axes": [a.to_json() for a in self.axes]}

    @classmethod
    def from_json(cls, d: dict) -> TableSpec:
        return cls(model=d["model"], kind=d["kind"], tol=float(d["tol"]),
                   axes=tuple(Axis(a["name"], tuple(a["values"]), a["coordinate"])
                              for a in d["axes"]))


@dataclass(frozen=True)
class GridSpec:
    """All tables of a library build."""

    name: str
    tables: tuple[TableSpec, ...]
    description: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        ids = [t.table_id for t in self.tables]
        if len(set(ids)) != len(ids):
            raise LabqcError(f"grid {self.name}: duplicate tables {ids}")

    def to_json(self) -> dict:
        return {"name": self.name, "description": self.description,
                "tables": [t.to_json() for t in self.tables]}

    @classmethod
    def from_json(cls, d: dict) -> GridSpec:
        return cls(name=d["name"], description=d.get("description", ""),
                   tables=tuple(TableSpec.from_json(t) for t in d["tables"]))

    def fingerprint(self) -> str:
        """SHA-256 of the canonical JSON form (identifies the grid in checkpoints)."""
        s = json.dumps(self.to_json(), sort_keys=True)
        return hashlib.sha256(s.encode()).hexdigest()

    def select(self, models=None, kinds=None) -> GridSpec:
        """The sub-grid with only the given models and/or kinds."""
        models = None if models is None else {check_model(m) for m in models}
        if kinds is not None:
            bad = set(kinds) - set(KINDS)
            if bad:
                raise LabqcError(f"unknown table kinds {sorted(bad)}; allowed: {', '.join(KINDS)}")
        tabs = tuple(t for t in self.tables
                     if (models is None or t.model in models)
                     and (kinds is None or t.kind in kinds))
        if not tabs:
            raise LabqcError("the selection leaves no table to build")
        return GridSpec(name=self.name, tables=tabs, description=self.description)

    @property
    def size(self) -> int:
        return sum(t.size for t in self.tables)


# ---------------------------------------------------------------------------------------------
# grid definitions
# ---------------------------------------------------------------------------------------------
def pi_axis(per_decade: int, lo: float = -3.0, hi: float = 3.0, extra=()) -> Axis:
    """Pi_tau_theta nodes log-spaced at ``per_decade`` from 10**lo to 10**hi, plus ``extra``."""
    n = int(round((hi - lo) * per_decade)) + 1
    c = np.linspace(lo, hi, n)
    if len(extra):
        c = np.unique(np.concatenate([c, np.log10(np.asarray(extra, float))]))
    return Axis("Pi_tau_theta", tuple(_sig(10.0**c)), "log10")


def _sig(values, digits: int = 12) -> list[float]:
    """Values rounded to ``digits`` significant digits (readable node values in the files)."""
    return [float(f"{v:.{digits}g}") for v in np.asarray(values, float)]


def _log1m_nodes(s_lo: float, s_hi: float, n: int, digits: int = 10) -> np.ndarray:
    """``n`` nodes uniform in -ln(1 - s) from s_lo to s_hi, rounded to ``digits``."""
    c = np.linspace(-math.log1p(-s_lo), -math.log1p(-s_hi), n)
    return np.array(_sig(-np.expm1(-c), digits))


def _node_values(nodes: ShapeNodes, coordinate: str) -> tuple[float, ...]:
    """Node values of a declaration: ``n`` nodes uniform in ``coordinate`` from ``lo`` to
    ``hi`` rounded to ``digits`` significant digits, then the ``extra`` nodes; or the
    explicit ``values``."""
    if nodes.values:
        return tuple(float(v) for v in nodes.values)
    if coordinate == "log1m":
        vals = list(_log1m_nodes(nodes.lo, nodes.hi, nodes.n, nodes.digits))
    elif coordinate == "log10":
        vals = _sig(10.0 ** np.linspace(math.log10(nodes.lo), math.log10(nodes.hi), nodes.n),
                    nodes.digits)
    elif coordinate == "linear":
        vals = _sig(np.linspace(nodes.lo, nodes.hi, nodes.n), nodes.digits)
    else:
        raise LabqcError(f"unknown axis coordinate {coordinate!r}; allowed: "
                         f"{', '.join(COORDINATES)}")
    return tuple(vals) + tuple(float(v) for v in nodes.extra)


def _table(model: str, kind: str, lib_kind: str, rest: tuple[Axis, ...], per_decade: int,
           pi_range: tuple[float, float], tol: float) -> TableSpec:
    """The table of ``model`` for grid kind ``lib_kind`` (a ``ModelInfo.library`` key):
    shape and fixed-parameter axes from the registry, then ``rest`` (chi, nu), then
    Pi_tau_theta at ``per_decade`` over ``pi_range`` (log10; the model's own if declared)."""
    info = model_info(model)
    nodes = info.library[lib_kind]
    axes = []
    if info.shape is not None:
        coord = nodes.coordinate or info.shape_coordinate
        axes.append(Axis("shape", _node_values(nodes, coord), coord))
    for f in info.fixed:
        fn = info.fixed_axis_nodes(f, lib_kind)
        coord = fn.coordinate or "linear"
        axes.append(Axis(f, _node_values(fn, coord), coord))
    lo, hi = nodes.pi_range or pi_range
    x = pi_axis(per_decade, lo, hi, extra=nodes.pi_extra)
    return TableSpec(model, kind, (*axes, *rest, x), tol)


_NUMBER_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")


def _all_models(n: int) -> str:
    return f"all {_NUMBER_WORDS[n] if n < len(_NUMBER_WORDS) else n} models"


def default_grid() -> GridSpec:
    """The full grid: every registered model with master curves (``ModelInfo.library``), its
    shape (and fixed parameter) nodes as the registry declares them.

    The bundled library (``master_curves_v1.h5``) holds this grid's tables of the five
    models MX, SLS, PL, SRKV, LOG (built before FZ was registered; its provenance records
    its own grid and fingerprint); the FZ half-space table is built with
    ``labqc library build --models FZ --out FILE``. Half-space: Pi_tau_theta in [1e-3, 1e3]
    at 24 nodes per decade (MX with 96 per decade near its no-rebound limit), SLS alpha in
    [0.01, 0.99] (33 nodes, uniform in -ln(1-alpha)), PL beta in [0.1, 1] (38 nodes), SRKV
    gamma in [0, 0.99] (25 nodes, uniform in -ln(1-gamma)), LOG lam in [0.1, 100] (37 nodes,
    12 per decade); tol = 1e-5. Finite specimens (all models; bonded and frictionless base):
    chi in [0, 1] (9 nodes), nu in {0, 0.2, 0.3, 0.4, 0.45}, Pi_tau_theta at 12 per decade,
    8-13 shape nodes, tol = 1e-3 (the FE solver's spatial accuracy is ~0.1-0.2 %).
    """
    models = [m for m in master_curve_models()]
    tables = [_table(m, "halfspace", "halfspace", (), 24, (-3.0, 3.0), 1e-5)
              for m in models if "halfspace" in model_info(m).library]
    chi = Axis("chi", (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.65, 0.8, 1.0), "linear")
    nu = Axis("nu", (0.0, 0.2, 0.3, 0.4, 0.45), "linear")
    for m in models:
        if "layer" not in model_info(m).library:
            continue
        for kind in ("layer-bonded", "layer-frictionless"):
            tables.append(_table(m, kind, "layer", (chi, nu), 12, (-3.0, 3.0), 1e-3))
    return GridSpec("default", tuple(tables),
                    f"bundled master curves: half-space and finite specimens, "
                    f"{_all_models(len(models))}")


def quick_grid() -> GridSpec:
    """A small grid for tests and smoke runs (seconds to build): coarse half-space tables of
    the models that declare ``quick`` library nodes."""
    return GridSpec("quick", tuple(
        _table(m, "halfspace", "quick", (), 2, (-2.0, 2.0), 1e-3)
        for m in master_curve_models() if "quick" in model_info(m).library
    ), "quick smoke-test grid")


GRID_NAMES = ("default", "quick")


def grid_by_name(name: str) -> GridSpec:
    """The grid called ``name`` (one of :data:`GRID_NAMES`)."""
    if name == "default":
        return default_grid()
    if name == "quick":
        return quick_grid()
    raise LabqcError(f"unknown grid {name!r}; allowed: {', '.join(GRID_NAMES)}")

