"""The control-chart pages of the lot report (Xbar-R / X-mR charts with Cp/Cpk).

What a chart may claim depends on the data behind it (``status`` of
:func:`labqc.qc.register.control_from_register`): with one lot and no baseline there are no
limits and the page says so in one place instead of drawing empty charts; with 2-19 lots the
limits are drawn and marked *provisional*; with a frozen Phase I baseline the heading names
its lots and they are shaded. Control limits are labelled beside the plot (outside the axes,
so no label sits on a point or on the axis), the view always holds every limit with a margin,
points breaking a run rule are ringed and the rules listed under the chart.
"""

from __future__ import annotations

import math

import numpy as np

from labqc.qc.result import LotResult
from labqc.qc.spc import RULES
from labqc.report.layout import COLORS, Document
from labqc.report.words import _LABEL, _disp_unit, _u

__all__ = ["control_pages", "STATUS_WORDS"]

#: How the heading names each status.
STATUS_WORDS = {"none": "no limits", "provisional": "PROVISIONAL limits",
                "frozen": "frozen baseline"}


def control_pages(doc: Document, r: LotResult) -> None:
    if not r.control:
        return
    model = r.spec.identification.model if r.spec.identification else None
    items = list(r.control.items())
    charted = [(q, c) for q, c in items if c.get("status", "provisional") != "none"]
    doc.new_page("Control charts")
    if not charted:  # one lot: say so once, show the lot's values, draw nothing empty
        doc.text(items[0][1].get("message") or "insufficient data", size=10, weight="bold")
        doc.text("Control limits and Cp/Cpk need a history of lots of this product (the lot "
                 "register). Until then this page lists the lot's values only; with 2-19 lots "
                 "the charts show provisional limits, from 20 lots (or labqc qc baseline) "
                 "limits frozen from a Phase I baseline.", size=8.5)
        for q, c in items:
            unit = _u(q, model)
            f, du = _scale(unit)
            ch = c["chart"]
            vals = ", ".join(_fmt(v * f) for v in np.atleast_1d(ch.points))
            doc.text(f"{_LABEL.get(q, q)}{_unit_txt(du)}: lot {ch.labels[-1]} mean {vals} "
                     f"({int(ch.n[-1])} specimen value(s)); spec band "
                     f"{_band_txt(c['band'], f)}", size=9, bullet="•")
        return
    doc.text("Each lot of the register is a subgroup of its specimen values (specimen means of "
             "measured quantities, identified parameters). Xbar-R charts: lot means with limits "
             "centre ± 3 sigma/√n, lot ranges with limits D3·Rbar … D4·Rbar, within-lot sigma = "
             "Rbar/d2; X-mR charts (individual values and moving ranges) when every lot has one "
             "specimen. Dashed: control limits (values at the right); dotted red: the spec's "
             "band. Provisional limits come from the lots so far and move with every lot; a "
             "frozen baseline's limits (grey band: its lots) judge every lot. Filled marker: "
             "this lot; red ring: a run rule broken (" + "; ".join(
                 f"{k} {v}" for k, v in RULES.items()) + "; R range beyond its limit). "
             "Cp = (USL − LSL)/(6 sigma), Cpk = min(USL − mean, mean − LSL)/(3 sigma), with "
             "95 % confidence intervals (chi-square, Bissell), given from 30 values on.",
             size=8)
    none = [q for q, c in items if c.get("status") == "none"]
    if none:
        doc.text("No limits for " + ", ".join(_LABEL.get(q, q) for q in none) + ": "
                 + r.control[none[0]]["message"], size=8.5)
    for q, c in charted:
        _chart(doc, r, q, c, model)


#: Smallest height [in] of a chart's two plots; room [in] for its heading (up to two lines),
#: sigma line, the space above the plots and the rules line(s) under them.
_MIN_H, _CHART_TEXT_IN = 2.2, 1.25


def _scale(unit: str) -> tuple[float, str]:
    return {"m": 1e3, "s": 1e3, "Pa": 1e-3}.get(unit, 1.0), _disp_unit(unit)


def _unit_txt(du: str) -> str:
    return f" [{du}]" if du != "–" else ""


def _fmt(v: float | None, digits: int = 4) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"


def _band_txt(band, f: float) -> str:
    lo = "–∞" if band.min is None else _fmt(band.min * f)
    hi = "∞" if band.max is None else _fmt(band.max * f)
    return f"[{lo}, {hi}]"


def _cap_txt(cap: dict) -> str:
    def one(name, key):
        v = cap.get(key)
        if v is None:
            return None
        ci = cap.get(f"{key}_ci")
        pct = round(100 * float(cap.get("confidence") or 0.95))
        return f"{name} = {v:.2f}" + (f" ({pct} % CI {ci[0]:.2f}–{ci[1]:.2f})" if ci else "")

    parts = [p for p in (one("Cp", "cp"), one("Cpk", "cpk")) if p]
    if parts:
        return ", ".join(parts) + f"; {cap.get('n_obs')} values"
    return f"Cp/Cpk: {cap.get('reason') or 'n/a'}"


def _chart(doc: Document, r: LotResult, q: str, c: dict, model: str | None) -> None:
    ch, cap, band = c["chart"], c["capability"], c["band"]
    status = c.get("status", "provisional")
    unit = _u(q, model)
    f, du = _scale(unit)
    sig = ch.sigma
    kind = "Xbar-R" if ch.kind == "xbar-r" else "X-mR"
    where = c.get("message", "") if status == "frozen" else STATUS_WORDS[status]
    step = max(1, math.ceil(len(ch.labels) / 12))
    rotate = len(ch.labels) > 6
    shown = [lab for k, lab in enumerate(ch.labels) if k % step == 0]
    bottom = _below_axes(shown, rotate)
    # a chart with its heading, sigma line and rules line stays on one page; a page holds
    # two charts, each at least _MIN_H tall
    over = _CHART_TEXT_IN + bottom
    if doc.remaining() < _MIN_H + over:
        doc.new_page(None)
    n = 2 if doc.remaining() >= 2 * (_MIN_H + over) else 1
    h = min(3.3, (doc.remaining() - n * over) / n)
    doc.heading(f"{_LABEL.get(q, q)}{_unit_txt(du)}: {kind} chart, {len(ch.labels)} lots; "
                f"{where}", size=10)
    doc.text(f"sigma = {'n/a' if not math.isfinite(sig) else _fmt(sig * f, 3)}"
             f"{'' if du == '–' else ' ' + du}; {_cap_txt(cap)}", size=8.5,
             color=COLORS["fail"] if status == "provisional" else "k")
    ax_x, ax_r = doc.axes(h, n=2, gap=0.25, sharex=True, right=0.95, bottom=bottom)
    i = np.arange(len(ch.labels))
    cur = [k for k, lab in enumerate(ch.labels) if lab == r.lot_id]
    base = (c.get("baseline") or {}).get("lots") or []
    in_base = [k for k, lab in enumerate(ch.labels) if lab in base]
    if in_base:
        for ax in (ax_x, ax_r):
            ax.axvspan(min(in_base) - 0.5, max(in_base) + 0.5, color="0.9", lw=0, zorder=0)
    ax_x.plot(i, ch.points * f, "o-", color="#1f77b4", lw=1.0, ms=5, mfc="white")
    ls = (0, (4, 2)) if status == "frozen" else (0, (2, 2))
    _steps(ax_x, i, ch.ucl * f, ls=ls)
    _steps(ax_x, i, ch.lcl * f, ls=ls)
    _steps(ax_x, i, np.full(i.size, ch.center * f), ls="-")
    ax_r.plot(i, ch.spread * f, "o-", color="#1f77b4", lw=1.0, ms=5, mfc="white")
    _steps(ax_r, i, ch.spread_ucl * f, ls=ls)
    _steps(ax_r, i, ch.spread_cl * f, ls="-")
    if np.any(np.asarray(ch.spread_lcl) > 0):
        _steps(ax_r, i, ch.spread_lcl * f, ls=ls)
    lo, hi = _view(ax_x, [ch.points * f, ch.ucl * f, ch.lcl * f, [ch.center * f]])
    labels = [(ch.ucl[-1] * f, f"UCL {_fmt(ch.ucl[-1] * f)}", "k"),
              (ch.center * f, f"CL {_fmt(ch.center * f)}", "k"),
              (ch.lcl[-1] * f, f"LCL {_fmt(ch.lcl[-1] * f)}", "k")]
    for lim, name in ((band.min, "spec min"), (band.max, "spec max")):
        if lim is None:
            continue
        y = lim * f
        if lo <= y <= hi:
            ax_x.axhline(y, color=COLORS["fail"], lw=1.0, ls=":")
            labels.append((y, f"{name} {_fmt(y)}", COLORS["fail"]))
    _side_labels(ax_x, labels, lo, hi, h / 2)
    r_lo, r_hi = _view(ax_r, [ch.spread * f, ch.spread_ucl * f, [0.0]], bottom=0.0)
    _side_labels(ax_r, [(ch.spread_ucl[-1] * f, f"UCL {_fmt(ch.spread_ucl[-1] * f)}", "k")],
                 r_lo, r_hi, h / 2)
    for k in cur:
        ax_x.plot(i[k], ch.points[k] * f, "o", color="#1f77b4", ms=6)
        if np.isfinite(ch.spread[k]):
            ax_r.plot(i[k], ch.spread[k] * f, "o", color="#1f77b4", ms=6)
    flagged = [k for k, fl in enumerate(ch.flags) if fl]
    for k in flagged:
        rules = set(ch.flags[k])
        if rules - {"R"}:
            ax_x.plot(i[k], ch.points[k] * f, "o", ms=11, mfc="none", mec=COLORS["fail"],
                      mew=1.4)
        if "R" in rules and np.isfinite(ch.spread[k]):
            ax_r.plot(i[k], ch.spread[k] * f, "o", ms=11, mfc="none", mec=COLORS["fail"],
                      mew=1.4)
    ax_x.set_ylabel((r"$\bar{X}$" if ch.kind == "xbar-r" else "X") + _unit_txt(du), fontsize=9)
    ax_r.set_ylabel(("R" if ch.kind == "xbar-r" else "mR") + _unit_txt(du), fontsize=9)
    ax_x.tick_params(labelbottom=False)
    ax_r.set_xticks(i)
    ax_r.set_xticklabels([lab if k % step == 0 else "" for k, lab in enumerate(ch.labels)],
                         fontsize=8, rotation=30 if rotate else 0, ha="right" if rotate
                         else "center")
    ax_r.set_xlabel("lot", fontsize=9)
    ax_r.set_xlim(-0.7, len(i) - 0.3)
    if flagged:
        txt = "; ".join(f"{ch.labels[k]}: {', '.join(ch.flags[k])}" for k in flagged)
        doc.text(doc.clip(f"Rules broken: {txt}", doc.width * 2.8, 8), size=8,
                 color=COLORS["fail"])
    else:
        doc.text("No run rule broken.", size=8)


def _below_axes(labels: list[str], rotate: bool) -> float:
    """Room [in] under a chart for its lot labels (8 pt, turned 30° when ``rotate``) and the
    axis label "lot" (9 pt): tick and label pads as matplotlib's defaults, 0.08 in to spare."""
    from labqc.report.layout import text_width

    w = max((text_width(s, 8) for s in labels), default=0.0)
    line8, line9 = 8 * 1.17 / 72, 9 * 1.17 / 72  # line heights of DejaVu Sans
    tick_labels = w * 0.5 + line8 * 0.866 if rotate else line8
    return max(0.45, (3.5 + 3.5 + 4.0) / 72 + tick_labels + line9 + 0.08)


def _view(ax, arrays, bottom: float | None = None) -> tuple[float, float]:
    """y range holding every finite value of ``arrays`` with 12 % margin on each side."""
    v = np.concatenate([np.asarray(a, float).ravel() for a in arrays])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return ax.get_ylim()
    lo, hi = float(v.min()), float(v.max())
    pad = 0.12 * (hi - lo) if hi > lo else (0.05 * abs(hi) or 1.0)
    lo, hi = lo - pad, hi + pad
    if bottom is not None:
        lo = bottom
    ax.set_ylim(lo, hi)
    return lo, hi


def _side_labels(ax, labels, lo: float, hi: float, height_in: float) -> None:
    """Labels ``(y, text, colour)`` just right of the axes at their heights (data units), off
    the plotting area, pushed apart so that no two overlap (7 pt text, 9 pt apart)."""
    pts = [(float((y - lo) / (hi - lo)), s, c) for y, s, c in labels
           if math.isfinite(y) and hi > lo]
    pts.sort(key=lambda p: p[0])
    gap = 9.0 / 72.0 / max(height_in, 0.5)  # axes fraction
    ys = [p[0] for p in pts]
    for k in range(1, len(ys)):  # upwards, then back down from the top if pushed off
        ys[k] = max(ys[k], ys[k - 1] + gap)
    if ys and ys[-1] > 1.0 + gap:
        ys[-1] = 1.0 + gap
        for k in range(len(ys) - 2, -1, -1):
            ys[k] = min(ys[k], ys[k + 1] - gap)
    for yf, (_, s, c) in zip(ys, pts, strict=True):
        ax.annotate(s, xy=(1.0, yf), xycoords="axes fraction", xytext=(4, 0),
                    textcoords="offset points", va="center", ha="left", fontsize=7, color=c,
                    annotation_clip=False)


def _steps(ax, i, y, ls="-"):
    """Horizontal segments of width 1 centred on every point (limits that vary per lot)."""
    xs, ys = [], []
    for k, v in zip(i, y, strict=True):
        xs += [k - 0.5, k + 0.5, np.nan]
        ys += [v, v, np.nan]
    ax.plot(xs, ys, color="k", lw=0.9, ls=ls)
