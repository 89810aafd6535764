"""The PDF report: pages present, verdict and reasons on the cover, every page rendered to
PNG (by matplotlib, and by poppler when installed) at 100 % zoom and checked for legibility
(A4, no text below 8 pt, nothing outside the page), atomic writing."""

import re
import shutil
import subprocess

import numpy as np
import pytest

from labqc.qc import parse_spec, run_qc
from labqc.qc.synthetic import simulate_features, write_synthetic_lot
from labqc.report import report_figures, save_pages_png, write_report
from labqc.report.layout import MIN_FONT_PT, PAGE_SIZE_IN

NOMINAL = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}


@pytest.fixture(scope="module")
def failing_lot(tmp_path_factory):
    """3 x 3 synthetic lot, S2 out of spec, one truncated trace, identified spec, PDF."""
    from tests.test_qc_lot import spec_text

    root = tmp_path_factory.mktemp("report")
    lot = root / "lot-R"
    write_synthetic_lot(lot, {"S1": NOMINAL, "S2": {**NOMINAL, "gamma": 0.95},
                              "S3": {**NOMINAL, "tau": 0.8}}, lot_id="R-42")
    data = (lot / "S3_3.h5").read_bytes()
    (lot / "S3_3.h5").write_bytes(data[: len(data) // 2])
    nom = simulate_features("SRKV", NOMINAL, 0.285)
    spec = parse_spec(spec_text(nom, identified=True), source="syn.toml")
    res = run_qc(lot, spec, out=root / "out" / "R-42.pdf", workers=1)
    return res


@pytest.fixture(scope="module")
def pages(failing_lot):
    return report_figures(failing_lot)


def _texts(fig):
    from matplotlib.text import Text

    return [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def test_report_pages_and_content(failing_lot, pages):
    res = failing_lot
    titles = [t for t, _ in pages]
    for want in ("Lot QC report", "Rig, calibration and test conditions", "Lot summary",
                 "Specimen S1: PASS", "Specimen S2: FAIL", "Specimen S3: INCOMPLETE",
                 "Master curves with the specimens' impacts", "Identified parameters (SRKV)",
                 "Control charts", "Provenance"):
        assert want in titles, f"page {want!r} missing from {titles}"
    cover = " ".join(_texts(pages[0][1]))
    assert "FAIL" in cover
    assert re.search(r"specimen S2: restitution = [\d.]+ is above the maximum", cover), cover
    assert "S3_3.h5 (specimen S3): not analysable: the file is truncated" in cover
    assert "Checked and released by" in cover
    summary = " ".join(_texts(pages[titles.index("Lot summary")][1]))
    assert "S3_3.h5" in summary and "not analysable" in summary
    prov = " ".join(_texts(pages[titles.index("Provenance")][1]))
    for rec in res.impacts:
        assert rec.sha256 in prov, f"{rec.file}: hash not in the provenance page"
    assert res.spec.sha256 in prov
    # the PDF on disk: one page per figure, a complete file
    pdf = res.outputs["pdf"]
    raw = open(pdf, "rb").read()
    assert raw.startswith(b"%PDF") and raw.rstrip().endswith(b"%%EOF")
    n_pages = len(re.findall(rb"/Type\s*/Page[^s]", raw))
    assert n_pages == len(pages), f"{n_pages} pages in the PDF, {len(pages)} figures"


def test_pages_render_legibly_at_100_percent(pages):
    """Every page drawn by Agg at 100 dpi (what a screen shows at 100 % zoom): A4, ink on
    it, no text below the minimum size, no text leaving the page."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    W, H = round(PAGE_SIZE_IN[0] * 100), round(PAGE_SIZE_IN[1] * 100)
    for k, (title, fig) in enumerate(pages, 1):
        fig.set_dpi(100)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        img = np.asarray(canvas.buffer_rgba())
        assert abs(img.shape[1] - W) <= 1 and abs(img.shape[0] - H) <= 1, (
            f"page {k} is {img.shape[1]}x{img.shape[0]} px, A4 at 100 dpi is {W}x{H}")
        ink = np.mean(img[..., :3].mean(axis=2) < 230)
        assert ink > 0.005, f"page {k} ({title}) is nearly blank ({100 * ink:.2f} % ink)"
        renderer = canvas.get_renderer()
        fw, fh = fig.bbox.width, fig.bbox.height
        for t in fig.findobj(Text):
            if not t.get_visible() or not t.get_text().strip():
                continue
            assert t.get_fontsize() >= MIN_FONT_PT, (
                f"page {k} ({title}): {t.get_text()[:40]!r} at {t.get_fontsize()} pt < "
                f"{MIN_FONT_PT} pt")
            bb = t.get_window_extent(renderer)
            if bb.x1 < 0 or bb.x0 > fw or bb.y1 < 0 or bb.y0 > fh:
                continue  # not drawn: e.g. a tick label outside the axes' view limits
            assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= fw + 1 and bb.y1 <= fh + 1, (
                f"page {k} ({title}): {t.get_text()[:40]!r} leaves the page: {bb}")


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="poppler's pdftoppm not installed")
def test_pdf_renders_with_poppler(failing_lot, pages, tmp_path):
    import matplotlib.image as mpimg

    subprocess.run(["pdftoppm", "-r", "100", "-png", failing_lot.outputs["pdf"],
                    str(tmp_path / "p")], check=True, timeout=120)
    files = sorted(tmp_path.glob("p-*.png"))
    assert len(files) == len(pages)
    for f in files:
        img = mpimg.imread(f)
        assert abs(img.shape[1] - 827) <= 1 and abs(img.shape[0] - 1169) <= 1, f.name
        assert np.mean(img[..., :3].mean(axis=2) < 0.9) > 0.005, f"{f.name} nearly blank"


def test_report_is_written_atomically(failing_lot, tmp_path, monkeypatch):
    target = tmp_path / "r.pdf"
    target.write_bytes(b"%PDF-1.4 the previous report\n%%EOF\n")
    before = target.read_bytes()
    import labqc.report.pages as pages

    def boom(_r):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(pages, "sections", boom)
    with pytest.raises(RuntimeError):
        write_report(failing_lot, target)
    assert target.read_bytes() == before, "a failed write changed the existing report"
    assert [p.name for p in tmp_path.iterdir()] == ["r.pdf"], "temporary file left behind"
    with pytest.raises(ValueError, match=".pdf"):
        write_report(failing_lot, tmp_path / "r.png")


def test_measured_only_report_has_no_identification_pages(tmp_path):
    from tests.test_qc_lot import spec_text

    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285, 0.29))
    nom = simulate_features("SRKV", NOMINAL, 0.285)
    res = run_qc(lot, parse_spec(spec_text(nom, specimens=1, impacts=2)),
                 out=tmp_path / "m.pdf", workers=1, register=None)
    figs = report_figures(res)
    titles = [t for t, _ in figs]
    assert not any(t.startswith(("Master curves", "Identified parameters")) for t in titles)
    rig = " ".join(_texts(figs[1][1]))
    assert len(save_pages_png(res, tmp_path / "png")) == len(figs)
    assert "Not run: the spec has no [identification] table" in rig
    assert res.verdict == "pass", res.reasons
