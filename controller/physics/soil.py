"""Soft soil under the tracks: sinkage, compaction resistance, thrust and slip, and the
steady state in closed form (docs/physics.md §18).

Sources: J. Y. Wong, *Theory of Ground Vehicles* (4th ed., 2008), ch. 2 (Bekker's
pressure-sinkage, Janosi-Hanamoto's shear) and ch. 6 (tracked vehicles). Per track: width b,
contact length l, normal load W = m g cos(theta) / 2, uniform pressure p = W / (b l)::

    z0    = (p / (k_c / b + k_phi))^(1/n)                        sinkage          §18.2
    R_c   = b (k_c / b + k_phi) z0^(n+1) / (n + 1)               compaction       §18.2
    F_max = b l c + W tan(phi)                                   traction ceiling §18.2
    F     = F_max g(s l / K) sgn(omega R - v),  g(x) = 1 - (1 - exp(-x)) / x      §18.3
    s     = |omega R - v| / max(|omega R|, |v|, 0.1 m/s)         slip             §18.3
    F_int = f W tanh(omega R / 0.1 m/s)                          running gear     §18.4

F is the thrust the ground gives the track, positive forward: it drives when the track runs
faster than the hull (omega R > v) and brakes when slower. Units SI throughout (N, Pa, m);
:func:`soil_terms` converts a terrain's kN and kPa. The per-sample functions take and give
plain floats and are compiled with numba (the reference model calls them every sub-step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq

from controller.data.profile import Tracks, VehicleProfile
from controller.data.terrain import Terrain
from controller.jit import jit
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_terms

SLIP_SPEED_FLOOR_M_S = 0.1
"""Speed floor of the slip's denominator (m/s): the slip stays finite at rest
(docs/physics.md §18.3)."""
SERIES_BELOW = 0.02
"""Below this x, g(x) is summed as its series, where the closed form cancels
(docs/physics.md §18.3)."""


# --- per sample (numba) -----------------------------------------------------------------


@jit
def track_normal_load_n(mass_kg: float, slope_rad: float, gravity_m_s2: float) -> float:
    """W = m g cos(theta) / 2 (N): the normal load on one track, half the vehicle's."""
    return 0.5 * mass_kg * gravity_m_s2 * math.cos(slope_rad)


@jit
def sinkage_m(
    normal_load_n: float,
    width_m: float,
    contact_length_m: float,
    n: float,
    k_c_n_m_n1: float,
    k_phi_n_m_n2: float,
) -> float:
    """Bekker's sinkage z0 = (p / (k_c / b + k_phi))^(1/n) (m), p = W / (b l)
    (docs/physics.md §18.2).

    ``k_c_n_m_n1`` in N/m^(n+1), ``k_phi_n_m_n2`` in N/m^(n+2); k_c / b + k_phi > 0."""
    pressure_pa = max(normal_load_n, 0.0) / (width_m * contact_length_m)
    return math.pow(pressure_pa / (k_c_n_m_n1 / width_m + k_phi_n_m_n2), 1.0 / n)


@jit
def compaction_resistance_n(
    normal_load_n: float,
    width_m: float,
    contact_length_m: float,
    n: float,
    k_c_n_m_n1: float,
    k_phi_n_m_n2: float,
) -> float:
    """R_c = b (k_c / b + k_phi) z0^(n+1) / (n + 1) (N, >= 0): one track's compaction
    resistance, the work of sinking z0 per metre travelled (docs/physics.md §18.2). It
    opposes the hull's motion (the hull equation multiplies it by sgn(v))."""
    z0 = sinkage_m(normal_load_n, width_m, contact_length_m, n, k_c_n_m_n1, k_phi_n_m_n2)
    modulus = k_c_n_m_n1 / width_m + k_phi_n_m_n2
    return width_m * modulus * math.pow(z0, n + 1.0) / (n + 1.0)


@jit
def traction_ceiling_n(
    normal_load_n: float,
    width_m: float,
    contact_length_m: float,
    cohesion_pa: float,
    friction_angle_rad: float,
) -> float:
    """F_max = b l c + W tan(phi) (N): the most thrust one track's patch can shear
    (docs/physics.md §18.2)."""
    return width_m * contact_length_m * cohesion_pa + max(normal_load_n, 0.0) * math.tan(
        friction_angle_rad
    )


@jit
def thrust_fraction(x: float) -> float:
    """g(x) = 1 - (1 - exp(-x)) / x = F / F_max, x = s l / K >= 0 (Janosi-Hanamoto over the
    patch, §18.3): 0 at x = 0 with slope 1/2, rising towards 1."""
    if x < SERIES_BELOW:
        # x/2 - x^2/6 + x^3/24 - x^4/120 + x^5/720 - x^6/5040: the sum of (-x)^k / (k+1)!
        return x * (
            0.5
            - x
            * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0 - x * (1.0 / 720.0 - x / 5040.0))))
        )
    return 1.0 + math.expm1(-x) / x


@jit
def track_slip(
    track_speed_m_s: float, hull_speed_m_s: float, floor_m_s: float = SLIP_SPEED_FLOOR_M_S
) -> float:
    """s = |omega R - v| / max(|omega R|, |v|, floor) (dimensionless, >= 0; §18.3).

    ``track_speed_m_s`` is omega R, the track's speed relative to the hull; both signed.
    Driving (omega R > v > 0) this is Wong's i = 1 - v / (omega R); braking (0 < omega R < v)
    it is the skid 1 - omega R / v; 1 for a spinning track on a standing hull or a locked
    track on a moving one. The floor keeps it finite at rest."""
    scale = max(max(abs(track_speed_m_s), abs(hull_speed_m_s)), floor_m_s)
    return abs(track_speed_m_s - hull_speed_m_s) / scale


@jit
def thrust_n(
    track_speed_m_s: float,
    hull_speed_m_s: float,
    traction_ceiling_n: float,
    contact_length_m: float,
    shear_modulus_m: float,
    floor_m_s: float = SLIP_SPEED_FLOOR_M_S,
) -> float:
    """F = F_max g(s l / K) sgn(omega R - v) (N): the ground's force on one track, positive
    forward (docs/physics.md §18.3). It drives the hull when the track runs faster than the
    hull and brakes it when slower; 0 without slip, with slope F_max l / (2 K) in s there."""
    relative = track_speed_m_s - hull_speed_m_s
    if relative == 0.0:
        return 0.0
    s = track_slip(track_speed_m_s, hull_speed_m_s, floor_m_s)
    force = traction_ceiling_n * thrust_fraction(s * contact_length_m / shear_modulus_m)
    return force if relative > 0.0 else -force


@jit
def internal_resistance_n(
    track_speed_m_s: float,
    normal_load_n: float,
    rolling_resistance: float,
    sign_speed_m_s: float = SIGN_SPEED_M_S,
) -> float:
    """F_int = f W tanh(omega R / v_s) (N): the running gear's own rolling resistance, at the
    sprocket, opposing the track's motion relative to the hull (docs/physics.md §18.4)."""
    return rolling_resistance * normal_load_n * math.tanh(track_speed_m_s / sign_speed_m_s)


# --- parameters -------------------------------------------------------------------------


@dataclass(frozen=True)
class SoilTerms:
    """A terrain in SI units, as the per-sample functions take it."""

    n: float
    k_c_n_m_n1: float
    """k_c (N/m^(n+1))."""
    k_phi_n_m_n2: float
    """k_phi (N/m^(n+2))."""
    cohesion_pa: float
    friction_angle_rad: float
    shear_modulus_m: float
    """K (m)."""


def soil_terms(terrain: Terrain) -> SoilTerms:
    """``terrain``'s values in N, Pa and rad (its file gives kN, kPa and deg)."""
    return SoilTerms(
        n=terrain.n,
        k_c_n_m_n1=terrain.k_c_kn_m_n1 * 1e3,
        k_phi_n_m_n2=terrain.k_phi_kn_m_n2 * 1e3,
        cohesion_pa=terrain.cohesion_kpa * 1e3,
        friction_angle_rad=math.radians(terrain.friction_angle_deg),
        shear_modulus_m=terrain.shear_modulus_k_m,
    )


def side_rotating_inertia_kg_m2(profile: VehicleProfile) -> float:
    """J_s = m_track R^2 + J_rw (kg m^2): what one drive side turns on soil, its track
    circulating and its road wheels (docs/physics.md §18.1). J_rw is the ERI's road-wheel
    term (eq. 12, docs/physics.md §3.4). Not §16.1's J_s, which carries the track's share of
    the hull's motion too (2 m_track R^2): here the hull's mass is the whole m."""
    radius_m = profile.drive_wheel_radius_m
    return profile.track.total_kg * radius_m * radius_m + eri_breakdown(profile).roadwheels_side


def _tracks(profile: VehicleProfile) -> Tracks:
    if profile.tracks is None:
        raise ValueError(f"tracks: required on a soft terrain (profile {profile.name!r} has none)")
    return profile.tracks


# --- closed forms (docs/physics.md §18.5) -----------------------------------------------


def slip_for_thrust(
    thrust_over_ceiling: float, contact_length_m: float, shear_modulus_m: float
) -> float:
    """The slip s at which the thrust is ``thrust_over_ceiling`` F_max (0 <= it < 1): the root
    x of g(x) = F / F_max, s = x K / l. g is increasing and concave with g'(0) = 1/2 and
    g(x) >= 1 - 1/x, so the root lies in [2 F/F_max, 1 / (1 - F/F_max)] (docs/physics.md §18.5)."""
    r = thrust_over_ceiling
    if not 0.0 <= r < 1.0:
        raise ValueError(f"thrust over ceiling must be in [0, 1), got {r}")
    if r == 0.0:
        return 0.0
    x = brentq(lambda x: thrust_fraction(x) - r, 2.0 * r, 1.0 / (1.0 - r), xtol=1e-300)
    return float(x) * shear_modulus_m / contact_length_m


@dataclass(frozen=True)
class SoilSteadyState:
    """Constant speed on a constant grade on soil, per track and side (docs/physics.md §18.5)."""

    normal_load_n: float
    """W = m g cos(theta) / 2, per track."""
    sinkage_m: float
    compaction_resistance_n: float
    """R_c per track."""
    traction_ceiling_n: float
    """F_max per track."""
    thrust_n: float
    """F per side: half the hull's resistance (negative where it brakes)."""
    slip: float
    """s (fraction, not percent)."""
    track_speed_m_s: float
    """omega R."""
    omega_rad_s: float
    """Sprocket speed."""
    internal_resistance_n: float
    """F_int per side."""
    drive_torque_nm: float
    """T_d = R (F + F_int) per side."""


@dataclass(frozen=True)
class _TrackOnSoil:
    normal_load_n: float
    sinkage_m: float
    compaction_n: float
    ceiling_n: float


def _track_on_soil(
    profile: VehicleProfile, soil: SoilTerms, slope_rad: float, gravity_m_s2: float
) -> _TrackOnSoil:
    """W, z0, R_c and F_max of one track of ``profile`` on ``soil`` up ``slope_rad``."""
    tracks = _tracks(profile)
    width_m, length_m = tracks.width_m, tracks.contact_length_m
    load_n = track_normal_load_n(profile.mass_kg, slope_rad, gravity_m_s2)
    moduli = (soil.n, soil.k_c_n_m_n1, soil.k_phi_n_m_n2)
    return _TrackOnSoil(
        normal_load_n=load_n,
        sinkage_m=sinkage_m(load_n, width_m, length_m, *moduli),
        compaction_n=compaction_resistance_n(load_n, width_m, length_m, *moduli),
        ceiling_n=traction_ceiling_n(
            load_n, width_m, length_m, soil.cohesion_pa, soil.friction_angle_rad
        ),
    )


def _steady_track_speed_m_s(
    thrust_n: float, ceiling_n: float, hull_speed_m_s: float, length_m: float, k_m: float
) -> tuple[float, float]:
    """(s, omega R) at which one track gives ``thrust_n`` at hull speed v > 0, the slip's
    floor honoured (docs/physics.md §18.5)."""
    v, floor = hull_speed_m_s, SLIP_SPEED_FLOOR_M_S
    if thrust_n >= 0.0:
        # driving, omega R > v: s -> 1 as omega R -> infinity, so F < F_max g(l / K)
        most_n = ceiling_n * thrust_fraction(length_m / k_m)
        if thrust_n >= most_n:
            raise ValueError(
                f"the soil cannot carry {thrust_n:.0f} N per track at this grade: at most"
                f" F_max g(l / K) = {most_n:.0f} N"
            )
        s = slip_for_thrust(thrust_n / ceiling_n, length_m, k_m)
        track_m_s = v / (1.0 - s)
        if track_m_s < floor:  # the floor is the denominator: s = (omega R - v) / floor
            track_m_s = v + s * floor
        return s, track_m_s
    # braking, omega R < v: the denominator is max(v, floor) while |omega R| stays below it
    scale_m_s = max(v, floor)
    most_n = ceiling_n * thrust_fraction((1.0 + v / scale_m_s) * length_m / k_m)
    if -thrust_n > most_n:
        raise ValueError(
            f"the soil cannot brake {-thrust_n:.0f} N per track at this grade: at most"
            f" {most_n:.0f} N"
        )
    s = slip_for_thrust(-thrust_n / ceiling_n, length_m, k_m)
    return s, v - s * scale_m_s


def steady_state(
    profile: VehicleProfile,
    terrain: Terrain,
    speed_m_s: float,
    slope_rad: float,
    gravity_m_s2: float = GRAVITY_M_S2,
) -> SoilSteadyState:
    """The steady state at hull speed ``speed_m_s`` > 0 up ``slope_rad``
    (docs/physics.md §18.5)::

        F = (2 R_c + m g sin(theta) + 1/2 rho C_D A v^2 + B v) / 2     per side
        g(s l / K) = |F| / F_max,   omega R from s,   T_d = R (F + F_int)

    The road-load terms are the profile's (``road_terms``: C_D A and rho, or a coastdown's
    C and B; f, or A / (m g), for F_int). The slip's floor is honoured, so the result is the
    exact fixed point of the per-sample functions at any speed. ``ValueError`` when the
    profile has no ``tracks`` or the soil cannot hold the speed there (|F| beyond what a
    spinning or a locked track can give)."""
    if not speed_m_s > 0.0:
        raise ValueError(f"speed_m_s: must be > 0 for a steady state, got {speed_m_s}")
    soil = soil_terms(terrain)
    track = _track_on_soil(profile, soil, slope_rad, gravity_m_s2)
    terms = road_terms(profile, gravity_m_s2)
    v = speed_m_s
    hull_n = 2.0 * track.compaction_n + profile.mass_kg * gravity_m_s2 * math.sin(slope_rad)
    hull_n += 0.5 * terms.air_density_kg_m3 * terms.drag_area_m2 * v * v + terms.linear_n_s_m * v
    force_n = hull_n / 2.0
    length_m = _tracks(profile).contact_length_m
    s, track_m_s = _steady_track_speed_m_s(
        force_n, track.ceiling_n, v, length_m, soil.shear_modulus_m
    )
    internal_n = internal_resistance_n(track_m_s, track.normal_load_n, terms.rolling_resistance)
    radius_m = profile.drive_wheel_radius_m
    return SoilSteadyState(
        normal_load_n=track.normal_load_n,
        sinkage_m=track.sinkage_m,
        compaction_resistance_n=track.compaction_n,
        traction_ceiling_n=track.ceiling_n,
        thrust_n=force_n,
        slip=s,
        track_speed_m_s=track_m_s,
        omega_rad_s=track_m_s / radius_m,
        internal_resistance_n=internal_n,
        drive_torque_nm=radius_m * (force_n + internal_n),
    )


def max_climbable_slope_rad(
    profile: VehicleProfile, terrain: Terrain, gravity_m_s2: float = GRAVITY_M_S2
) -> float:
    """The steepest grade (rad) the soil lets the vehicle climb at crawl speed
    (docs/physics.md §18.5): the root of R_c + m g sin(theta) / 2 = F_max g(l / K), R_c and
    F_max at that grade's normal load, no aero, the tracks spinning (s -> 1). Negative when
    the soil's compaction resistance alone exceeds its thrust on the level (the vehicle holds
    its speed only downhill); pi / 2 when cohesion alone carries it up any grade."""
    soil = soil_terms(terrain)
    spinning = thrust_fraction(_tracks(profile).contact_length_m / soil.shear_modulus_m)

    def excess_n(slope_rad: float) -> float:
        track = _track_on_soil(profile, soil, slope_rad, gravity_m_s2)
        grade_n = 0.5 * profile.mass_kg * gravity_m_s2 * math.sin(slope_rad)
        return track.compaction_n + grade_n - track.ceiling_n * spinning

    half_pi = 0.5 * math.pi
    if excess_n(0.0) > 0.0:
        return float(brentq(excess_n, -half_pi, 0.0, xtol=1e-14))
    if excess_n(half_pi) <= 0.0:
        return half_pi
    return float(brentq(excess_n, 0.0, half_pi, xtol=1e-14))
