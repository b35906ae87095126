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
