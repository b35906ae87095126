"""A turn on soft soil in the compiled reference model (controller.control.soil_model,
docs/physics.md §18.11) against a hand derivation from the specifications' equations
(TERRAIN.md §2 and §4, STEERING.md's Nikitin moment), not from the code under test: in a
steady turn each side's thrust is the hard-ground steering model's side force with the
running gear's share at the sprocket and the compaction added, and each side's slip solves
TERRAIN.md §4's slip relation for that thrust; a turn too tight for the soil saturates the
outer side at its ceiling and spins it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from controller.control.records import Record
from controller.control.setup import controller_params, initial_controller_state
from controller.control.step import controller_step
from controller.data.builtin import load_bench, load_profile
from controller.data.errors import InputError
from controller.data.terrain import load_terrain
from controller.physics.steering import steady_turn

H_S = 0.002
V_M_S = 10 / 3.6
G = 9.81

# TERRAIN.md §3: n, k_c (kN/m^(n+1)), k_phi (kN/m^(n+2)), c (kPa), phi (deg), K (m)
SPEC_SOILS = {
    "dry-sand": (1.1, 0.99, 1528.43, 1.04, 28.0, 0.025),
    "snow": (1.6, 4.37, 196.72, 1.03, 19.7, 0.040),
    "clayey-soil": (0.5, 13.19, 692.15, 4.14, 13.0, 0.010),
}


def g_of(x: float) -> float:
    """TERRAIN.md §2: F / F_max = 1 - (1 - exp(-x)) / x, x = s l / K."""
    return 1.0 - (1.0 - math.exp(-x)) / x


def x_for(ratio: float) -> float:
    """The root of g(x) = ratio by bisection (g rises from 0 to 1)."""
    lo, hi = 1e-12, 1e6
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g_of(mid) < ratio else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class HandTurn:
    """A steady left turn on the level, by hand: per side (0 = left, inner; 1 = right)."""

    compaction_n: float
    ceiling_n: float
    thrust_n: tuple[float, float]
    slip: tuple[float, float]
    omega_rad_s: tuple[float, float]
    drive_torque_nm: tuple[float, float]
    yaw_rate_rad_s: float


def hand_turn(terrain: str, turn_radius_m: float) -> HandTurn:
    """TERRAIN.md §2 per track (W = m g / 2, p = W / (b l), z0, R_c, F_max), the hull's
    steady equations (thrusts sum to 2 R_c + F_aero, and B/2 (F_r - F_l) = M_r with
    Nikitin's M_r = mu_t m g L / 4, regularised at rest as docs/physics.md §16.2 has it),
    then each side's slip from g(s l / K) = |F| / F_max and its sprocket speed from the
    track's ground speed w = v -/+ Omega B / 2: driving omega R = w / (1 - s), braking
    omega R = w (1 - s); T_d = R (F + f W). A side the soil cannot carry (|F| at or past
    F_max g(l / K)) has no steady slip: nan."""
    pr = load_profile("20t")
    assert pr.tracks is not None and pr.steering is not None
    assert pr.drag_area_m2 is not None and pr.air_density_kg_m3 is not None
    assert pr.rolling_resistance is not None
    n, kc, kphi, c_kpa, phi_deg, k_m = SPEC_SOILS[terrain]
    b, length = pr.tracks.width_m, pr.tracks.contact_length_m
    tread, mu_max = pr.steering.tread_m, pr.steering.lateral_resistance_max
    radius, m = pr.drive_wheel_radius_m, pr.mass_kg
    w_track = m * G / 2.0
    modulus = kc * 1e3 / b + kphi * 1e3
    z0 = (w_track / (b * length) / modulus) ** (1.0 / n)
    compaction = b * modulus * z0 ** (n + 1.0) / (n + 1.0)
    ceiling = b * length * c_kpa * 1e3 + w_track * math.tan(math.radians(phi_deg))
    aero = 0.5 * pr.air_density_kg_m3 * pr.drag_area_m2 * V_M_S**2
    yaw = V_M_S / turn_radius_m
    mu_t = mu_max / (0.925 + 0.15 * turn_radius_m / tread)
    # with docs/physics.md §16.2's regularisation at rest (here a factor 1 - 6e-5)
    slide = 0.925 * yaw * tread + 0.15 * V_M_S
    moment = mu_t * m * G * length / 4.0 * slide / math.hypot(slide, 0.925 * 0.01)
    thrust = (
        compaction + aero / 2.0 - moment / tread,
        compaction + aero / 2.0 + moment / tread,
    )
    slips, omegas = [], []
    for side, force in enumerate(thrust):
        if abs(force) >= ceiling * g_of(length / k_m):  # not carried: no steady state
            slips.append(math.nan)
            omegas.append(math.nan)
            continue
        s = x_for(abs(force) / ceiling) * k_m / length
        ground = V_M_S + (-1.0 if side == 0 else 1.0) * yaw * tread / 2.0
        track = ground / (1.0 - s) if force > 0.0 else ground * (1.0 - s)
        slips.append(s)
        omegas.append(track / radius)
    f_w = pr.rolling_resistance * w_track
    return HandTurn(
        compaction_n=compaction,
        ceiling_n=ceiling,
        thrust_n=thrust,
        slip=(slips[0], slips[1]),
        omega_rad_s=(omegas[0], omegas[1]),
        drive_torque_nm=(radius * (thrust[0] + f_w), radius * (thrust[1] + f_w)),
        yaw_rate_rad_s=yaw,
    )


def turning_model(terrain: str) -> tuple[Record, Record]:
    p = controller_params(
        load_profile("20t"), load_bench("paper"), steer=True, terrains=[load_terrain(terrain)]
    )
    radius = load_profile("20t").drive_wheel_radius_m
    s = initial_controller_state(p, V_M_S / radius, (0, 0), (0, 0), 0.0)
    return p, s


def run(p: Record, s: Record, torques_nm: tuple[float, float], seconds: float) -> None:
    """The bench follows the reference exactly (the speeds it reads are the model's)."""
    for _ in range(round(seconds / H_S)):
        w_l, w_r = float(s.omega_ref_side_rad_s[0]), float(s.omega_ref_side_rad_s[1])
        controller_step(s, p, torques_nm[0], torques_nm[1], w_l, w_r, 0.0, H_S)


@pytest.mark.parametrize(("terrain", "turn_radius_m"), [("dry-sand", 15.0), ("snow", 15.0)])
def test_a_steady_turn_on_soil_is_the_hand_derivation(terrain: str, turn_radius_m: float) -> None:
    """Started at the hand derivation's state (hull at 10 km/h and v / R_turn, sprockets at
    their slipping speeds) and driven by its torques, the model stays there for 2 s: thrust
    per side within 0.1 %, slip within 0.01 percentage points, sprocket speeds within
    1e-4 rad/s, hull speed and radius within 0.1 %. Each side's drive torque is the
    hard-ground steering model's (STEERING.md's closed form) plus R R_c."""
    hand = hand_turn(terrain, turn_radius_m)
    pr = load_profile("20t")
    assert pr.rolling_resistance is not None and pr.steering is not None
    assert pr.drag_area_m2 is not None and pr.air_density_kg_m3 is not None
    hard = steady_turn(
        pr.mass_kg,
        pr.drive_wheel_radius_m,
        pr.rolling_resistance,
        pr.drag_area_m2,
        pr.air_density_kg_m3,
        pr.steering.track_contact_length_m,
        pr.steering.tread_m,
        pr.steering.lateral_resistance_max,
        V_M_S,
        turn_radius_m,
        gravity_m_s2=G,
    )
    extra = pr.drive_wheel_radius_m * hand.compaction_n
    # (the closed form has no regularisation at rest: 6e-5 of M_r / B, 0.5 N m)
    assert hand.drive_torque_nm[0] == pytest.approx(hard.inner_nm + extra, abs=1.0)
    assert hand.drive_torque_nm[1] == pytest.approx(hard.outer_nm + extra, abs=1.0)
    assert hand.thrust_n[0] < 0.0 < hand.thrust_n[1] < hand.ceiling_n  # the inner side brakes
    p, s = turning_model(terrain)
    assert p.soil == 1 and p.steer == 1
    s.omega_ref_side_rad_s[0], s.omega_ref_side_rad_s[1] = hand.omega_rad_s
    s.yaw_rate_rad_s = hand.yaw_rate_rad_s
    run(p, s, hand.drive_torque_nm, 2.0)
    for side in (0, 1):
        assert s.thrust_n[side] == pytest.approx(hand.thrust_n[side], rel=1e-3)
        assert abs(100 * (s.slip[side] - hand.slip[side])) < 0.01
        assert s.omega_ref_side_rad_s[side] == pytest.approx(hand.omega_rad_s[side], abs=1e-4)
    assert s.v_hull_m_s == pytest.approx(V_M_S, rel=1e-3)
    assert s.v_hull_m_s / s.yaw_rate_rad_s == pytest.approx(turn_radius_m, rel=1e-3)
    assert s.s_hull_m == pytest.approx(2.0 * V_M_S, rel=1e-3)


def test_started_without_slip_the_turn_finds_the_hand_derivation() -> None:
    """From the rigid kinematics (no slip) and the same torques the model settles at the
    hand derivation's slips within 2 s (20 t, dry sand, 15 m)."""
    hand = hand_turn("dry-sand", 15.0)
    p, s = turning_model("dry-sand")
    half = p.tread_m / 2.0 / 15.0
    radius = p.radius_m
    s.omega_ref_side_rad_s[0] = V_M_S * (1.0 - half) / radius
    s.omega_ref_side_rad_s[1] = V_M_S * (1.0 + half) / radius
    s.yaw_rate_rad_s = V_M_S / 15.0
    run(p, s, hand.drive_torque_nm, 2.0)
    for side in (0, 1):
        assert abs(100 * (s.slip[side] - hand.slip[side])) < 0.05
        assert s.thrust_n[side] == pytest.approx(hand.thrust_n[side], rel=1e-3)
    assert s.v_hull_m_s / s.yaw_rate_rad_s == pytest.approx(15.0, rel=0.01)


def test_a_turn_too_tight_for_the_soil_saturates_and_spins_the_outer_side() -> None:
    """Snow, 5 m at 10 km/h: the outer track would need R_c + M_r / B = 44.7 kN against a
    ceiling of 36.8 kN. Driven by the torques the turn would take if the soil could carry
    it, the outer side's thrust goes to its ceiling (above 97 % of F_max) and its slip past
    0.5, the inner side stays within its ceiling, and the hull turns wider than asked."""
    hand = hand_turn("snow", 5.0)
    assert hand.thrust_n[1] > hand.ceiling_n  # the soil cannot carry it
    p, s = turning_model("snow")
    half = p.tread_m / 2.0 / 5.0
    s.omega_ref_side_rad_s[0] = V_M_S * (1.0 - half) / p.radius_m
    s.omega_ref_side_rad_s[1] = V_M_S * (1.0 + half) / p.radius_m
    s.yaw_rate_rad_s = V_M_S / 5.0
    run(p, s, hand.drive_torque_nm, 2.0)
    assert s.thrust_n[1] > 0.97 * hand.ceiling_n
    assert s.thrust_n[1] < hand.ceiling_n
    assert s.slip[1] > 0.5
    assert abs(s.thrust_n[0]) < hand.ceiling_n
    assert abs(s.v_hull_m_s / s.yaw_rate_rad_s) > 5.0 * 1.2


def test_imd_on_soil_stays_refused_in_a_turn() -> None:
    with pytest.raises(InputError, match="not on soft soil"):
        controller_params(
            load_profile("20t"),
            load_bench("paper"),
            "imd",
            steer=True,
            terrains=[load_terrain("dry-sand")],
        )


def test_the_hull_s_yaw_inertia_on_soil_keeps_the_yaw_mode() -> None:
    """The hull's yaw inertia on soil is I_z + m_track B^2 / 2 (docs/physics.md §18.11), so
    that without slip the yaw mode's inertia is §16.1's J_ll - J_lr."""
    pr = load_profile("20t")
    assert pr.steering is not None
    p, _ = turning_model("dry-sand")
    tread, radius = pr.steering.tread_m, pr.drive_wheel_radius_m
    i_z = pr.steering.yaw_inertia_kg_m2
    if i_z is None:
        i_z = pr.mass_kg * ((1.6 * pr.steering.track_contact_length_m) ** 2 + tread**2) / 12
    expected = i_z + pr.track.total_kg * tread**2 / 2.0
    # within the built-in run masses' 0.02 kg closure bracket (docs/physics.md §18.1),
    # which B^2 / (2 R^2) = 40 magnifies
    assert p.yaw_inertia_soil_kg_m2 == pytest.approx(expected, abs=0.5)
    yaw_mode = 2.0 * p.yaw_inertia_soil_kg_m2 * radius**2 / tread**2 + p.j_side_kg_m2
    assert yaw_mode == pytest.approx(p.j_own_kg_m2 - p.j_cross_kg_m2, rel=1e-12)
