"""``labqc export``: a trace file as CSV (spreadsheets) or Parquet (pandas, Arrow)."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from labqc.cli.common import check_out_file, clean_errors, log


@clean_errors
def export_cmd(
    trace: Annotated[str, typer.Argument(help="labqc trace file (.h5, .hdf5)")],
    csv: Annotated[str | None, typer.Option(
        "--csv", help="write the samples as CSV: one header row, units in the column names "
                      "(time_s, position_m, ...), empty cell where a sample is invalid")] = None,
    parquet: Annotated[str | None, typer.Option(
        "--parquet", help="write the samples as Parquet (needs pyarrow: "
                          "pip install 'labqc[parquet]'); units in the field metadata")] = None,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="replace an existing output file")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Export the samples of a trace file for spreadsheets and pandas.

    pandas.read_hdf cannot read labqc's HDF5/NeXus traces (it reads PyTables files only):
    read the export with pandas.read_csv or pandas.read_parquet instead."""
    from pathlib import Path

    if not csv and not parquet:
        raise ValueError("give --csv FILE and/or --parquet FILE")
    outs = [("--csv", csv), ("--parquet", parquet)]
    for option, out in outs:
        if out is None:
            continue
        check_out_file(out, option)
        if Path(out).resolve() == Path(trace).resolve():
            raise ValueError(f"{option} {out} is the trace file itself")
        if Path(out).exists() and not overwrite:
            raise ValueError(f"{option} {out} exists (--overwrite to replace it)")
    if csv and parquet and Path(csv).resolve() == Path(parquet).resolve():
        raise ValueError("--csv and --parquet name the same file")
    from labqc.io.export import export_csv, export_parquet, require_pyarrow, trace_table

    if parquet:
        require_pyarrow()  # before any work
    table = trace_table(trace)
    written = []
    if csv:
        written.append(str(export_csv(table, csv)))
    if parquet:
        written.append(str(export_parquet(table, parquet)))
    if as_json:
        typer.echo(json.dumps({"trace": trace, "written": written, "rows": table.n,
                               "columns": {n: table.units[n] for n in table.columns},
                               "status": table.meta.get("status")}))
        return
    cols = ", ".join(table.columns)
    for path in written:
        typer.echo(f"wrote {path}: {table.n} rows ({cols})")
    status = table.meta.get("status")
    if status != "complete":
        log.warning(f"{trace} is not a complete recording (status {status!r}); all its "
                    f"samples were exported")


def register(app: typer.Typer) -> None:
    """Add ``export`` to the command line."""
    app.command("export")(export_cmd)
