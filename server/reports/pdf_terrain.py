"""The run PDF's terrain section: the summary's ``terrain`` (per terrain the run drove on:
samples, slip, thrust share of the ceiling, compaction resistance) and
``traction_limited_s``."""

from __future__ import annotations

from typing import Any

from reportlab.platypus import Flowable  # type: ignore[import-untyped]

from server.reports.pdf_kit import heading, key_values, sig, table, text_of
from server.reports.record import RunRecord


def terrain_section(record: RunRecord) -> list[Flowable]:
    """The summary's ``terrain`` (per terrain the run drove on) and ``traction_limited_s``,
    where the run has them (a run from before terrains has neither)."""
    s = record.summary
    terrain, limited = s.get("terrain"), s.get("traction_limited_s")
    if terrain is None and limited is None:
        return []
    out: list[Flowable] = [heading("Terrain and traction")]
    if limited is not None:
        out.append(
            key_values(
                [("traction limited (a side above 95 % of its ceiling)", sig(limited, 4, "s"))]
            )
        )
    entries = _terrain_entries(terrain)
    if entries:  # one column per terrain, one row per statistic
        keys = list(dict.fromkeys(k for _, st in entries for k in st))
        rows: list[list[Any]] = [["", *(name for name, _ in entries)]]
        for key in keys:
            rows.append([key, *(_terrain_cell(st.get(key)) for _, st in entries)])
        width = 0.6 / len(entries)
        out.append(table(rows, [0.4, *([width] * len(entries))], align_right_from=1))
    return out


def _terrain_entries(doc: Any) -> list[tuple[str, dict[str, Any]]]:
    """(name, statistics) per terrain of the summary's ``terrain``: a map by name, or a list
    of objects with a ``name``; nested objects flattened to dotted keys."""
    items: list[tuple[str, Any]] = []
    if isinstance(doc, dict):
        items = [(str(k), v) for k, v in doc.items()]
    elif isinstance(doc, list):
        items = [(str(v.get("name", i)), v) for i, v in enumerate(doc) if isinstance(v, dict)]
    out = []
    for name, st in items:
        if isinstance(st, dict):
            out.append((name, _flat({k: v for k, v in st.items() if k != "name"})))
    return out


def _flat(doc: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in doc.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _terrain_cell(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return text_of(value)
    return text_of(value) if isinstance(value, int) else sig(value, 4)
