"""Run-data CSV: the row format (``%.9g``, as numpy.savetxt writes it) and its writers."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from controller.data.rundata import SIM_COLUMNS
from controller.io.csv_out import CsvSink, RowWriter, format_header, format_rows


def test_format_rows_is_savetxt_byte_for_byte() -> None:
    rng = np.random.default_rng(0)
    block = rng.standard_normal((300, 6)) * 10.0 ** rng.integers(-12, 12, (300, 6))
    block[::7, 2] = np.nan
    block[3] = [0.0, -0.0, np.inf, -np.inf, 1e-5, 123456789.5]
    buf = io.BytesIO()
    np.savetxt(buf, block, fmt="%.9g", delimiter=",")
    assert format_rows(block) == buf.getvalue()


def savetxt_file(columns: list[str] | tuple[str, ...], *blocks: np.ndarray) -> bytes:
    buf = io.BytesIO()
    buf.write((",".join(columns) + "\n").encode())
    for block in blocks:
        np.savetxt(buf, block, fmt="%.9g", delimiter=",")
    return buf.getvalue()


def test_row_writer_writes_the_header_then_the_blocks(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    blocks = [rng.standard_normal((n, 3)) for n in (4, 0, 7)]
    path = tmp_path / "deep" / "rows.csv"
    writer = RowWriter(path, ["a", "b", "c"])
    assert path.read_bytes() == format_header(["a", "b", "c"]) == b"a,b,c\n"  # at once
    for block in blocks:
        writer.write(block)
    writer.sync()
    assert writer.rows == 11
    writer.close()
    assert path.read_bytes() == savetxt_file(["a", "b", "c"], *blocks)


def test_csv_sink_is_the_simulate_out_file_flushed_per_chunk(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    sink = CsvSink(path)
    block = np.arange(2.0 * len(SIM_COLUMNS)).reshape(2, -1) / 3
    sink.write(block)
    assert path.read_bytes() == savetxt_file(SIM_COLUMNS, block)  # flushed, not closed
    sink.close()
    assert sink.rows == 2
