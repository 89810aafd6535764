"""A trace file as a table for spreadsheets and pandas: CSV and Parquet.

``pandas.read_hdf`` reads PyTables files only, not a labqc (h5py/NeXus) trace, so
``labqc export TRACE --csv OUT.csv`` / ``--parquet OUT.parquet`` write the samples as a
table: one row per sample, one column per dataset, the unit in the column name
(``time_s``, ``position_m``, ``raw_distance_counts``, ...).

CSV: comma separated, one header row and nothing else (no comment lines, which a spreadsheet
would show as data), ``CRLF`` line ends (RFC 4180), numbers as the shortest decimal that
reads back as the same float64 (exact round trip), an invalid sample's position as an empty
cell (a spreadsheet leaves it blank,
pandas reads NaN). ``labqc analyse OUT.csv --rig RIG`` reads it back.

Parquet (needs ``pyarrow``: ``pip install labqc[parquet]``): the same columns with their types
(float64, bool, uint32); each field's metadata holds ``units`` and ``description``, the
schema metadata ``labqc`` the file's root attributes and groups as JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labqc._json import to_jsonable
from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path
from labqc.io.h5 import read_record_h5

__all__ = ["TraceTable", "COLUMNS", "trace_table", "export_csv", "export_parquet",
           "require_pyarrow"]

#: (record key, column name, units, description), in column order; raw columns only when
#: the file holds them.
COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("time", "time_s", "s", "time since the first measurement after FIRE"),
    ("position", "position_m", "m", "calibrated sled position (empty/NaN where not valid)"),
    ("valid", "valid", "1", "1 = a real measurement, 0 = a sensor error value"),
    ("distance", "raw_distance_counts", "counts", "raw sensor distance value"),
    ("counter", "raw_counter", "1", "sensor measurement counter"),
    ("timestamp", "raw_timestamp_10us", "10 us", "sensor timestamp, ticks of 10 us"),
)

_BLOCK = 100_000  # rows formatted at a time [rows]


@dataclass(frozen=True, eq=False)
class TraceTable:
    """The samples of a trace file as named columns.

    Attributes
    ----------
    columns : dict of str to ndarray
        Column name -> values, in :data:`COLUMNS` order (time [s], position [m], ...).
    units, descriptions : dict of str to str
        Per column.
    meta : dict
        The file's root attributes and groups (JSON-able), ``source`` its path.
    """

    columns: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str]
    meta: dict[str, Any]

    @property
    def n(self) -> int:
        """Rows (samples)."""
        return int(next(iter(self.columns.values())).size)


def trace_table(path) -> TraceTable:
    """Read a labqc trace file (``.h5``/``.hdf5``, format version 1 or 2) as a table.

    Every sample is kept, valid or not, and a file that did not finish is read as it is
    (``meta["status"]`` says so).

    Raises
    ------
    LabqcError
        The file is no readable labqc trace.
    """
    p = Path(path)
    if p.suffix.lower() not in (".h5", ".hdf5"):
        raise LabqcError(f"{p}: export reads labqc trace files (.h5, .hdf5); "
                         f"got {p.suffix or 'no extension'!r}")
    rec = read_record_h5(p)
    values = {"time": rec.time, "position": np.where(rec.valid, rec.position, np.nan),
              "valid": rec.valid.astype(np.uint8), **rec.raw}
    cols, units, desc = {}, {}, {}
    for key, name, unit, text in COLUMNS:
        if key in values:
            cols[name] = np.asarray(values[key])
            units[name], desc[name] = unit, text
    meta = {**rec.attrs, "events": rec.events, "groups": rec.groups, "faults": rec.faults,
            "source": rec.path, "sha256": rec.sha256}
    return TraceTable(columns=cols, units=units, descriptions=desc,
                      meta=to_jsonable(meta))


def _formatted(a: np.ndarray) -> list[str]:
    """Cells of one column: the shortest decimal that reads back as the same float64
    (``repr``), "" where not finite; integers as such."""
    if a.dtype.kind == "f":
        return [repr(v) if math.isfinite(v) else "" for v in a.tolist()]
    return list(map(str, a.tolist()))


def _table(source) -> TraceTable:
    return source if isinstance(source, TraceTable) else trace_table(source)


def require_pyarrow():
    """The ``pyarrow`` module, or a LabqcError saying how to install it."""
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise LabqcError("Parquet export needs pyarrow, which is not installed: "
                         "pip install 'labqc[parquet]' (or pyarrow); --csv needs nothing "
                         "more") from None
    return pyarrow


def export_csv(source, out) -> Path:
    """Write the samples of a trace file as CSV ``out`` (see the module docstring).

    Parameters
    ----------
    source : str, Path or TraceTable
        The trace file, or its table (:func:`trace_table`).
    out : str or Path
        The CSV file.

    Returns
    -------
    Path
        ``out``, written atomically (a failure leaves no half file).
    """
    table = _table(source)
    names = list(table.columns)
    out = Path(out)
    try:
        with atomic_path(out) as tmp, open(tmp, "w", encoding="ascii", newline="") as fh:
            fh.write(",".join(names) + "\r\n")
            for k in range(0, table.n, _BLOCK):
                cells = [_formatted(table.columns[n][k:k + _BLOCK]) for n in names]
                fh.write("".join(",".join(row) + "\r\n" for row in zip(*cells)))
    except OSError as exc:
        raise LabqcError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out


def export_parquet(source, out) -> Path:
    """Write the samples of a trace file as a Parquet file ``out`` (needs pyarrow).

    Parameters
    ----------
    source : str, Path or TraceTable
        The trace file, or its table (:func:`trace_table`).
    out : str or Path
        The Parquet file.

    Returns
    -------
    Path
        ``out``, written atomically.

    Raises
    ------
    LabqcError
        pyarrow is not installed (``pip install labqc[parquet]``), or ``out`` cannot be
        written.
    """
    pa = require_pyarrow()
    import pyarrow.parquet as pq

    table = _table(source)
    fields, arrays = [], []
    for name, a in table.columns.items():
        a = a.astype(bool) if name == "valid" else a
        arr = pa.array(a)
        fields.append(pa.field(name, arr.type, metadata={
            "units": table.units[name], "description": table.descriptions[name]}))
        arrays.append(arr)
    schema = pa.schema(fields, metadata={"labqc": json.dumps(table.meta)})
    out = Path(out)
    try:
        with atomic_path(out) as tmp:
            pq.write_table(pa.Table.from_arrays(arrays, schema=schema), tmp)
    except OSError as exc:
        raise LabqcError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out
