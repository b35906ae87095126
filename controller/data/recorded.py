"""Recorded bench data for model validation (Section 6.2).

Recorded-run CSV: one row per sample at the bench rate with ``t_s, slope_deg``, drive torque
per side and bench speed per side. Column names accepted (first match wins):

* torque: ``T_d_l_Nm``/``T_d_r_Nm`` or ``T_d_meas_l_Nm``/``T_d_meas_r_Nm``;
* speed: ``omega_l_rad_s``/``omega_r_rad_s``, ``omega_meas_l_rad_s``/``omega_meas_r_rad_s`` or
  ``omega_act_l_rad_s``/``omega_act_r_rad_s``.

So a ``ddtv simulate --out`` file is itself a valid recording. Other columns are ignored.
The cycle rules apply (time, sample rate, finite values), except that a time step may be
a whole number of periods (a run whose loop skipped deadlines: the replay holds through
them); errors name the file's columns.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from controller.data.cycle import read_csv_columns, validate_cycle
from controller.data.errors import InputError
from controller.vocabulary import SAMPLE_RATE_HZ

FloatArray = npt.NDArray[np.float64]

TORQUE_NAMES = (("T_d_l_Nm", "T_d_r_Nm"), ("T_d_meas_l_Nm", "T_d_meas_r_Nm"))
SPEED_NAMES = (
    ("omega_l_rad_s", "omega_r_rad_s"),
    ("omega_meas_l_rad_s", "omega_meas_r_rad_s"),
    ("omega_act_l_rad_s", "omega_act_r_rad_s"),
)


@dataclass(frozen=True)
class Recording:
    t_s: FloatArray
    slope_deg: FloatArray
    drive_torque_nm: FloatArray  # (n, 2)
    omega_rad_s: FloatArray  # (n, 2)
    turning: bool = False
    """The recording has a ``curvature_1_m`` column with a turn in it (a run-data CSV of a
    turning run): its replay runs the coupled two-side model."""


def _pick(
    source: str, names: list[str], options: tuple[tuple[str, str], ...], what: str
) -> tuple[str, str]:
    for left, right in options:
        if left in names and right in names:
            return left, right
    wanted = " or ".join("/".join(pair) for pair in options)
    raise InputError(source, what, f"required columns are missing: {wanted}")


def parse_recorded_stream(
    source: str, stream: BinaryIO, sample_rate_hz: float = SAMPLE_RATE_HZ
) -> Recording:
    columns, _, skipped = read_csv_columns(source, stream)
    return recording_from_columns(source, columns, sample_rate_hz, skipped)


def recording_from_columns(
    source: str,
    columns: dict[str, FloatArray],
    sample_rate_hz: float = SAMPLE_RATE_HZ,
    skipped: list[int] | None = None,
) -> Recording:
    """A recording from named columns (a CSV's, or an MDF4 file's channels): the same
    names and rules as the CSV."""
    names = list(columns)
    for required in ("t_s", "slope_deg"):
        if required not in names:
            raise InputError(source, required, "required column is missing")
    torque = _pick(source, names, TORQUE_NAMES, "drive torque")
    speed = _pick(source, names, SPEED_NAMES, "bench speed")
    if columns["t_s"].shape[0] < 2:
        raise InputError(source, "t_s", "a recording needs at least 2 samples")
    as_cycle = {
        "t_s": columns["t_s"],
        "slope_deg": columns["slope_deg"],
        "T_d_l_Nm": columns[torque[0]],
        "T_d_r_Nm": columns[torque[1]],
    }
    try:
        cycle = validate_cycle(
            source, as_cycle, sample_rate_hz, skipped_lines=skipped, held_periods=True
        )
    except InputError as err:
        renamed = {"T_d_l_Nm": torque[0], "T_d_r_Nm": torque[1]}
        raise InputError(source, renamed.get(err.field, err.field), err.rule) from None
    for name in speed:
        bad = ~np.isfinite(columns[name])
        if bad.any():
            row = int(np.argmax(bad)) + 2
            raise InputError(source, name, f"row {row}: value is not a finite number")
    assert cycle.drive_torque_nm is not None
    omega = np.column_stack([columns[speed[0]], columns[speed[1]]])
    curvature = columns.get("curvature_1_m")
    turning = curvature is not None and bool(np.any(np.nan_to_num(curvature) != 0.0))
    return Recording(cycle.t_s, cycle.slope_deg, cycle.drive_torque_nm, omega, turning)


def parse_recorded(source: str, data: bytes, sample_rate_hz: float = SAMPLE_RATE_HZ) -> Recording:
    return parse_recorded_stream(source, io.BytesIO(data), sample_rate_hz)


def load_recorded(path: Path, sample_rate_hz: float = SAMPLE_RATE_HZ) -> Recording:
    if not path.is_file():
        raise InputError(str(path), "(file)", "no such file")
    with path.open("rb") as stream:
        return parse_recorded_stream(str(path), stream, sample_rate_hz)
