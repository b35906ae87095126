"""A running study's parts: rows kept between writes are written when the study ends, fails
or is interrupted, and read back once each."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa  # type: ignore[import-untyped]
import pytest

from controller.studies.store import PARTS, PartWriter, stored

SCHEMA = pa.schema([pa.field("variant", pa.int64()), pa.field("mu", pa.float64())])


def rows(*variants: int) -> list[dict[str, object]]:
    return [{"variant": v, "mu": v / 10} for v in variants]


def test_rows_wait_for_the_flush_interval_then_go_to_one_part(tmp_path: Path) -> None:
    with PartWriter(tmp_path, SCHEMA, flush_s=3600.0) as parts:
        parts.add(rows(3, 4))
        parts.add(rows(0, 1))
        assert not (tmp_path / PARTS).exists()  # kept, not yet written
    files = list((tmp_path / PARTS).glob("part-*.parquet"))
    assert len(files) == 1
    assert stored(tmp_path, SCHEMA).column("variant").to_pylist() == [0, 1, 3, 4]


def test_an_interrupted_study_keeps_what_finished(tmp_path: Path) -> None:
    with pytest.raises(KeyboardInterrupt), PartWriter(tmp_path, SCHEMA, flush_s=3600.0) as p:
        p.add(rows(7))
        raise KeyboardInterrupt
    assert stored(tmp_path, SCHEMA).column("mu").to_pylist() == [0.7]


def test_a_part_is_written_once_the_interval_passed(tmp_path: Path) -> None:
    with PartWriter(tmp_path, SCHEMA, flush_s=0.0) as parts:
        parts.add(rows(0))
        parts.add(rows(0, 2))  # a retried task's row again: read back once
        assert len(list((tmp_path / PARTS).glob("part-*.parquet"))) == 2
    assert stored(tmp_path, SCHEMA).column("variant").to_pylist() == [0, 2]
