"""Skid steering against STEERING.md's worked example and hand derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.data.builtin import load_profile
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_load_torque_nm
from controller.physics.steering import (
    default_yaw_inertia_kg_m2,
    high_speed_factor,
    lateral_resistance_coefficient,
    side_inertia,
    side_inertia_of,
    side_load_torques_nm,
    side_loads_nm,
    side_target_speeds_rad_s,
    steady_turn,
    track_speeds_rad_s,
    turning_moment_nm,
    vehicle_motion,
    yaw_inertia_of,
)

G = 9.81
# STEERING.md, worked example: 20 t, L 3.6 m, B 2.55 m, mu_max 0.7, R 0.286 m, f 0.05,
# R_turn 15 m to the left at 10 km/h (the 20t profile's C_D A 4.84 m^2, rho 1.22 kg/m^3)
M, L, B, MU_MAX, R, F = 20_000.0, 3.6, 2.55, 0.7, 0.286, 0.05
CDA, RHO = 4.84, 1.22
V = 10 / 3.6
R_TURN = 15.0


def test_worked_example_of_the_steady_turn() -> None:
    turn = steady_turn(M, R, F, CDA, RHO, L, B, MU_MAX, V, R_TURN)
    assert turn.lateral_resistance == pytest.approx(0.3873, abs=5e-5)
    assert turn.turning_moment_nm == pytest.approx(68_390, abs=5)  # 68.39 kN m
    assert turn.outer_nm == pytest.approx(9_077, abs=0.5)
    assert turn.inner_nm == pytest.approx(-6_264, abs=0.5)
    assert turn.inner_over_outer_speed == pytest.approx(0.8433, abs=5e-5)
    # the inner side brakes when mu_t L / (2 B) > f: 0.273 > 0.05
    assert turn.inner_brakes


def test_a_wide_turn_drives_both_sides() -> None:
    # R_turn 500 m: mu_t = 0.7 / (0.925 + 0.15 * 500 / 2.55) = 0.0231; mu_t L / (2 B) = 0.016
    turn = steady_turn(M, R, F, CDA, RHO, L, B, MU_MAX, V, 500.0)
    assert turn.lateral_resistance == pytest.approx(0.7 / (0.925 + 0.15 * 500 / 2.55))
    assert not turn.inner_brakes and turn.inner_nm > 0


def test_the_radius_free_moment_is_nikitins_in_a_turn() -> None:
    weight = M * G
    yaw = V / R_TURN
    mu_t = lateral_resistance_coefficient(R_TURN, B, MU_MAX)
    nikitin = mu_t * weight * L / 4
    assert turning_moment_nm(V, yaw, weight, L, B, MU_MAX) == pytest.approx(nikitin, rel=5e-4)
    # it opposes the yaw rate: a right turn gives the moment's opposite sign
    assert turning_moment_nm(V, -yaw, weight, L, B, MU_MAX) == pytest.approx(-nikitin, rel=5e-4)
    # reversing through the same turn changes nothing of its size
    assert turning_moment_nm(-V, yaw, weight, L, B, MU_MAX) == pytest.approx(nikitin, rel=5e-4)


def test_the_moment_vanishes_in_a_straight_line_and_stays_finite_at_rest() -> None:
    weight = M * G
    assert turning_moment_nm(V, 0.0, weight, L, B, MU_MAX) == 0.0
    assert turning_moment_nm(0.0, 0.0, weight, L, B, MU_MAX) == 0.0
    # pivot turn (v = 0): R_turn = 0, mu_t = mu_max / 0.925
    pivot = MU_MAX / 0.925 * weight * L / 4
    assert turning_moment_nm(0.0, 0.5, weight, L, B, MU_MAX) == pytest.approx(pivot, rel=1e-4)
    # smooth: it passes through zero continuously at rest
    yaws = np.linspace(-1e-3, 1e-3, 201)
    moments = np.array([turning_moment_nm(0.0, w, weight, L, B, MU_MAX) for w in yaws])
    assert np.all(np.diff(moments) > 0)
    assert np.max(np.abs(np.diff(moments))) < 0.05 * pivot


def test_kinematics_round_trip() -> None:
    kappa = 1 / R_TURN
    wl, wr = track_speeds_rad_s(V, kappa, R, B)
    assert wl / wr == pytest.approx((1 - kappa * B / 2) / (1 + kappa * B / 2))
    v, yaw = vehicle_motion(wl, wr, R, B)
    assert v == pytest.approx(V)
    assert yaw == pytest.approx(V * kappa)  # positive: a left turn
    straight = track_speeds_rad_s(V, 0.0, R, B)
    assert straight[0] == pytest.approx(V / R) and straight[1] == pytest.approx(V / R)


def test_high_speed_factor_against_wongs_shift() -> None:
    # a_y = 0.64 m/s^2 (0.065 g), but mu_t is only 0.103 at R_turn / B = 39: 2 s0 / L = 0.63,
    # so what matters is a_y / (mu_t g), not a_y alone (docs/physics.md §16.2)
    v, r_turn = 8.0, 100.0
    mu_t = lateral_resistance_coefficient(r_turn, B, MU_MAX)
    s0 = L * v**2 / (2 * mu_t * G * r_turn)
    assert high_speed_factor(v, v / r_turn, B, MU_MAX) == pytest.approx(1 - (2 * s0 / L) ** 2)
    # the worked example, a_y = 0.514 m/s^2 (0.052 g): a_y / (mu_t g) = 0.514 / (0.3873 9.81)
    # = 0.1354, so M_r is 1.8 % smaller, not "a few per mille" as STEERING.md says of 0.1 g
    assert high_speed_factor(V, V / R_TURN, B, MU_MAX) == pytest.approx(1 - 0.1354**2, abs=1e-4)
    # the option applies it
    weight = M * G
    low = turning_moment_nm(v, v / r_turn, weight, L, B, MU_MAX)
    high = turning_moment_nm(v, v / r_turn, weight, L, B, MU_MAX, high_speed=True)
    assert high == pytest.approx(low * (1 - (2 * s0 / L) ** 2))


def test_default_yaw_inertia() -> None:
    # m ((1.6 L)^2 + B^2) / 12 = 20000 (5.76^2 + 2.55^2) / 12
    assert default_yaw_inertia_kg_m2(M, L, B) == pytest.approx(20000 * (33.1776 + 6.5025) / 12)
    profile = load_profile("20t")
    assert yaw_inertia_of(profile) == pytest.approx(default_yaw_inertia_kg_m2(M, L, B))
    given = profile.model_copy(
        update={"steering": profile.steering.model_copy(update={"yaw_inertia_kg_m2": 5e4})}  # type: ignore[union-attr]
    )
    assert yaw_inertia_of(given) == 5e4


def test_the_inertia_matrix_is_the_kinetic_energy() -> None:
    m_b, j_s, yaw_inertia = 17_000.0, 120.0, 60_000.0
    j = side_inertia(m_b, R, B, yaw_inertia, j_s)
    for wl, wr in ((3.0, 3.0), (2.0, 4.5), (-1.0, 1.0), (0.0, 7.0)):
        v, yaw = R * (wl + wr) / 2, R * (wr - wl) / B
        energy = 0.5 * m_b * v**2 + 0.5 * yaw_inertia * yaw**2 + 0.5 * j_s * (wl**2 + wr**2)
        tl, tr = j.torques_nm(wl, wr)  # J omega, so omega^T J omega / 2 is the energy
        assert 0.5 * (wl * tl + wr * tr) == pytest.approx(energy)


def test_the_inertia_matrix_of_a_profile_adds_up_to_the_straight_line_eri() -> None:
    profile = load_profile("30t")
    j = side_inertia_of(profile)
    assert j is not None
    eri = eri_breakdown(profile)
    assert j.own_kg_m2 + j.cross_kg_m2 == pytest.approx(eri.side)
    # equal net torques: both sides accelerate as in the straight line, T / (J_total / 2)
    al, ar = j.accelerations_rad_s2(1000.0, 1000.0)
    assert al == pytest.approx(1000.0 / eri.side) and ar == pytest.approx(al)
    # opposite ones: only the difference mode, 2 T / (J_ll - J_lr), J_ll - J_lr = 2 I_z R^2 /
    # B^2 + J_s
    st = profile.steering
    assert st is not None
    yaw_inertia = yaw_inertia_of(profile)
    assert yaw_inertia is not None
    r = profile.drive_wheel_radius_m
    difference = 2 * yaw_inertia * r**2 / st.tread_m**2 + eri.track_side + eri.roadwheels_side
    al, ar = j.accelerations_rad_s2(-1000.0, 1000.0)
    assert ar - al == pytest.approx(2000.0 / difference)
    assert al == pytest.approx(-ar)


def test_straight_side_loads_are_half_todays_road_load() -> None:
    profile = load_profile("30t")
    omega, slope = 8.0, math.radians(6.0)
    v = omega * profile.drive_wheel_radius_m
    weight = profile.mass_kg * G
    cda = profile.drag_area_m2
    assert cda is not None
    rolling = F * weight * math.cos(slope) / 2 * math.tanh(v / 0.1)
    centre = weight * math.sin(slope) + 0.5 * RHO * cda * v * abs(v)
    loads = side_loads_nm(rolling, rolling, centre, 0.0, profile.drive_wheel_radius_m, 2.7)
    total = road_load_torque_nm(
        omega,
        slope,
        profile.mass_kg,
        profile.drive_wheel_radius_m,
        F,
        cda,
        RHO,
        G,
        0.1,
    )
    assert loads.left_nm == pytest.approx(total / 2) and loads.right_nm == pytest.approx(total / 2)
    # a left turn moves (R / B) M_r from the inner, left side to the outer, right side
    turning = side_loads_nm(rolling, rolling, centre, 1e4, profile.drive_wheel_radius_m, 2.7)
    shift = profile.drive_wheel_radius_m / 2.7 * 1e4
    assert turning.right_nm - loads.right_nm == pytest.approx(shift)
    assert loads.left_nm - turning.left_nm == pytest.approx(shift)


def test_the_compiled_side_loads_are_the_pieces_put_together() -> None:
    profile = load_profile("20t")
    slope = math.radians(4.0)
    args = (slope, M, R, F, CDA, RHO, G, 0.1, B, L, MU_MAX)
    # straight: half of today's road load each (eq. 2)
    wl = wr = V / R
    left, right = side_load_torques_nm(wl, wr, *args)
    total = road_load_torque_nm(wl, slope, M, R, F, CDA, RHO, G, 0.1)
    assert left == pytest.approx(total / 2) and right == pytest.approx(total / 2)
    # the worked example's turn on a 4 deg slope: rolling per track, the centre's forces,
    # the turning moment of the mean speed and yaw rate
    wl, wr = track_speeds_rad_s(V, 1 / R_TURN, R, B)
    v, yaw = vehicle_motion(wl, wr, R, B)
    normal = M * G * math.cos(slope)
    rolling = [F * normal / 2 * math.tanh(R * w / 0.1) for w in (wl, wr)]
    centre = M * G * math.sin(slope) + 0.5 * RHO * CDA * v * abs(v)
    moment = turning_moment_nm(v, yaw, normal, L, B, MU_MAX)
    expected = side_loads_nm(rolling[0], rolling[1], centre, moment, R, B)
    left, right = side_load_torques_nm(wl, wr, *args)
    assert left == pytest.approx(expected.left_nm) and right == pytest.approx(expected.right_nm)
    assert profile.steering is not None  # the built-in 20t carries the same L, B, mu_max


def test_driver_targets_per_side() -> None:
    profile = load_profile("20t")
    v = np.array([10.0, 10.0, 36.0])
    kappa = np.array([0.0, 1 / 15, -0.1])
    targets = side_target_speeds_rad_s(profile, v, kappa)
    omega = v / 3.6 / R
    half = kappa * B / 2
    np.testing.assert_allclose(targets[:, 0], omega * (1 - half))
    np.testing.assert_allclose(targets[:, 1], omega * (1 + half))
    np.testing.assert_allclose(side_target_speeds_rad_s(profile, v, None), np.c_[omega, omega])
