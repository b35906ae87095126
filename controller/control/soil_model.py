"""The reference model on soft soil: the hull and each drive side as states of their own,
coupled by the soil's thrust (docs/physics.md §18.1; compiled, called by ``controller_step``).

Per side i (the bench shaft) and for the hull::

    J_s domega_i/dt = T_d,i - R F_i(omega_i R, v) - R F_int,i(omega_i R)
    m dv/dt         = F_l + F_r - 2 R_c tanh(v / v_s) - m g sin(theta) - 1/2 rho C_D A v|v|

The thrust's slope near zero slip makes the sides stiff (a time constant near 1 ms for
20 t, shorter at low track speed, below the 2 ms sample), so a sample is integrated in
``SOIL_SUBSTEPS`` linearly implicit Euler steps: (I - h J) dx = h f(x), with the Jacobian's
thrust terms by central differences. J has the shape of the coupling (each side with the
hull, the hull with both sides), so the 3 x 3 system is solved by elimination.
"""

from __future__ import annotations

import math

from controller.control.records import (
    SOIL_C,
    SOIL_K,
    SOIL_KC,
    SOIL_KPHI,
    SOIL_N,
    SOIL_TAN_PHI,
    Record,
)
from controller.jit import jit
from controller.physics.soil import (
    compaction_resistance_n,
    internal_resistance_n,
    thrust_n,
    track_normal_load_n,
    track_slip,
)
from controller.physics.steering import (
    TURN_SLIDE_SPEED_M_S,
    high_speed_factor,
    low_speed_turning_moment_nm,
)

SOIL_SUBSTEPS = 8
"""Linearly implicit Euler steps per sample (0.25 ms at 500 Hz)."""
DIFF_M_S = 1e-5
"""Step of the thrust's central differences (m/s)."""


@jit
def _thrust_and_slopes(
    u_m_s: float, v_m_s: float, ceiling_n: float, length_m: float, k_m: float
) -> tuple[float, float, float]:
    """F(u, v) (N) and its partial derivatives in u and v (N s/m)."""
    f = thrust_n(u_m_s, v_m_s, ceiling_n, length_m, k_m)
    d = DIFF_M_S
    df_du = (thrust_n(u_m_s + d, v_m_s, ceiling_n, length_m, k_m)) - (
        thrust_n(u_m_s - d, v_m_s, ceiling_n, length_m, k_m)
    )
    df_dv = (thrust_n(u_m_s, v_m_s + d, ceiling_n, length_m, k_m)) - (
        thrust_n(u_m_s, v_m_s - d, ceiling_n, length_m, k_m)
    )
    return f, df_du / (2.0 * d), df_dv / (2.0 * d)


@jit
def soil_reference(
    s: Record,
    p: Record,
    torque_l_nm: float,
    torque_r_nm: float,
    slope_rad: float,
    dt_s: float,
) -> tuple[float, float]:
    """Advance the hull and both sides over ``dt_s`` with the measured drive torques; the
    sides' mean accelerations over the sample (rad/s^2). Updates the record's hull speed
    and distance, each side's slip and thrust, and the load torque R (F + F_int)."""
    soil = p.terrain_table[s.terrain_index]
    radius = p.radius_m
    mass = p.mass_kg
    j_side = p.j_side_kg_m2
    width, length = p.track_width_m, p.track_length_m
    k_m = soil[SOIL_K]
    vs = p.sign_speed_m_s
    load = track_normal_load_n(mass, slope_rad, p.gravity_m_s2)
    compaction = compaction_resistance_n(
        load, width, length, soil[SOIL_N], soil[SOIL_KC], soil[SOIL_KPHI]
    )
    ceiling = width * length * soil[SOIL_C] + load * soil[SOIL_TAN_PHI]
    grade = mass * p.gravity_m_s2 * math.sin(slope_rad)
    aero = 0.5 * p.air_density_kg_m3 * p.drag_area_m2
    f_int = p.rolling_resistance * load
    h = dt_s / SOIL_SUBSTEPS
    w0 = (s.omega_ref_side_rad_s[0], s.omega_ref_side_rad_s[1])
    w = [w0[0], w0[1]]
    v = s.v_hull_m_s
    torque = (torque_l_nm, torque_r_nm)
    thrust = [0.0, 0.0]
    distance = 0.0
    for _ in range(SOIL_SUBSTEPS):
        rhs_v = -2.0 * compaction * math.tanh(v / vs) - grade - aero * v * abs(v)
        jac_vv = -2.0 * compaction / (vs * math.cosh(v / vs) ** 2) - 2.0 * aero * abs(v)
        a = [0.0, 0.0]
        b = [0.0, 0.0]
        c = [0.0, 0.0]
        rhs = [0.0, 0.0]
        for i in range(2):
            u = w[i] * radius
            f, df_du, df_dv = _thrust_and_slopes(u, v, ceiling, length, k_m)
            thrust[i] = f
            gear = internal_resistance_n(u, load, p.rolling_resistance, vs)
            dgear_du = f_int / (vs * math.cosh(u / vs) ** 2)
            rhs[i] = (torque[i] - radius * (f + gear)) / j_side
            a[i] = -radius * radius * (df_du + dgear_du) / j_side
            b[i] = -radius * df_dv / j_side
            c[i] = df_du * radius / mass
            rhs_v += f
            jac_vv += df_dv
        rhs_v /= mass
        jac_vv /= mass
        # (I - h J) dx = h f, J = [[a_l, 0, b_l], [0, a_r, b_r], [c_l, c_r, d]]
        diag = [1.0 - h * a[0], 1.0 - h * a[1]]
        num = h * rhs_v
        den = 1.0 - h * jac_vv
        for i in range(2):
            num -= (-h * c[i]) * h * rhs[i] / diag[i]
            den -= (-h * c[i]) * (-h * b[i]) / diag[i]
        dv = num / den
        for i in range(2):
            w[i] += (h * rhs[i] + h * b[i] * dv) / diag[i]
        distance += h * (v + 0.5 * dv)
        v += dv
    s.v_hull_m_s = v
    s.s_hull_m += distance
    resisting = 0.0
    for i in range(2):
        u = w[i] * radius
        s.slip[i] = track_slip(u, v)
        s.thrust_n[i] = thrust_n(u, v, ceiling, length, k_m)
        resisting += s.thrust_n[i] + internal_resistance_n(u, load, p.rolling_resistance, vs)
    s.road_load_nm = radius * resisting
    return (w[0] - w0[0]) / dt_s, (w[1] - w0[1]) / dt_s


@jit
def _turning_moment(p: Record, v_m_s: float, yaw_rad_s: float, normal_n: float) -> float:
    """Nikitin's M_r (N m) at the hull's own motion (v, Omega), with Wong's high-speed factor
    where the profile asks for it (docs/physics.md §16.2)."""
    moment = low_speed_turning_moment_nm(
        v_m_s,
        yaw_rad_s,
        normal_n,
        p.contact_length_m,
        p.tread_m,
        p.lateral_resistance_max,
        TURN_SLIDE_SPEED_M_S,
    )
    if p.high_speed != 0:
        moment *= high_speed_factor(
            v_m_s, yaw_rad_s, p.tread_m, p.lateral_resistance_max, p.gravity_m_s2
        )
    return moment


@jit
def soil_turn_reference(
    s: Record,
    p: Record,
    torque_l_nm: float,
    torque_r_nm: float,
    slope_rad: float,
    dt_s: float,
) -> tuple[float, float]:
    """:func:`soil_reference` in a turn (docs/physics.md §18.11): the hull has a yaw rate
    Omega of its own, each track meets the ground at w_i = v -/+ Omega B / 2, and::

        J_s domega_i/dt = T_d,i - R F_i(omega_i R, w_i) - R F_int,i
        m dv/dt         = F_l + F_r - R_c (sgn w_l + sgn w_r) - m g sin(theta) - F_aero
        I dOmega/dt     = B/2 (F_r - F_l) - M_r(v, Omega) - B/2 R_c (sgn w_r - sgn w_l)

    each thrust capped by its ceiling (the soil's F_max g). The same linearly implicit Euler
    sub-steps; the 4 x 4 system is solved by eliminating the sides, then (dv, dOmega) by
    Cramer's rule."""
    soil = p.terrain_table[s.terrain_index]
    radius = p.radius_m
    mass = p.mass_kg
    yaw_inertia = p.yaw_inertia_soil_kg_m2
    j_side = p.j_side_kg_m2
    width, length = p.track_width_m, p.track_length_m
    half_tread = 0.5 * p.tread_m
    k_m = soil[SOIL_K]
    vs = p.sign_speed_m_s
    load = track_normal_load_n(mass, slope_rad, p.gravity_m_s2)
    compaction = compaction_resistance_n(
        load, width, length, soil[SOIL_N], soil[SOIL_KC], soil[SOIL_KPHI]
    )
    ceiling = width * length * soil[SOIL_C] + load * soil[SOIL_TAN_PHI]
    grade = mass * p.gravity_m_s2 * math.sin(slope_rad)
    aero = 0.5 * p.air_density_kg_m3 * p.drag_area_m2
    f_int = p.rolling_resistance * load
    d = DIFF_M_S
    dyaw = d / half_tread
    h = dt_s / SOIL_SUBSTEPS
    w0 = (s.omega_ref_side_rad_s[0], s.omega_ref_side_rad_s[1])
    w = [w0[0], w0[1]]
    v = s.v_hull_m_s
    yaw = s.yaw_rate_rad_s
    torque = (torque_l_nm, torque_r_nm)
    sign = (-1.0, 1.0)
    distance = 0.0
    for _ in range(SOIL_SUBSTEPS):
        moment = _turning_moment(p, v, yaw, 2.0 * load)
        dm_dv = (_turning_moment(p, v + d, yaw, 2.0 * load)) - (
            _turning_moment(p, v - d, yaw, 2.0 * load)
        )
        dm_dyaw = (_turning_moment(p, v, yaw + dyaw, 2.0 * load)) - (
            _turning_moment(p, v, yaw - dyaw, 2.0 * load)
        )
        rhs_v = -grade - aero * v * abs(v)
        rhs_y = -moment
        j_vv = -2.0 * aero * abs(v)
        j_vy = 0.0
        j_yv = -dm_dv / (2.0 * d)
        j_yy = -dm_dyaw / (2.0 * dyaw)
        diag = [0.0, 0.0]
        rhs = [0.0, 0.0]
        b = [0.0, 0.0]  # d f_i / dv; d f_i / dOmega = sign_i B/2 b_i
        c = [0.0, 0.0]  # d f_v / d omega_i
        k = [0.0, 0.0]  # d f_Omega / d omega_i
        for i in range(2):
            ground = v + sign[i] * half_tread * yaw
            u = w[i] * radius
            f, df_du, df_dw = _thrust_and_slopes(u, ground, ceiling, length, k_m)
            gear = internal_resistance_n(u, load, p.rolling_resistance, vs)
            dgear_du = f_int / (vs * math.cosh(u / vs) ** 2)
            rolling = compaction * math.tanh(ground / vs)
            drolling = compaction / (vs * math.cosh(ground / vs) ** 2)
            rhs[i] = (torque[i] - radius * (f + gear)) / j_side
            diag[i] = 1.0 + h * radius * radius * (df_du + dgear_du) / j_side
            b[i] = -radius * df_dw / j_side
            c[i] = df_du * radius / mass
            k[i] = sign[i] * half_tread * df_du * radius / yaw_inertia
            rhs_v += f - rolling
            rhs_y += sign[i] * half_tread * (f - rolling)
            j_vv += df_dw - drolling
            j_vy += sign[i] * half_tread * (df_dw - drolling)
            j_yv += sign[i] * half_tread * (df_dw - drolling)
            j_yy += half_tread * half_tread * (df_dw - drolling)
        rhs_v /= mass
        j_vv /= mass
        j_vy /= mass
        rhs_y /= yaw_inertia
        j_yv /= yaw_inertia
        j_yy /= yaw_inertia
        # (I - h J) dx = h f, the sides eliminated: domega_i = h (f_i + b_i dv + e_i dOmega)
        # / diag_i, e_i = sign_i B/2 b_i; then a 2 x 2 system in (dv, dOmega)
        a11 = 1.0 - h * j_vv
        a12 = -h * j_vy
        a21 = -h * j_yv
        a22 = 1.0 - h * j_yy
        r1 = h * rhs_v
        r2 = h * rhs_y
        for i in range(2):
            e = sign[i] * half_tread * b[i]
            a11 -= h * h * c[i] * b[i] / diag[i]
            a12 -= h * h * c[i] * e / diag[i]
            a21 -= h * h * k[i] * b[i] / diag[i]
            a22 -= h * h * k[i] * e / diag[i]
            r1 += h * h * c[i] * rhs[i] / diag[i]
            r2 += h * h * k[i] * rhs[i] / diag[i]
        det = a11 * a22 - a12 * a21
        dv = (r1 * a22 - a12 * r2) / det
        dyaw_step = (a11 * r2 - a21 * r1) / det
        for i in range(2):
            e = sign[i] * half_tread * b[i]
            w[i] += h * (rhs[i] + b[i] * dv + e * dyaw_step) / diag[i]
        distance += h * (v + 0.5 * dv)
        v += dv
        yaw += dyaw_step
    s.v_hull_m_s = v
    s.yaw_rate_rad_s = yaw
    s.s_hull_m += distance
    resisting = 0.0
    for i in range(2):
        u = w[i] * radius
        ground = v + sign[i] * half_tread * yaw
        s.slip[i] = track_slip(u, ground)
        s.thrust_n[i] = thrust_n(u, ground, ceiling, length, k_m)
        resisting += s.thrust_n[i] + internal_resistance_n(u, load, p.rolling_resistance, vs)
    s.road_load_nm = radius * resisting
    return (w[0] - w0[0]) / dt_s, (w[1] - w0[1]) / dt_s
