"""The study report as a PDF: reportlab (built-in fonts) with matplotlib figures (Agg)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from reportlab.lib import colors  # type: ignore[import-untyped]
from reportlab.lib.pagesizes import A4, landscape  # type: ignore[import-untyped]
from reportlab.lib.styles import getSampleStyleSheet  # type: ignore[import-untyped]
from reportlab.lib.units import mm  # type: ignore[import-untyped]
from reportlab.platypus import (  # type: ignore[import-untyped]
    Image,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

from controller.studies.report import (
    METRIC,
    METRIC_LABEL,
    PDF_MAX_ROWS,
    RANKING_HEADER,
    TABLE_COLUMNS,
    StudyReport,
    cell,
    ranking_rows,
    summary_lines,
)

PAGE = landscape(A4)
MARGIN = 12 * mm
WIDTH = PAGE[0] - 2 * MARGIN
STYLES = getSampleStyleSheet()


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _image(png: bytes, width: float, ratio: float) -> Image:
    return Image(io.BytesIO(png), width=width, height=width * ratio)


def _scatter(report: StudyReport, path: str, levels: list[Any], means: list[float]) -> bytes:
    fig = Figure(figsize=(5.0, 3.2), dpi=120)
    ax = fig.add_subplot()
    x, y = report.column(path), report.column(METRIC)
    numeric = all(isinstance(v, int | float) for v in x)
    if not numeric:  # categories: plot at their positions
        order = {v: i for i, v in enumerate(levels)}
        ax.set_xticks(range(len(levels)), [str(v) for v in levels])
        x = [order.get(v) for v in x]
        levels = list(range(len(levels)))
    points = [(a, b) for a, b in zip(x, y, strict=True) if a is not None and b is not None]
    if points:
        ax.scatter([a for a, _ in points], [b for _, b in points], s=8, alpha=0.5, label="variants")
    ax.plot(levels, means, "o-", color="C1", label="level mean")
    ax.set_xlabel(path)
    ax.set_ylabel(METRIC_LABEL)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def _heat(report: StudyReport) -> bytes:
    assert report.heat is not None
    xp, yp, xs, ys, z = report.heat
    fig = Figure(figsize=(6.0, 4.0), dpi=120)
    ax = fig.add_subplot()
    grid = [[float("nan") if v is None else v for v in row] for row in z]
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [cell(v) for v in xs], fontsize=7)
    ax.set_yticks(range(len(ys)), [cell(v) for v in ys], fontsize=7)
    ax.set_xlabel(xp)
    ax.set_ylabel(yp)
    fig.colorbar(image, ax=ax, label=f"mean {METRIC_LABEL}")
    fig.tight_layout()
    return _png(fig)


def _table(header: list[str], rows: list[list[str]], font: float = 7.0) -> Table:
    t = Table([header, *rows], repeatRows=1)
    t.setStyle(
        TableStyle(
            [
                ("FONT", (0, 0), (-1, -1), "Helvetica", font),
                ("FONT", (0, 0), (-1, 0), "Helvetica-Bold", font),
                ("BACKGROUND", (0, 0), (-1, 0), colors.HexColor("#e8eaed")),
                ("GRID", (0, 0), (-1, -1), 0.25, colors.grey),
                ("ALIGN", (0, 0), (-1, -1), "RIGHT"),
            ]
        )
    )
    return t


def write_pdf(report: StudyReport, path: Path) -> None:
    """Summary, ranking, plots (two a row), heat map, then the table of variants."""
    story: list[Any] = [Paragraph(f"Study {report.name}", STYLES["Title"])]
    story += [Paragraph(line, STYLES["BodyText"]) for line in summary_lines(report)]
    story += [
        Paragraph("Sensitivity: which parameter moves filtered mu most", STYLES["Heading2"]),
        _table(RANKING_HEADER, ranking_rows(report), 8.0),
        Paragraph("Plots", STYLES["Heading2"]),
    ]
    images = [
        _image(_scatter(report, e.path, e.levels, e.means), WIDTH / 2 - 4, 0.64)
        for e in report.effects
    ]
    pairs = [images[i : i + 2] for i in range(0, len(images), 2)]
    if pairs:
        story.append(Table([p + [""] * (2 - len(p)) for p in pairs]))
    if report.heat is not None:
        story.append(_image(_heat(report), WIDTH * 0.6, 4.0 / 6.0))
    header = ["variant", *report.paths, *TABLE_COLUMNS]
    shown = report.rows[:PDF_MAX_ROWS]
    story += [Spacer(1, 4 * mm), Paragraph("Every variant", STYLES["Heading2"])]
    if len(report.rows) > len(shown):
        story.append(
            Paragraph(
                f"The first {len(shown)} of {len(report.rows)} variants: every row is in"
                " results.parquet and the HTML report.",
                STYLES["BodyText"],
            )
        )
    story.append(_table(header, [[cell(r[c]) for c in header] for r in shown], 6.0))
    doc = SimpleDocTemplate(
        str(path),
        pagesize=PAGE,
        leftMargin=MARGIN,
        rightMargin=MARGIN,
        topMargin=MARGIN,
        bottomMargin=MARGIN,
        title=f"Study {report.name}",
    )
    doc.build(story)
