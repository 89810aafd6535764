"""Numerical stress matrix (issue 10, scope 3): extreme materials, extreme impacts, bad data.

Run: ``python benchmarks/stress.py [--out benchmarks/results/stress.md] [--only NAME]
[--timeout 120]``.

Every case goes through the stages a user would use: the solver (``simulate``), the trace
analysis (``analyse_impact`` on a synthetic rig trace), the identification
(``identify_library``; ``refine`` for a few cases) and, for bad data, the command line
(``labqc analyse FILE``, checked for exit status, a one-line message and no traceback). Each
case runs in a forked child process with a hard timeout, so a hang is recorded as a hang; the
child reports stage by stage, so the stages that finished before a hang are kept.

Verdicts:

* ``ok``: a result that agrees with the oracle within the stated tolerance (or a result whose
  reported uncertainty covers the truth);
* ``flagged``: a result outside the oracle's tolerance that carries a validity flag or
  warning saying so;
* ``clear error``: a ``LabqcError`` with a message, where refusing is right (no rebound,
  bad trace...);
* ``WRONG``: a result outside the tolerance without any flag (silently wrong);
* ``CRASH``: an exception that is not a ``LabqcError``, or NaN/inf in a result;
* ``HANG``: the stage did not finish within the timeout.

The issue's names mapped onto labqc's: "λ" is ``LogCreep.lam``; "β → 0.01" is the power-law
creep exponent ``PowerLaw.beta`` (J = (1 + (t/τ)^β)/E0; PL has no α); "α → 0.99" is
``SLS.alpha`` (the relaxing fraction of E0, E_inf = (1 − α)E0), and, read as "the PL exponent
→ 0.99", also ``PowerLaw(beta=0.99)`` (the Maxwell limit β = 1 as oracle). τ/θ uses the Hertz
time θ of the reference impact (R 25 mm, M 6.28 kg, V 0.285 m/s, E 165 kPa: θ = 65.8 ms).

Oracles: Hertz (``labqc.signal.synthetic.hertz_contact``, an independent ODE integration) in
the elastic limits; the exact-convolution solver path (``method="convolution"``, closed-form
∫J, no Dirichlet fit) at tol 1e-4 for every half-space material; an independent Sneddon
sphere integration for the exact-sphere profile; energy bounds for the friction cases;
the known synthetic input (truth of the contact history, or the true material) for the
analysis and the identification.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import machine  # noqa: E402

from labqc.errors import LabqcError, NoReboundError  # noqa: E402
from labqc.identify import ImpactData, Prior, RigSetup, identify_library, refine  # noqa: E402
from labqc.materials import SLS, SRKV, Elastic, LogCreep, Maxwell, PowerLaw  # noqa: E402
from labqc.signal import RigParams, analyse_impact  # noqa: E402
from labqc.signal.synthetic import ContactHistory, hertz_contact, synthetic_trace  # noqa: E402
from labqc.solvers import Impactor, Specimen, simulate  # noqa: E402
from labqc.solvers.hertz import hertz_scales  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RIG_TOML = ROOT / "calibration" / "rig-reference.toml"
R, M, V0, E_REF = 0.025, 6.28, 0.285, 165e3
FRICTION = 0.42076
THETA = hertz_scales(R, M, V0, E_REF).theta
RIG = RigParams(M=M, R=R, surface_position=0.03, friction_force=FRICTION)
SETUP = RigSetup(friction_force=FRICTION)
RANGE_END = 1.01 * 0.05  # ILD 50 mm range with its 1 % reserve

_CHILD = None  # the pipe of the running child


# --------------------------------------------------------------------------- reporting
def emit(**row):
    """Send one finished stage row to the parent (child side)."""
    _CHILD.send(row)


def start(stage):
    _CHILD.send({"_start": stage})


def _fmt(v, p=4):
    if v is None:
        return "None"
    if isinstance(v, float):
        return f"{v:.{p}g}"
    return str(v)


def _short(msg, n=160):
    msg = " ".join(str(msg).split())
    return msg if len(msg) <= n else msg[: n - 3] + "..."


def guarded(stage, fn):
    """Run ``fn() -> (returned, verdict, oracle, value)`` as one stage; exceptions recorded.

    ``fn`` may raise: a LabqcError becomes ``expect_error`` handling by the caller through
    the ``on_error`` attribute of the exception; here: a LabqcError is a "clear error" unless
    the caller expected a result (then the verdict is decided by ``fn.error_verdict``).
    """
    start(stage)
    t0 = time.perf_counter()
    try:
        returned, verdict, oracle, value = fn()
    except LabqcError as exc:
        value = exc
        ev = getattr(fn, "error_verdict", None)
        verdict, oracle = ev(exc) if ev else ("clear error", "a clear refusal is acceptable")
        returned = f"{type(exc).__name__}: {_short(exc)}"
    except Exception as exc:  # noqa: BLE001 - a crash is a finding
        value = exc
        verdict = "CRASH"
        oracle = "must not raise a non-LabqcError"
        tb = traceback.format_exc().strip().splitlines()
        returned = f"{type(exc).__name__}: {_short(exc)} [{_short(tb[-3] if len(tb) > 2 else '')}]"
    dt = time.perf_counter() - t0
    emit(stage=stage, returned=returned, verdict=verdict, oracle=oracle, time=dt)
    return value


def rel(a, b):
    return abs(a - b) / abs(b) if b else abs(a - b)


def finite_result(r):
    vals = [r.u_max, r.t_u, r.a_max, r.t_a, r.v_final, r.t_contact]
    arrs = [r.t, r.u, r.v, r.a]
    return all(math.isfinite(v) for v in vals) and all(np.all(np.isfinite(a)) for a in arrs)


def sim_summary(r):
    s = (f"u_max {_fmt(r.u_max)} m, t_u {_fmt(r.t_u)} s, v_final {_fmt(r.v_final)} m/s, "
         f"t_c {_fmt(r.t_contact)} s, e {_fmt(r.pi['Pi_rest'], 3)}")
    if r.validity:
        s += "; validity: " + "; ".join(_short(w, 90) for w in r.validity)
    return s


def compare_sim(r, ref, tol, what):
    """Features of ``r`` against ``ref`` (dict or result): largest relative error."""
    get = (lambda k: ref[k]) if isinstance(ref, dict) else (lambda k: getattr(ref, k))
    errs = {"u_max": rel(r.u_max, get("u_max")), "t_contact": rel(r.t_contact, get("t_contact")),
            "v_final/V": abs(r.v_final - get("v_final")) / r.impactor.V}
    worst = max(errs, key=errs.get)
    ok = errs[worst] <= tol
    return ok, f"{what}: worst {worst} {errs[worst]:.2g} (tol {tol:g})"


# --------------------------------------------------------------------------- stages
def stage_solver(mat, imp, specimen=None, *, oracle=None, oracle_tol=None, conv=True,
                 expect=None, tol=1e-3):
    """simulate(); compare with the convolution path and/or an analytic oracle.

    ``expect``: None (a result), "no rebound" (NoReboundError is the right answer) or
    "either" (both are physical; a result is checked against the oracles).
    """
    out = {}

    def run():
        r = simulate(mat, imp, specimen, tol=tol)
        out["r"] = r
        if not finite_result(r):
            return sim_summary(r), "CRASH", "NaN/inf in the result", r
        notes, ok = [], True
        if expect == "no rebound":
            return sim_summary(r), "WRONG", "the no-rebound limit: must raise NoReboundError", r
        if conv and (specimen is None or specimen.is_halfspace):
            rc = simulate(mat, imp, specimen, tol=1e-4, method="convolution")
            good, note = compare_sim(r, rc, 5 * tol, "vs convolution tol 1e-4")
            ok &= good
            notes.append(note)
        if oracle is not None:
            good, note = compare_sim(r, oracle, oracle_tol, oracle.get("name", "oracle"))
            ok &= good
            notes.append(note)
        if r.pi["Pi_rest"] > 1 + tol:
            ok = False
            notes.append(f"restitution {r.pi['Pi_rest']:.4g} > 1: energy created")
        verdict = "ok" if ok else ("flagged" if r.validity else "WRONG")
        if ok and r.u_max > imp.R:
            verdict = "flagged" if r.validity else "WRONG"
            notes.append(f"u_max = {r.u_max / imp.R:.3g} R > R: the hemisphere is buried, the "
                         "paraboloid model's answer is not physical; only the u/R flag says so")
        return sim_summary(r), verdict, "; ".join(notes) or "finite, ordered", r

    def on_error(exc):
        if isinstance(exc, NoReboundError) and expect in ("no rebound", "either"):
            return "clear error", "the no-rebound limit: NoReboundError is right"
        if expect in ("no rebound", "either"):
            return "clear error", "a refusal (not the expected NoReboundError)"
        return "clear error", "a result was expected; refusal is clear but loses the case"

    run.error_verdict = on_error
    guarded("solver", run)
    return out.get("r")


def hertz_oracle(Y, V=V0, name="Hertz"):
    h = hertz_contact(Y, R, M, V)
    return {"u_max": h.u_max, "t_contact": h.t_contact, "v_final": h.v_final,
            "name": f"{name} (Y={Y:.3g} Pa)"}


def make_trace(mat, V=V0, friction=FRICTION, seed=3, specimen=None, shape="paraboloid"):
    r = simulate(mat, Impactor(R=R, M=M, V=V, friction=friction, shape=shape), specimen,
                 tol=1e-5 if specimen is None else 1e-4)
    ch = ContactHistory.from_result(r)
    tr, truth = synthetic_trace(ch, V, friction / M, seed=seed)
    return tr, truth, r


KIN_KEYS = ("V", "u_max", "t_u", "v_final", "t_contact")


def judge_kin(kin, truth, floor=0.01, nsig=4.0):
    """Analysis features against the synthetic truth: |err| <= nsig*sigma + floor*|truth|."""
    bad = []
    worst = ""
    wv = -1.0
    for k in KIN_KEYS:
        v, t = getattr(kin, k), truth[k]
        s = kin.uncertainty.get(k, 0.0) or 0.0
        lim = nsig * s + floor * abs(t) + (2.0 / 1200 if k.startswith("t_") else 0.0)
        e = abs(v - t)
        if not math.isfinite(v):
            bad.append(f"{k} not finite")
            continue
        if e / lim > wv:
            wv, worst = e / lim, f"{k} {v:.4g} vs {t:.4g}"
        if e > lim:
            bad.append(f"{k} {v:.4g} vs true {t:.4g}")
    return bad, worst


def relevant(warnings, ignore=("u_max/R",)):
    """Warnings that say something about the problem at hand (the u/R note is on every
    deep-penetration trace of this soft foam and says nothing about units or clipping)."""
    return [w for w in warnings if not any(w.startswith(i) for i in ignore)]


def kin_summary(kin):
    s = (f"V {_fmt(kin.V)}, u_max {_fmt(kin.u_max)}, t_u {_fmt(kin.t_u)}, v_final "
         f"{_fmt(kin.v_final)}, t_c {_fmt(kin.t_contact)}")
    if kin.warnings:
        s += "; warnings: " + "; ".join(_short(w, 90) for w in kin.warnings)
    return s


def stage_analysis(tr, truth, rig=RIG, expect="result", floor=0.01):
    """analyse_impact on a trace; compare with the synthetic truth (None: no truth)."""

    def run():
        kin = analyse_impact(tr, rig)
        if expect == "error":
            w = bool(relevant(kin.warnings))
            bad, _ = judge_kin(kin, truth, floor) if truth else ([], "")
            verdict = ("ok" if truth and not bad else "flagged" if w else "WRONG")
            return (kin_summary(kin), verdict, "a refusal or a flag was expected" + (
                f"; vs truth: {', '.join(bad) or 'within tolerance'}" if truth else ""), kin)
        bad, worst = judge_kin(kin, truth, floor)
        if not bad:
            return kin_summary(kin), "ok", f"truth within 4σ + {floor:.0%} (worst {worst})", kin
        verdict = "flagged" if relevant(kin.warnings) else "WRONG"
        return kin_summary(kin), verdict, "vs truth: " + ", ".join(bad), kin

    def on_error(exc):
        if expect == "error":
            return "clear error", "a refusal is right"
        if expect == "either":
            return "clear error", ("acceptable: the contact is real but marginal for the "
                                   "sensor noise (the message says so)")
        if truth and truth["surface"] + truth["u_max"] > RANGE_END:
            return "clear error", (f"right: surface {truth['surface']} m + u_max "
                                   f"{truth['u_max']:.3g} m leaves the 50 mm sensor range "
                                   "(the synthetic trace is NaN there)")
        return "clear error", "a result was expected (the trace is analysable)"

    run.error_verdict = on_error
    out = guarded("analysis", run)
    return out if not isinstance(out, Exception) else None


def priors_for(mat):
    if mat.name == "SRKV":
        return [Prior("Y_eq", mat.Y_ref, 0.01 * mat.Y_ref)]
    if mat.name == "LOG":
        v = mat.lam / mat.E0
        return [Prior("lambda_over_E0", v, 0.01 * v)]
    return []


def judge_params(idn, mat, nsig=3.0):
    bad, notes = [], []
    for k, v in idn.parameters.items():
        t = mat.params[k]
        s = idn.confidence.get(k, math.inf)
        if not math.isfinite(v):
            bad.append(f"{k} not finite")
            continue
        e = abs(v - t)
        z = e / s if s > 0 and math.isfinite(s) else 0.0
        lo, hi = idn.intervals.get(k, (-math.inf, math.inf))
        notes.append(f"{k} {v:.4g} (true {t:.4g}, ±{s:.2g}, 95 % [{lo:.3g}, {hi:.3g}])")
        if z > nsig:
            bad.append(f"{k} off by {z:.1f}σ")
        elif not lo <= t <= hi and z > 2.0:
            bad.append(f"{k}: truth outside the reported 95 % interval")
    return bad, notes


def stage_identify(kin, tr, mat, model, setup=SETUP, expect="result", do_refine=False,
                   refine_start=None):
    """identify_library; then refine from it (``do_refine``) or, when the library refuses,
    from ``refine_start`` (a parameter dict near the truth: what a user would try)."""
    out = {}

    def run():
        imp = ImpactData.from_kinematics(kin, tr)
        idn = identify_library(imp, model, setup, priors=priors_for(mat))
        out["imp"], out["idn"] = imp, idn
        return _judge_idn(idn, mat, expect)

    run.error_verdict = _idn_error(expect)
    guarded("identify_library", run)
    start_pt = out.get("idn") if do_refine else None
    label = "refine (from library)"
    if start_pt is None and refine_start is not None:
        start_pt = refine_start
        label = "refine (from " + ", ".join(f"{k} {v:.4g}" for k, v in refine_start.items()) + ")"
    if start_pt is not None:
        def run_ref():
            imp = ImpactData.from_kinematics(kin, tr)
            idr = refine(imp, model, start_pt, setup, priors=priors_for(mat))
            s, verdict, oracle, _ = _judge_idn(idr, mat, expect)
            st = idr.refinement or {}
            s += f"; status {st.get('status')}, chi2_red {st.get('chi2_red', math.nan):.3g}"
            return s, verdict, oracle, idr

        run_ref.error_verdict = _idn_error(expect)
        guarded(label, run_ref)


def _judge_idn(idn, mat, expect):
    bad, notes = judge_params(idn, mat)
    s = ", ".join(notes)
    if idn.warnings:
        s += "; warnings: " + "; ".join(_short(w, 90) for w in idn.warnings)
    if not bad:
        return s, "ok", "truth within 3 reported σ", idn
    return s, ("flagged" if idn.warnings else "WRONG"), "vs true material: " + ", ".join(bad), idn


def _idn_error(expect):
    def on_error(exc):
        if expect == "error":
            return "clear error", "a refusal is right"
        return "clear error", "outside what the library covers (refusal, nothing extrapolated)"

    return on_error


def stage_cli(path, args=(), expect="error", truth=None):
    """labqc analyse FILE: exit status, one line on error, no traceback."""

    def run():
        exe = shutil.which("labqc")
        cmd = ([exe] if exe else [sys.executable, "-m", "labqc.cli"]) + ["analyse", str(path),
                                                                           *args, "--json"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        err = p.stderr.strip()
        tb = "Traceback" in p.stderr or "Traceback" in p.stdout
        if p.returncode == 0:
            try:
                js = json.loads(p.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                return f"exit 0, no JSON: {_short(p.stdout)}", "CRASH", "JSON expected", None
            s = (f"exit 0: V {_fmt(js.get('V'))}, u_max {_fmt(js.get('u_max'))}, v_final "
                 f"{_fmt(js.get('v_final'))}")
            warns = js.get("warnings") or []
            if warns:
                s += "; warnings: " + "; ".join(_short(w, 80) for w in warns)
            if truth is not None:
                bad = [k for k in ("V", "u_max", "v_final")
                       if js.get(k) is None or rel(js[k], truth[k]) > 0.03]
                if not bad:
                    return s, "ok", "V, u_max, v_final within 3 % of the truth", js
                return s, ("flagged" if warns else "WRONG"), f"off: {', '.join(bad)}", js
            return s, ("flagged" if warns else "WRONG"), "a refusal was expected", js
        lines = [ln for ln in err.splitlines() if ln.strip()]
        one = len(lines) == 1 and lines[0].startswith("error:")
        s = f"exit {p.returncode}: {_short(err, 150)}"
        if tb:
            return s, "CRASH", "traceback printed", None
        if p.returncode == 1 and one:
            return s, ("clear error" if expect == "error" else "clear error"), (
                "one line, exit 1" + ("" if expect == "error" else
                                      "; a result was expected")), None
        return s, "CRASH", "expected one 'error:' line and exit 1", None

    guarded("CLI analyse", run)


# --------------------------------------------------------------------------- cases
CASES: list[tuple[str, str, object]] = []


def case(name, group):
    def deco(fn):
        CASES.append((name, group, fn))
        return fn

    return deco


def stage_material(mat):
    """J, R over 12 decades of t/tau: finite, J non-decreasing, R non-increasing,
    0 <= J(t) R(t) <= 1 (a theorem for linear viscoelastic materials); Dirichlet fit error
    over the solver's window."""

    def run():
        t = mat.tau * np.logspace(-6, 6, 121)
        J, Rt = np.asarray(mat.J(t), float), np.asarray(mat.R(t), float)
        notes = []
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(Rt))):
            return "NaN/inf in J or R", "CRASH", "finite J, R", None
        if np.any(np.diff(J) < -1e-12 * J[1:]):
            notes.append("J decreases")
        if np.any(np.diff(Rt) > 1e-9 * np.abs(Rt[:-1]) + 1e-300):
            notes.append("R increases")
        jr = J * Rt
        if np.any(jr > 1 + 1e-6) or np.any(jr < -1e-12):
            notes.append(f"J·R outside [0, 1]: {jr.min():.3g}..{jr.max():.3g}")
        ser = mat.dirichlet(1e-6 * THETA, 1e3 * THETA, rtol=1e-6)
        ret = (f"J·R in [{jr.min():.3g}, {jr.max():.3g}]; Dirichlet fit {ser.J_i.size} terms, "
               f"max rel. error {ser.max_rel_error:.2g} over 1e-6..1e3 theta")
        if ser.max_rel_error > 1e-4:
            notes.append(f"Dirichlet fit error {ser.max_rel_error:.2g} > 1e-4")
        return ret, ("WRONG" if notes else "ok"), "; ".join(notes) or (
            "J up, R down, 0 <= J·R <= 1, fit <= 1e-4"), None

    guarded("material J, R", run)


def material_chain(mat, model, *, oracle=None, oracle_tol=None, expect_solver=None,
                   do_refine=False, V=V0, refine_start=None):
    stage_material(mat)
    imp = Impactor(R=R, M=M, V=V)
    r = stage_solver(mat, imp, oracle=oracle, oracle_tol=oracle_tol, expect=expect_solver)
    if r is None:
        # no frictionless rebound: with friction there is none either; nothing to analyse
        emit(stage="analysis", returned="not run: no rebound, so no rebound trace",
             verdict="n/a", oracle="", time=0.0)
        return
    start("trace synthesis")
    try:
        tr, truth, _ = make_trace(mat, V=V)
    except NoReboundError as exc:
        emit(stage="analysis", returned=f"not run: with the rig friction {_short(exc, 80)}",
             verdict="n/a", oracle="", time=0.0)
        return
    kin = stage_analysis(tr, truth)
    if kin is not None:
        stage_identify(kin, tr, mat, model, do_refine=do_refine, refine_start=refine_start)


def _near(mat, factor=1.1, shape=None):
    """A refinement start near the truth: modulus and tau x factor, shape as given."""
    p = {k: v for k, v in mat.params.items() if k != "nu"}
    for k in p:
        if k in ("E", "E0", "E_inf", "tau"):
            p[k] *= factor
    if shape is not None:
        p.update(shape)
    return p


def _th(pi):
    return pi * THETA


@case("SRKV gamma=0.999 (tau=0.76 s, Pi_tt=11.6)", "material")
def c_srkv_g999():
    mat = SRKV(E_inf=E_REF, gamma=0.999, tau=0.76)
    material_chain(mat, "SRKV", do_refine=True, refine_start=_near(mat, shape={"gamma": 0.995}))


@case("SRKV gamma=0.9999 (tau=0.76 s)", "material")
def c_srkv_g9999():
    material_chain(SRKV(E_inf=E_REF, gamma=0.9999, tau=0.76), "SRKV")


@case("SRKV gamma=0.9, tau/theta=1e-4", "material")
def c_srkv_fast():
    material_chain(SRKV(E_inf=E_REF, gamma=0.9, tau=_th(1e-4)), "SRKV",
                   oracle=hertz_oracle(E_REF, name="Hertz relaxed E_inf"), oracle_tol=0.01)


@case("SRKV gamma=0.9, tau/theta=1e4", "material")
def c_srkv_slow():
    # sqrt kernel: at tau/theta = 1e4 the creep is still ~6 % of J0 over the impact; the
    # glassy Hertz value is a bound (u_max >= it), the convolution path the oracle
    mat = SRKV(E_inf=E_REF, gamma=0.9, tau=_th(1e4))
    material_chain(mat, "SRKV", oracle=hertz_oracle(E_REF / 0.1, name="Hertz glassy E_inf/(1-g)"),
                   oracle_tol=0.15)


@case("MX tau/theta=1e-4", "material")
def c_mx_fast():
    material_chain(Maxwell(E=E_REF, tau=_th(1e-4)), "MX", expect_solver="no rebound")


@case("MX tau/theta=1e4", "material")
def c_mx_slow():
    material_chain(Maxwell(E=E_REF, tau=_th(1e4)), "MX", oracle=hertz_oracle(E_REF),
                   oracle_tol=0.005)


@case("SLS alpha=0.5, tau/theta=1e-4", "material")
def c_sls_fast():
    material_chain(SLS(E0=E_REF, alpha=0.5, tau=_th(1e-4)), "SLS",
                   oracle=hertz_oracle(0.5 * E_REF, name="Hertz relaxed (1-a)E0"),
                   oracle_tol=0.005)


@case("SLS alpha=0.5, tau/theta=1e4", "material")
def c_sls_slow():
    material_chain(SLS(E0=E_REF, alpha=0.5, tau=_th(1e4)), "SLS",
                   oracle=hertz_oracle(E_REF, name="Hertz glassy E0"), oracle_tol=0.005)


@case("SLS alpha=0.99, tau/theta=1", "material")
def c_sls_a99():
    mat = SLS(E0=E_REF, alpha=0.99, tau=_th(1.0))
    material_chain(mat, "SLS", refine_start=_near(mat, shape={"alpha": 0.97}))


@case("LOG lam=1, tau/theta=1e-4", "material")
def c_log_fast():
    material_chain(LogCreep(E0=E_REF, lam=1.0, tau=_th(1e-4)), "LOG", expect_solver="either")


@case("LOG lam=1, tau/theta=1e4", "material")
def c_log_slow():
    mat = LogCreep(E0=E_REF, lam=1.0, tau=_th(1e4))
    material_chain(mat, "LOG", oracle=hertz_oracle(E_REF, name="Hertz E0"), oracle_tol=0.005,
                   do_refine=True, refine_start=_near(mat, shape={"lam": 1.2}))


@case("LOG lam=1, tau/theta=1e-4, exact sphere (u_max > R with the paraboloid)", "material")
def c_log_fast_sphere():
    stage_solver(LogCreep(E0=E_REF, lam=1.0, tau=_th(1e-4)),
                 Impactor(R=R, M=M, V=V0, shape="sphere"), conv=False, expect="either")


@case("LOG lam=1000, tau/theta=1", "material")
def c_log_lam1000():
    material_chain(LogCreep(E0=E_REF, lam=1000.0, tau=_th(1.0)), "LOG", expect_solver="either")


@case("LOG lam=1000, tau/theta=1e4", "material")
def c_log_lam1000_slow():
    material_chain(LogCreep(E0=E_REF, lam=1000.0, tau=_th(1e4)), "LOG", expect_solver="either")


@case("PL beta=0.01, tau/theta=1", "material")
def c_pl_b001():
    # J = (1 + (t/tau)^0.01)/E0 ~ 2/E0 over the impact: Hertz with E0/2 within ~2 %
    mat = PowerLaw(E0=E_REF, beta=0.01, tau=_th(1.0))
    material_chain(mat, "PL", oracle=hertz_oracle(E_REF / 2, name="Hertz E0/2"),
                   oracle_tol=0.03, do_refine=True,
                   refine_start=_near(mat, shape={"beta": 0.05}))


@case("PL beta=0.99, tau/theta=1 (exponent -> 1: Maxwell)", "material")
def c_pl_b099():
    imp = Impactor(R=R, M=M, V=V0)
    rm = simulate(Maxwell(E=E_REF, tau=_th(1.0)), imp, tol=1e-5)
    material_chain(PowerLaw(E0=E_REF, beta=0.99, tau=_th(1.0)), "PL",
                   oracle={"u_max": rm.u_max, "t_contact": rm.t_contact,
                           "v_final": rm.v_final, "name": "Maxwell (beta=1) limit"},
                   oracle_tol=0.05)


@case("constructor limits: gamma=1, beta=0, alpha=1, lam=0, tau=0, E=nan, beta=1.5", "material")
def c_limits():
    bad = [("SRKV gamma=1", lambda: SRKV(E_inf=E_REF, gamma=1.0, tau=1.0)),
           ("PL beta=0", lambda: PowerLaw(E0=E_REF, beta=0.0, tau=1.0)),
           ("PL beta=1.5", lambda: PowerLaw(E0=E_REF, beta=1.5, tau=1.0)),
           ("SLS alpha=1", lambda: SLS(E0=E_REF, alpha=1.0, tau=1.0)),
           ("LOG lam=0", lambda: LogCreep(E0=E_REF, lam=0.0, tau=1.0)),
           ("MX tau=0", lambda: Maxwell(E=E_REF, tau=0.0)),
           ("SRKV E_inf=nan", lambda: SRKV(E_inf=math.nan, gamma=0.5, tau=1.0))]
    for name, make in bad:
        def run(make=make):
            m = make()
            return f"accepted: {m!r}", "WRONG", "must be refused", m

        run.error_verdict = lambda exc: ("clear error", "refused with the allowed range")
        guarded(f"constructor {name}", run)


# ---- extreme impacts
def _sneddon_sphere(Y, V):
    """Independent exact-sphere (Sneddon) elastic impact: u_max, t_contact, v_final."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def depth(a):
        return 0.5 * a * math.log((R + a) / (R - a))

    def force(d):
        if d <= 0:
            return 0.0
        a = brentq(lambda a: depth(a) - d, 1e-12, R * (1 - 1e-12))
        return 0.5 * Y * ((a * a + R * R) * math.log((R + a) / (R - a)) - 2 * a * R)

    def rhs(_t, y):
        return [y[1], -force(y[0]) / M]

    def back(_t, y):
        return y[0]

    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0, 1.0), [0.0, V], rtol=1e-10, atol=1e-13, events=back,
                    max_step=1e-4, dense_output=True)
    tc = float(sol.t_events[0][0])
    tt = np.linspace(0, tc, 20001)
    return {"u_max": float(sol.sol(tt)[0].max()), "t_contact": tc,
            "v_final": float(-sol.y_events[0][0][1]), "name": "Sneddon sphere (independent ODE)"}


def _E_for_ratio(ratio, V):
    # Hertz: u_max = (15 M V^2 / (16 Y sqrt R))^(2/5)
    return 15 * M * V * V / (16 * math.sqrt(R) * (ratio * R) ** 2.5)


@case("u_max/R ~ 0.3, V=0.5 m/s, elastic, paraboloid", "impact")
def c_deep_parab():
    V = 0.5
    E = _E_for_ratio(0.3, V)
    mat = Elastic(E=E)
    stage_solver(mat, Impactor(R=R, M=M, V=V), oracle=hertz_oracle(E, V=V), oracle_tol=0.005,
                 conv=False)


@case("u_max/R ~ 0.3, V=0.5 m/s, elastic, exact sphere", "impact")
def c_deep_sphere():
    V = 0.5
    E = _E_for_ratio(0.3, V)
    r = stage_solver(Elastic(E=E), Impactor(R=R, M=M, V=V, shape="sphere"),
                     oracle=_sneddon_sphere(E, V), oracle_tol=0.005, conv=False)
    if r is not None:
        h = hertz_contact(E, R, M, V)
        emit(stage="note", returned=f"sphere u_max {r.u_max:.4g} m vs paraboloid "
             f"{h.u_max:.4g} m ({100 * (r.u_max / h.u_max - 1):+.2g} %)", verdict="info",
             oracle="profile difference at u/R = 0.3", time=0.0)


@case("u_max/R ~ 0.3, SRKV g=0.5 tau=theta, V=0.5, sphere trace vs paraboloid library",
      "impact")
def c_deep_chain():
    V = 0.5
    E = _E_for_ratio(0.3, V) / 1.5  # SRKV stiffens during the impact
    mat = SRKV(E_inf=E, gamma=0.5, tau=hertz_scales(R, M, V, E).theta)
    stage_solver(mat, Impactor(R=R, M=M, V=V, shape="sphere"), conv=False)
    start("trace synthesis")
    tr, truth, _ = make_trace(mat, V=V, shape="sphere")
    kin = stage_analysis(tr, truth)
    if kin is not None:
        stage_identify(kin, tr, mat, "SRKV")  # paraboloid master curves on a sphere impact
        stage_identify(kin, tr, mat, "SRKV", setup=RigSetup(friction_force=FRICTION,
                                                            shape="sphere"))


@case("reference foam (u_max/R = 0.22), exact-sphere trace, paraboloid library", "impact")
def c_ref_sphere():
    mat = SRKV(E_inf=E_REF, gamma=0.97, tau=0.76)
    start("trace synthesis")
    tr, truth, r = make_trace(mat, shape="sphere")
    emit(stage="note", returned=f"sphere trace: u_max {r.u_max:.4g} m (u/R {r.u_max / R:.3g}), "
         f"validity: {'; '.join(r.validity) or 'none'}", verdict="info", oracle="", time=0.0)
    kin = stage_analysis(tr, truth)
    if kin is not None:
        stage_identify(kin, tr, mat, "SRKV")
        stage_identify(kin, tr, mat, "SRKV", setup=RigSetup(friction_force=FRICTION,
                                                            shape="sphere"))


def _friction_case(V):
    mat = SRKV(E_inf=E_REF, gamma=0.97, tau=0.76)
    imp = Impactor(R=R, M=M, V=V, friction=FRICTION)
    out = {}

    def run():
        r = simulate(mat, imp, tol=1e-3)
        out["r"] = r
        if not finite_result(r):
            return sim_summary(r), "CRASH", "NaN in result", r
        # energy: the specimen cannot give back more than it got, friction work removed
        e_in = 0.5 * M * V * V
        e_out = 0.5 * M * r.v_final ** 2
        w_f = FRICTION * (2 * r.u_max - float(r.u[-1]))
        r0 = simulate(mat, Impactor(R=R, M=M, V=V), tol=1e-3)
        ok = e_out <= e_in - w_f + 1e-3 * e_in and r.v_final < r0.v_final
        note = (f"energy: out {e_out:.3g} J <= in {e_in:.3g} J - friction work {w_f:.3g} J; "
                f"v_final < frictionless {r0.v_final:.4g}")
        return sim_summary(r), "ok" if ok else "WRONG", note, r

    def on_error(exc):
        if isinstance(exc, NoReboundError):
            return "clear error", (f"no-rebound limit: KE {0.5 * M * V * V:.3g} J vs friction "
                                   "work over the penetration")
        return "clear error", "a NoReboundError or a result was expected"

    run.error_verdict = on_error
    guarded("solver", run)
    r = out.get("r")
    if r is None:  # the sled stops in the foam: the bad-data case "no rebound" covers it
        return
    ch = ContactHistory.from_result(r)
    tr, truth = synthetic_trace(ch, V, FRICTION / M, seed=5)
    kin = stage_analysis(tr, truth, floor=0.03, expect="either" if V <= 0.02 else "result")
    if kin is not None:
        stage_identify(kin, tr, mat, "SRKV")


@case("V=0.05 m/s, rig friction 0.42 N (SRKV reference foam)", "impact")
def c_slow05():
    _friction_case(0.05)


@case("V=0.02 m/s, rig friction 0.42 N (SRKV reference foam)", "impact")
def c_slow02():
    _friction_case(0.02)


@case("V=0.01 m/s, rig friction 0.42 N (SRKV reference foam)", "impact")
def c_slow01():
    _friction_case(0.01)


def _narrow(Rs, H=0.05):
    mat = SRKV(E_inf=E_REF, gamma=0.9, tau=THETA)
    imp = Impactor(R=R, M=M, V=V0)
    wide = simulate(mat, imp, Specimen(thickness=H, radius=0.2), tol=1e-3)
    out = {}

    def run():
        r = simulate(mat, imp, Specimen(thickness=H, radius=Rs), tol=1e-3)
        out["r"] = r
        if not finite_result(r):
            return sim_summary(r), "CRASH", "NaN", r
        c = float(np.max(r.contact_radius))
        flagged = any("specimen" in w and "radius" in w for w in r.validity)
        ordered = r.u_max >= wide.u_max * (1 - 1e-3)
        fine = simulate(mat, imp, Specimen(thickness=H, radius=Rs), tol=1e-4)
        conv_ok, conv_note = compare_sim(r, fine, 5e-3, "vs FE tol 1e-4")
        note = (f"contact radius {c * 1e3:.3g} mm of R_s {Rs * 1e3:.3g} mm; u_max vs wide "
                f"(R_s 200 mm) {r.u_max / wide.u_max:.4g} (a narrow block is softer); "
                + conv_note)
        if not (ordered and conv_ok):
            return sim_summary(r), "flagged" if flagged else "WRONG", note, r
        return sim_summary(r), "ok" if (c < 0.1 * Rs or flagged) else "WRONG", note, r

    guarded("solver (FE)", run)
    r = out.get("r")
    if r is not None:
        start("trace synthesis")
        tr, truth, _ = make_trace(mat, specimen=Specimen(thickness=H, radius=Rs))
        kin = stage_analysis(tr, truth)
        if kin is not None:
            stage_identify(kin, tr, mat, "SRKV",
                           setup=RigSetup(friction_force=FRICTION, thickness=H, radius=Rs))


@case("contact radius ~ 0.8 R_s: FE layer H=50 mm, R_s=15 mm", "impact")
def c_narrow15():
    _narrow(0.015)


@case("contact radius ~ 0.8 R_s: FE layer H=50 mm, R_s=18 mm", "impact")
def c_narrow18():
    _narrow(0.018)


@case("contact radius ~ 0.7 R_s: FE layer H=50 mm, R_s=20 mm", "impact")
def c_narrow20():
    _narrow(0.020)


@case("contact radius ~ 0.5 R_s: FE layer H=50 mm, R_s=25 mm", "impact")
def c_narrow25():
    _narrow(0.025)


# ---- bad data
_BASE = {}


def base_trace():
    if not _BASE:
        mat = SRKV(E_inf=E_REF, gamma=0.97, tau=0.76)
        tr, truth, _ = make_trace(mat, seed=11)
        _BASE.update(mat=mat, tr=tr, truth=truth)
    return _BASE["tr"], _BASE["truth"], _BASE["mat"]


def _write_csv(path, t, x, valid=None, header=("time_s", "position_m")):
    cols = [t, x] + ([valid.astype(int)] if valid is not None else [])
    hdr = ",".join(header + (("valid",) if valid is not None else ()))
    body = "\n".join(",".join("nan" if (isinstance(v, float) and math.isnan(v)) else
                              (f"{v:.10g}" if isinstance(v, float) else str(v))
                              for v in row) for row in zip(*[list(c) for c in cols],
                                                          strict=True))
    Path(path).write_text(hdr + "\n" + body + "\n")
    return path


def bad_data(name, mutate, expect, *, header=("time_s", "position_m"), identify=False,
             raw=None):
    """Mutate the base trace, write a CSV, analyse in Python and with the CLI."""
    from labqc.io import read_trace
    from labqc.trace import Trace

    tr, truth, mat = base_trace()
    d = Path(tempfile.mkdtemp(prefix="labqc-stress-"))
    path = d / f"{name}.csv"
    if raw is not None:
        path = raw(tr, d)
    else:
        t, x = np.array(tr.t), np.array(tr.x)
        t, x, valid = mutate(t, x, truth)
        _write_csv(path, t, x, valid, header)
    ttruth = truth if expect == "result" else (truth if expect == "either" else None)
    start("read")
    try:
        tr2 = read_trace(path)
    except LabqcError as exc:
        emit(stage="read_trace", returned=f"{type(exc).__name__}: {_short(exc)}",
             verdict="clear error", oracle="a refusal at reading", time=0.0)
        tr2 = None
    except Exception as exc:  # noqa: BLE001
        emit(stage="read_trace", returned=f"{type(exc).__name__}: {_short(exc)}",
             verdict="CRASH", oracle="must not raise a non-LabqcError", time=0.0)
        tr2 = None
    if tr2 is not None:
        assert isinstance(tr2, Trace)
        kin = stage_analysis(tr2, ttruth, expect="result" if expect == "result" else "error")
        if kin is not None and identify:
            stage_identify(kin, tr2, mat, "SRKV")
    stage_cli(path, ("--rig", str(RIG_TOML)), expect="result" if expect == "result" else
              "error", truth=ttruth)
    shutil.rmtree(d, ignore_errors=True)


def _contact_index(t, truth):
    return int(np.searchsorted(t, truth["t_onset"] + truth["t_u"]))


@case("clean trace (baseline)", "bad data")
def c_clean():
    bad_data("clean", lambda t, x, tr: (t, x, None), "result", identify=True)


@case("dropout: 2 NaN samples at the peak (bridgeable)", "bad data")
def c_drop2():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        x[i:i + 2] = np.nan
        return t, x, None

    bad_data("drop2", m, "result", identify=True)


@case("dropout: 12 NaN samples in the contact", "bad data")
def c_drop12():
    def m(t, x, truth):
        i = _contact_index(t, truth) - 6
        x[i:i + 12] = np.nan
        return t, x, None

    bad_data("drop12", m, "error")


@case("dropout: 12 missing rows (time gap) in the contact", "bad data")
def c_gap12():
    def m(t, x, truth):
        i = _contact_index(t, truth) - 6
        keep = np.ones(t.size, bool)
        keep[i:i + 12] = False
        return t[keep], x[keep], None

    bad_data("gap12", m, "error")


@case("sensor error values: valid=0 on 3 isolated samples", "bad data")
def c_err_valid():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        v = np.ones(t.size, bool)
        for j in (i - 40, i, i + 30):
            v[j] = False
            x[j] = np.nan
        return t, x, v

    bad_data("errvalid", m, "result")


@case("sensor error codes written as positions (262076 counts as m, 0.0)", "bad data")
def c_err_codes():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        x[i - 40] = 262076.0
        x[i + 3] = 0.0
        x[i + 30] = 262082.0
        return t, x, None

    bad_data("errcodes", m, "result")


@case("isolated spikes: +3 mm on 5 samples (one at the peak)", "bad data")
def c_spikes():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        for j in (20, i - 50, i, i + 25, t.size - 30):
            x[j] += 3e-3
        return t, x, None

    bad_data("spikes", m, "result", identify=True)


@case("sub-threshold spikes: +0.5 mm on 3 samples (one at the peak)", "bad data")
def c_small_spikes():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        for j in (i - 50, i, i + 25):
            x[j] += 0.5e-3
        return t, x, None

    bad_data("smallspikes", m, "either", identify=True)


@case("sub-threshold bursts: +0.1 mm on 2 samples at the peak, -0.1 mm on 3 in the "
      "rebound", "bad data")
def c_bursts():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        x[i:i + 2] += 0.1e-3
        x[i + 25:i + 28] -= 0.1e-3
        return t, x, None

    bad_data("bursts", m, "either", identify=True)


@case("clipped (saturated) peak: top 1 mm cut", "bad data")
def c_clip():
    def m(t, x, truth):
        top = np.nanmax(x) - 1e-3
        return t, np.minimum(x, top), None

    bad_data("clip", m, "error")


@case("clipped peak: top 0.2 mm cut", "bad data")
def c_clip02():
    def m(t, x, truth):
        top = np.nanmax(x) - 0.2e-3
        return t, np.minimum(x, top), None

    bad_data("clip02", m, "error")


@case("reversed sign (x -> -x)", "bad data")
def c_neg():
    bad_data("neg", lambda t, x, tr: (t, -x, None), "error")


@case("reversed direction within the range (x -> 0.06 - x)", "bad data")
def c_mirror():
    bad_data("mirror", lambda t, x, tr: (t, 0.06 - x, None), "error")


@case("positions in mm under a position_m header", "bad data")
def c_mm():
    bad_data("mm", lambda t, x, tr: (t, 1e3 * x, None), "error")


@case("control: positions in mm under a position_mm header", "bad data")
def c_mm_ok():
    bad_data("mm_ok", lambda t, x, tr: (t, 1e3 * x, None), "result",
             header=("time_s", "position_mm"))


@case("control: time in ms under a time_ms header", "bad data")
def c_ms_ok():
    bad_data("ms_ok", lambda t, x, tr: (1e3 * t, x, None), "result",
             header=("time_ms", "position_m"))


@case("dropout: 20 NaN samples in the approach free run", "bad data")
def c_drop_free():
    def m(t, x, truth):
        x[20:40] = np.nan
        return t, x, None

    bad_data("dropfree", m, "either")


@case("time in ms under a time_s header", "bad data")
def c_ms():
    bad_data("ms", lambda t, x, tr: (1e3 * t, x, None), "error", identify=True)


@case("no contact: free run only", "bad data")
def c_nocontact():
    def m(t, x, truth):
        n = int(truth["t_onset"] * 1200) - 5
        tt = np.arange(2 * n) / 1200.0
        xx = 0.03 - V0 * (n / 1200.0) + V0 * tt - 0.5 * FRICTION / M * tt ** 2
        xx += np.random.default_rng(1).normal(0, 2e-6, tt.size)
        return tt, xx - 0.01, None

    bad_data("nocontact", m, "error")


@case("no rebound: the sled stops in the specimen", "bad data")
def c_norebound():
    def m(t, x, truth):
        i = _contact_index(t, truth)
        x[i:] = x[i] + np.random.default_rng(2).normal(0, 2e-6, x.size - i)
        return t, x, None

    bad_data("norebound", m, "error")


@case("truncated CSV: cut mid-line during the rebound", "bad data")
def c_trunc_csv():
    def raw(tr, d):
        p = _write_csv(d / "full.csv", np.array(tr.t), np.array(tr.x))
        txt = p.read_text()
        _, truth, _ = base_trace()
        i = int((truth["t_onset"] + truth["t_contact"] * 0.8) * 1200)
        lines = txt.splitlines()
        cut = "\n".join(lines[: i + 1]) + "\n" + lines[i + 1][:9]
        q = d / "trunc.csv"
        q.write_text(cut)
        return q

    bad_data("trunc", None, "error", raw=raw)


@case("truncated CSV: last line cut mid-number after the rebound run", "bad data")
def c_trunc_tail():
    def raw(tr, d):
        p = _write_csv(d / "full.csv", np.array(tr.t), np.array(tr.x))
        txt = p.read_text().rstrip("\n")
        q = d / "tail.csv"
        q.write_text(txt[:-7])
        return q

    bad_data("tail", None, "result", raw=raw)


@case("truncated HDF5 file (60 % of the bytes)", "bad data")
def c_trunc_h5():
    def raw(tr, d):
        from labqc.io import write_trace
        p = d / "full.h5"
        write_trace(tr, p)
        b = p.read_bytes()
        q = d / "trunc.h5"
        q.write_bytes(b[: int(0.6 * len(b))])
        return q

    bad_data("trunch5", None, "error", raw=raw)


# --------------------------------------------------------------------------- driver
def _child(fn, conn):
    global _CHILD
    _CHILD = conn
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - a crash outside a stage (setup code)
        tb = traceback.format_exc().strip().splitlines()
        conn.send({"stage": "(case setup)", "returned": f"{type(exc).__name__}: "
                   f"{_short(exc)} [{_short(tb[-3] if len(tb) > 2 else '')}]",
                   "verdict": "CRASH" if not isinstance(exc, LabqcError) else "clear error",
                   "oracle": "", "time": 0.0})
    conn.send({"_done": True})
    conn.close()


def run_case(fn, timeout):
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_child, args=(fn, child))
    t0 = time.perf_counter()
    p.start()
    child.close()
    rows, current, done = [], None, False
    while not done:
        left = timeout - (time.perf_counter() - t0)
        if left <= 0 or not parent.poll(left):
            break
        try:
            msg = parent.recv()
        except EOFError:
            break
        if "_start" in msg:
            current = (msg["_start"], time.perf_counter())
        elif "_done" in msg:
            done = True
        else:
            rows.append(msg)
            current = None
    if not done:
        if p.is_alive():
            p.kill()
            stage = current[0] if current else "?"
            el = time.perf_counter() - (current[1] if current else t0)
            rows.append({"stage": stage, "returned": f"no answer within the {timeout:g} s "
                         "case timeout (killed)", "verdict": "HANG", "oracle": "", "time": el})
        else:
            rows.append({"stage": current[0] if current else "?", "returned":
                         f"child died (exit code {p.exitcode})", "verdict": "CRASH",
                         "oracle": "", "time": 0.0})
    p.join(5)
    return rows


_RANK = {"CRASH": 0, "HANG": 1, "WRONG": 2, "flagged": 3, "clear error": 4, "ok": 5,
         "info": 6, "n/a": 7}


def compact_table(table):
    """One row per case: the stages with their verdicts; what the most notable stage
    returned (the worst verdict; among equals the last stage)."""
    out = ["| case | stages: verdict | what labqc returns (most notable stage) | verdict |",
           "|---|---|---|---|"]
    cases = []
    for r in table:
        if not cases or cases[-1][0] != r["case"]:
            cases.append((r["case"], []))
        cases[-1][1].append(r)
    for name, rows in cases:
        st = "; ".join(f"{r['stage']}: {r['verdict']}" for r in rows if r["verdict"] != "info")
        key = min(reversed(rows), key=lambda r: _RANK.get(r["verdict"], 9))
        ret = _short(f"{key['stage']}: {key['returned']}", 150).replace("|", "/")
        out.append(f"| {name} | {st} | {ret} | {key['verdict']} |")
    return "\n".join(out)


def warm():
    mat = SRKV(E_inf=E_REF, gamma=0.97, tau=0.76)
    tr, truth, _ = make_trace(mat)
    kin = analyse_impact(tr, RIG)
    identify_library(ImpactData.from_kinematics(kin, tr), "SRKV", SETUP, priors=priors_for(mat))
    simulate(mat, Impactor(), tol=1e-4, method="convolution")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "stress.md"))
    ap.add_argument("--timeout", type=float, default=150.0, help="per case [s]")
    ap.add_argument("--only", default=None, help="substring of the case names to run")
    ap.add_argument("--compact", default=None, help="also write the one-row-per-case table")
    a = ap.parse_args()
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    mline = machine("scipy", "numba")
    print(f"Machine: {mline}", flush=True)
    t0 = time.perf_counter()
    warm()
    print(f"warm-up {time.perf_counter() - t0:.1f} s", flush=True)
    table = []
    for name, group, fn in CASES:
        if a.only and a.only not in name:
            continue
        rows = run_case(fn, a.timeout)
        for r in rows:
            r.update(case=name, group=group)
            table.append(r)
            print(f"[{r['verdict']:>11}] {name} | {r['stage']} | {r['returned']} | "
                  f"{r['oracle']} | {r['time']:.2f} s", flush=True)
    counts = {}
    for r in table:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    lines = ["# Stress matrix", "", f"Machine: {mline}", "",
             f"Case timeout {a.timeout:g} s; oracle R = {R} m, M = {M} kg, V = {V0} m/s, "
             f"E_ref = {E_REF:g} Pa, theta = {THETA:.4g} s, rig friction {FRICTION} N.", "",
             "Verdicts: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), "",
             "| group | case | stage | what labqc returns | oracle / check | verdict | time |",
             "|---|---|---|---|---|---|---|"]
    for r in table:
        cell = r["returned"].replace("|", "/")
        lines.append(f"| {r['group']} | {r['case']} | {r['stage']} | {cell} | "
                     f"{r['oracle'].replace('|', '/')} | {r['verdict']} | {r['time']:.2f} s |")
    text = "\n".join(lines) + "\n"
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    if a.compact:
        Path(a.compact).write_text(compact_table(table) + "\n")
    print(f"\n{', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}; wrote {a.out}")


if __name__ == "__main__":
    main()
