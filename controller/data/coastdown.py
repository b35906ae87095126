"""Recorded coastdown CSV: the speed of a vehicle rolling out with no drive torque.

Columns exactly ``t_s,v_kmh`` (time in s, strictly increasing; speed in km/h, positive), at
least ``MIN_SAMPLES`` rows; blank and ``#`` lines are skipped. Errors name the column and the
row (:class:`~controller.data.errors.InputError`), as for cycle files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.data.cycle import read_csv_columns
from controller.data.errors import InputError

FloatArray = npt.NDArray[np.float64]

COLUMNS = ("t_s", "v_kmh")
MIN_SAMPLES = 10
"""Fewer rows than this cannot separate three road-load coefficients."""
KMH_PER_M_S = 3.6
"""km/h in one m/s."""


@dataclass(frozen=True)
class Coastdown:
    """A recorded coastdown: time (s) and vehicle speed (m/s)."""

    t_s: FloatArray
    speed_m_s: FloatArray


def load_coastdown(path: Path) -> Coastdown:
    """Read and check the coastdown CSV at ``path``."""
    source = str(path)
    with path.open("rb") as stream:
        columns, _, skipped = read_csv_columns(source, stream)
    names = tuple(columns)
    for name in names:
        if name not in COLUMNS:
            raise InputError(source, name, f"unknown column (columns: {', '.join(COLUMNS)})")
    for name in COLUMNS:
        if name not in names:
            raise InputError(source, name, "required column is missing")
    t, v = columns["t_s"], columns["v_kmh"]
    skipped_set = set(skipped)

    def line(i: int) -> int:  # the file line (1 = header) of sample i
        n, at = -1, 1
        while n < i:
            at += 1
            if at not in skipped_set:
                n += 1
        return at

    if t.size < MIN_SAMPLES:
        raise InputError(source, "(rows)", f"at least {MIN_SAMPLES} samples are needed")
    for name, values in (("t_s", t), ("v_kmh", v)):
        bad = ~np.isfinite(values)
        if bad.any():
            raise InputError(source, name, f"row {line(int(np.argmax(bad)))}: must be finite")
    steps = np.diff(t) <= 0
    if steps.any():
        row = line(int(np.argmax(steps)) + 1)
        raise InputError(source, "t_s", f"row {row}: time must be strictly increasing")
    slow = v <= 0
    if slow.any():
        row = line(int(np.argmax(slow)))
        raise InputError(source, "v_kmh", f"row {row}: speed must be positive (a roll-out)")
    return Coastdown(t_s=t, speed_m_s=v / KMH_PER_M_S)
