"""``labqc qc`` (batch QC of a lot) and ``labqc demo`` (simulated rig -> lot -> QC)."""

from __future__ import annotations

import json
from typing import Annotated

import typer
import typer.core
import typer.main

from labqc._json import to_jsonable
from labqc.cli.common import check_out_file, clean_errors, is_quiet, with_log_options


@clean_errors
def qc_cmd(
    lot_dir: Annotated[str, typer.Argument(
        help="lot folder: one trace file (.h5, .hdf5, .csv) per impact, optional lot.toml")],
    spec: Annotated[str, typer.Option(
        "--spec", help="product spec (TOML), e.g. calibration/specs/sylomer-sr110d.toml")],
    out: Annotated[str | None, typer.Option(
        "--out", help="PDF report (default reports/<product>-<lot>.pdf); the JSON results and "
                      "the CSV table go beside it")] = None,
    workers: Annotated[int | None, typer.Option(
        help="local worker processes (default: all CPUs; 1 = in this process)")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (needs labqc[dist])")] = None,
    rig: Annotated[str | None, typer.Option(
        "--rig", help="rig calibration file for every trace (needed for CSV traces; default: "
                      "the calibration stored in each .h5 trace)")] = None,
    register: Annotated[str, typer.Option(
        help="lot register (JSON lines) for the control charts: 'default' = "
             "register-<product>.jsonl beside the report, 'none' = no history, or a file")
    ] = "default",
    register_incomplete: Annotated[bool, typer.Option(
        "--register-incomplete", help="enter the lot into the register even when its verdict "
                                      "is INCOMPLETE (default: only PASS and FAIL lots)")] = False,
    refine: Annotated[bool | None, typer.Option(
        "--refine/--no-refine", help="full-trace refinement of the identification "
                                     "(default: as the spec says)")] = None,
    lot: Annotated[str | None, typer.Option(
        help="lot ID (default: lot.toml, the traces' lot_id, else the folder name)")] = None,
    operator: Annotated[str | None, typer.Option(
        help="operator name (default: lot.toml or the traces)")] = None,
    pdf: Annotated[bool, typer.Option("--pdf/--no-pdf", help="write the PDF report")] = True,
    strict: Annotated[bool, typer.Option(
        "--strict", help="exit status by verdict: 0 PASS, 3 FAIL, 4 INCOMPLETE (for scripts; "
                         "without it 0 whatever the verdict)")] = False,
    quiet: Annotated[bool, typer.Option(help="no progress display")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Batch QC of a lot: analyse every trace, identify as the spec asks, verdict, report.

    Exit status 0 (the lot was evaluated), 1 bad input; with --strict 3 for a FAIL and 4
    for an INCOMPLETE verdict.

    labqc qc baseline REGISTER [--lots A..B | --first N] freezes the control charts' Phase I
    baseline from chosen lots of a register (see labqc qc baseline --help)."""
    if scheduler is not None:  # before the heavy imports and the lot's hashing: fails in < 5 s
        from labqc.runner import _check_reachable

        _check_reachable(scheduler)
    from labqc.qc import run_qc
    from labqc.qc.console import progress_printer, qc_text

    if out is not None:
        check_out_file(out, "--out")  # before the lot is analysed, not after
    show, done = progress_printer(not (quiet or as_json))
    try:
        res = run_qc(lot_dir, spec, out=out, register=register, pdf=pdf, rig=rig,
                     register_incomplete=register_incomplete,
                     workers=workers, scheduler=scheduler, refine=refine, lot_id=lot,
                     operator=operator, progress=show)
    finally:
        done()
    if as_json:
        typer.echo(json.dumps(to_jsonable(res.summary())))
    else:
        typer.echo(qc_text(res))
    if strict and res.verdict in QC_EXIT:
        raise typer.Exit(QC_EXIT[res.verdict])


#: ``labqc qc --strict`` exit status per verdict (0 for PASS).
QC_EXIT = {"fail": 3, "incomplete": 4}


@clean_errors
def demo_cmd(
    out: Annotated[str, typer.Option("--out", help="output folder (created)")] = "labqc-demo",
    defect: Annotated[bool, typer.Option(
        "--defect", help="make specimen S2 out of spec: the report then fails the lot")] = False,
    workers: Annotated[int | None, typer.Option(
        help="QC worker processes (default: all CPUs; 1 = in this process)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Simulated rig -> a lot of 3 x 3 impacts -> analysis -> identification -> PDF report."""
    from labqc.qc.console import demo_text
    from labqc.qc.demo import run_demo

    quiet = is_quiet()

    def say(line: str) -> None:  # stage lines: stderr, silenced by -q and by --json
        if not (as_json or quiet):
            typer.echo(line, err=True)

    res = run_demo(out, defect=defect, workers=workers, progress=say)
    if as_json:
        typer.echo(json.dumps(to_jsonable(res.summary())))
        return
    typer.echo(demo_text(res))


@clean_errors
def baseline_cmd(
    register: Annotated[str, typer.Argument(
        help="the lot register (JSON lines), e.g. "
                                 "reports/register-SR110D.jsonl")],
    lots: Annotated[str | None, typer.Option(
        "--lots", help="lots A..B (inclusive, in register order), e.g. --lots 2026-101..2026-120")
    ] = None,
    first: Annotated[int | None, typer.Option(
        "--first", help="the first N lots of the register")] = None,
    product: Annotated[str | None, typer.Option(
        "--product", help="product code (needed when the register holds several products)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the baseline as JSON")] = False,
) -> None:
    """Freeze the Phase I baseline of the control charts from chosen lots of a register.

    Every later (and earlier) lot of the product is then judged against the baseline's centre
    line and within-lot sigma, not against limits that move with each lot. Default: all the
    product's lots. The baseline is stored in the register (it replaces an earlier one);
    without this command labqc freezes the first 20 lots by itself."""
    from labqc.qc.register import baseline_words, freeze_baseline
    from labqc.qc.result import display
    from labqc.qc.spec import MEASURED_QUANTITIES

    base = freeze_baseline(register, product=product, lots=lots, first=first)
    if as_json:
        typer.echo(json.dumps(to_jsonable(base)))
        return
    lines = [f"product    {base['product']}: {baseline_words(base)}",
             f"register   {register}"]
    for q, b in base["quantities"].items():
        unit = MEASURED_QUANTITIES.get(q, ("",))[0]
        lines.append(f"  {q:<16} {b['kind']:<6} centre {display(b['center'], unit)}, sigma "
                     f"{display(b['sigma'], unit)} ({b['n_obs']} values, {b['n_lots']} lots)")
    typer.echo("\n".join(lines))


class _QcCommand(typer.core.TyperCommand):
    """``labqc qc LOT_DIR ...`` that also dispatches ``labqc qc baseline REGISTER ...``."""

    def make_context(self, info_name, args, parent=None, **extra):
        if args and args[0] == "baseline":
            sub = typer.main.get_command(_baseline_app)
            return sub.make_context(f"{info_name} baseline", list(args[1:]), parent=parent,
                                    **extra)
        return super().make_context(info_name, args, parent=parent, **extra)


_baseline_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False,
                            rich_markup_mode=None)
# its own app (dispatched by _QcCommand), so add_log_options on the main app does not reach it
_baseline_app.command("baseline")(with_log_options(baseline_cmd))


def register(app: typer.Typer) -> None:
    """Add ``qc`` (with ``qc baseline``) and ``demo`` to the command line."""
    app.command("qc", cls=_QcCommand)(qc_cmd)
    app.command("demo")(demo_cmd)
