"""What the report of an open-loop experiment's run shows, gathered in one pass over its chunks.

An open-loop experiment's run (an identification experiment, or a verification check's
response or parasitic-loss run; ``open_loop`` in its reproduction record) is no load
emulation: the dynamometers were commanded the experiment's torque schedule with the test
object's drives off (docs/physics.md §17.1). Its record is, per side, the command sent
(``T_D_cmd``), the torque the dynamometer's drive reports (``T_D``, + braking) and the shaft
speed sensor (``omega_meas``): those are what the report plots, decimated (extremes kept),
with each one's peak magnitude over the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.reports.columns import iter_columns
from server.reports.decimate import MinMaxBuckets
from server.reports.record import RunRecord
from server.reports.series import XY

EXPERIMENT_COLUMNS = (
    "t_s",
    "T_D_cmd_l_Nm",
    "T_D_cmd_r_Nm",
    "T_D_l_Nm",
    "T_D_r_Nm",
    "omega_meas_l_rad_s",
    "omega_meas_r_rad_s",
)


@dataclass(frozen=True)
class ExperimentSeries:
    """Decimated curves of an open-loop experiment's run, each ``(t_s, values)`` in time
    order: torques in N m (the dynamometer's sign: + braking), speeds in rad/s; and per
    curve its largest magnitude over every sample (NaN when it has none)."""

    samples: int
    command_left_nm: XY
    command_right_nm: XY
    reported_left_nm: XY
    reported_right_nm: XY
    speed_left_rad_s: XY
    speed_right_rad_s: XY
    peak_abs: tuple[float, float, float, float, float, float]
    """|command| left, right, |reported| left, right, |speed| left, right."""


def collect_experiment(record: RunRecord, max_buckets: int = 1000) -> ExperimentSeries:
    """One pass over ``record.chunks``: the experiment's curves and their peaks."""
    curves = MinMaxBuckets(len(EXPERIMENT_COLUMNS) - 1, max_buckets)
    peak = np.full(len(EXPERIMENT_COLUMNS) - 1, np.nan)
    for block in iter_columns(record.chunks, record.columns, EXPERIMENT_COLUMNS):
        values = block[:, 1:]
        curves.add(block[:, 0], values)
        finite = np.isfinite(values)
        if finite.any():
            block_peak = np.max(np.where(finite, np.abs(values), -np.inf), axis=0)
            block_peak[~finite.any(axis=0)] = np.nan
            peak = np.fmax(peak, block_peak)
    c = curves.result()
    peaks = tuple(float(v) for v in peak)
    return ExperimentSeries(
        samples=curves.samples,
        command_left_nm=c[0],
        command_right_nm=c[1],
        reported_left_nm=c[2],
        reported_right_nm=c[3],
        speed_left_rad_s=c[4],
        speed_right_rad_s=c[5],
        peak_abs=(peaks[0], peaks[1], peaks[2], peaks[3], peaks[4], peaks[5]),
    )
