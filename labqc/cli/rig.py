"""``labqc rig``: one warm process runs a lot at the rig, each shot's verdict after the rebound."""

from __future__ import annotations

from typing import Annotated

import typer

from labqc.cli.common import _progress_printer, check_numbers, clean_errors


@clean_errors
def rig_cmd(
    port: Annotated[str, typer.Option(
        "--port", help="laser sensor port: /dev/ttyUSB0, sim://laser?OPTIONS")],
    rig: Annotated[str, typer.Option("--rig", help="rig calibration file (TOML)")],
    spec: Annotated[str, typer.Option(
        "--spec", help="product spec (TOML), e.g. calibration/specs/sylomer-sr110d.toml")],
    lot_dir: Annotated[str, typer.Option(
        "--lot-dir", help="lot folder: the traces <specimen>_<n>.h5, rig-session.json "
                          "(the lot state: run again to resume) and excluded/")],
    plan: Annotated[str | None, typer.Option(
        "--plan", help="plan file (TOML: lot, operator, specimens, shots_per_specimen): no "
                       "questions; without it the operator is asked before every shot")] = None,
    lot: Annotated[str | None, typer.Option(
        help="lot ID (interactive mode; default: the lot folder's name)")] = None,
    operator: Annotated[str, typer.Option(help="operator name (interactive mode)")] = "",
    specimens: Annotated[str | None, typer.Option(
        help="specimen IDs, comma separated (interactive mode; default S1..Sn from the "
             "spec's sampling)")] = None,
    shots: Annotated[int | None, typer.Option(
        help="shots per specimen (interactive mode; default: the spec's impacts per "
             "specimen)")] = None,
    launcher: Annotated[str, typer.Option(
        help="launcher port; 'auto' pairs sim:// ports")] = "auto",
    refine: Annotated[bool | None, typer.Option(
        "--refine/--no-refine", help="full-trace refinement (in a background process; "
                                     "default: as the spec says)")] = None,
    plot: Annotated[bool, typer.Option(
        "--plot", help="a PNG per shot (<file>.rig.png): u, v, a against the specimen's "
                       "earlier shots with the spec's bands")] = False,
    pretrigger: Annotated[float, typer.Option(help="pre-trigger buffer [s]")] = 0.2,
    timeout: Annotated[float, typer.Option(help="longest recording after FIRE [s]")] = 3.0,
    post: Annotated[float, typer.Option(help="recording after the rebound [s]")] = 0.15,
    quiet: Annotated[bool, typer.Option(help="no status lines or live display")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="one JSON object per line: per shot, per refinement, and the lot")
    ] = False,
) -> None:
    """Run a lot at the rig: per shot fire, record, analyse, identify, verify, check the
    spec's bands and print the verdict; finally the lot verdict as labqc qc gives it.

    Exit status 0 (the session ran, whatever the verdicts), 1 bad input, 130 Ctrl-C (143
    SIGTERM, 129 SIGHUP during a shot; the lot state is kept: run the same command again to
    resume)."""
    import sys
    from pathlib import Path

    from labqc.acquisition import AcquisitionSettings
    from labqc.qc.spec import load_spec
    from labqc.station import RigSession, SessionConfig, interactive_plan, load_plan
    from labqc.station.console import Console

    check_numbers(shots=(None if shots is None else float(shots), 0.0, 1000.0, ""))
    settings = AcquisitionSettings(pretrigger_s=pretrigger, max_duration_s=timeout,
                                   post_rebound_s=post)
    if plan is not None:
        given = [f"--{k}" for k, v in (("lot", lot), ("specimens", specimens),
                                       ("shots", shots)) if v is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: the plan file {plan} says these; give "
                             "either --plan or the options")
        the_plan = load_plan(plan)
    else:
        ids = [s.strip() for s in specimens.split(",") if s.strip()] if specimens else None
        the_plan = interactive_plan(lot or Path(lot_dir).resolve().name, operator, ids, shots,
                                    load_spec(spec).sampling)
    out = Console(as_json=as_json, quiet=quiet, live=lambda: _progress_printer(False))
    session = RigSession(SessionConfig(port=port, rig=rig, spec=spec, lot_dir=Path(lot_dir),
                                       plan=the_plan, launcher=None if launcher == "none"
                                       else launcher, settings=settings, plot=plot,
                                       refine=refine), out)
    try:
        session.run()
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP during a shot
        # SystemExit passes the error wrapper; the session has said what is kept
        sys.exit(128 + int(getattr(exc, "signum", 2)))


def register(app: typer.Typer) -> None:
    """Add ``rig`` to the command line."""
    app.command("rig")(rig_cmd)
