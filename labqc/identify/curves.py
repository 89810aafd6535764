"""Where identification gets its master curves: the library file, or direct simulation.

A *curve source* evaluates the dimensionless responses of a model at (shape, Pi_tau_theta,
chi, nu, base), vectorised, with an absolute error estimate per response:
* :class:`LibraryCurves` -- the master-curve library (:func:`labqc.library.load_library`):
  interpolation, ~5 µs per point; the normal path (identification in milliseconds);
* :class:`SimulationCurves` -- one impact simulation per point with the library builder's
  own point evaluation (:func:`labqc.library.builder.evaluate_point`), i.e. a library with an
  infinitely fine grid; milliseconds per point. A fallback while no library file exists, and
  an oracle for the library path in the tests.

Both describe the *reference conditions* of the master curves: a rigid paraboloid, no rail
friction, a half-space (chi = 0) or an ideal layer of infinite lateral extent (chi > 0).
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.library import load_library
from labqc.library.builder import BuildSettings, evaluate_point
from labqc.library.grid import from_coord, to_coord
from labqc.library.groups import RESPONSES, check_model
from labqc.library.interp import TableInterpolator
from labqc.materials.registry import model_info

__all__ = ["LibraryCurves", "SimulationCurves", "default_curves"]


class _TablePlan:
    """What a table's look-ups need, prepared once: axis clamps and coordinates, the
    interpolator, cell strides and the flattened per-cell error estimates."""

    def __init__(self, t):
        spec = t.spec
        self.axes = [(a.name, a.values[0], a.values[-1], a.coordinate) for a in spec.axes]
        self.nodes = [np.asarray(a.coords, float) for a in spec.axes]
        self.interp = TableInterpolator(self.nodes[:-1], self.nodes[-1], t.responses)
        cell_shape = tuple(max(n.size - 1, 1) for n in self.nodes)
        self.strides = [int(np.prod(cell_shape[i + 1:])) for i in range(len(cell_shape))]
        self.error = {k: np.ascontiguousarray(t.error[k], float).ravel() for k in RESPONSES}
        for k in RESPONSES:
            if self.error[k].size != int(np.prod(cell_shape)):
                raise LabqcError(f"table {spec.table_id}: error estimate of {k} has "
                                 f"{self.error[k].size} cells, expected {cell_shape}")
        self.tol = float(spec.tol)
        self.info = model_info(spec.model)
        names = [a.name for a in spec.axes]
        self.nu_axis = names.index("nu") if "nu" in names else -1
        self._sliced: dict[tuple, Any] = {}

    def sliced(self, name: str, coord: float, names=None):
        """The interpolator with smooth axis ``name`` fixed at ``coord`` (interpolation
        coordinate; :meth:`TableInterpolator.contract`), with ``contracted`` (the axis'
        index), ``complete_cells`` and ``all_complete``; None if the table has no such
        axis. ``names``: only these responses (:meth:`TableInterpolator.subset`)."""
        axes = [a[0] for a in self.axes[:-1]]
        if name not in axes:
            return None
        key = (name, float(coord), None if names is None else tuple(names))
        ti = self._sliced.get(key)
        if ti is None:
            if names is not None:
                ti = self.sliced(name, coord).subset(names)
            else:
                k = axes.index(name)
                ti = self.interp.contract(k, float(coord))
                ti.contracted = k
                ti.all_complete = bool(ti.complete_cells.all())
            self._sliced[key] = ti
        return ti

    def full(self, names=None):
        """The table's interpolator, for the responses ``names`` only if given."""
        if names is None:
            return self.interp
        key = ("full", tuple(names))
        ti = self._sliced.get(key)
        if ti is None:
            ti = self._sliced[key] = self.interp.subset(names)
        return ti


def _kind(layered: bool, base: str) -> str:
    return f"layer-{base}" if layered else "halfspace"


class LibraryCurves:
    """Master curves from a library file (a :class:`labqc.library.MasterCurveLibrary`)."""

    name = "library"

    def __init__(self, lib):
        self.lib = lib
        self._plans: dict[tuple, _TablePlan] = {}

    def has(self, model: str, layered: bool = False, base: str = "bonded") -> bool:
        return self.lib.has_table(model, _kind(layered, base))

    def ranges(self, model: str, layered: bool = False, base: str = "bonded"
               ) -> dict[str, tuple[float, float]]:
        """Axis ranges of the table: ``shape``, ``Pi_tau_theta`` and (layer) ``chi``, ``nu``."""
        return self.lib.ranges(model, chi=1.0 if layered else 0.0, base=base)

    def shape_nodes(self, model: str, layered: bool = False, base: str = "bonded"):
        """Tabulated shape nodes (None for MX)."""
        t = self.lib.table(model, chi=1.0 if layered else 0.0, base=base)
        ax = t.spec.axis("shape")
        return None if ax is None else np.array(ax.values)

    def _plan(self, model: str, layered: bool, base: str) -> _TablePlan:
        key = (model, layered, base)
        plan = self._plans.get(key)
        if plan is None:
            plan = _TablePlan(self.lib.table(model, chi=1.0 if layered else 0.0, base=base))
            self._plans[key] = plan
        return plan

    def responses(self, model: str, shape, Pi_tau_theta, chi=0.0, nu=0.0, base="bonded",
                  layered: bool = False, errors=RESPONSES, with_status: bool = True,
                  fixed=None, names=None) -> dict[str, Any]:
        """Responses at query points inside the table's ranges; see :meth:`SimulationCurves`.

        The same interpolation and error estimate as :meth:`MasterCurveLibrary.lookup` (the
        library's :class:`~labqc.library.interp.TableInterpolator` on the table's nodes and
        its per-cell error plus the table tolerance), without the lookup's per-call
        validation (the caller keeps queries in range; values outside are clamped to the
        table); points without a value are passed to ``lookup`` for their status (no rebound,
        ...). Tested equal to ``lookup`` to the last bit. ``errors`` names the responses whose
        error estimate is wanted (all by default; the others are left out of ``error``);
        ``with_status=False`` skips the status of points without a value (``status`` is
        None; ``ok`` is still given). ``names``: only these responses (and Pi_u, Pi_rest,
        which ``ok`` needs, and those in ``errors``) are interpolated and returned (the
        kernel's cost is proportional to their number; the values are the same).
        """
        plan = self._plans.get((model, bool(layered), base))
        if plan is None:
            plan = self._plan(check_model(model), bool(layered), base)
            self._plans[(model, bool(layered), base)] = plan
        want = None
        if names is not None:
            keep = {"Pi_u", "Pi_rest", *names, *errors}
            want = tuple(k for k in RESPONSES if k in keep)
        x = np.atleast_1d(np.asarray(Pi_tau_theta, float)).ravel()
        info = plan.info
        fixed = info.check_fixed(fixed) if (fixed or info.fixed) else {}
        given = {"Pi_tau_theta": x, "shape": shape, "chi": chi, "nu": nu, **fixed}
        coords = []  # per axis: a float (one value for every query) or an array
        for name, lo, hi, coordinate in plan.axes:
            if name in fixed and not lo - 1e-9 * abs(lo) <= fixed[name] <= hi + 1e-9 * abs(hi):
                raise LabqcError(f"{model}: the fixed parameter {name} = {fixed[name]:g} is "
                                 f"outside the library's range [{lo:g}, {hi:g}]; use "
                                 "library='simulate' (direct simulation) for other values")
            v = np.asarray(given[name], float)
            if v.ndim == 0:
                coords.append(float(to_coord(min(max(float(v), lo), hi), coordinate)))
                continue
            v = np.minimum(np.maximum(v, lo), hi)  # as np.clip (NaN stays NaN), cheaper
            if v.shape != x.shape:
                v = np.broadcast_to(v, x.shape)
            coords.append(to_coord(v, coordinate))

        def arrays(cs):
            return [np.full(x.size, c) if isinstance(c, float) else c for c in cs]

        sl = None
        if layered and isinstance(coords[plan.nu_axis], float):
            sl = plan.sliced("nu", coords[plan.nu_axis], want)
        if sl is None:
            coords = arrays(coords)
            res = plan.full(want)(coords[:-1], coords[-1])
        else:
            smooth = arrays([c for i, c in enumerate(coords[:-1]) if i != sl.contracted])
            res = sl(smooth, coords[-1])
            if not sl.all_complete:
                xn = plan.nodes[-1]
                ix = np.clip(np.searchsorted(xn, coords[-1], side="right") - 1, 0,
                             xn.size - 2)
                miss = ~sl.complete_cells[ix]
                if miss.any():  # cells the contraction does not cover: the full table
                    full = plan.full(want)([c[miss] for c in arrays(coords[:-1])],
                                           coords[-1][miss])
                    for k in res:
                        res[k][miss] = full[k]
        flat = np.zeros(x.size, dtype=np.intp)
        if errors:
            for nodes, stride, c in zip(plan.nodes, plan.strides, coords, strict=True):
                if nodes.size >= 2:
                    j = np.searchsorted(nodes, c, side="right") - 1
                    flat += np.clip(j, 0, nodes.size - 2) * stride
        out = {k: np.asarray(res[k], float) for k in (want or RESPONSES)}
        err = {}
        for k in errors:
            v = out[k]
            err[k] = np.where(np.isfinite(v), plan.error[k][flat] + plan.tol * np.abs(v), np.nan)
        out["error"] = err
        ok = np.isfinite(out["Pi_u"]) & np.isfinite(out["Pi_rest"])
        if ok.all() or not with_status:
            status = np.where(ok, "ok", "unavailable") if with_status else None
        else:
            status = np.full(x.size, "ok", dtype=object)
            full = {k: np.broadcast_to(np.asarray(given[k], float), x.shape)
                    for k in ("shape", "chi", "nu")}
            finite = np.isfinite(x) & np.isfinite(full["chi"]) & np.isfinite(full["nu"])
            has_shape = model_info(model).shape is not None
            if has_shape:
                finite &= np.isfinite(full["shape"])
            bad = ~ok & finite  # a non-finite query has no status to look up
            if bad.any():
                sub = {k: v[bad] for k, v in full.items()}
                r = self.lib.lookup(model, shape=sub["shape"] if has_shape else None,
                                    Pi_tau_theta=x[bad], chi=sub["chi"] if layered else 0.0,
                                    nu=sub["nu"] if layered else 0.0, base=base,
                                    fixed=fixed or None)
                status[bad] = np.atleast_1d(np.asarray(r["status"]))
            status[~ok & ~finite] = "unavailable"
            status[~ok & (status == "ok")] = "unavailable"
            status = status.astype(str)
        out["ok"] = ok
        out["status"] = status
        return out

    def describe(self) -> dict[str, Any]:
        p = self.lib.provenance
        return {"source": "library", "path": self.lib.path,
                "labqc_version": p.get("labqc_version"), "created_utc": p.get("created_utc"),
                "grid_name": p.get("grid_name"), "fingerprint": p.get("fingerprint")}


class SimulationCurves:
    """Master curves by direct simulation of every query point (slow, no grid error).

    Parameters
    ----------
    tol : float
        Solver tolerance of each point (relative accuracy of the responses).
    """

    name = "simulation"

    def __init__(self, tol: float = 1e-3):
        self.tol = float(tol)
        self.settings = BuildSettings()
        self.n_evaluations = 0

    def has(self, model: str, layered: bool = False, base: str = "bonded") -> bool:
        check_model(model)
        return True

    def ranges(self, model: str, layered: bool = False, base: str = "bonded"
               ) -> dict[str, tuple[float, float]]:
        info = model_info(check_model(model))
        out: dict[str, tuple[float, float]] = {"Pi_tau_theta": (1e-3, 1e3)}
        if info.shape is not None:
            rng = info.curve_shape_range or info.shape_bounds
            if rng is None:
                raise LabqcError(f"model {info.key} declares neither curve_shape_range nor "
                                 "shape_bounds: the simulated master curves need a shape range")
            out["shape"] = tuple(rng)
        for p in info.fixed_params:  # any admissible value: simulated on demand
            out[p.name] = (p.lo, p.hi)
        if layered:
            out["chi"] = (0.0, 1.0)
            out["nu"] = (0.0, 0.45)
        return out

    def shape_nodes(self, model: str, layered: bool = False, base: str = "bonded"):
        model = check_model(model)
        r = self.ranges(model, layered, base).get("shape")
        if r is None:
            return None
        coordinate = model_info(model).shape_coordinate
        cs = np.linspace(*to_coord(np.array(r), coordinate), 9)
        return from_coord(cs, coordinate)

    def responses(self, model: str, shape, Pi_tau_theta, chi=0.0, nu=0.0, base="bonded",
                  layered: bool = False, errors=RESPONSES, with_status: bool = True,
                  fixed=None, names=None) -> dict[str, Any]:
        """Responses at every query point, each by one simulation (``errors``,
        ``with_status`` and ``names`` are accepted for the interface of
        :meth:`LibraryCurves.responses`; all responses and errors are returned).
        ``fixed`` holds the values of the model's fixed parameters (scalars), if it has any.

        Returns a dict with arrays ``Pi_u``, ``Pi_rest``, ``Pi_a``, ``t_u_theta``,
        ``t_a_theta``, ``t_contact_theta``, ``error`` (dict of absolute errors, tol·|value|),
        ``ok`` (bool: the point rebounded) and ``status``.
        """
        model = check_model(model)
        info = model_info(model)
        fixed = info.check_fixed(fixed) if (fixed or info.fixed) else None
        x = np.atleast_1d(np.asarray(Pi_tau_theta, float))
        s = np.broadcast_to(np.asarray(shape if shape is not None else np.nan, float), x.shape)
        c = np.broadcast_to(np.asarray(chi if layered else 0.0, float), x.shape)
        n = np.broadcast_to(np.asarray(nu, float), x.shape)
        vals = np.full((x.size, len(RESPONSES)), np.nan)
        status = np.empty(x.size, dtype=object)
        kind = _kind(layered, base)
        for i in range(x.size):
            st, v, _, _ = evaluate_point(model, kind, None if np.isnan(s.flat[i]) else
                                         float(s.flat[i]), float(c.flat[i]), float(n.flat[i]),
                                         float(x.flat[i]), self.tol, self.settings,
                                         fixed=fixed)
            self.n_evaluations += 1
            status[i] = {0: "ok", 1: "no rebound"}.get(st, "unavailable")
            vals[i] = v
        out = {k: vals[:, j] for j, k in enumerate(RESPONSES)}
        out["error"] = {k: self.tol * np.abs(out[k]) for k in RESPONSES}
        out["ok"] = (status == "ok") & np.isfinite(out["Pi_u"])
        out["status"] = status.astype(str)
        return out

    def describe(self) -> dict[str, Any]:
        return {"source": "simulation", "tol": self.tol,
                "rig": {"R": self.settings.R, "M": self.settings.M, "V": self.settings.V},
                "n_evaluations": self.n_evaluations}


_CURVES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _library_curves(lib) -> LibraryCurves:
    """One LibraryCurves per loaded library (keeps its interpolators across calls)."""
    try:
        return _CURVES[lib]
    except (KeyError, TypeError):
        lc = LibraryCurves(lib)
        try:
            _CURVES[lib] = lc
        except TypeError:
            pass
        return lc


def default_curves(library=None, *, fallback: bool = True):
    """The curve source for ``library``: a path, a loaded library, ``"simulate"`` or None.

    None opens the bundled library; if it is missing and ``fallback`` is true, direct
    simulation is used instead (its ``describe()`` says so, and identification warns).
    """
    if library is None:
        try:
            return _library_curves(load_library())
        except LabqcError:
            if not fallback:
                raise
            return SimulationCurves()
    if isinstance(library, LibraryCurves | SimulationCurves):
        return library
    if isinstance(library, str) and library.strip().lower() in ("simulate", "simulation"):
        return SimulationCurves()
    if hasattr(library, "lookup") and hasattr(library, "ranges"):
        return _library_curves(library)
    return _library_curves(load_library(library))

