"""The compiled sample loop of the batch simulator.

Per sample k (time t_k), in the order a real bench sees it:

1. the test object applies its drive demand of sample k (``hardware.hw_sense``): the PI
   driver on the target speed, or a replayed torque, which is the shaft torque from t_k on;
2. the sensors read the shafts at t_k (noise, encoder, the resolution of their CAN signals)
   and their readings pass the measurement delay;
3. ``controller_step`` turns them into dynamometer commands T_D* (at the resolution of the
   command's CAN signal);
4. the row is recorded; the divergence monitor looks at it;
5. the commands pass the command delay and both shafts advance to t_{k+1} with the inputs
   held (``hardware.hw_actuate``).

The real-time worker's ``sim`` backend runs steps 1-2 and 5 in its hardware thread and step
3 in the control loop, with CAN frames in between: the same functions.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.control.course import course_lookup, sprocket_target_rad_s
from controller.control.records import Record
from controller.control.step import controller_step
from controller.data.course_run import K_S
from controller.data.signals import DEMAND_SPEED, DEMAND_TORQUE, R_COMMAND, R_DEMAND, quantise
from controller.jit import jit
from controller.physics.plant import DRIVE_TORQUE, DYNO_TORQUE, OMEGA
from controller.sim.hardware import hw_actuate, hw_sense

FloatArray = npt.NDArray[np.float64]

# Columns of the raw per-sample output of the loop (see ``controller.data.rundata``).
C_T, C_SLOPE, C_VTARGET, C_OMEGA_REF = 0, 1, 2, 3
C_OMEGA_ACT = 4  # +side
C_OMEGA_MEAS = 6  # +side
C_TD = 8  # +side
C_TD_MEAS = 10  # +side
C_TDYN_CMD = 12  # +side
C_TDYN = 14  # +side
C_OMEGA_REF_SIDE = 16  # +side
C_V_HULL, C_S_HULL = 18, 19
C_SLIP = 20  # +side
C_THRUST = 22  # +side
C_TERRAIN = 24
C_CURVATURE = 25
N_RAW = 26


STATUS_RUNNING, STATUS_DONE, STATUS_UNSTABLE = 0, 1, 2
"""Done: the cycle's samples are over, or a course's end is reached."""

# Loop-carried scalars of the divergence monitor
L_ACTIVITY = 0  # +side: running mean of |T_D*[k] - T_D*[k-1]| (N m)
L_PREV_CMD = 2  # +side
N_LOOP = 4


@jit
def run_samples(
    k0: int,
    k1: int,
    h: float,
    t_s: FloatArray,
    slope_rad: FloatArray,
    target_rad_s: FloatArray,
    replay_nm: FloatArray,
    replay: bool,
    noise_nm: FloatArray,
    cs: Record,
    cp: Record,
    x: FloatArray,
    hw: FloatArray,
    driver: FloatArray,
    meas_ring: FloatArray,
    cmd_ring: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
    plant_scalars: FloatArray,
    plant_flags: npt.NDArray[np.bool_],
    substeps: int,
    resolution: FloatArray,
    encoder_ppr: int,
    loop: FloatArray,
    divergence: FloatArray,
    out: FloatArray,
    course: FloatArray,
    tread_m: float,
) -> tuple[int, int]:
    """Simulate samples ``k0 <= k < k1`` with sample time ``h``; rows go to ``out[k - k0]``.

    ``t_s`` is the whole cycle's time; ``slope_rad``, ``target_rad_s`` (n, 2), ``replay_nm`` (n, 2)
    and ``noise_nm`` (n, 2) hold this chunk only (index ``k - k0``). The hardware arrays are
    those of ``hardware.SimHardware``. ``divergence`` = [speed error limit rad/s, activity
    limit N m, activity time constant s]. ``course`` (rows of ``K_*``, or none): a course,
    looked up at the hull's distance every sample instead of the chunk's slope and target
    (``tread_m`` for its curvature); the run is done when the hull reaches its last row.
    Returns (samples done, status).
    """
    mode = np.empty(2, dtype=np.int64)
    value = np.empty(2)
    now = np.empty(4)
    seen = np.empty(4)
    on_course = course.shape[0] > 0
    cursor = 0
    looked = np.empty(6)
    for k in range(k0, k1):
        j = k - k0
        row = out[j]
        slope = slope_rad[j]
        if on_course:
            if cs.s_hull_m >= course[course.shape[0] - 1, K_S]:
                return j, STATUS_DONE
            cursor = course_lookup(course, cs.s_hull_m, cursor, tread_m, looked)
            slope = looked[2]
            cs.terrain_index = int(looked[4])
            row[C_VTARGET] = looked[5]
            row[C_CURVATURE] = looked[3]
        for side in range(2):
            if replay:
                mode[side] = DEMAND_TORQUE
                value[side] = quantise(replay_nm[j, side], resolution[R_DEMAND])
            else:
                mode[side] = DEMAND_SPEED
                target = looked[side] if on_course else target_rad_s[j, side]
                if cp.soil:  # the driver holds the target on the hull (VehicleState)
                    target = sprocket_target_rad_s(target, cs.slip[side], cs.thrust_n[side])
                value[side] = quantise(target, resolution[R_DEMAND])
        hw_sense(
            k,
            mode,
            value,
            noise_nm[j, 0],
            noise_nm[j, 1],
            x,
            hw,
            driver,
            meas_ring,
            resolution,
            encoder_ppr,
            h,
            plant_flags,
            now,
            seen,
        )
        row[C_T] = t_s[k]
        row[C_SLOPE] = slope * 180.0 / math.pi
        row[C_OMEGA_REF] = cs.omega_ref_rad_s
        ref_l, ref_r = cs.omega_ref_side_rad_s[0], cs.omega_ref_side_rad_s[1]
        row[C_OMEGA_REF_SIDE] = ref_l
        row[C_OMEGA_REF_SIDE + 1] = ref_r
        row[C_V_HULL] = cs.v_hull_m_s * 3.6
        row[C_S_HULL] = cs.s_hull_m
        row[C_TERRAIN] = cp.terrain_code[cs.terrain_index]
        cmd_l, cmd_r = controller_step(cs, cp, seen[0], seen[1], seen[2], seen[3], slope, h)
        cmd_l = quantise(cmd_l, resolution[R_COMMAND])
        cmd_r = quantise(cmd_r, resolution[R_COMMAND])
        for side in range(2):
            row[C_OMEGA_ACT + side] = x[side, OMEGA]
            row[C_OMEGA_MEAS + side] = now[2 + side]
            row[C_TD + side] = x[side, DRIVE_TORQUE]
            row[C_TD_MEAS + side] = now[side]
            row[C_TDYN + side] = x[side, DYNO_TORQUE]
            row[C_SLIP + side] = cs.slip[side]
            row[C_THRUST + side] = cs.thrust_n[side]
        row[C_TDYN_CMD] = cmd_l
        row[C_TDYN_CMD + 1] = cmd_r
        hw_actuate(
            k, cmd_l, cmd_r, x, hw, cmd_ring, phi, gamma, plant_scalars, plant_flags, substeps
        )
        # divergence monitor: runaway speed error, or a torque command that chatters
        for side in range(2):
            cmd = cmd_l if side == 0 else cmd_r
            a = loop[L_ACTIVITY + side]
            a += (abs(cmd - loop[L_PREV_CMD + side]) - a) * h / divergence[2]
            loop[L_ACTIVITY + side] = a
            loop[L_PREV_CMD + side] = cmd
            err = abs(row[C_OMEGA_ACT + side] - (ref_l if side == 0 else ref_r))
            if not (err <= divergence[0]) or not (a <= divergence[1]):
                return j + 1, STATUS_UNSTABLE
    return k1 - k0, STATUS_RUNNING
