"""Ticks, tick labels and grid lines of the report's plots drawn as a few artists per axis.

matplotlib builds every tick of every axis as five artists (two tick marks, a grid line and
two labels) each time a figure is drawn; on a specimen page (six small plots) that is half of
the page's drawing time. :func:`lean_ticks` computes the same tick positions and labels with
the axis' own locator and formatter once the view limits are final, and draws each axis' grid
lines as one path, its tick marks as one marker line and its labels as plain texts - the same
marks at the same places, in vector form - then places the axis label where matplotlib would
(beyond the tick labels' extent). An axis with anything else than the default linear
locator, formatter and outward ticks (log axes, fixed tick labels, an offset or a rotation)
keeps matplotlib's own ticks.
"""

from __future__ import annotations

import math

__all__ = ["lean_ticks"]


def _plan(axis) -> dict | None:
    """What the axis would draw - ``{"locs", "labels", ...}`` - or None to leave it alone."""
    import matplotlib as mpl
    from matplotlib.ticker import AutoLocator, MaxNLocator, NullLocator, ScalarFormatter

    if axis.get_scale() != "linear" or not axis.get_visible():
        return None
    loc, fmt = axis.get_major_locator(), axis.get_major_formatter()
    if not isinstance(loc, (AutoLocator, MaxNLocator)) or type(fmt) is not ScalarFormatter:
        return None
    if not isinstance(axis.get_minor_locator(), NullLocator):
        return None
    kw = axis.get_tick_params(which="major")
    name = axis.__name__  # "xaxis" / "yaxis"
    side1, side2 = ("bottom", "top") if name == "xaxis" else ("left", "right")
    if kw.get(side2) or kw.get(f"label{side2}") or kw.get("labelrotation", 0):
        return None
    rc = "xtick" if name == "xaxis" else "ytick"
    direction = kw.get("direction", mpl.rcParams[f"{rc}.direction"])
    if direction != "out" or any(k.startswith("grid_") and k not in (
            "grid_alpha", "grid_lw", "grid_linewidth", "grid_color", "grid_linestyle",
            "grid_ls", "grid_c") for k in kw):
        return None
    locs = list(loc())
    labels = fmt.format_ticks(locs)
    if fmt.get_offset():
        return None  # an offset text: matplotlib places it
    lo, hi = sorted(axis.get_view_interval())
    tol = 1e-10 * max(abs(hi - lo), 1e-300)
    keep = [(x, s) for x, s in zip(locs, labels, strict=True)
            if math.isfinite(x) and lo - tol <= x <= hi + tol]
    labelcolor = kw.get("labelcolor", mpl.rcParams[f"{rc}.labelcolor"])
    if labelcolor == "inherit":
        labelcolor = mpl.rcParams[f"{rc}.color"]
    size = kw.get("length", mpl.rcParams[f"{rc}.major.size"])
    return {
        "name": name, "locs": [x for x, _ in keep], "labels": [s for _, s in keep],
        "tick": kw.get(side1, True), "label": kw.get(f"label{side1}", True),
        "size": size, "width": kw.get("width", mpl.rcParams[f"{rc}.major.width"]),
        "color": kw.get("color", mpl.rcParams[f"{rc}.color"]),
        "pad": kw.get("pad", mpl.rcParams[f"{rc}.major.pad"]) + size,
        "labelsize": kw.get("labelsize", mpl.rcParams[f"{rc}.labelsize"]),
        "labelcolor": labelcolor,
        "grid": kw.get("gridOn", False),
        "grid_color": kw.get("grid_color", kw.get("grid_c", mpl.rcParams["grid.color"])),
        "grid_alpha": kw.get("grid_alpha", mpl.rcParams["grid.alpha"]),
        "grid_lw": kw.get("grid_lw", kw.get("grid_linewidth", mpl.rcParams["grid.linewidth"])),
        "grid_ls": kw.get("grid_ls", kw.get("grid_linestyle", mpl.rcParams["grid.linestyle"])),
    }


def _layer_class():
    from matplotlib.artist import Artist
    from matplotlib.lines import TICKDOWN, TICKLEFT, Line2D
    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    class _AxisMarks(Artist):
        """Grid lines (one path), tick marks (one marker line) and tick labels of one axis;
        drawn just before the axis, which then draws only its label (moved beyond the tick
        labels here, as matplotlib's own ticks would move it)."""

        def __init__(self, ax, axis, plan):
            super().__init__()
            self.ax, self.axis, self.plan = ax, axis, plan
            self.set_zorder(axis.get_zorder())
            self.base_labelpad = axis.labelpad
            x = plan["name"] == "xaxis"
            nan = float("nan")
            pts, ends = [], []
            for v in plan["locs"]:
                pts += [v, v, nan]
                ends += [0.0, 1.0, nan]
            grid_xy = (pts, ends) if x else (ends, pts)
            self.grid = Line2D(*grid_xy, color=plan["grid_color"], alpha=plan["grid_alpha"],
                               lw=plan["grid_lw"], ls=plan["grid_ls"],
                               transform=ax.get_xaxis_transform("grid") if x
                               else ax.get_yaxis_transform("grid"))
            self.grid.set_clip_path(ax.patch)
            zeros = [0.0] * len(plan["locs"])
            tick_xy = (plan["locs"], zeros) if x else (zeros, plan["locs"])
            self.marks = Line2D(*tick_xy, ls="none", marker=TICKDOWN if x else TICKLEFT,
                                color=plan["color"], markeredgecolor=plan["color"],
                                markersize=plan["size"], markeredgewidth=plan["width"],
                                transform=ax.get_xaxis_transform("tick1") if x
                                else ax.get_yaxis_transform("tick1"))
            tr, va, ha = (ax.get_xaxis_text1_transform(plan["pad"]) if x
                          else ax.get_yaxis_text1_transform(plan["pad"]))
            self.texts = []
            for v, s in zip(plan["locs"], plan["labels"], strict=True):
                if not s or not plan["label"]:
                    continue
                t = Text(v if x else 0.0, 0.0 if x else v, s, fontsize=plan["labelsize"],
                         color=plan["labelcolor"], va=va, ha=ha, transform=tr)
                self.texts.append(t)
            for a in (self.grid, self.marks, *self.texts):
                a.set_figure(ax.figure)

        def get_children(self):
            return [self.grid, self.marks, *self.texts]

        def draw(self, renderer):
            if not self.get_visible():
                return
            plan = self.plan
            if plan["grid"]:
                self.grid.draw(renderer)
            if plan["tick"] and plan["locs"]:
                self.marks.draw(renderer)
            boxes = []
            for t in self.texts:
                t.draw(renderer)
                boxes.append(t.get_window_extent(renderer))
            # the axis label beyond the tick labels, as matplotlib's Axis places it
            x = plan["name"] == "xaxis"
            spine = self.ax.spines.get("bottom" if x else "left", self.ax)
            sb = spine.get_window_extent(renderer)  # without ticks: the axis has none now
            dpi = self.ax.figure.dpi
            out = plan["size"] * dpi / 72.0 if plan["tick"] and plan["locs"] else 0.0
            with_ticks = Bbox.from_extents(sb.x0 - (0.0 if x else out),
                                           sb.y0 - (out if x else 0.0), sb.x1, sb.y1)
            bb = Bbox.union([*boxes, with_ticks])
            extra = (sb.y0 - bb.y0) if x else (sb.x0 - bb.x0)
            self.axis.labelpad = self.base_labelpad + extra * 72.0 / dpi
            self.stale = False

    return _AxisMarks


def lean_ticks(fig) -> int:
    """Replace matplotlib's per-tick artists of every eligible axis of ``fig`` (see the
    module) with a few artists drawing the same marks; returns how many axes changed.

    Call it once all plotting is done (the view limits are read here and fixed)."""
    from matplotlib.ticker import NullLocator

    plans = []
    for ax in fig.axes:  # first every plan: shared axes share one locator
        for axis in (ax.xaxis, ax.yaxis):
            p = _plan(axis)
            if p is not None:
                plans.append((ax, axis, p))
    if not plans:
        return 0
    cls = _layer_class()
    for ax, axis, p in plans:
        lo, hi = axis.get_view_interval()
        if axis.__name__ == "xaxis":
            ax.set_xlim(lo, hi, auto=False)
        else:
            ax.set_ylim(lo, hi, auto=False)
        ax.add_artist(cls(ax, axis, p))
    for _ax, axis, _p in plans:
        axis.set_major_locator(NullLocator())
        axis.set_minor_locator(NullLocator())
    return len(plans)
