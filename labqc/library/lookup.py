"""Look up the master curves: vectorised interpolation, error estimates, inverse look-ups.

``load_library()`` opens the bundled file (or a given path) and returns a
:class:`MasterCurveLibrary`::
    lib = load_library()
    r = lib.lookup("SRKV", shape=0.9, Pi_tau_theta=[1.0, 2.0])     # dict of arrays
    r["Pi_u"], r["error"]["Pi_u"], r["status"]
    lib.inverse("LOG", "Pi_rest", 0.44, shape=25.0)                 # every Pi_tau_theta root
    lib.solve("SRKV", {"Pi_u": 0.39, "Pi_rest": 0.45})              # every (gamma, Pi) pair

Status per point: ``"ok"``; ``"no rebound"`` (the material does not push the impactor back:
all responses NaN); ``"near no-rebound limit"`` (the no-rebound limit lies inside the
interpolation cell, so no value can be given); ``"unavailable"`` (the solver failed at a
neighbouring node).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.library.builder import bundled_path
from labqc.library.grid import from_coord, to_coord
from labqc.library.groups import RESPONSES, check_model
from labqc.library.interp import TableInterpolator
from labqc.library.store import LibraryFile, TableData, read_library
from labqc.materials.registry import master_curve_models, model_info

__all__ = ["MasterCurveLibrary", "load_library", "DERIVED", "STATUS"]

#: Groups derived from the stored responses and Pi_tau_theta by every lookup.
DERIVED = ("Pi_theta_tu", "Pi_tau_tu", "Pi_tau_ta")
STATUS = ("ok", "no rebound", "near no-rebound limit", "unavailable")
_REL_SLACK = 1e-9  # queries this close outside a range are clamped onto it


def _table_interpolator(t: TableData) -> TableInterpolator:
    coords = [a.coords for a in t.spec.axes[:-1]]
    return TableInterpolator(coords, t.spec.axes[-1].coords, t.responses)


class MasterCurveLibrary:
    """The master curves of one library file (see :func:`load_library`)."""

    def __init__(self, lf: LibraryFile):
        self.file = lf
        self._interp: dict[str, TableInterpolator] = {}
        self._col_lower: dict[str, np.ndarray] = {}

    # -- description -------------------------------------------------------------------------
    @property
    def path(self) -> str:
        return self.file.path

    @property
    def provenance(self) -> dict[str, Any]:
        """Root attributes of the file (labqc version, dates, build times, grid, settings)."""
        return dict(self.file.attrs)

    @property
    def table_ids(self) -> tuple[str, ...]:
        return tuple(self.file.tables)

    @property
    def models(self) -> tuple[str, ...]:
        return tuple(m for m in master_curve_models()
                     if any(t.spec.model == m for t in self.file.tables.values()))

    def has_table(self, model: str, kind: str = "halfspace") -> bool:
        return f"{kind}/{check_model(model)}" in self.file.tables

    def table(self, model: str, chi=0.0, base: str = "bonded") -> TableData:
        """The table used for ``model`` at ``chi`` (0: half-space) and ``base``."""
        model = check_model(model)
        layered = chi is not None and np.any(np.asarray(chi, float) != 0.0)
        if not layered:
            tid = f"halfspace/{model}"
        else:
            if base not in ("bonded", "frictionless"):
                raise LabqcError(f"base must be bonded or frictionless, got {base!r}")
            tid = f"layer-{base}/{model}"
        if tid not in self.file.tables:
            have = ", ".join(sorted(self.file.tables))
            what = ("finite-specimen (chi > 0)" if layered else "half-space")
            raise LabqcError(f"the library {self.path} has no {what} table for {model}"
                             f"{f' with a {base} base' if layered else ''}; it holds: {have}")
        return self.file.tables[tid]

    def ranges(self, model: str, chi=0.0, base: str = "bonded") -> dict[str, tuple[float, float]]:
        """Axis ranges [lo, hi] of the table used for these arguments."""
        t = self.table(model, chi, base)
        return {a.name: (a.values[0], a.values[-1]) for a in t.spec.axes}

    def info(self) -> dict[str, Any]:
        """A JSON-able description: version, provenance and per-table models and ranges."""
        a = self.file.attrs
        keys = ("labqc_version", "created_utc", "grid_name", "grid_description", "build_backend",
                "build_workers", "build_wall_time_s", "build_compute_time_s", "build_sessions",
                "points_reused_from_checkpoint", "python_version", "numpy_version",
                "scipy_version", "numba_version", "h5py_version", "platform")
        tables = []
        for tid, t in self.file.tables.items():
            spec = t.spec
            err = {}
            for r in RESPONSES:
                e = t.error[r][np.isfinite(t.error[r])]
                err[r] = {"median": float(np.median(e)) if e.size else None,
                          "max": float(e.max()) if e.size else None}
            tables.append({
                "id": tid, "model": spec.model, "kind": spec.kind, "base": spec.base,
                "shape_key": model_info(spec.model).shape,
                "axes": {ax.name: {"min": ax.values[0], "max": ax.values[-1],
                                   "nodes": len(ax.values), "coordinate": ax.coordinate}
                         for ax in spec.axes},
                "tol": spec.tol, "solver": t.attrs.get("solver"),
                "rig": json.loads(t.attrs.get("rig_json", "{}")),
                **t.counts(), "error_estimate": err,
            })
        return {"path": self.path, "format": a.get("format"),
                "schema_version": int(a.get("schema_version", -1)),
                "models": list(self.models),
                "settings": json.loads(a.get("settings_json", "{}")),
                **{k: a.get(k) for k in keys}, "tables": tables}

    # -- interpolation -----------------------------------------------------------------------
    def _interpolator(self, t: TableData) -> TableInterpolator:
        tid = t.spec.table_id
        if tid not in self._interp:
            self._interp[tid] = _table_interpolator(t)
        return self._interp[tid]

    def _column_lower(self, t: TableData) -> np.ndarray:
        """Per column: Pi below which there is surely no rebound (-inf: rebounds somewhere
        below every node, +inf: no rebound at any node)."""
        tid = t.spec.table_id
        if tid not in self._col_lower:
            st = t.status.reshape(-1, t.spec.shape[-1])
            lower = t.rebound_limit_lower.reshape(-1).copy()
            none = np.all(st == 1, axis=1)
            lower = np.where(np.isnan(lower), -np.inf, lower)
            lower[none] = np.inf
            self._col_lower[tid] = lower.reshape(t.spec.shape[:-1])
        return self._col_lower[tid]

    def _queries(self, t: TableData, model, shape, Pi_tau_theta, chi, nu, fixed=None):
        """Broadcast, validate and convert the query arguments of table ``t``."""
        spec = t.spec
        if Pi_tau_theta is None:
            raise LabqcError("Pi_tau_theta is required")
        args = {"Pi_tau_theta": Pi_tau_theta}
        info = model_info(model)
        key = info.shape
        if key is not None:
            if shape is None:
                raise LabqcError(f"model {model} needs shape= (its parameter {key})")
            args["shape"] = shape
        fixed = dict(fixed or {})
        unknown = sorted(set(fixed) - set(info.fixed))
        if unknown:
            raise LabqcError(f"model {model} has no fixed parameter {', '.join(unknown)}; "
                             f"fixed parameters: {', '.join(info.fixed) or 'none'}")
        for f in info.fixed:
            if f not in fixed:
                raise LabqcError(f"model {model} needs fixed={{{f!r}: ...}} (its fixed "
                                 f"parameter {f} {info.param(f).range_text()})")
            args[f] = fixed[f]
        if spec.kind != "halfspace":
            args["chi"] = chi
            args["nu"] = nu
        names = list(args)
        try:
            arrs = np.broadcast_arrays(*[np.asarray(args[n], dtype=float) for n in names])
        except ValueError:
            raise LabqcError("the query arguments cannot be broadcast to a common shape") from None
        except TypeError:
            raise LabqcError("query arguments must be numbers or arrays of numbers") from None
        out_shape = arrs[0].shape
        vals = {n: a.ravel() for n, a in zip(names, arrs, strict=True)}
        if spec.kind == "halfspace":
            nu_arr = np.asarray(nu if nu is not None else 0.0, dtype=float)
            if np.any(~np.isfinite(nu_arr) | (nu_arr < 0) | (nu_arr >= 0.5)):
                raise LabqcError("nu must lie in [0, 0.5)")
        coords = {}
        for ax in spec.axes:
            v = vals[ax.name]
            label = key if ax.name == "shape" else ax.name
            if not np.all(np.isfinite(v)):
                raise LabqcError(f"{label} must be finite numbers")
            lo, hi = ax.values[0], ax.values[-1]
            slack = _REL_SLACK * max(abs(lo), abs(hi), 1.0)
            bad = (v < lo - slack) | (v > hi + slack)
            if np.any(bad):
                w = v[bad][0]
                raise LabqcError(
                    f"{label} = {w:.6g} is outside the library range [{lo:.6g}, {hi:.6g}] of "
                    f"the {spec.kind} table of {model}")
            v = np.clip(v, lo, hi)
            coords[ax.name] = to_coord(v, ax.coordinate)
        return out_shape, vals, coords

    def lookup(self, model: str, shape=None, Pi_tau_theta=None, chi=0.0, nu=0.0,
               base: str = "bonded", fixed=None) -> dict[str, Any]:
        """Responses at (shape, Pi_tau_theta[, chi, nu]) by interpolation (vectorised).

        Parameters
        ----------
        model : str
            A model with master curves (MX, SLS, PL, SRKV, LOG, ...: the registry's).
        shape : float or array, optional
            The model's shape parameter: alpha (SLS), beta (PL), gamma (SRKV), lam (LOG);
            ignored for MX.
        Pi_tau_theta : float or array
            tau/theta.
        chi : float or array
            sqrt(R*u_el)/H; 0 (default) uses the half-space table.
        nu : float or array
            Poisson ratio (matters for chi > 0 only).
        base : {"bonded", "frictionless"}
            Base condition of a finite specimen.
        fixed : dict, optional
            Values (floats or arrays) of the model's fixed parameters, which are extra table
            axes (e.g. ``{"q": 0.5}`` for FZ); required exactly for models that have them.

        Returns
        -------
        dict
            ``Pi_u``, ``Pi_rest``, ``Pi_a``, ``t_u_theta``, ``t_a_theta``, ``t_contact_theta``
            and the derived ``Pi_theta_tu``, ``Pi_tau_tu``, ``Pi_tau_ta`` (arrays of the
            broadcast shape, floats for scalar input; NaN where there is no value);
            ``error``: the estimated absolute error of each of the six responses
            (interpolation estimate plus the solver tolerance); ``status`` (see module
            docstring) and ``rebound_limit`` (Pi_tau_theta of the no-rebound limit at the
            nearest tabulated column, NaN if none).

        Raises
        ------
        LabqcError
            Unknown model, missing shape, a table that the library lacks, or a query
            outside the tabulated ranges (the message names the range).
        """
        model = check_model(model)
        t = self.table(model, chi, base)
        out_shape, vals, coords = self._queries(t, model, shape, Pi_tau_theta, chi, nu, fixed)
        spec = t.spec
        smooth = [ax.name for ax in spec.axes[:-1]]
        ti = self._interpolator(t)
        res = ti([coords[n] for n in smooth], coords["Pi_tau_theta"])
        # cell of every query, per axis
        cells = []
        for ax in spec.axes:
            c = ax.coords
            if c.size < 2:
                cells.append(np.zeros(coords[ax.name].size, dtype=int))
            else:
                j = np.searchsorted(c, coords[ax.name], side="right") - 1
                cells.append(np.clip(j, 0, c.size - 2))
        cell_idx = tuple(cells)
        out: dict[str, Any] = {}
        err: dict[str, Any] = {}
        for name in RESPONSES:
            v = res[name]
            e = t.error[name][cell_idx] + spec.tol * np.abs(v)
            out[name] = v
            err[name] = np.where(np.isfinite(v), e, np.nan)
        x = vals["Pi_tau_theta"]
        with np.errstate(divide="ignore", invalid="ignore"):
            out["Pi_theta_tu"] = 1.0 / out["t_u_theta"]
            out["Pi_tau_tu"] = x / out["t_u_theta"]
            out["Pi_tau_ta"] = x / out["t_a_theta"]
        status, limit = self._status(t, cell_idx, x, np.isfinite(out["Pi_u"]))
        shaped = {k: _shape(v, out_shape) for k, v in out.items()}
        shaped["error"] = {k: _shape(v, out_shape) for k, v in err.items()}
        shaped["status"] = _shape(status, out_shape)
        shaped["rebound_limit"] = _shape(limit, out_shape)
        return shaped

    def _status(self, t: TableData, cell_idx, x, finite):
        n = x.size
        status = np.full(n, STATUS[0], dtype="<U21")
        limit = np.full(n, np.nan)
        bad = np.nonzero(~finite)[0]
        if bad.size == 0:
            return status, limit
        st = t.status
        nd = st.ndim
        corners = np.array(list(np.ndindex(*(2,) * nd)))           # (2**nd, nd)
        base = np.stack([c[bad] for c in cell_idx], axis=1)         # (m, nd)
        idx = np.minimum(base[:, None, :] + corners[None], np.array(st.shape) - 1)
        flat = np.ravel_multi_index(tuple(idx[..., a] for a in range(nd)), st.shape)
        failed = np.any(st.reshape(-1)[flat] == 2, axis=1)
        if nd > 1:
            cflat = np.ravel_multi_index(tuple(idx[..., a] for a in range(nd - 1)), st.shape[:-1])
        else:
            cflat = np.zeros(idx.shape[:2], dtype=int)
        lowers = self._column_lower(t).reshape(-1)[cflat].min(axis=1)
        lims = t.rebound_limit.reshape(-1)[cflat]
        with np.errstate(all="ignore"):
            has = np.any(np.isfinite(lims), axis=1)
            limit[bad[has]] = np.nanmin(lims[has], axis=1)
        status[bad] = np.where(failed, STATUS[3],
                               np.where(x[bad] < lowers, STATUS[1], STATUS[2]))
        return status, limit

    # -- inverse look-ups -------------------------------------------------------------------
    def inverse(self, model: str, response: str, value: float, shape=None, chi=0.0, nu=0.0,
                base: str = "bonded", subdivisions: int = 8, fixed=None) -> np.ndarray:
        """Every Pi_tau_theta in the table's range where ``response`` equals ``value``.

        The interpolated curve at fixed (shape, chi, nu) is sampled ``subdivisions`` times
        per grid cell; each sign change of response - value is refined by Brent's method
        to 1e-12 in log10 Pi_tau_theta. Returns the sorted roots (possibly none); e.g. the
        two Pi_tau_theta candidates of a LOG material for a measured Pi_rest.
        """
        from scipy.optimize import brentq

        model = check_model(model)
        names = RESPONSES + DERIVED
        if response not in names:
            raise LabqcError(f"unknown response {response!r}; allowed: {', '.join(names)}")
        value = float(value)
        if not math.isfinite(value):
            raise LabqcError("value must be a finite number")
        for n_, v_ in (("shape", shape), ("chi", chi), ("nu", nu)):
            if v_ is not None and np.ndim(v_) != 0:
                raise LabqcError(f"inverse takes a scalar {n_}")
        t = self.table(model, chi, base)
        xc = t.spec.axes[-1].coords
        k = max(int(subdivisions), 1)
        xs = np.concatenate([np.linspace(xc[i], xc[i + 1], k, endpoint=False)
                             for i in range(xc.size - 1)] + [xc[-1:]])

        def f(xlog):
            r = self.lookup(model, shape=shape, Pi_tau_theta=10.0 ** np.asarray(xlog), chi=chi,
                            nu=nu, base=base, fixed=fixed)
            return np.asarray(r[response], dtype=float) - value

        g = f(xs)
        roots = []
        for i in range(xs.size - 1):
            a, b = g[i], g[i + 1]
            if not (np.isfinite(a) and np.isfinite(b)):
                continue
            if a == 0.0:
                roots.append(xs[i])
            elif a * b < 0:
                roots.append(brentq(lambda z: float(f(np.array([z]))[0]), xs[i], xs[i + 1],
                                    xtol=1e-12))
        if g.size and g[-1] == 0.0:
            roots.append(xs[-1])
        return 10.0 ** np.unique(np.round(np.array(roots, dtype=float), 12))

    def solve(self, model: str, targets: dict[str, float], chi=0.0, nu=0.0,
              base: str = "bonded", subdivisions: int = 4, fixed=None
              ) -> list[dict[str, float]]:
        """Every (shape, Pi_tau_theta) where two responses take the given values.

        E.g. ``solve("SRKV", {"Pi_u": 0.39, "Pi_rest": 0.45})`` (thesis Fig. 4.16a). The two
        residuals are sampled on the grid refined ``subdivisions`` times per cell; each cell
        where both change sign is refined by Newton's method (scipy ``root``) on the
        interpolant. Returns a list of dicts with ``shape``, ``Pi_tau_theta`` and the
        responses there, sorted by shape.
        """
        from scipy.optimize import root

        model = check_model(model)
        if model_info(model).shape is None:
            raise LabqcError(f"{model} has no shape parameter: use inverse() with one response")
        if len(targets) != 2:
            raise LabqcError("solve needs exactly two target responses, e.g. "
                             "{'Pi_u': 0.39, 'Pi_rest': 0.45}")
        names = RESPONSES + DERIVED
        (r1, v1), (r2, v2) = targets.items()
        for r in (r1, r2):
            if r not in names:
                raise LabqcError(f"unknown response {r!r}; allowed: {', '.join(names)}")
        v1, v2 = float(v1), float(v2)
        t = self.table(model, chi, base)
        sa, xa = t.spec.axes[0], t.spec.axes[-1]
        k = max(int(subdivisions), 1)

        def refine(c):
            return np.concatenate([np.linspace(c[i], c[i + 1], k, endpoint=False)
                                   for i in range(c.size - 1)] + [c[-1:]])

        cs, xs = refine(sa.coords), refine(xa.coords)
        C, X = np.meshgrid(cs, xs, indexing="ij")

        def resid(cc, xx):
            r = self.lookup(model, shape=from_coord(cc, sa.coordinate),
                            Pi_tau_theta=10.0 ** xx, chi=chi, nu=nu, base=base, fixed=fixed)
            s1 = max(abs(v1), 1e-3)
            s2 = max(abs(v2), 1e-3)
            return (np.asarray(r[r1]) - v1) / s1, (np.asarray(r[r2]) - v2) / s2

        g1, g2 = resid(C, X)
        found: list[tuple[float, float]] = []
        hc = (cs[-1] - cs[0]) / (cs.size - 1)
        hx = (xs[-1] - xs[0]) / (xs.size - 1)
        for i in range(cs.size - 1):
            for j in range(xs.size - 1):
                b1 = g1[i:i + 2, j:j + 2]
                b2 = g2[i:i + 2, j:j + 2]
                if not (np.all(np.isfinite(b1)) and np.all(np.isfinite(b2))):
                    continue
                if not (b1.min() <= 0 <= b1.max() and b2.min() <= 0 <= b2.max()):
                    continue
                z0 = np.array([0.5 * (cs[i] + cs[i + 1]), 0.5 * (xs[j] + xs[j + 1])])

                def F(z):
                    cc = np.clip(z[0], cs[0], cs[-1])
                    xx = np.clip(z[1], xs[0], xs[-1])
                    a, b = resid(np.array([cc]), np.array([xx]))
                    return [float(a[0]), float(b[0])]

                sol = root(F, z0, method="hybr", options={"xtol": 1e-12})
                z = sol.x
                if not (cs[0] <= z[0] <= cs[-1] and xs[0] <= z[1] <= xs[-1]):
                    continue
                if max(abs(v) for v in F(z)) > 1e-8:
                    continue
                if any(abs(z[0] - a) < 0.5 * hc and abs(z[1] - b) < 0.5 * hx for a, b in found):
                    continue
                found.append((float(z[0]), float(z[1])))
        out = []
        for c, x in sorted(found):
            s = float(from_coord(c, sa.coordinate))
            r = self.lookup(model, shape=s, Pi_tau_theta=10.0**x, chi=chi, nu=nu, base=base,
                            fixed=fixed)
            out.append({"shape": s, "Pi_tau_theta": float(10.0**x),
                        **{n: float(r[n]) for n in names}})
        return out


def _shape(v, shape):
    a = np.asarray(v)
    if shape == ():
        item = a.reshape(()).item()
        return item
    return a.reshape(shape)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, mtime: float) -> MasterCurveLibrary:
    return MasterCurveLibrary(read_library(path))


def load_library(path=None) -> MasterCurveLibrary:
    """Open a master-curve library file (default: the one bundled with labqc).

    Raises
    ------
    LabqcError
        The file is missing (for the bundled one: how to build it), unreadable, or of
        another format or schema version.
    """
    p = Path(path) if path is not None else bundled_path()
    if not p.is_file():
        if path is None:
            raise LabqcError(f"the bundled master-curve library {p} is missing; build it with "
                             "`labqc library build`")
        raise LabqcError(f"library file not found: {p}")
    return _load_cached(str(p.resolve()), p.stat().st_mtime)
