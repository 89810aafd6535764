"""No text of the report covers another: every page of the demo report and of the defect
demo report (``labqc demo --defect``: S2 out of spec) is drawn, the window extents of all
visible non-empty texts are collected, and no two may intersect by more than 1 px; a page
with a planted overlap proves the check finds one."""

import numpy as np
import pytest

from labqc.qc.demo import run_demo
from labqc.report import report_figures
from labqc.report.layout import Document

TOL_PX = 1.0


def drawn_texts(fig):
    """Draw ``fig`` with Agg: ``(canvas, renderer, the Text artists actually drawn)`` (not,
    e.g., tick labels outside the view)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    canvas = FigureCanvasAgg(fig)
    drawn = []
    original = Text.draw

    def record(self, renderer):
        drawn.append(self)
        return original(self, renderer)

    Text.draw = record
    try:
        canvas.draw()
    finally:
        Text.draw = original
    return canvas, canvas.get_renderer(), drawn


def overlapping_texts(fig, tol_px: float = TOL_PX) -> list[tuple[str, str, float, float]]:
    """Pairs of visible non-empty texts of ``fig`` whose boxes intersect by more than
    ``tol_px`` in both directions: ``[(text a, text b, overlap x, overlap y), ...]``."""
    fig.set_dpi(100)
    _canvas, renderer, drawn = drawn_texts(fig)
    W, H = fig.bbox.width, fig.bbox.height
    texts, boxes = [], []
    for t in drawn:
        if not t.get_visible() or not t.get_text().strip():
            continue
        bb = t.get_window_extent(renderer)
        if bb.x1 < 0 or bb.x0 > W or bb.y1 < 0 or bb.y0 > H or bb.width == 0:
            continue  # not drawn: e.g. a tick label outside the axes' view limits
        texts.append(t.get_text())
        boxes.append((bb.x0, bb.y0, bb.x1, bb.y1))
    if len(boxes) < 2:
        return []
    b = np.asarray(boxes)
    ox = np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0])
    oy = np.minimum(b[:, None, 3], b[None, :, 3]) - np.maximum(b[:, None, 1], b[None, :, 1])
    hit = (ox > tol_px) & (oy > tol_px)
    i, j = np.nonzero(np.triu(hit, 1))
    return [(texts[a], texts[c], float(ox[a, c]), float(oy[a, c])) for a, c in zip(i, j)]


def _history(first: dict, n: int, seed: int = 7) -> list[dict]:
    """``n`` earlier register lots of the demo product: 3 specimen values per quantity
    scattered like the demo lot's, u_max moved up by 1.5 SD in the last 4 (rules broken)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        vals = {}
        for q, v in first["values"].items():
            v = np.asarray(v, float)
            m, s = v.mean(), max(v.std(ddof=1), 1e-3 * abs(v.mean()))
            vals[q] = [float(x) for x in rng.normal(m + (1.5 * s if k >= n - 4 and q == "u_max"
                                                        else 0.0), s, 3)]
        out.append({**first, "lot": f"2026-{101 + k}", "values": vals, "traces": []})
    return out


@pytest.fixture(scope="module", params=["demo", "defect", "register"])
def demo_pages(request, tmp_path_factory):
    """The demo report, the defect demo report, and the demo lot's report against a register
    of 24 earlier lots (control charts with a frozen baseline, rotated lot labels)."""
    from labqc.qc import read_register, run_qc
    from labqc.qc.register import write_register

    root = tmp_path_factory.mktemp("ovl")
    d = run_demo(root, defect=request.param == "defect", workers=1)
    if request.param == "defect":
        assert d.qc.verdict == "fail", d.qc.reasons
    if request.param != "register":
        return report_figures(d.qc)
    reg = root / "history.jsonl"
    write_register(reg, _history(read_register(d.qc.register)[0], 24), {})
    res = run_qc(d.lot, d.qc.spec, rig=d.rig, out=root / "h.pdf", register=reg, pdf=False,
                 workers=1)
    assert {c["status"] for c in res.control.values()} == {"frozen"}
    return report_figures(res)


def test_no_text_overlaps_on_any_page(demo_pages):
    assert len(demo_pages) >= 8
    bad = []
    for k, (title, fig) in enumerate(demo_pages, 1):
        for a, b, ox, oy in overlapping_texts(fig):
            bad.append(f"page {k} ({title}): {a[:40]!r} and {b[:40]!r} overlap by "
                       f"{ox:.1f} x {oy:.1f} px")
    assert not bad, "\n".join(bad[:20])


def test_the_check_finds_a_planted_overlap():
    doc = Document(header="h", footer="f")
    doc.new_page("Planted")
    doc.table(["a", "b"], [["1.000", "2.000"]], [1.0, 1.0])
    doc._put(0.65, 3.0, "u_max [mm]", size=8)
    doc._put(0.95, 3.0, "t_u [ms]", size=8)  # starts inside the first header's box
    fig = doc.finish()[0]
    found = overlapping_texts(fig)
    assert [(a, b) for a, b, _, _ in found] == [("u_max [mm]", "t_u [ms]")], found
    # texts touching by less than the tolerance are not an overlap
    doc = Document(header="h", footer="f")
    doc.new_page("Apart")
    doc.table(["u_max [mm]", "t_u [ms]"], [["0.000301", "0.0263"]])
    assert overlapping_texts(doc.finish()[0]) == []
