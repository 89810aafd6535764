"""Records of the auxiliary tests: indentation relaxation and creep (CSV and HDF5).

**Relaxation** (force at a held indentation depth, thesis §3.2.5): columns ``time_s``,
``force_N`` and optionally ``depth_m`` (or ``time_ms``, ``force_kN``, ``depth_mm``). Without
a depth column the held depth is given as an option.

**Creep** (strain under a constant load, thesis §3.2.3): ``time_s`` and either ``strain`` or
``displacement_m`` / ``displacement_mm`` (then the specimen height is needed); optionally
``stress_Pa`` / ``stress_kPa`` or ``force_N`` (then the loaded area is needed). A constant
stress can be given as an option instead.

CSV files may carry comment lines starting with ``#``; labqc writes
``# labqc-relaxation csv format_version 1`` (or ``labqc-creep``) and ``# meta: {json}``.
HDF5 files: root attributes ``format`` (``labqc-relaxation`` / ``labqc-creep``),
``format_version`` = 1 and ``meta`` (JSON); one dataset per column, named without its unit
(``time``, ``force``, ``depth``, ``strain``, ``displacement``, ``stress``) with a ``units``
attribute in SI (``s``, ``N``, ``m``, ``1``, ``Pa``).
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.io.csvfile import read_csv_rows

__all__ = [
    "RelaxationRecord",
    "CreepRecord",
    "read_relaxation",
    "read_creep",
    "write_relaxation",
    "write_creep",
]

FORMAT_VERSION = 1
_SCALE = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "N": 1.0, "kN": 1e3, "m": 1.0, "mm": 1e-3,
          "um": 1e-6, "Pa": 1.0, "kPa": 1e3, "MPa": 1e6}
_SI = {"time": "s", "force": "N", "depth": "m", "strain": "1", "displacement": "m",
       "stress": "Pa"}


def _as_1d(name: str, v, n: int | None = None) -> np.ndarray:
    a = np.array(v, dtype=float)
    if a.ndim != 1:
        raise LabqcError(f"{name} must be a 1-D array")
    if n is not None and a.size != n:
        raise LabqcError(f"{name} has {a.size} samples, time has {n}")
    if not np.all(np.isfinite(a)):
        i = int(np.argmax(~np.isfinite(a)))
        raise LabqcError(f"{name} must be finite numbers; sample {i} is {a[i]!r}")
    a.setflags(write=False)
    return a


def _times(t) -> np.ndarray:
    t = _as_1d("time", t)
    if t.size < 10:
        raise LabqcError(f"record too short: {t.size} samples, at least 10 are needed")
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise LabqcError(f"times must increase strictly; sample {i + 1} "
                         f"(t={float(t[i + 1]):.9g} s) does not follow t={float(t[i]):.9g} s")
    return t


@dataclass(frozen=True, eq=False)
class RelaxationRecord:
    """Force [N] against time [s] at a held indentation depth [m].

    Attributes
    ----------
    t : ndarray
        Times [s], strictly increasing.
    force : ndarray
        Indentation force [N] (positive pressing into the specimen).
    depth : ndarray or None
        Indentation depth [m] per sample; None if only a nominal held depth is known.
    meta : dict
        Provenance (source file, test conditions).
    """

    t: np.ndarray
    force: np.ndarray
    depth: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, t, force, depth=None, meta=None) -> RelaxationRecord:
        """A validated record (same-length finite arrays, strictly increasing times)."""
        t = _times(t)
        f = _as_1d("force", force, t.size)
        d = None if depth is None else _as_1d("depth", depth, t.size)
        return cls(t=t, force=f, depth=d, meta=dict(meta or {}))


@dataclass(frozen=True, eq=False)
class CreepRecord:
    """Strain [-] against time [s] under a (nominally constant) stress [Pa].

    Attributes
    ----------
    t : ndarray
        Times [s] from the start of the record.
    strain : ndarray
        Compressive strain (positive), displacement / height.
    stress : ndarray or None
        Applied stress [Pa] per sample (shows the load ramp), or None.
    stress_value : float or None
        Constant stress [Pa] when no stress column exists.
    meta : dict
    """

    t: np.ndarray
    strain: np.ndarray
    stress: np.ndarray | None = None
    stress_value: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, t, strain=None, *, displacement=None, height=None, stress=None,
                    force=None, area=None, meta=None) -> CreepRecord:
        """A validated record from strain (or displacement [m] and height [m]) and stress
        (an array or a constant, in Pa; or force [N] and area [m²])."""
        t = _times(t)
        if (strain is None) == (displacement is None):
            raise LabqcError("give either strain or displacement (with the specimen height)")
        if strain is None:
            if height is None or not float(height) > 0:
                raise LabqcError("a displacement record needs the specimen height [m] > 0")
            eps = _as_1d("displacement", displacement, t.size) / float(height)
        else:
            eps = _as_1d("strain", strain, t.size)
        s_arr = None
        s_val = None
        if force is not None:
            if area is None or not float(area) > 0:
                raise LabqcError("a force record needs the loaded area [m²] > 0")
            f = np.asarray(force, float)
            if f.ndim == 0:
                s_val = float(f) / float(area)
            else:
                s_arr = _as_1d("force", f, t.size) / float(area)
        elif stress is not None:
            s = np.asarray(stress, float)
            if s.ndim == 0:
                s_val = float(s)
            else:
                s_arr = _as_1d("stress", s, t.size)
        if s_val is not None and not (math.isfinite(s_val) and s_val > 0):
            raise LabqcError(f"the creep stress must be a number > 0 [Pa], got {s_val!r}")
        eps.setflags(write=False)
        return cls(t=t, strain=eps, stress=s_arr, stress_value=s_val, meta=dict(meta or {}))

    @property
    def sigma0(self) -> float | None:
        """The held stress [Pa]: the constant given, or the median of the last half."""
        if self.stress is not None:
            return float(np.median(self.stress[self.stress.size // 2:]))
        return self.stress_value


# ---------------------------------------------------------------------------------- CSV


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    header, lines, meta, _ = read_csv_rows(path, strict_meta=False)
    rows = []
    for k, cells in lines:
        if len(cells) != len(header):
            raise LabqcError(f"{path}:{k}: {len(cells)} cells, the header has {len(header)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise LabqcError(f"{path}:{k}: not a number in {cells}") from None
    if header is None or not rows:
        raise LabqcError(f"{path}: no header or no data rows")
    a = np.array(rows)
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        base, _, unit = name.strip().partition("_")
        base = base.lower()
        if base not in _SI:
            continue
        if base == "strain":
            if unit not in ("", "1"):
                raise LabqcError(f"{path}: strain must be dimensionless (column 'strain')")
            cols[base] = a[:, j]
            continue
        if unit not in _SCALE:
            raise LabqcError(f"{path}: column {name!r} needs a unit suffix; allowed "
                             f"{base}_{'/'.join(u for u in _SCALE if _unit_ok(base, u))}")
        if not _unit_ok(base, unit):
            raise LabqcError(f"{path}: column {name!r}: unit {unit!r} is not a unit of {base}")
        cols[base] = a[:, j] * _SCALE[unit]
    meta.setdefault("source", str(path))
    return cols, meta


def _unit_ok(base: str, unit: str) -> bool:
    kind = {"time": ("s", "ms", "us"), "force": ("N", "kN"), "depth": ("m", "mm", "um"),
            "displacement": ("m", "mm", "um"), "stress": ("Pa", "kPa", "MPa")}
    return unit in kind.get(base, ())


def _write_csv(path: Path, fmt: str, cols: dict[str, np.ndarray], meta: dict) -> Path:
    lines = [f"# {fmt} csv format_version {FORMAT_VERSION}",
             "# meta: " + json.dumps({**meta, "software_version": __version__},
                                     separators=(",", ":"), default=str)]
    names = [("strain" if k == "strain" else f"{k}_{_SI[k]}") for k in cols]
    lines.append(",".join(names))
    body = io.StringIO()
    np.savetxt(body, np.column_stack(list(cols.values())), fmt="%.17g", delimiter=",")
    try:
        path.write_text("\n".join(lines) + "\n" + body.getvalue())
    except OSError as exc:
        raise LabqcError(f"cannot write {path}: {exc.strerror}") from None
    return path


# --------------------------------------------------------------------------------- HDF5


def _read_h5(path: Path, fmt: str) -> tuple[dict[str, np.ndarray], dict]:
    import h5py

    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise LabqcError(f"file {path} does not exist") from None
    except OSError as exc:
        raise LabqcError(f"{path} is not a readable HDF5 file: {exc}") from None
    with f:
        got = f.attrs.get("format")
        got = got.decode() if isinstance(got, bytes) else got
        if got != fmt:
            raise LabqcError(f"{path} is not a {fmt} file (format attribute {got!r})")
        ver = int(f.attrs.get("format_version", -1))
        if not 1 <= ver <= FORMAT_VERSION:
            raise LabqcError(f"{path}: format version {ver} is not supported (1..{FORMAT_VERSION})")
        cols = {}
        for name in _SI:
            if name in f:
                unit = f[name].attrs.get("units", _SI[name])
                unit = unit.decode() if isinstance(unit, bytes) else str(unit)
                if unit != _SI[name]:
                    raise LabqcError(f"{path}: /{name} must be in {_SI[name]}, not {unit!r}")
                cols[name] = f[name][:].astype(float)
        raw = f.attrs.get("meta", "{}")
        meta = json.loads(raw.decode() if isinstance(raw, bytes) else raw)
    meta.setdefault("source", str(path))
    return cols, meta


def _write_h5(path: Path, fmt: str, cols: dict[str, np.ndarray], meta: dict) -> Path:
    import h5py

    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = fmt
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["software_version"] = __version__
        f.attrs["meta"] = json.dumps(meta, default=str)
        for k, v in cols.items():
            d = f.create_dataset(k, data=np.asarray(v, float))
            d.attrs["units"] = _SI[k]
    tmp.replace(path)
    return path


def _read(path, fmt: str):
    p = Path(path)
    ext = p.suffix.lower()
    if ext in (".h5", ".hdf5"):
        return _read_h5(p, fmt)
    if ext == ".csv":
        return _read_csv(p)
    raise LabqcError(f"{p}: unknown file type {ext!r}; allowed: .csv, .h5, .hdf5")


def read_relaxation(path, *, depth: float | None = None) -> RelaxationRecord:
    """Read an indentation-relaxation record (.csv or .h5); ``depth`` [m] if no column."""
    cols, meta = _read(path, "labqc-relaxation")
    for need in ("time", "force"):
        if need not in cols:
            raise LabqcError(f"{path}: column {need} is missing (need time_s, force_N and "
                             "optionally depth_m)")
    d = cols.get("depth")
    if d is None and depth is not None:
        d = np.full(cols["time"].size, float(depth))
    if d is not None and depth is not None and "depth" in cols:
        raise LabqcError(f"{path} has a depth column; do not also give the depth")
    return RelaxationRecord.from_arrays(cols["time"], cols["force"], d, meta)


def read_creep(path, *, height: float | None = None, stress: float | None = None,
               area: float | None = None) -> CreepRecord:
    """Read a creep record (.csv or .h5); height [m], stress [Pa] or area [m²] as needed."""
    cols, meta = _read(path, "labqc-creep")
    if "time" not in cols:
        raise LabqcError(f"{path}: column time is missing")
    if "strain" not in cols and "displacement" not in cols:
        raise LabqcError(f"{path}: needs a strain or a displacement_m column")
    height = height if height is not None else meta.get("height_m")
    area = area if area is not None else meta.get("area_m2")
    if stress is None and "stress" not in cols and "force" not in cols:
        stress = meta.get("stress_Pa")
    if stress is not None and ("stress" in cols or "force" in cols):
        raise LabqcError(f"{path} has a stress/force column; do not also give the stress")
    if stress is None and "stress" not in cols and "force" not in cols:
        raise LabqcError(f"{path}: the creep stress is unknown; give it [Pa] or add a "
                         "stress_Pa column")
    return CreepRecord.from_arrays(
        cols["time"], cols.get("strain"), displacement=cols.get("displacement"),
        height=height, stress=cols.get("stress", stress), force=cols.get("force"),
        area=area, meta=meta)


def write_relaxation(rec: RelaxationRecord, path) -> Path:
    """Write a relaxation record (.csv or .h5, by extension)."""
    cols = {"time": rec.t, "force": rec.force}
    if rec.depth is not None:
        cols["depth"] = rec.depth
    p = Path(path)
    if p.suffix.lower() in (".h5", ".hdf5"):
        return _write_h5(p, "labqc-relaxation", cols, rec.meta)
    return _write_csv(p, "labqc-relaxation", cols, rec.meta)


def write_creep(rec: CreepRecord, path) -> Path:
    """Write a creep record (.csv or .h5, by extension); a constant stress goes to meta."""
    cols = {"time": rec.t, "strain": rec.strain}
    meta = dict(rec.meta)
    if rec.stress is not None:
        cols["stress"] = rec.stress
    elif rec.stress_value is not None:
        meta["stress_Pa"] = rec.stress_value
    p = Path(path)
    if p.suffix.lower() in (".h5", ".hdf5"):
        return _write_h5(p, "labqc-creep", cols, meta)
    return _write_csv(p, "labqc-creep", cols, meta)
