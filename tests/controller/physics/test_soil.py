"""Soft soil (docs/physics.md §18) against TERRAIN.md's worked example and hand derivations."""

from __future__ import annotations

import math

import pytest

from controller.data.builtin import load_profile
from controller.data.profile import VehicleProfile
from controller.data.terrain import BUILTIN_TERRAINS, Terrain, load_terrain
from controller.physics.constants import SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.soil import (
    SERIES_BELOW,
    SLIP_SPEED_FLOOR_M_S,
    compaction_resistance_n,
    internal_resistance_n,
    max_climbable_slope_rad,
    side_rotating_inertia_kg_m2,
    sinkage_m,
    slip_for_thrust,
    soil_terms,
    steady_state,
    thrust_fraction,
    thrust_n,
    track_normal_load_n,
    track_slip,
    traction_ceiling_n,
)

G = 9.81
V = 10 / 3.6  # the worked example's 10 km/h


def printed(value: float, text: str) -> None:
    """``value`` rounds to ``text``, the table's printed digits (thousands commas dropped)."""
    digits = text.replace(",", "")
    decimals = len(digits.partition(".")[2])
    assert f"{value:.{decimals}f}" == digits, f"{value!r} does not print as {text}"


# TERRAIN.md §4: 20 t, b 0.45 m, l 3.6 m, f 0.05, R 0.286 m, aero as the built-in profiles,
# 10 km/h. Columns: z0 (cm), R_c per track (N), F_max per track (N), slip (%), omega (rad/s),
# T_d per side (N m), max grade (deg; the soil's, so given once per soil).
WORKED_EXAMPLE = [
    ("dry-sand", 0.0, "5.31", "689", "53,845", "0.018", "9.7143", "1,603.0", "28.42"),
    ("dry-sand", 10.0, "5.23", "669", "53,053", "0.609", "9.7720", "6,448.0", None),
    ("snow", 0.0, "46.46", "4,870", "36,793", "0.324", "9.7441", "2,798.8", "17.93"),
    ("snow", 10.0, "46.02", "4,750", "36,260", "2.489", "9.9604", "7,615.3", None),
    ("clayey-soil", 10.0, "0.68", "122", "29,011", "0.603", "9.7714", "6,291.7", "16.71"),
]


@pytest.mark.parametrize(
    ("soil", "grade_deg", "z0_cm", "r_c_n", "f_max_n", "slip_pct", "omega", "t_d_nm", "max_deg"),
    WORKED_EXAMPLE,
    ids=[f"{row[0]}-{row[1]:g}deg" for row in WORKED_EXAMPLE],
)
def test_worked_example(
    profile_20t: VehicleProfile,
    soil: str,
    grade_deg: float,
    z0_cm: str,
    r_c_n: str,
    f_max_n: str,
    slip_pct: str,
    omega: str,
    t_d_nm: str,
    max_deg: str | None,
) -> None:
    terrain = load_terrain(soil)
    assert terrain is not None
    assert profile_20t.tracks is not None
    assert (profile_20t.tracks.width_m, profile_20t.tracks.contact_length_m) == (0.45, 3.6)
    state = steady_state(profile_20t, terrain, V, math.radians(grade_deg))
    printed(100 * state.sinkage_m, z0_cm)
    printed(state.compaction_resistance_n, r_c_n)
    printed(state.traction_ceiling_n, f_max_n)
    printed(100 * state.slip, slip_pct)
    printed(state.omega_rad_s, omega)
    printed(state.drive_torque_nm, t_d_nm)
    if max_deg is not None:
        printed(math.degrees(max_climbable_slope_rad(profile_20t, terrain)), max_deg)


def test_rigid_speed_of_the_worked_example() -> None:
    # TERRAIN.md prints 9.7128 rad/s in its note; 10 km/h on R = 0.286 m is 9.7125, which
    # its own rows confirm: dry sand on the level, 9.7125 / (1 - 0.018 %) = 9.7143
    printed(V / 0.286, "9.7125")
    printed(V / 0.286 / (1 - 0.00018213), "9.7143")


def test_worked_example_by_hand_on_dry_sand(profile_20t: VehicleProfile) -> None:
    """Each step of TERRAIN.md §4 written out, against the module's steady state."""
    n, k_c, k_phi, c, phi, K = 1.1, 990.0, 1528.43e3, 1040.0, math.radians(28.0), 0.025
    b, length, m, R, f = 0.45, 3.6, 20_000.0, 0.286, 0.05
    W = m * G / 2
    z0 = (W / (b * length) / (k_c / b + k_phi)) ** (1 / n)
    R_c = b * (k_c / b + k_phi) * z0 ** (n + 1) / (n + 1)
    F_max = b * length * c + W * math.tan(phi)
    F = (2 * R_c + 0.5 * 1.22 * 4.84 * V**2) / 2
    terrain = BUILTIN_TERRAINS["dry-sand"]
    state = steady_state(profile_20t, terrain, V, 0.0)
    assert state.normal_load_n == W
    assert state.sinkage_m == pytest.approx(z0, rel=1e-14)
    assert state.compaction_resistance_n == pytest.approx(R_c, rel=1e-13)
    assert state.traction_ceiling_n == pytest.approx(F_max, rel=1e-14)
    assert state.thrust_n == pytest.approx(F, rel=1e-13)
    x = state.slip * length / K
    assert 1 - (1 - math.exp(-x)) / x == pytest.approx(F / F_max, rel=1e-9)
    assert state.omega_rad_s == pytest.approx(V / (R * (1 - state.slip)), rel=1e-14)
    # at 10 km/h tanh(R omega / 0.1 m/s) is 1 to the last bit: F_int = f W
    assert state.internal_resistance_n == f * W
    assert state.drive_torque_nm == pytest.approx(R * (F + f * W), rel=1e-14)


# --- the side's inertia on soil -------------------------------------------------------------


@pytest.mark.parametrize("name", ["20t", "30t"])
def test_rotating_inertia_adds_up_to_the_eri_without_slip(name: str) -> None:
    """TERRAIN.md §1's check: with u = v, m R^2 + 2 J_s = J_total (eq. 13)."""
    p = load_profile(name)
    R = p.drive_wheel_radius_m
    eri = eri_breakdown(p)
    J_s = side_rotating_inertia_kg_m2(p)
    assert J_s == pytest.approx(1500.0 * R**2 + eri.roadwheels_side, rel=1e-15)
    assert p.mass_kg * R**2 + 2 * J_s == pytest.approx(eri.total, abs=0.01)
    # what is left is the built-in run masses' rounding to 0.1 kg: the closed track's
    # m_upper - m_lower - m_front cos(phi_A) - m_rear cos(phi_D) = 0 holds to 0.02 kg, and
    # J_total - m R^2 - 2 J_s = 4 R^2 times that residual (docs/physics.md §18.1)
    t = p.track
    residual_kg = (
        t.upper_kg
        - t.lower_kg
        - t.front_kg * math.cos(math.radians(p.approach_angle_deg))
        - t.rear_kg * math.cos(math.radians(p.departure_angle_deg))
    )
    assert abs(residual_kg) < 0.05
    assert eri.total - p.mass_kg * R**2 - 2 * J_s == pytest.approx(4 * R**2 * residual_kg, rel=1e-6)


def test_rotating_inertia_of_an_exactly_closed_track(profile_20t: VehicleProfile) -> None:
    # lower run from the geometry to the last bit: m R^2 + 2 J_s is the ERI to round-off
    t = profile_20t.track
    lower = (
        t.upper_kg
        - t.front_kg * math.cos(math.radians(profile_20t.approach_angle_deg))
        - t.rear_kg * math.cos(math.radians(profile_20t.departure_angle_deg))
    )
    p = profile_20t.model_copy(update={"track": t.model_copy(update={"lower_kg": lower})})
    R = p.drive_wheel_radius_m
    total = eri_breakdown(p).total
    assert p.mass_kg * R**2 + 2 * side_rotating_inertia_kg_m2(p) == pytest.approx(total, rel=1e-13)


# --- thrust and slip ------------------------------------------------------------------------


def test_thrust_slope_at_zero_slip_is_f_max_l_over_2k() -> None:
    F_max, length, K, v = 53_845.0, 3.6, 0.025, 2.0
    slope = F_max * length / (2 * K)
    for s in (1e-9, 1e-7):
        u = v / (1 - s)  # driving: s = 1 - v / u
        assert track_slip(u, v) == pytest.approx(s, rel=1e-6)
        assert thrust_n(u, v, F_max, length, K) / s == pytest.approx(slope, rel=1e-5)
    assert thrust_n(v, v, F_max, length, K) == 0.0


def test_thrust_fraction_is_continuous_where_its_series_ends() -> None:
    below, above = math.nextafter(SERIES_BELOW, 0.0), SERIES_BELOW
    assert thrust_fraction(below) == pytest.approx(thrust_fraction(above), rel=1e-13)
    x = SERIES_BELOW
    assert thrust_fraction(x) == pytest.approx(1 - (1 - math.exp(-x)) / x, rel=1e-12)
    assert thrust_fraction(0.0) == 0.0
    assert thrust_fraction(1e-12) == pytest.approx(0.5e-12, rel=1e-12)  # slope 1/2 at 0
    values = [thrust_fraction(x) for x in (0.0, 1e-6, 0.01, 0.02, 0.1, 1, 10, 144, 1e6)]
    assert values == sorted(values) and values[-1] < 1.0


@pytest.mark.parametrize(
    ("u", "v", "slip", "sign"),
    [
        (3.0, 2.4, 0.2, 1),  # driving: Wong's i = 1 - v / (omega R)
        (1.8, 2.4, 0.25, -1),  # braking: the skid 1 - omega R / v
        (-3.0, -2.4, 0.2, -1),  # driving in reverse
        (-1.8, -2.4, 0.25, 1),  # braking in reverse
        (2.0, 0.0, 1.0, 1),  # spinning on the spot
        (0.0, 2.0, 1.0, -1),  # a locked track
        (2.0, -0.5, 1.25, 1),  # driving forwards while rolling back
        (0.05, 0.0, 0.5, 1),  # at rest the floor (0.1 m/s) is the denominator
        (0.03, 0.07, 0.4, -1),
        (0.0, 0.0, 0.0, 0),
    ],
)
def test_slip_and_the_sign_of_thrust(u: float, v: float, slip: float, sign: int) -> None:
    assert track_slip(u, v) == pytest.approx(slip, rel=1e-14)
    thrust = thrust_n(u, v, 10_000.0, 3.6, 0.025)
    expected = sign * 10_000.0 * thrust_fraction(slip * 3.6 / 0.025)
    assert thrust == pytest.approx(expected, rel=1e-14)
    assert math.copysign(1.0, thrust) == sign or sign == 0


def test_slip_floor_is_0_1_m_s() -> None:
    assert SLIP_SPEED_FLOOR_M_S == 0.1
    assert track_slip(0.01, 0.0, 0.01) == 1.0


def test_internal_resistance_opposes_the_track_and_vanishes_at_rest() -> None:
    W = 20_000 * G / 2
    assert internal_resistance_n(0.0, W, 0.05) == 0.0
    assert internal_resistance_n(V, W, 0.05) == 0.05 * W
    assert internal_resistance_n(-V, W, 0.05) == -0.05 * W
    assert internal_resistance_n(0.05, W, 0.05) == pytest.approx(
        0.05 * W * math.tanh(0.05 / SIGN_SPEED_M_S)
    )


def test_soil_functions_by_hand_in_si() -> None:
    # snow's values in N and Pa (the terrain file's kN and kPa times 1000)
    snow = soil_terms(BUILTIN_TERRAINS["snow"])
    assert (snow.k_c_n_m_n1, snow.k_phi_n_m_n2, snow.cohesion_pa) == pytest.approx(
        (4370.0, 196_720.0, 1030.0)
    )
    assert snow.friction_angle_rad == math.radians(19.7)
    W = track_normal_load_n(20_000.0, 0.0, G)
    assert W == 98_100.0
    k = snow.k_c_n_m_n1 / 0.45 + snow.k_phi_n_m_n2
    z0 = sinkage_m(W, 0.45, 3.6, snow.n, snow.k_c_n_m_n1, snow.k_phi_n_m_n2)
    assert z0 == pytest.approx((W / (0.45 * 3.6) / k) ** (1 / 1.6), rel=1e-14)
    R_c = compaction_resistance_n(W, 0.45, 3.6, snow.n, snow.k_c_n_m_n1, snow.k_phi_n_m_n2)
    assert R_c == pytest.approx(0.45 * k * z0**2.6 / 2.6, rel=1e-14)
    F_max = traction_ceiling_n(W, 0.45, 3.6, snow.cohesion_pa, snow.friction_angle_rad)
    assert F_max == pytest.approx(0.45 * 3.6 * 1030.0 + W * math.tan(math.radians(19.7)))
    # a vehicle lifted off the ground sinks nowhere and pushes on nothing but cohesion
    assert sinkage_m(0.0, 0.45, 3.6, snow.n, snow.k_c_n_m_n1, snow.k_phi_n_m_n2) == 0.0


def test_the_compiled_functions_are_the_python_ones() -> None:
    args = (98_100.0, 0.45, 3.6, 1.1, 990.0, 1_528_430.0)
    assert compaction_resistance_n(*args) == compaction_resistance_n.py_func(*args)  # type: ignore[attr-defined]
    assert thrust_n(3.0, 2.9, 5e4, 3.6, 0.025) == thrust_n.py_func(3.0, 2.9, 5e4, 3.6, 0.025)  # type: ignore[attr-defined]


@pytest.mark.parametrize("ratio", [1e-12, 1e-6, 0.013, 0.5, 0.9, 0.99, 0.999999])
def test_slip_for_thrust_inverts_the_thrust_curve(ratio: float) -> None:
    s = slip_for_thrust(ratio, 3.6, 0.025)
    assert thrust_fraction(s * 3.6 / 0.025) == pytest.approx(ratio, rel=1e-12)


@pytest.mark.parametrize("ratio", [-0.1, 1.0, 1.5])
def test_slip_for_thrust_outside_the_curve_is_refused(ratio: float) -> None:
    with pytest.raises(ValueError, match="thrust over ceiling"):
        slip_for_thrust(ratio, 3.6, 0.025)


# --- the steady state closes the per-sample equations -------------------------------------


@pytest.mark.parametrize(
    ("soil", "speed_m_s", "grade_deg"),
    [
        ("dry-sand", V, 10.0),
        ("heavy-clay", 8.0, 5.0),
        ("sandy-loam", V, -10.0),  # downhill: the tracks brake, omega R < v
        ("snow", 0.05, 2.0),  # below the slip's floor
        ("snow", 0.05, -12.0),  # braking below the floor
    ],
)
def test_steady_state_is_a_fixed_point_of_the_per_sample_model(
    profile_20t: VehicleProfile, soil: str, speed_m_s: float, grade_deg: float
) -> None:
    terrain = BUILTIN_TERRAINS[soil]
    state = steady_state(profile_20t, terrain, speed_m_s, math.radians(grade_deg))
    K, length, R = terrain.shear_modulus_k_m, 3.6, 0.286
    u = state.omega_rad_s * R
    assert u == pytest.approx(state.track_speed_m_s, rel=1e-15)
    assert (u > speed_m_s) == (grade_deg > 0)
    assert track_slip(u, speed_m_s) == pytest.approx(state.slip, rel=1e-12)
    # hull: 2 F = 2 R_c + m g sin(theta) + aero; side: T_d = R F + R F_int
    thrust = thrust_n(u, speed_m_s, state.traction_ceiling_n, length, K)
    aero = 0.5 * 1.22 * 4.84 * speed_m_s**2
    hull = 2 * state.compaction_resistance_n + 20_000 * G * math.sin(math.radians(grade_deg))
    assert 2 * thrust == pytest.approx(hull + aero, rel=1e-9)
    internal = internal_resistance_n(u, state.normal_load_n, 0.05)
    assert state.drive_torque_nm == pytest.approx(R * (thrust + internal), rel=1e-9)


def test_no_steady_state_beyond_the_maximum_grade(profile_20t: VehicleProfile) -> None:
    terrain = BUILTIN_TERRAINS["snow"]
    steepest = max_climbable_slope_rad(profile_20t, terrain)
    steady_state(profile_20t, terrain, 0.01, steepest - 0.01)
    with pytest.raises(ValueError, match="cannot carry"):
        steady_state(profile_20t, terrain, 0.01, steepest + 0.001)


def test_maximum_grade_balances_the_spinning_tracks(profile_20t: VehicleProfile) -> None:
    terrain = BUILTIN_TERRAINS["dry-sand"]
    theta = max_climbable_slope_rad(profile_20t, terrain)
    W = 20_000 * G * math.cos(theta) / 2
    state = steady_state(profile_20t, terrain, 1e-9, theta - 1e-9)
    assert state.normal_load_n == pytest.approx(W)
    g1 = 1 - 0.025 / 3.6 * (1 - math.exp(-3.6 / 0.025))
    lhs = state.compaction_resistance_n + W * math.tan(theta)
    assert lhs == pytest.approx(state.traction_ceiling_n * g1, rel=1e-6)


def test_a_soil_too_soft_to_cross_on_the_level(profile_20t: VehicleProfile) -> None:
    bog = Terrain(
        name="bog",
        n=1.0,
        k_c_kn_m_n1=0.0,
        k_phi_kn_m_n2=10.0,
        cohesion_kpa=0.0,
        friction_angle_deg=5.0,
        shear_modulus_k_m=0.05,
    )
    theta = max_climbable_slope_rad(profile_20t, bog)
    assert theta < 0.0  # it holds its speed only downhill
    with pytest.raises(ValueError, match="cannot carry"):
        steady_state(profile_20t, bog, 1.0, 0.0)


def test_cohesion_alone_can_carry_a_light_vehicle_up_any_grade(
    profile_20t: VehicleProfile,
) -> None:
    light = profile_20t.model_copy(update={"mass_kg": 3_500.0})
    clay = BUILTIN_TERRAINS["heavy-clay"]  # b l c = 33.5 kN per track
    assert max_climbable_slope_rad(light, clay) == math.pi / 2


def test_soil_needs_the_tracks_section(profile_20t: VehicleProfile) -> None:
    bare = profile_20t.model_copy(update={"tracks": None})
    assert not bare.can_run_on_soil and profile_20t.can_run_on_soil
    for call in (
        lambda: steady_state(bare, BUILTIN_TERRAINS["snow"], V, 0.0),
        lambda: max_climbable_slope_rad(bare, BUILTIN_TERRAINS["snow"]),
    ):
        with pytest.raises(ValueError, match="tracks: required on a soft terrain"):
            call()


def test_steady_state_needs_forward_motion(profile_20t: VehicleProfile) -> None:
    with pytest.raises(ValueError, match="speed_m_s"):
        steady_state(profile_20t, BUILTIN_TERRAINS["snow"], 0.0, 0.0)


def test_coastdown_coefficients_give_the_same_steady_state(profile_20t: VehicleProfile) -> None:
    """A profile with ``road_load``: A / (m g) is f for F_int, C the aero (docs/physics.md §2.5)."""
    coastdown = profile_20t.model_validate(
        {
            **profile_20t.model_dump(),
            "road_load": {"a_n": 0.05 * 20_000 * G, "b_n_s_m": 0.0, "c_n_s2_m2": 0.5 * 1.22 * 4.84},
        }
    )
    terrain = BUILTIN_TERRAINS["clayey-soil"]
    a = steady_state(profile_20t, terrain, V, math.radians(10))
    b = steady_state(coastdown, terrain, V, math.radians(10))
    assert b.drive_torque_nm == pytest.approx(a.drive_torque_nm, rel=1e-12)
    assert b.slip == pytest.approx(a.slip, rel=1e-9)
