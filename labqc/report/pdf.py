"""Render the report pages to one archival PDF, in parallel processes when that pays.

The pages are built once (:func:`labqc.report.pages.build_document`); matplotlib then draws
them into PDF page files - in forked worker processes, each drawing a contiguous run of pages,
when there are enough pages and the process is single-threaded (forking a process with
threads can deadlock), else in this process - and :func:`labqc.report.archive.finish_pdf`
merges them with the outline, XMP metadata and an sRGB output intent. Fonts are embedded as
TrueType (``pdf.fonttype = 42``), never Type 3. The file is written atomically.
"""

from __future__ import annotations

import datetime as _dt
import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path
from labqc.report import pages as _pages

__all__ = ["report_figures", "write_report", "save_pages_png", "RC", "MIN_PAGES_PER_WORKER"]

#: matplotlib settings of the PDF: TrueType fonts embedded (subsets), no Type 3 fonts.
RC = {"pdf.fonttype": 42, "pdf.compression": 6, "svg.fonttype": "none"}
#: A worker process is started only for at least this many pages (a process and its own
#: font subsets cost about as much as drawing 4-6 pages).
MIN_PAGES_PER_WORKER = 6


def _agg():
    import matplotlib

    # the report never needs a display; pyplot is not used, the backend only matters for
    # savefig's canvas selection
    if matplotlib.get_backend().lower() not in ("agg", "pdf"):
        try:
            matplotlib.use("Agg")
        except Exception:  # noqa: BLE001 - an interactive session keeps its backend
            pass


def report_figures(result) -> list[tuple[str, object]]:
    """``[(page title, matplotlib Figure), ...]`` of the report of a :class:`LotResult`."""
    _agg()
    doc = _pages.build_document(result)
    figs = doc.finish()
    return list(zip(doc.titles, figs, strict=True))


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


def _cost(fig) -> float:
    """Relative drawing cost of a page: its artists (texts and axes dominate)."""
    return 1.0 + 0.01 * len(fig.texts) + 0.5 * len(fig.axes)


def _draw_pages(figs, pages: range, path: str, done: Callable[[int], None]) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    with PdfPages(path) as pdf:
        for k in pages:
            pdf.savefig(figs[k])
            done(k)


# the pages a forked worker draws (inherited, never pickled)
_FORK_FIGS: list = []


def _worker(pages: range, path: str, conn) -> None:  # pragma: no cover - in a child
    try:
        _draw_pages(_FORK_FIGS, pages, path, lambda k: conn.send(("page", k)))
        conn.send(("done", pages.start))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()
        os._exit(0)


def _can_fork() -> bool:
    import multiprocessing as mp

    return "fork" in mp.get_all_start_methods() and threading.active_count() == 1


def _render(figs, titles, folder: Path, workers: int, progress) -> list[Path]:
    n = len(figs)
    state = {"done": 0}

    def done(k: int) -> None:
        state["done"] += 1
        if progress is not None:
            progress(state["done"], n, titles[k])

    workers = max(1, min(workers, n // MIN_PAGES_PER_WORKER))
    if workers == 1 or not _can_fork():
        part = folder / "pages.pdf"
        _draw_pages(figs, range(n), str(part), done)
        return [part]
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("fork")
    chunks = _chunks([_cost(f) for f in figs], workers)
    parts = [folder / f"pages-{r.start:04d}.pdf" for r in chunks]
    global _FORK_FIGS
    _FORK_FIGS = figs
    procs, pending = [], set()
    try:
        for r, p in zip(chunks, parts, strict=True):
            rd, wr = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(r, str(p), wr), daemon=True)
            proc.start()
            wr.close()  # the child's end: EOF here when the child dies
            procs.append(proc)
            pending.add(rd)
        while pending:
            for rd in wait(list(pending)):
                try:
                    kind, value = rd.recv()
                except EOFError:
                    raise LabqcError("a process drawing report pages died before it "
                                     "finished") from None
                if kind == "page":
                    done(value)
                elif kind == "done":
                    pending.discard(rd)
                    rd.close()
                else:
                    raise LabqcError(f"drawing the report pages failed in a worker "
                                     f"process: {value}")
    finally:
        _FORK_FIGS = []
        for proc in procs:
            proc.join(timeout=30)
            if proc.is_alive():  # pragma: no cover - only after a failure above
                proc.kill()
                proc.join()
    return parts


def write_report(result, path: str | Path, *, workers: int | None = None,
                 progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Write the PDF report of ``result`` to ``path`` (temporary file + rename).

    Parameters
    ----------
    result : labqc.qc.LotResult
    path : path
        The ``.pdf`` file.
    workers : int, optional
        Processes drawing pages (default: the machine's CPUs, at most 4). One process is
        used for fewer than :data:`MIN_PAGES_PER_WORKER` pages per worker, or when this
        process runs other threads (e.g. a Dask client).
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

    with matplotlib.rc_context(RC):
        pages = report_figures(result)
        titles = [t for t, _ in pages]
        meta, created = _metadata(result)
        with atomic_path(path) as tmp, tempfile.TemporaryDirectory(
                prefix=".report-", dir=path.parent) as d:
            parts = _render([f for _, f in pages], titles, Path(d), workers, progress)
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
