"""Assemble the report pages into one PDF (matplotlib's ``PdfPages``), written atomically."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path
from labqc.report import pages as _pages

__all__ = ["report_figures", "write_report", "save_pages_png"]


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


def write_report(result, path: str | Path) -> Path:
    """Write the PDF report of ``result`` to ``path`` (temporary file + rename).

    Raises
    ------
    LabqcError
        ``path`` does not end in ``.pdf``.
    """
    path = Path(path)
    if path.suffix.lower() != ".pdf":
        raise LabqcError(f"the report must be a .pdf file, got {path.name!r}")
    from matplotlib.backends.backend_pdf import PdfPages

    pages = report_figures(result)
    spec = result.spec
    created = _dt.datetime.strptime(result.created_utc, "%Y-%m-%dT%H:%M:%SZ").replace(
        tzinfo=_dt.UTC)
    meta = {"Title": f"QC report {spec.name} lot {result.lot_id}: {result.verdict.upper()}",
            "Author": result.operator or "labqc", "Subject": f"lot {result.lot_id} of {spec.code}",
            "Keywords": f"labqc QC {spec.code} {result.lot_id} {result.verdict}",
            "Creator": f"labqc {result.provenance.get('software', {}).get('labqc', '')}",
            "CreationDate": created}
    with atomic_path(path) as tmp:
        with PdfPages(tmp, metadata=meta) as pdf:
            for _title, fig in pages:
                pdf.savefig(fig)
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
