"""The pages of the lot QC report, each drawn from a :class:`labqc.qc.LotResult`.

Order: cover (product, lot, verdict with reasons, date, operator, versions), rig and
calibration (with the test conditions), lot summary (specimen and lot statistics, every
trace's status), one page per specimen (:mod:`labqc.report.specimen`), master curves with the specimens' points, identified parameters with
confidence intervals and verification, control charts with Cp/Cpk, provenance (input hashes,
settings). Each section starts on a new page (:func:`sections`), so runs of sections can be
drawn in parallel processes (:mod:`labqc.report.pdf`). ``docs/report.md`` explains how to
read each page.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from labqc.qc.result import LotResult, display
from labqc.materials.registry import model_info
from labqc.qc.spec import model_parameters
from labqc.report.control import control_pages as _control_pages
from labqc.report.layout import COLORS, Document
from labqc.report.conditions import NOT_STATED, condition_rows
from labqc.report.specimen import SHOWN, specimen_page
from labqc.report.numbers import band_text, cv_percent, decimals, fixed
from labqc.report.words import (  # noqa: F401
    _LABEL,
    MAIN_QUANTITIES,
    WORDS,
    _disp_unit,
    _head,
    _u,
    _verdict_word,
)
from labqc.library import load_library

__all__ = ["build_document", "MAIN_QUANTITIES"]

_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
          "#bcbd22", "#7f7f7f", "#d62728")


def _calibration_words(e: dict) -> str:
    """The sensor calibration x = sign·scale·d + offset in words (the identity as such)."""
    sign, scale, off = int(e["sign"]), float(e["scale"]), float(e["offset"])
    if sign == 1 and scale == 1.0 and off == 0.0:
        return "position = reading (maker's calibration)"
    term = ("" if scale == 1.0 else f"{scale:g}·") + "reading"
    term = term if sign == 1 else f"−{term}"
    return f"position = {term}" + (f" {'+' if off >= 0 else '−'} {abs(off):g} m" if off else "")


#: Auxiliary-data keys of specs and lot files, in words (value formatter, label).
_AUX_KEYS = {
    "Y_Pa": ("equilibrium indentation modulus Y", lambda v: f"{v / 1e3:.4g} kPa"),
    "Y_rel_std": ("Y uncertainty", lambda v: f"{100 * v:.3g} %"),
    "lambda_over_E0_per_Pa": ("LOG creep ratio λ/E0", lambda v: f"{v:.4g} 1/Pa"),
    "lambda_over_E0_rel_std": ("λ/E0 uncertainty", lambda v: f"{100 * v:.3g} %"),
    "beta": ("PL exponent β", lambda v: f"{v:.4g}"),
    "beta_std": ("β uncertainty", lambda v: f"{v:.3g}"),
}


def _aux_words(aux: dict) -> str:
    """``{"Y_Pa": 165e3, "Y_rel_std": 0.02}`` -> ``"equilibrium indentation modulus Y =
    165 kPa ± 2 %"``; unknown keys as they are."""
    aux = dict(aux)
    parts = []
    for value_key, std_key in (("Y_Pa", "Y_rel_std"), ("lambda_over_E0_per_Pa",
                                                       "lambda_over_E0_rel_std"),
                               ("beta", "beta_std")):
        if value_key in aux:
            label, fmt = _AUX_KEYS[value_key]
            txt = f"{label} = {fmt(aux.pop(value_key))}"
            if std_key in aux:
                txt += f" ± {_AUX_KEYS[std_key][1](aux.pop(std_key))}"
            parts.append(txt)
    parts += [f"{k} = {v:g}" for k, v in aux.items()]
    return ", ".join(parts) or "none"


def _specimen_words(setup: dict) -> str:
    """The assumed specimen in words (half-space, or thickness x width and base)."""
    th, rad = setup.get("thickness", math.inf), setup.get("radius", math.inf)
    try:
        th, rad = float(th), float(rad)
    except (TypeError, ValueError):
        return "?"
    if math.isinf(th):
        return "half-space"
    width = "" if math.isinf(rad) else f" × {2e3 * rad:g} mm wide"
    return f"{1e3 * th:g} mm thick{width}, {setup.get('base')} base"


def _fmt(v, unit: str, digits: int = 4) -> str:
    return display(v, unit, digits)


def _short(h: str | None, n: int = 16) -> str:
    return (h or "")[:n] + ("…" if h and len(h) > n else "")


def _quantities(r: LotResult) -> list[str]:
    qs = list(MAIN_QUANTITIES)
    for b in r.spec.measured:
        if b.quantity not in qs:
            qs.append(b.quantity)
    return qs


# ------------------------------------------------------------------------------ cover


def _cover(doc: Document, r: LotResult) -> None:
    spec = r.spec
    doc.new_page("Lot QC report")
    doc.text(spec.name, size=16, weight="bold")
    doc.key_values([("product code", f"{spec.code} (spec revision {spec.revision})"),
                    ("lot", r.lot_id), ("operator", r.operator or "not recorded"),
                    ("report date", r.created_utc.replace("T", " ").replace("Z", " UTC"))])
    doc.space(0.05)
    doc.box(0.85, COLORS.get(r.verdict, "#444444"), _verdict_word(r.verdict))
    n_ok = sum(i.valid for i in r.impacts)
    doc.text(f"{len(r.specimens)} specimen(s), {len(r.impacts)} trace file(s): {n_ok} valid, "
             f"{len(r.not_analysable)} not analysable, {len(r.excluded)} excluded (test "
             f"conditions, incomplete recordings, replays, duplicates). Spec: "
             f"{spec.sampling.specimens} specimens x "
             f"{spec.sampling.impacts_per_specimen} impacts.", size=9)
    doc.heading("Reasons for the verdict" if r.reasons else "Reasons for the verdict: none")
    shown = list(r.reasons[:14])
    for line in shown:
        doc.text(line, size=9, bullet="•", color=COLORS["fail"] if line in r.failures
                 else COLORS["incomplete"])
    if not r.reasons:
        doc.text("Every band of the spec is met by every specimen, with the evidence the spec "
                 "requires.", size=9)
    if len(r.reasons) > len(shown):
        doc.text(f"… and {len(r.reasons) - len(shown)} more: see 'Lot summary' and the JSON "
                 "results.", size=9)
    if r.notes:
        doc.heading("Notes (not affecting the verdict)", size=10)
        groups = _group_notes(r.notes)
        for line in groups[:8]:
            doc.text(line, size=8, bullet="–", color=COLORS["grey"])
        if len(groups) > 8:
            doc.text(f"… and {len(groups) - 8} more notes in the JSON results.", size=8,
                     color=COLORS["grey"])
    doc.heading("Details", size=10)
    prov = r.provenance
    sw = prov.get("software", {})
    dates = sorted(i.meta.get("created_utc", "") for i in r.impacts if i.meta.get("created_utc"))
    acq = (f"{dates[0][:19].replace('T', ' ')} to {dates[-1][:19].replace('T', ' ')} UTC"
           if dates else "not recorded")
    curves = (prov.get("identification") or {}).get("curves") or {}
    if r.spec.identification is None:
        lib = "not used: the spec checks measured quantities only (nothing identified)"
    elif curves.get("source") == "library":
        lib = (f"{curves.get('path', '?').rsplit('/', 1)[-1]}, built by labqc "
               f"{curves.get('labqc_version', '?')} on {str(curves.get('created_utc', '?'))[:10]}"
               f", fingerprint {_short(curves.get('fingerprint'))}")
    else:
        lib = str(curves.get("source") or "not used (no specimen identified)")
    t = prov.get("timing", {})
    doc.key_values([
        ("acquisitions", acq),
        ("spec file", f"{spec.source} (SHA-256 {_short(spec.sha256)})"),
        ("software", f"labqc {sw.get('labqc', '?')}; Python {sw.get('python', '?')}, numpy "
                     f"{sw.get('numpy', '?')}, scipy {sw.get('scipy', '?')}, matplotlib "
                     f"{sw.get('matplotlib', '?')}"),
        ("master curves", lib),
        ("QC run", f"{t.get('total_s', math.nan):.1f} s on {prov.get('backend', '?')} "
                   f"({prov.get('workers', '?')} worker(s))"
                   + (f", scheduler {cl['scheduler']}" if (cl := prov.get("cluster") or {})
                      .get("scheduler") else "")),
    ], size=8.5)
    doc.space(0.2)
    doc.ensure(0.8)
    doc.text("Checked and released by: ______________________    Date: ____________    "
             "Signature: ______________", size=9)


def _group_notes(notes) -> list[str]:
    """Merge notes that differ only by their file prefix ('S1_1.h5: text')."""
    groups: dict[str, list[str]] = {}
    order: list[str] = []
    for n in notes:
        head, sep, rest = n.partition(": ")
        key, who = (rest, head) if sep and head.endswith((".h5", ".hdf5", ".csv")) else (n, "")
        if key not in groups:
            groups[key] = []
            order.append(key)
        if who:
            groups[key].append(who)
    out = []
    for key in order:
        files = groups[key]
        out.append(f"{key} ({', '.join(files)})" if files else key)
    return out


# ------------------------------------------------------------------------------ rig page


def _rig_page(doc: Document, r: LotResult) -> None:
    doc.new_page("Rig, calibration and test conditions")
    c = r.spec.conditions
    rigs: dict[str, dict[str, Any]] = {}
    for i in r.impacts:
        if i.rig is not None:
            e = rigs.setdefault(i.rig["sha256"], {**i.rig, "files": 0, "from": i.rig_source})
            e["files"] += 1
    doc.heading("Rig calibration used")
    if not rigs:
        doc.text("No rig calibration: the traces carry none and no --rig file was given. The "
                 "spec's R and M were used, the contact onset was fitted from each trace "
                 "(u_max then has a few per cent more uncertainty, docs/analysis.md §6).")
    for e in rigs.values():
        surf = e.get("surface_position")
        doc.key_values([
            ("rig", f"{e['name']}: M = {e['M']:g} kg, R = {e['R'] * 1e3:g} mm, rail friction "
                    f"{e['friction_force']:.4g} N"),
            ("sensor", f"{e['sensor_model']}, range {e['measuring_range'] * 1e3:g} mm, "
                       f"{e['sample_rate']:g} Hz, {_calibration_words(e)}"),
            ("surface position", f"{surf:g} m (contact onset reference)" if surf is not None
             else "not calibrated (onset fitted)"),
            ("calibration file", f"{e['source']} (SHA-256 {_short(e['sha256'])}), used for "
                                 f"{e['files']} trace(s), {e['from']}"),
        ], size=8.5)
    doc.heading("Test conditions: spec and measurement")
    Vs = [i.values.get("V", math.nan) for i in r.impacts if i.status != "not analysable"]
    Vs = [v for v in Vs if math.isfinite(v)]
    rig0 = next(iter(rigs.values()), None)
    rows = [
        ["impactor radius R", _fmt(c.R, "m"), _fmt(rig0["R"], "m") if rig0 else "n/a",
         f"± {100 * c.rig_tolerance:g} %"],
        ["moving mass M", _fmt(c.M, "kg"), _fmt(rig0["M"], "kg") if rig0 else "n/a",
         f"± {100 * c.rig_tolerance:g} %"],
        ["impact velocity V", f"{c.V_min:g} … {c.V_max:g} m/s",
         f"{min(Vs):.4g} … {max(Vs):.4g} m/s" if Vs else "n/a", "every impact"],
        ["specimen thickness", _fmt(c.thickness, "m"),
         _fmt(rig0["specimen"]["thickness_m"], "m") if rig0 else "n/a", "spec value used"],
        ["specimen half-size", _fmt(c.radius, "m"),
         _fmt(rig0["specimen"]["radius_m"], "m") if rig0 else "n/a", "spec value used"],
        ["Poisson ratio, base", f"{c.nu:g}, {c.base}",
         f"{rig0['specimen']['nu']:g}, {rig0['specimen']['base']}" if rig0 else "n/a", ""],
        ["impactor profile", c.profile or "not stated (the rig file's)",
         rig0.get("profile", "n/a") if rig0 else "n/a", "identification assumes it"],
        ["specimens", str(r.spec.sampling.specimens), str(len(r.specimens)), "per lot"],
        ["impacts per specimen", f"{r.spec.sampling.impacts_per_specimen} (at least "
                                 f"{r.spec.sampling.min_impacts_per_specimen} valid)",
         ", ".join(f"{s.id}: {s.n_valid}/{len(s.impacts)}" for s in r.specimens), "valid/files"],
    ]
    rows += [[label, spec_v, lot_v, "lot.toml [conditions]" if lot_v != NOT_STATED else ""]
             for label, spec_v, lot_v in condition_rows(c, r.lot.manifest if r.lot else {})]
    doc.table(["quantity", "spec", "this lot", "rule"], rows, [1.75, 1.7, 2.0, 1.5])
    doc.text("Standard, conditioning and density come from the spec's [conditions] "
             "(standard, conditioning_temperature_C, conditioning_humidity_percent, "
             "conditioning_time_h, density_kg_m3) and the lot's lot.toml [conditions] (same "
             "keys); 'not stated' when neither gives them.", size=8, color=COLORS["grey"])
    doc.heading("Analysis")
    st = r.provenance.get("analysis_settings", {})
    first = next((i for i in r.impacts if i.kinematics is not None), None)
    items = [("settings", f"local polynomial order {st.get('order')}, window "
                          f"{st.get('window') or 'automatic (min. RMSE of a_ve)'}, "
                          f"gaps up to {st.get('max_gap')} samples bridged")]
    if first is not None:
        k = first.kinematics
        ws = [i.kinematics.window for i in r.impacts if i.kinematics is not None]
        items.append(("windows chosen", f"{min(ws)}…{max(ws)} samples (e.g. {first.file}: "
                                        f"{k.window} samples, rule {k.window_rule})"))
        noise = [i.kinematics.noise for i in r.impacts if i.kinematics is not None]
        items.append(("position noise", f"{1e6 * min(noise):.2g} … {1e6 * max(noise):.2g} µm "
                                        "(free-run residual)"))
        items.append(("onset", f"{k.onset_method}"))
    doc.key_values(items, size=8.5)
    ispec = r.spec.identification
    doc.heading("Identification")
    if ispec is None:
        doc.text("Not run: the spec has no [identification] table, so only the measured "
                 "quantities are checked (identify and verify as the spec asks, and no more).")
    else:
        setup = r.setup or {}
        pri = _aux_words({**ispec.priors, **r.lot.auxiliary})
        th = ispec.verification or {}
        doc.key_values([
            ("model", f"{ispec.model} ({', '.join(ispec.parameter_names)})"),
            ("method", "master-curve library" + (" + full-trace refinement" if (
                r.provenance.get("identification") or {}).get("refine_override",
                                                              ispec.refine) else "")),
            ("auxiliary data", pri),
            ("setup", f"{setup.get('shape', '?')} impactor R = {setup.get('R', math.nan) * 1e3:g} "
                      f"mm, M = {setup.get('M')} kg, friction "
                      f"{setup.get('friction_force', 0):.4g} N (each impact's measured value is "
                      f"used), specimen {_specimen_words(setup)}"),
            ("verification", ("re-simulation of every impact; thresholds "
                              + (", ".join(f"{k} {100 * v:g} %" for k, v in th.items())
                                 or "default (nrmse_u 3 %, u_max 3 %, t_u 5 %, v_final 5 %, "
                                    "a_max 20 %)")) if ispec.verify else "not asked"),
        ], size=8.5)


# ------------------------------------------------------------------------------ summary


def _summary_page(doc: Document, r: LotResult) -> None:
    doc.new_page("Lot summary")
    qs = [q for q in _quantities(r) if any(
        math.isfinite(st.mean) for s in r.specimens if (st := s.stats.get(q)) and st.n)]
    bands = {b.quantity: b for b in r.spec.measured}
    dec = {q: _decimals_of(r, q) for q in qs}
    doc.heading("Specimens (mean ± SD over each specimen's valid impacts)")
    for k in range(0, len(r.specimens), 5):
        chunk = r.specimens[k:k + 5]
        header = ["quantity", "spec"] + [s.id for s in chunk]
        rows = [["status", ""] + [s.status.upper() for s in chunk],
                ["valid impacts", ""] + [f"{s.n_valid} of {len(s.impacts)}" for s in chunk]]
        colors: list[list[str | None]] = [
            [None, None] + [COLORS["ok_cell"] if s.status == "pass" else COLORS["bad_cell"]
                            for s in chunk], [None] * (2 + len(chunk))]
        for q in qs:
            b, u = bands.get(q), _u(q)
            row = [_head(q, u, 1), _band_d(b, dec[q])]
            col: list[str | None] = [None, None]
            for s in chunk:
                st = s.stats.get(q)
                row.append(_mean_sd(st, u, dec[q]) if st else "n/a")
                failed = any(c.quantity == q and not c.passed for c in s.checks)
                col.append(COLORS["bad_cell"] if failed else None)
            rows.append(row)
            colors.append(col)
        w = doc.column_widths(header, rows)
        wq = max(w[2:])
        doc.table(header, rows, w[:2] + [wq] * len(chunk), cell_colors=colors,
                  align=["l", "l"] + ["r"] * len(chunk))
    doc.heading("Lot statistics (over the specimen means)")
    rows, colors = [], []
    for q in qs:
        st = r.lot_stats.get(q)
        if st is None:
            continue
        b, u, d = bands.get(q), _u(q), dec[q]
        lo, hi = band_text(b.min if b else None, b.max if b else None, u, d)
        failed = any(c.quantity == q and not c.passed for c in r.checks)
        rows.append([f"{WORDS.get(q, q)}, {_head(q, u, 1)}", str(st.n), fixed(st.mean, u, d),
                     fixed(st.s, u, d), cv_percent(st.mean, st.s), fixed(st.min, u, d),
                     fixed(st.max, u, d), lo, hi, b.applies_to if b else "–"])
        colors.append([None] * 7 + ([COLORS["bad_cell"] if failed else COLORS["ok_cell"]] * 2
                                    if b else [None, None]) + [None])
    doc.table(["quantity [unit]", "n", "mean", "SD", "CV\n[%]", "min", "max", "spec\nmin",
               "spec\nmax", "applies\nto"], rows, cell_colors=colors,
              align=["l"] + ["r"] * 8 + ["l"])
    doc.text("n: specimens; SD: sample standard deviation of the specimen means; CV = SD/mean; "
             "a band that applies to 'specimen' is checked on each specimen's mean, 'impact' on "
             "every impact, 'lot' on the lot mean. Green/red: every check of that band passed/"
             "one failed.", size=8, color=COLORS["grey"])
    lot_checks = [c for c in r.checks if c.applies_to == "lot"]
    if lot_checks:
        doc.heading("Lot-level checks", size=10)
        for c in lot_checks:
            doc.text(("PASS  " if c.passed else "FAIL  ") + c.message, size=8.5,
                     color=COLORS["pass"] if c.passed else COLORS["fail"])
    doc.heading("Trace files")
    rows, colors = [], []
    shown = [q for q in ("V", "u_max", "t_u", "restitution", "peak_g", "energy_return",
                         "force_max") if q in dec or q == "V"]
    dec.setdefault("V", _decimals_of(r, "V"))
    for i in r.impacts:
        vals = [fixed(i.values.get(q), _u(q), dec[q]) if i.values else "–" for q in shown]
        rows.append([i.file, i.specimen, i.status] + vals)
        colors.append([None, None, None if i.valid else COLORS["bad_cell"]] + [None] * len(shown))
    doc.table(["file", "specimen", "status"] + [_head(q, _u(q)) for q in shown], rows,
              cell_colors=colors, align=["l", "l", "l"] + ["r"] * len(shown))
    bad = [i for i in r.impacts if not i.valid]
    if bad:
        doc.heading("Not analysable or excluded", size=10)
        for i in bad:
            doc.text(f"{i.file} (specimen {i.specimen}): {i.status}: {i.reason}", size=8.5,
                     bullet="•", color=COLORS["fail"])


def _decimals_of(r: LotResult, q: str) -> int:
    """One number of decimals for quantity ``q`` in every table of the report."""
    vals = [i.values.get(q) for i in r.impacts if i.values]
    return decimals(vals or [st.mean for s in r.specimens if (st := s.stats.get(q))], _u(q))


def _mean_sd(st, unit: str, d: int) -> str:
    if st.n == 0 or not math.isfinite(st.mean):
        return "n/a"
    if st.n == 1 or not math.isfinite(st.s):
        return fixed(st.mean, unit, d)
    return f"{fixed(st.mean, unit, d)} ± {fixed(st.s, unit, d)}"


def _band_d(b, d: int) -> str:
    if b is None:
        return "–"
    lo, hi = band_text(b.min, b.max, b.unit, d)
    return f"{lo} … {hi}" if b.min is not None and b.max is not None else (
        f"≥ {lo}" if b.min is not None else f"≤ {hi}")


# ------------------------------------------------------------------------------ master curves


def _master_curve_page(doc: Document, r: LotResult) -> None:
    ids = [s for s in r.specimens if s.identification is not None]
    if not ids:
        return
    doc.new_page("Master curves with the specimens' impacts")
    idn0 = ids[0].identification
    model = idn0.model
    curves = (idn0.provenance or {}).get("curves") or {}
    info = model_info(model)
    shape_key = info.shape
    setup = r.setup or {}
    chi = float(idn0.pi.get("chi", 0.0) or 0.0)
    doc.text(f"{model} master curves Π_u = u_ve/u_el and Π_rest = v_final/V against "
             f"Π_τθ = τ/θ (thesis §4.4) at each specimen's identified "
             f"{shape_key or 'parameters'}"
             + (f" and the test's χ = √(R·u_el)/H = {chi:.3g} ({setup.get('base')} base)"
                if chi > 0 else " (half-space)")
             + ". Open circles: each impact's measured Π at the Π_τθ of its specimen's "
               "identified τ. The curves are for a frictionless rig; filled dots are the "
               "measured Π with the identification's rail-friction (and profile) correction "
               "removed, and lie on their specimen's curve when the model explains the "
               "impact.", size=9)
    if curves.get("source") != "library":
        doc.text(f"Curves not drawn: the identification used {curves.get('source', '?')} "
                 "curves, not a library file.", size=9)
        return
    try:
        lib = load_library(curves.get("path"))
        base = setup.get("base", "bonded")
        rng = lib.ranges(model, chi, base)
        lo, hi = rng["Pi_tau_theta"]
        xs = [p.get("Pi_tau_theta", math.nan) for s in ids for p in s.identification.pi_impacts]
        xs = [x for x in xs if math.isfinite(x)]
        if xs:
            lo = max(lo, min(xs) / 10.0)
            hi = min(hi, max(xs) * 10.0)
        x = np.logspace(np.log10(lo), np.log10(hi), 300)
        ax_u, ax_r = doc.axes(6.4, n=2, gap=0.7)
        # per colour (specimen k takes _CYCLE[k % n]): its specimens' curves as one line
        # (NaN between them) and their impacts as one marker line per kind - the same marks
        # as one artist per specimen, far fewer artists for a large lot
        groups: dict[str, dict[str, list]] = {}
        for k, s in enumerate(ids):
            idn = s.identification
            col = _CYCLE[k % len(_CYCLE)]
            g = groups.setdefault(col, {"labels": [], "cx": [], "cu": [], "cr": [], "ox": [],
                                        "ou": [], "or": [], "fx": [], "fu": [], "fr": []})
            shape = idn.parameters.get(shape_key) if shape_key else None
            c_chi = float(idn.pi.get("chi", chi) or 0.0)
            fixed = {f: idn.parameters[f] for f in info.fixed if f in idn.parameters}
            resp = lib.lookup(model, shape=shape, Pi_tau_theta=x, chi=c_chi,
                              nu=setup.get("nu", 0.0), base=base, fixed=fixed or None)
            g["labels"].append(f"{s.id}: {shape_key} = {shape:.4g}" if shape_key else s.id)
            for key, vals in (("cx", x), ("cu", resp["Pi_u"]), ("cr", resp["Pi_rest"])):
                g[key] += [*np.asarray(vals, float), math.nan]
            for p in idn.pi_impacts:
                g["ox"].append(p["Pi_tau_theta"])
                g["ou"].append(p["Pi_u"])
                g["or"].append(p["Pi_rest"])
                c = p.get("corrections") or {}
                if c.get("u_max") or c.get("v_final"):
                    g["fx"].append(p["Pi_tau_theta"])
                    g["fu"].append(p["Pi_u"] - c.get("u_max", 0.0) / p["u_el"])
                    g["fr"].append(p["Pi_rest"] - c.get("v_final", 0.0) / p["V"])
        for col, g in groups.items():
            lab = g["labels"][0] if len(g["labels"]) == 1 else None
            ax_u.semilogx(g["cx"], g["cu"], color=col, lw=1.2, label=lab)
            ax_r.semilogx(g["cx"], g["cr"], color=col, lw=1.2, label=lab)
            if g["ox"]:
                ax_u.plot(g["ox"], g["ou"], "o", color=col, ms=6, mfc="none")
                ax_r.plot(g["ox"], g["or"], "o", color=col, ms=6, mfc="none")
            if g["fx"]:
                ax_u.plot(g["fx"], g["fu"], "o", color=col, ms=3.5)
                ax_r.plot(g["fx"], g["fr"], "o", color=col, ms=3.5)
        ax_u.set_ylabel("Π_u = u_ve / u_el", fontsize=9)
        ax_r.set_ylabel("Π_rest = v_final / V", fontsize=9)
        for ax, loc in ((ax_u, "upper right"), (ax_r, "upper center")):
            ax.set_xlabel("Π_τθ = τ / θ", fontsize=9)
            if len(ids) <= 8:  # beyond, a legend would hide the curves: one colour each
                ax.legend(fontsize=8, frameon=False, loc=loc)
        doc.text(f"Library: {str(curves.get('path', '?')).rsplit('/', 1)[-1]}, fingerprint "
                 f"{_short(curves.get('fingerprint'), 24)}; Π_u and θ use the identified "
                 f"modulus (u_el, θ of the Hertz impact).", size=8, color=COLORS["grey"])
    except Exception as exc:  # noqa: BLE001 - a missing curve never prevents the report
        doc.text(f"Master curves unavailable: {exc}", size=9, color=COLORS["fail"])


# ------------------------------------------------------------------------------ parameters


def _parameter_page(doc: Document, r: LotResult) -> None:
    ispec = r.spec.identification
    if ispec is None:
        return
    doc.new_page(f"Identified parameters ({ispec.model})")
    names = ispec.parameter_names
    units = model_parameters(ispec.model)
    bands = {b.quantity: b for b in ispec.bands}
    words = _parameter_words(ispec.model)
    dec = {p: decimals([s.identification.parameters.get(p) for s in r.specimens
                        if s.identification is not None], units[p]) for p in names}
    doc.text("Parameters: " + "; ".join(f"{words[p]}" for p in names) + ". Standard "
             "uncertainty and 95 % interval from the identification's covariance (the interval "
             "respects the parameter's bounds).", size=8.5)
    rows, colors = [], []
    for s in r.specimens:
        idn = s.identification
        if idn is None:
            rows.append([s.id, "–", s.identification_status, doc.clip(
                s.identification_reason, 3.5, 8), "", "", "", ""])
            colors.append([None, None, COLORS["bad_cell"]] + [None] * 5)
            continue
        failed = {c.quantity for c in s.checks if not c.passed}
        for k, p in enumerate(names):
            u, d = units[p], dec[p]
            lo, hi = idn.intervals.get(p, (math.nan, math.nan))
            b = bands.get(p)
            blo, bhi = band_text(b.min if b else None, b.max if b else None, u, d)
            status = ("FAIL" if p in failed else "pass") if b else "–"
            val = idn.parameters[p]
            sd = idn.confidence.get(p)
            rel = (f" ({100 * sd / abs(val):.2g} %)" if sd is not None and val and
                   math.isfinite(sd) else "")
            rows.append([s.id if k == 0 else "", _param_head(p, u, ispec.model),
                         fixed(val, u, d), fixed(sd, u, d + 1) + rel,
                         f"{fixed(lo, u, d)} … {fixed(hi, u, d)}", blo, bhi, status])
            colors.append([None] * 7 + [None if not b else COLORS["bad_cell"] if p in failed
                                        else COLORS["ok_cell"]])
    doc.table(["specimen", "parameter [unit]", "value", "std. uncertainty", "95 % interval",
               "spec\nmin", "spec\nmax", "check"], rows, cell_colors=colors,
              align=["l", "l", "r", "r", "r", "r", "r", "l"])
    doc.heading("Lot statistics of the parameters (over the identified specimens)")
    rows = []
    for p in names:
        st = r.lot_stats.get(p)
        if st is None:
            continue
        u, d = units[p], dec[p]
        b = bands.get(p)
        blo, bhi = band_text(b.min if b else None, b.max if b else None, u, d)
        rows.append([_param_head(p, u, ispec.model), str(st.n), fixed(st.mean, u, d),
                     fixed(st.s, u, d), cv_percent(st.mean, st.s), fixed(st.min, u, d),
                     fixed(st.max, u, d), blo, bhi])
    doc.table(["parameter [unit]", "n", "mean", "SD", "CV\n[%]", "min", "max", "spec\nmin",
               "spec\nmax"], rows, align=["l"] + ["r"] * 8)
    doc.heading("Verification by re-simulation (worst impact of each specimen)")
    rows, colors = [], []
    for s in r.specimens:
        idn = s.identification
        ver = idn.verification if idn is not None else None
        if ver is None:
            rows.append([s.id, "–", "–", "–", "–", "–", "not run"])
            colors.append([None] * 7)
            continue
        vals = [ver.nrmse_u, ver.err_u_max, ver.err_t_u, ver.err_v_final, ver.err_a_max]
        rows.append([s.id] + [("n/a" if v is None or not math.isfinite(v) else f"{100 * v:+.2f} %")
                              for v in vals] + ["passed" if ver.passed else
                                                "FAILED: " + ", ".join(ver.failed)])
        colors.append([None] * 6 + [COLORS["ok_cell"] if ver.passed else COLORS["bad_cell"]])
    doc.table(["specimen", "nrmse_u", "err u_max", "err t_u", "err v_final", "err a_max",
               "verdict"], rows, [0.8, 0.85, 0.85, 0.85, 0.9, 0.9, 1.8], cell_colors=colors)
    th = None
    for s in r.specimens:
        if s.identification is not None and s.identification.verification is not None:
            th = s.identification.verification.thresholds
            break
    if th is not None:
        doc.text(f"Thresholds: |nrmse_u| ≤ {100 * th.nrmse_u:g} %, |err u_max| ≤ "
                 f"{100 * th.err_u_max:g} %, |err t_u| ≤ {100 * th.err_t_u:g} %, |err v_final| ≤ "
                 f"{100 * th.err_v_final:g} %, |err a_max| ≤ {100 * th.err_a_max:g} % "
                 "(simulated/measured − 1; nrmse_u: RMS of u_sim − u_meas over the contact / "
                 "u_max).", size=8, color=COLORS["grey"])
    doc.heading("Fit quality and what the impacts determine", size=10)
    doc.text("χ² is the weighted misfit of the identification (χ²/degrees of freedom near 1: "
             "the model explains the impacts to their measurement uncertainty). The impacts "
             "determine some combinations of parameters better than each parameter alone; "
             "each is given with its relative standard uncertainty.", size=8,
             color=COLORS["grey"])
    for s in r.specimens:
        idn = s.identification
        if idn is not None:
            text = idn.identifiability.get("text", "")
            text = text.replace("determined: ", "determined combinations: ", 1)
            doc.text(f"{s.id}: {idn.method} identification, χ² = {idn.chi2:.3g} for {idn.dof} "
                     f"degrees of freedom (χ²/dof = {idn.chi2 / max(idn.dof, 1):.2g}); {text}",
                     size=8)


def _parameter_words(model: str) -> dict[str, str]:
    """``{"E_inf": "E_inf = final (equilibrium) modulus", ...}`` from the model registry."""
    out = {}
    for prm in model_info(model).params:
        sym = f" {prm.symbol}" if prm.symbol else ""
        out[prm.name] = f"{prm.name}{sym} = {prm.doc}" if prm.doc else prm.name
    return out


def _param_head(p: str, unit: str, model: str) -> str:
    sym = next((prm.symbol for prm in model_info(model).params if prm.name == p), "")
    du = _disp_unit(unit)
    name = f"{p} ({sym})" if sym else p
    return f"{name} [{du}]" if du != "–" else name


# ------------------------------------------------------------------------------ provenance


def _provenance_page(doc: Document, r: LotResult) -> None:
    doc.new_page("Provenance")
    prov = r.provenance
    sw = prov.get("software", {})
    doc.key_values([
        ("report", r.outputs.get("pdf", "")),
        ("results", f"{r.outputs.get('json', '')}, {r.outputs.get('csv', '')}"),
        ("lot register", r.register or "none (this lot alone in the charts)"),
        ("lot folder", f"{prov.get('lot_folder')} (lot ID from {prov.get('lot_id_source')})"),
        ("command", prov.get("command") or "(Python API)"),
        ("software", ", ".join(f"{k} {v}" for k, v in sw.items())),
        ("spec", f"{r.spec.source}"),
        ("spec SHA-256", r.spec.sha256),
        *_cluster_rows(prov),
    ], size=8)
    for rig in prov.get("rigs", []):
        doc.key_values([("rig file", f"{rig['source']} ({len(rig['files'])} trace(s))"),
                        ("rig SHA-256", rig["sha256"])], size=8)
    curves = (prov.get("identification") or {}).get("curves") or {}
    if curves:
        doc.key_values([("master curves", str(curves.get("path", curves.get("source")))),
                        ("fingerprint", str(curves.get("fingerprint", "")))], size=8)
    doc.heading("Input files (SHA-256 of their bytes)")
    rows = [[i.file, f"{i.size:,}", i.status, i.sha256] for i in r.impacts]
    doc.table(["file", "bytes", "status", "SHA-256"], rows, [1.1, 0.65, 0.75, 4.47], size=8,
              family="monospace")


def _cluster_rows(prov: dict) -> list[tuple[str, str]]:
    """Where the lot was evaluated: the backend and, for a Dask run, the scheduler and the
    workers that were connected when the lot ran."""
    n = prov.get("workers", "?")
    rows = [("evaluated on", f"{prov.get('backend', '?')}, {n} worker(s)")]
    cl = prov.get("cluster") or {}
    if cl.get("scheduler"):
        given = cl.get("scheduler_given")
        rows.append(("Dask scheduler", str(cl["scheduler"]) + (
            f" (given as {given})" if given and given != cl["scheduler"] else "")))
        workers = list(cl.get("workers") or [])
        threads = cl.get("threads")
        rows.append(("Dask workers", f"{len(workers)}"
                     + (f" ({threads} threads)" if threads else "")
                     + (": " + ", ".join(map(str, workers)) if workers else "")))
    return rows


# ------------------------------------------------------------------------------ document


def new_document(r: LotResult) -> Document:
    """An empty report document with the lot's header and footer."""
    from labqc import __version__

    return Document(header=f"{r.spec.name} ({r.spec.code}) · lot {r.lot_id} · "
                           f"verdict {_verdict_word(r.verdict)}",
                    footer=f"labqc {__version__} lot QC report · generated "
                           f"{r.created_utc.replace('T', ' ').replace('Z', ' UTC')}")


def sections(r: LotResult) -> list[tuple[str, float, Any]]:
    """The report's sections in order: ``[(name, cost [s of CPU], draw(doc)), ...]``.

    Each section starts on a new page, so consecutive sections can be drawn into separate
    documents (in parallel) and the pages joined; the cost estimates balance that split.
    """
    dec = {q: _decimals_of(r, q) for q in set(_quantities(r)) | set(SHOWN)}
    n_imp, n_spec = len(r.impacts), len(r.specimens)
    # costs: CPU seconds to build and draw (Intel Xeon of the benchmarks), measured on the
    # demo lot, a 300-trace lot and a 25-lot register (benchmarks/README.md, "Report")
    ident = any(s.identification is not None for s in r.specimens)
    charted = sum(1 for c in r.control.values() if c.get("status", "provisional") != "none")
    out: list[tuple[str, float, Any]] = [
        ("cover", 0.02 + 0.0003 * n_spec, lambda doc: _cover(doc, r)),
        ("rig", 0.02 + 0.00015 * n_imp, lambda doc: _rig_page(doc, r)),
        ("summary", 0.03 + 0.0015 * n_imp, lambda doc: _summary_page(doc, r))]
    for s in r.specimens:
        out.append((f"specimen {s.id}", 0.16, lambda doc, s=s: specimen_page(doc, r, s, dec)))
    out += [("master curves", 0.13 + 0.006 * n_spec if ident else 0.01,
             lambda doc: _master_curve_page(doc, r)),
            ("parameters", 0.025 + 0.0037 * n_spec if r.spec.identification else 0.01,
             lambda doc: _parameter_page(doc, r)),
            ("control charts", (0.01 + 0.085 * charted) if r.control else 0.01,
             lambda doc: _control_pages(doc, r)),
            ("provenance", 0.015 + 0.00045 * n_imp, lambda doc: _provenance_page(doc, r))]
    return out


def build_document(r: LotResult) -> Document:
    """All pages of the report of ``r`` (footers not yet added: :meth:`Document.finish`)."""
    doc = new_document(r)
    for _name, _cost, draw in sections(r):
        draw(doc)
    return doc
