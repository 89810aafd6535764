"""The NeXus layout of a labqc trace file (format version 2), and where version 1 kept things.

Version 2 (``docs/trace-format.md``) is a NeXus file: ``/`` is an ``NXroot`` whose default
``NXentry`` (``/entry``) holds the samples as an ``NXdata`` group (``@signal = "position"``,
``@axes = "time"``), the rig in an ``NXinstrument`` (the laser sensor as an ``NXdetector``,
the launcher and the calibration as ``NXnote``), the specimen in an ``NXsample``, the operator
in an ``NXuser``, the simulated truth (simulated rigs only) in an ``NXnote`` and the fault log
as a field of the entry. labqc's own bookkeeping (status, counts, provenance) stays in root
attributes, as in version 1, where the crash-tolerant writer can give them their final value
in place.

Everything here runs before the writer switches the file to SWMR mode (nothing is created
afterwards); text fields are fixed-length UTF-8, so nothing lands in HDF5's global heap.

Units: every dataset that has one carries a ``units`` attribute; a numeric *attribute* with a
unit gets a sibling attribute ``<name>_units`` (NeXus' convention for attributes, which cannot
carry attributes themselves), e.g. ``sample_rate_Hz_units = "Hz"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["V1_PATHS", "V2_PATHS", "paths_for", "ATTR_UNITS", "NX_ROOT_ATTRS",
           "NX_DEFINITIONS_CHECKED", "COMPRESSION", "shot_chunk", "create_tree",
           "add_attr_units", "declare_end_time", "write_end_time"]

#: Where version 1 kept each item (HDF5 path without the leading ``/``).
V1_PATHS: dict[str, str] = {
    "time": "time", "position": "position", "valid": "valid",
    "raw/distance": "raw/distance", "raw/counter": "raw/counter",
    "raw/timestamp": "raw/timestamp", "faults": "faults",
    "sensor": "sensor", "calibration": "calibration", "launcher": "launcher",
    "simulation": "simulation",
}

#: Where version 2 keeps them.
V2_PATHS: dict[str, str] = {
    "time": "entry/data/time", "position": "entry/data/position",
    "valid": "entry/data/valid", "raw/distance": "entry/data/raw_distance",
    "raw/counter": "entry/data/raw_counter", "raw/timestamp": "entry/data/raw_timestamp",
    "faults": "entry/faults",
    "sensor": "entry/instrument/sensor", "calibration": "entry/instrument/calibration",
    "launcher": "entry/instrument/launcher", "simulation": "entry/simulation",
}

#: The NeXus definitions (NXDL) release the layout was validated against with punx.
NX_DEFINITIONS_CHECKED = "v2018.5"

#: HDF5 filter of the sample datasets: deflate (gzip, which every HDF5 tool reads; lzf is
#: h5py-only) level 4 after byte shuffling.
COMPRESSION: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


def paths_for(version: int) -> dict[str, str]:
    """HDF5 paths of the trace items in a file of format ``version`` (1 or 2)."""
    return V1_PATHS if version < 2 else V2_PATHS


#: Units of numeric attributes, by group (None: the root), written as ``<name>_units``.
ATTR_UNITS: dict[str | None, dict[str, str]] = {
    None: {"sample_rate_Hz": "Hz"},
    "sensor": {"measuring_range_m": "m", "measrate_Hz": "Hz", "baudrate": "bit/s"},
    "simulation": {
        "M": "kg", "R": "m", "V": "m/s", "V_launch": "m/s", "a_max": "m/s2", "friction": "N",
        "t_a": "s", "t_contact": "s", "t_contact_start": "s", "t_fire_sensor_s": "s",
        "t_u": "s", "u_max": "m", "v_final": "m/s", "x_surface": "m", "solver_tol": "1",
    },
}

#: NeXus' own root attributes (the NXroot bookkeeping; not labqc's).
NX_ROOT_ATTRS = ("NX_class", "default", "file_name", "file_time", "creator", "HDF5_Version",
                 "h5py_version")


def _text(group, name: str, value: str, **attrs) -> None:
    """A scalar fixed-length UTF-8 text field (not in the global heap)."""
    import h5py

    b = str(value).encode()
    dt = h5py.string_dtype("utf-8", max(len(b), 1))
    d = group.create_dataset(name, data=np.array(b, dtype=dt), dtype=dt)
    d.attrs.update(attrs)


def _number(group, name: str, value: Any, units: str, **attrs) -> None:
    """A scalar float64 field with its ``units``; skipped when the value is not a number."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return
    d = group.create_dataset(name, data=float(value), dtype="f8")
    d.attrs["units"] = units
    d.attrs.update(attrs)


def _nx(group, nx_class: str):
    group.attrs["NX_class"] = nx_class
    return group


def add_attr_units(obj, group: str | None, names) -> None:
    """Give each numeric attribute of ``obj`` listed in :data:`ATTR_UNITS` its
    ``<name>_units`` attribute."""
    table = ATTR_UNITS.get(group, {})
    for name in names:
        if name in table and f"{name}_units" not in obj.attrs:
            obj.attrs[f"{name}_units"] = table[name]


def shot_chunk(sample_rate: float, settings: dict[str, Any] | None) -> int:
    """HDF5 chunk length [samples] while recording: about one shot, ``rate * (pretrigger_s
    + post_rebound_s + 0.25 s)`` (the pre-trigger buffer, flight and contact, the rest after
    the rebound), rounded up to 256 samples, within 256..4096.

    The upper bound keeps the free space the writer must hold back to finish the file (two
    chunks of every dataset) small on a small disk; the finished file is repacked with one
    chunk of the whole record anyway (:mod:`labqc.io.repack`)."""
    s = settings if isinstance(settings, dict) else {}
    try:
        span = float(s.get("pretrigger_s", 0.2)) + float(s.get("post_rebound_s", 0.15)) + 0.25
        n = float(sample_rate) * span
    except (TypeError, ValueError):
        n = math.nan
    if not math.isfinite(n) or n <= 0:
        return 4096
    return int(min(4096, max(256, 256 * math.ceil(n / 256))))


def _specimen_facts(groups: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The specimen's thickness/radius/nu/base: the rig file's, else the simulated one's."""
    cal = groups.get("calibration", {}) or {}
    rig = cal.get("rig") if isinstance(cal.get("rig"), dict) else {}
    sp = rig.get("specimen") if isinstance(rig.get("specimen"), dict) else None
    if sp:
        return {"thickness": sp.get("thickness_m"), "radius": sp.get("radius_m"),
                "nu": sp.get("nu"), "base": sp.get("base")}
    sim = groups.get("simulation", {}) or {}
    sp = sim.get("specimen") if isinstance(sim.get("specimen"), dict) else None
    return dict(sp) if sp else {}


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def create_tree(f, *, file_name: str, created: str, root: dict[str, Any],
                groups: dict[str, dict[str, Any]], version: str) -> dict[str, Any]:
    """Create the NeXus groups and the fixed fields of a version-2 trace file.

    Parameters
    ----------
    f : h5py.File
        The new file (not yet in SWMR mode).
    file_name : str
        The trace's final file name (``NXroot@file_name``).
    created : str
        ISO 8601 UTC creation time (``file_time``, ``/entry/start_time``).
    root : dict
        The labqc root attributes (specimen_id, lot_id, operator, kind, acquisition_id...).
    groups : dict of dict
        Attributes of the sensor, calibration, launcher, simulation groups (as in version 1).
    version : str
        labqc version (``program_name@version``).

    Returns
    -------
    dict
        ``{"entry", "data", and each group name in groups: h5py.Group}`` where the writer
        puts the datasets and the group attributes.
    """
    import h5py

    f.attrs.update({"NX_class": "NXroot", "default": "entry", "file_name": file_name,
                    "file_time": created, "creator": f"labqc {version}",
                    "HDF5_Version": h5py.version.hdf5_version,
                    "h5py_version": h5py.version.version})
    entry = _nx(f.create_group("entry"), "NXentry")
    entry.attrs["default"] = "data"
    specimen = str(root.get("specimen_id") or "")
    kind = str(root.get("kind") or "acquisition")
    _text(entry, "title", f"labqc {kind}" + (f" of specimen {specimen}" if specimen else ""))
    _text(entry, "start_time", created)
    if root.get("acquisition_id"):
        _text(entry, "entry_identifier", str(root["acquisition_id"]))
    if root.get("lot_id"):
        _text(entry, "collection_identifier", str(root["lot_id"]))
    _text(entry, "program_name", "labqc", version=version)
    data = _nx(entry.create_group("data"), "NXdata")
    data.attrs.update({"signal": "position", "axes": "time", "time_indices": 0})
    out: dict[str, Any] = {"entry": entry, "data": data}

    instrument = _nx(entry.create_group("instrument"), "NXinstrument")
    cal = groups.get("calibration", {}) or {}
    rig = cal.get("rig") if isinstance(cal.get("rig"), dict) else {}
    rig_name = (rig.get("rig") or {}).get("name") if isinstance(rig.get("rig"), dict) else None
    _text(instrument, "name", f"labqc impact rig {rig_name}" if rig_name else
          "labqc impact rig")

    s = groups.get("sensor", {}) or {}
    sensor = _nx(instrument.create_group("sensor"), "NXdetector")
    _text(sensor, "description", "laser triangulation displacement sensor (sled position)")
    _text(sensor, "type", "laser triangulation")
    if s.get("model"):
        _text(sensor, "model", s["model"])
    if s.get("serial"):
        _text(sensor, "serial_number", s["serial"])
    _number(sensor, "measuring_range", s.get("measuring_range_m"), "m")
    _number(sensor, "measuring_rate", s.get("measrate_Hz", root.get("sample_rate_Hz")), "Hz")
    out["sensor"] = sensor

    launcher = _nx(instrument.create_group("launcher"), "NXnote")
    _text(launcher, "description", "launcher that fires the sled (its *IDN? answer in "
                                   "@idn, JSON)")
    out["launcher"] = launcher

    calib = _nx(instrument.create_group("calibration"), "NXnote")
    _text(calib, "description", "rig calibration: the rig file (TOML) in data, "
                                "x = sign*scale*d + offset")
    if cal.get("rig_toml"):
        _text(calib, "type", "application/toml")
        _text(calib, "data", cal["rig_toml"])
    if cal.get("source"):
        _text(calib, "file_name", cal["source"])
    out["calibration"] = calib

    sample = _nx(entry.create_group("sample"), "NXsample")
    _text(sample, "name", specimen)
    if root.get("lot_id"):
        _text(sample, "lot_id", str(root["lot_id"]))
    sp = _specimen_facts(groups)
    if _finite(sp.get("thickness")):
        _number(sample, "thickness", sp["thickness"], "m")
    if _finite(sp.get("radius")):
        _number(sample, "radius", sp["radius"], "m")
    if _finite(sp.get("nu")):
        _number(sample, "poisson_ratio", sp["nu"], "1")
    if sp.get("base"):
        _text(sample, "base_condition", str(sp["base"]))

    if root.get("operator"):
        user = _nx(entry.create_group("user"), "NXuser")
        _text(user, "name", str(root["operator"]))
        _text(user, "role", "operator")

    if "simulation" in groups:
        sim = _nx(entry.create_group("simulation"), "NXnote")
        _text(sim, "description", "simulated rig: the ground truth of the shot (attributes, "
                                  "SI; JSON ones as in docs/trace-format.md)")
        out["simulation"] = sim
    return out


def declare_end_time(entry) -> None:
    """``/entry/end_time``: fixed-length text, written in place when the file is finished."""
    import h5py

    dt = h5py.string_dtype("utf-8", 32)
    entry.create_dataset("end_time", data=np.array(b"", dtype=dt), dtype=dt)


def write_end_time(f, value: str) -> None:
    """Give ``/entry/end_time`` its value (in place, SWMR-safe); no-op without it."""
    d = f.get("entry/end_time")
    if d is not None:
        d[()] = np.array(value.encode()[:d.dtype.itemsize], dtype=d.dtype)
