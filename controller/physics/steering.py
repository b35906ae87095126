"""Skid steering of a tracked vehicle: kinematics, turning resistance, the two-side
inertia matrix and the steady turn in closed form (docs/physics.md §16).

Sources: J. Y. Wong, *Theory of Ground Vehicles*, ch. 6 (skid-steering kinetics at low and
high speed); Nikitin's lateral resistance coefficient as quoted there. Symbols: R drive-wheel
(sprocket) radius, B tread, L track contact length, W = m g, Omega yaw rate (positive = left,
counter-clockwise seen from above), kappa path curvature of the vehicle centre (1/m,
positive = left).

Kinematics without track slip::

    v = R (omega_l + omega_r) / 2        Omega = R (omega_r - omega_l) / B
    omega_l = v (1 - kappa B / 2) / R    omega_r = v (1 + kappa B / 2) / R

Turning resistance moment (Nikitin), written without the turning radius so that it stays
finite and vanishes smoothly in a straight line::

    mu_t = mu_max / (0.925 + 0.15 R_turn / B)
    M_r  = mu_t W cos(theta) L / 4
         = (mu_max W cos(theta) L / 4) Omega B / (0.925 |Omega| B + 0.15 |v|)

Departure (docs/physics.md §16.2): at v = Omega = 0 the ratio is 0/0, and in a pivot turn
(v = 0) it jumps from -1/0.925 to +1/0.925 with the sign of Omega, a Coulomb friction. The
denominator D = 0.925 |Omega| B + 0.15 |v| is regularised as sqrt(D^2 + (0.925 v_s)^2) with
v_s = ``TURN_SLIDE_SPEED_M_S``: the moment is smooth at rest, and its relative error,
(0.925 v_s / D)^2 / 2, is below 0.05 % for D > 0.3 m/s (a 15 m turn at 3.6 km/h).

High speed (Wong 6.3, an option): the turning centre moves forward by
s0 = L v^2 / (2 mu_t g R_turn) and M_r shrinks by (1 - (2 s0 / L)^2). With the lateral
acceleration a_y = v^2 / R_turn, 2 s0 / L = a_y / (mu_t g), again free of the radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.data.profile import Steering, VehicleProfile
from controller.jit import jit
from controller.physics.constants import GRAVITY_M_S2
from controller.physics.eri import eri_breakdown

NIKITIN_CONSTANT = 0.925
"""Nikitin's mu_t = mu_max / (0.925 + 0.15 R_turn / B): the constant term (dimensionless)."""
NIKITIN_RADIUS_FACTOR = 0.15
"""... and the factor of the relative turning radius R_turn / B (dimensionless)."""
TURN_SLIDE_SPEED_M_S = 0.01
"""Sliding speed scale (m/s) that regularises the turning moment at v = Omega = 0."""
FloatArray = npt.NDArray[np.float64]

HULL_LENGTH_PER_CONTACT_LENGTH = 1.6
"""Hull length over track contact length for the default yaw inertia (STEERING.md)."""


def track_speeds_rad_s(
    speed_m_s: float, curvature_1_m: float, radius_m: float, tread_m: float
) -> tuple[float, float]:
    """Sprocket speeds (omega_l, omega_r) in rad/s that drive the centre at ``speed_m_s``
    on a path of curvature ``curvature_1_m`` (1/m, positive = left) without track slip."""
    half = curvature_1_m * tread_m / 2.0
    return speed_m_s * (1.0 - half) / radius_m, speed_m_s * (1.0 + half) / radius_m


def vehicle_motion(
    omega_l_rad_s: float, omega_r_rad_s: float, radius_m: float, tread_m: float
) -> tuple[float, float]:
    """Centre speed v (m/s) and yaw rate Omega (rad/s, positive = left) of track speeds."""
    return (
        radius_m * (omega_l_rad_s + omega_r_rad_s) / 2.0,
        radius_m * (omega_r_rad_s - omega_l_rad_s) / tread_m,
    )


def lateral_resistance_coefficient(
    turn_radius_m: float, tread_m: float, lateral_resistance_max: float
) -> float:
    """Nikitin's mu_t at turning radius ``turn_radius_m`` (m, of the centre)."""
    return lateral_resistance_max / (
        NIKITIN_CONSTANT + NIKITIN_RADIUS_FACTOR * turn_radius_m / tread_m
    )


def turning_moment_nm(
    speed_m_s: float,
    yaw_rate_rad_s: float,
    normal_load_n: float,
    contact_length_m: float,
    tread_m: float,
    lateral_resistance_max: float,
    *,
    high_speed: bool = False,
    gravity_m_s2: float = GRAVITY_M_S2,
    slide_speed_m_s: float = TURN_SLIDE_SPEED_M_S,
) -> float:
    """Turning resistance moment M_r (N m) about the vertical axis, signed like the yaw rate
    (it opposes it). ``normal_load_n`` is W cos(theta)."""
    moment = low_speed_turning_moment_nm(
        speed_m_s,
        yaw_rate_rad_s,
        normal_load_n,
        contact_length_m,
        tread_m,
        lateral_resistance_max,
        slide_speed_m_s,
    )
    if high_speed:
        moment *= high_speed_factor(
            speed_m_s, yaw_rate_rad_s, tread_m, lateral_resistance_max, gravity_m_s2
        )
    return moment


@jit
def low_speed_turning_moment_nm(
    speed_m_s: float,
    yaw_rate_rad_s: float,
    normal_load_n: float,
    contact_length_m: float,
    tread_m: float,
    lateral_resistance_max: float,
    slide_speed_m_s: float,
) -> float:
    """Nikitin's M_r (N m) without the radius, regularised at rest (compiled: the control
    step calls it every sample)."""
    slide = yaw_rate_rad_s * tread_m  # the tracks' relative sliding speed, m/s
    denominator = math.hypot(
        NIKITIN_CONSTANT * abs(slide) + NIKITIN_RADIUS_FACTOR * abs(speed_m_s),
        NIKITIN_CONSTANT * slide_speed_m_s,
    )
    return lateral_resistance_max * normal_load_n * contact_length_m / 4.0 * slide / denominator


@jit
def side_load_torques_nm(
    omega_l_rad_s: float,
    omega_r_rad_s: float,
    slope_rad: float,
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
    drag_area_m2: float,
    air_density_kg_m3: float,
    gravity_m_s2: float,
    sign_speed_m_s: float,
    tread_m: float,
    contact_length_m: float,
    lateral_resistance_max: float,
    high_speed: bool = False,
    linear_n_s_m: float = 0.0,
) -> tuple[float, float]:
    """(T_L,l, T_L,r) in N m at the sprocket speeds (omega_l, omega_r): each track's rolling
    resistance by its own direction, grade and aero at the centre split equally, and the
    turning moment moved from the inner to the outer side (docs/physics.md §16.2);
    ``high_speed``: with Wong's high-speed factor on the moment; ``linear_n_s_m``: a
    coastdown's B, shared by the tracks at their own speeds (B v_j / 2 each)."""
    speed = radius_m * (omega_l_rad_s + omega_r_rad_s) / 2.0
    yaw = radius_m * (omega_r_rad_s - omega_l_rad_s) / tread_m
    weight = mass_kg * gravity_m_s2
    normal = weight * math.cos(slope_rad)
    per_track = rolling_resistance * normal / 2.0
    rolling_l = per_track * math.tanh(radius_m * omega_l_rad_s / sign_speed_m_s)
    rolling_r = per_track * math.tanh(radius_m * omega_r_rad_s / sign_speed_m_s)
    if linear_n_s_m != 0.0:
        rolling_l += 0.5 * linear_n_s_m * radius_m * omega_l_rad_s
        rolling_r += 0.5 * linear_n_s_m * radius_m * omega_r_rad_s
    centre = weight * math.sin(slope_rad) + 0.5 * air_density_kg_m3 * drag_area_m2 * speed * abs(
        speed
    )
    moment = low_speed_turning_moment_nm(
        speed,
        yaw,
        normal,
        contact_length_m,
        tread_m,
        lateral_resistance_max,
        TURN_SLIDE_SPEED_M_S,
    )
    if high_speed:
        moment *= high_speed_factor(speed, yaw, tread_m, lateral_resistance_max, gravity_m_s2)
    shared = radius_m * centre / 2.0
    turn = radius_m / tread_m * moment
    return radius_m * rolling_l + shared - turn, radius_m * rolling_r + shared + turn


@jit
def side_load_torques_many_nm(
    omega_l_rad_s: FloatArray,
    omega_r_rad_s: FloatArray,
    slope_rad: FloatArray,
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
    drag_area_m2: float,
    air_density_kg_m3: float,
    gravity_m_s2: float,
    sign_speed_m_s: float,
    tread_m: float,
    contact_length_m: float,
    lateral_resistance_max: float,
    high_speed: bool = False,
    linear_n_s_m: float = 0.0,
) -> FloatArray:
    """:func:`side_load_torques_nm` per sample: an (n, 2) array of (T_L,l, T_L,r) in N m."""
    n = omega_l_rad_s.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        left, right = side_load_torques_nm(
            omega_l_rad_s[i],
            omega_r_rad_s[i],
            slope_rad[i],
            mass_kg,
            radius_m,
            rolling_resistance,
            drag_area_m2,
            air_density_kg_m3,
            gravity_m_s2,
            sign_speed_m_s,
            tread_m,
            contact_length_m,
            lateral_resistance_max,
            high_speed,
            linear_n_s_m,
        )
        out[i, 0] = left
        out[i, 1] = right
    return out


@jit
def high_speed_factor(
    speed_m_s: float,
    yaw_rate_rad_s: float,
    tread_m: float,
    lateral_resistance_max: float,
    gravity_m_s2: float = GRAVITY_M_S2,
) -> float:
    """Wong's factor (1 - (2 s0 / L)^2) on M_r for the forward shift of the turning centre
    (0..1; 0 where the vehicle would slide out, a_y >= mu_t g)."""
    # a_y / (mu_t g) = |v| (0.925 |Omega| B + 0.15 |v|) / (mu_max B g)
    ratio = (
        abs(speed_m_s)
        * (
            NIKITIN_CONSTANT * abs(yaw_rate_rad_s) * tread_m
            + NIKITIN_RADIUS_FACTOR * abs(speed_m_s)
        )
        / (lateral_resistance_max * tread_m * gravity_m_s2)
    )
    return max(0.0, 1.0 - ratio * ratio)


def default_yaw_inertia_kg_m2(mass_kg: float, contact_length_m: float, tread_m: float) -> float:
    """I_z of a uniform box of hull length 1.6 L and width B: m ((1.6 L)^2 + B^2) / 12."""
    hull_m = HULL_LENGTH_PER_CONTACT_LENGTH * contact_length_m
    return mass_kg * (hull_m * hull_m + tread_m * tread_m) / 12.0


@dataclass(frozen=True)
class SideInertia:
    """The 2 x 2 inertia matrix of the two sides in sprocket coordinates (kg m^2):
    [[own, cross], [cross, own]]. own + cross is the straight-line ERI per side."""

    own_kg_m2: float
    cross_kg_m2: float

    def accelerations_rad_s2(self, net_l_nm: float, net_r_nm: float) -> tuple[float, float]:
        """(alpha_l, alpha_r) = J^-1 [net_l, net_r] (rad/s^2)."""
        det = self.own_kg_m2 * self.own_kg_m2 - self.cross_kg_m2 * self.cross_kg_m2
        return (
            (self.own_kg_m2 * net_l_nm - self.cross_kg_m2 * net_r_nm) / det,
            (self.own_kg_m2 * net_r_nm - self.cross_kg_m2 * net_l_nm) / det,
        )

    def torques_nm(self, alpha_l_rad_s2: float, alpha_r_rad_s2: float) -> tuple[float, float]:
        """J [alpha_l, alpha_r] (N m)."""
        return (
            self.own_kg_m2 * alpha_l_rad_s2 + self.cross_kg_m2 * alpha_r_rad_s2,
            self.cross_kg_m2 * alpha_l_rad_s2 + self.own_kg_m2 * alpha_r_rad_s2,
        )


def side_inertia(
    body_mass_kg: float,
    radius_m: float,
    tread_m: float,
    yaw_inertia_kg_m2: float,
    rotating_side_kg_m2: float,
) -> SideInertia:
    """From the kinetic energy 1/2 m_b v^2 + 1/2 I_z Omega^2 + 1/2 J_s (omega_l^2 + omega_r^2):
    J_ll = J_rr = m_b R^2 / 4 + I_z R^2 / B^2 + J_s, J_lr = m_b R^2 / 4 - I_z R^2 / B^2.
    ``body_mass_kg`` is m_b = m - 2 m_track; ``rotating_side_kg_m2`` J_s is one side's track
    and road wheels (eqs. 6-12)."""
    translation = body_mass_kg * radius_m * radius_m / 4.0
    yaw = yaw_inertia_kg_m2 * radius_m * radius_m / (tread_m * tread_m)
    return SideInertia(translation + yaw + rotating_side_kg_m2, translation - yaw)


@dataclass(frozen=True)
class SideLoads:
    """Load torques at the two sprockets (N m), positive opposing forward motion."""

    left_nm: float
    right_nm: float


def side_loads_nm(
    rolling_l_n: float,
    rolling_r_n: float,
    centre_force_n: float,
    turning_moment: float,
    radius_m: float,
    tread_m: float,
) -> SideLoads:
    """T_L,l = R R_l + R F_c / 2 - (R / B) M_r and T_L,r = R R_r + R F_c / 2 + (R / B) M_r,
    with R_j the rolling resistance of track j and F_c the grade and aero forces at the
    centre (N). A left turn (M_r > 0) loads the outer, right side."""
    shared = radius_m * centre_force_n / 2.0
    turn = radius_m / tread_m * turning_moment
    return SideLoads(
        left_nm=radius_m * rolling_l_n + shared - turn,
        right_nm=radius_m * rolling_r_n + shared + turn,
    )


@dataclass(frozen=True)
class SteadyTurn:
    """A steady turn in closed form: drive torque per side (N m) and the track speed ratio."""

    outer_nm: float
    inner_nm: float
    turning_moment_nm: float
    lateral_resistance: float
    inner_over_outer_speed: float

    @property
    def inner_brakes(self) -> bool:
        """The inner side brakes (its motor regenerates): mu_t L / (2 B) > f."""
        return self.inner_nm < 0.0


def steady_turn(
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
    drag_area_m2: float,
    air_density_kg_m3: float,
    contact_length_m: float,
    tread_m: float,
    lateral_resistance_max: float,
    speed_m_s: float,
    turn_radius_m: float,
    slope_rad: float = 0.0,
    gravity_m_s2: float = GRAVITY_M_S2,
    high_speed: bool = False,
    linear_n_s_m: float = 0.0,
) -> SteadyTurn:
    """T_outer,inner = R (f W cos(theta) / 2 + W sin(theta) / 2 + F_aero / 2 +- M_r / B), at
    low lateral acceleration, both tracks moving forward (R_turn > B / 2)."""
    weight_n = mass_kg * gravity_m_s2
    normal_n = weight_n * math.cos(slope_rad)
    mu_t = lateral_resistance_coefficient(turn_radius_m, tread_m, lateral_resistance_max)
    moment = mu_t * normal_n * contact_length_m / 4.0
    if high_speed:
        moment *= high_speed_factor(
            speed_m_s, speed_m_s / turn_radius_m, tread_m, lateral_resistance_max, gravity_m_s2
        )
    aero_n = 0.5 * air_density_kg_m3 * drag_area_m2 * speed_m_s * speed_m_s
    straight = rolling_resistance * normal_n / 2.0 + weight_n * math.sin(slope_rad) / 2.0
    straight += aero_n / 2.0 + linear_n_s_m * speed_m_s / 2.0
    half = tread_m / (2.0 * turn_radius_m)
    return SteadyTurn(
        outer_nm=radius_m * (straight + moment / tread_m),
        inner_nm=radius_m * (straight - moment / tread_m),
        turning_moment_nm=moment,
        lateral_resistance=mu_t,
        inner_over_outer_speed=(1.0 - half) / (1.0 + half),
    )


def yaw_inertia_of(profile: VehicleProfile) -> float | None:
    """The profile's I_z (kg m^2), its documented default where it gives none; None for a
    profile without steering."""
    st = profile.steering
    return None if st is None else _yaw_inertia(profile.mass_kg, st)


def _yaw_inertia(mass_kg: float, st: Steering) -> float:
    if st.yaw_inertia_kg_m2 is not None:
        return st.yaw_inertia_kg_m2
    return default_yaw_inertia_kg_m2(mass_kg, st.track_contact_length_m, st.tread_m)


def side_inertia_of(profile: VehicleProfile, *, paper_literal: bool = False) -> SideInertia | None:
    """The 2 x 2 inertia matrix of ``profile`` (None without steering): m_b and J_s as the
    ERI breakdown counts them (eqs. 4-13, docs/physics.md §3)."""
    st = profile.steering
    if st is None:
        return None
    radius_m = profile.drive_wheel_radius_m
    eri = eri_breakdown(profile, paper_literal=paper_literal)
    return side_inertia(
        eri.body / (radius_m * radius_m),
        radius_m,
        st.tread_m,
        _yaw_inertia(profile.mass_kg, st),
        eri.track_side + eri.roadwheels_side,
    )


def steering_breakdown(profile: VehicleProfile, *, paper_literal: bool = False) -> dict[str, float]:
    """The steering keys of ``ddtv eri --json`` and ``POST /api/eri`` (kg m^2): ``yaw_inertia``
    (I_z), ``steering_own`` (J_ll = J_rr) and ``steering_cross`` (J_lr); none without
    steering."""
    st = profile.steering
    j = side_inertia_of(profile, paper_literal=paper_literal)
    if st is None or j is None:
        return {}
    return {
        "yaw_inertia": _yaw_inertia(profile.mass_kg, st),
        "steering_own": j.own_kg_m2,
        "steering_cross": j.cross_kg_m2,
    }


def side_target_speeds_rad_s(
    profile: VehicleProfile, v_target_kmh: FloatArray, curvature_1_m: FloatArray | None
) -> FloatArray:
    """(n, 2) sprocket target speeds (rad/s) of the driver: v (1 -/+ kappa B / 2) / R per side
    (docs/physics.md §16.1), both v / R on a straight path."""
    omega = np.asarray(v_target_kmh, dtype=np.float64) / 3.6 / profile.drive_wheel_radius_m
    if curvature_1_m is None or profile.steering is None:
        return np.column_stack([omega, omega])
    half = np.asarray(curvature_1_m) * profile.steering.tread_m / 2.0
    return np.column_stack([omega * (1.0 - half), omega * (1.0 + half)])
