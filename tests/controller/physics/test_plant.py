"""Bench plant, eqs. (21)-(23): exact discretisation and convergence of the sub-steps."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller.physics.plant import (
    COULOMB_SPEED_RAD_S,
    DRIVE_TORQUE,
    DYNO_TORQUE,
    OMEGA,
    PlantSide,
    discretise,
    plant_advance,
)

H = 0.002
SIDE = PlantSide(
    inertia_kg_m2=541.65,
    damping_nm_s_rad=27.0,
    dyno_time_constant_s=0.001,
    motor_time_constant_s=0.01,
    dyno_torque_limit_nm=40_000.0,
    coulomb_friction_nm=400.0,
    viscous_friction_nm_s_rad=10.0,
)


def inputs(k: int) -> tuple[float, float]:
    """Piecewise-constant dynamometer command and drive demand, rich enough to reverse."""
    t = k * H
    return 3000.0 * math.sin(9 * t) + 500.0, 4000.0 * math.cos(5 * t)


def simulate_discrete(side: PlantSide, substeps: int, n: int, x0: np.ndarray) -> np.ndarray:
    d = discretise(side, H, substeps)
    x = x0.copy()
    for k in range(n):
        u_dyn, u_drv = inputs(k)
        plant_advance(
            x,
            d.phi,
            d.gamma,
            u_dyn,
            u_drv,
            d.coulomb_friction_nm,
            d.dyno_torque_limit_nm,
            d.substeps,
            d.instant_dyno,
            d.instant_motor,
        )
    return x


def simulate_continuous(side: PlantSide, n: int, x0: np.ndarray) -> np.ndarray:
    b = side.damping_nm_s_rad + side.viscous_friction_nm_s_rad

    def f(_t: float, x: np.ndarray, u_dyn: float, u_drv: float) -> list[float]:
        friction = side.coulomb_friction_nm * math.tanh(x[1] / COULOMB_SPEED_RAD_S)
        return [
            x[1],
            (x[3] - x[2] - friction - b * x[1]) / side.inertia_kg_m2,
            (u_dyn - x[2]) / side.dyno_time_constant_s,
            (u_drv - x[3]) / side.motor_time_constant_s,
        ]

    x = x0.copy()
    for k in range(n):
        sol = solve_ivp(f, (0, H), x, method="Radau", rtol=1e-11, atol=1e-10, args=inputs(k))
        x = sol.y[:, -1]
    return x


def test_linear_plant_is_exact_for_one_substep() -> None:
    linear = PlantSide(541.65, 27.0, 0.001, 0.01, 40_000.0)
    x0 = np.array([0.0, 5.0, 100.0, 200.0])
    exact = simulate_continuous(linear, 100, x0)
    for substeps in (1, 4):
        np.testing.assert_allclose(
            simulate_discrete(linear, substeps, 100, x0), exact, rtol=1e-8, atol=1e-8
        )


def test_coulomb_friction_converges_with_substeps() -> None:
    # starts near rest so the speed crosses zero and the friction sign flips
    x0 = np.array([0.0, 0.02, 0.0, 0.0])
    n = 150
    exact = simulate_continuous(SIDE, n, x0)
    errors = [
        float(np.abs(simulate_discrete(SIDE, s, n, x0)[OMEGA] - exact[OMEGA]))
        for s in (1, 2, 4, 8, 16, 32)
    ]
    # errors shrink steadily with the sub-step count and the default (4) is accurate
    assert all(b < a for a, b in itertools.pairwise(errors))
    assert errors[-1] < errors[0] / 10
    assert errors[2] < 1e-3


def test_steady_state_balances_eq21() -> None:
    # T_d - T_D = (B + b_v) omega + T_c holds the speed constant
    omega0 = 10.0
    b = SIDE.damping_nm_s_rad + SIDE.viscous_friction_nm_s_rad
    t_drive = 6000.0
    t_dyno = t_drive - b * omega0 - SIDE.coulomb_friction_nm * math.tanh(omega0 / 0.01)
    d = discretise(SIDE, H, 4)
    x = np.array([0.0, omega0, t_dyno, t_drive])
    for _ in range(500):
        plant_advance(
            x,
            d.phi,
            d.gamma,
            t_dyno,
            t_drive,
            d.coulomb_friction_nm,
            d.dyno_torque_limit_nm,
            4,
            False,
            False,
        )
    assert x[OMEGA] == pytest.approx(omega0, abs=1e-9)
    assert x[1 - 1] == pytest.approx(omega0 * 500 * H, rel=1e-9)  # theta integrates omega


def test_first_order_lag_eq23_and_torque_limit() -> None:
    d = discretise(SIDE, H, 4)
    x = np.array([0.0, 0.0, 0.0, 0.0])
    plant_advance(x, d.phi, d.gamma, 1000.0, 0.0, 0.0, 40_000.0, 4, False, False)
    # after one sample of a step: 1 - exp(-h/tau) of the step
    assert x[DYNO_TORQUE] == pytest.approx(1000.0 * (1 - math.exp(-H / 0.001)), rel=1e-9)
    x = np.array([0.0, 0.0, 0.0, 0.0])
    for _ in range(50):
        plant_advance(x, d.phi, d.gamma, 90_000.0, 0.0, 0.0, 40_000.0, 4, False, False)
    assert x[DYNO_TORQUE] == pytest.approx(40_000.0, rel=1e-6)  # saturates at the rating


def test_zero_time_constant_follows_input_at_once() -> None:
    instant = PlantSide(541.65, 27.0, 0.0, 0.0, 40_000.0)
    d = discretise(instant, H, 4)
    assert d.instant_dyno and d.instant_motor
    x = np.array([0.0, 0.0, 0.0, 0.0])
    plant_advance(x, d.phi, d.gamma, 1000.0, 3000.0, 0.0, 40_000.0, 4, True, True)
    assert x[DYNO_TORQUE] == 1000.0 and x[DRIVE_TORQUE] == 3000.0
    # net 2000 N m on J for h, less the damping: omega = 2000/B (1 - exp(-B h / J))
    expected = 2000.0 / 27.0 * (1 - math.exp(-27.0 * H / 541.65))
    assert x[OMEGA] == pytest.approx(expected, rel=1e-9)
