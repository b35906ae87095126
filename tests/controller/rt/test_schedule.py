"""The cycle as the loop reads it, sample by sample: no bus."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.data.cycle import Cycle, validate_cycle
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_SPEED, DEMAND_TORQUE, DEMAND_ZERO
from controller.rt.schedule import CycleSchedule
from tests.controller.rt.conftest import part_of


def replay(n: int, torque_nm: float) -> Cycle:
    return validate_cycle(
        "replay",
        {
            "t_s": np.arange(n) / 500.0,
            "slope_deg": np.zeros(n),
            "T_d_l_Nm": np.full(n, torque_nm),
            "T_d_r_Nm": np.full(n, torque_nm),
        },
        500.0,
    )


def test_the_schedule_demands_the_cycle_only_while_running(profile_30t: VehicleProfile) -> None:
    cycle = part_of("straight", 1.0)
    schedule = CycleSchedule(profile_30t, cycle)
    assert schedule.n == cycle.n_samples
    assert (schedule.index(-5), schedule.index(7), schedule.index(10_000)) == (0, 7, 500)
    modes, values = schedule.demand(10, running=True)
    assert modes == (DEMAND_SPEED, DEMAND_SPEED)
    assert values == schedule.target_rad_s[10]  # type: ignore[index]
    zero = ((DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0))
    assert schedule.demand(10, running=False) == zero
    assert schedule.demand(-1, running=True) == zero
    assert schedule.demand(cycle.n_samples, running=True) == zero
    assert all(math.isnan(v) for v in schedule.row_targets(10, running=False))
    assert schedule.row_targets(10, running=True) == (schedule.v_target_kmh[10], 0.0)  # type: ignore[index]


def test_a_replay_demands_its_torques(profile_30t: VehicleProfile) -> None:
    schedule = CycleSchedule(profile_30t, replay(51, 3000.0))
    assert schedule.demand(3, running=True) == ((DEMAND_TORQUE, DEMAND_TORQUE), (3000.0, 3000.0))
    assert all(math.isnan(v) for v in schedule.row_targets(3, running=True))


def test_a_turns_start_speeds_keep_its_ratio(profile_20t: VehicleProfile) -> None:
    n = 11
    cycle = validate_cycle(
        "turning",
        {
            "t_s": np.arange(n) * 0.002,
            "slope_deg": np.zeros(n),
            "v_target_kmh": np.full(n, 10.0),
            "curvature_1_m": np.full(n, 1 / 15.0),
        },
    )
    schedule = CycleSchedule(profile_20t, cycle)
    assert schedule.target_rad_s is not None
    left, right = schedule.target_rad_s[0]
    assert left < right  # a left turn: the inner track slower
    mean = 0.5 * (left + right)
    assert schedule.start_speeds(4.0) == pytest.approx((4.0 * left / mean, 4.0 * right / mean))
    # a cycle that starts at rest starts at its own (zero) speeds
    straight = CycleSchedule(profile_20t, part_of("straight", 1.0))
    assert straight.start_speeds(4.0) == (0.0, 0.0)
    # a replay has no target speeds: the mean on both sides
    assert CycleSchedule(profile_20t, replay(51, 0.0)).start_speeds(4.0) == (4.0, 4.0)
