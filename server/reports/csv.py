"""CSV downloads: a run's full-rate data, and a campaign's one row per run.

:func:`run_csv` writes the public run-data format of ``ddtv simulate --out`` (README, "File
formats"): the header line (``RUN_COLUMNS``, then the vehicle columns of a run that has
them), then one line per sample, 9 significant
digits (``%.9g``), ``nan`` for an undefined value: the lines of
:func:`controller.io.csv_out.format_rows`, as ``ddtv simulate --out`` writes them. It is a
generator of byte blocks, one per chunk of the run, so an HTTP response can stream a 1 h run
(1.8 M rows, about 350 MB) in the memory of one chunk.

:func:`campaign_csv` carries text (schedule, group, profile, cycle and bench names): a text
cell a spreadsheet would take for a formula (it starts with ``=``, ``+``, ``-``, ``@``, a tab
or a carriage return) gets a leading ``'``, after OWASP's advice on CSV injection, unless it
is a plain number; numbers are written as numbers. The run CSV holds numbers only.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterator
from typing import Any

from controller.io.csv_out import NUMBER_FORMAT, format_header, format_rows
from server.reports.columns import export_columns, iter_columns_filled
from server.reports.record import CampaignRecord, RunRecord

CAMPAIGN_COLUMNS: tuple[str, ...] = (
    "run_id",
    "schedule_name",
    "group_name",
    "repetition",
    "profile",
    "profile_version",
    "cycle",
    "cycle_sha256",
    "bench_name",
    "pace",
    "state",
    "reason",
    "samples",
    "duration_s",
    "mu_raw_within_2pct",
    "mu_raw_within_5pct",
    "mu_raw_rms_pct",
    "mu_raw_max_abs_pct",
    "mu_filtered_within_2pct",
    "mu_filtered_within_5pct",
    "mu_filtered_rms_pct",
    "mu_filtered_max_abs_pct",
    "tracking_rms_l_kmh",
    "tracking_rms_r_kmh",
    "drive_l_kwh",
    "drive_r_kwh",
    "regen_l_kwh",
    "regen_r_kwh",
    "passed",
)
"""Header of :func:`campaign_csv`. ``within_*`` are shares (0..1) as in the run summary."""

# summary path of each summary-derived campaign column
_SUMMARY_PATHS: dict[str, tuple[str, ...]] = {
    "duration_s": ("duration_s",),
    **{
        f"mu_{kind}_{stat}": ("mu", kind, stat)
        for kind in ("raw", "filtered")
        for stat in ("within_2pct", "within_5pct", "rms_pct", "max_abs_pct")
    },
    "tracking_rms_l_kmh": ("tracking", "left", "rms_kmh"),
    "tracking_rms_r_kmh": ("tracking", "right", "rms_kmh"),
    **{key: ("energy_kwh", key) for key in ("drive_l_kwh", "drive_r_kwh")},
    **{key: ("energy_kwh", key) for key in ("regen_l_kwh", "regen_r_kwh")},
}
_META_KEYS: dict[str, str] = {
    "run_id": "run_id",
    "schedule_name": "schedule_name",
    "group_name": "group_name",
    "repetition": "repetition",
    "profile": "profile_name",
    "profile_version": "profile_version",
    "cycle": "cycle_name",
    "cycle_sha256": "cycle_sha256",
    "bench_name": "bench_name",
    "pace": "pace",
    "state": "state",
    "reason": "reason",
    "samples": "samples",
}


def run_csv(record: RunRecord) -> Iterator[bytes]:
    """The run's samples as the ``ddtv simulate --out`` CSV, one byte block per chunk.

    The first block is the header line; each further block holds the columns of one chunk
    (:func:`~server.reports.columns.export_columns`: the ``RUN_COLUMNS``, then the run's
    vehicle columns if it has them; picked by name from ``record.columns``, the worker's
    extra columns left out). A ``RUN_COLUMNS`` column the run was recorded without (a run
    from before it existed, such as ``curvature_1_m``) is empty (NaN). A run without
    samples yields the header only.
    """
    names = export_columns(record.columns)
    yield format_header(names)
    for block in iter_columns_filled(record.chunks, record.columns, names):
        yield format_rows(block)


def campaign_csv(campaign: CampaignRecord) -> Iterator[bytes]:
    """One row per run of ``campaign`` (``CAMPAIGN_COLUMNS``), the header line first.

    Values a run does not have (the summary of a run that failed before it started) are
    empty; ``passed`` is ``true``, ``false`` or empty (no acceptance criteria).
    """
    yield _csv_line(CAMPAIGN_COLUMNS)
    for run in campaign.runs:
        yield _csv_line([_cell(v) for v in campaign_row(run).values()])


def campaign_row(run: RunRecord) -> dict[str, Any]:
    """The values of one :func:`campaign_csv` row (None where the run has none)."""
    row: dict[str, Any] = {}
    for column in CAMPAIGN_COLUMNS:
        if column in _META_KEYS:
            row[column] = run.meta.get(_META_KEYS[column])
        elif column in _SUMMARY_PATHS:
            row[column] = summary_value(run.summary, _SUMMARY_PATHS[column])
    row["passed"] = run.passed
    return row


def summary_value(summary: dict[str, Any], path: tuple[str, ...]) -> Any:
    """``summary[path[0]][path[1]]...``, or None where a level is missing."""
    value: Any = summary
    for key in path:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else NUMBER_FORMAT % value
    if isinstance(value, int):
        return str(value)
    return spreadsheet_safe(str(value))


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
"""What makes a spreadsheet read a cell as a formula (OWASP, CSV injection)."""
_PLAIN_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


def spreadsheet_safe(text: str) -> str:
    """``text``, with a leading ``'`` if a spreadsheet would take it for a formula."""
    if text.startswith(FORMULA_STARTS) and not _PLAIN_NUMBER.fullmatch(text):
        return "'" + text
    return text


def _csv_line(values: Any) -> bytes:
    buf = io.StringIO()
    # "\n" as in the run CSV; csv quotes a field with a comma, quote or newline (a reason)
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue().encode("utf-8")
