"""The report's page text, drawn into the PDF without matplotlib's per-string text layout.

A report page is mostly text (a 265-cell table page, 60 % of a specimen page's drawing), and
matplotlib's PDF backend shapes every string twice (once to measure it for the alignment,
once to draw it: HarfBuzz, glyph loading, a PDF operator per glyph run), about 0.6 ms per
string. The document's text (:meth:`labqc.report.layout.Document._put`) is single-line,
unrotated, plain (no mathtext), in one font of the DejaVu family, anchored at its baseline
and aligned left, right or centred: for that, the glyphs and their advances are looked up
once per character and font, and each string is one ``BT /F size Tf x y Td <glyphs> Tj ET``
in the page's content stream, using the font matplotlib embeds (the same resource, its
glyph tracker, so the subset and the ToUnicode map include these characters).

Differences from matplotlib's own drawing, by design: no kerning and no ligatures (the
layout code measures without them, :func:`labqc.report.layout.text_width`, so a
right-aligned number ends exactly where the column's edge is; text extraction gets "fi",
not a ligature glyph). Anything else - another renderer (PNG via Agg, SVG), mathtext, several
lines, rotation, a clip, a link, a glyph the primary font lacks, another matplotlib whose PDF
backend internals differ - is drawn by matplotlib itself (:meth:`PageText.draw` falls back),
so the result is always right and only the speed depends on this module.
"""

from __future__ import annotations

import math

from matplotlib import artist as _artist
from matplotlib.text import Text

__all__ = ["PageText", "fast_path_available"]

#: Advances [pt per pt of font size] and glyph indices by (font file, face, character).
_GLYPHS: dict[tuple, tuple[int, float]] = {}
#: The FT2Font of each font description (family, style, variant, weight, stretch, file).
_FONTS: dict[tuple, object] = {}


def _pdf_backend():
    """The PDF backend's pieces this module writes through, or None when the installed
    matplotlib's differ from those it was written for (matplotlib 3.11: glyph tracker
    ``track_glyph(font, chars, glyph) -> (subset, code)``, ``fontName(FontPath, subset)``)."""
    import inspect

    try:
        from matplotlib.backends import _backend_pdf_ps as pp
        from matplotlib.backends import backend_pdf as bp
        from matplotlib.font_manager import FontPath
        from matplotlib.ft2font import LoadFlags

        track = list(inspect.signature(pp.CharacterTracker.track_glyph).parameters)
        name = list(inspect.signature(bp.PdfFile.fontName).parameters)
    except (ImportError, AttributeError, TypeError, ValueError):
        return None
    if track != ["self", "font", "chars", "glyph"] or name != ["self", "fontprop", "subset"]:
        return None
    need = ("_get_font_ttf", "check_gc", "_encode_glyphs", "new_gc", "open_group")
    if not all(hasattr(bp.RendererPdf, n) for n in need) or not hasattr(bp, "pdfRepr"):
        return None
    return bp, FontPath, LoadFlags


_BACKEND = None


def fast_path_available() -> bool:
    """True when the installed matplotlib's PDF backend is one this module can write into."""
    global _BACKEND
    if _BACKEND is None:
        _BACKEND = _pdf_backend() or False
    return bool(_BACKEND)


def _glyph(font, ch: str, size: float, load_flags) -> tuple[int, float] | None:
    """Glyph index and advance [pt per pt of size] of ``ch`` in ``font`` (set to ``size`` pt
    at 72 dpi); None when the font has no glyph for it."""
    gid = font.get_char_index(ord(ch))
    if gid == 0:
        return None  # not in this font: matplotlib's fallback fonts handle it
    glyph = font.load_glyph(gid, flags=load_flags.NO_HINTING)
    # 16.16 fixed point, pixels at the size set at 72 dpi: pt
    return gid, glyph.linearHoriAdvance / 65536.0 / size


class PageText(Text):
    """A :class:`matplotlib.text.Text` of the report's page layout; drawn into a PDF
    without matplotlib's text layout when it can be (see the module's docstring), by
    matplotlib's own :meth:`Text.draw` otherwise."""

    @_artist.allow_rasterization
    def draw(self, renderer):
        if _draw(self, renderer):
            self.stale = False
            return
        # matplotlib's drawing; into a PDF without ligatures, as the layer's (a ligature
        # glyph would put a second subset of the font into it, see layout._no_ligatures)
        unset = (self.get_fontfeatures() is None and hasattr(self, "set_fontfeatures")
                 and _pdf_renderer(renderer) is not None)
        if unset:
            self.set_fontfeatures(["-liga"])
        try:
            super().draw(renderer)
        finally:
            if unset:
                self.set_fontfeatures(None)


def _pdf_renderer(renderer):
    """The PDF renderer drawing now, or None (another backend, or no layer for this
    matplotlib). PdfPages draws through a MixedModeRenderer; its _renderer is the PDF
    renderer unless a rasterised artist is being drawn (then it is Agg's)."""
    if not fast_path_available():
        return None
    renderer = getattr(renderer, "_renderer", renderer)
    return renderer if type(renderer) is _BACKEND[0].RendererPdf else None


def _draw(t: PageText, renderer) -> bool:
    """Draw ``t`` into a PDF renderer directly; False (nothing drawn) when it cannot."""
    renderer = _pdf_renderer(renderer)
    if renderer is None:
        return False
    bp, FontPath, LoadFlags = _BACKEND
    if not t.get_visible():
        return True
    s = t.get_text()
    if s == "":
        return True
    if ("\n" in s or "$" in s or t.get_rotation() != 0 or t.get_usetex() or t._bbox_patch
            or t.get_path_effects() or t.get_wrap() or t._url or t.get_clip_on()
            and (t.get_clip_box() is not None or t.get_clip_path() is not None)
            or t.get_va() != "baseline" or t.get_fontfeatures() is not None
            or t.get_language() is not None):
        return False
    import matplotlib as mpl

    if mpl.rcParams["pdf.fonttype"] != 42 or mpl.rcParams["pdf.use14corefonts"]:
        return False
    prop = t.get_fontproperties()
    size = prop.get_size_in_points()
    fkey = (tuple(prop.get_family()), prop.get_style(), prop.get_variant(),
            prop.get_weight(), prop.get_stretch(), prop.get_file())
    font = _FONTS.get(fkey)
    if font is None:
        font = _FONTS[fkey] = renderer._get_font_ttf(prop)
    keys = [(font.fname, font.face_index, ch) for ch in s]  # of _GLYPHS and the tracker's
    glyphs = []
    width = 0.0
    for key in keys:
        g = _GLYPHS.get(key)
        if g is None:
            renderer._get_font_ttf(prop)  # sets the size the advance is measured at
            g = _glyph(font, key[2], size, LoadFlags)
            if g is None:
                return False
            _GLYPHS[key] = g
        glyphs.append(g)
        width += g[1]
    width *= size
    x, y = t.get_transform().transform((float(t.convert_xunits(t._x)),
                                        float(t.convert_yunits(t._y))))
    if not (math.isfinite(x) and math.isfinite(y)):
        return True  # matplotlib draws nothing there either
    ha = t.get_ha()
    if ha == "right":
        x -= width
    elif ha == "center":
        x -= width / 2.0
    pdf = renderer.file
    tracker = pdf._character_tracker
    # the tracker's answer per character, remembered for this file (it is the same each time)
    known = pdf.__dict__.setdefault("_labqc_codes", {})
    codes = []
    for key, (gid, _adv) in zip(keys, glyphs, strict=True):
        sc = known.get(key)
        if sc is None:
            sc = known[key] = tracker.track_glyph(font, key[2], gid)
        if sc[0] != 0:
            return False  # beyond the first subset (not for the report's characters)
        codes.append(sc[1])
    renderer.open_group("text", t.get_gid())
    gc = renderer.new_gc()
    from matplotlib import colors as mcolors

    gc.set_foreground(mcolors.to_rgba(t.get_color()), isRGBA=True)
    gc.set_alpha(t.get_alpha())
    gc.set_antialiased(t._antialiased)
    renderer.check_gc(gc, gc._rgb)
    name = pdf.fontName(FontPath(font.fname, font.face_index), 0)
    rep = bp.pdfRepr
    pdf.write(b"BT " + rep(name) + b" " + rep(size) + b" Tf " + rep(x) + b" " + rep(y)
              + b" Td <" + renderer._encode_glyphs(codes, 42).hex().encode() + b"> Tj ET\n")
    gc.restore()
    renderer.close_group("text")
    return True
