"""The compiled sample loop of the batch simulator.

Per sample k (time t_k), in the order a real bench sees it:

1. the test object sets its drive-torque demand: PI driver on the target speed, or replay
   (a replayed torque, or a motor without lag, is the shaft torque from t_k on);
2. sensors read the plant at t_k: torque sensor = T_d + noise, speed = encoder or ideal;
3. the readings pass the measurement delay (whole samples);
4. ``controller_step`` turns them into dynamometer commands T_D*;
5. the commands pass the command delay (whole samples, CAN and computation);
6. the row is recorded; the divergence monitor looks at it;
7. both plant sides advance to t_{k+1} with the inputs held (zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.control.records import Record
from controller.control.step import controller_step
from controller.jit import jit
from controller.physics.drive import drive_torque_limit_nm, driver_step
from controller.physics.plant import DRIVE_TORQUE, DYNO_TORQUE, OMEGA, THETA, plant_advance
from controller.physics.sensors import encoder_count, encoder_speed_rad_s

FloatArray = npt.NDArray[np.float64]

# Columns of the raw per-sample output of the loop (see run.SIM_COLUMNS for names).
C_T, C_SLOPE, C_VTARGET, C_OMEGA_REF = 0, 1, 2, 3
C_OMEGA_ACT = 4  # +side
C_OMEGA_MEAS = 6  # +side
C_TD = 8  # +side
C_TD_MEAS = 10  # +side
C_TDYN_CMD = 12  # +side
C_TDYN = 14  # +side
N_RAW = 16

STATUS_RUNNING, STATUS_DONE, STATUS_UNSTABLE = 0, 1, 2

# Loop-carried scalars, kept in one float array so a run can stop and resume between chunks.
L_ACTIVITY = 0  # +side: running mean of |T_D*[k] - T_D*[k-1]| (N m)
L_PREV_CMD = 2  # +side
L_PREV_COUNT = 4  # +side: encoder counts at the previous sample
L_DRIVER_INT = 6  # +side: driver PI integral (N m)
N_LOOP = 8


@jit
def run_samples(
    k0: int,
    k1: int,
    t_s: FloatArray,
    slope_rad: FloatArray,
    target_rad_s: FloatArray,
    replay_nm: FloatArray,
    replay: bool,
    noise_nm: FloatArray,
    cs: Record,
    cp: Record,
    x: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
    plant_scalars: FloatArray,
    plant_flags: npt.NDArray[np.bool_],
    substeps: int,
    meas_ring: FloatArray,
    cmd_ring: FloatArray,
    loop: FloatArray,
    driver: FloatArray,
    encoder_ppr: int,
    divergence: FloatArray,
    out: FloatArray,
) -> tuple[int, int]:
    """Simulate samples ``k0 <= k < k1``; rows go to ``out[k - k0]``.

    ``t_s`` is the whole cycle's time; ``slope_rad``, ``target_rad_s`` and ``replay_nm``
    (n, 2) hold this chunk only (index ``k - k0``), so a long run needs no full-length copy.

    ``x`` (2, 4) is the plant state per side; ``phi``/``gamma`` (2, 4, 4)/(2, 4, 3) its
    discretisation; ``plant_scalars`` (2, 2) Coulomb friction and dynamometer torque limit;
    ``plant_flags`` (2, 2) instant dynamometer / instant motor; ``meas_ring`` (M+1, 4) and
    ``cmd_ring`` (D+1, 2) the delay lines; ``driver`` = [kp, ki, motor torque limit, motor
    power limit, reducer ratio]; ``divergence`` = [speed error limit rad/s, activity limit
    N m, activity time constant s]. Returns (samples done, status).
    """
    n_meas = meas_ring.shape[0]
    n_cmd = cmd_ring.shape[0]
    meas = np.empty(4)
    demand = np.empty(2)
    for k in range(k0, k1):
        h = t_s[k + 1] - t_s[k] if k + 1 < t_s.shape[0] else t_s[k] - t_s[k - 1]
        row = out[k - k0]
        # 1. test object
        for side in range(2):
            if replay:
                demand[side] = replay_nm[k - k0, side]
            else:
                limit = drive_torque_limit_nm(x[side, OMEGA], driver[2], driver[3], driver[4])
                demand[side], loop[L_DRIVER_INT + side] = driver_step(
                    loop[L_DRIVER_INT + side],
                    target_rad_s[k - k0],
                    x[side, OMEGA],
                    driver[0],
                    driver[1],
                    limit,
                    h,
                )
            if plant_flags[side, 1]:
                x[side, DRIVE_TORQUE] = demand[side]
        # 2. sensors
        for side in range(2):
            meas[side] = x[side, DRIVE_TORQUE] + noise_nm[k - k0, side]
            if encoder_ppr > 0:
                count = encoder_count(x[side, THETA], encoder_ppr)
                meas[2 + side] = encoder_speed_rad_s(
                    count, loop[L_PREV_COUNT + side], encoder_ppr, h
                )
                loop[L_PREV_COUNT + side] = count
            else:
                meas[2 + side] = x[side, OMEGA]
        # 3. measurement delay
        w = k % n_meas
        for i in range(4):
            meas_ring[w, i] = meas[i]
        r = (k + 1) % n_meas
        row[C_T] = t_s[k]
        row[C_SLOPE] = slope_rad[k - k0] * 180.0 / math.pi
        row[C_OMEGA_REF] = cs.omega_ref_rad_s
        # 4. controller
        cmd_l, cmd_r = controller_step(
            cs,
            cp,
            meas_ring[r, 0],
            meas_ring[r, 1],
            meas_ring[r, 2],
            meas_ring[r, 3],
            slope_rad[k - k0],
            h,
        )
        # 5. command delay
        wc = k % n_cmd
        cmd_ring[wc, 0] = cmd_l
        cmd_ring[wc, 1] = cmd_r
        rc = (k + 1) % n_cmd
        for side in range(2):
            # 6. record
            row[C_OMEGA_ACT + side] = x[side, OMEGA]
            row[C_OMEGA_MEAS + side] = meas[2 + side]
            row[C_TD + side] = x[side, DRIVE_TORQUE]
            row[C_TD_MEAS + side] = meas[side]
            row[C_TDYN_CMD + side] = cmd_l if side == 0 else cmd_r
            row[C_TDYN + side] = x[side, DYNO_TORQUE]
            # 7. plant
            plant_advance(
                x[side],
                phi[side],
                gamma[side],
                cmd_ring[rc, side],
                demand[side],
                plant_scalars[side, 0],
                plant_scalars[side, 1],
                substeps,
                plant_flags[side, 0],
                plant_flags[side, 1],
            )
        # divergence monitor: runaway speed error, or a torque command that chatters
        for side in range(2):
            cmd = cmd_l if side == 0 else cmd_r
            a = loop[L_ACTIVITY + side]
            a += (abs(cmd - loop[L_PREV_CMD + side]) - a) * h / divergence[2]
            loop[L_ACTIVITY + side] = a
            loop[L_PREV_CMD + side] = cmd
            err = abs(row[C_OMEGA_ACT + side] - row[C_OMEGA_REF])
            if not (err <= divergence[0]) or not (a <= divergence[1]):
                return k + 1 - k0, STATUS_UNSTABLE
    return k1 - k0, STATUS_RUNNING
