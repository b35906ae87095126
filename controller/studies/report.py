"""``ddtv study report``: a study's table, its sensitivity ranking and plots, as HTML or PDF.

The ranking is of the main effect on filtered mu (``mu.filtered.rms_pct``, the RMS of the
filtered load-emulation error, %; ``controller.studies.sensitivity``); the plots are that
metric against each varied parameter, and a heat map over the two parameters that move it
most. HTML (:func:`report_html`): plotly, its script inlined (the report opens offline);
PDF: ``controller.studies.report_pdf``, reportlab with matplotlib figures.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controller.data.errors import InputError
from controller.studies import store
from controller.studies.sensitivity import Effect, heat_map, ranking

METRIC = "mu.filtered.rms_pct"
METRIC_LABEL = "filtered mu RMS (%)"
SECOND = "mu.filtered.within_2pct"
TABLE_COLUMNS = (
    "status",
    "mu.filtered.rms_pct",
    "mu.filtered.within_2pct",
    "mu.per_side.left.filtered.rms_pct",
    "mu.per_side.right.filtered.rms_pct",
    "tracking.left.rms_kmh",
    "energy_kwh.drive_l_kwh",
    "peak.T_D_l_Nm",
    "run_time_s",
)
PDF_MAX_ROWS = 400
"""The PDF's table stops here (results.parquet and the HTML report have every row)."""


@dataclass(frozen=True)
class StudyReport:
    """What a report shows, read from a study's directory."""

    name: str
    meta: dict[str, Any]
    paths: list[str]
    rows: list[dict[str, Any]]
    effects: list[Effect]
    second: dict[str, float]
    """The spread of ``mu.filtered.within_2pct`` per parameter (share, 0..1)."""
    heat: tuple[str, str, list[Any], list[Any], list[list[float | None]]] | None

    def column(self, name: str) -> list[Any]:
        return [r[name] for r in self.rows]


def load_report(out: Path) -> StudyReport:
    """The report of the study in ``out`` (``InputError`` when it holds none)."""
    meta = store.read_study_json(out)
    if meta is None or not (out / store.RESULTS).is_file():
        raise InputError(str(out), "(directory)", "holds no finished study (results.parquet)")
    rows = store.read_results(out).to_pylist()
    paths = [v["path"] for v in meta["study"]["vary"]]
    metric = [r[METRIC] for r in rows]
    columns: dict[str, Sequence[Any]] = {p: [r[p] for r in rows] for p in paths}
    effects = ranking(columns, metric)
    second = {e.path: e.spread for e in ranking(columns, [r[SECOND] for r in rows])}
    heat = None
    varied = [e.path for e in effects if len(e.levels) >= 2]
    if len(varied) >= 2:
        x, y = varied[0], varied[1]
        heat = (x, y, *heat_map(columns[x], columns[y], metric))
    return StudyReport(meta["study"].get("name", "study"), meta, paths, rows, effects, second, heat)


def cell(value: Any) -> str:
    """A value for a table: numbers to 4 significant digits, None as n/a."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def ranking_rows(report: StudyReport) -> list[list[str]]:
    """Rank, parameter, effect on filtered mu RMS and on the within +-2 % share, rho."""
    out = []
    for i, e in enumerate(report.effects, 1):
        within = report.second.get(e.path, math.nan)
        rho = "n/a" if e.spearman is None else f"{e.spearman:+.2f}"
        out.append([str(i), e.path, cell(e.spread), cell(100 * within), rho, str(len(e.levels))])
    return out


RANKING_HEADER = [
    "rank",
    "parameter",
    "spread of filtered mu RMS (% pts)",
    "spread of filtered within +-2 % (% pts)",
    "Spearman rho",
    "levels",
]


def summary_lines(report: StudyReport) -> list[str]:
    m = report.meta
    statuses = ", ".join(f"{n} {s}" for s, n in sorted(m.get("statuses", {}).items()))
    cluster = m.get("cluster", {})
    return [
        f"{m.get('n_variants', len(report.rows))} variants ({statuses}), mode"
        f" {m['study'].get('mode', 'grid')}, seed {m['study'].get('seed', 0)}",
        f"base: {', '.join(f'{k} {v}' for k, v in m['study']['base'].items())}",
        f"ddtv {m.get('software_version')}, {cluster.get('scheduler', '?')},"
        f" {cluster.get('workers', '?')} workers, {m.get('wall_s', math.nan):.1f} s;"
        f" started {m.get('started')} on {m.get('machine', {}).get('hostname')}",
    ]


def _table_html(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _figures_html(report: StudyReport) -> list[str]:
    import plotly.graph_objects as go  # type: ignore[import-untyped]

    figures = []
    y = report.column(METRIC)
    for e in report.effects:
        fig = go.Figure()
        fig.add_trace(go.Scatter(x=report.column(e.path), y=y, mode="markers", name="variants"))
        fig.add_trace(go.Scatter(x=e.levels, y=e.means, mode="lines+markers", name="level mean"))
        fig.update_layout(
            title=f"{METRIC_LABEL} against {e.path}",
            xaxis_title=e.path,
            yaxis_title=METRIC_LABEL,
            height=380,
        )
        figures.append(fig)
    if report.heat is not None:
        xp, yp, xs, ys, z = report.heat
        fig = go.Figure(go.Heatmap(x=[cell(v) for v in xs], y=[cell(v) for v in ys], z=z))
        fig.update_layout(
            title=f"mean {METRIC_LABEL} over {xp} and {yp}",
            xaxis_title=xp,
            yaxis_title=yp,
            height=450,
        )
        figures.append(fig)
    return [
        f.to_html(full_html=False, include_plotlyjs=(i == 0), default_width="100%")
        for i, f in enumerate(figures)
    ]


def report_html(report: StudyReport) -> str:
    """The whole report as one HTML page (plotly.js inlined once)."""
    header = ["variant", *report.paths, *TABLE_COLUMNS]
    rows = [[cell(r[c]) for c in header] for r in report.rows]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>Study {html.escape(report.name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;"
        "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "th{background:#eee}</style></head><body>",
        f"<h1>Study {html.escape(report.name)}</h1>",
        *(f"<p>{html.escape(line)}</p>" for line in summary_lines(report)),
        "<h2>Sensitivity: which parameter moves filtered mu most</h2>",
        _table_html(RANKING_HEADER, ranking_rows(report)),
        "<h2>Plots</h2>",
        *_figures_html(report),
        "<h2>Every variant</h2>",
        _table_html(header, rows),
        "</body></html>",
    ]
    return "\n".join(parts)
