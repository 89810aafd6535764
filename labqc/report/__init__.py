"""The PDF lot QC report: A4 page layout, the pages, the assembled PDF.

``layout`` (``Document``: flowing A4 pages of text, tables and axes), ``pages``
(``build_document``: cover, rig, lot summary, specimens, master curves, parameters, control
charts, provenance), ``pdf`` (``write_report`` atomically, pages drawn in parallel processes,
``report_figures``, ``save_pages_png``), ``archive`` (outline, XMP metadata, output intent:
the archival finish), ``conditions`` (test standard, conditioning, density in words).
matplotlib is imported only when a report is drawn.
"""

from labqc.report.pdf import report_figures, save_pages_png, write_report

__all__ = ["write_report", "report_figures", "save_pages_png"]
