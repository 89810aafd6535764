"""Render the report pages to one archival PDF, in parallel processes when that pays.

The pages are built once (:func:`labqc.report.pages.build_document`); matplotlib then draws
them into PDF page files - in worker processes, each drawing a contiguous run of pages, when
there are enough pages: forked when the process is single-threaded, spawned when it runs
threads (forking a process with threads can deadlock; a spawned process costs ~1 s, so only
for a long report), else in this process - and :func:`labqc.report.archive.finish_pdf`
merges them with the outline, XMP metadata and an sRGB output intent. Fonts are embedded as
TrueType (``pdf.fonttype = 42``), never Type 3. The file is written atomically.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import gc
import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path
from labqc.report import pages as _pages

__all__ = ["report_figures", "write_report", "save_pages_png", "RC",
           "MIN_COST_PER_FORKED_WORKER", "MIN_COST_PER_SPAWNED_WORKER"]

#: matplotlib settings of the PDF: TrueType fonts embedded (subsets), no Type 3 fonts.
#: ``ps.fonttype`` too: matplotlib's PDF backend sizes its glyph subsets by it (256 glyphs
#: for Type 3), so with 42 each font is embedded once, not once for the characters below
#: U+0100 and again for the others (fewer fonts to subset; every character in the first).
RC = {"pdf.fonttype": 42, "ps.fonttype": 42, "pdf.compression": 6, "svg.fonttype": "none"}
#: A worker process is started only for at least this much work, in the units of
#: :func:`labqc.report.pages.sections`' costs (seconds of CPU): a process with its own font
#: subsets costs about 0.1 s.
MIN_COST_PER_FORKED_WORKER = 0.3
#: When this process runs threads (e.g. a Dask client), forking is unsafe and the drawing
#: processes are spawned instead: a fresh interpreter that imports matplotlib and labqc and
#: receives the lot result (about 1 s before it draws), which pays only for a long report:
#: at least this much work per spawned process (same units; the 300-trace report is ~19).
MIN_COST_PER_SPAWNED_WORKER = 4.0


def report_figures(result) -> list[tuple[str, object]]:
    """``[(page title, matplotlib Figure), ...]`` of the report of a :class:`LotResult`."""
    doc = _pages.build_document(result)
    figs = doc.finish()
    return list(zip(doc.titles, figs, strict=True))


@contextlib.contextmanager
def _lean_font_subsets():
    """Font subsets without the OpenType layout tables (GSUB, GPOS, GDEF, kern, MATH):
    matplotlib places every glyph itself, a PDF viewer never reads them, and subsetting
    them is most of the cost of embedding a TrueType font (DejaVu's are large)."""
    try:
        from fontTools.subset import Options
    except ImportError:  # pragma: no cover - matplotlib requires fontTools
        yield
        return
    saved = Options._drop_tables_default
    Options._drop_tables_default = [*saved, "GSUB", "GPOS", "GDEF", "kern", "MATH"]
    try:
        yield
    finally:
        Options._drop_tables_default = saved


def _metadata(result) -> tuple[dict, _dt.datetime]:
    spec = result.spec
    created = _dt.datetime.strptime(result.created_utc, "%Y-%m-%dT%H:%M:%SZ").replace(
        tzinfo=_dt.UTC)
    meta = {"Title": f"QC report {spec.name} lot {result.lot_id}: {result.verdict.upper()}",
            "Author": result.operator or "labqc", "Subject": f"lot {result.lot_id} of {spec.code}",
            "Keywords": f"labqc QC {spec.code} {result.lot_id} {result.verdict}",
            "Creator": f"labqc {result.provenance.get('software', {}).get('labqc', '')}"}
    return meta, created


def _chunks(costs: list[float], n: int) -> list[range]:
    """``n`` contiguous page ranges of about equal total cost."""
    total = sum(costs)
    out, start, acc = [], 0, 0.0
    for k, c in enumerate(costs):
        acc += c
        if len(out) < n - 1 and acc >= total * (len(out) + 1) / n and k + 1 < len(costs):
            out.append(range(start, k + 1))
            start = k + 1
    out.append(range(start, len(costs)))
    return [r for r in out if len(r)]


def _draw_pages(figs, pages: range, path: str, done: Callable[[int], None]) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    gc.freeze()  # the built pages (see _gc_aside)
    with PdfPages(path) as pdf:
        for k in pages:
            pdf.savefig(figs[k])
            done(k)


@contextlib.contextmanager
def _gc_aside():
    """Built pages are 10^5 long-lived objects that Python's garbage collector would traverse
    again and again while more are built and drawn (about a tenth of the report's time): what
    exists is set aside (``gc.freeze``) on entry, after each section built and before
    drawing, and handed back to the collector on exit; what the drawing leaves is still
    collected."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _build(result, secs, which) -> object:
    """A document of the sections ``secs[k]`` for ``k`` in ``which``, each set aside from the
    garbage collector as it is built (see :func:`_gc_aside`)."""
    doc = _pages.new_document(result)
    for k in which:
        secs[k][2](doc)
        gc.freeze()
    return doc


def _worker(result, secs: range, path: str, conn) -> None:  # pragma: no cover - in a child
    """Build the sections ``secs`` into a document of their own, learn the first page number
    and the total from the parent, add the footers, draw the pages into ``path``."""
    try:
        import matplotlib

        # a forked child has these from the parent already; a spawned one needs them set
        with matplotlib.rc_context(RC), _lean_font_subsets():
            doc = _build(result, _pages.sections(result), secs)
            conn.send(("count", len(doc.pages), list(doc.titles)))
            _kind, first, total = conn.recv()
            figs = doc.finish(first, total)
            if figs:
                _draw_pages(figs, range(len(figs)), path,
                            lambda k: conn.send(("page", doc.titles[k])))
            conn.send(("done", bool(figs)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001 - the parent is gone
            pass
    finally:
        conn.close()
        os._exit(0)


def _preload() -> None:
    """Import here, once, what every drawing process would otherwise import for itself after
    the fork (matplotlib's figure and PDF backend, the glyph measuring, fontTools' subsetter:
    about 0.4 s each in a fresh ``labqc qc``)."""
    import matplotlib.backends.backend_pdf  # noqa: F401
    import matplotlib.figure  # noqa: F401
    from fontTools import subset  # noqa: F401

    from labqc.report.layout import text_width

    text_width("0", 9)  # loads the font once


def _can_fork() -> bool:
    import multiprocessing as mp

    return "fork" in mp.get_all_start_methods() and threading.active_count() == 1


def _start_method() -> str | None:
    """How drawing processes start: ``"fork"`` in a single-threaded process, ``"spawn"``
    when threads run (forking then can deadlock), None when neither is available."""
    import multiprocessing as mp

    if _can_fork():
        return "fork"
    return "spawn" if "spawn" in mp.get_all_start_methods() else None


def _render(result, folder: Path, workers: int, progress) -> tuple[list[Path], list[str]]:
    """Draw the report into page files in ``folder``: ``(files in order, page titles)``."""
    import multiprocessing as mp

    secs = _pages.sections(result)
    costs = [c for _, c, _ in secs]
    method = _start_method()
    per = MIN_COST_PER_FORKED_WORKER if method == "fork" else MIN_COST_PER_SPAWNED_WORKER
    workers = max(1, min(workers, int(sum(costs) // per), len(secs)))
    if workers == 1 or method is None:
        doc = _build(result, secs, range(len(secs)))
        figs = doc.finish()
        part = folder / "pages.pdf"
        n = len(figs)
        _draw_pages(figs, range(n), str(part), lambda k: progress and progress(
            k + 1, n, doc.titles[k]))
        return [part], list(doc.titles)
    from multiprocessing.connection import wait

    if method == "fork":
        _preload()
    ctx = mp.get_context(method)
    chunks = _chunks(costs, workers)
    parts = [folder / f"pages-{r.start:04d}.pdf" for r in chunks]
    procs, conns = [], []
    try:
        for r, p in zip(chunks, parts, strict=True):
            mine, theirs = ctx.Pipe(duplex=True)
            proc = ctx.Process(target=_worker, args=(result, r, str(p), theirs), daemon=True)
            proc.start()
            theirs.close()  # EOF here when the child dies
            procs.append(proc)
            conns.append(mine)

        def receive(conn):
            try:
                msg = conn.recv()
            except EOFError:
                raise LabqcError("a process drawing report pages died before it "
                                 "finished") from None
            if msg[0] == "error":
                raise LabqcError(f"drawing the report pages failed in a worker process: "
                                 f"{msg[1]}")
            return msg

        counts = [receive(c) for c in conns]  # phase 1: every worker's pages and titles
        total = sum(m[1] for m in counts)
        titles = [t for m in counts for t in m[2]]
        first = 1
        for c, m in zip(conns, counts, strict=True):
            c.send(("start", first, total))
            first += m[1]
        from labqc.report.archive import prepare

        # pypdf and the ICC profile for the merge are loaded once the first worker is done:
        # its core is idle then (while all of them draw, this would take CPU from them)
        pending, done, drawn, prepared = set(conns), 0, {}, False
        while pending:  # phase 2: the pages as they are drawn
            for c in wait(list(pending)):
                msg = receive(c)
                if msg[0] == "page":
                    done += 1
                    if progress is not None:
                        progress(done, total, msg[1])
                else:
                    drawn[c] = msg[1]
                    pending.discard(c)
                    if not prepared:
                        prepare()
                        prepared = True
    finally:
        for c in conns:
            c.close()
        for proc in procs:
            proc.join(timeout=30)
            if proc.is_alive():  # pragma: no cover - only after a failure above
                proc.kill()
                proc.join()
    return [p for p, c in zip(parts, conns, strict=True) if drawn.get(c)], titles


def write_report(result, path: str | Path, *, workers: int | None = None,
                 progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Write the PDF report of ``result`` to ``path`` (temporary file + rename).

    Parameters
    ----------
    result : labqc.qc.LotResult
    path : path
        The ``.pdf`` file.
    workers : int, optional
        Processes drawing pages (default: the machine's CPUs, at most 4). Fewer are used
        when each would get less than :data:`MIN_COST_PER_FORKED_WORKER` seconds of
        drawing. When this process runs other threads (e.g. a Dask client) the processes are
        spawned, not forked, and only for at least :data:`MIN_COST_PER_SPAWNED_WORKER` each
        (a long report); a shorter one is drawn in this process.
    progress : callable, optional
        ``progress(i, n, title)`` after each page drawn (``i`` of ``n``).

    The time taken [s] is stored in ``result.provenance["timing"]["report_s"]``.

    Raises
    ------
    LabqcError
        ``path`` does not end in ``.pdf``; ``workers`` < 1; a worker process failed.
    """
    path = Path(path)
    if path.suffix.lower() != ".pdf":
        raise LabqcError(f"the report must be a .pdf file, got {path.name!r}")
    if workers is None:
        workers = min(os.cpu_count() or 1, 4)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise LabqcError(f"report workers = {workers!r}; allowed: an integer >= 1")
    t0 = time.perf_counter()
    import matplotlib

    from labqc.report.archive import finish_pdf

    # no backend is selected: the pages are Figure objects (no pyplot) drawn by explicit
    # canvases (PdfPages, savefig(format="png")); resolving one would import pyplot (0.4 s)
    with matplotlib.rc_context(RC), _lean_font_subsets():
        meta, created = _metadata(result)
        with atomic_path(path) as tmp, tempfile.TemporaryDirectory(
                prefix=".report-", dir=path.parent) as d:
            with _gc_aside():
                parts, titles = _render(result, Path(d), workers, progress)
            finish_pdf(parts, Path(tmp), titles, meta, created)
    result.provenance.setdefault("timing", {})["report_s"] = time.perf_counter() - t0
    return path


def save_pages_png(result, folder: str | Path, dpi: int = 100) -> list[Path]:
    """Render every page to ``folder/page-NN.png`` at ``dpi`` (100 = 100 % zoom on screen)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for k, (_title, fig) in enumerate(report_figures(result), 1):
        p = folder / f"page-{k:02d}.png"
        with atomic_path(p) as tmp:  # the temporary name ends in .tmp: say the format
            fig.savefig(tmp, dpi=dpi, format="png")
        out.append(p)
    return out
