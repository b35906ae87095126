"""Run data as CSV: a header line, then one line per row, 9 significant digits (``%.9g``),
``nan`` for an undefined value (mu where |T_ref| is below the exclusion threshold, the
target speed of a replay). The format of ``ddtv simulate --out``, the worker's ``run.csv``
and the server's run download (README, "File formats").

:func:`format_rows` makes the lines of a block of rows; :class:`RowWriter` writes a file of
them as they come (bounded memory for any run length); :class:`CsvSink` is the
``ddtv simulate --out`` file.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.data.rundata import SIM_COLUMNS

FloatArray = npt.NDArray[np.float64]
NUMBER_FORMAT = "%.9g"


def format_header(columns: Sequence[str]) -> bytes:
    """The header line naming ``columns``."""
    return (",".join(columns) + "\n").encode("ascii")


def format_rows(rows: FloatArray) -> bytes:
    """CSV lines of a float block (n, m), byte for byte what ``numpy.savetxt(fmt="%.9g",
    delimiter=",")`` writes (``nan``, ``inf``, ``-0``); no rows: ``b""``.

    One ``%`` over the whole block's Python floats: the formatting itself (correctly rounded
    to 9 digits) is the cost, about 0.2 us a value; a vectorised numpy formatter tried here
    was no faster, because it needs many passes over a (values x 17 bytes) buffer.
    """
    n_rows, n_cols = rows.shape
    if n_rows == 0:
        return b""
    line = ",".join([NUMBER_FORMAT] * n_cols) + "\n"
    text: str = (line * n_rows) % tuple(rows.ravel().tolist())
    return text.encode("ascii")


class RowWriter:
    """A CSV file of rows: the header line naming ``columns`` (flushed at once), then every
    block given to :meth:`write`. It flushes and syncs when told, no more often."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = path.open("wb")
        self._file.write(format_header(columns))
        self._file.flush()
        self.rows = 0
        """Rows written."""

    def write(self, rows: FloatArray) -> None:
        self._file.write(format_rows(rows))
        self.rows += rows.shape[0]

    def flush(self) -> None:
        """Out of this process (a crash of it loses nothing written)."""
        self._file.flush()

    def sync(self) -> None:
        """Flushed and on the disk (a power loss loses nothing written)."""
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


class CsvSink(RowWriter):
    """The ``ddtv simulate --out`` file: the ``SIM_COLUMNS`` header, then
    every chunk, flushed per chunk."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, SIM_COLUMNS)

    def write(self, rows: FloatArray) -> None:
        super().write(rows)
        self.flush()
