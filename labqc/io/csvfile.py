"""Trace CSV export and import.

A labqc CSV trace has a header row with the columns ``time_s,position_m`` (and optionally
``valid``, 1/0). Lines starting with ``#`` are comments; labqc writes ``# labqc-trace csv
format_version 1`` and ``# meta: {json}`` there. Position increases toward the specimen.

Other units are read from the header (``time_ms``, ``time_us``, ``position_mm``,
``position_um``) or given as options; columns can be chosen by name.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.trace import Trace

__all__ = ["read_trace_csv", "write_trace_csv", "TIME_UNITS", "POSITION_UNITS"]

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
POSITION_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}


def write_trace_csv(trace: Trace, path, *, meta: bool = True) -> Path:
    """Write ``time_s,position_m,valid`` (invalid positions as ``nan``) with a comment header.

    Numbers are written with 17 significant digits, so reading the file back gives the same
    floats.
    """
    path = Path(path)
    lines = ["# labqc-trace csv format_version 1"]
    if meta and trace.meta:
        from labqc.io.h5 import _jsonable

        lines.append("# meta: " + json.dumps(_jsonable(trace.meta), separators=(",", ":")))
    lines.append("time_s,position_m,valid")
    x = np.where(trace.valid, trace.x, np.nan)
    body = io.StringIO()
    np.savetxt(body, np.column_stack((trace.t, x, trace.valid.astype(int))),
               fmt=("%.17g", "%.17g", "%d"), delimiter=",")
    try:
        path.write_text("\n".join(lines) + "\n" + body.getvalue())
    except OSError as exc:
        raise LabqcError(f"cannot write {path}: {exc.strerror}") from None
    return path


def read_csv_rows(path, *, delimiter: str = ",", what: str = "file", strict_meta: bool = True
                  ) -> tuple[list[str] | None, list[tuple[int, list[str]]], dict[str, Any], bool]:
    """The lines of a labqc CSV file: (header cells, [(line number, cells)], meta, whether
    the file ends with a newline: a last line without one may be cut short).

    Blank lines and ``#`` comments are skipped; a ``# meta: {json}`` comment gives the
    metadata (malformed: an error, or ignored with ``strict_meta=False``); the first other
    line is the header. Shared by the trace and the auxiliary-record readers, which check
    columns and numbers themselves. ``what`` names the file in the messages.
    """
    path = Path(path)
    try:
        # utf-8-sig: spreadsheet exports start with a byte-order mark, which is no header text
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise LabqcError(f"{what} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LabqcError(f"cannot read {path}: {exc}") from None
    meta: dict[str, Any] = {}
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if s.startswith("# meta:"):
                try:
                    meta = json.loads(s[len("# meta:"):])
                except ValueError:
                    if strict_meta:
                        raise LabqcError(f"{path}:{lineno}: the '# meta:' line is not "
                                         "JSON") from None
                    meta = {}
            continue
        cells = [c.strip() for c in s.split(delimiter)]
        if header is None:
            header = cells
        else:
            rows.append((lineno, cells))
    return header, rows, meta, text.endswith("\n")


def _unit_from_name(name: str, prefix: str, units: dict[str, float]) -> str | None:
    n = name.strip().lower()
    if n.startswith(prefix + "_") and n[len(prefix) + 1:] in units:
        return n[len(prefix) + 1:]
    return None


def read_trace_csv(path, *, time_column: str | None = None, position_column: str | None = None,
                   time_unit: str | None = None, position_unit: str | None = None,
                   delimiter: str = ",") -> Trace:
    """Read a CSV trace.

    Parameters
    ----------
    path : str or Path
    time_column, position_column : str, optional
        Column names; default: the first header starting with ``time`` / ``position``.
    time_unit : {"s", "ms", "us"}, optional
        Default: from the header (``time_ms``...), else seconds.
    position_unit : {"m", "mm", "um"}, optional
        Default: from the header (``position_mm``...), else metres.
    delimiter : str
        Column separator.

    Raises
    ------
    LabqcError
        Missing columns, unknown units, non-numeric cells (with the line number), or a
        time column that is not strictly increasing.
    """
    path = Path(path)
    header, rows, meta, ends_with_newline = read_csv_rows(path, delimiter=delimiter,
                                                          what="trace file")
    if header is None:
        raise LabqcError(f"{path}: no header row; expected columns time_s,position_m")
    low = [h.lower() for h in header]

    def pick(col, prefix):
        if col is not None:
            if col.lower() not in low:
                raise LabqcError(f"{path}: no column {col!r}; columns: {', '.join(header)}")
            return low.index(col.lower())
        for i, h in enumerate(low):
            if h == prefix or h.startswith(prefix + "_"):
                return i
        raise LabqcError(f"{path}: no {prefix} column; expected columns time_s,position_m "
                         f"(found {', '.join(header)})")

    it, ix = pick(time_column, "time"), pick(position_column, "position")
    iv = low.index("valid") if "valid" in low else None
    tu = time_unit or _unit_from_name(header[it], "time", TIME_UNITS) or "s"
    pu = position_unit or _unit_from_name(header[ix], "position", POSITION_UNITS) or "m"
    if tu not in TIME_UNITS:
        raise LabqcError(f"time unit {tu!r} not known; allowed: {', '.join(TIME_UNITS)}")
    if pu not in POSITION_UNITS:
        raise LabqcError(f"position unit {pu!r} not known; allowed: {', '.join(POSITION_UNITS)}")
    n = len(rows)
    t = np.empty(n)
    x = np.empty(n)
    valid = np.ones(n, dtype=bool)
    for k, (lineno, cells) in enumerate(rows):
        try:
            t[k] = float(cells[it])
            cell = cells[ix]
            x[k] = float(cell) if cell else np.nan
            if iv is not None:
                valid[k] = cells[iv] not in ("0", "false", "False", "")
        except (ValueError, IndexError):
            last = k == n - 1 and not ends_with_newline
            raise LabqcError(f"{path}:{lineno}: not a number in {header[it]!r} or "
                             f"{header[ix]!r}: {delimiter.join(cells)!r}"
                             + ("; it is the last line and the file does not end with a "
                                "newline: the file looks truncated (incomplete write?)"
                                if last else "")) from None
    meta = dict(meta)
    meta.update({"source": str(path), "csv_units": {"time": tu, "position": pu}})
    try:
        return Trace.from_arrays(t * TIME_UNITS[tu], x * POSITION_UNITS[pu], valid=valid,
                                 meta=meta)
    except LabqcError as exc:
        raise LabqcError(f"{path}: {exc}") from None
