"""The report's own PDF text layer (:mod:`labqc.report.pdftext`) against matplotlib's text
drawing: the same strings at the same baseline, a left-aligned string starting at its anchor,
a right-aligned one ending exactly at it (widths from the font's hmtx table read by fontTools,
independently of FreeType), the characters in the embedded TrueType font's ToUnicode map
(text extraction returns them), everything else drawn by matplotlib itself (the same content
stream as without the layer), and the demo report's text unchanged."""

import io
import re

import matplotlib
import pytest

from labqc.report import pdftext
from labqc.report.layout import page_text

pypdf = pytest.importorskip("pypdf")

RC = {"pdf.fonttype": 42, "ps.fonttype": 42, "pdf.compression": 0}
STRINGS = [  # (text, ha, weight, family)
    ("Hello World AV To", "left", "normal", None),
    ("0.9699 ± 0.0021", "right", "bold", None),
    ("σ ≤ 5 … – χ²/dof", "center", "normal", None),
    ("Wafer Type fi", "right", "normal", None),
    ("41c6c7863e592bd1…", "left", "normal", "monospace"),
    ("165.0 kPa", "right", "normal", "monospace"),
]


@pytest.fixture
def slow(monkeypatch):
    """Draw every PageText with matplotlib's own Text.draw."""
    monkeypatch.setattr(pdftext, "_draw", lambda t, r: False)


def _figure(strings=STRINGS, **extra):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.27, 11.69))
    for k, (s, ha, weight, fam) in enumerate(strings):
        kw = {"family": fam} if fam else {}
        page_text(fig, 0.5, 0.9 - 0.05 * k, s, fontsize=9 if k % 2 else 8, ha=ha,
                  weight=weight, color="#555555" if k == 2 else "k", **kw, **extra)
    return fig


def _pdf(fig) -> bytes:
    from matplotlib.backends.backend_pdf import PdfPages

    buf = io.BytesIO()
    with matplotlib.rc_context(RC), PdfPages(buf, metadata={"CreationDate": None}) as pdf:
        pdf.savefig(fig)
    return buf.getvalue()


def _runs(data: bytes) -> list[tuple[str, float, float, float, str]]:
    """``(text, x, y, size, font name)`` of every text-showing operation of page 1."""
    out = []
    page = pypdf.PdfReader(io.BytesIO(data)).pages[0]
    page.extract_text(visitor_text=lambda text, cm, tm, font, size: out.append(
        (text, cm[4] + tm[4], cm[5] + tm[5], size, str(font.get("/BaseFont")) if font else ""))
        if text.strip() else None)
    return out


def test_fast_path_is_used_on_the_tested_matplotlib():
    major_minor = tuple(int(p) for p in matplotlib.__version__.split(".")[:2])
    if major_minor != (3, 11):
        pytest.skip(f"the text layer was written against matplotlib 3.11 "
                    f"(here {matplotlib.__version__}): it falls back to matplotlib's drawing")
    assert pdftext.fast_path_available()
    drawn = []
    original = pdftext._draw

    def spy(t, r):
        ok = original(t, r)
        drawn.append(ok)
        return ok

    pdftext._draw = spy
    try:
        _pdf(_figure())
    finally:
        pdftext._draw = original
    assert drawn == [True] * len(STRINGS)


def test_positions_against_font_metrics_and_matplotlib(monkeypatch):
    from fontTools.ttLib import TTFont
    from matplotlib.font_manager import FontProperties, fontManager

    fast = _runs(_pdf(_figure()))
    monkeypatch.setattr(pdftext, "_draw", lambda t, r: False)
    slow = _runs(_pdf(_figure()))
    # matplotlib splits a string where it switches glyph subsets (ligatures): join its runs
    joined: list[list] = []
    for text, x, y, size, font in slow:
        if joined and abs(joined[-1][2] - y) < 1e-6:
            joined[-1][0] += text
        else:
            joined.append([text, x, y, size, font])
    assert [r[0] for r in fast] == [s for s, *_ in STRINGS]
    assert [r[0].replace(" ", "") for r in joined] == [s.replace(" ", "") for s, *_ in STRINGS]
    W = 8.27 * 72.0
    for (s, ha, weight, fam), (text, x, y, size, _font), ref in zip(STRINGS, fast, joined,
                                                                  strict=True):
        assert y == pytest.approx(ref[2], abs=1e-6), f"{s!r}: baseline moved"
        assert size == ref[3]
        # independent width: the font file's advance widths (fontTools, font units)
        prop = FontProperties(family=fam or "sans-serif", weight=weight)
        tt = TTFont(fontManager.findfont(prop), lazy=True)
        cmap, hmtx, upem = tt.getBestCmap(), tt["hmtx"], tt["head"].unitsPerEm
        width = sum(hmtx[cmap[ord(c)]][0] for c in s) / upem * size
        anchor = 0.5 * W
        start = {"left": anchor, "right": anchor - width, "center": anchor - width / 2}[ha]
        assert x == pytest.approx(start, abs=1e-3), f"{s!r}: starts {x - start:+.4f} pt off"
        # matplotlib's own start differs only by its kerning of the string (none in digits
        # and hex: within 0.1 pt; 'Wa', 'Ty', 'AV' kern by up to 1 pt each)
        kerned = any(p in s for p in ("Wa", "Ty", "AV", "To"))
        assert abs(x - ref[1]) <= (3.0 if kerned else 0.1), \
            f"{s!r}: {x:.3f} pt against matplotlib's {ref[1]:.3f} pt"


def test_text_extraction_and_embedded_truetype_fonts():
    data = _pdf(_figure())
    r = pypdf.PdfReader(io.BytesIO(data))
    text = r.pages[0].extract_text()
    for s, *_ in STRINGS:
        assert s in text, f"{s!r} not extracted (ToUnicode map incomplete?)"
    fonts = r.pages[0]["/Resources"]["/Font"]
    names = set()
    for f in fonts.values():
        f = f.get_object()
        assert f["/Subtype"] == "/Type0", "not a CID TrueType font"
        desc = f["/DescendantFonts"][0].get_object()
        assert desc["/Subtype"] == "/CIDFontType2"
        assert "/FontFile2" in desc["/FontDescriptor"].get_object(), "font not embedded"
        names.add(re.sub(r"^/[A-Z]{6}\+", "", str(f["/BaseFont"])))
    # ps.fonttype 42: one subset per font, the characters above U+00FF in it too
    assert sorted(names) == ["DejaVuSans", "DejaVuSans-Bold", "DejaVuSansMono"], names


@pytest.mark.parametrize("extra", [{"va": "top"}, {"va": "center"}, {"rotation": 30}])
def test_what_the_layer_does_not_handle_is_matplotlibs_drawing(extra, monkeypatch):
    strings = [*STRINGS, ("$x^2$ mathtext", "left", "normal", None),
               ("two\nlines", "left", "normal", None)]
    fast = _pdf(_figure(strings, **extra))
    monkeypatch.setattr(pdftext, "_draw", lambda t, r: False)
    assert fast == _pdf(_figure(strings, **extra)), "the fallback must be matplotlib's own"


def test_agg_rendering_is_matplotlibs(tmp_path):
    """PNG pages (Agg) are drawn by matplotlib's Text.draw: pixel-identical to fig.text."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    a = _figure()
    b = Figure(figsize=(8.27, 11.69))
    for k, (s, ha, weight, fam) in enumerate(STRINGS):
        kw = {"family": fam} if fam else {}
        b.text(0.5, 0.9 - 0.05 * k, s, fontsize=9 if k % 2 else 8, ha=ha, weight=weight,
               color="#555555" if k == 2 else "k", **kw)
    img = []
    for fig in (a, b):
        c = FigureCanvasAgg(fig)
        c.draw()
        img.append(np.asarray(c.buffer_rgba()).copy())
    assert np.array_equal(img[0], img[1])


def test_demo_report_text_unchanged(tmp_path, monkeypatch):
    """Every page of a lot report extracts to the same words with the layer as without."""
    from labqc.qc import parse_spec, run_qc
    from labqc.qc.synthetic import simulate_features, write_synthetic_lot
    from labqc.report import write_report
    from tests.test_qc_lot import spec_text

    nominal = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}
    write_synthetic_lot(tmp_path / "lot", {"S1": nominal, "S2": {**nominal, "tau": 0.8}},
                        velocities=(0.285, 0.29), lot_id="T-1")
    spec = parse_spec(spec_text(simulate_features("SRKV", nominal, 0.285), specimens=2,
                                impacts=2), source="syn.toml")
    res = run_qc(tmp_path / "lot", spec, out=tmp_path / "o" / "T-1.pdf", workers=1, pdf=False,
                 register=None)
    write_report(res, tmp_path / "fast.pdf", workers=1)
    monkeypatch.setattr(pdftext, "_draw", lambda t, r: False)
    write_report(res, tmp_path / "slow.pdf", workers=1)
    pages = [[sorted(p.extract_text().split()) for p in pypdf.PdfReader(tmp_path / n).pages]
             for n in ("fast.pdf", "slow.pdf")]
    assert len(pages[0]) == len(pages[1]) >= 5
    for k, (f, s) in enumerate(zip(*pages, strict=True)):
        assert f == s, f"page {k + 1}: words differ"


def test_plot_text_without_ligatures_one_subset_per_font():
    """A plot label with "fi" (drawn by matplotlib) would be shaped into a ligature glyph,
    which matplotlib embeds in a second subset of the font: the document's pages switch
    ligatures off, so each font is embedded once."""
    from labqc.report.layout import Document

    doc = Document(header="h", footer="f")
    doc.new_page("Identified fits")  # a heading (va top: matplotlib draws it) with "fi"
    ax = doc.axes(3.0)
    ax = ax[0] if isinstance(ax, list) else ax
    ax.plot([0, 1], [0, 1], label="final fit")
    ax.set_xlabel("first specimen, fitted")
    ax.legend()
    doc.text("the final fit of the first specimen", size=9)
    r = pypdf.PdfReader(io.BytesIO(_pdf(doc.finish()[0])))
    fonts = [str(f.get_object()["/BaseFont"]) for f in r.pages[0]["/Resources"]["/Font"].values()]
    bases = [re.sub(r"^/[A-Z]{6}\+", "", f) for f in fonts]
    assert len(bases) == len(set(bases)), fonts
    assert "first specimen, fitted" in r.pages[0].extract_text()
