"""Stream simulation rows to CSV as they are produced (bounded memory for any run length)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.sim.run import SIM_COLUMNS


class CsvSink:
    """Writes the ``SIM_COLUMNS`` header, then every chunk; flushed per chunk.

    Numbers use 9 significant digits; an undefined value (mu where |T_ref| is below the
    exclusion threshold, the target speed of a replay) is written as ``nan``.
    """

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("w", encoding="utf-8", newline="\n")
        self._file.write(",".join(SIM_COLUMNS) + "\n")
        self.rows = 0

    def write(self, rows: npt.NDArray[np.float64]) -> None:
        np.savetxt(self._file, rows, fmt="%.9g", delimiter=",")
        self._file.flush()
        self.rows += rows.shape[0]

    def close(self) -> None:
        self._file.close()
