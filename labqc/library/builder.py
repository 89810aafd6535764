"""Build a master-curve library: sweep the grid with the labqc solvers, checkpoint, write HDF5.

Every grid node is one impact simulation with a fixed rig (R, M, V) and reference modulus,
the characteristic time set to tau = Pi_tau_theta * theta (:func:`groups.material_for`):

* half-space tables use :func:`labqc.solvers.simulate` (MDR, exact for the paraboloid);
* finite-specimen tables use ``labqc.solvers.layer.simulate_layer`` (condensed FE model; an
  other solver with the same signature can be injected) with a rig of fixed R, H and the
  modulus chosen so that chi = sqrt(R*u_el)/H takes the node value; chi = 0 is the
  half-space.

Execution (:class:`labqc.runner.TaskRunner`): in-process (``workers=1``), local processes
(default; they exit if the build process dies) or a Dask distributed cluster
(``scheduler="tcp://..."``; Dask is imported only then). Results
stream into an append-only JSON-lines checkpoint, so an interrupted build resumes without
recomputing finished points; the HDF5 file is written at the end, atomically.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, NoReboundError
from labqc.io.atomic import atomic_write_text
from labqc.library.grid import GridSpec, TableSpec, default_grid
from labqc.library.groups import RESPONSES, material_for, modulus_for_u_el
from labqc.library.interp import subgrid_error
from labqc.library.store import DIAGNOSTICS, TableData, write_library
from labqc.materials.registry import model_info
from labqc.rig import reference_rig
from labqc.runner import TaskRunner
from labqc.solvers import Impactor, Specimen, simulate

__all__ = [
    "BuildSettings",
    "BuildReport",
    "build_library",
    "evaluate_point",
    "bundled_path",
    "CHECKPOINT_SUFFIX",
]

CHECKPOINT_SUFFIX = ".checkpoint.jsonl"
_CHECKPOINT_FORMAT = "labqc-library-checkpoint"


def bundled_path() -> Path:
    """Path of the library file shipped inside the package."""
    return Path(__file__).resolve().parent / "data" / "master_curves_v1.h5"


@dataclass(frozen=True)
class BuildSettings:
    """Rig and solver settings of a build (recorded in the file).

    Attributes
    ----------
    R, M, V : float
        Half-space rig: impactor radius [m], mass [kg], velocity [m/s] (any values give the
        same master curves; the default is the reference rig).
    E_ref : float
        Reference modulus of the half-space tables [Pa].
    layer_R, layer_H : float
        Finite-specimen rig: impactor radius [m] and specimen thickness [m]; the modulus is
        chosen per chi node. R >> H keeps the penetration far from the base
        (u/H = chi²·H/R·Pi_u) for the paraboloid, whose layer response depends on chi only.
    method : str
        Hereditary-integral method of the half-space solver ("prony" or "convolution").
    rebound_limit_rtol : float
        Relative accuracy in Pi_tau_theta of the located no-rebound limits (bisection).
    batch_size : int
        Points per task sent to a worker.
    """

    R: float = field(default_factory=lambda: reference_rig().impactor.R)
    M: float = field(default_factory=lambda: reference_rig().impactor.M)
    V: float = field(default_factory=lambda: reference_rig().impactor.V)
    E_ref: float = 165e3
    layer_R: float = 1.0
    layer_H: float = 0.05
    method: str = "prony"
    rebound_limit_rtol: float = 3e-3
    batch_size: int = 32

    def __post_init__(self):
        for name in ("R", "M", "V", "E_ref", "layer_R", "layer_H", "rebound_limit_rtol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise LabqcError(f"build setting {name} must be a finite number > 0, got {v!r}")
        if self.method not in ("prony", "convolution"):
            raise LabqcError(f"method must be prony or convolution, got {self.method!r}")
        if int(self.batch_size) < 1:
            raise LabqcError("batch_size must be >= 1")

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class BuildReport:
    """Outcome of :func:`build_library`."""

    path: str
    n_points: int
    n_computed: int
    n_reused: int
    n_no_rebound: int
    n_failed: int
    n_limit_simulations: int
    wall_time_s: float
    compute_time_s: float
    backend: str
    workers: int
    size_bytes: int


# ---------------------------------------------------------------------------------------------
# one point
# ---------------------------------------------------------------------------------------------
def _is_no_rebound(exc: Exception) -> bool:
    # "the impactor is not ejected" is a physical outcome the solvers raise as NoReboundError
    return isinstance(exc, NoReboundError)


def evaluate_point(model: str, kind: str, shape, chi: float, nu: float, Pi_tau_theta: float,
                   tol: float, settings: BuildSettings, layer_solver: Callable | None = None,
                   fixed=None) -> tuple[int, list[float], list[float], str]:
    """Simulate one grid node.

    ``shape`` is the model's shape value (None without one) or, for a table with axes of
    fixed parameters, a dict ``{"shape": value, name: value, ...}`` of all of them
    (:func:`_point_args`); ``fixed`` gives the fixed parameters' values otherwise
    (e.g. ``{"q": 0.5}``). The material is built by :func:`groups.material_for` from the
    model's registry declaration.

    Returns
    -------
    status : int
        0 ok, 1 no rebound, 2 solver failure.
    values : list of float
        The :data:`~labqc.library.groups.RESPONSES` (NaN unless ok).
    diagnostics : list of float
        :data:`~labqc.library.store.DIAGNOSTICS` of the solver (NaN when not reported).
    message : str
        The solver's message for a non-ok point.
    """
    t0 = time.perf_counter()
    nan6 = [math.nan] * len(RESPONSES)
    if isinstance(shape, dict):  # a node of a table with fixed-parameter axes
        fixed = {**(fixed or {}), **{k: v for k, v in shape.items() if k != "shape"}}
        shape = shape.get("shape")
    layered = kind != "halfspace" and chi != 0.0
    solver = None
    if layered:  # resolved outside the try: a missing solver must stop the build
        solver = layer_solver if layer_solver is not None else _default_layer_solver()
    try:
        if not layered:
            s = settings
            mat = material_for(model, shape, Pi_tau_theta, R=s.R, M=s.M, V=s.V, E_ref=s.E_ref,
                               nu=nu, fixed=fixed)
            res = simulate(mat, Impactor(R=s.R, M=s.M, V=s.V), Specimen(), tol=tol,
                           method=s.method)
        else:
            s = settings
            u_el = (chi * s.layer_H) ** 2 / s.layer_R
            E = modulus_for_u_el(u_el, s.layer_R, s.M, s.V) * (1.0 - nu * nu)
            mat = material_for(model, shape, Pi_tau_theta, R=s.layer_R, M=s.M, V=s.V,
                               E_ref=E, nu=nu, fixed=fixed)
            res = solver(mat, Impactor(R=s.layer_R, M=s.M, V=s.V),
                         Specimen(thickness=s.layer_H, base=kind.split("-", 1)[1]), tol=tol)
    except (ValueError, ArithmeticError) as exc:  # LabqcError/SimulationError included;
        # anything else is a programming error and stops the build
        diag = [time.perf_counter() - t0] + [math.nan] * (len(DIAGNOSTICS) - 1)
        return (1 if _is_no_rebound(exc) else 2), nan6, diag, f"{type(exc).__name__}: {exc}"
    values = [float(res.pi[k]) for k in RESPONSES]
    if not all(math.isfinite(v) and v >= 0 for v in values):
        diag = [time.perf_counter() - t0] + [math.nan] * (len(DIAGNOSTICS) - 1)
        return 2, nan6, diag, f"non-finite or negative response {values}"
    st = res.settings
    diag = [float(st.get(k, math.nan)) if isinstance(st.get(k), (int, float)) else math.nan
            for k in DIAGNOSTICS]
    diag[0] = time.perf_counter() - t0
    return 0, values, diag, ""


def _default_layer_solver():
    try:
        from labqc.solvers.layer import simulate_layer
    except ImportError as exc:
        raise LabqcError("finite-specimen tables need labqc.solvers.layer.simulate_layer, "
                         f"which cannot be imported ({exc}); build the half-space tables "
                         "only (--kinds halfspace)") from None
    return simulate_layer


def _point_args(spec: TableSpec, flat: int):
    """(shape, chi, nu, Pi_tau_theta) of a node of a table; shape is a dict with the fixed
    parameters' values too for a table with their axes (see :func:`evaluate_point`)."""
    idx = np.unravel_index(flat, spec.shape)
    vals = {a.name: a.values[i] for a, i in zip(spec.axes, idx, strict=True)}
    fixed = {f: vals[f] for f in model_info(spec.model).fixed}
    shape = {"shape": vals.get("shape"), **fixed} if fixed else vals.get("shape")
    return shape, vals.get("chi", 0.0), vals.get("nu", 0.0), vals["Pi_tau_theta"]


def _batches(spec: TableSpec, batch_size: int) -> list[range]:
    """Flat-index chunks: each column (all Pi_tau_theta of one shape/chi/nu) split into
    ceil(n_x/batch_size) near-equal parts, columns in table order (nu varies fastest, so
    concurrent workers rarely need the same FE geometry at the same time)."""
    nx = spec.shape[-1]
    n_parts = max(1, math.ceil(nx / batch_size))
    edges = np.linspace(0, nx, n_parts + 1).round().astype(int)
    out = []
    for col in range(spec.size // nx):
        base = col * nx
        out.extend(range(base + edges[k], base + edges[k + 1]) for k in range(n_parts))
    return out


def _evaluate_batch(tid: str, model: str, kind: str, tol: float, nodes, settings: BuildSettings,
                    layer_solver=None):
    """Worker task: evaluate ``nodes`` = [(flat index, shape, chi, nu, Pi), ...] of a table."""
    out = []
    for flat, shape, chi, nu, pi in nodes:
        status, values, diag, msg = evaluate_point(model, kind, shape, chi, nu, pi, tol,
                                                   settings, layer_solver)
        out.append({"kind": "point", "table": tid, "index": int(flat), "status": status,
                    "values": values, "diag": diag, "message": msg})
    return out


def _bisect_limit(tid: str, model: str, kind: str, tol: float, column: int, shape, chi, nu,
                  lo: float, hi: float, settings: BuildSettings, layer_solver=None):
    """Worker task: bisect the no-rebound limit of one column between lo (none) and hi."""
    n = 0
    while hi / lo > 1.0 + settings.rebound_limit_rtol:
        mid = math.sqrt(lo * hi)
        status, _, _, _ = evaluate_point(model, kind, shape, chi, nu, mid, tol, settings,
                                         layer_solver)
        n += 1
        if status == 0:
            hi = mid
        elif status == 1:
            lo = mid
        else:
            break
    return [{"kind": "limit", "table": tid, "column": int(column), "lo": lo, "hi": hi,
             "n_sims": n}]


# ---------------------------------------------------------------------------------------------
# checkpoint
# ---------------------------------------------------------------------------------------------
class _Checkpoint:
    """Append-only JSON-lines log of finished points (robust to a kill at any moment)."""

    def __init__(self, path: Path, fingerprint: str, fresh: bool):
        self.path = path
        self.points: dict[tuple[str, int], dict] = {}
        self.limits: dict[tuple[str, int], dict] = {}
        self.sessions: list[dict] = []
        good: list[str] = []
        if path.exists() and not fresh:
            with open(path, encoding="utf-8") as fh:
                lines = fh.read().split("\n")
            for k, line in enumerate(lines):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    if k >= len(lines) - 2:  # a line cut by an interruption: drop it
                        continue
                    raise LabqcError(f"checkpoint {path} is corrupt at line {k + 1}; delete "
                                     "it or build with --fresh") from None
                if not good:
                    if rec.get("kind") != "header" or rec.get("format") != _CHECKPOINT_FORMAT:
                        raise LabqcError(f"{path} is not a labqc library checkpoint")
                    if rec.get("fingerprint") != fingerprint:
                        raise LabqcError(
                            f"checkpoint {path} belongs to another grid or other build "
                            "settings; delete it or build with --fresh")
                elif rec["kind"] == "point":
                    self.points[(rec["table"], rec["index"])] = rec
                elif rec["kind"] == "limit":
                    self.limits[(rec["table"], rec["column"])] = rec
                elif rec["kind"] == "session":
                    self.sessions.append(rec)
                good.append(line)
        if not good:
            good = [json.dumps({"kind": "header", "format": _CHECKPOINT_FORMAT, "version": 1,
                                "fingerprint": fingerprint,
                                "created_utc": datetime.now(UTC).isoformat(),
                                "labqc": __version__})]
        # rewrite without a possibly truncated last line, then append
        atomic_write_text(path, "\n".join(good) + "\n")
        self._fh = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self._last_sync = time.monotonic()

    def add(self, records: list[dict]) -> None:
        for rec in records:
            if rec["kind"] == "point":
                self.points[(rec["table"], rec["index"])] = rec
            elif rec["kind"] == "limit":
                self.limits[(rec["table"], rec["column"])] = rec
            else:
                self.sessions.append(rec)
            self._fh.write(json.dumps(rec) + "\n")
        self._fh.flush()
        if time.monotonic() - self._last_sync > 2.0:
            os.fsync(self._fh.fileno())
            self._last_sync = time.monotonic()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()


# ---------------------------------------------------------------------------------------------
# progress bar (plain text on stderr)
# ---------------------------------------------------------------------------------------------
class _Progress:
    def __init__(self, total: int, enabled: bool, stream=None, label: str = "points"):
        self.total = max(int(total), 1)
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self.last = 0.0
        self.last_pct = -1
        self.done = 0
        self.base = 0

    def start(self, already: int) -> None:
        self.base = already
        self.done = already
        self._draw(force=True)

    def update(self, n: int = 1) -> None:
        self.done += n
        self._draw()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        frac = min(self.done / self.total, 1.0)
        pct = int(frac * 100)
        if self.tty:
            if not force and now - self.last < 0.5 and self.done < self.total:
                return
        elif not force and pct // 10 == self.last_pct // 10 and self.done < self.total:
            return
        self.last, self.last_pct = now, pct
        el = now - self.t0
        new = self.done - self.base
        rate = new / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(frac * 30) + "." * (30 - int(frac * 30))
        eta_s = "--" if not math.isfinite(eta) else _fmt_time(eta)
        msg = (f"[{bar}] {self.done}/{self.total} {self.label} ({frac * 100:5.1f} %) "
               f"{rate:6.1f}/s  elapsed {_fmt_time(el)}  ETA {eta_s}")
        if self.tty:
            self.stream.write("\r" + msg)
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.enabled:
            self._draw(force=True)
            if self.tty:
                self.stream.write("\n")
            self.stream.flush()


def _fmt_time(s: float) -> str:
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}h{m:02d}m{sec:02d}s" if h else f"{m}m{sec:02d}s"


# ---------------------------------------------------------------------------------------------
# assembling tables
# ---------------------------------------------------------------------------------------------
def _columns_needing_limit(spec: TableSpec, status: np.ndarray):
    """Columns whose status goes from no rebound to ok along Pi_tau_theta: (col, k_lo, k_hi)."""
    flat = status.reshape(-1, spec.shape[-1])
    out = []
    for col in range(flat.shape[0]):
        row = flat[col]
        ks = [k for k in range(row.size - 1) if row[k] == 1 and row[k + 1] == 0]
        if ks:
            out.append((col, ks[-1], ks[-1] + 1))
    return out


def _assemble(spec: TableSpec, ck: _Checkpoint, settings: BuildSettings) -> TableData:
    tid = spec.table_id
    shape = spec.shape
    n = spec.size
    resp = np.full((n, len(RESPONSES)), np.nan)
    diag = np.full((n, len(DIAGNOSTICS)), np.nan)
    status = np.zeros(n, dtype=np.int8)
    messages: dict[int, str] = {}
    for i in range(n):
        rec = ck.points[(tid, i)]
        status[i] = rec["status"]
        resp[i] = rec["values"]
        diag[i] = rec["diag"]
        if rec["message"]:
            messages[i] = rec["message"]
    responses = {k: resp[:, r].reshape(shape) for r, k in enumerate(RESPONSES)}
    diagnostics = {k: diag[:, r].reshape(shape) for r, k in enumerate(DIAGNOSTICS)}
    status = status.reshape(shape)
    col_shape = shape[:-1]
    lim = np.full(int(np.prod(col_shape)) if col_shape else 1, np.nan)
    lim_lo = np.full(lim.shape, np.nan)
    for (t, col), rec in ck.limits.items():
        if t == tid:
            lim[col], lim_lo[col] = rec["hi"], rec["lo"]
    coords = [a.coords for a in spec.axes[:-1]]
    err = subgrid_error(coords, spec.axes[-1].coords, responses)
    solver = "mdr" if spec.kind == "halfspace" else "fe (chi > 0), mdr (chi = 0)"
    if spec.kind == "halfspace":
        rig = {"R": settings.R, "M": settings.M, "V": settings.V, "E_ref": settings.E_ref,
               "thickness": "inf"}
    else:
        rig = {"R": settings.layer_R, "M": settings.M, "V": settings.V,
               "H": settings.layer_H, "E_ref": "chosen per chi node: u_el = (chi*H)**2/R"}
    attrs = {"solver": solver, "method": settings.method, "rig_json": json.dumps(rig),
             "compute_time_s": float(np.nansum(diag[:, 0]))}
    return TableData(spec=spec, responses=responses, status=status, diagnostics=diagnostics,
                     messages=messages, rebound_limit=lim.reshape(col_shape),
                     rebound_limit_lower=lim_lo.reshape(col_shape), error=err, attrs=attrs)


def _versions() -> dict[str, str]:
    import h5py
    import numba
    import scipy

    return {"python_version": sys.version.split()[0], "numpy_version": np.__version__,
            "scipy_version": scipy.__version__, "numba_version": numba.__version__,
            "h5py_version": h5py.__version__,
            "platform": f"{platform.system()} {platform.machine()}, {os.cpu_count()} cpus"}


# ---------------------------------------------------------------------------------------------
# the build
# ---------------------------------------------------------------------------------------------
def build_library(grid: GridSpec | None = None, out=None, *, workers: int | None = None,
                  scheduler: str | None = None, checkpoint=None, fresh: bool = False,
                  progress: bool = True, settings: BuildSettings | None = None,
                  layer_solver: Callable | None = None, keep_checkpoint: bool = False,
                  stop_after: int | None = None, stream=None) -> BuildReport:
    """Compute every node of ``grid`` and write the library file ``out``.

    Parameters
    ----------
    grid : GridSpec, optional
        Default: :func:`~labqc.library.grid.default_grid` (the bundled library).
    out : path, optional
        Output HDF5 file; default: the bundled file inside the package.
    workers : int, optional
        Local worker processes (default: all CPUs); 1 runs in this process. Ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (e.g. ``tcp://10.0.0.5:8786``).
    checkpoint : path, optional
        JSON-lines checkpoint; default ``out`` + ``.checkpoint.jsonl``. Finished points found
        there are not recomputed; it is deleted after success unless ``keep_checkpoint``.
    fresh : bool
        Ignore (overwrite) an existing checkpoint.
    progress : bool
        Draw a plain-text progress bar on stderr (or ``stream``).
    settings : BuildSettings, optional
        Rig and solver settings.
    layer_solver : callable, optional
        Finite-specimen solver ``f(material, impactor, specimen, tol) -> ImpactResult``
        (default ``labqc.solvers.layer.simulate_layer``); must be picklable for processes.
    stop_after : int, optional
        Stop with KeyboardInterrupt after this many new points (simulates an interruption;
        used by the tests).

    Returns
    -------
    BuildReport
    """
    t_start = time.perf_counter()
    grid = grid if grid is not None else default_grid()
    settings = settings if settings is not None else BuildSettings()
    out = Path(out) if out is not None else bundled_path()
    ck_path = Path(checkpoint) if checkpoint is not None else Path(str(out) + CHECKPOINT_SUFFIX)
    if scheduler is not None:
        backend, n_workers = "dask", 0
    else:
        n_workers = int(workers) if workers is not None else (os.cpu_count() or 1)
        if n_workers < 1:
            raise LabqcError(f"workers must be >= 1, got {workers!r}")
        backend = "serial" if n_workers == 1 else "local"
    if layer_solver is None and any(t.kind != "halfspace" for t in grid.tables):
        _default_layer_solver()  # fail now, with a clear message, if it is missing
    fingerprint = _fingerprint(grid, settings)
    ck = _Checkpoint(ck_path, fingerprint, fresh)
    n_total = grid.size
    n_before = sum(1 for t in grid.tables for i in range(t.size) if (t.table_id, i) in ck.points)
    bar = _Progress(n_total, progress, stream)
    bar.start(n_before)
    n_new = 0
    n_limit_sims = 0

    def on_result(records):
        nonlocal n_new, n_limit_sims
        ck.add(records)
        for rec in records:
            if rec["kind"] == "point":
                n_new += 1
                bar.update()
            elif rec["kind"] == "limit":
                n_limit_sims += rec["n_sims"]
        if stop_after is not None and n_new >= stop_after:
            raise KeyboardInterrupt(f"stopped after {n_new} points (stop_after)")

    interrupted = False
    streamed = {"on_result": lambda _i, records: on_result(records)}
    try:
        with TaskRunner(n_workers if scheduler is None else None, scheduler) as runner:
            # 1. grid nodes, in batches along Pi_tau_theta (consecutive nodes share FE
            # geometry)
            calls = []
            for spec in grid.tables:
                for chunk in _batches(spec, int(settings.batch_size)):
                    todo = [i for i in chunk if (spec.table_id, i) not in ck.points]
                    if todo:
                        nodes = [(i, *_point_args(spec, i)) for i in todo]
                        calls.append((spec.table_id, spec.model, spec.kind, spec.tol, nodes,
                                      settings, layer_solver))
            runner.map(_evaluate_batch, calls, **streamed)
            # 2. no-rebound limits, by bisection between the bracketing nodes
            calls = []
            for spec in grid.tables:
                status = np.array([ck.points[(spec.table_id, i)]["status"]
                                   for i in range(spec.size)]).reshape(spec.shape)
                x = spec.axes[-1].values
                for col, k0, k1 in _columns_needing_limit(spec, status):
                    if (spec.table_id, col) in ck.limits:
                        continue
                    shape, chi, nu, _ = _point_args(spec, col * spec.shape[-1])
                    calls.append((spec.table_id, spec.model, spec.kind, spec.tol, col, shape,
                                  chi, nu, x[k0], x[k1], settings, layer_solver))
            runner.map(_bisect_limit, calls, **streamed)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        wall = time.perf_counter() - t_start
        bar.finish()
        if interrupted or n_new:
            try:
                ck.add([{"kind": "session", "ended_utc": datetime.now(UTC).isoformat(),
                         "wall_time_s": wall, "new_points": n_new, "backend": backend,
                         "workers": n_workers, "interrupted": interrupted}])
            finally:
                ck.close()
        else:
            ck.close()

    t_asm = time.perf_counter()
    tables = {spec.table_id: _assemble(spec, ck, settings) for spec in grid.tables}
    t_asm = time.perf_counter() - t_asm
    compute = float(sum(t.attrs["compute_time_s"] for t in tables.values()))
    sessions = ck.sessions
    wall_total = float(sum(s.get("wall_time_s", 0.0) for s in sessions))
    computing = [s for s in sessions if s.get("new_points")] or sessions
    backends = sorted({s["backend"] for s in computing}) or [backend]
    if backend == "dask" and "dask" in backends:
        backends = [f"dask ({scheduler})" if b == "dask" else b for b in backends]
    attrs = {
        "title": "labqc master curves of viscoelastic sphere impact",
        "labqc_version": __version__,
        "created_utc": datetime.now(UTC).isoformat(),
        "grid_name": grid.name,
        "grid_description": grid.description,
        "grid_json": json.dumps(grid.to_json()),
        "settings_json": json.dumps(settings.to_json()),
        "fingerprint": fingerprint,
        "build_backend": ", ".join(backends),
        "build_workers": max([int(s.get("workers", 0)) for s in computing] or [n_workers]),
        "build_wall_time_s": wall_total,
        "build_wall_time_last_session_s": wall,
        "build_assembly_time_s": t_asm,
        "build_sessions": len(sessions),
        "build_sessions_json": json.dumps(sessions),
        "build_compute_time_s": compute,
        "points_reused_from_checkpoint": n_before,
        "n_points": n_total,
        "n_limit_simulations": int(sum(r["n_sims"] for (t, _), r in ck.limits.items()
                                       if t in tables)),
        "conventions": ("dimensionless groups of labqc.library.groups; Hertz scales with "
                        "material.E_ref and Y = E_ref/(1-nu^2); times from contact onset"),
        **_versions(),
    }
    write_library(out, tables, attrs)
    if not keep_checkpoint:
        ck_path.unlink(missing_ok=True)
    counts = [t.counts() for t in tables.values()]
    return BuildReport(
        path=str(out), n_points=n_total, n_computed=n_new, n_reused=n_before,
        n_no_rebound=sum(c["n_no_rebound"] for c in counts),
        n_failed=sum(c["n_failed"] for c in counts), n_limit_simulations=int(n_limit_sims),
        wall_time_s=wall, compute_time_s=compute, backend=backend, workers=n_workers,
        size_bytes=out.stat().st_size)


def _fingerprint(grid: GridSpec, settings: BuildSettings) -> str:
    import hashlib

    s = json.dumps({"grid": grid.to_json(), "settings": settings.to_json()}, sort_keys=True)
    return hashlib.sha256(s.encode()).hexdigest()
