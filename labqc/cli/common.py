"""Helpers every ``labqc`` command shares: the error wrapper, option checks, progress lines.

Kept apart from :mod:`labqc.cli` so that commands living in their own modules
(``labqc/cli/<name>.py`` with a ``register(app)`` function) use them without importing
the command line itself. Nothing heavy is imported at module level.
"""

from __future__ import annotations

import functools
import inspect
import json
import logging
import math
import sys
from typing import Annotated, Any

import typer

from labqc._json import to_jsonable

#: The root of labqc's loggers; modules log to ``labqc.<module>`` (``logging.getLogger(__name__)``).
LOGGER_NAME = "labqc"
log = logging.getLogger("labqc.cli")


class _StderrHandler(logging.StreamHandler):
    """A handler writing to the *current* ``sys.stderr`` (a test runner may swap it)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ sets it; the current stderr is used
        pass


class _Format(logging.Formatter):
    """``warning: message``; with ``-vv`` also the logger's name: ``debug [labqc.io]: ...``."""

    def __init__(self, names: bool):
        super().__init__()
        self.names = names

    def format(self, record):
        msg = record.getMessage()
        if record.exc_info and self.names:
            msg += "\n" + self.formatException(record.exc_info)
        where = f" [{record.name}]" if self.names else ""
        return f"{record.levelname.lower()}{where}: {msg}"


def configure_logging(verbose: int = 0, quiet: bool = False) -> int:
    """Set the ``labqc`` loggers' level and send their messages to stderr; return the level.

    Default WARNING; ``-v`` INFO; ``-vv`` DEBUG (with the logger names); ``-q`` ERROR
    (``--quiet`` wins over ``--verbose``). Called by every command (:func:`with_log_options`);
    calling it again replaces the handler, it does not add a second one.
    """
    level = (logging.ERROR if quiet else logging.DEBUG if verbose >= 2
             else logging.INFO if verbose == 1 else logging.WARNING)
    root = logging.getLogger(LOGGER_NAME)
    for h in list(root.handlers):
        if isinstance(h, _StderrHandler):
            root.removeHandler(h)
    handler = _StderrHandler()
    handler.setFormatter(_Format(names=level <= logging.DEBUG))
    root.addHandler(handler)
    root.setLevel(level)  # propagation stays on: an application's or pytest's handlers see them
    return level


def is_quiet() -> bool:
    """True when the command runs with ``-q/--quiet`` (progress displays stay silent)."""
    return not logging.getLogger(LOGGER_NAME).isEnabledFor(logging.WARNING)


_VERBOSE_HELP = "more messages on stderr: -v what is done, -vv debugging detail"
_QUIET_HELP = "no progress display and no warnings on stderr, only errors"


def _with_short(info, long: str, short: str):
    """A copy of a typer OptionInfo that also answers to ``short`` (e.g. ``-q``)."""
    import copy

    info = copy.copy(info)
    decls = tuple(info.param_decls or ())
    if info.default is not ... and isinstance(info.default, str) and info.default.startswith("-"):
        decls, info.default = (info.default, *decls), ...  # Option("--quiet") in Annotated
    if not decls:
        decls = (long,)
    if short not in decls and not any(d.startswith(short + "/") for d in decls):
        decls = (*decls, short)
    info.param_decls = decls
    return info


def with_log_options(func):
    """Give a command ``-v/--verbose`` (repeatable) and ``-q/--quiet``, with logging set up.

    The command's own ``quiet`` parameter, if it has one, is shared (it also gets ``-q`` and
    silences the log); ``verbose``/``quiet`` parameters are added to the signature typer reads
    otherwise, and taken off again before the command is called. Applied to every registered
    command by :func:`add_log_options` (command modules need no edit). Idempotent.
    """
    if getattr(func, "_labqc_log_options", False):
        return func
    sig = inspect.signature(func, eval_str=True)
    params = list(sig.parameters.values())
    names = [p.name for p in params]
    has_quiet = "quiet" in names
    own_verbose = "verbose" in names
    if has_quiet:
        i = names.index("quiet")
        p = params[i]
        ann = p.annotation
        meta = getattr(ann, "__metadata__", ())
        if meta and isinstance(meta[0], typer.models.OptionInfo):
            opt = _with_short(meta[0], "--quiet", "-q")
            if opt.help and "only errors" not in opt.help:
                opt.help = f"{opt.help}; no warnings on stderr, only errors"
            params[i] = p.replace(annotation=Annotated[(ann.__origin__, opt, *meta[1:])])
    else:
        params.append(inspect.Parameter(
            "quiet", inspect.Parameter.KEYWORD_ONLY, default=False,
            annotation=Annotated[bool, typer.Option("--quiet", "-q", help=_QUIET_HELP)]))
    if not own_verbose:
        params.append(inspect.Parameter(
            "verbose", inspect.Parameter.KEYWORD_ONLY, default=0,
            annotation=Annotated[int, typer.Option("--verbose", "-v", count=True,
                                                   show_default=False, help=_VERBOSE_HELP)]))
    # keyword-only parameters after positional-or-keyword ones: a valid signature
    params.sort(key=lambda p: p.kind == inspect.Parameter.KEYWORD_ONLY)

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        quiet = bool(kwargs.get("quiet") if has_quiet else kwargs.pop("quiet", False))
        verbose = int(kwargs.get("verbose", 0) if own_verbose else kwargs.pop("verbose", 0)
                      or 0)
        configure_logging(verbose, quiet)
        import time

        t0 = time.perf_counter()
        try:
            return func(*args, **kwargs)
        finally:
            log.debug(f"{func.__name__} finished after {time.perf_counter() - t0:.3f} s")

    wrapper.__signature__ = sig.replace(parameters=params)
    wrapper.__annotations__ = {p.name: p.annotation for p in params}
    wrapper._labqc_log_options = True
    return wrapper


def deprecated_option(old: str, new: str, note: str = "") -> None:
    """Say once, on the labqc log (stderr), that ``old`` still works but is now ``new``."""
    logging.getLogger("labqc.cli").warning(
        f"{old} is deprecated{note}; use {new} (the old name still works for now)")


def renamed_option(value, old_value, new: str, old: str, note: str = ""):
    """The value of an option that has a deprecated old name: ``value`` (given as ``new``),
    else ``old_value`` (given as ``old``: warns once); both given and different is an error."""
    if old_value is None:
        return value
    deprecated_option(old, new, note)
    if value is not None and value != old_value:
        raise ValueError(f"{new} {value} and {old} {old_value} disagree; {old} is the "
                         f"deprecated name of {new}: give {new} only")
    return old_value


def add_log_options(app: typer.Typer) -> None:
    """Apply :func:`with_log_options` to every command of ``app`` and of its sub-apps."""
    for info in app.registered_commands:
        if info.callback is not None:
            info.callback = with_log_options(info.callback)
    for group in app.registered_groups:
        if group.typer_instance is not None:
            add_log_options(group.typer_instance)

@functools.lru_cache(maxsize=1)
def _cli_exits() -> tuple[type, ...]:
    """The exceptions that carry a deliberate exit or a usage error through
    :func:`clean_errors`: typer's own, and click's where click is installed. typer 0.2x
    vendors click (its exceptions derive from ``typer.TyperException``) and no longer
    installs it - importing click unconditionally broke every command on a minimal install;
    older typer re-exports click's exceptions (``typer.Exit`` is click's ``Exit``)."""
    out = [typer.Exit, typer.Abort]
    if hasattr(typer, "TyperException"):
        out.append(typer.TyperException)
    try:
        import click
    except ImportError:
        pass
    else:
        out += [click.exceptions.Exit, click.ClickException, click.Abort]
    return tuple(out)


def clean_errors(func):
    """Turn errors into one line on stderr and exit status 1 (no traceback).

    Bad input (``LabqcError``, ``ValueError``, ``OSError`` ...) prints its message; any other
    exception that escapes a command (a bug, a library failing in a way labqc did not
    foresee) prints ``error: <type>: <message>`` as a last resort. Numpy floating-point
    RuntimeWarnings (overflow, invalid value) are not shown: the results carry their own
    validity checks and warnings.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        import warnings

        from labqc.errors import LabqcError

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                return func(*args, **kwargs)
        except (LabqcError, ValueError, NotImplementedError, OSError, KeyError) as exc:
            msg = str(exc) or exc.__class__.__name__
            if isinstance(exc, KeyError):
                msg = f"missing key {msg}"
            typer.echo(f"error: {msg}", err=True)
            raise typer.Exit(1) from None
        except _cli_exits():
            raise  # typer's own exits (also a command's deliberate exit status), usage errors
        except MemoryError:
            typer.echo("error: out of memory (MemoryError): the request is too large for "
                       "this machine", err=True)
            raise typer.Exit(1) from None
        except Exception as exc:  # noqa: BLE001 - last resort: one line, not a traceback
            first = (str(exc) or "").strip().splitlines()
            typer.echo(f"error: {type(exc).__name__}: {first[0] if first else 'no message'} "
                       "(unexpected; please report it with the command)", err=True)
            raise typer.Exit(1) from None

    return wrapper


def check_numbers(**limits) -> None:
    """Validate CLI numbers before any work: ``name=(value, lo, hi, unit[, lo_closed])``;
    value None is allowed (option not given); else finite and lo < value <= hi (lo <= value
    with ``lo_closed``), or one clear message naming the option and the allowed range."""
    for name, (value, lo, hi, unit, *closed) in limits.items():
        if value is None:
            continue
        lo_closed = bool(closed and closed[0])
        flag = "--" + name.replace("_", "-")
        u = f" {unit}" if unit else ""
        ok_lo = value >= lo if lo_closed else value > lo
        if not (math.isfinite(value) and ok_lo and value <= hi):
            raise ValueError(f"{flag} must be a finite number in {'[' if lo_closed else '('}"
                             f"{lo:g}, {hi:g}]{u}, got {value:g}")


def check_out_file(path: str, option: str) -> None:
    """Refuse an output file path before the work: a folder, a path below a file, or a
    folder that cannot be written (missing folders are created by the writers)."""
    import os
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {path} is a folder; give the file to write")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: the folder {parent} is not writable")


def _model_words() -> dict[str, str]:
    """Model lists for help texts, from the model registry (imported only when a help text
    is shown: importing the CLI stays light)."""
    import labqc.materials  # noqa: F401  (registers the built-in models)
    from labqc.identify.priors import models_with
    from labqc.library.plots import plot_kinds
    from labqc.materials.registry import master_curve_models, model_info, registered_models

    mc = master_curve_models()
    infos = [model_info(m) for m in mc]
    moduli: dict[str, list[str]] = {}
    for i in infos:
        moduli.setdefault(i.modulus, []).append(i.key)
    no_shape = [i.key for i in infos if i.shape is None]
    fixed = [f"{f} ({i.key}: {i.param(f).doc or f} {i.param(f).range_text()})"
             for i in infos for f in i.fixed]
    return {
        "models": ", ".join(mc),
        "all_models": ", ".join(registered_models()),
        "shapes": ", ".join(f"{i.shape} ({i.key})" for i in infos if i.shape)
                  + (f"; none for {', '.join(no_shape)}" if no_shape else ""),
        "moduli": ", ".join(f"{k} ({', '.join(v)})" for k, v in moduli.items()),
        "Y_models": ", ".join(models_with("Y_eq")),
        "lambda_models": ", ".join(models_with("lambda_over_E0")),
        "beta_models": ", ".join(models_with("beta")),
        "creep_models": " or ".join((*models_with("lambda_over_E0"), *models_with("beta"))),
        "fixed": "; ".join(fixed) or "no registered model has one",
        "charts": ", ".join(k for k in plot_kinds() if k.endswith("-chart")),
    }


class _ModelHelp(typer.core.TyperCommand):
    """A command whose help texts name the registered models: ``{models}``, ``{shapes}``
    ... (:func:`_model_words`) are filled in when the help is shown."""

    def format_help(self, ctx, formatter):
        words = _model_words()
        for p in self.params:
            text = getattr(p, "help", None)
            if text and "{" in text:
                for k, v in words.items():
                    text = text.replace("{" + k + "}", v)
                p.help = text
        return super().format_help(ctx, formatter)


def parse_params(items: list[str] | None) -> dict[str, float]:
    """Parse ``KEY=VALUE`` strings into floats, with a clear message on malformed input."""
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"parameter {item!r} must have the form KEY=VALUE, e.g. tau=0.76")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"parameter {key}: {value!r} is not a number") from None
    return out


def _progress_printer(quiet: bool):
    """A throttled one-line progress display on stderr for acquire/replay."""
    import time as _time

    state = {"last": 0.0, "shown": False}

    def show(info: dict[str, Any]) -> None:
        if quiet:
            return
        now = _time.monotonic()
        if now - state["last"] < 0.1:
            return
        state["last"], state["shown"] = now, True
        if info.get("phase") == "pretrigger":
            line = f"pre-trigger {info['n']}/{info['of']} samples"
        else:
            line = (f"recording t={info['t']:7.3f} s  {info['n']:7d} samples  "
                    f"lost {info['lost']}  invalid {info['invalid']}  "
                    f"x={1e3 * info['x']:8.3f} mm")
        typer.echo("\r" + line.ljust(78), nl=False, err=True)

    def done() -> None:
        if state["shown"]:
            typer.echo("", err=True)
            state["shown"] = False

    return show, done


def _simulation_progress(quiet: bool):
    """A throttled one-line count of the simulations done, on stderr (design)."""
    import time as _time

    state = {"last": 0.0, "shown": False}

    def show(n: int, x: float, elapsed: float) -> None:
        state["n"], state["elapsed"] = n, elapsed
        now = _time.monotonic()
        if quiet or now - state["last"] < 0.5:
            return
        state["last"], state["shown"] = now, True
        typer.echo(f"\rsimulated {n:4d} impacts ({elapsed:6.1f} s), last at tau/theta = "
                   f"{x:.4g}".ljust(70), nl=False, err=True)

    def done() -> None:
        if state["shown"]:
            typer.echo("", err=True)
        if state.get("n"):
            log.info("simulated %d impacts in %.1f s", state["n"], state["elapsed"])

    return show, done


def _print_shot(res, as_json: bool) -> None:
    if as_json:
        typer.echo(json.dumps(to_jsonable(res.summary())))
        return
    typer.echo(f"trace      {res.path} ({res.status}: {res.end_reason})")
    typer.echo(f"samples    {res.n_samples} at {res.sample_rate:g} Hz, lost {res.n_lost}, "
               f"invalid {res.n_invalid}")
    c = res.contact
    if c:
        typer.echo(f"contact    {c['t_start']:.4f} .. {c['t_end']:.4f} s ({c['method']}), "
                   f"x_max {1e3 * c['x_max']:.3f} mm, V_in {c['V_in']:.3f} m/s, "
                   f"V_out {c['V_out']:.3f} m/s")
    else:
        typer.echo("contact    none detected: check the shot")
    if res.quicklook:
        typer.echo(f"figure     {res.quicklook}")


def _refuse_existing(out: str, overwrite: bool) -> None:
    """A recorded trace is never replaced by accident."""
    from pathlib import Path

    p = Path(out)
    if p.is_dir():
        raise ValueError(f"--out {out} is a folder; give the trace file to write (.h5)")
    if p.exists() and not overwrite:
        raise ValueError(f"{out} exists; a recorded trace is not replaced (choose another "
                         "--out, or --overwrite to replace it)")
