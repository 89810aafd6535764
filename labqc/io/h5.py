"""The labqc trace file (HDF5/NeXus), format version 2: writer, incremental writer, reader.

The schema is documented in ``docs/trace-format.md``. In short: a NeXus tree
(:mod:`labqc.io.nexus`) whose ``/entry/data`` (NXdata) holds ``time`` [s], ``position`` [m]
(NaN where invalid), ``valid`` (uint8) and the raw sensor columns ``raw_distance`` (counts),
optional ``raw_counter`` and ``raw_timestamp``; ``/entry/faults`` (JSON lines); the sensor,
launcher and calibration in ``/entry/instrument``, the simulated truth in
``/entry/simulation`` (their labqc attributes as the version-1 groups had them), and root
attributes for status, provenance and context. The readers also take version 1 (the same
items at the root: ``/time``, ``/raw/distance``, ``/sensor``, ...).

The incremental :class:`TraceWriter` writes chunked, resizable datasets in HDF5's
single-writer/multiple-reader (SWMR) mode and flushes after every append, so a crash or a
disconnect keeps everything recorded so far in a readable file; the root attribute ``status``
stays ``"recording"`` until :meth:`TraceWriter.finish` sets ``"complete"`` or
``"incomplete"`` -- in place, still in SWMR mode: the file is never reopened, so a kill at
any point leaves every flushed sample readable. Once finished and closed, the file is
rewritten with compressed chunks (:mod:`labqc.io.repack`). A file whose writer was killed
while it had the file open outside SWMR mode (older labqc versions, in their final reopen) is
read from an in-memory copy with HDF5's status flags cleared, and says so.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from labqc._json import to_jsonable as _jsonable
from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.io import nexus
from labqc.io.repack import repack
from labqc.trace import Trace

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "STATUSES",
    "TraceWriter",
    "TraceWriteError",
    "TraceRecord",
    "write_trace_h5",
    "read_trace_h5",
    "read_record_h5",
    "set_root_attrs",
    "recording_state",
    "read_root_attrs",
]

FORMAT = "labqc-trace"
FORMAT_VERSION = 2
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


class TraceWriteError(LabqcError):
    """The trace file cannot be written (disk full, device gone...); what was written before
    is kept."""


#: Root attributes every trace file holds from its creation on, with their placeholders; the
#: writer gives them their final values in place (HDF5 cannot add attributes in SWMR mode).
FINAL_ATTRS: dict[str, Any] = {
    "status": "recording", "end_reason": "", "finished_utc": "", "n_samples": 0,
    "n_lost": 0, "n_invalid": 0, "fire_index": -1, "events": [],
}
_TEXT_BYTES = 1024   # fixed length [bytes] of a final text attribute and of a /faults line
_JSON_BYTES = 4000   # fixed length [bytes] of a final JSON attribute (events, ...)
_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
#: HDF5 file format bounds: SWMR needs the 1.10 formats at least; the lower bound 1.10 (not
#: "latest") keeps compressed datasets readable by HDF5 1.10/1.12/1.14 tools (h5dump...).
_LIBVER = ("v110", "latest")


def _fit(text: str, size: int) -> bytes:
    """``text`` as UTF-8 in at most ``size`` bytes (cut at a character boundary, marked)."""
    b = text.encode()
    if len(b) <= size:
        return b
    return b[:size - 4].decode(errors="ignore").encode() + " ...".encode()


def _fit_json(value: Any, size: int) -> bytes:
    """JSON text of ``value`` in at most ``size`` bytes: a list that is too long loses its
    last items (a last item says how many); anything else becomes a cut string."""
    value = _jsonable(value)
    text = json.dumps(value)
    if len(text.encode()) <= size:
        return text.encode()
    if isinstance(value, list):
        for k in range(len(value) - 1, -1, -1):
            cut = value[:k] + [{"name": "truncated",
                                "detail": f"{len(value) - k} more item(s) did not fit"}]
            text = json.dumps(cut)
            if len(text.encode()) <= size:
                return text.encode()
    return json.dumps(_fit(text, size - 16).decode()).encode()


def _declare(obj, name: str, value: Any) -> None:
    """Create attribute ``name`` with a type that can take its final value in place later:
    int64/float64 numbers, fixed-length UTF-8 text (JSON for lists, dicts and None)."""
    import h5py

    if isinstance(value, bool | np.bool_):
        obj.attrs.create(name, bool(value))
    elif isinstance(value, int | np.integer):
        obj.attrs.create(name, int(value), dtype="i8")
    elif isinstance(value, float | np.floating):
        obj.attrs.create(name, float(value), dtype="f8")
    elif isinstance(value, str):
        dt = h5py.string_dtype("utf-8", _TEXT_BYTES)
        obj.attrs.create(name, np.array(_fit(value, _TEXT_BYTES), dtype=dt), dtype=dt)
    else:
        dt = h5py.string_dtype("utf-8", _JSON_BYTES)
        obj.attrs.create(name, np.array(_fit_json(value, _JSON_BYTES), dtype=dt), dtype=dt)


def _write_in_place(obj, name: str, value: Any) -> bool:
    """Give a declared attribute its final value without creating anything (SWMR-safe);
    False if ``name`` was not declared or its type cannot take ``value`` in place."""
    if name not in obj.attrs:
        return False
    dt = obj.attrs.get_id(name).dtype
    if dt.kind == "S":
        text = (_fit(value, dt.itemsize) if isinstance(value, str)
                else _fit_json(value, dt.itemsize))
        obj.attrs.modify(name, np.array(text, dtype=dt))
        return True
    if dt.kind in "iub" and isinstance(value, bool | int | np.integer | np.bool_):
        obj.attrs.modify(name, value)
        return True
    if dt.kind == "f" and isinstance(value, int | float | np.integer | np.floating):
        obj.attrs.modify(name, float(value))
        return True
    old = _decode_attr(obj.attrs[name])
    return old == _decode_attr(_attr_value(value))  # unchanged: nothing to write


class _SignalsHeld:
    """Hold SIGINT/SIGTERM/SIGHUP (delivered afterwards) while the final status is written,
    so an interruption cannot cut the writer between two attributes (main thread, POSIX)."""

    def __enter__(self):
        import signal

        self.sigs = {getattr(signal, s) for s in _SIGNALS if hasattr(signal, s)}
        try:
            self.old = signal.pthread_sigmask(signal.SIG_BLOCK, self.sigs)
        except (AttributeError, OSError, ValueError):
            self.old = None
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.old)


class TraceWriter:
    """Incremental, crash-tolerant writer of one acquisition.

    The file is created with every attribute it will ever hold (final ones as placeholders:
    ``status = "recording"``, ...), then switched to HDF5's single-writer/multiple-reader
    (SWMR) mode and never reopened: each :meth:`append` and :meth:`fault` is flushed, and
    :meth:`finish` gives the final attributes their values in place (``status`` last) before
    closing. A process killed at any point therefore leaves a file whose flushed samples all
    read back (``status`` still ``"recording"`` if it died before the end of :meth:`finish`).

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
    final : dict, optional
        More root attributes that :meth:`finish` will set, with their placeholders (the type
        of the placeholder is the type of the final value: int, float, str, or JSON for
        lists, dicts and None).
    chunk : int, optional
        HDF5 chunk length [samples] while recording (uncompressed); default: about one
        shot, at most 4096 (:func:`labqc.io.nexus.shot_chunk` of the rate and
        ``attrs["settings"]``).
    reserve_bytes : int, optional
        Free space [bytes] the file system must keep beyond the samples of an append, so that
        the file can still be finished (default: two chunks of every dataset + 64 KiB); an
        append that would go below it raises :class:`TraceWriteError` instead ("disk full").
        0 disables the check.
    compress : bool
        Once finished, rewrite the file with one deflate-compressed chunk per dataset
        (:func:`labqc.io.repack.repack`; left uncompressed if that fails). While recording
        the datasets are uncompressed either way.

    Use as a context manager; leaving it by an exception finishes the file as incomplete.

    Attributes
    ----------
    n, n_invalid : int
        Samples appended so far, and how many of them are not valid.
    t_last : float or None
        Time [s] of the last sample appended.
    failed : str
        Why the file could not be written ("" while it can).
    repacked : bool
        Whether :meth:`finish` rewrote the file compressed.
    """

    def __init__(self, path, *, sample_rate: float, raw=("distance", "counter", "timestamp"),
                 attrs: dict[str, Any] | None = None,
                 groups: dict[str, dict[str, Any]] | None = None,
                 final: dict[str, Any] | None = None, chunk: int | None = None,
                 reserve_bytes: int | None = None, compress: bool = True):
        import h5py

        self.path = Path(path)
        self.n = 0
        self.n_invalid = 0
        self.t_last: float | None = None
        self.n_faults = 0
        self.finished = False
        self.failed = ""
        self.compress = bool(compress)
        self.repacked = False
        self.raw = tuple(raw)
        unknown = set(self.raw) - set(_RAW_FIELDS)
        if unknown:
            raise LabqcError(f"unknown raw dataset {sorted(unknown)[0]!r}; "
                             f"allowed: {', '.join(_RAW_FIELDS)}")
        self._bytes_per_sample = 8 + 8 + 1 + 4 * len(self.raw)
        if chunk is None:
            chunk = nexus.shot_chunk(sample_rate, (attrs or {}).get("settings"))
        if int(chunk) < 1:
            raise LabqcError(f"chunk must be a number of samples >= 1; got {chunk!r}")
        self.reserve_bytes = (2 * int(chunk) * self._bytes_per_sample + 65536
                              if reserve_bytes is None else int(reserve_bytes))
        # set up under a temporary name, renamed once in SWMR mode: a kill during the set-up
        # leaves no half-made file under the trace's name (only this hidden one)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.creating")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            f = h5py.File(tmp, "w", libver=_LIBVER)
        except OSError as exc:
            raise LabqcError(f"cannot create the trace file {self.path}: {exc}") from None
        self._f = f
        try:
            self._create(f, sample_rate, attrs, groups, final, int(chunk))
            os.replace(tmp, self.path)
        except (OSError, RuntimeError) as exc:
            self.failed = _write_failure(exc)
            self.finished = True
            _close_quietly(f)
            tmp.unlink(missing_ok=True)
            raise TraceWriteError(f"cannot create the trace file {self.path}: "
                                  f"{self.failed}") from None
        except BaseException:  # Ctrl-C during the set-up: nothing recorded, nothing left
            self.finished = True
            _close_quietly(f)
            tmp.unlink(missing_ok=True)
            raise

    def _create(self, f, sample_rate, attrs, groups, final, chunk: int) -> None:
        import h5py

        created = utc_now()
        root = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "created_utc": created,
            "software": "labqc",
            "software_version": __version__,
            "kind": "acquisition",
            "sample_rate_Hz": float(sample_rate),
        }
        declared = {**FINAL_ATTRS, **(final or {})}
        given = attrs or {}
        root.update({k: v for k, v in given.items() if k not in declared})
        _set_attrs(f, root)
        nexus.add_attr_units(f, None, root)
        for name, placeholder in declared.items():
            value = given.get(name)
            if name == "status" or value is None or (
                    isinstance(placeholder, int | float) and not isinstance(
                        value, int | float | np.integer | np.floating)):
                value = placeholder
            elif isinstance(placeholder, int) and not isinstance(placeholder, bool):
                value = int(value)
            _declare(f, name, value)
        groups = {k: v for k, v in (groups or {}).items() if k in _GROUPS}
        tree = nexus.create_tree(f, file_name=self.path.name, created=created, root=root,
                                 groups=groups, version=__version__)
        nexus.declare_end_time(tree["entry"])
        data = tree["data"]
        # uncompressed while recording (SWMR mode never reuses the space of a rewritten
        # compressed chunk); finish() repacks the file with compressed chunks
        opts = {"maxshape": (None,), "chunks": (chunk,)}
        self._ds = {
            "time": data.create_dataset("time", (0,), dtype="f8", **opts),
            "position": data.create_dataset("position", (0,), dtype="f8", **opts),
            "valid": data.create_dataset("valid", (0,), dtype="u1", **opts),
        }
        self._ds["time"].attrs.update({"units": "s", "long_name": "time [s]", "description":
                                       "time since the first measurement after FIRE"})
        self._ds["position"].attrs.update({
            "units": "m", "long_name": "sled position [m]",
            "description": "calibrated sled position, increasing toward the specimen; "
                           "NaN where the sample is not a measurement"})
        self._ds["valid"].attrs.update({"units": "1", "long_name": "valid (1 = measurement)",
                                        "description": "1 = real measurement"})
        for name in self.raw:
            units, desc = _RAW_FIELDS[name]
            d = data.create_dataset("raw_" + name, (0,), dtype="u4", **opts)
            d.attrs.update({"units": units, "long_name": f"raw sensor {name} [{units}]",
                            "description": desc})
            self._ds["raw/" + name] = d
        aux = ["valid"] + ["raw_" + name for name in self.raw]
        data.attrs.create("auxiliary_signals", np.array([a.encode() for a in aux]),
                          dtype=h5py.string_dtype("utf-8", max(len(a) for a in aux)))
        # fixed-length lines: variable-length strings live in HDF5's global heap, which a
        # SWMR reader of a file whose writer died cannot read
        self._faults = tree["entry"].create_dataset(
            "faults", (0,), maxshape=(None,), chunks=(16,),
            dtype=h5py.string_dtype("utf-8", _TEXT_BYTES))
        self._faults.attrs["description"] = "one JSON object per line: t [s], kind, detail"
        for name, grp in tree.items():
            if name in _GROUPS:
                a = groups.get(name, {})
                _set_attrs(grp, a)
                nexus.add_attr_units(grp, name, a)
        f.swmr_mode = True
        f.flush()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self.finished:
            reason = "interrupted" if exc_type is KeyboardInterrupt else (
                f"error: {exc}" if exc is not None else "writer closed without finish()")
            try:
                self.finish("incomplete", reason)
            except TraceWriteError:
                if exc is None:
                    raise

    def _check_space(self, m: int) -> None:
        """Refuse an append that would leave less than ``reserve_bytes`` free [bytes]."""
        if self.reserve_bytes <= 0:
            return
        try:
            st = os.statvfs(self.path.parent)
        except OSError:
            return
        free = st.f_bavail * st.f_frsize
        need = m * self._bytes_per_sample + self.reserve_bytes
        if free < need:
            self.failed = (f"disk full: {free} bytes free on its file system, "
                           f"{need} needed to record on and still finish the file")
            raise TraceWriteError(f"cannot write the trace file {self.path}: {self.failed}")

    def _fail(self, exc: BaseException) -> TraceWriteError:
        """A write failed: keep the file at the samples fully written before; the error."""
        self.failed = _write_failure(exc)
        for d in self._ds.values():
            try:
                if d.shape[0] != self.n:
                    d.resize((self.n,))
            except Exception:  # noqa: BLE001 - best effort: the reader also cuts uneven ends
                pass
        return TraceWriteError(f"cannot write the trace file {self.path}: {self.failed}")

    def append(self, *, time, position, valid, distance=None, counter=None,
               timestamp=None) -> None:
        """Append samples (arrays of equal length) and flush them to disk.

        Raises
        ------
        TraceWriteError
            The samples cannot be written (disk full, ...): the file keeps the samples of
            the earlier appends; finish it (as incomplete).
        """
        if self.failed:
            raise TraceWriteError(f"cannot write the trace file {self.path}: {self.failed}")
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
        self._check_space(m)
        try:
            for key, arr in arrays.items():
                d = self._ds[key]
                d.resize((self.n + m,))
                d[self.n:] = np.asarray(arr, dtype=d.dtype)
                d.flush()
        except (OSError, RuntimeError) as exc:  # h5py reports failed writes as either
            raise self._fail(exc) from None
        self.n += m
        self.n_invalid += m - int(np.count_nonzero(np.asarray(valid)))
        self.t_last = float(np.asarray(time)[-1])

    def fault(self, t: float | None, kind: str, detail: str) -> None:
        """Log a fault (lost samples, resync, error values, disconnect...) and flush it.
        A line longer than 1024 bytes is cut (its detail ends in `` ...``)."""
        if self.failed:
            return  # the file cannot take it; the caller reports the failure
        item = {"t": None if t is None or not math.isfinite(t) else float(t), "kind": kind,
                "detail": detail}
        line = json.dumps(item, ensure_ascii=False)
        while len(line.encode()) > _TEXT_BYTES:  # cut the detail, not the JSON
            excess = len(line.encode()) - _TEXT_BYTES
            item["detail"] = _fit(item["detail"],
                                  max(0, len(item["detail"].encode()) - excess - 8)).decode()
            line = json.dumps(item, ensure_ascii=False)
        try:
            self._faults.resize((self.n_faults + 1,))
            self._faults[self.n_faults] = line.encode()
            self._faults.flush()
        except (OSError, RuntimeError) as exc:
            raise self._fail(exc) from None
        self.n_faults += 1

    def data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples written so far: time [s], position [m], valid (bool)."""
        n = self.n
        return (self._ds["time"][:n], self._ds["position"][:n],
                self._ds["valid"][:n].astype(bool))

    def finish(self, status: str, end_reason: str, *, attrs: dict[str, Any] | None = None,
               groups: dict[str, dict[str, Any]] | None = None) -> None:
        """Record the final status (``complete`` | ``incomplete``) and close the file.

        The final attributes are written in place, still in SWMR mode, ``status`` last, with
        interruptions held; an attribute that was not declared when the file was created is
        logged in ``/faults`` (kind ``writer``) instead. Calling it again does nothing.

        Raises
        ------
        TraceWriteError
            The status could not be written (the file keeps its samples; its status stays
            ``recording``, which every reader takes as incomplete).
        """
        if self.finished:
            return
        if status not in ("complete", "incomplete"):
            raise LabqcError(f"status must be 'complete' or 'incomplete'; got {status!r}")
        self.finished = True
        if self.failed and status == "complete":
            status = "incomplete"
        if self.failed and self.failed not in end_reason:
            end_reason = f"{end_reason}; {self.failed}" if end_reason else self.failed
        f = self._f
        final = {"end_reason": end_reason, "finished_utc": utc_now(),
                 "n_samples": int(self.n), "n_invalid": int(self.n_invalid)}
        final.update({k: v for k, v in (attrs or {}).items() if v is not None})
        error = None
        with _SignalsHeld():
            try:
                unstored = [(None, k, v) for k, v in final.items()
                            if k != "status" and not _write_in_place(f, k, v)]
                for name, a in (groups or {}).items():
                    grp = f.get(nexus.V2_PATHS.get(name, name))
                    for k, v in a.items():
                        if v is not None and (grp is None or not _write_in_place(grp, k, v)):
                            unstored.append((name, k, v))
                for name, k, v in unstored:
                    self.fault(None, "writer", f"attribute {(name + '/') if name else ''}{k} "
                               f"was not declared when the file was created; its value: "
                               f"{json.dumps(_jsonable(v))}")
                nexus.write_end_time(f, final["finished_utc"])
                f.flush()
                _write_in_place(f, "status", status)  # last: "complete" means all is there
                f.flush()
            except (OSError, RuntimeError) as exc:
                self.failed = self.failed or _write_failure(exc)
                error = TraceWriteError(f"cannot finish the trace file {self.path}: "
                                        f"{self.failed}; its {self.n} samples are kept "
                                        f"(status left 'recording')")
            _close_quietly(f)
        if error is not None:
            raise error
        if self.compress:
            self.repacked = repack(self.path, libver=_LIBVER)


def _write_failure(exc: BaseException) -> str:
    """A short reason for a failed HDF5 write (h5py's message holds a lot of detail)."""
    msg = str(exc)
    if "errno = 28" in msg or "No space left" in msg:
        return "disk full (no space left on device)"
    if "errno = 122" in msg or "quota" in msg.lower():
        return "disk quota exceeded"
    first = msg.split(" (", 1)[0].split(",")[0].strip() or type(exc).__name__
    m = re.search(r"error message = '([^']*)'", msg)
    return f"{first}: {m.group(1)}" if m else first


def _close_quietly(f) -> None:
    try:
        f.close()
    except Exception:  # noqa: BLE001 - the samples on disk are what matters
        pass


def set_root_attrs(path, attrs: dict[str, Any]) -> None:
    """Add or replace root attributes of a finished trace file (stored as the writer does:
    dicts and lists as JSON text, None values skipped).

    This reopens the file outside SWMR mode: a process killed meanwhile leaves HDF5's "open
    for writing" flag set (the readers then recover the file from an in-memory copy). The
    acquisition does not use it: the writer declares every final attribute up front."""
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


_SUPERBLOCK_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_RECOVER_MAX_BYTES = 1 << 30  # larger files: clear the flags with HDF5's `h5clear -s`


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & 0xFFFFFFFF


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` of ``data``: the checksum HDF5 stores in its
    version 2/3 superblock (``H5_checksum_lookup3``)."""
    M = 0xFFFFFFFF
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & M
    i = 0
    while n - i > 12:
        a = (a + int.from_bytes(data[i:i + 4], "little")) & M
        b = (b + int.from_bytes(data[i + 4:i + 8], "little")) & M
        c = (c + int.from_bytes(data[i + 8:i + 12], "little")) & M
        a = (a - c) & M; a ^= _rot(c, 4); c = (c + b) & M    # noqa: E702 - Jenkins' mix
        b = (b - a) & M; b ^= _rot(a, 6); a = (a + c) & M    # noqa: E702
        c = (c - b) & M; c ^= _rot(b, 8); b = (b + a) & M    # noqa: E702
        a = (a - c) & M; a ^= _rot(c, 16); c = (c + b) & M   # noqa: E702
        b = (b - a) & M; b ^= _rot(a, 19); a = (a + c) & M   # noqa: E702
        c = (c - b) & M; c ^= _rot(b, 4); b = (b + a) & M    # noqa: E702
        i += 12
    rest = data[i:]
    if not rest:
        return c
    tail = rest + bytes(12 - len(rest))
    a = (a + int.from_bytes(tail[0:4], "little")) & M
    b = (b + int.from_bytes(tail[4:8], "little")) & M
    c = (c + int.from_bytes(tail[8:12], "little")) & M
    c ^= b; c = (c - _rot(b, 14)) & M     # noqa: E702 - Jenkins' final
    a ^= c; a = (a - _rot(c, 11)) & M     # noqa: E702
    b ^= a; b = (b - _rot(a, 25)) & M     # noqa: E702
    c ^= b; c = (c - _rot(b, 16)) & M     # noqa: E702
    a ^= c; a = (a - _rot(c, 4)) & M      # noqa: E702
    b ^= a; b = (b - _rot(a, 14)) & M     # noqa: E702
    c ^= b; c = (c - _rot(b, 24)) & M     # noqa: E702
    return c


def _cleared_superblock(data: bytearray) -> str:
    """Clear the file consistency flags of a version 2/3 superblock in ``data`` (in memory)
    and raise its end-of-allocation address to the file's size, as ``h5clear -s
    --increment`` would on disk; what was cleared, or "" if there is nothing to clear."""
    for base in (0, 512, 1024, 2048, 4096):
        if data[base:base + 8] == _SUPERBLOCK_SIGNATURE:
            break
    else:
        return ""
    version, size_o = data[base + 8], data[base + 9]
    if version not in (2, 3) or size_o not in (4, 8):
        return ""
    end = base + 12 + 4 * size_o
    stored = int.from_bytes(data[end:end + 4], "little")
    if lookup3(bytes(data[base:end])) != stored:
        return ""
    flags = data[base + 11]
    eoa_at = base + 12 + 2 * size_o
    eoa = int.from_bytes(data[eoa_at:eoa_at + size_o], "little")
    size = len(data) - base
    if not flags and eoa >= size:
        return ""
    data[base + 11] = 0
    data[eoa_at:eoa_at + size_o] = max(eoa, size).to_bytes(size_o, "little")
    data[end:end + 4] = lookup3(bytes(data[base:end])).to_bytes(4, "little")
    return (f"HDF5 file status flags 0x{flags:02x} cleared in memory (the writer stopped "
            f"with the file open for writing); the file on disk is unchanged")


def _open_recovered(path: Path):
    """An unfinished file that neither a normal nor a SWMR open reads, opened from memory
    with its superblock's status flags cleared; None if that is not possible."""
    import io

    import h5py

    try:
        if path.stat().st_size > _RECOVER_MAX_BYTES:
            return None
        data = bytearray(path.read_bytes())
    except OSError:
        return None
    note = _cleared_superblock(data)
    if not note:
        return None
    try:
        f = _recovered_file_class()(io.BytesIO(bytes(data)), "r")
    except (OSError, ValueError):
        return None
    f.recovery = note
    return f


@functools.cache
def _recovered_file_class():
    import h5py

    class _RecoveredFile(h5py.File):
        """A file opened from a repaired in-memory copy; ``recovery`` says what was done."""

        recovery = ""

    return _RecoveredFile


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
            f = h5py.File(path, "r", swmr=True)
        except OSError as exc:
            # killed while open for writing outside SWMR mode (e.g. by an older labqc
            # inside its final reopen): read a copy whose status flags are cleared
            recovered = _open_recovered(path)
            if recovered is None:
                raise LabqcError(f"{path} is not a readable HDF5 file: {exc}") from None
            return recovered
        if _heap_unreadable(f):  # an older writer's variable-length fault lines
            recovered = _open_recovered(path)
            if recovered is not None:
                f.close()
                return recovered
        return f


def _heap_unreadable(f) -> bool:
    """Does a SWMR-opened file hold variable-length /faults lines that HDF5 cannot read
    (written after the switch to SWMR mode, beyond the end of allocation its superblock
    states)? Older writers' files killed while recording are like that."""
    import h5py

    d = f.get("faults")  # version 1 only: version 2 never had variable-length lines
    if not isinstance(d, h5py.Dataset) or d.ndim != 1:
        return False
    info = h5py.check_string_dtype(d.dtype)
    if info is None or info.length is not None:
        return False
    try:
        d[:]
    except OSError:
        return True
    return False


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


def _group_attrs(obj) -> dict[str, Any]:
    """The labqc attributes of a group (decoded), without the NeXus class and the
    ``<name>_units`` companions the format gives numeric attributes."""
    attrs = {k: _decode_attr(v) for k, v in obj.attrs.items()}
    return {k: v for k, v in attrs.items()
            if k != "NX_class" and not (k.endswith("_units") and k[:-6] in attrs)}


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
        attrs = {k: v for k, v in _group_attrs(f).items() if k not in nexus.NX_ROOT_ATTRS}
        if getattr(f, "recovery", ""):  # read from a copy with HDF5's status flags cleared
            attrs["recovered"] = f.recovery
        if attrs.get("format") != FORMAT:
            raise LabqcError(f"{path} is not a labqc trace file (format attribute "
                             f"{attrs.get('format')!r}, expected {FORMAT!r})")
        ver = attrs.get("format_version")
        if not isinstance(ver, int) or ver > FORMAT_VERSION or ver < 1:
            raise LabqcError(f"{path}: trace format version {ver!r} is not supported "
                             f"(this labqc reads versions 1..{FORMAT_VERSION})")
        loc = nexus.paths_for(ver)
        for name in ("time", "position", "valid"):
            if loc[name] not in f:
                raise LabqcError(f"{path}: dataset /{loc[name]} is missing")
        time = _numbers_1d(f, loc["time"], path)
        position = _numbers_1d(f, loc["position"], path)
        valid = _numbers_1d(f, loc["valid"], path).astype(bool)
        n = min(time.size, position.size, valid.size)  # a crash may leave them uneven
        raw = {}
        if ver < 2 and "raw" in f and hasattr(f["raw"], "keys"):  # a group
            for k in f["raw"]:
                raw[k] = _numbers_1d(f["raw"], k, path, where=f"/raw/{k}")[:n]
                n = min(n, raw[k].size)
        elif ver >= 2:
            for k in _RAW_FIELDS:
                if loc["raw/" + k] in f:
                    raw[k] = _numbers_1d(f, loc["raw/" + k], path)[:n]
                    n = min(n, raw[k].size)
        groups = {name: _group_attrs(f[loc[name]]) for name in _GROUPS if loc[name] in f}
        faults = []
        if loc["faults"] in f:
            faults = _fault_log(f[loc["faults"]])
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
    if rec.attrs.get("recovered") and state != "complete":
        meta["end_reason"] = (f"recovered an unfinished recording: {rec.time.size} samples, "
                              f"marked incomplete ({rec.attrs['recovered']})")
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
