"""Reading rows back from a growing run file (controller.worker.run_file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.worker.run_file import RunFileReader


def test_run_file_reader_reads_complete_lines_only(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    reader = RunFileReader(path)
    assert reader.read(0, 1) is None  # no file yet
    path.write_bytes(b"a,b\n1,nan\n2,3\n4,5")  # the last line is being written
    rows = reader.read(0, 2)
    assert rows is not None
    np.testing.assert_array_equal(rows, [[1.0, np.nan], [2.0, 3.0]])
    assert reader.read(2, 1) is None
    with path.open("ab") as f:
        f.write(b"e-05\n6,7\n")
    rows = reader.read(2, 2)
    assert rows is not None
    np.testing.assert_array_equal(rows, [[4.0, 5e-05], [6.0, 7.0]])
    again = reader.read(1, 1)  # backwards: reads from the start again
    assert again is not None
    np.testing.assert_array_equal(again, [[2.0, 3.0]])
    reader.close()


def test_run_file_reader_goes_back_by_its_index(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("k,x\n" + "".join(f"{i},{i / 7:.9g}\n" for i in range(100)))
    reader = RunFileReader(path)
    reader.INDEX_EVERY = 8
    for first in (0, 50, 90, 41, 3, 97, 64):
        rows = reader.read(first, 3)
        assert rows is not None
        np.testing.assert_array_equal(rows[:, 0], [first, first + 1, first + 2])
        reader.close()  # as at the end of a connection: the index stays
    assert reader.read(99, 2) is None  # row 100 does not exist (yet)
    last = reader.read(99, 1)
    assert last is not None and last[0, 0] == 99
    reader.close()
