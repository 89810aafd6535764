"""The control-chart pages of the lot report (Xbar-R / X-mR charts with Cp/Cpk)."""

from __future__ import annotations

import math

import numpy as np

from labqc.qc.result import LotResult
from labqc.report.layout import COLORS, Document
from labqc.report.words import _LABEL, _disp_unit, _u

__all__ = ["control_pages"]


def control_pages(doc: Document, r: LotResult) -> None:
    if not r.control:
        return
    model = r.spec.identification.model if r.spec.identification else None
    items = list(r.control.items())
    for k in range(0, len(items), 2):
        doc.new_page("Control charts" if k == 0 else None)
        if k == 0:
            doc.text("Each lot of the register is a subgroup of its specimen values (specimen "
                     "means of measured quantities, identified parameters). Xbar-R charts: lot "
                     "means with limits grand mean ± A2·Rbar, lot ranges with limits D3·Rbar … "
                     "D4·Rbar, within-lot sigma = Rbar/d2; X-mR charts (individual values and "
                     "moving ranges) when every lot has one specimen. Dashed: control limits; "
                     "dotted red: the spec's band. Cp = (USL − LSL)/(6 sigma), Cpk = "
                     "min(USL − mean, mean − LSL)/(3 sigma). Filled marker: this lot; a red "
                     "ring: beyond a control limit.", size=8.5)
        for q, c in items[k:k + 2]:
            _chart(doc, r, q, c, model)


def _chart(doc: Document, r: LotResult, q: str, c: dict, model: str | None) -> None:
    ch, cap, band = c["chart"], c["capability"], c["band"]
    unit = _u(q, model)
    f = {"m": 1e3, "s": 1e3, "Pa": 1e-3}.get(unit, 1.0)
    du = _disp_unit(unit)
    cpk = cap.get("cpk")
    cp = cap.get("cp")
    sig = ch.sigma
    unit_txt = f" [{du}]" if du != "–" else ""
    doc.heading(f"{_LABEL.get(q, q)}{unit_txt}: {'Xbar-R' if ch.kind == 'xbar-r' else 'X-mR'} "
                f"chart, {len(ch.labels)} lot(s); sigma = "
                f"{'n/a' if not math.isfinite(sig) else f'{sig * f:.3g} {du}'.rstrip(' –')}, "
                f"Cp = {'n/a' if cp is None else f'{cp:.2f}'}, "
                f"Cpk = {'n/a' if cpk is None else f'{cpk:.2f}'}", size=10)
    h = min(3.6, max(doc.remaining() - 0.6, 2.8))
    ax_x, ax_r = doc.axes(h, n=2, gap=0.25, sharex=True)
    i = np.arange(len(ch.labels))
    cur = [k for k, lab in enumerate(ch.labels) if lab == r.lot_id]
    ax_x.plot(i, ch.points * f, "o-", color="#1f77b4", lw=1.0, ms=5, mfc="white")
    _steps(ax_x, i, ch.ucl * f, ls="--")
    _steps(ax_x, i, ch.lcl * f, ls="--")
    _steps(ax_x, i, np.full(i.size, ch.center * f), ls="-")
    for lim in (band.min, band.max):
        if lim is not None:
            ax_x.axhline(lim * f, color=COLORS["fail"], lw=1.0, ls=":")
    ax_r.plot(i, ch.spread * f, "o-", color="#1f77b4", lw=1.0, ms=5, mfc="white")
    _steps(ax_r, i, ch.spread_ucl * f, ls="--")
    _steps(ax_r, i, ch.spread_cl * f, ls="-")
    _steps(ax_r, i, ch.spread_lcl * f, ls="--")
    ax_r.set_ylim(bottom=0.0)
    for k in cur:
        ax_x.plot(i[k], ch.points[k] * f, "o", color="#1f77b4", ms=6)
        if np.isfinite(ch.spread[k]):
            ax_r.plot(i[k], ch.spread[k] * f, "o", color="#1f77b4", ms=6)
    for k in ch.out_of_control:
        ax_x.plot(i[k], ch.points[k] * f, "o", ms=11, mfc="none", mec=COLORS["fail"], mew=1.4)
    ax_x.set_ylabel((r"$\bar{X}$" if ch.kind == "xbar-r" else "X") + unit_txt, fontsize=9)
    ax_r.set_ylabel(("R" if ch.kind == "xbar-r" else "mR") + unit_txt, fontsize=9)
    ax_x.tick_params(labelbottom=False)
    ax_r.set_xticks(i)
    step = max(1, len(i) // 12)
    ax_r.set_xticklabels([lab if k % step == 0 else "" for k, lab in enumerate(ch.labels)],
                         fontsize=8, rotation=30 if len(i) > 6 else 0, ha="right" if len(i) > 6
                         else "center")
    ax_r.set_xlabel("lot", fontsize=9)
    ax_r.set_xlim(-0.7, len(i) - 0.3)


def _steps(ax, i, y, ls="-"):
    """Horizontal segments of width 1 centred on every point (limits that vary per lot)."""
    xs, ys = [], []
    for k, v in zip(i, y, strict=True):
        xs += [k - 0.5, k + 0.5, np.nan]
        ys += [v, v, np.nan]
    ax.plot(xs, ys, color="k", lw=0.9, ls=ls)
