"""Run data: the per-sample record of a run (batch simulation, and later the bench).

One row per sample at the bench rate; SI units in the column names. This is the layout of
``ddtv simulate --out`` CSV files (a public format, documented in the README):

``t_s, slope_deg, v_target_kmh, omega_ref_rad_s, omega_act_l_rad_s, omega_act_r_rad_s,
omega_meas_l_rad_s, omega_meas_r_rad_s, T_d_l_Nm, T_d_r_Nm, T_d_meas_l_Nm, T_d_meas_r_Nm,
T_D_cmd_l_Nm, T_D_cmd_r_Nm, T_D_l_Nm, T_D_r_Nm, T_ref_total_Nm, T_act_total_Nm, mu_pct,
curvature_1_m, omega_ref_l_rad_s, omega_ref_r_rad_s, T_ref_l_Nm, T_ref_r_Nm, T_act_l_Nm,
T_act_r_Nm, mu_l_pct, mu_r_pct``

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
COL = {name: i for i, name in enumerate(RUN_COLUMNS)}
"""Column index by name."""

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
RUN_FILE_COLUMNS = RUN_COLUMNS + EXTRA_COLUMNS
"""Columns of a worker's ``run.csv``, of its telemetry and of a run stored by the server."""
