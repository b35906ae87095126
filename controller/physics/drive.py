"""The simulated test object: a driver model and the vehicle's drive motors, eq. (18).

T_d = T_m i_wr (eq. 18). The motor torque is limited by its rating and its power,
|T_m| <= min(T_m,max, P_max / |omega_m|) with omega_m = i_wr omega; referred to the wheel,
|T_d| <= min(T_m,max i_wr, P_max / |omega|). The torque lag is part of the plant state.

The driver follows a target speed with a PI on the drive-wheel speed (the vehicle's own
speed sensor) with conditional-integration anti-windup, as in the shared reference.
"""

from __future__ import annotations

from controller.jit import jit
from controller.pid import clamp, integrate_unless_winding_up


@jit
def drive_torque_limit_nm(
    omega_rad_s: float, motor_torque_limit_nm: float, motor_power_limit_w: float, ratio: float
) -> float:
    """Largest |T_d| (N m at the wheel) the motor can give at wheel speed ``omega_rad_s``."""
    limit = motor_torque_limit_nm * ratio
    speed = abs(omega_rad_s)
    if speed * limit > motor_power_limit_w:
        limit = motor_power_limit_w / speed
    return limit


@jit
def driver_step(
    integral_nm: float,
    target_rad_s: float,
    omega_rad_s: float,
    kp: float,
    ki: float,
    limit_nm: float,
    dt_s: float,
) -> tuple[float, float]:
    """PI driver: returns (drive torque demand at the wheel in N m, new integral in N m)."""
    error = target_rad_s - omega_rad_s
    unsaturated = kp * error + integral_nm
    demand = clamp(unsaturated, limit_nm)
    return demand, integrate_unless_winding_up(integral_nm, ki, error, dt_s, unsaturated, demand)
