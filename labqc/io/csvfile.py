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
import re
import warnings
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


def _meta_comment(line: str, meta: dict[str, Any], where: str, strict: bool
                  ) -> dict[str, Any]:
    """``meta`` updated by a comment line: a ``# meta: {json}`` line replaces it (malformed:
    an error naming ``where``, or ``{}`` when not ``strict``); other comments leave it."""
    if not line.startswith("# meta:"):
        return meta
    try:
        return json.loads(line[len("# meta:"):])
    except ValueError:
        if strict:
            raise LabqcError(f"{where}: the '# meta:' line is not JSON") from None
        return {}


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
            meta = _meta_comment(s, meta, f"{path}:{lineno}", strict_meta)
            continue
        cells = [c.strip() for c in s.split(delimiter)]
        if header is None:
            header = cells
        else:
            rows.append((lineno, cells))
    return header, rows, meta, text.endswith("\n")


#: Largest header block (comments, meta, header row) the fast reader scans [lines].
_HEAD_LINES = 1000
#: A line whose first non-blank character is not '#' but which holds one later.
_MIDLINE_HASH = re.compile(rb"(?m)^[ \t]*[^#\s][^\n]*#")


def _read_columns_fast(path: Path, delimiter: str):
    """The numeric columns of a clean CSV trace by pandas' C parser: ``(header, {column
    index: float array}, meta)``, or None whenever the file is anything but plain numbers
    below one header (a non-numeric or empty cell, a short or long row, no pandas): the
    line-by-line reader then gives the exact message with the line number. Same floats as
    ``float(cell)`` (round-trip parsing). Comments below the header are skipped."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        return None
    meta: dict[str, Any] = {}
    header = None
    try:
        with open(path, encoding="utf-8-sig") as f:
            for lineno, line in enumerate(f, start=1):
                if lineno > _HEAD_LINES:
                    return None
                s = line.strip()
                if not s:
                    continue
                if s.startswith("#"):
                    try:
                        meta = _meta_comment(s, meta, "", True)
                    except LabqcError:
                        return None  # the line-by-line reader names the line
                    continue
                header = [c.strip() for c in s.split(delimiter)]
                break
    except (OSError, UnicodeDecodeError):
        return None  # the slow reader gives the message
    if header is None:
        return None
    try:  # '#' starts a comment only at the start of a line; pandas would cut a cell there
        if _MIDLINE_HASH.search(path.read_bytes()):
            return None
    except OSError:
        return None
    # pandas 3 parses round-trip by default (and deprecates the option); pandas 2 needs it
    exact = {"float_precision": "round_trip"} if pd.__version__.startswith("2.") else {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a ragged row warns: the line reader decides
            frame = pd.read_csv(path, sep=delimiter, header=None, skiprows=lineno,
                                engine="c", comment="#", skip_blank_lines=True,
                                keep_default_na=False, na_values=["nan", "NaN", "-nan"],
                                skipinitialspace=True,
                                encoding="utf-8-sig", names=range(len(header)),
                                index_col=False, **exact)
    except (Warning, ValueError, OSError, UnicodeDecodeError, pd.errors.ParserError):
        return None
    columns = {}
    for k in range(len(header)):
        col = frame[k]
        if col.dtype.kind not in "fi":
            return None
        columns[k] = col.to_numpy(dtype=float)
    return header, columns, meta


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
    fast = _read_columns_fast(path, delimiter)
    if fast is not None:
        header, columns, meta = fast
        rows: list[tuple[int, list[str]]] = []
        ends_with_newline = True
    else:
        header, rows, meta, ends_with_newline = read_csv_rows(path, delimiter=delimiter,
                                                              what="trace file")
        columns = None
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
    if columns is not None:
        t, x = columns[it], columns[ix]
        valid = np.ones(t.size, dtype=bool) if iv is None else columns[iv] != 0
        rows = []
    else:
        t = np.empty(len(rows))
        x = np.empty(len(rows))
        valid = np.ones(len(rows), dtype=bool)
    n = len(rows)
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
    back = np.flatnonzero(~(np.diff(t) > 0)) if np.all(np.isfinite(t)) else ()
    if len(back):  # name the line (the fast reader kept no line numbers: ask the slow one)
        k = int(back[0]) + 1
        lines = rows or read_csv_rows(path, delimiter=delimiter, what="trace file")[1]
        raise LabqcError(f"{path}:{lines[k][0]}: time {t[k]:.9g} does not follow "
                         f"{t[k - 1]:.9g} on the line before; times must increase strictly")
    meta = dict(meta)
    meta.update({"source": str(path), "csv_units": {"time": tu, "position": pu}})
    try:
        return Trace.from_arrays(t * TIME_UNITS[tu], x * POSITION_UNITS[pu], valid=valid,
                                 meta=meta)
    except LabqcError as exc:
        raise LabqcError(f"{path}: {exc}") from None
