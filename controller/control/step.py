"""The controller step: measurements in, dynamometer torque commands out.

This is the one function the real-time worker calls every sample (2 ms) and the batch
simulator calls in its loop, so what the tests check is what runs on the bench. It is pure:
the caller owns the state record, the clock and the I/O.

Reference model, eqs. (19)-(20), docs/physics.md §4.1-§4.2: for straight-line running one
reference speed omega_r is driven by the sum of both measured drive torques,

    J_total d(omega_r)/dt = T_d^l + T_d^r - T_R(omega_r, theta)

integrated with forward Euler, omega_r[k+1] = omega_r[k] + dt alpha_r[k]; each side gets
J_e,side = delta_side J_total and T_R,side = delta_side T_R, so alpha_r is common to both.
In a turn (``p.steer``, docs/physics.md §16) each side has its own reference speed, from the
coupled model J [alpha_l, alpha_r] = [T_d^l - T_L,l, T_d^r - T_L,r]; a straight line gives
the same as above. On soft soil (``p.soil``, docs/physics.md §18.7) the hull and each side are
states of their own, in a turn with the hull's yaw rate too (§18.11).

Speed tracking with feedforward compensation (Fig. 6 and 8; docs/physics.md §8.2)::

    T_D* = T_d,meas - J_t alpha_r - B omega_r + C(z)[omega_t - omega_r]

with alpha_r from the reference model itself (no numerical differentiation). The tracking
error e = omega_t - omega_r then obeys (J_t s + B + C(s)) e = 0 for any vehicle inertia.
``speed-tracking-paper`` (docs/physics.md §8.6) drops the T_d,meas term: that is eq. (17)
with G_comp = [C G_t / (1 + C G_t)]^-1 worked out, C(s)(omega_t - omega_r*) with
omega_r* = G_comp omega_r = omega_r + (J_t s + B) omega_r / C(s); the drive torque is then a
disturbance that C alone must reject.

Inverse mechanical dynamics, eq. (16), derivative form (docs/physics.md §8.7), with
G_r^-1 = J_e,side s and G_t^-1 = J_t s + B and T_n assumed zero (the controller does not
know it)::

    T_D* = (J_e,side - J_t) (omega_t[k] - omega_t[k-1]) / dt - B omega_t + delta T_R(omega_t)

Every command is limited to the dynamometer rating, |T_D*| <= min(T_max, P_max / |omega|),
with conditional-integration anti-windup. Signs: T_D is positive when it brakes.
"""

from __future__ import annotations

import math

from controller.control.records import LAW_IMD, LAW_SPEED_TRACKING, Record
from controller.control.soil_model import soil_reference, soil_turn_reference
from controller.jit import jit
from controller.physics.plant import COULOMB_SPEED_RAD_S
from controller.physics.road_load import road_load_torque_nm
from controller.physics.steering import side_load_torques_nm
from controller.pid import clamp, filtered_derivative, integrate_unless_winding_up


@jit
def command_limit_nm(p: Record, omega_rad_s: float) -> float:
    """Largest |T_D*| the dynamometer may be asked for at ``omega_rad_s``: torque and power."""
    limit: float = p.torque_limit_nm
    speed = abs(omega_rad_s)
    if speed * limit > p.power_limit_w:
        limit = p.power_limit_w / speed
    return limit


@jit
def vehicle_road_load_nm(p: Record, omega_rad_s: float, slope_rad: float) -> float:
    """T_R (N m) of the whole emulated vehicle at drive-wheel speed ``omega_rad_s``, eq. (2)."""
    return road_load_torque_nm(
        omega_rad_s,
        slope_rad,
        p.mass_kg,
        p.radius_m,
        p.rolling_resistance,
        p.drag_area_m2,
        p.air_density_kg_m3,
        p.gravity_m_s2,
        p.sign_speed_m_s,
        p.road_linear_n_s_m,
    )


TORQUE_RATE_GAIN = 0.2
"""First-order filter gain (per sample) of the drive torque's change per sample: a time
constant of about 4 samples (8 ms at 500 Hz), against the torque sensor's noise."""


@jit
def _torque_trend(s: Record, p: Record, torque_l_nm: float, torque_r_nm: float) -> None:
    """The drive torque readings' filtered change per sample, where a lead is known."""
    for side in range(2):
        torque = torque_l_nm if side == 0 else torque_r_nm
        if p.lead_samples[side] > 0.0:
            change = torque - s.prev_torque_nm[side]
            s.torque_rate_nm[side] += TORQUE_RATE_GAIN * (change - s.torque_rate_nm[side])
        s.prev_torque_nm[side] = torque


@jit
def _tracking_side(
    s: Record,
    p: Record,
    side: int,
    torque_meas_nm: float,
    omega_meas_rad_s: float,
    alpha_ref_rad_s2: float,
    dt_s: float,
) -> float:
    omega_ref = s.omega_ref_side_rad_s[side]
    error = omega_meas_rad_s - omega_ref
    derivative = 0.0
    if p.kd > 0.0:
        derivative = filtered_derivative(
            s.derivative_nm[side],
            error,
            s.prev_error_rad_s[side],
            p.kd,
            p.derivative_filter_s,
            dt_s,
        )
    # the bench's own losses as the model has them (docs/physics.md §8.2, §17)
    feedforward = (
        -p.j_bench_kg_m2[side] * alpha_ref_rad_s2
        - p.damping_nm_s_rad[side] * omega_ref
        - p.coulomb_nm[side] * math.tanh(omega_ref / COULOMB_SPEED_RAD_S)
    )
    if p.law == LAW_SPEED_TRACKING:
        # the drive torque when the command takes effect: the reading, and where a delay is
        # known its filtered trend over the lead (docs/physics.md §17.3)
        feedforward += torque_meas_nm + p.lead_samples[side] * s.torque_rate_nm[side]
    integral = s.integral_nm[side]
    unsaturated = feedforward + p.kp * error + integral + derivative
    command = clamp(unsaturated, command_limit_nm(p, omega_meas_rad_s))
    s.integral_nm[side] = integrate_unless_winding_up(
        integral, p.ki, error, dt_s, unsaturated, command
    )
    s.derivative_nm[side] = derivative
    s.prev_error_rad_s[side] = error
    s.saturated[side] = 1.0 if command != unsaturated else 0.0
    return command


@jit
def _imd_side(
    s: Record, p: Record, side: int, omega_meas_rad_s: float, slope_rad: float, dt_s: float
) -> float:
    delta = p.delta[side]
    j_side = delta * p.j_total_kg_m2
    accel = (omega_meas_rad_s - s.prev_omega_rad_s[side]) / dt_s
    unsaturated = (
        (j_side - p.j_bench_kg_m2[side]) * accel
        - p.damping_nm_s_rad[side] * omega_meas_rad_s
        - p.coulomb_nm[side] * math.tanh(omega_meas_rad_s / COULOMB_SPEED_RAD_S)
        + delta * vehicle_road_load_nm(p, omega_meas_rad_s, slope_rad)
    )
    command = clamp(unsaturated, command_limit_nm(p, omega_meas_rad_s))
    s.saturated[side] = 1.0 if command != unsaturated else 0.0
    return command


@jit
def _side_loads(
    p: Record, omega_l_rad_s: float, omega_r_rad_s: float, slope_rad: float
) -> tuple[float, float]:
    """The emulated vehicle's side loads (T_L,l, T_L,r) in N m at these sprocket speeds
    (docs/physics.md §16.2), with the profile's steering as ``p`` has it."""
    return side_load_torques_nm(
        omega_l_rad_s,
        omega_r_rad_s,
        slope_rad,
        p.mass_kg,
        p.radius_m,
        p.rolling_resistance,
        p.drag_area_m2,
        p.air_density_kg_m3,
        p.gravity_m_s2,
        p.sign_speed_m_s,
        p.tread_m,
        p.contact_length_m,
        p.lateral_resistance_max,
        p.high_speed != 0,
        p.road_linear_n_s_m,
    )


@jit
def _imd_turning(
    s: Record,
    p: Record,
    omega_l_rad_s: float,
    omega_r_rad_s: float,
    slope_rad: float,
    dt_s: float,
) -> tuple[float, float]:
    """IMD (eq. 16) per side in a turn, with the cross-coupling of the 2 x 2 inertia:
    T_D*,j = (J alpha)_j - J_t alpha_j - B omega_j + T_L,j(omega_l, omega_r) with the
    measured speeds and their backward differences (docs/physics.md §16.8)."""
    accel_l = (omega_l_rad_s - s.prev_omega_rad_s[0]) / dt_s
    accel_r = (omega_r_rad_s - s.prev_omega_rad_s[1]) / dt_s
    load_l, load_r = _side_loads(p, omega_l_rad_s, omega_r_rad_s, slope_rad)
    own, cross, j_t, b = p.j_own_kg_m2, p.j_cross_kg_m2, p.j_bench_kg_m2, p.damping_nm_s_rad
    c = p.coulomb_nm
    un_l = (own - j_t[0]) * accel_l + cross * accel_r - b[0] * omega_l_rad_s + load_l
    un_r = cross * accel_l + (own - j_t[1]) * accel_r - b[1] * omega_r_rad_s + load_r
    un_l -= c[0] * math.tanh(omega_l_rad_s / COULOMB_SPEED_RAD_S)
    un_r -= c[1] * math.tanh(omega_r_rad_s / COULOMB_SPEED_RAD_S)
    cmd_l = clamp(un_l, command_limit_nm(p, omega_l_rad_s))
    cmd_r = clamp(un_r, command_limit_nm(p, omega_r_rad_s))
    s.saturated[0] = 1.0 if cmd_l != un_l else 0.0
    s.saturated[1] = 1.0 if cmd_r != un_r else 0.0
    return cmd_l, cmd_r


@jit
def controller_step(
    s: Record,
    p: Record,
    torque_meas_l_nm: float,
    torque_meas_r_nm: float,
    omega_meas_l_rad_s: float,
    omega_meas_r_rad_s: float,
    slope_rad: float,
    dt_s: float,
) -> tuple[float, float]:
    """One control sample. Returns the dynamometer torque commands (T_D*_l, T_D*_r) in N m.

    ``s`` is a ``CONTROLLER_STATE_DTYPE`` record (updated in place), ``p`` a
    ``CONTROLLER_PARAMS_DTYPE`` record; torques are the torque-sensor readings (N m), speeds
    the speed-sensor readings (rad/s), ``dt_s`` the true time since the previous step (s).
    """
    _torque_trend(s, p, torque_meas_l_nm, torque_meas_r_nm)
    if p.soil and p.steer:
        alpha_l, alpha_r = soil_turn_reference(
            s, p, torque_meas_l_nm, torque_meas_r_nm, slope_rad, dt_s
        )
    elif p.soil:
        alpha_l, alpha_r = soil_reference(s, p, torque_meas_l_nm, torque_meas_r_nm, slope_rad, dt_s)
    elif p.steer:
        alpha_l, alpha_r = _coupled_reference(s, p, torque_meas_l_nm, torque_meas_r_nm, slope_rad)
    else:
        road_load = vehicle_road_load_nm(p, s.omega_ref_rad_s, slope_rad)
        alpha_l = alpha_r = (torque_meas_l_nm + torque_meas_r_nm - road_load) / p.j_total_kg_m2
        s.road_load_nm = road_load
        s.omega_ref_side_rad_s[0] = s.omega_ref_side_rad_s[1] = s.omega_ref_rad_s
    if p.law == LAW_IMD and p.steer:
        cmd_l, cmd_r = _imd_turning(s, p, omega_meas_l_rad_s, omega_meas_r_rad_s, slope_rad, dt_s)
    elif p.law == LAW_IMD:
        cmd_l = _imd_side(s, p, 0, omega_meas_l_rad_s, slope_rad, dt_s)
        cmd_r = _imd_side(s, p, 1, omega_meas_r_rad_s, slope_rad, dt_s)
    else:
        cmd_l = _tracking_side(s, p, 0, torque_meas_l_nm, omega_meas_l_rad_s, alpha_l, dt_s)
        cmd_r = _tracking_side(s, p, 1, torque_meas_r_nm, omega_meas_r_rad_s, alpha_r, dt_s)
    s.prev_omega_rad_s[0] = omega_meas_l_rad_s
    s.prev_omega_rad_s[1] = omega_meas_r_rad_s
    s.alpha_ref_side_rad_s2[0] = alpha_l
    s.alpha_ref_side_rad_s2[1] = alpha_r
    if p.steer or p.soil:
        s.omega_ref_side_rad_s[0] += alpha_l * dt_s
        s.omega_ref_side_rad_s[1] += alpha_r * dt_s
        s.alpha_ref_rad_s2 = 0.5 * (alpha_l + alpha_r)
        s.omega_ref_rad_s = 0.5 * (s.omega_ref_side_rad_s[0] + s.omega_ref_side_rad_s[1])
    else:
        s.alpha_ref_rad_s2 = alpha_l
        s.omega_ref_rad_s = s.omega_ref_rad_s + alpha_l * dt_s
        s.omega_ref_side_rad_s[0] = s.omega_ref_side_rad_s[1] = s.omega_ref_rad_s
    if not p.soil:
        _rigid_hull(s, p, dt_s)
    s.command_nm[0] = cmd_l
    s.command_nm[1] = cmd_r
    return cmd_l, cmd_r


@jit
def _rigid_hull(s: Record, p: Record, dt_s: float) -> None:
    """The hull on hard ground (no slip): v = omega_ref R, its distance by the trapezoid rule,
    each side's thrust its share of the road load as a force (in a turn, the side loads)."""
    v = s.omega_ref_rad_s * p.radius_m
    s.s_hull_m += 0.5 * (s.v_hull_m_s + v) * dt_s
    s.v_hull_m_s = v
    if not p.steer:
        s.thrust_n[0] = p.delta[0] * s.road_load_nm / p.radius_m
        s.thrust_n[1] = p.delta[1] * s.road_load_nm / p.radius_m


@jit
def _coupled_reference(
    s: Record, p: Record, torque_l_nm: float, torque_r_nm: float, slope_rad: float
) -> tuple[float, float]:
    """The two sides' reference accelerations (rad/s^2) in a turn: J [alpha_l, alpha_r] =
    [T_l - T_L,l, T_r - T_L,r] with the 2 x 2 inertia (docs/physics.md §16.1-§16.2)."""
    load_l, load_r = _side_loads(p, s.omega_ref_side_rad_s[0], s.omega_ref_side_rad_s[1], slope_rad)
    s.road_load_nm = load_l + load_r
    s.thrust_n[0] = load_l / p.radius_m
    s.thrust_n[1] = load_r / p.radius_m
    net_l, net_r = torque_l_nm - load_l, torque_r_nm - load_r
    own, cross = p.j_own_kg_m2, p.j_cross_kg_m2
    det = own * own - cross * cross
    return (own * net_l - cross * net_r) / det, (own * net_r - cross * net_l) / det
