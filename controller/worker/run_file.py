"""Reading rows back from a run's growing ``run.csv``: the telemetry of batches the outbox
no longer holds in memory (:mod:`controller.worker.outbox`)."""

from __future__ import annotations

from pathlib import Path
from typing import IO

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class RunFileReader:
    """Reads rows of a growing ``run.csv``: complete lines only (the recorder may be half
    way through writing one), so rows that are not on disk yet read as None. Remembers where
    every ``INDEX_EVERY``-th row starts, so going back costs at most that many lines."""

    INDEX_EVERY = 1024
    """Rows between two remembered line offsets."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: IO[bytes] | None = None
        self._row = 0  # index of the row at the file position (-1: the header)
        self._index: dict[int, int] = {}  # row -> byte offset of its line

    def read(self, first: int, count: int) -> FloatArray | None:
        """Rows ``first`` to ``first + count - 1`` (0: the first row after the header), or
        None while any of them is not completely on disk."""
        if self._file is None or first < self._row:
            if self._file is None:
                try:
                    self._file = self.path.open("rb")
                except FileNotFoundError:
                    return None
            start = max((r for r in self._index if r <= first), default=None)
            if start is None:
                self._file.seek(0)
                self._row = -1
            else:
                self._file.seek(self._index[start])
                self._row = start
        f = self._file
        while self._row < first:
            if self._next_line(f) is None:
                return None
        pos, row = f.tell(), self._row
        lines: list[str] = []
        for _ in range(count):
            line = self._next_line(f)
            if line is None:
                f.seek(pos)
                self._row = row
                return None
            lines.append(line.decode("ascii"))
        rows: FloatArray = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=np.float64)
        return rows

    def _next_line(self, f: IO[bytes]) -> bytes | None:
        """The line at the position (advancing), or None if it is not complete yet."""
        pos = f.tell()
        if self._row >= 0 and self._row % self.INDEX_EVERY == 0:
            self._index[self._row] = pos
        line = f.readline()
        if not line.endswith(b"\n"):
            f.seek(pos)
            return None
        self._row += 1
        return line

    def close(self) -> None:
        """Close the file (what was learnt of it stays: the next read opens it again)."""
        if self._file is not None:
            self._file.close()
            self._file = None
