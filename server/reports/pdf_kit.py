"""The building blocks of the PDF reports: styles, number formats, tables, the verdict box,
figures and the page footer (reportlab platypus, built-in fonts only).

The built-in PDF fonts (Helvetica, Courier) cover Latin-1 only: text uses "µ", "±", "°" and
"²" (all Latin-1) and spells out Greek letters otherwise ("omega"); nothing is downloaded or
embedded.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from reportlab.lib import colors  # type: ignore[import-untyped]
from reportlab.lib.pagesizes import A4  # type: ignore[import-untyped]
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet  # type: ignore[import-untyped]
from reportlab.lib.units import mm  # type: ignore[import-untyped]
from reportlab.pdfgen.canvas import Canvas  # type: ignore[import-untyped]
from reportlab.platypus import (  # type: ignore[import-untyped]
    Image,
    Paragraph,
    Preformatted,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

PAGE_SIZE = A4
MARGIN = 16 * mm
TEXT_WIDTH = PAGE_SIZE[0] - 2 * MARGIN
NA = "n/a"
MONO_LINE_CHARS = 118  # Courier 6.8 pt: 0.6 x 6.8 pt a character, 178 mm of text

PASS_COLOR = colors.HexColor("#1b7f3b")
FAIL_COLOR = colors.HexColor("#b3261e")
WARN_COLOR = colors.HexColor("#b06000")
NEUTRAL_COLOR = colors.HexColor("#5f6368")
HEADER_FILL = colors.HexColor("#e8eaed")

_base = getSampleStyleSheet()
STYLES: dict[str, ParagraphStyle] = {
    "title": ParagraphStyle("title", parent=_base["Title"], fontSize=18, leading=22),
    "h1": ParagraphStyle("h1", parent=_base["Heading1"], fontSize=13, leading=16, spaceBefore=8),
    "h2": ParagraphStyle("h2", parent=_base["Heading2"], fontSize=10.5, leading=13, spaceBefore=6),
    "body": ParagraphStyle("body", parent=_base["BodyText"], fontSize=9, leading=11.5),
    "small": ParagraphStyle("small", parent=_base["BodyText"], fontSize=7.5, leading=9.5),
    "cell": ParagraphStyle("cell", parent=_base["BodyText"], fontSize=8, leading=10),
    "cell_bold": ParagraphStyle(
        "cell_bold", parent=_base["BodyText"], fontSize=8, leading=10, fontName="Helvetica-Bold"
    ),
    "mono": ParagraphStyle("mono", fontName="Courier", fontSize=6.8, leading=8),
    "verdict": ParagraphStyle(
        "verdict",
        parent=_base["Title"],
        fontSize=30,
        leading=36,
        textColor=colors.white,
        fontName="Helvetica-Bold",
    ),
}


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def fixed(value: Any, decimals: int = 2, unit: str = "") -> str:
    """``value`` with ``decimals`` decimals (``2777.25``), ``n/a`` when it is not a number."""
    if not is_number(value):
        return NA
    text = f"{float(value):.{decimals}f}"
    return f"{text} {unit}" if unit else text


def sig(value: Any, digits: int = 4, unit: str = "") -> str:
    """``value`` to ``digits`` significant digits (``0.0005123``), ``n/a`` if not a number."""
    if not is_number(value):
        return NA
    text = f"{float(value):.{digits}g}"
    return f"{text} {unit}" if unit else text


def share_pct(value: Any, decimals: int = 2) -> str:
    """A share in 0..1 as percent (``0.9993`` -> ``99.93 %``)."""
    return fixed(100.0 * value, decimals, "%") if is_number(value) else NA


def text_of(value: Any) -> str:
    """Any JSON value as a short readable string (None -> ``n/a``)."""
    if value is None:
        return NA
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return sig(value, 6)
    return str(value)


def para(text: str, style: str = "body") -> Paragraph:
    """A paragraph of plain text (escaped: reasons and names may hold ``<`` or ``&``)."""
    return Paragraph(escape(text), STYLES[style])


def heading(text: str) -> Paragraph:
    """A section heading."""
    return para(text, "h1")


def colored(text: str, color: Any, style: str = "cell_bold") -> Paragraph:
    return Paragraph(f'<font color="{color.hexval()}">{escape(text)}</font>', STYLES[style])


def verdict_text(passed: bool | None) -> tuple[str, Any]:
    """``PASS`` / ``FAIL`` / ``NO CRITERIA`` and its color."""
    if passed is True:
        return "PASS", PASS_COLOR
    if passed is False:
        return "FAIL", FAIL_COLOR
    return "NO CRITERIA", NEUTRAL_COLOR


def verdict_box(passed: bool | None, caption: str) -> Table:
    """The big colored verdict, with a one-line caption under it."""
    text, color = verdict_text(passed)
    box = Table(
        [[Paragraph(text, STYLES["verdict"])], [para(caption, "body")]],
        colWidths=[TEXT_WIDTH],
    )
    box.setStyle(
        TableStyle(
            [
                ("BACKGROUND", (0, 0), (0, 0), color),
                ("BOX", (0, 0), (-1, -1), 1.2, color),
                ("TOPPADDING", (0, 0), (0, 0), 8),
                ("BOTTOMPADDING", (0, 0), (0, 0), 10),
            ]
        )
    )
    return box


def pass_cell(passed: bool | None) -> Paragraph:
    text, color = verdict_text(passed)
    return colored("n/a" if passed is None else text, color)


def table(
    rows: Sequence[Sequence[Any]],
    widths: Sequence[float] | None = None,
    header: bool = True,
    align_right_from: int | None = None,
) -> Table:
    """A grid table; str cells become wrapping paragraphs, other flowables pass through.

    ``widths`` are fractions of the text width; ``align_right_from``: the first column of
    numbers (right-aligned).
    """
    cells = [
        [
            (Paragraph(escape(c), STYLES["cell_bold" if header and r == 0 else "cell"]))
            if isinstance(c, str)
            else c
            for c in row
        ]
        for r, row in enumerate(rows)
    ]
    col_widths = [w * TEXT_WIDTH for w in widths] if widths else None
    t = Table(cells, colWidths=col_widths, repeatRows=1 if header else 0, hAlign="LEFT")
    style = [
        ("GRID", (0, 0), (-1, -1), 0.4, colors.HexColor("#9aa0a6")),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
        ("TOPPADDING", (0, 0), (-1, -1), 2),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 2),
    ]
    if header:
        style.append(("BACKGROUND", (0, 0), (-1, 0), HEADER_FILL))
    t.setStyle(TableStyle(style))
    if align_right_from is not None:
        for row in cells:
            for cell in row[align_right_from:]:
                if isinstance(cell, Paragraph):
                    cell.style = ParagraphStyle("right", parent=cell.style, alignment=2)
    return t


def key_values(pairs: Sequence[tuple[str, Any]], key_width: float = 0.32) -> Table:
    """A two-column table of labels and values (no header)."""
    rows = [[key, text_of(value)] for key, value in pairs]
    return table(rows, [key_width, 1.0 - key_width], header=False)


def png_size(png: bytes) -> tuple[int, int]:
    """Width and height in pixels from a PNG's IHDR chunk."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG image")
    width, height = struct.unpack(">II", png[16:24])
    return int(width), int(height)


def figure(png: bytes, width: float = TEXT_WIDTH) -> Image:
    """A PNG figure scaled to ``width`` points, keeping its aspect ratio."""
    w_px, h_px = png_size(png)
    return Image(io.BytesIO(png), width=width, height=width * h_px / w_px)


def mono(text: str) -> Preformatted:
    """Verbatim text (JSON), small fixed-width; lines longer than the page are wrapped."""
    return Preformatted(
        text, STYLES["mono"], maxLineLength=MONO_LINE_CHARS, splitChars=", ", newLineChars="    "
    )


def json_block(doc: dict[str, Any]) -> Preformatted:
    """A JSON object one top-level key per line: a bench's 70 lines of ``indent=1`` JSON
    would take two pages, this takes a quarter of one."""
    if not doc:
        return mono("{}")
    items = [f" {json.dumps(k)}: {json.dumps(v, sort_keys=True)}" for k, v in sorted(doc.items())]
    return mono("{\n" + ",\n".join(items) + "\n}")


def gap(height_mm: float = 3.0) -> Spacer:
    return Spacer(1, height_mm * mm)


def build(path: Path, story: list[Any], title: str, footer: str) -> None:
    """Lay out ``story`` on A4 pages with ``footer`` and "page n of N" on every page."""

    class FooterCanvas(Canvas):  # type: ignore[misc]
        """Holds each page until the end, when the total page count is known."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self._pages: list[dict[str, Any]] = []

        def showPage(self) -> None:
            self._pages.append(dict(self.__dict__))
            self._startPage()

        def save(self) -> None:
            total = len(self._pages)
            for number, state in enumerate(self._pages, start=1):
                self.__dict__.update(state)
                self.setFont("Helvetica", 7.5)
                self.setFillColor(NEUTRAL_COLOR)
                self.drawString(MARGIN, 9 * mm, footer)
                self.drawRightString(PAGE_SIZE[0] - MARGIN, 9 * mm, f"page {number} of {total}")
                super().showPage()
            super().save()

    path.parent.mkdir(parents=True, exist_ok=True)
    doc = SimpleDocTemplate(
        str(path),
        pagesize=PAGE_SIZE,
        leftMargin=MARGIN,
        rightMargin=MARGIN,
        topMargin=MARGIN,
        bottomMargin=MARGIN + 4 * mm,
        title=title,
        author="DDTV Bench",
        subject=footer,
    )
    doc.build(story, canvasmaker=FooterCanvas)
