"""The archival PDF: TrueType fonts embedded (no Type 3), XMP metadata equal to the document
information, an sRGB output intent and file ID (PDF/A-2b identification), an outline per
section and specimen; pages drawn in parallel processes give the same document as one
process; progress is reported per page; a failing worker is an error, not a hang."""

import re
import shutil
import subprocess

import pytest

from labqc.errors import LabqcError
from labqc.qc import parse_spec, run_qc
from labqc.qc.synthetic import simulate_features, write_synthetic_lot
from labqc.report import pdf as report_pdf
from labqc.report import write_report

pypdf = pytest.importorskip("pypdf")

NOMINAL = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}


@pytest.fixture(scope="module")
def lot_result(tmp_path_factory):
    """Two specimens x 2 impacts, measured quantities only (fast), no PDF yet."""
    from tests.test_qc_lot import spec_text

    root = tmp_path_factory.mktemp("rpdf")
    write_synthetic_lot(root / "lot", {"S1": NOMINAL, "S2": {**NOMINAL, "tau": 0.8}},
                        velocities=(0.285, 0.29), lot_id="P-1")
    nom = simulate_features("SRKV", NOMINAL, 0.285)
    spec = parse_spec(spec_text(nom, specimens=2, impacts=2), source="syn.toml")
    return run_qc(root / "lot", spec, out=root / "out" / "P-1.pdf", workers=1, pdf=False,
                  register=None)


def _fonts(reader):
    out = {}
    for page in reader.pages:
        for f in (page.get("/Resources", {}).get("/Font", {}) or {}).values():
            f = f.get_object()
            out[str(f.get("/BaseFont"))] = f
    return out


def _texts(reader):
    return [re.sub(r"\s+", " ", p.extract_text()) for p in reader.pages]


def test_archival_pdf(lot_result, tmp_path):
    import gc

    frozen = gc.get_freeze_count()
    path = write_report(lot_result, tmp_path / "r.pdf", workers=1)
    assert gc.get_freeze_count() == frozen == 0, "the pages set aside from the collector " \
        "while drawing must be handed back"
    r = pypdf.PdfReader(str(path))
    fonts = _fonts(r)
    assert fonts, "no font found"
    for name, f in fonts.items():
        assert f["/Subtype"] != "/Type3", f"{name} is a Type 3 font"
        assert f["/Subtype"] == "/Type0", f"{name}: {f['/Subtype']} (expected CID TrueType)"
        desc = f["/DescendantFonts"][0].get_object()
        assert desc["/Subtype"] == "/CIDFontType2" and "/FontFile2" in desc["/FontDescriptor"], (
            f"{name}: TrueType program not embedded")
    if shutil.which("pdffonts"):
        out = subprocess.run(["pdffonts", str(path)], capture_output=True, text=True,
                             check=True, timeout=60).stdout
        assert "Type 3" not in out and "CID TrueType" in out, out
    root = r.trailer["/Root"]
    xmp = root["/Metadata"].get_object()
    assert xmp["/Subtype"] == "/XML"
    packet = xmp.get_data().decode("utf-8")
    info = r.metadata
    assert info["/Title"] == "QC report Synthetic SRKV foam lot P-1: PASS"
    for key, tag in (("/Title", "dc:title"), ("/Producer", "pdf:Producer"),
                     ("/Creator", "xmp:CreatorTool")):
        assert re.search(f"<{tag}>.*{re.escape(info[key])}.*</{tag}>", packet, re.S), (
            f"XMP {tag} differs from the document information {key} = {info[key]!r}")
    assert "<pdfaid:part>2</pdfaid:part>" in packet
    assert "<pdfaid:conformance>B</pdfaid:conformance>" in packet
    intent = root["/OutputIntents"][0].get_object()
    assert intent["/S"] == "/GTS_PDFA1"
    icc = intent["/DestOutputProfile"].get_object()
    assert icc["/N"] == 3 and icc.get_data()[36:40] == b"acsp", "not an ICC profile"
    ids = r.trailer["/ID"]
    assert len(ids) == 2 and len(ids[0]) == 16
    # outline: every section and every specimen, pointing at its page
    titles = {}

    def walk(items, parent=None):
        for it in items:
            if isinstance(it, list):
                walk(it, last)
            else:
                last = it.title
                titles[(parent, it.title)] = r.get_destination_page_number(it)

    walk(r.outline)
    texts = _texts(r)
    for (parent, title), page in titles.items():
        want = f"Specimen {title}" if parent == "Specimens" else title
        if title != "Specimens":
            assert want in texts[page], f"bookmark {title!r} -> page {page + 1}"
    assert ("Specimens", "S1: PASS") in titles and ("Specimens", "S2: PASS") in titles
    for sec in ("Lot QC report", "Lot summary", "Provenance"):
        assert (None, sec) in titles, f"no bookmark {sec!r}: {titles}"


#: Run in a fresh process (``python -c``): a test process usually runs threads (pytest
#: plugins, earlier tests' pools), and the report then refuses to fork - drawing in one
#: process, which would leave the parallel path untested. argv: result pickle, output PDF,
#: mode ("split": 2 workers on a forced split; "boom": the drawing fails in a worker).
_PARALLEL = """
import json, pickle, sys
from labqc.errors import LabqcError
from labqc.report import pdf, write_report
res = pickle.load(open(sys.argv[1], "rb"))
assert pdf._can_fork(), "a fresh process must be able to fork"
pdf.MIN_COST_PER_FORKED_WORKER = 0.01
calls, seen = [], []
if sys.argv[3] == "split":
    pdf._chunks = lambda costs, n: calls.append(n) or [range(0, 2), range(2, len(costs))]
    write_report(res, sys.argv[2], workers=2, progress=lambda i, n, t: seen.append((i, n, t)))
    print(json.dumps({"calls": calls, "seen": seen}))
else:
    def boom(figs, pages, path, done):
        raise RuntimeError("no ink")
    pdf._draw_pages = boom
    try:
        write_report(res, sys.argv[2], workers=2)
    except LabqcError as exc:
        print(json.dumps({"error": str(exc)}))
"""


def _in_fresh_process(result, out, mode, tmp_path):
    import json
    import pickle
    import sys
    from pathlib import Path

    blob = tmp_path / "result.pickle"
    blob.write_bytes(pickle.dumps(result))
    root = str(Path(__file__).resolve().parent.parent)
    run = subprocess.run([sys.executable, "-c", _PARALLEL, str(blob), str(out), mode],
                         capture_output=True, text=True, timeout=300, cwd=root)
    assert run.returncode == 0, run.stderr[-3000:]
    blob.unlink()
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_parallel_pages_equal_serial(lot_result, tmp_path):
    serial = write_report(lot_result, tmp_path / "s.pdf", workers=1)
    par = tmp_path / "p.pdf"
    got = _in_fresh_process(lot_result, par, "split", tmp_path)
    assert got["calls"] == [2], "the pages were not split between 2 processes"
    seen = got["seen"]
    rs, rp = pypdf.PdfReader(str(serial)), pypdf.PdfReader(str(par))
    assert _texts(rs) == _texts(rp)
    n = len(rp.pages)
    assert [i for i, _, _ in seen] == list(range(1, n + 1)) and {m for _, m, _ in seen} == {n}
    sections = [o.title for o in rs.outline if not isinstance(o, list)]
    assert [o.title for o in rp.outline if not isinstance(o, list)] == sections
    # reported as drawn: the first page either process finished is the first of its part
    # (sections 0-1 and 2-; which one finishes first is a race)
    assert seen[0][2] in (sections[0], sections[2]), (seen[0], sections[:3])


def test_failing_worker_is_an_error(lot_result, tmp_path):
    target = tmp_path / "f.pdf"
    got = _in_fresh_process(lot_result, target, "boom", tmp_path)
    assert "failed in a worker process: RuntimeError: no ink" in got.get("error", ""), got
    assert not target.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(LabqcError, match="report workers = 0"):
        write_report(lot_result, target, workers=0)


def test_no_fork_while_threads_run():
    """The reason for the fresh processes above: with another thread running, the report
    draws in this process (forking a process with threads can deadlock)."""
    import threading

    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        assert not report_pdf._can_fork()
    finally:
        stop.set()
        t.join()


def test_chunks_are_contiguous_and_balanced():
    costs = [1.0, 1.0, 5.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    for n in (1, 2, 3, 8, 20):
        ch = report_pdf._chunks(costs, n)
        assert [k for r in ch for k in r] == list(range(len(costs)))
        assert 1 <= len(ch) <= min(n, len(costs))
        assert len(ch) == n if n <= 2 else True
    a, b = report_pdf._chunks(costs, 2)
    assert abs(sum(costs[k] for k in a) - sum(costs[k] for k in b)) <= 5.0


def test_run_qc_shows_report_progress_and_times_it(tmp_path):
    from tests.test_qc_lot import spec_text

    write_synthetic_lot(tmp_path / "lot", {"S1": NOMINAL}, velocities=(0.285,))
    nom = simulate_features("SRKV", NOMINAL, 0.285)
    seen = []
    res = run_qc(tmp_path / "lot", parse_spec(spec_text(nom, specimens=1, impacts=1)),
                 out=tmp_path / "o.pdf", workers=1, register=None,
                 progress=lambda stage, i, n: seen.append((stage, i, n)))
    rep = [(i, n) for stage, i, n in seen if stage == "report"]
    n = len(pypdf.PdfReader(res.outputs["pdf"]).pages)
    assert rep == [(i, n) for i in range(1, n + 1)], seen
    assert res.provenance["timing"]["report_s"] > 0


def test_provenance_page_names_the_dask_cluster(lot_result):
    from dataclasses import replace

    from labqc.report import report_figures

    cluster = {"scheduler": "tcp://10.0.0.5:8786", "scheduler_given": "10.0.0.5:8786",
               "n_workers": 2, "workers": ["tcp://10.0.0.7:40111", "tcp://10.0.0.8:40222"],
               "threads": 4}
    res = replace(lot_result, provenance={**lot_result.provenance, "backend": "dask",
                                          "workers": 2, "cluster": cluster})

    def page_text(r, title):
        fig = next(f for t, f in report_figures(r) if t == title)
        return " ".join(t.get_text() for t in fig.texts)

    prov = page_text(res, "Provenance")
    assert "Dask scheduler" in prov and "tcp://10.0.0.5:8786 (given as 10.0.0.5:8786)" in prov
    assert "2 (4 threads): tcp://10.0.0.7:40111, tcp://10.0.0.8:40222" in prov
    assert "scheduler tcp://10.0.0.5:8786" in page_text(res, "Lot QC report")
    local = page_text(lot_result, "Provenance")
    assert "Dask" not in local and "evaluated on" in local


def test_spawned_workers_while_threads_run(lot_result, tmp_path, monkeypatch):
    """With a thread running (as under a Dask client) the pages are drawn by spawned
    processes - fresh interpreters that set the PDF settings themselves - when the report is
    long enough; the file equals the serial one page for page (text and outline), and its
    fonts are still embedded TrueType subsets (the spawned child must apply RC itself)."""
    import threading

    serial = write_report(lot_result, tmp_path / "s.pdf", workers=1)
    monkeypatch.setattr(report_pdf, "MIN_COST_PER_SPAWNED_WORKER", 0.01)
    methods = []
    real = report_pdf._start_method
    monkeypatch.setattr(report_pdf, "_start_method", lambda: methods.append(real()) or
                        methods[-1])
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        par = write_report(lot_result, tmp_path / "p.pdf", workers=2)
    finally:
        stop.set()
        t.join()
    assert methods == ["spawn"], methods
    rs, rp = pypdf.PdfReader(str(serial)), pypdf.PdfReader(str(par))
    assert _texts(rs) == _texts(rp)
    assert [o.title for o in rp.outline if not isinstance(o, list)] == [
        o.title for o in rs.outline if not isinstance(o, list)]
    fonts = set()
    for page in rp.pages:
        for f in (page["/Resources"].get("/Font") or {}).values():
            f = f.get_object()
            fonts.add(str(f["/Subtype"]))
    assert fonts and "/Type3" not in fonts, fonts
