"""The labqc trace file (HDF5), format version 1: writer, incremental writer, reader.

The schema is documented in ``docs/trace-format.md``. In short: ``/time`` [s], ``/position``
[m] (NaN where invalid), ``/valid`` (uint8), ``/raw/distance`` (sensor counts), optional
``/raw/counter`` and ``/raw/timestamp``, ``/faults`` (JSON lines), groups ``/sensor``,
``/calibration``, ``/launcher``, ``/simulation`` holding attributes, and root attributes for
status, provenance and context.

The incremental :class:`TraceWriter` writes chunked, resizable datasets in HDF5's
single-writer/multiple-reader (SWMR) mode and flushes after every append, so a crash or a
disconnect keeps everything recorded so far in a readable file; the root attribute ``status``
stays ``"recording"`` until :meth:`TraceWriter.finish` sets ``"complete"`` or
``"incomplete"``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from labqc._json import to_jsonable as _jsonable
from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.trace import Trace

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "STATUSES",
    "TraceWriter",
    "TraceRecord",
    "write_trace_h5",
    "read_trace_h5",
    "read_record_h5",
    "set_root_attrs",
    "recording_state",
    "read_root_attrs",
]

FORMAT = "labqc-trace"
FORMAT_VERSION = 1
STATUSES = ("recording", "complete", "incomplete")
_RAW_FIELDS = {
    "distance": ("counts", "raw 18-bit distance values, error values included"),
    "counter": ("1", "18-bit measurement counter (wraps at 262144)"),
    "timestamp": ("10 us", "sensor timestamp, ticks of 10 microseconds (wraps at 2**32)"),
}
_GROUPS = ("sensor", "calibration", "launcher", "simulation")


def utc_now() -> str:
    """Current time as ISO 8601 UTC with a ``Z``."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _attr_value(v: Any) -> Any:
    """HDF5-storable attribute value; dicts, lists and None become JSON text."""
    if isinstance(v, str | int | float | bool | np.integer | np.floating):
        return v
    return json.dumps(_jsonable(v))


def _set_attrs(obj, attrs: dict[str, Any]) -> None:
    for k, v in attrs.items():
        if v is None:
            continue
        obj.attrs[k] = _attr_value(v)


class TraceWriter:
    """Incremental, crash-tolerant writer of one acquisition.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    sample_rate : float
        Nominal sampling rate [Hz].
    raw : sequence of str
        Raw datasets to keep: among ``distance``, ``counter``, ``timestamp``.
    attrs : dict
        Root attributes (specimen_id, lot_id, operator, port, settings, ...).
    groups : dict of dict
        Attributes of the ``sensor``, ``calibration``, ``launcher``, ``simulation`` groups.
    chunk : int
        HDF5 chunk length [samples].

    Use as a context manager; leaving it by an exception finishes the file as incomplete.

    Attributes
    ----------
    n, n_invalid : int
        Samples appended so far, and how many of them are not valid.
    t_last : float or None
        Time [s] of the last sample appended.
    """

    def __init__(self, path, *, sample_rate: float, raw=("distance", "counter", "timestamp"),
                 attrs: dict[str, Any] | None = None,
                 groups: dict[str, dict[str, Any]] | None = None, chunk: int = 4096):
        import h5py

        self.path = Path(path)
        self.n = 0
        self.n_invalid = 0
        self.t_last: float | None = None
        self.n_faults = 0
        self.finished = False
        self.raw = tuple(raw)
        unknown = set(self.raw) - set(_RAW_FIELDS)
        if unknown:
            raise LabqcError(f"unknown raw dataset {sorted(unknown)[0]!r}; "
                             f"allowed: {', '.join(_RAW_FIELDS)}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            f = h5py.File(self.path, "w", libver="latest")
        except OSError as exc:
            raise LabqcError(f"cannot create the trace file {self.path}: {exc}") from None
        self._f = f
        root = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "status": "recording",
            "end_reason": "",
            "created_utc": utc_now(),
            "finished_utc": "",
            "software": "labqc",
            "software_version": __version__,
            "kind": "acquisition",
            "sample_rate_Hz": float(sample_rate),
            "n_samples": 0,
            "n_lost": 0,
            "n_invalid": 0,
            "fire_index": -1,
        }
        root.update(attrs or {})
        _set_attrs(f, root)
        ck = (int(chunk),)
        self._ds = {
            "time": f.create_dataset("time", (0,), maxshape=(None,), chunks=ck, dtype="f8"),
            "position": f.create_dataset("position", (0,), maxshape=(None,), chunks=ck,
                                         dtype="f8"),
            "valid": f.create_dataset("valid", (0,), maxshape=(None,), chunks=ck, dtype="u1"),
        }
        self._ds["time"].attrs.update({"units": "s", "description":
                                       "time since the first measurement after FIRE"})
        self._ds["position"].attrs.update({
            "units": "m",
            "description": "calibrated sled position, increasing toward the specimen; "
                           "NaN where the sample is not a measurement"})
        self._ds["valid"].attrs.update({"units": "1", "description": "1 = real measurement"})
        g = f.create_group("raw")
        for name in self.raw:
            units, desc = _RAW_FIELDS[name]
            d = g.create_dataset(name, (0,), maxshape=(None,), chunks=ck, dtype="u4")
            d.attrs.update({"units": units, "description": desc})
            self._ds["raw/" + name] = d
        self._faults = f.create_dataset("faults", (0,), maxshape=(None,), chunks=(64,),
                                        dtype=h5py.string_dtype())
        self._faults.attrs["description"] = "one JSON object per line: t [s], kind, detail"
        for name in _GROUPS:
            grp = f.create_group(name)
            _set_attrs(grp, (groups or {}).get(name, {}))
        f.swmr_mode = True
        f.flush()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self.finished:
            reason = "interrupted" if exc_type is KeyboardInterrupt else (
                f"error: {exc}" if exc is not None else "writer closed without finish()")
            self.finish("incomplete", reason)

    def append(self, *, time, position, valid, distance=None, counter=None,
               timestamp=None) -> None:
        """Append samples (arrays of equal length) and flush them to disk."""
        arrays = {"time": time, "position": position, "valid": valid}
        for name, arr in (("distance", distance), ("counter", counter),
                          ("timestamp", timestamp)):
            if name in self.raw:
                if arr is None:
                    raise LabqcError(f"raw/{name} is part of this file; pass {name}=...")
                arrays["raw/" + name] = arr
        m = None
        for key, arr in arrays.items():
            a = np.asarray(arr)
            if m is None:
                m = a.shape[0]
            elif a.shape[0] != m:
                raise LabqcError(f"append: {key} has {a.shape[0]} samples, expected {m}")
        if not m:
            return
        for key, arr in arrays.items():
            d = self._ds[key]
            d.resize((self.n + m,))
            d[self.n:] = np.asarray(arr, dtype=d.dtype)
            d.flush()
        self.n += m
        self.n_invalid += m - int(np.count_nonzero(np.asarray(valid)))
        self.t_last = float(np.asarray(time)[-1])

    def fault(self, t: float | None, kind: str, detail: str) -> None:
        """Log a fault (lost samples, resync, error values, disconnect...) and flush it."""
        line = json.dumps({"t": None if t is None or not math.isfinite(t) else float(t),
                           "kind": kind, "detail": detail})
        self._faults.resize((self.n_faults + 1,))
        self._faults[self.n_faults] = line
        self._faults.flush()
        self.n_faults += 1

    def finish(self, status: str, end_reason: str, *, attrs: dict[str, Any] | None = None,
               groups: dict[str, dict[str, Any]] | None = None) -> None:
        """Close the file and record its final status (``complete`` | ``incomplete``)."""
        import h5py

        if self.finished:
            return
        if status not in ("complete", "incomplete"):
            raise LabqcError(f"status must be 'complete' or 'incomplete'; got {status!r}")
        self.finished = True
        try:
            self._f.close()
        except Exception:  # noqa: BLE001 - keep going: the data on disk are what matters
            pass
        with h5py.File(self.path, "r+") as f:
            final = {"status": status, "end_reason": end_reason, "finished_utc": utc_now(),
                     "n_samples": int(self.n)}
            final.update(attrs or {})
            valid = f["valid"][:]
            final.setdefault("n_invalid", int(valid.size - np.count_nonzero(valid)))
            _set_attrs(f, final)
            for name, a in (groups or {}).items():
                grp = f.require_group(name)
                _set_attrs(grp, a)


def set_root_attrs(path, attrs: dict[str, Any]) -> None:
    """Add or replace root attributes of a finished trace file (stored as the writer does:
    dicts and lists as JSON text, None values skipped)."""
    import h5py

    with h5py.File(Path(path), "r+") as f:
        _set_attrs(f, attrs)


@dataclass(frozen=True, eq=False)
class TraceRecord:
    """Everything in a trace file, as arrays and attribute dictionaries."""

    time: np.ndarray
    position: np.ndarray
    valid: np.ndarray
    raw: dict[str, np.ndarray]
    attrs: dict[str, Any]
    groups: dict[str, dict[str, Any]]
    faults: list[dict[str, Any]]
    path: str
    sha256: str
    events: list[dict[str, Any]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.attrs.get("status") == "complete"


def _decode_attr(v: Any) -> Any:
    if isinstance(v, bytes):
        v = v.decode(errors="replace")
    if isinstance(v, np.ndarray):  # an array where a scalar is expected: compare as a list
        return [_decode_attr(e) for e in v.tolist()] if v.ndim else _decode_attr(v.item())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, str) and v[:1] in "[{":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


def _open_read(path: Path):
    import h5py

    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise LabqcError(f"trace file {path} does not exist") from None
    except OSError as first:
        # a file whose writer died keeps HDF5's "open for writing" flag: only then read it
        # in SWMR mode. Any other failure (e.g. a truncated file) is final: an SWMR open
        # skips HDF5's truncation check and h5py can then loop forever on the attributes.
        msg = str(first)
        if "already open for write" not in msg and "consistency flags" not in msg:
            raise LabqcError(f"{path} is not a readable HDF5 file: {first}") from None
        try:
            return h5py.File(path, "r", swmr=True)
        except OSError as exc:
            raise LabqcError(f"{path} is not a readable HDF5 file: {exc}") from None


#: Where the open files of the processes cannot be seen (no Linux ``/proc``), a file still
#: marked ``recording`` that was written less than this long ago [s] counts as being
#: recorded: the recorder writes at least every ``stall_timeout_s`` (2 s by default) and
#: ends the file otherwise.
RECORDING_QUIET_S = 10.0


def _open_by(path: Path) -> list[int] | None:
    """Process IDs on this machine that hold ``path`` open (Linux ``/proc``); None where the
    processes' open files cannot be seen."""
    import os

    if not os.path.isdir("/proc/self/fd"):
        return None
    try:
        st = path.stat()
        procs = os.scandir("/proc")
    except OSError:
        return None
    key = (st.st_dev, st.st_ino)
    pids = []
    with procs:
        for d in procs:
            if not d.name.isdigit():
                continue
            try:
                fds = os.scandir(f"/proc/{d.name}/fd")
            except OSError:
                continue
            with fds:
                for fd in fds:
                    try:
                        s = os.stat(fd.path)
                    except OSError:
                        continue
                    if (s.st_dev, s.st_ino) == key:
                        pids.append(int(d.name))
                        break
    return pids


def read_root_attrs(path) -> dict[str, Any]:
    """The root attributes of a trace file (JSON text decoded), without its datasets; a file
    whose writer died or still writes it is read in SWMR mode."""
    with _open_read(Path(path)) as f:
        return {k: _decode_attr(v) for k, v in f.attrs.items()}


def recording_state(path, attrs: dict[str, Any] | None = None) -> tuple[str, str]:
    """Whether a trace file is finished, still being written, or was left unfinished.

    Parameters
    ----------
    path : str or Path
        The trace file (closed by the caller: an open handle of this process counts as a
        writer).
    attrs : dict, optional
        Its root attributes (read from the file if not given).

    Returns
    -------
    (state, detail) : (str, str)
        ``("complete" | "incomplete", end_reason)`` as the file says; for a file whose
        ``status`` is still ``recording``: ``("recording", who)`` while a process on this
        machine holds it open (Linux ``/proc``; without it: while it was written less than
        :data:`RECORDING_QUIET_S` ago), else ``("abandoned", why)`` (its writer died: the
        samples are real, the shot is not finished).
    """
    import time

    path = Path(path)
    if attrs is None:
        attrs = read_root_attrs(path)
    status = attrs.get("status")
    if status != "recording":
        return str(status or "complete"), str(attrs.get("end_reason") or "")
    pids = _open_by(path)
    if pids:
        return "recording", f"open in process {', '.join(map(str, pids))}"
    if pids is None:
        try:
            age = time.time() - path.stat().st_mtime
        except OSError:
            age = math.inf
        if age < RECORDING_QUIET_S:
            return "recording", f"last written {max(age, 0.0):.1f} s ago"
    return "abandoned", ("the recorder stopped without finishing the file (status still "
                         "'recording', no process on this machine writing it)")


def _numbers_1d(group, name: str, path: Path, where: str | None = None) -> np.ndarray:
    """Dataset ``name`` as a 1-D numeric array, or a LabqcError naming file and dataset (a
    group, a scalar, a table, text or a compound type is no trace column)."""
    import h5py

    where = where or f"/{name}"
    d = group[name]
    if not isinstance(d, h5py.Dataset):
        raise LabqcError(f"{path}: {where} is a group, not a dataset; a labqc trace stores "
                         f"it as a 1-D numeric dataset")
    if d.ndim != 1 or d.dtype.kind not in "biuf":
        raise LabqcError(f"{path}: {where} has shape {d.shape} and type {d.dtype}; a labqc "
                         f"trace stores it as a 1-D numeric dataset")
    return d[:]


def _fault_log(d) -> list[dict[str, Any]]:
    """The fault log (one JSON object per text line); anything else is kept as ``unparsed``
    entries rather than refusing the trace for its log."""
    import h5py

    if not isinstance(d, h5py.Dataset) or d.ndim != 1:
        return [{"t": None, "kind": "unparsed",
                 "detail": f"/faults is not a list of text lines ({type(d).__name__})"}]
    faults = []
    for line in d[:]:
        if isinstance(line, bytes):
            line = line.decode(errors="replace")
        if not isinstance(line, str):
            faults.append({"t": None, "kind": "unparsed", "detail": str(line)})
            continue
        try:
            entry = json.loads(line)
        except ValueError:
            entry = None
        faults.append(entry if isinstance(entry, dict) else
                      {"t": None, "kind": "unparsed", "detail": line})
    return faults


def read_record_h5(path) -> TraceRecord:
    """Read a trace file completely (raw data, groups, fault log)."""
    path = Path(path)
    with _open_read(path) as f:
        attrs = {k: _decode_attr(v) for k, v in f.attrs.items()}
        if attrs.get("format") != FORMAT:
            raise LabqcError(f"{path} is not a labqc trace file (format attribute "
                             f"{attrs.get('format')!r}, expected {FORMAT!r})")
        ver = attrs.get("format_version")
        if not isinstance(ver, int) or ver > FORMAT_VERSION or ver < 1:
            raise LabqcError(f"{path}: trace format version {ver!r} is not supported "
                             f"(this labqc reads versions 1..{FORMAT_VERSION})")
        for name in ("time", "position", "valid"):
            if name not in f:
                raise LabqcError(f"{path}: dataset /{name} is missing")
        time = _numbers_1d(f, "time", path)
        position = _numbers_1d(f, "position", path)
        valid = _numbers_1d(f, "valid", path).astype(bool)
        n = min(time.size, position.size, valid.size)  # a crash may leave them uneven
        raw = {}
        if "raw" in f and hasattr(f["raw"], "keys"):  # a group
            for k in f["raw"]:
                raw[k] = _numbers_1d(f["raw"], k, path, where=f"/raw/{k}")[:n]
                n = min(n, raw[k].size)
        groups = {name: {k: _decode_attr(v) for k, v in f[name].attrs.items()}
                  for name in _GROUPS if name in f}
        faults = []
        if "faults" in f:
            faults = _fault_log(f["faults"])
    events = attrs.pop("events", []) or []
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return TraceRecord(time=time[:n], position=position[:n], valid=valid[:n],
                       raw={k: v[:n] for k, v in raw.items()}, attrs=attrs, groups=groups,
                       faults=faults, path=str(path), sha256=digest,
                       events=events if isinstance(events, list) else [])


def read_trace_h5(path) -> Trace:
    """Read a trace file as a :class:`labqc.trace.Trace`.

    ``meta`` holds the root attributes (``status``, ``complete``, specimen/lot/operator,
    software version...), the groups (``sensor``, ``calibration``, ...), ``faults``,
    ``events``, ``source`` (the path) and ``sha256`` (of the file's bytes). An incomplete
    file is read (its data are real) with ``meta["complete"] = False``; so is a file left
    ``recording`` by a writer that died (``end_reason`` then says so).

    Raises
    ------
    LabqcError
        The file is still being recorded (see :func:`recording_state`), or is no readable
        trace file.
    """
    rec = read_record_h5(path)
    state, detail = recording_state(path, rec.attrs)
    if state == "recording":
        raise LabqcError(f"{path} is still recording ({detail}): analyse it once the shot is "
                         f"finished")
    if rec.time.size < 2:
        why = detail if state == "abandoned" else rec.attrs.get("end_reason")
        raise LabqcError(f"{path}: the trace holds {rec.time.size} samples; at least 2 are "
                         f"needed (status {rec.attrs.get('status')!r}, "
                         f"{why or 'no end reason'})")
    meta: dict[str, Any] = dict(rec.attrs)
    meta.update(rec.groups)
    meta["faults"] = rec.faults
    meta["events"] = rec.events
    meta["complete"] = rec.complete
    if state == "abandoned":
        meta["end_reason"] = detail
    meta["source"] = rec.path
    meta["sha256"] = rec.sha256
    meta["raw_fields"] = sorted(rec.raw)
    return Trace.from_arrays(rec.time, rec.position, valid=rec.valid, meta=meta)


def write_trace_h5(trace: Trace, path, *, raw: dict[str, np.ndarray] | None = None,
                   attrs: dict[str, Any] | None = None) -> Path:
    """Write a :class:`Trace` as a complete trace file (``kind = "export"`` unless given).

    ``trace.meta`` goes into the root attribute ``meta`` (JSON) and, for known keys (groups
    ``sensor``, ``calibration``... and root attributes such as ``specimen_id``), into the
    places the schema gives them.
    """
    meta = dict(trace.meta)
    groups = {g: meta.pop(g) for g in _GROUPS if isinstance(meta.get(g), dict)}
    root_keys = ("specimen_id", "lot_id", "operator", "port", "launcher_port", "settings",
                 "fire_index", "n_lost")
    root = {k: meta.pop(k) for k in root_keys if k in meta}
    for k in ("format", "format_version", "status", "complete", "source", "sha256",
              "raw_fields", "created_utc", "finished_utc", "software", "software_version",
              "n_samples", "n_invalid", "end_reason", "sample_rate_Hz"):
        meta.pop(k, None)
    events = meta.pop("events", [])
    faults = meta.pop("faults", [])
    root.setdefault("kind", "export")
    root.update(attrs or {})
    root["meta"] = meta
    raw = raw or {}
    rate = trace.sample_rate
    w = TraceWriter(path, sample_rate=rate, raw=tuple(k for k in _RAW_FIELDS if k in raw),
                    attrs=root, groups=groups)
    try:
        w.append(time=trace.t, position=np.where(trace.valid, trace.x, np.nan),
                 valid=trace.valid.astype(np.uint8), **{k: raw[k] for k in raw})
        for item in faults if isinstance(faults, list) else []:
            if isinstance(item, dict):
                w.fault(item.get("t"), str(item.get("kind", "")), str(item.get("detail", "")))
    finally:
        # an export keeps the trace's recording status: a cut shot stays incomplete
        w.finish("complete" if trace.complete else "incomplete",
                 "written by write_trace_h5" if trace.complete else
                 f"exported from an incomplete recording ({trace.end_reason or '?'})",
                 attrs={"events": events})
    return Path(path)
