"""The ``labqc`` command line (typer). Commands are thin: they parse, call the library, print.

Heavy modules (numba kernels, matplotlib, h5py) are imported inside the commands so
that ``labqc --help`` answers instantly.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from typing import Annotated, Any

import typer

from labqc._json import to_jsonable  # noqa: F401  (used by every --json command)
from labqc.cli.common import (  # noqa: F401  (labqc.cli.clean_errors etc. stay importable)
    _model_words,
    _ModelHelp,
    _print_shot,
    _progress_printer,
    _refuse_existing,
    _simulation_progress,
    add_log_options,
    check_numbers,
    deprecated_option,
    log,
    renamed_option,
    check_out_file,
    clean_errors,
    parse_params,
)

app = typer.Typer(
    name="labqc",
    help="Viscoelastic characterisation and QC of polymer foams by low-velocity sphere impact.",
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion (bash, zsh, fish, ...)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts carry units like [m]; no markup interpretation
)


def _version_callback(value: bool) -> None:
    if value:
        from labqc._version import __version__

        typer.echo(f"labqc {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version_callback, is_eager=True,
                           help="print the version and exit")
    ] = False,
) -> None:
    """Viscoelastic characterisation and QC of polymer foams by low-velocity sphere impact."""


@app.command(cls=_ModelHelp)
@clean_errors
def simulate(
    model: Annotated[str, typer.Argument(help="material model: {all_models}")],
    param: Annotated[
        list[str] | None,
        typer.Option("--param", "-p", help="material parameter KEY=VALUE in SI units (repeat)"),
    ] = None,
    R: Annotated[float | None, typer.Option(
        "--R", help="impactor radius [m] (default: the rig's, else the reference rig's)")] = None,
    M: Annotated[float | None, typer.Option(
        "--M", help="impactor (sled) mass [kg] (default: the rig's, else the reference rig's)")
                 ] = None,
    V: Annotated[float | None, typer.Option(
        "--V", help="impact velocity [m/s] (default: the rig's nominal velocity)")] = None,
    friction: Annotated[
        float | None, typer.Option(help="constant rail friction force [N] (default: the rig's; "
                                        "0 without --rig)")
    ] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", help="impactor profile: paraboloid or sphere "
                                                   "(default: the rig's; paraboloid without "
                                                   "--rig)")
    ] = None,
    shape: Annotated[str | None, typer.Option(
        "--shape", hidden=True, help="deprecated name of --profile")] = None,
    thickness: Annotated[
        float | None, typer.Option(help="specimen thickness [m]; inf for a half-space (default)")
    ] = None,
    radius: Annotated[
        float | None, typer.Option(help="specimen lateral radius [m] (default inf)")
    ] = None,
    base: Annotated[
        str | None, typer.Option(help="specimen base: bonded (default) or frictionless")
    ] = None,
    nu: Annotated[float | None, typer.Option(help="Poisson ratio (overrides -p nu=)")] = None,
    rig: Annotated[
        str | None, typer.Option(help="rig calibration TOML: M, R, friction and specimen "
                                      "(options given here win)")
    ] = None,
    tol: Annotated[float, typer.Option(help="relative tolerance of the solution")] = 1e-3,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Simulate one impact of a rigid sphere on a viscoelastic specimen."""
    from labqc.materials import material
    from labqc.solvers import Impactor, Specimen
    from labqc.solvers import simulate as run

    from labqc.rig import load_rig, reference_rig

    profile = renamed_option(profile, shape, "--profile", "--shape",
                             " for the impactor profile")
    params = parse_params(param)
    _check_simulation_numbers(model, params, R=R, M=M, V=V, friction=friction,
                              thickness=thickness, radius=radius, tol=tol)
    if rig is not None:
        r0 = load_rig(rig)
        params.setdefault("nu", r0.specimen.nu)
    else:  # the reference impactor, no friction, paraboloid, on a half-space
        r0 = reference_rig()
        r0 = r0.with_changes(friction=0.0, profile="paraboloid", specimen=Specimen())
    imp = r0.impactor
    imp = Impactor(R=imp.R if R is None else R, M=imp.M if M is None else M,
                   V=imp.V if V is None else V,
                   friction=imp.friction if friction is None else friction,
                   shape=imp.shape if profile is None else profile)
    spec = r0.specimen.with_changes(thickness=thickness, radius=radius, base=base)
    if nu is not None:
        params["nu"] = nu
    mat = material(model, **params)
    log.info("rig: %s", rig if rig is not None else
             "the reference impactor (paraboloid, no friction) on a half-space")
    log.info("simulating %r: %s R = %g m, M = %g kg, V = %g m/s, friction %g N on a %s, "
             "tol %g", mat, imp.shape, imp.R, imp.M, imp.V, imp.friction, spec.describe(), tol)
    res = run(mat, imp, spec, tol=tol)
    summary = res.summary()
    if as_json:
        typer.echo(json.dumps(to_jsonable(summary)))
        return
    typer.echo(f"material   {mat!r}")
    typer.echo(f"solver     {res.solver}")
    for key, unit in (("u_max", "m"), ("t_u", "s"), ("a_max", "m/s^2"), ("t_a", "s"),
                      ("v_final", "m/s"), ("t_contact", "s")):
        typer.echo(f"{key:<10} {summary[key]:.6g} {unit}")
    for key, value in summary["pi"].items():
        if value is not None:  # groups with τ are undefined for elastic materials
            typer.echo(f"{key:<16} {value:.6g}")
    for note in res.validity:
        typer.echo(f"warning: {note}")


#: Physically plausible simulation inputs (checked before any solver allocates).
PLAUSIBLE_MODULUS = (1.0, 1e12)  # Pa
PLAUSIBLE_VELOCITY = (1e-4, 100.0)  # m/s


def _check_simulation_numbers(model: str, params: dict[str, float], **given) -> None:
    """Refuse implausible numbers before a solver sizes its arrays: the impactor and specimen
    options, and every modulus (a parameter in Pa) of the model in [1, 1e12] Pa."""
    from labqc.materials.registry import model_info, registered_models

    inf_ok = {k: given.pop(k) for k in ("thickness", "radius")}
    for name, value in inf_ok.items():
        if value is not None and value != math.inf:
            check_numbers(**{name: (value, 0.0, 10.0, "m (or inf)")})
    lo_v, hi_v = PLAUSIBLE_VELOCITY
    check_numbers(R=(given["R"], 0.0, 1.0, "m"), M=(given["M"], 0.0, 1000.0, "kg"),
                  V=(given["V"], lo_v, hi_v, "m/s", True),
                  friction=(given["friction"], 0.0, 1000.0, "N", True),
                  tol=(given["tol"], 1e-7, 0.1, "", True))
    if model not in registered_models():
        return  # material() names the models
    lo, hi = PLAUSIBLE_MODULUS
    for p in model_info(model).params:
        v = params.get(p.name)
        if p.unit == "Pa" and v is not None and not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"-p {p.name} (a modulus) must be a finite number in "
                             f"[{lo:g}, {hi:g}] Pa, got {v:g}")


@app.command("acquire")
@clean_errors
def acquire_cmd(
    port: Annotated[str, typer.Option(
        "--port", help="laser sensor port: /dev/ttyUSB0, sim://[laser]?OPTIONS, replay://FILE.h5")],
    rig: Annotated[str, typer.Option("--rig", help="rig calibration file (TOML)")],
    out: Annotated[str, typer.Option("--out", help="trace file to write (.h5)")],
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="replace an existing --out file (and its figure)")] = False,
    launcher: Annotated[str, typer.Option(
        help="launcher port; 'auto' pairs sim:// and replay:// ports")] = "auto",
    specimen: Annotated[str, typer.Option(help="specimen ID")] = "",
    lot: Annotated[str, typer.Option(help="lot ID")] = "",
    operator: Annotated[str, typer.Option(help="operator name")] = "",
    pretrigger: Annotated[float, typer.Option(help="pre-trigger buffer [s]")] = 0.2,
    timeout: Annotated[float, typer.Option(help="longest recording after FIRE [s]")] = 3.0,
    post: Annotated[float, typer.Option(help="recording after the rebound [s]")] = 0.15,
    figure: Annotated[bool, typer.Option(help="save the quick-look figure (.png)")] = True,
    quiet: Annotated[bool, typer.Option(help="no progress display")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Record one shot: check the sensor, arm, pre-trigger, fire, record, save (.h5 + .png)."""
    from labqc.acquisition import AcquisitionSettings, acquire

    settings = AcquisitionSettings(pretrigger_s=pretrigger, max_duration_s=timeout,
                                   post_rebound_s=post)
    _refuse_existing(out, overwrite)
    log.info("acquiring from %s with the rig file %s into %s", port, rig, out)
    show, done = _progress_printer(quiet or as_json)
    try:
        res = acquire(port, rig, out, launcher=None if launcher == "none" else launcher,
                      specimen_id=specimen, lot_id=lot, operator=operator, settings=settings,
                      progress=show, figure=figure)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP (acquire raises Terminated)
        done()
        _interrupted(exc, out)
    finally:
        done()
    _print_shot(res, as_json)


def _interrupted(exc: BaseException, out) -> None:
    """One line on stderr and the shell's exit status for the signal (130 = 128 + SIGINT)."""
    import os
    import signal

    from labqc.errors import LabqcError
    from labqc.io.h5 import read_root_attrs

    num = int(getattr(exc, "signum", signal.SIGINT))
    kept = ""
    if os.path.exists(out):
        try:
            status = read_root_attrs(out).get("status")
        except LabqcError:
            status = None
        kept = (f" after the shot was recorded: {out} is complete" if status == "complete"
                else f"; what was recorded is kept in {out}, marked incomplete")
    typer.echo(f"interrupted ({signal.Signals(num).name}){kept}", err=True)
    sys.exit(128 + num)  # SystemExit: passes every error wrapper


@app.command("replay")
@clean_errors
def replay_cmd(
    trace: Annotated[str, typer.Argument(help="recorded trace file (.h5) with raw sensor data")],
    speed: Annotated[str, typer.Option(help="1 (recorded pace), 2, ... or max")] = "max",
    out: Annotated[str | None, typer.Option(
        help="re-acquired trace file (default: TRACE.replay.h5)")] = None,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="replace an existing --out file (and its figure)")] = False,
    figure: Annotated[bool, typer.Option(help="save the quick-look figure (.png)")] = True,
    quiet: Annotated[bool, typer.Option(help="no progress display")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Stream a recorded trace back through a replay:// port into the acquisition path."""
    from pathlib import Path

    from labqc.acquisition import AcquisitionSettings, acquire
    from labqc.calibration import parse_rig
    from labqc.io import read_record_h5

    src = Path(trace).resolve()
    if speed != "max":
        try:
            if not float(speed) > 0:
                raise ValueError
        except ValueError:
            raise ValueError(f"--speed must be max or a number > 0, got {speed!r}") from None
    rec = read_record_h5(src)
    cal = rec.groups.get("calibration", {})
    if not cal.get("rig_toml"):
        raise ValueError(f"{src} holds no rig calibration (/calibration rig_toml); "
                         f"only acquired traces can be replayed")
    rig = parse_rig(cal["rig_toml"], source=str(cal.get("source") or src))
    settings = AcquisitionSettings.from_dict(rec.attrs.get("settings") or {})
    dest = Path(out) if out else src.with_name(src.stem + ".replay.h5")
    if dest.resolve() == src:
        raise ValueError("--out must differ from the replayed file")
    _refuse_existing(str(dest), overwrite)
    show, done = _progress_printer(quiet or as_json)
    try:
        res = acquire(f"replay://{src}?speed={speed}", rig, dest, settings=settings,
                      specimen_id=str(rec.attrs.get("specimen_id", "")),
                      lot_id=str(rec.attrs.get("lot_id", "")),
                      operator=str(rec.attrs.get("operator", "")), progress=show,
                      figure=figure, extra_attrs={"kind": "replay", "replay_of": str(src),
                                                  "replay_of_sha256": rec.sha256})
    except KeyboardInterrupt as exc:
        done()
        _interrupted(exc, dest)
    finally:
        done()
    _print_shot(res, as_json)


@app.command("analyse")
@clean_errors
def analyse_cmd(
    trace: Annotated[str, typer.Argument(
        help="trace file: .h5 (labqc) or .csv with columns time_s,position_m")],
    rig: Annotated[str | None, typer.Option(
        "--rig", help="rig calibration file (TOML); default: the one stored in a .h5 trace")
    ] = None,
    M: Annotated[float | None, typer.Option("--M", help="sled mass [kg] (overrides --rig)")] = None,
    R: Annotated[float | None, typer.Option(
        "--R", help="impactor radius [m] (overrides --rig)")] = None,
    surface: Annotated[float | None, typer.Option(
        help="surface position [m], the contact-onset reference (overrides --rig)")] = None,
    fit_onset: Annotated[bool, typer.Option(
        "--fit-onset", help="ignore the rig's surface position; fit the onset from the trace")
    ] = False,
    window: Annotated[int | None, typer.Option(
        help="smoothing window k = 2n+1 [samples, odd]; default automatic")] = None,
    order: Annotated[int, typer.Option(help="local polynomial order (2..6)")] = 3,
    max_gap: Annotated[int, typer.Option(help="longest bridged gap [samples]")] = 3,
    t_start: Annotated[float | None, typer.Option(help="analyse from this time [s]")] = None,
    t_end: Annotated[float | None, typer.Option(help="analyse up to this time [s]")] = None,
    time_unit: Annotated[str | None, typer.Option(
        help="CSV time unit s, ms or us (default from the header)")] = None,
    position_unit: Annotated[str | None, typer.Option(
        help="CSV position unit m, mm or um (default from the header)")] = None,
    readings: Annotated[bool, typer.Option(
        "--readings", help="the CSV holds sensor readings: apply the rig's sign/scale/offset")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Impact kinematics from a trace: V, u_max, t_u, a_max, t_a, v_final, measures."""
    from pathlib import Path

    from labqc.io import read_trace
    from labqc.signal import AnalysisSettings, RigParams, analyse_impact
    from labqc.signal.kinematics import CONTRACT_KEYS, apply_sensor_calibration

    check_numbers(M=(M, 0.0, 1000.0, "kg"), R=(R, 0.0, 1.0, "m"))
    if surface is not None and not math.isfinite(surface):
        raise ValueError(f"--surface must be a finite position [m], got {surface:g}")
    path = Path(trace)
    csv_opts = {k: v for k, v in (("time_unit", time_unit), ("position_unit", position_unit))
                if v is not None}
    if csv_opts and path.suffix.lower() != ".csv":
        raise ValueError("--time-unit/--position-unit apply to .csv traces only")
    tr = read_trace(path, **csv_opts)
    cal = None
    rig_source = None
    if rig is not None:
        from labqc.calibration import load_rig

        cal, rig_source = load_rig(rig), str(rig)
    else:
        from labqc.rig import stored_rig

        cal, rig_source = stored_rig(tr.meta, str(path))
    if readings:
        if cal is None:
            raise ValueError("--readings needs the sensor calibration: give --rig")
        tr = apply_sensor_calibration(tr, cal.sensor)
    params = RigParams.from_calibration(cal, source=rig_source) if cal else RigParams()
    log.info("trace %s: %d samples; rig %s", path, len(tr.t),
             rig_source or "none (M and R from the options or the defaults)")
    if fit_onset:
        params = RigParams(M=params.M, R=params.R, friction_force=params.friction_force,
                           surface_position=None, position_range=params.position_range,
                           source=params.source)
    settings = AnalysisSettings(window=window, order=order, max_gap=max_gap,
                                surface_position=surface, t_start=t_start, t_end=t_end)
    res = analyse_impact(tr, params, settings, M=M, R=R)
    summary = res.summary()
    summary["trace"] = str(path)
    notes = _impactor_notes(tr.meta, M if M is not None else params.M,
                            R if R is not None else params.R)
    summary["warnings"] = list(summary.get("warnings", [])) + notes
    if as_json:
        typer.echo(json.dumps(to_jsonable(summary)))
        return
    units = {"V": "m/s", "u_max": "m", "t_u": "s", "a_max": "m/s^2", "t_a": "s",
             "v_final": "m/s", "t_contact": "s", "restitution": "", "energy_return": "%",
             "peak_g": "g"}
    unc = summary["uncertainty"]
    typer.echo(f"trace       {path}  ({res.provenance['n_samples']} samples at "
               f"{res.provenance['sample_rate']:.6g} Hz)")
    for key in CONTRACT_KEYS:
        u = unc.get(key)
        pm = f" ± {u:.2g}" if u is not None and math.isfinite(u) else ""
        typer.echo(f"{key:<13} {summary[key]:.6g}{pm} {units[key]}".rstrip())
    typer.echo(f"{'friction':<13} {res.friction_decel:.4g} m/s^2 (rail deceleration)")
    if res.energy_absorbed is not None:
        typer.echo(f"{'E_absorbed':<13} {res.energy_absorbed:.4g} J of {res.energy_in:.4g} J")
    typer.echo(f"{'smoothing':<13} window {res.window} samples "
               f"({1e3 * summary['smoothing']['window_s']:.3g} ms), order {res.order}, "
               f"{'automatic (' + res.window_rule + ')' if res.window_auto else 'user'}")
    typer.echo(f"{'onset':<13} {res.onset_method}, surface at {res.surface_position:.6g} m")
    for note in (*res.warnings, *notes):
        typer.echo(f"warning: {note}")


def _impactor_notes(meta, M, R) -> list[str]:
    """Where the analysis' M and R differ from the impactor a simulated trace was made with."""
    from labqc.rig import impactor_warnings

    return impactor_warnings(meta, M=M, R=R, what="the analysis")


library_app = typer.Typer(
    help="The bundled master-curve library: info, build, plot.", no_args_is_help=True)
app.add_typer(library_app, name="library")


@library_app.command("info")
@clean_errors
def library_info_cmd(
    path: Annotated[str | None, typer.Argument(
        help="library file (.h5); default: the one bundled with labqc")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Models, ranges, version and provenance of a master-curve library."""
    from labqc.library import load_library

    info = load_library(path).info()
    if as_json:
        typer.echo(json.dumps(to_jsonable(info)))
        return
    typer.echo(f"library    {info['path']}")
    typer.echo(f"format     {info['format']} schema {info['schema_version']}, built by labqc "
               f"{info['labqc_version']} on {info['created_utc']}")
    typer.echo(f"grid       {info['grid_name']}: {info['grid_description']}")
    wall = info.get("build_wall_time_s") or 0.0
    typer.echo(f"build      {info['build_backend']}, {info['build_workers']} workers, "
               f"{wall / 60:.1f} min wall, {info['build_compute_time_s'] / 3600:.2f} "
               f"CPU-h, {info['build_sessions']} session(s)")
    typer.echo(f"models     {', '.join(info['models'])}")
    for t in info["tables"]:
        axes = "  ".join(
            f"{(t['shape_key'] if n == 'shape' else n)} [{a['min']:.4g}, {a['max']:.4g}] "
            f"({a['nodes']})" for n, a in t["axes"].items())
        typer.echo(f"  {t['id']:<26} {axes}")
        e = t["error_estimate"]
        typer.echo(f"  {'':<26} tol {t['tol']:g}, {t['n_points']} points, {t['n_no_rebound']} "
                   f"no rebound, {t['n_failed']} failed; est. error (median/max) Pi_u "
                   f"{e['Pi_u']['median']:.1e}/{e['Pi_u']['max']:.1e}, Pi_rest "
                   f"{e['Pi_rest']['median']:.1e}/{e['Pi_rest']['max']:.1e}")


@library_app.command("build", cls=_ModelHelp)
@clean_errors
def library_build_cmd(
    out: Annotated[str | None, typer.Option(
        help="library file to write (required unless --overwrite-bundled)")] = None,
    overwrite_bundled: Annotated[bool, typer.Option(
        "--overwrite-bundled", help="write the bundled library file inside the installed "
                                    "package (replacing it)")] = False,
    grid: Annotated[str, typer.Option(help="grid: default (the bundled one) or quick")] = "default",
    models: Annotated[str | None, typer.Option(
        help="comma-separated models to build, of {models} (default: all of the grid)")
    ] = None,
    kinds: Annotated[str | None, typer.Option(
        help="comma-separated table kinds: halfspace, layer-bonded, layer-frictionless")] = None,
    workers: Annotated[int | None, typer.Option(
        help="local worker processes (default: all CPUs; 1 = in this process)")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (needs labqc[dist])")] = None,
    checkpoint: Annotated[str | None, typer.Option(
        help="checkpoint file (default: OUT.checkpoint.jsonl); reruns resume from it")] = None,
    fresh: Annotated[bool, typer.Option(
        "--fresh", help="ignore an existing checkpoint and start over")] = False,
    keep_checkpoint: Annotated[bool, typer.Option(
        "--keep-checkpoint", help="keep the checkpoint after a successful build")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar on stderr")] = False,
    progress: Annotated[bool | None, typer.Option(
        "--progress/--no-progress", hidden=True,
        help="deprecated: --no-progress is --quiet")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Build a master-curve library with the labqc solvers (resumable, parallel)."""
    import dataclasses

    from labqc.library.builder import build_library
    from labqc.library.grid import grid_by_name

    if progress is False:
        deprecated_option("--no-progress", "--quiet")
        quiet = True
    if out is None and not overwrite_bundled:
        raise ValueError("give --out FILE for the library to write; the bundled library is "
                         "part of the installed package and is replaced only with "
                         "--overwrite-bundled")
    if out is not None and overwrite_bundled:
        raise ValueError("--out and --overwrite-bundled exclude each other")
    g = grid_by_name(grid)
    if models or kinds:
        g = g.select(models=models.split(",") if models else None,
                     kinds=kinds.split(",") if kinds else None)
    rep = build_library(g, out, workers=workers, scheduler=scheduler, checkpoint=checkpoint,
                        fresh=fresh, progress=not (quiet or as_json),
                        keep_checkpoint=keep_checkpoint)
    if as_json:
        typer.echo(json.dumps(to_jsonable(dataclasses.asdict(rep))))
        return
    typer.echo(f"wrote {rep.path} ({rep.size_bytes / 1e6:.1f} MB): {rep.n_points} points "
               f"({rep.n_computed} computed, {rep.n_reused} from the checkpoint), "
               f"{rep.n_no_rebound} without rebound, {rep.n_failed} failed, "
               f"{rep.wall_time_s:.1f} s on {rep.backend}")


@library_app.command("plot", cls=_ModelHelp)
@clean_errors
def library_plot_cmd(
    kind: Annotated[str, typer.Argument(
        help="family (Pi vs Pi_tau_theta per shape), au-plane (Pi_a vs Pi_u), or a model's "
             "identification chart: {charts} (solids: Pi_rest vs Pi_u, fluids: Pi_rest vs "
             "Pi_theta_tu)")],
    out: Annotated[str, typer.Option("--out", help="figure file (.png or .pdf)")],
    model: Annotated[str | None, typer.Option(
        help="model of the family plot: {models} (default: the library's first model with "
             "a shape parameter)")] = None,
    library: Annotated[str | None, typer.Option(
        help="library file (default: the bundled one)")] = None,
    chi: Annotated[float, typer.Option(
        help="sqrt(R*u_el)/H of a finite specimen (0: half-space)")] = 0.0,
    nu: Annotated[float, typer.Option(help="Poisson ratio (finite specimens)")] = 0.0,
    base: Annotated[str, typer.Option(help="specimen base: bonded or frictionless")] = "bonded",
    fixed: Annotated[list[str] | None, typer.Option(
        "--fixed", "-p", help="fixed model parameter KEY=VALUE of the family or chart plot "
                              "(default: the table's middle node): {fixed}")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Draw master-curve figures of the thesis kinds to PNG or PDF."""
    from labqc.library import load_library
    from labqc.library.plots import make_plot

    check_out_file(out, "--out")
    path = make_plot(kind, load_library(library), out, model=model, chi=chi, nu=nu, base=base,
                     fixed=parse_params(fixed))
    if as_json:
        typer.echo(json.dumps({"figure": str(path), "kind": kind}))
        return
    typer.echo(f"wrote {path}")


@app.command("design", cls=_ModelHelp)
@clean_errors
def design_cmd(
    model: Annotated[str, typer.Option("--model", help="{models}")],
    shape_param: Annotated[float | None, typer.Option(
        "--shape-param", help="the model's shape parameter: {shapes}")
    ] = None,
    shape: Annotated[float | None, typer.Option(
        "--shape", hidden=True, help="deprecated name of --shape-param")] = None,
    w_u: Annotated[float, typer.Option(
        "--w-u", help="weight of the penetration objective f_u = 1 - u_el/u_ve, in [0, 1]")
    ] = 0.5,
    w_a: Annotated[float | None, typer.Option(
        "--w-a", help="weight of the deceleration objective f_a = a_ve/a_el - 1 "
                      "(default 1 - w_u; w_u + w_a must be 1)")] = None,
    R: Annotated[float | None, typer.Option("--R", help="impactor radius [m]")] = None,
    M: Annotated[float | None, typer.Option("--M", help="impactor (sled) mass [kg]")] = None,
    V: Annotated[float | None, typer.Option("--V", help="impact velocity [m/s]")] = None,
    E: Annotated[float | None, typer.Option(
        "--E", help="reference modulus [Pa]: {moduli}; with --R --M --V gives tau in "
                    "seconds")] = None,
    nu: Annotated[float, typer.Option(help="Poisson ratio")] = 0.0,
    thickness: Annotated[float | None, typer.Option(
        help="specimen thickness [m] (needs --R --M --V --E); inf for a half-space")] = None,
    chi: Annotated[float | None, typer.Option(
        help="finite-specimen group sqrt(R*u_el)/H instead of --thickness (0: half-space)")
    ] = None,
    base: Annotated[str, typer.Option(
        help="base of a finite specimen: bonded or frictionless")] = "bonded",
    source: Annotated[str, typer.Option(
        help="master curves: auto (library if it has them, else simulation), library, "
             "simulate")] = "auto",
    library: Annotated[str | None, typer.Option(
        help="master-curve library file (default: the bundled one)")] = None,
    pi_min: Annotated[float | None, typer.Option(help="lowest tau/theta searched")] = None,
    pi_max: Annotated[float | None, typer.Option(help="highest tau/theta searched")] = None,
    ideal: Annotated[str, typer.Option(
        help="ideal point: auto, limits (incl. the elastic limits), domain (searched range)")
    ] = "auto",
    normalisation: Annotated[str, typer.Option(
        help="distances: none (f - f*) or relative ((f - f*)/|f*|)")] = "none",
    tol: Annotated[float, typer.Option(help="solver tolerance when simulating")] = 1e-4,
    time_limit: Annotated[float | None, typer.Option(
        "--time-limit", help="when simulating: stop with an error once this many seconds "
                             "have passed [s] (default: no limit)")] = None,
    quiet: Annotated[bool, typer.Option(help="no progress display when simulating")] = False,
    plot: Annotated[str | None, typer.Option(
        "--plot", help="save the design figure (.png, .pdf or .svg)")] = None,
    fixed: Annotated[list[str] | None, typer.Option(
        "--fixed", "-p", help="fixed model parameter KEY=VALUE (repeat), for a model that "
                              "has them: {fixed}")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Optimal characteristic time of a protector material (multi-objective, Pareto)."""
    from labqc.design import design_protector
    from labqc.design.plots import check_plot_path

    shape = renamed_option(shape_param, shape, "--shape-param", "--shape",
                           " in design (--profile is the impactor profile elsewhere)")

    if plot:
        check_plot_path(plot)  # fail before the (possibly long) design, not after it
        check_out_file(plot, "--plot")
    pi_range = None
    if pi_min is not None or pi_max is not None:
        pi_range = (pi_min if pi_min is not None else 1e-3, pi_max if pi_max is not None else 1e3)
    check_numbers(time_limit=(time_limit, 0.0, 1e7, "s"))
    show, done = _simulation_progress(quiet or as_json)
    try:
        des = design_protector(model, shape, w_u=w_u, w_a=w_a, R=R, M=M, V=V, E=E, nu=nu,
                               thickness=thickness, chi=chi, base=base, source=source,
                               library=library, pi_range=pi_range, ideal=ideal,
                               normalisation=normalisation, tol=tol, fixed=parse_params(fixed),
                               time_limit=time_limit, progress=show)
    finally:
        done()
    plotted = None
    if plot:
        from labqc.design.plots import plot_design

        plotted = str(plot_design(des, plot))
    summary = des.summary()
    if as_json:
        if plotted:
            summary["plot"] = plotted
        typer.echo(json.dumps(to_jsonable(summary)))
        return
    src = summary["provenance"]["curves"]
    where = src.get("library") or f"direct simulation ({src.get('solver')}, tol {src.get('tol')})"
    typer.echo(f"design     {des.model}" + (f" {summary['shape_key']}={des.shape:g}"
                                              if des.shape is not None else "")
               + (", half-space" if des.chi == 0 else f", chi={des.chi:.4g}, {des.base} base"))
    typer.echo(f"curves     {where}")
    if src.get("library_not_used"):
        typer.echo(f"           (library not used: {src['library_not_used']})")
    typer.echo(f"weights    w_u = {des.w_u:g}, w_a = {des.w_a:g}; ideal f_u* = "
               f"{des.ideal[0]:.4g}, f_a* = {des.ideal[1]:.4g} ({des.ideal_rule})")
    lo, hi = des.domain
    typer.echo(f"searched   tau/theta in [{lo:.4g}, {hi:.4g}]" + (
        f" (no rebound below {des.rebound_limit:.4g})" if des.rebound_limit else ""))
    for key, o in summary["optimum"].items():
        line = f"{key:<16} tau/theta = {o['Pi_tau_theta']:.4g}"
        if "tau" in o:
            line += f"  tau = {o['tau']:.4g} s"
        line += (f"  Pi_u = {o['Pi_u']:.4g}  Pi_a = {o['Pi_a']:.4g}  "
                 f"Pi_rest = {o['Pi_rest']:.4g}")
        if key != "min_restitution" and math.isfinite(o["w_u"]):
            line += f"  (w_u* = {o['w_u']:.3g})" if key != "weighted" else ""
        if o["at_bound"] == "no-rebound limit":
            line += "  [at the no-rebound limit]"
        elif o["at_bound"]:
            line += f"  [at the {o['at_bound']} end of the searched range]"
        typer.echo(line)
    if plotted:
        typer.echo(f"figure     {plotted}")


# ------------------------------------------------------------------ identification (issue 6)

@app.command("identify", cls=_ModelHelp)
@clean_errors
def identify_cmd(
    traces: Annotated[list[str], typer.Argument(
        help="trace file(s): .h5 (labqc) or .csv (time_s,position_m); several impacts on the "
             "same specimen are fitted jointly")],
    model: Annotated[str, typer.Option("--model", help="{models}")],
    fixed: Annotated[list[str] | None, typer.Option(
        "--fixed", "-p", help="fixed (given, not identified) model parameter KEY=VALUE "
                              "(repeat), for a model that has them: {fixed}")] = None,
    Y: Annotated[float | None, typer.Option(
        "--Y", help="equilibrium indentation modulus E_inf/(1-nu^2) [Pa], e.g. from a "
                    "relaxation plateau ({Y_models})")] = None,
    Y_std: Annotated[float | None, typer.Option(
        "--Y-std", help="standard uncertainty of --Y [Pa] (default 2 %)")] = None,
    lambda_over_E0: Annotated[float | None, typer.Option(
        "--lambda-over-E0", help="creep ratio lam/E0 [1/Pa] from a creep test "
                                 "({lambda_models})")] = None,
    lambda_over_E0_std: Annotated[float | None, typer.Option(
        "--lambda-over-E0-std", help="standard uncertainty of --lambda-over-E0 [1/Pa] "
                                     "(default 3 %)")] = None,
    relaxation: Annotated[str | None, typer.Option(
        "--relaxation", help="indentation-relaxation record (.csv/.h5): Y from its plateau")
    ] = None,
    relaxation_depth: Annotated[float | None, typer.Option(
        "--relaxation-depth", help="held depth [m] if the relaxation record has none")] = None,
    creep: Annotated[str | None, typer.Option(
        "--creep", help="creep record (.csv/.h5): lam/E0 ({lambda_models}) or beta "
                        "({beta_models})")] = None,
    creep_stress: Annotated[float | None, typer.Option(
        "--creep-stress", help="creep stress [Pa] if the record has no stress column")] = None,
    creep_height: Annotated[float | None, typer.Option(
        "--creep-height", help="creep specimen height [m] for a displacement record")] = None,
    rig: Annotated[str | None, typer.Option(
        "--rig", help="rig calibration (TOML); default: the one stored in a .h5 trace")] = None,
    R: Annotated[float | None, typer.Option("--R", help="impactor radius [m]")] = None,
    M: Annotated[float | None, typer.Option("--M", help="sled mass [kg]")] = None,
    thickness: Annotated[float | None, typer.Option(
        help="specimen thickness [m]; inf for a half-space")] = None,
    radius: Annotated[float | None, typer.Option(
        "--radius", help="specimen lateral radius [m]; inf for unbounded")] = None,
    nu: Annotated[float | None, typer.Option("--nu", help="Poisson ratio")] = None,
    base: Annotated[str | None, typer.Option(help="specimen base: bonded or frictionless")
                    ] = None,
    profile: Annotated[str | None, typer.Option(
        "--profile", help="impactor profile for the simulations: paraboloid or sphere")] = None,
    shape: Annotated[str | None, typer.Option(
        "--shape", hidden=True, help="deprecated name of --profile")] = None,
    friction: Annotated[float | None, typer.Option(
        "--friction", help="nominal rail friction [N] (used when a trace does not measure "
                           "it)")] = None,
    surface: Annotated[float | None, typer.Option(
        help="surface position [m], the contact-onset reference (overrides --rig)")] = None,
    fit_onset: Annotated[bool, typer.Option(
        "--fit-onset", help="ignore the rig's surface position; fit the onset")] = False,
    features: Annotated[str, typer.Option(
        help="impact features to match, comma-separated (u_max,t_u,v_final,a_max,t_a,"
             "t_contact)")] = "u_max,t_u,v_final",
    library: Annotated[str | None, typer.Option(
        "--library", help="master-curve library file, or 'simulate' (default: bundled)")
    ] = None,
    refine: Annotated[bool, typer.Option(
        "--refine", help="refine by least squares of the simulated against the measured "
                         "traces")] = False,
    verify: Annotated[bool, typer.Option(
        "--verify/--no-verify", help="re-simulate the identified material and compare")
    ] = True,
    threshold: Annotated[list[str] | None, typer.Option(
        "--threshold", help="verification threshold KEY=VALUE (nrmse_u, err_u_max, err_t_u, "
                            "err_v_final, err_a_max; relative), repeatable")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Identify a creep law from impact traces (library, optional refinement, verification)."""
    from labqc.identify.workflow import identify_traces, report_lines

    profile = renamed_option(profile, shape, "--profile", "--shape",
                             " for the impactor profile")
    check_numbers(R=(R, 0.0, 1.0, "m"), M=(M, 0.0, 1000.0, "kg"), Y=(Y, 1.0, 1e12, "Pa"),
                  Y_std=(Y_std, 0.0, 1e12, "Pa"), friction=(friction, 0.0, 1000.0, "N", True))

    out = identify_traces(
        traces, model, rig=rig,
        overrides={"R": R, "M": M, "thickness": thickness, "radius": radius, "nu": nu,
                   "base": base, "shape": profile, "friction_force": friction},
        aux={"Y": Y, "Y_std": Y_std, "lambda_over_E0": lambda_over_E0,
             "lambda_over_E0_std": lambda_over_E0_std},
        relaxation=None if relaxation is None else (relaxation, relaxation_depth),
        creep=None if creep is None else (creep, creep_height, creep_stress),
        surface_position=surface, fit_onset=fit_onset,
        features=tuple(f.strip() for f in features.split(",") if f.strip()),
        library=library, refine_traces=refine, verification=verify,
        thresholds=parse_params(threshold), fixed=parse_params(fixed))
    if as_json:
        typer.echo(json.dumps(to_jsonable(out.summary())))
        return
    for line in report_lines(out.identification):
        typer.echo(line)


@app.command("identify-relaxation")
@clean_errors
def identify_relaxation_cmd(
    record: Annotated[str, typer.Argument(
        help="relaxation record .csv (time_s,force_N[,depth_m]) or .h5")],
    R: Annotated[float | None, typer.Option("--R", help="indenter radius [m]")] = None,
    depth: Annotated[float | None, typer.Option(
        help="held depth [m] if the record has no depth column")] = None,
    profile: Annotated[str | None, typer.Option(
        "--profile", help="indenter profile: paraboloid (thesis Eq. 4.12, the default) or "
                          "sphere")] = None,
    geometry: Annotated[str | None, typer.Option(
        "--geometry", hidden=True, help="deprecated name of --profile")] = None,
    rig: Annotated[str | None, typer.Option(
        "--rig", help="rig calibration (TOML): impactor radius and specimen")] = None,
    thickness: Annotated[float | None, typer.Option(
        help="specimen thickness [m]; inf (default) for a half-space")] = None,
    radius: Annotated[float | None, typer.Option(
        "--radius", help="specimen lateral radius [m]")] = None,
    nu: Annotated[float | None, typer.Option("--nu", help="Poisson ratio")] = None,
    base: Annotated[str | None, typer.Option(help="bonded or frictionless")] = None,
    plateau_drift: Annotated[float, typer.Option(
        help="largest relative force drift per decade of time on the plateau")] = 0.01,
    allow_no_plateau: Annotated[bool, typer.Option(
        "--allow-no-plateau", help="warn instead of refusing a force that still relaxes")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Equilibrium indentation modulus Y from an indentation-relaxation record."""
    from labqc.identify import RelaxationSettings, identify_relaxation, read_relaxation

    from labqc.identify import RigSetup
    from labqc.rig import load_rig

    geometry = renamed_option(profile, geometry, "--profile", "--geometry") or "paraboloid"
    over = {"R": R, "thickness": thickness, "radius": radius, "nu": nu, "base": base}
    setup = RigSetup.from_rig(load_rig(rig), **over) if rig is not None else RigSetup(
        **{k: v for k, v in over.items() if v is not None}, source="options")
    res = identify_relaxation(
        read_relaxation(record, depth=depth), setup.R, geometry=geometry,
        thickness=setup.thickness, radius=setup.radius, base=setup.base, nu=setup.nu,
        settings=RelaxationSettings(plateau_drift=plateau_drift,
                                    require_plateau=not allow_no_plateau))
    if as_json:
        typer.echo(json.dumps(to_jsonable(res.summary())))
        return
    typer.echo(f"record      {record}")
    typer.echo(f"plateau     F = {res.F_plateau:.5g} ± {res.F_plateau_std:.2g} N from "
               f"t = {res.plateau[0]:.4g} s to {res.plateau[1]:.4g} s (drift "
               f"{100 * res.drift_per_decade:+.2g} % per decade)")
    typer.echo(f"depth       {1e3 * res.depth:.5g} mm (R = {1e3 * res.R:.4g} mm, "
               f"u/R = {res.depth / res.R:.3g})")
    typer.echo(f"Y           {res.Y:.5g} ± {res.Y_std:.2g} Pa ({res.provenance['contact_model']})")
    typer.echo(f"Y (4.12)    {res.Y_eq412:.5g} Pa (paraboloid on a half-space; Y/Y_4.12 = "
               f"{res.correction:.4f})")
    typer.echo(f"E_inf       {res.E:.5g} Pa (nu = {res.nu:g})")
    for note in res.warnings:
        typer.echo(f"warning: {note}")


def _log_form_check(res) -> str:
    """``MODEL: reason`` of the creep record's logarithmic-form check."""
    from labqc.identify.priors import models_with

    models = [m for m in models_with("lambda_over_E0") if m in res.model_check]
    if not models:
        return "no model with lam/E0 registered"
    return f"{', '.join(models)}: {res.model_check[models[0]]['reason']}"


@app.command("identify-creep", cls=_ModelHelp)
@clean_errors
def identify_creep_cmd(
    record: Annotated[str, typer.Argument(
        help="creep record .csv (time_s, strain or displacement_m, [stress_Pa]) or .h5")],
    stress: Annotated[float | None, typer.Option(
        help="creep stress [Pa] if the record has no stress column")] = None,
    height: Annotated[float | None, typer.Option(
        help="specimen height [m] for a displacement record")] = None,
    area: Annotated[float | None, typer.Option(
        help="loaded area [m^2] for a force column")] = None,
    t_start: Annotated[float | None, typer.Option(
        help="analyse from this record time [s] (default: automatic)")] = None,
    t_origin: Annotated[float | None, typer.Option(
        help="time of the load step [s] (default: automatic)")] = None,
    model: Annotated[str | None, typer.Option(
        "--model", help="check the record against {creep_models} and print its auxiliary "
                        "data")
    ] = None,
    E0: Annotated[float | None, typer.Option(
        "--E0", help="instantaneous modulus [Pa], if known (gives the PL tau)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Log-log strain-rate analysis of a creep record: lam/E0 and tau (LOG), beta (PL)."""
    from labqc.identify import CreepSettings, identify_creep, read_creep

    res = identify_creep(read_creep(record, height=height, stress=stress, area=area),
                         settings=CreepSettings(t_start=t_start, t_origin=t_origin), E0=E0)
    priors = res.priors(model) if model is not None else None  # raises if contradicted
    if as_json:
        out = res.summary()
        if priors is not None:
            out["priors"] = [p.summary() for p in priors]
        typer.echo(json.dumps(to_jsonable(out)))
        return
    typer.echo(f"record      {record} (stress {res.sigma0:.5g} Pa; analysed "
               f"{res.t_start:.4g} .. {res.t_end:.4g} s, origin {res.t_origin:.4g} s)")
    typer.echo(f"slope       {res.slope:.4f} ± {res.slope_std:.2g} (log10 strain rate vs "
               f"log10 time)")
    typer.echo(f"offset      log10(sigma0·lam/E0) = {res.log10_offset:.4f}")
    typer.echo(f"lam/E0      {res.lambda_over_E0:.5g} ± {res.lambda_over_E0_std:.2g} 1/Pa "
               f"({_log_form_check(res)})")
    if res.tau is not None:
        typer.echo(f"tau         {res.tau:.5g} ± {res.tau_std:.2g} s ({res.tau_note})")
    else:
        typer.echo(f"tau         {res.tau_note}")
    if res.beta is not None:
        typer.echo(f"beta        {res.beta:.5g} ± {res.beta_std:.2g} (PL; J1 = {res.J1:.4g})"
                   + (f", tau = {res.tau_pl:.4g} s" if res.tau_pl is not None else ""))
    else:
        typer.echo(f"beta        {res.beta_note}")
    if priors is not None:
        for p in priors:
            typer.echo(f"auxiliary   {p.name} = {p.value:.5g} ± {p.std:.2g} {p.unit} for {model}")
    for note in res.warnings:
        typer.echo(f"warning: {note}")


def _register_command_modules() -> None:
    """Commands that live in their own module ``labqc/cli/<name>.py`` (any module not
    starting with ``_`` besides :mod:`labqc.cli.common`) add themselves through their
    ``register(app)`` function. Such modules import nothing heavy at module level."""
    import importlib
    import pkgutil

    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_") or info.name == "common":
            continue
        importlib.import_module(f"{__name__}.{info.name}").register(app)


_register_command_modules()
add_log_options(app)  # -v/--verbose and -q/--quiet on every command, also the modules' own


def main() -> None:  # console-script entry point
    import warnings

    # no raw numpy RuntimeWarning reaches the user (also from code outside the commands'
    # wrapper: option callbacks, imports); the results carry their own checks
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
