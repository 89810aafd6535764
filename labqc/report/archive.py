"""Archival finish of the report PDF: pages merged, outline, document info and XMP metadata,
an sRGB output intent (the parts of PDF/A-2b a PDF writer can give; see ``docs/report.md``).

matplotlib writes the pages (``pdf.fonttype = 42``: embedded TrueType subsets, no Type 3
fonts); :func:`finish_pdf` merges the page files with ``pypdf`` (pure Python) and adds what
matplotlib cannot write: bookmarks, the XMP packet, the output intent and the file ID.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
from pathlib import Path
from xml.sax.saxutils import escape

__all__ = ["finish_pdf", "xmp_packet", "outline_entries", "prepare"]


def outline_entries(titles: list[str]) -> list[tuple[int, str, str | None]]:
    """``[(page index, bookmark title, parent title or None), ...]`` from the page titles.

    A page whose title is empty or ends with "(continued)" gets no bookmark; specimen pages
    ("Specimen S1: PASS") are grouped under one "Specimens" entry, as are control charts.
    """
    out: list[tuple[int, str, str | None]] = []
    for k, t in enumerate(titles):
        if not t or t.endswith("(continued)"):
            continue
        if t.startswith("Specimen "):
            if not any(p is None and title == "Specimens" for _, title, p in out):
                out.append((k, "Specimens", None))
            out.append((k, t[len("Specimen "):], "Specimens"))
        else:
            out.append((k, t, None))
    return out


def _iso(d: _dt.datetime) -> str:
    return d.astimezone(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _pdf_date(d: _dt.datetime) -> str:
    return d.astimezone(_dt.UTC).strftime("D:%Y%m%d%H%M%SZ")


def xmp_packet(meta: dict, created: _dt.datetime, producer: str, pdfa: bool = True) -> bytes:
    """The XMP packet (Dublin Core, XMP basic, PDF schema and, if ``pdfa``, the PDF/A-2b
    identification) with the same values as the document information dictionary."""
    e = {k: escape(str(v)) for k, v in meta.items() if v is not None}
    pdfaid = ('  <rdf:Description rdf:about="" xmlns:pdfaid="http://www.aiim.org/pdfa/ns/id/">\n'
              "   <pdfaid:part>2</pdfaid:part>\n   <pdfaid:conformance>B</pdfaid:conformance>\n"
              "  </rdf:Description>\n") if pdfa else ""
    xml = f"""<?xpacket begin="\ufeff" id="W5M0MpCehiHzreSzNTczkc9d"?>
<x:xmpmeta xmlns:x="adobe:ns:meta/">
 <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
  <rdf:Description rdf:about="" xmlns:dc="http://purl.org/dc/elements/1.1/">
   <dc:format>application/pdf</dc:format>
   <dc:title><rdf:Alt><rdf:li xml:lang="x-default">{e.get('Title', '')}</rdf:li></rdf:Alt>
   </dc:title>
   <dc:creator><rdf:Seq><rdf:li>{e.get('Author', '')}</rdf:li></rdf:Seq></dc:creator>
   <dc:description><rdf:Alt><rdf:li xml:lang="x-default">{e.get('Subject', '')}</rdf:li>
   </rdf:Alt></dc:description>
  </rdf:Description>
  <rdf:Description rdf:about="" xmlns:xmp="http://ns.adobe.com/xap/1.0/">
   <xmp:CreateDate>{_iso(created)}</xmp:CreateDate>
   <xmp:ModifyDate>{_iso(created)}</xmp:ModifyDate>
   <xmp:MetadataDate>{_iso(created)}</xmp:MetadataDate>
   <xmp:CreatorTool>{e.get('Creator', '')}</xmp:CreatorTool>
  </rdf:Description>
  <rdf:Description rdf:about="" xmlns:pdf="http://ns.adobe.com/pdf/1.3/">
   <pdf:Producer>{escape(producer)}</pdf:Producer>
   <pdf:Keywords>{e.get('Keywords', '')}</pdf:Keywords>
  </rdf:Description>
{pdfaid} </rdf:RDF>
</x:xmpmeta>
<?xpacket end="w"?>"""
    return xml.encode("utf-8")


def prepare() -> None:
    """Import pypdf and make the ICC profile now (e.g. while other processes draw the pages),
    so that :func:`finish_pdf` only merges."""
    import pypdf  # noqa: F401

    _srgb_icc()


@functools.lru_cache(maxsize=1)
def _srgb_icc() -> bytes | None:
    """An sRGB ICC profile (littlecms through Pillow, which matplotlib requires)."""
    try:
        from PIL import ImageCms

        return ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    except Exception:  # noqa: BLE001 - Pillow built without littlecms: no output intent
        return None


def finish_pdf(parts: list[Path], out: Path, titles: list[str], meta: dict,
               created: _dt.datetime) -> bool:
    """Merge the page files ``parts`` (in order) into ``out`` with outline and metadata.

    Parameters
    ----------
    parts : list of Path
        PDF files of consecutive pages (together ``len(titles)`` pages).
    titles : list of str
        Page titles (:func:`outline_entries`).
    meta : dict
        Document information: ``Title``, ``Author``, ``Subject``, ``Keywords``, ``Creator``.
    created : datetime
        Creation time (aware).

    Returns
    -------
    bool
        Whether the file claims PDF/A-2b (an sRGB output intent could be embedded).
    """
    from pypdf import PdfReader, PdfWriter
    from pypdf import __version__ as pypdf_version
    from pypdf.generic import (
        ArrayObject,
        ByteStringObject,
        DictionaryObject,
        NameObject,
        NumberObject,
        StreamObject,
        TextStringObject,
    )

    w = PdfWriter()
    for p in parts:
        w.append(PdfReader(str(p)), import_outline=False)
    parents = {}
    for k, title, parent in outline_entries(titles):
        item = w.add_outline_item(title=title, page_number=k,
                                  parent=parents.get(parent) if parent else None,
                                  is_open=parent is None and title != "Specimens")
        if parent is None:
            parents[title] = item
    w.page_mode = "/UseOutlines"
    producer = f"matplotlib + pypdf {pypdf_version} (labqc report)"
    info = {f"/{k}": v for k, v in meta.items() if v is not None}
    info.update({"/Producer": producer, "/CreationDate": _pdf_date(created),
                 "/ModDate": _pdf_date(created)})
    w.add_metadata(info)
    icc = _srgb_icc()
    root = w.root_object
    if icc is not None:
        prof = StreamObject()
        prof.set_data(icc)
        prof[NameObject("/N")] = NumberObject(3)
        intent = DictionaryObject({
            NameObject("/Type"): NameObject("/OutputIntent"),
            NameObject("/S"): NameObject("/GTS_PDFA1"),
            NameObject("/OutputConditionIdentifier"): TextStringObject("sRGB"),
            NameObject("/Info"): TextStringObject("sRGB IEC61966-2.1"),
            NameObject("/DestOutputProfile"): w._add_object(prof)})
        root[NameObject("/OutputIntents")] = ArrayObject([w._add_object(intent)])
    xmp = StreamObject()
    xmp.set_data(xmp_packet(meta, created, producer, pdfa=icc is not None))
    xmp[NameObject("/Type")] = NameObject("/Metadata")
    xmp[NameObject("/Subtype")] = NameObject("/XML")
    root[NameObject("/Metadata")] = w._add_object(xmp)
    ident = hashlib.md5(repr((sorted(meta.items()), _iso(created), len(titles))).encode(),
                        usedforsecurity=False).digest()
    ids = ArrayObject([ByteStringObject(ident), ByteStringObject(ident)])
    w._file_identifiers = ids  # the trailer's /ID (pypdf >= 5; pypdf 4 calls it _ID)
    w._ID = ids
    with open(out, "wb") as fh:
        w.write(fh)
    return icc is not None
