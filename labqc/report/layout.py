"""Page layout for the PDF report: A4 pages that flow text, tables and figures.

A :class:`Document` keeps a list of matplotlib figures (one per A4 page) and a cursor; text,
tables and axes are placed at the cursor and continue on a new page when the page is full
(tables repeat their header). Sizes are in inches and points so that the report reads at
100 % zoom: body text 9 pt, tables 8 pt, nothing smaller than :data:`MIN_FONT_PT`.

matplotlib is used through its object-oriented API (``matplotlib.figure.Figure``), never
pyplot, so the report leaves no global state behind.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Document", "PAGE_SIZE_IN", "MIN_FONT_PT", "COLORS"]

PAGE_SIZE_IN = (8.27, 11.69)  # A4 portrait
MIN_FONT_PT = 8.0
_MARGIN_X = 0.65
_MARGIN_TOP = 0.55
_MARGIN_BOTTOM = 0.6
COLORS = {"pass": "#1b7f3b", "fail": "#c0261a", "incomplete": "#b26a00", "grey": "#555555",
          "shade": "#eef1f5", "bad_cell": "#fbe3e1", "ok_cell": "#e5f4e9"}
_NUMBER = re.compile(r"^[<>≤≥~]?\s*[+−-]?\d[\d,]*(\.\d+)?(e[+−-]?\d+)?(\s*(±|…)\s*[+−-]?\d[\d.]*)?"
                     r"(\s*%)?$")


def page_text(fig, x: float, y: float, s: str, **kw):
    """``fig.text(x, y, s, **kw)`` (figure coordinates), as a
    :class:`labqc.report.pdftext.PageText`: drawn into a PDF without matplotlib's per-string
    text layout where it can be."""
    from labqc.report.pdftext import PageText

    t = PageText(x=x, y=y, text=s, transform=fig.transSubfigure, **kw)
    t.set_figure(fig)  # as Figure.text does (the pages are never interactive: no callback)
    fig.texts.append(t)
    t._remove_method = fig.texts.remove
    return t


def _no_ligatures(fig) -> None:
    """The plots' texts (drawn by matplotlib) without ligatures, like the page text
    (:mod:`labqc.report.pdftext`, which has none): a ligature glyph ("fi") stands for two
    characters, and matplotlib's PDF backend puts such glyphs into a second subset of the
    font - one more font to subset and embed per drawing process, for one glyph."""
    from matplotlib.text import Text

    from labqc.report.pdftext import PageText

    for t in fig.findobj(lambda a: isinstance(a, Text) and not isinstance(a, PageText)):
        if hasattr(t, "set_fontfeatures") and t.get_fontfeatures() is None:
            t.set_fontfeatures(["-liga"])


def _numeric(cell: str) -> bool:
    """A table cell that is a number (right-aligned)."""
    return bool(_NUMBER.match(str(cell).strip()))


_ADVANCE: dict[tuple[str, str, str], float] = {}


def text_width(s: str, size: float, family: str | None = None, weight: str = "normal") -> float:
    """Width [in] of ``s`` at ``size`` pt: the sum of the glyphs' advances (no hinting, no
    kerning; DejaVu kerning only narrows) - what wrapping, clipping and column widths use."""
    fam = family or "sans-serif"
    total = 0.0
    for ch in str(s):
        key = (ch, fam, weight)
        w = _ADVANCE.get(key)
        if w is None:
            from matplotlib.font_manager import FontProperties
            from matplotlib.textpath import TextToPath

            prop = FontProperties(family=fam, weight=weight, size=100.0)
            w = TextToPath().get_text_width_height_descent(ch, prop, ismath=False)[0] / 100.0
            _ADVANCE[key] = w
        total += w
    return total * size / 72.0


@dataclass
class _Cursor:
    y: float  # inches from the top of the page


class Document:
    """A flowing A4 document of matplotlib figures.

    Parameters
    ----------
    header : str
        Small grey line at the top of every page (product, lot).
    footer : str
        Left part of the footer; the page number is added by :meth:`finish`.
    """

    def __init__(self, header: str, footer: str):
        self.header, self.footer = header, footer
        self.pages: list = []
        self.titles: list[str] = []
        self.cur = _Cursor(0.0)
        self.section = ""

    # ------------------------------------------------------------------ pages
    @property
    def fig(self):
        return self.pages[-1]

    @property
    def width(self) -> float:
        """Usable width [in]."""
        return PAGE_SIZE_IN[0] - 2 * _MARGIN_X

    def remaining(self) -> float:
        """Space left on the current page [in]."""
        return PAGE_SIZE_IN[1] - _MARGIN_BOTTOM - self.cur.y

    def new_page(self, title: str | None = None) -> None:
        """Start a page; ``title`` (or the current section + "(continued)") heads it."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=PAGE_SIZE_IN)
        self.pages.append(fig)
        self.cur = _Cursor(_MARGIN_TOP)
        self._put(_MARGIN_X, self.cur.y - 0.15, self.header, size=8, color=COLORS["grey"])
        if title is None:
            title = f"{self.section} (continued)" if self.section else ""
        else:
            self.section = title
        self.titles.append(title)
        if title:
            self.cur.y += 0.15
            self._put(_MARGIN_X, self.cur.y, title, size=14, weight="bold", va="top")
            self.cur.y += 0.42

    def ensure(self, height: float) -> None:
        """Start a new page (same section) unless ``height`` inches still fit."""
        if not self.pages or self.remaining() < height:
            self.new_page(None)

    def _fy(self, y_in: float) -> float:
        return 1.0 - y_in / PAGE_SIZE_IN[1]

    def _put(self, x_in: float, y_in: float, s: str, size: float = 9, va: str = "baseline",
             ha: str = "left", **kw):
        return page_text(self.fig, x_in / PAGE_SIZE_IN[0], self._fy(y_in), s, fontsize=size,
                         va=va, ha=ha, **kw)

    # ------------------------------------------------------------------ text
    @staticmethod
    def wrap(s: str, width_in: float, size: float, family: str | None = None,
             weight: str = "normal") -> list[str]:
        """Greedy word wrap of ``s`` into lines at most ``width_in`` wide (measured)."""
        out: list[str] = []
        for para in str(s).split("\n"):
            words = para.split(" ")
            line = ""
            for w in words:
                cand = w if not line else f"{line} {w}"
                if text_width(cand, size, family, weight) <= width_in:
                    line = cand
                    continue
                if line:
                    out.append(line)
                while text_width(w, size, family, weight) > width_in and len(w) > 1:
                    k = len(w)
                    while k > 1 and text_width(w[:k], size, family, weight) > width_in:
                        k -= 1
                    out.append(w[:k])
                    w = w[k:]
                line = w
            out.append(line)
        return out

    @staticmethod
    def clip(s: str, width_in: float, size: float, family: str | None = None,
             weight: str = "normal") -> str:
        """``s``, shortened with "…" to fit ``width_in`` inches (measured)."""
        s = str(s)
        if text_width(s, size, family, weight) <= width_in:
            return s
        k = len(s)
        while k > 1 and text_width(s[:k] + "…", size, family, weight) > width_in:
            k -= 1
        return s[:k] + "…"

    def heading(self, s: str, size: float = 11) -> None:
        """A bold heading, wrapped to the page width (kept with what follows)."""
        lines = self.wrap(s, self.width, size, weight="bold")
        self.ensure(0.6 + size / 72.0 * 1.25 * (len(lines) - 1))
        self.cur.y += 0.12
        for k, line in enumerate(lines):
            if k:
                self.cur.y += size / 72.0 * 1.25
            self._put(_MARGIN_X, self.cur.y + size / 72.0, line, size=size, weight="bold")
        self.cur.y += size / 72.0 * 1.6

    def text(self, s: str, size: float = 9, indent: float = 0.0, color: str = "k",
             weight: str = "normal", family: str | None = None, bullet: str = "") -> None:
        """A wrapped paragraph (continues on the next page when needed)."""
        width = self.width - indent - (0.18 if bullet else 0.0)
        lines = self.wrap(s, width, size, family, weight)
        step = size / 72.0 * 1.35
        for k, line in enumerate(lines):
            self.ensure(step)
            self.cur.y += step
            x = _MARGIN_X + indent
            if bullet and k == 0:
                self._put(x, self.cur.y, bullet, size=size, color=color, weight=weight)
            kw = {"family": family} if family else {}
            self._put(x + (0.18 if bullet else 0.0), self.cur.y, line, size=size, color=color,
                      weight=weight, **kw)
        self.cur.y += step * 0.3

    def space(self, inches: float) -> None:
        self.cur.y += inches

    def key_values(self, items: list[tuple[str, str]], size: float = 9,
                   key_width: float = 1.9) -> None:
        """Two aligned columns: key, wrapped value."""
        step = size / 72.0 * 1.35
        for key, value in items:
            lines = self.wrap(value, self.width - key_width, size)
            key = self.clip(key, key_width - 0.08, size)
            self.ensure(step * len(lines))
            for k, line in enumerate(lines):
                self.cur.y += step
                if k == 0:
                    self._put(_MARGIN_X, self.cur.y, key, size=size, color=COLORS["grey"])
                self._put(_MARGIN_X + key_width, self.cur.y, line, size=size)
        self.cur.y += step * 0.3

    # ------------------------------------------------------------------ tables
    def column_widths(self, header: list[str], rows: list[list[str]], size: float = 8,
                      family: str | None = None, max_width: float | None = None
                      ) -> list[float]:
        """Widths [in] that fit every cell and header line (+ padding), scaled down to
        ``max_width`` (default: the page width) if needed, wide columns first."""
        pad = 0.14
        need = []
        for j, h in enumerate(header):
            w = max((text_width(line, size, family, "bold") for line in str(h).split("\n")),
                    default=0.0)
            for r in rows:
                if j < len(r):
                    w = max(w, text_width(r[j], size, family))
            need.append(w + pad)
        limit = max_width or self.width
        total = sum(need)
        if total > limit:  # shrink the columns wider than the fair share, not the narrow ones
            fair = limit / len(need)
            wide = [w for w in need if w > fair]
            excess = total - limit
            cut = excess / max(sum(w - fair for w in wide), 1e-9)
            need = [w - cut * (w - fair) if w > fair else w for w in need]
        return need

    def table(self, header: list[str], rows: list[list[str]],
              widths: list[float] | None = None, size: float = 8,
              cell_colors: list[list[str | None]] | None = None,
              align: list[str] | None = None, family: str | None = None,
              bold_rows: set[int] | None = None) -> None:
        """A table; rows that do not fit continue on the next page under a repeated header.

        ``widths`` are column widths [in] (default: fitted to the content; scaled to the page
        width if they exceed it); a header cell may have two lines ("u_max\n[mm]");
        ``cell_colors`` optional background per cell; ``align`` per column ("l" or "r",
        default: "r" for columns of numbers); cells are shortened with "…" to their column.
        """
        from matplotlib.patches import Rectangle

        if widths is None:
            widths = self.column_widths(header, rows, size, family)
        total = sum(widths)
        if total > self.width:
            widths = [w * self.width / total for w in widths]
        if align is None:
            align = ["r" if rows and all(_numeric(r[j]) for r in rows if j < len(r) and r[j]
                                         not in ("", "–", "n/a")) and any(
                _numeric(r[j]) for r in rows if j < len(r)) else "l"
                for j in range(len(widths))]
        xs = [_MARGIN_X]
        for w in widths[:-1]:
            xs.append(xs[-1] + w)
        row_h = size / 72.0 * 1.55
        pad = 0.05
        n_head = max(len(str(h).split("\n")) for h in header)

        def put_row(cells, bold=False, colors=None, lines=1, header_row=False):
            h = row_h * (1 + 0.8 * (lines - 1))
            self.cur.y += h
            n = min(len(cells), len(widths))
            cols = [(colors[j] if colors and j < len(colors) else None) for j in range(n)]
            j = 0
            while j < n:  # one rectangle per run of cells of one colour
                k = j
                while k + 1 < n and cols[k + 1] == cols[j]:
                    k += 1
                if cols[j]:
                    self.fig.patches.append(Rectangle(
                        (xs[j] / PAGE_SIZE_IN[0], self._fy(self.cur.y)),
                        sum(widths[j:k + 1]) / PAGE_SIZE_IN[0], h / PAGE_SIZE_IN[1],
                        transform=self.fig.transFigure, facecolor=cols[j], edgecolor="none",
                        zorder=0))
                j = k + 1
            for j, (cell, x, w) in enumerate(zip(cells, xs, widths, strict=False)):
                parts = str(cell).split("\n") if lines > 1 else [str(cell)]
                for m, part in enumerate(parts):
                    y = self.cur.y - row_h * 0.28 - row_h * 0.8 * (len(parts) - 1 - m)
                    fam = None if header_row else family  # headers in the body font
                    txt = self.clip(part, w - 2 * pad, size, fam, "bold" if bold else "normal")
                    kw = {"family": fam} if fam else {}
                    if align[j] == "r":
                        self._put(x + w - pad, y, txt, size=size, ha="right",
                                  weight="bold" if bold else "normal", **kw)
                    else:
                        self._put(x + pad, y, txt, size=size,
                                  weight="bold" if bold else "normal", **kw)

        def rule(y_in, lw=0.8):
            from matplotlib.lines import Line2D

            x0, x1 = _MARGIN_X / PAGE_SIZE_IN[0], (_MARGIN_X + sum(widths)) / PAGE_SIZE_IN[0]
            self.fig.lines.append(Line2D([x0, x1], [self._fy(y_in)] * 2, lw=lw, color="k",
                                         transform=self.fig.transFigure))

        def start():
            self.ensure(row_h * (3 + n_head))
            rule(self.cur.y)
            put_row(header, bold=True, lines=n_head, header_row=True)
            rule(self.cur.y + 0.02, lw=0.6)

        start()
        for k, r in enumerate(rows):
            if self.remaining() < row_h:
                rule(self.cur.y + 0.03)
                self.new_page(None)
                start()
            colors = cell_colors[k] if cell_colors else None
            if colors is None and k % 2 == 1:
                colors = [COLORS["shade"]] * len(r)
            elif colors is not None and k % 2 == 1:
                colors = [c or COLORS["shade"] for c in colors]
            put_row(r, colors=colors, bold=bool(bold_rows and k in bold_rows))
        rule(self.cur.y + 0.03)
        self.cur.y += 0.15

    # ------------------------------------------------------------------ figures
    def axes(self, height: float, n: int = 1, gap: float = 0.35, left: float = 0.75,
             right: float = 0.15, sharex: bool = False, bottom: float = 0.45):
        """``n`` stacked axes filling ``height`` inches (moved to a new page if needed), with
        ``bottom`` inches below for the tick and axis labels (and a little space above for
        the top tick label)."""
        self.ensure(height + bottom + 0.12)
        self.cur.y += 0.12
        out = []
        h = (height - gap * (n - 1)) / n
        W, H = PAGE_SIZE_IN
        for k in range(n):
            top = self.cur.y + k * (h + gap)
            rect = ((_MARGIN_X + left) / W, 1.0 - (top + h) / H,
                    (self.width - left - right) / W, h / H)
            ax = self.fig.add_axes(rect, sharex=out[0] if (sharex and out) else None)
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.3, lw=0.6)
            out.append(ax)
        self.cur.y += height + bottom
        return out

    def axes_grid(self, height: float, ncols: int, gap: float = 0.7, left: float = 0.6,
                  right: float = 0.1):
        """``ncols`` axes side by side (a little space above for the top tick label)."""
        self.ensure(height + 0.22)
        self.cur.y += 0.12
        W, H = PAGE_SIZE_IN
        w = (self.width - left - right - gap * (ncols - 1)) / ncols
        out = []
        for k in range(ncols):
            x = _MARGIN_X + left + k * (w + gap)
            ax = self.fig.add_axes((x / W, 1.0 - (self.cur.y + height) / H, w / W, height / H))
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.3, lw=0.6)
            out.append(ax)
        self.cur.y += height + 0.1
        return out

    def legend(self, handles: list, ncol: int, size: float = 8) -> None:
        """A legend of ``handles`` in a strip at the cursor, ``ncol`` entries per row."""
        rows = -(-len(handles) // ncol)
        h = rows * size / 72.0 * 1.6 + 0.06
        self.ensure(h)
        self.fig.legend(handles=handles, loc="upper left", ncol=ncol, fontsize=size,
                        frameon=False, bbox_to_anchor=(_MARGIN_X / PAGE_SIZE_IN[0],
                                                       self._fy(self.cur.y)),
                        borderaxespad=0.0, borderpad=0.0, handlelength=2.2, columnspacing=1.6)
        self.cur.y += h

    def box(self, height: float, color: str, text: str, size: float = 26) -> None:
        """A coloured box with a big centred word (the verdict)."""
        from matplotlib.patches import FancyBboxPatch

        self.ensure(height)
        W, H = PAGE_SIZE_IN
        y0 = self.cur.y + height
        self.fig.patches.append(FancyBboxPatch(
            (_MARGIN_X / W, self._fy(y0)), self.width / W, height / H,
            boxstyle="round,pad=0.0,rounding_size=0.01", transform=self.fig.transFigure,
            facecolor=color, edgecolor="none"))
        self._put(_MARGIN_X + self.width / 2, self.cur.y + height / 2, text, size=size,
                  ha="center", va="center", color="white", weight="bold")
        self.cur.y = y0 + 0.15

    # ------------------------------------------------------------------ finish
    def finish(self, first: int = 1, total: int | None = None) -> list:
        """Add the footers (``page i of n``; this document's pages numbered from ``first``
        of ``total``, default: this document alone) and return the figures."""
        from labqc.report.ticks import lean_ticks

        n = len(self.pages) if total is None else total
        for k, fig in enumerate(self.pages, first):
            lean_ticks(fig)
            _no_ligatures(fig)
            page_text(fig, _MARGIN_X / PAGE_SIZE_IN[0], 0.35 / PAGE_SIZE_IN[1], self.footer,
                      fontsize=8, color=COLORS["grey"])
            page_text(fig, 1.0 - _MARGIN_X / PAGE_SIZE_IN[0], 0.35 / PAGE_SIZE_IN[1],
                      f"page {k} of {n}", fontsize=8, color=COLORS["grey"], ha="right")
        return self.pages
