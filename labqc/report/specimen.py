"""One report page per specimen: its impacts and statistics, its checks, and six plots.

Plots (time from contact onset; u positive into the specimen; a, F positive while the
specimen pushes back): u(t), force-deformation F(u) with F = M·a, v(t), the energy taken by
the specimen E(t) = ∫ F·v dt, a(t), and the residual u_meas − u_sim with the ±2σ band of the
position noise and a one-line reading. Measured values are markers (raw samples for u, the
smoothed values at the samples for v and a), the re-simulation with the identified
parameters a line; the spec's bands are shaded where a plot shows their quantity.
"""

from __future__ import annotations

import math

import numpy as np

from labqc.qc.result import LotResult, SpecimenResult
from labqc.report.layout import COLORS, Document
from labqc.report.numbers import cv_percent, fixed
from labqc.report.words import _head, _u, _verdict_word

__all__ = ["specimen_page", "residual_reading", "energy_curve"]

CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
         "#bcbd22", "#7f7f7f", "#d62728")
G = 9.80665
_BAND = "#2e8b57"
#: Columns of the impact table.
SHOWN = ("V", "u_max", "t_u", "a_max", "force_max", "restitution", "energy_absorbed",
         "energy_return")


def energy_curve(t: np.ndarray, a: np.ndarray, v: np.ndarray, M: float) -> np.ndarray:
    """E(t) = ∫_0^t M·a·v dt' [J] (trapezoid rule): the work the impactor did on the specimen
    (``a`` the deceleration, positive while the specimen pushes back; ``v`` into it)."""
    p = M * np.asarray(a, float) * np.asarray(v, float)
    dt = np.diff(np.asarray(t, float))
    return np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * dt)])


def _trend(t: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moving mean of the residual over a tenth of the contact (at least 3 samples)."""
    w = max(3, len(r) // 10)
    if len(r) < w:
        return t, r
    m = np.convolve(r, np.ones(w) / w, mode="valid")
    return t[w // 2: w // 2 + len(m)], m


def residual_reading(residuals: list[tuple[str, np.ndarray, np.ndarray]], sigma: float,
                     u_max: float, what: str = "residual") -> tuple[str, bool]:
    """One line reading the residuals, and whether they stay within ±2σ of the noise.

    Parameters
    ----------
    residuals : list of (file, t [s], r [m])
    sigma : float
        Position noise [m] (free-run residual).
    u_max : float
        The specimen's maximum penetration [m] (to say the drift in per cent of it).
    """
    worst = None
    for name, t, r in residuals:
        ok = np.isfinite(r)
        if ok.sum() < 3:
            continue
        tt, m = _trend(np.asarray(t)[ok], np.asarray(r)[ok])
        k = int(np.argmax(np.abs(m)))
        if worst is None or abs(m[k]) > abs(worst[0]):
            worst = (float(m[k]), float(tt[k]), name)
    if worst is None or not (math.isfinite(sigma) and sigma > 0):
        return f"{what}: not enough samples to read", False
    val, at, name = worst
    s_um = 1e6 * sigma
    if abs(val) <= 2 * sigma:
        return (f"{what} within ±2σ of the noise (σ = {s_um:.2g} µm) over the whole contact: "
                "no systematic difference", True)
    pct = f", {100 * abs(val) / u_max:.2g} % of u_max" if u_max > 0 else ""
    return (f"{what} drifts to {1e6 * val:+.0f} µm ({name}, at {1e3 * at:.0f} ms) = "
            f"{abs(val) / sigma:.0f}σ of the noise (σ = {s_um:.2g} µm){pct}: a systematic "
            "difference", False)


def _span(ax, lo, hi, label=None):
    """A spec band: shaded between its limits (an open side extends to the axis)."""
    y0, y1 = ax.get_ylim()
    lo_ = y0 if lo is None else lo
    hi_ = y1 if hi is None else hi
    ax.axhspan(lo_, hi_, color=_BAND, alpha=0.13, lw=0, zorder=0, label=label)
    for v in (lo, hi):
        if v is not None:
            ax.axhline(v, color=_BAND, lw=0.8, ls=":", zorder=0)
    ax.set_ylim(min(y0, lo_ if lo is not None else y0), max(y1, hi_ if hi is not None else y1))


def _table(doc: Document, s: SpecimenResult, dec: dict[str, int]) -> None:
    shown = [q for q in SHOWN if any(math.isfinite(i.values.get(q, math.nan))
                                     for i in s.impacts if i.values)]
    rows, bold = [], set()
    for i in s.impacts:
        if i.values:
            rows.append([i.file, i.status] + [fixed(i.values.get(q), _u(q), dec.get(q, 3))
                                              for q in shown])
        else:
            rows.append([i.file, i.status] + ["–"] * len(shown))
    for label in ("mean", "SD", "CV [%]", "min", "max"):
        row = [label, ""]
        for q in shown:
            st, u, d = s.stats.get(q), _u(q), dec.get(q, 3)
            if st is None or st.n == 0:
                row.append("n/a")
            elif label == "mean":
                row.append(fixed(st.mean, u, d))
            elif label == "SD":
                row.append(fixed(st.s, u, d) if st.n > 1 else "n/a")
            elif label == "CV [%]":
                row.append(cv_percent(st.mean, st.s) if st.n > 1 else "n/a")
            else:
                row.append(fixed(getattr(st, label), u, d))
        bold.add(len(rows))
        rows.append(row)
    bold = {min(bold)} if bold else set()
    doc.table(["impact", "status"] + [_head(q, _u(q)) for q in shown], rows,
              align=["l", "l"] + ["r"] * len(shown), bold_rows=bold)
    doc.text("mean, SD (sample standard deviation), CV = SD/mean, min and max over the "
             f"{s.n_valid} valid impact(s); F_max = M·a_max, E_abs = energy absorbed "
             "(rail friction removed), energy return = 100·Π_rest².", size=8,
             color=COLORS["grey"])


def specimen_page(doc: Document, r: LotResult, s: SpecimenResult, dec: dict[str, int]) -> None:
    """The page of specimen ``s`` (``dec``: decimals per quantity, shared with the summary)."""
    doc.new_page(f"Specimen {s.id}: {_verdict_word(s.status)}")
    _table(doc, s, dec)
    for c in s.checks:
        doc.text(("✓ " if c.passed else "✗ ") + c.message, size=8.5,
                 color=COLORS["pass"] if c.passed else COLORS["fail"])
    for reason in s.reasons:
        if not any(reason == c.message for c in s.checks):
            doc.text("✗ " + reason, size=8.5, color=COLORS["fail"] if s.status == "fail"
                     else COLORS["incomplete"])
    valid = [i for i in s.impacts if i.kinematics is not None]
    if not valid:
        doc.text("No trace of this specimen could be analysed: no curves to show.", size=9)
        return
    _plots(doc, r, s, valid)


def _plots(doc: Document, r: LotResult, s: SpecimenResult, valid) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    overlays = {o["label"]: o for o in s.overlays}
    ident = any("sim_t" in o for o in overlays.values())
    bands = {b.quantity: b for b in r.spec.measured}
    doc.space(0.05)
    handles = [Line2D([], [], color=CYCLE[k % len(CYCLE)], marker="o", ms=3, lw=0,
                      label=i.file) for k, i in enumerate(valid)]
    handles.append(Line2D([], [], color="k", marker="o", ms=3, lw=0, label="measured"))
    handles.append(Line2D([], [], color="k", lw=1.1,
                          label=f"re-simulated ({s.identification.model}, identified)"
                          if ident else "smoothed measurement"))
    if bands:
        handles.append(Patch(color=_BAND, alpha=0.25, label="spec band"))
    doc.legend(handles, ncol=min(len(handles), 4))
    # rows 1-2 take h + 0.27 in, row 3 (with the x tick and axis labels) h + 0.64 in; the
    # reading below ~0.45 in. Every time axis shares the bottom-left one's range and labels.
    h = max(min((doc.remaining() - 1.7) / 3, 2.2), 1.05)
    rows = []
    for k in range(3):
        rows.append(doc.axes_grid(h, 2, gap=0.85, left=0.55))
        doc.space(0.05 if k < 2 else 0.42)
    (ax_u, ax_r), (ax_v, ax_e), (ax_a, ax_f) = rows
    for ax in (ax_u, ax_r, ax_v, ax_e):
        ax.sharex(ax_a)
        ax.tick_params(labelbottom=False)
    Vbar = s.stats["V"].mean if "V" in s.stats else math.nan
    noise, res_list = [], []
    for k, i in enumerate(valid):
        col = CYCLE[k % len(CYCLE)]
        kin = i.kinematics
        M = float((i.rig or {}).get("M") or r.spec.conditions.M)
        m = (kin.t >= 0) & (kin.t <= kin.t_contact * 1.05)
        t, u, v, a = kin.t[m], kin.u[m], kin.v[m], kin.a[m]
        step = max(1, len(t) // 60)
        mk = {"ls": "none", "marker": "o", "ms": 2.2, "color": col, "alpha": 0.85}
        noise.append(kin.noise)
        if i.trace is not None:
            tr = i.trace
            tt = np.asarray(tr.t) - kin.t_onset
            ok = np.asarray(tr.valid) & (tt >= 0) & (tt <= kin.t_contact * 1.05)
            ax_u.plot(1e3 * tt[ok][::step], 1e3 * (np.asarray(tr.x)[ok][::step]
                                                  - kin.surface_position), **mk)
        else:
            ax_u.plot(1e3 * t[::step], 1e3 * u[::step], **mk)
        ax_v.plot(1e3 * t[::step], v[::step], **mk)
        ax_a.plot(1e3 * t[::step], a[::step], **mk)
        ax_f.plot(1e3 * u[::step], M * a[::step], **mk)
        ax_e.plot(1e3 * t[::step], 1e3 * energy_curve(t, a, v, M)[::step], **mk)
        o = overlays.get(i.file)
        if o is not None and "sim_t" in o:
            ms = o["sim_t"] <= kin.t_contact * 1.05
            st, su, sv, sa = (np.asarray(o[k_])[ms] for k_ in ("sim_t", "sim_u", "sim_v",
                                                              "sim_a"))
            ax_u.plot(1e3 * st, 1e3 * su, color=col, lw=1.1)
            ax_v.plot(1e3 * st, sv, color=col, lw=1.1)
            ax_a.plot(1e3 * st, sa, color=col, lw=1.1)
            ax_f.plot(1e3 * su, M * sa, color=col, lw=1.1)
            ax_e.plot(1e3 * st, 1e3 * energy_curve(st, sa, sv, M), color=col, lw=1.1)
            rt, ru = np.asarray(o["residual_t"]), np.asarray(o["residual_u"])
            ax_r.plot(1e3 * rt, 1e6 * ru, **mk)
            res_list.append((i.file, rt, ru))
        else:
            for ax, x, y in ((ax_u, t, 1e3 * u), (ax_v, t, v), (ax_a, t, a)):
                ax.plot(1e3 * x, y, color=col, lw=1.1)
            ax_f.plot(1e3 * u, M * a, color=col, lw=1.1)
            ax_e.plot(1e3 * t, 1e3 * energy_curve(t, a, v, M), color=col, lw=1.1)
            if i.trace is not None:
                tr = i.trace
                tt = np.asarray(tr.t) - kin.t_onset
                ok = np.asarray(tr.valid) & (tt >= kin.t[0]) & (tt <= kin.t[-1]) & (tt >= 0) & (
                    tt <= kin.t_contact)
                res = (np.asarray(tr.x)[ok] - kin.surface_position) - np.interp(tt[ok], kin.t,
                                                                                kin.u)
                ax_r.plot(1e3 * tt[ok], 1e6 * res, **mk)
                res_list.append((i.file, tt[ok], res))
    sigma = float(np.median(noise)) if noise else math.nan
    M0 = float((valid[0].rig or {}).get("M") or r.spec.conditions.M)
    E_in = 0.5 * M0 * Vbar ** 2
    if math.isfinite(sigma):
        ax_r.axhspan(-2e6 * sigma, 2e6 * sigma, color="0.5", alpha=0.18, lw=0, zorder=0)
    ax_r.axhline(0.0, color="k", lw=0.6)
    # the spec's bands where a plot shows their quantity
    for q, ax, conv in (("u_max", ax_u, lambda x: 1e3 * x), ("a_max", ax_a, lambda x: x),
                        ("peak_g", ax_a, lambda x: G * x), ("force_max", ax_f, lambda x: x),
                        ("v_final", ax_v, lambda x: -x),
                        ("restitution", ax_v, lambda x: -x * Vbar),
                        ("energy_absorbed", ax_e, lambda x: 1e3 * x),
                        ("energy_return", ax_e, lambda x: 1e3 * E_in * (1 - x / 100.0))):
        b = bands.get(q)
        if b is None or (b.min is None and b.max is None):
            continue
        lims = sorted(conv(x) for x in (b.min, b.max) if x is not None)
        if not all(math.isfinite(x) for x in lims):
            continue
        if b.min is not None and b.max is not None:
            _span(ax, lims[0], lims[1])
        else:
            flip = conv(1.0) < conv(0.0)  # a decreasing map turns a minimum into a maximum
            lo_side = (b.min is not None) != flip
            _span(ax, lims[0] if lo_side else None, None if lo_side else lims[0])
    ax_u.set_ylabel("u [mm]", fontsize=8.5)
    ax_v.set_ylabel("v [m/s]", fontsize=8.5)
    ax_a.set_ylabel("a [m/s²]", fontsize=8.5)
    ax_f.set_ylabel("F = M·a [N]", fontsize=8.5)
    ax_e.set_ylabel("E = ∫F·v dt [mJ]", fontsize=8.5)
    ax_r.set_ylabel("u_meas − u_sim [µm]" if ident else "raw − smoothed [µm]", fontsize=8.5)
    ax_f.set_xlabel("u [mm]", fontsize=8.5)
    ax_a.set_xlabel("time from contact onset [ms] (all but F(u))", fontsize=8.5)
    u_max = s.stats["u_max"].mean if "u_max" in s.stats else math.nan
    what = "residual" if ident else "raw − smoothed"
    line, _ok = residual_reading(res_list, sigma, u_max, what)
    ver = s.identification.verification if s.identification is not None else None
    if ident and ver is not None:
        th = ver.thresholds
        line += (f"; verification nrmse_u = {100 * ver.nrmse_u:.2g} % (at most "
                 f"{100 * th.nrmse_u:g} %): {'passed' if ver.passed else 'failed'}")
    elif not ident:
        line += (" (no re-simulation: the spec checks measured quantities only)"
                 if s.identification_status == "not asked" else
                 f" (no re-simulation: identification {s.identification_status} "
                 f"{s.identification_reason})")
    doc.text("Shaded grey: ±2σ of the position noise. " + line[0].upper() + line[1:] + ".",
             size=8.5)

