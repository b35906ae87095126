"""A study's directory: ``results.parquet``, ``study.json``, and the parts of a running study.

While a study runs, finished tasks' rows go to ``parts/part-*.parquet`` (:class:`PartWriter`:
every :data:`PART_FLUSH_S` and when the study ends or is interrupted; written to a temporary
name, then renamed: a part is whole or absent), so an interrupted study keeps what it
computed and ``--resume`` runs only the rest. At the end the rows, sorted by
variant, become ``results.parquet`` and the parts are removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from controller.studies.resolve import VariantRun
from controller.studies.variant import ROW_COLUMNS

RESULTS = "results.parquet"
STUDY_JSON = "study.json"
PARTS = "parts"
PART_FLUSH_S = 5.0
"""Finished rows are written as a part at least this often (s): a study killed outright
loses at most this much of its work to ``--resume``, and the client, which shares the
machine with the workers, writes a part a few seconds rather than one a task."""


def _value_type(values: Sequence[Any]) -> pa.DataType:
    """One arrow type for a varied column: bool, int64, float64, else string."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def results_schema(runs: Sequence[VariantRun]) -> pa.Schema:
    """``variant``, the varied paths (study order), then the row columns."""
    paths = list(runs[0].values) if runs else []
    fields = [pa.field("variant", pa.int64())]
    for path in paths:
        kind = _value_type([r.values[path] for r in runs])
        fields.append(pa.field(path, kind))
    fields += [pa.field(name, pa.type_for_alias(kind)) for name, kind in ROW_COLUMNS]
    return pa.schema(fields)


def table(rows: Sequence[dict[str, Any]], schema: pa.Schema) -> pa.Table:
    """The rows as a table of ``schema`` (a varied value of a string column as its text)."""
    strings = [f.name for f in schema if f.type == pa.string() and f.name not in dict(ROW_COLUMNS)]
    if strings:
        rows = [{**r, **{n: None if r[n] is None else str(r[n]) for n in strings}} for r in rows]
    return pa.Table.from_pylist(list(rows), schema=schema)


def _write_atomic(t: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    pq.write_table(t, tmp)
    os.replace(tmp, path)


def write_part(out: Path, rows: Sequence[dict[str, Any]], schema: pa.Schema) -> None:
    """Finished tasks' rows, as a part of the running study."""
    parts = out / PARTS
    parts.mkdir(parents=True, exist_ok=True)
    name = f"part-{rows[0]['variant']:08d}-{uuid.uuid4().hex[:8]}.parquet"
    _write_atomic(table(rows, schema), parts / name)


class PartWriter:
    """Finished tasks' rows into parts: :meth:`add` keeps them and writes a part once
    :data:`PART_FLUSH_S` has passed since the last; leaving the ``with`` block (the study's
    end, an error, Ctrl-C) writes what is kept."""

    def __init__(self, out: Path, schema: pa.Schema, flush_s: float = PART_FLUSH_S) -> None:
        self.out, self.schema, self.flush_s = out, schema, flush_s
        self._rows: list[dict[str, Any]] = []
        self._last = time.monotonic()

    def add(self, rows: Sequence[dict[str, Any]]) -> None:
        self._rows.extend(rows)
        if time.monotonic() - self._last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        if self._rows:
            write_part(self.out, self._rows, self.schema)
            self._rows = []
        self._last = time.monotonic()

    def __enter__(self) -> PartWriter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        err: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.flush()


def stored(out: Path, schema: pa.Schema) -> pa.Table:
    """Every row stored in ``out`` (results and parts), one per variant, sorted."""
    files = [out / RESULTS] if (out / RESULTS).is_file() else []
    files += sorted((out / PARTS).glob("part-*.parquet")) if (out / PARTS).is_dir() else []
    tables = [pq.read_table(f).cast(schema) for f in files]
    if not tables:
        return schema.empty_table()
    merged = pa.concat_tables(tables).sort_by("variant")
    variants = merged.column("variant").to_pylist()
    keep = [i for i, v in enumerate(variants) if i == 0 or variants[i - 1] != v]
    return merged.take(keep)


def finish(out: Path, rows: pa.Table) -> None:
    """Write ``results.parquet`` (sorted by variant) and remove the parts."""
    _write_atomic(rows.sort_by("variant"), out / RESULTS)
    shutil.rmtree(out / PARTS, ignore_errors=True)


def read_results(out: Path) -> pa.Table:
    return pq.read_table(out / RESULTS)


def study_sha256(doc: dict[str, Any]) -> str:
    """What identifies a study for ``--resume``: its canonical JSON's hash."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def write_study_json(out: Path, doc: dict[str, Any]) -> None:
    tmp = out / f".{STUDY_JSON}.tmp"
    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, out / STUDY_JSON)


def read_study_json(out: Path) -> dict[str, Any] | None:
    path = out / STUDY_JSON
    if not path.is_file():
        return None
    doc = json.loads(path.read_text(encoding="utf-8"))
    return doc if isinstance(doc, dict) else None
