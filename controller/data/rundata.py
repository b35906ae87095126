"""Run data: the per-sample record of a run (batch simulation, and later the bench).

One row per sample at the bench rate; SI units in the column names. This is the layout of
``ddtv simulate --out`` CSV files (a public format, documented in the README):

``t_s, slope_deg, v_target_kmh, omega_ref_rad_s, omega_act_l_rad_s, omega_act_r_rad_s,
omega_meas_l_rad_s, omega_meas_r_rad_s, T_d_l_Nm, T_d_r_Nm, T_d_meas_l_Nm, T_d_meas_r_Nm,
T_D_cmd_l_Nm, T_D_cmd_r_Nm, T_D_l_Nm, T_D_r_Nm, T_ref_total_Nm, T_act_total_Nm, mu_pct,
curvature_1_m, omega_ref_l_rad_s, omega_ref_r_rad_s, T_ref_l_Nm, T_ref_r_Nm, T_act_l_Nm,
T_act_r_Nm, mu_l_pct, mu_r_pct, v_vehicle_kmh, s_m, slip_l, slip_r, thrust_l_N, thrust_r_N,
terrain`` (``SIM_COLUMNS``: ``RUN_COLUMNS`` then ``VEHICLE_COLUMNS``)

``omega_ref``: reference-model speed (eq. 19; in a turn the mean of the two sides'
``omega_ref_l``/``omega_ref_r``, docs/physics.md §16.5; equal to it in a straight line);
``curvature_1_m``: the cycle's path curvature (0 for a straight cycle, NaN for a replay or
after the cycle); ``omega_act``: bench speed (true);
``omega_meas``: speed-sensor reading; ``T_d``: drive torque per side (true); ``T_d_meas``:
torque-sensor reading; ``T_D_cmd``: dynamometer command; ``T_D``: dynamometer torque
(positive braking); ``T_ref_total`` and ``T_act_total``: eqs. (24)-(25) from the sensor
readings; ``mu_pct``: eq. (26), NaN where |T_ref| is below the exclusion threshold;
``T_ref_l``/``T_ref_r``, ``T_act_l``/``T_act_r`` and ``mu_l``/``mu_r``: the same per side
(docs/physics.md §16.6; a side's exclusion threshold is half the vehicle's);
``v_target_kmh``: NaN for a drive-torque replay.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

RUN_COLUMNS = (
    "t_s",
    "slope_deg",
    "v_target_kmh",
    "omega_ref_rad_s",
    "omega_act_l_rad_s",
    "omega_act_r_rad_s",
    "omega_meas_l_rad_s",
    "omega_meas_r_rad_s",
    "T_d_l_Nm",
    "T_d_r_Nm",
    "T_d_meas_l_Nm",
    "T_d_meas_r_Nm",
    "T_D_cmd_l_Nm",
    "T_D_cmd_r_Nm",
    "T_D_l_Nm",
    "T_D_r_Nm",
    "T_ref_total_Nm",
    "T_act_total_Nm",
    "mu_pct",
    "curvature_1_m",
    "omega_ref_l_rad_s",
    "omega_ref_r_rad_s",
    "T_ref_l_Nm",
    "T_ref_r_Nm",
    "T_act_l_Nm",
    "T_act_r_Nm",
    "mu_l_pct",
    "mu_r_pct",
)
VEHICLE_COLUMNS = (
    "v_vehicle_kmh",
    "s_m",
    "slip_l",
    "slip_r",
    "thrust_l_N",
    "thrust_r_N",
    "terrain",
)
"""The emulated vehicle's state (docs/physics.md §18), after every other column of a run:
the hull's speed (km/h) and distance travelled (m), each track's slip (0..1, TERRAIN.md
§2) and the thrust the ground gives it (N), and the code of the terrain in force
(``controller.data.terrain``: ``hard`` 0 ... ``snow`` 5, file terrains from 100). On hard
ground the slips are 0, the hull speed is omega_ref R and each side's thrust is its share
of the road load as a force at the track (T_R / (2 R); in a turn the side loads / R)."""
SIM_COLUMNS = RUN_COLUMNS + VEHICLE_COLUMNS
"""Columns of a batch simulation row (``ddtv simulate --out``) and of the analysis' rows."""
COL = {name: i for i, name in enumerate(SIM_COLUMNS)}
"""Column index by name, in a row of ``SIM_COLUMNS`` (``RUN_COLUMNS`` first)."""

EXTRA_COLUMNS = (
    "k",
    "run_state",
    "drive_status_l",
    "drive_status_r",
    "omega_drive_l_rad_s",
    "omega_drive_r_rad_s",
)
"""Columns after ``RUN_COLUMNS`` in a worker's run file: sample index (negative in a
spin-up), run state (the heartbeat's value table: 1 running, 2 stopping, 3 e-stop, 5
spin-up, 0 safe), drives' status, and the shaft speed each drive reports
(``DriveFeedback.ActualSpeed``, rad/s: its own encoder, a reference independent of the speed
sensors; in a batch simulation the true speed)."""
RUN_FILE_COLUMNS = RUN_COLUMNS + EXTRA_COLUMNS + VEHICLE_COLUMNS
"""Columns of a worker's ``run.csv``, of its telemetry and of a run stored by the server
(the vehicle columns last, so the older columns keep their indices: a run stored before
them has the first 34 only)."""
FILE_COL = {name: i for i, name in enumerate(RUN_FILE_COLUMNS)}
"""Column index by name, in a row of ``RUN_FILE_COLUMNS``."""
_VEHICLE_AT = len(RUN_COLUMNS) + len(EXTRA_COLUMNS)


def analysis_rows(file_rows: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rows of ``RUN_FILE_COLUMNS`` as the analysis takes them (``SIM_COLUMNS``)."""
    return np.concatenate(
        [file_rows[:, : len(RUN_COLUMNS)], file_rows[:, _VEHICLE_AT : _VEHICLE_AT + 7]], axis=1
    )


def file_rows_of(sim_rows: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rows of ``SIM_COLUMNS`` in the run file's layout (the ``EXTRA_COLUMNS`` left NaN)."""
    out = np.full((sim_rows.shape[0], len(RUN_FILE_COLUMNS)), np.nan)
    out[:, : len(RUN_COLUMNS)] = sim_rows[:, : len(RUN_COLUMNS)]
    out[:, _VEHICLE_AT:] = sim_rows[:, len(RUN_COLUMNS) :]
    return out
