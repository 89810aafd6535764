"""The report's lean ticks (labqc.report.ticks) against matplotlib's own: the same figure
drawn both ways gives the same pixels (Agg, 100 dpi), the same visible tick labels at the same
places and the same axis-label positions; axes the lean path must not touch (log scale, fixed
tick labels, an offset, labels off) are left to matplotlib or drawn without their labels."""

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from labqc.report.ticks import lean_ticks  # noqa: E402
from tests.test_report_overlap import drawn_texts  # noqa: E402


def _figure():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 5.0), dpi=100)
    a = fig.add_axes((0.15, 0.58, 0.3, 0.33))   # time axis, labels hidden (shared below)
    b = fig.add_axes((0.15, 0.12, 0.3, 0.33))
    c = fig.add_axes((0.62, 0.58, 0.3, 0.33))   # log x: matplotlib's ticks
    d = fig.add_axes((0.62, 0.12, 0.3, 0.33))   # fixed x tick labels; y with an offset
    t = np.linspace(-2.0, 27.0, 60)
    a.plot(t, 1e3 * np.sin(t / 9), "o", ms=2)
    b.sharex(a)
    b.plot(t, -4e-3 * np.cos(t / 5))
    for ax in (a, b, c, d):
        ax.grid(alpha=0.3, lw=0.6)
        ax.tick_params(labelsize=8)
    a.tick_params(labelbottom=False)
    a.set_ylabel("a [m/s²]")
    b.set_ylabel("v [m/s]")
    b.set_xlabel("time [ms]")
    c.semilogx([1e-2, 1.0, 1e2], [0.2, 0.5, 0.9])
    c.set_xlabel("Π")
    d.plot([0, 1, 2], [1000.001, 1000.003, 1000.002])
    d.set_xticks([0, 1, 2])
    d.set_xticklabels(["L1", "L2", "L3"])
    d.set_ylabel("X")
    return fig


def _draw(fig):
    canvas, r, drawn = drawn_texts(fig)
    texts = sorted((t.get_text(), tuple(np.round(t.get_window_extent(r).bounds, 2)))
                   for t in drawn if t.get_visible() and t.get_text())
    labels = [tuple(np.round(ax_.label.get_window_extent(r).bounds, 2))
              for ax in fig.axes for ax_ in (ax.xaxis, ax.yaxis)]
    return np.asarray(canvas.buffer_rgba()).astype(int), texts, labels


def test_lean_ticks_draw_what_matplotlib_draws():
    px0, texts0, labels0 = _draw(_figure())
    fig = _figure()
    n = lean_ticks(fig)
    # a: x (labels off) and y; b: x and y; c: y only (log x); d: neither (fixed x labels,
    # y needs an offset text)
    assert n == 5, n
    px1, texts1, labels1 = _draw(fig)
    assert texts1 == texts0, (set(texts0) ^ set(texts1))
    assert labels1 == labels0  # axis labels beyond the tick labels, to 0.01 px
    diff = np.abs(px1 - px0).max(axis=2)
    assert (diff > 0).sum() == 0, f"{(diff > 0).sum()} pixels differ (max {diff.max()})"
    assert len(texts1) >= 25, texts1  # tick labels of 6 axes, axis labels, offset


def test_lean_ticks_follow_the_final_limits_and_keep_them():
    fig = _figure()
    ax = fig.axes[1]
    lean_ticks(fig)
    lo, hi = ax.get_xlim()
    ax.plot([100.0, 200.0], [0.0, 0.0])  # drawn after: the limits (and so the ticks) stay
    assert ax.get_xlim() == (lo, hi)
    assert lean_ticks(fig) == 0  # nothing left to change: idempotent
