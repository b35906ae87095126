"""The controller step: control laws of eqs. (16)-(17) (docs/physics.md §8), limits, anti-windup."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.control.records import Record
from controller.control.setup import controller_params, initial_controller_state
from controller.control.step import controller_step, vehicle_road_load_nm
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.physics.plant import PlantSide, discretise, plant_advance

H = 0.002


def make(
    profile: VehicleProfile, bench: BenchConfig, law: str, omega0: float = 10.0
) -> tuple[Record, Record]:
    p = controller_params(profile, bench, law)
    s = initial_controller_state(p, omega0, (0.0, 0.0), (0.0, 0.0), 0.0)
    s["integral_nm"] = (0.0, 0.0)
    return p, s


def test_speed_tracking_command_by_hand(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    p, s = make(profile_30t, paper_bench, "speed-tracking")
    td_l, td_r, w_l, w_r, slope = 6000.0, 5000.0, 10.02, 9.99, math.radians(3)
    road = vehicle_road_load_nm(p, 10.0, slope)
    alpha = (td_l + td_r - road) / p["j_total_kg_m2"]
    cmd_l, cmd_r = controller_step(s, p, td_l, td_r, w_l, w_r, slope, H)
    kp, jt, b = 541.65 * 50, 541.65, 27.0
    assert cmd_l == pytest.approx(td_l - jt * alpha - b * 10.0 + kp * (w_l - 10.0), rel=1e-12)
    assert cmd_r == pytest.approx(td_r - jt * alpha - b * 10.0 + kp * (w_r - 10.0), rel=1e-12)
    # forward-Euler reference model, common to both sides (docs/physics.md §4.1)
    assert s["omega_ref_rad_s"] == pytest.approx(10.0 + alpha * H, rel=1e-14)
    assert s["integral_nm"][0] == pytest.approx(0.2 * kp * 50 * (w_l - 10.0) * H)


def test_paper_variant_drops_the_drive_torque_feedforward(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    args = (6000.0, 5000.0, 10.02, 9.99, 0.05, H)
    p1, s1 = make(profile_30t, paper_bench, "speed-tracking")
    p2, s2 = make(profile_30t, paper_bench, "speed-tracking-paper")
    a = controller_step(s1, p1, *args)
    b = controller_step(s2, p2, *args)
    assert a[0] - b[0] == pytest.approx(6000.0)
    assert a[1] - b[1] == pytest.approx(5000.0)


def test_imd_command_eq16_by_hand(profile_30t: VehicleProfile, paper_bench: BenchConfig) -> None:
    p, s = make(profile_30t, paper_bench, "imd")
    slope = math.radians(5)
    cmd_l, _ = controller_step(s, p, 6000.0, 6000.0, 10.01, 10.0, slope, H)
    j_side = 0.5 * p["j_total_kg_m2"]
    expected = (
        (j_side - 541.65) * (10.01 - 10.0) / H
        - 27.0 * 10.01
        + 0.5 * vehicle_road_load_nm(p, 10.01, slope)
    )
    assert cmd_l == pytest.approx(expected, rel=1e-12)


def test_command_limit_torque_and_power(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    p, s = make(profile_30t, paper_bench, "speed-tracking", omega0=10.0)
    cmd, _ = controller_step(s, p, 0.0, 0.0, 15.0, 10.0, 0.0, H)  # 5 rad/s too fast
    assert cmd == pytest.approx(40_000.0)
    integral_before = s["integral_nm"][0]
    assert s["saturated"][0] == 1.0
    controller_step(s, p, 0.0, 0.0, 15.0, 10.0, 0.0, H)
    assert s["integral_nm"][0] == integral_before  # anti-windup: held while saturated
    # above 30 rad/s the 1.2 MW power rating limits the torque
    p, s = make(profile_30t, paper_bench, "speed-tracking", omega0=60.0)
    cmd, _ = controller_step(s, p, 0.0, 0.0, 62.0, 60.0, 0.0, H)
    assert cmd == pytest.approx(1.2e6 / 62.0)


def test_uses_the_true_elapsed_time(profile_30t: VehicleProfile, paper_bench: BenchConfig) -> None:
    p, s = make(profile_30t, paper_bench, "speed-tracking")
    controller_step(s, p, 9000.0, 9000.0, 10.0, 10.0, 0.0, 0.003)  # a late sample
    alpha = s["alpha_ref_rad_s2"]
    assert s["omega_ref_rad_s"] == pytest.approx(10.0 + alpha * 0.003)


def closed_loop_error(
    profile: VehicleProfile, bench: BenchConfig, kp_sign: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ideal bench (no lag, no delay), initial speed error 0.5 rad/s, constant drive torque.
    Returns the error omega_t - omega_r and the reference acceleration per sample."""
    p, s = make(profile, bench, "speed-tracking", omega0=10.0)
    p["kp"] *= kp_sign
    p["ki"] *= kp_sign
    d = discretise(PlantSide(541.65, 27.0, 0.0, 0.0, 1e9), H, 4)
    x = np.array([0.0, 10.5, 0.0, 5000.0])
    # the linear law's stability, so the dynamometer's ratings are lifted out of the way; the
    # bench's safety limits are not part of this step and stay the default elsewhere
    p["torque_limit_nm"] = 1e9
    p["power_limit_w"] = 1e12
    err, alpha = [], []
    for _ in range(200):
        err.append(x[1] - s["omega_ref_rad_s"])
        cmd, _ = controller_step(s, p, 5000.0, 5000.0, x[1], x[1], 0.0, H)
        alpha.append(s["alpha_ref_rad_s2"])
        plant_advance(x, d.phi, d.gamma, cmd, 5000.0, 0.0, 1e9, 4, True, True)
    return np.array(err), np.array(alpha)


def test_tracking_error_follows_the_hand_derived_recurrence(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    """docs/physics.md §8.2 in discrete time. Plant over one ZOH sample:
    omega+ = a omega + g (T_d - T_D), a = exp(-B h / J_t), g = (1 - a) / B. With
    T_D = T_d - J_t alpha - B omega_r + Kp e + I and omega_r+ = omega_r + h alpha the drive
    torque and the vehicle inertia cancel:

        e+ = a e - g (Kp e + I) + (g J_t - h) alpha,     I+ = I + Ki h e
    """
    e, alpha = closed_loop_error(profile_30t, paper_bench, +1.0)
    jt, b, kp = 541.65, 27.0, 541.65 * 50
    ki = 0.2 * kp * 50
    a = math.exp(-b * H / jt)
    g = (1 - a) / b
    expected = [e[0]]
    integral = 0.0
    for k in range(e.size - 1):
        ek = expected[-1]
        expected.append(a * ek - g * (kp * ek + integral) + (g * jt - H) * alpha[k])
        integral += ki * H * ek
    np.testing.assert_allclose(e, expected, rtol=1e-9, atol=1e-12)
    assert abs(e[-1]) < 0.01 * abs(e[0])  # and it decays: 0.4 s at 50 rad/s bandwidth


def test_opposite_feedback_sign_is_unstable(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    # docs/physics.md §8.2: C must act on (omega_t - omega_r); the opposite sign diverges for
    # any gain
    bad, _ = closed_loop_error(profile_30t, paper_bench, -1.0)
    assert abs(bad[-1]) > 100 * abs(bad[0])
