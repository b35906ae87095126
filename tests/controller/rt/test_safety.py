"""The loop's safety actions, without a bus: limits, the controlled stop, the safe state."""

from __future__ import annotations

import math

import pytest

from controller.data.bench import Threshold
from controller.data.builtin import load_bench
from controller.hw.interface import DRIVE_OFF, DRIVE_RUNNING, Readings
from controller.rt.safety import (
    LimitChecker,
    RampToRest,
    drives_at_rest,
    slew,
    stop_command,
    stop_step_nm,
)

READINGS = Readings(counter=0, torque_nm=(1000.0, 1000.0), speed_rad_s=(10.0, 10.0))


def test_command_slope_is_measured_per_nominal_sample_at_least() -> None:
    """A tick that comes 0.1 ms after the previous one (after an overrun) does not make an
    ordinary 2 kNm step a 2e7 N m/s slope; a 20 kNm step (1e7 N m/s per 2 ms) still is."""
    bench = load_bench("combined")
    ordinary = LimitChecker(bench).check(
        READINGS, (2000.0, 2000.0), (0.0, 0.0), (10.0, 10.0), 1e-4, True
    )
    assert ordinary.level is None
    step = LimitChecker(bench).check(
        READINGS, (20000.0, 2000.0), (0.0, 0.0), (10.0, 10.0), 1e-4, True
    )
    assert step.level == "estop"
    assert "command_slope_nm_s" in step.detail
    # 20 kN m over the nominal 2 ms: 1e7 N m/s, beyond the 5e6 e-stop threshold
    (slope,) = [v for v in step.violations if v.quantity == "command_slope_nm_s"]
    assert slope.value == pytest.approx(20000.0 / 0.002)


def test_tracking_error_counts_only_while_running() -> None:
    bench = load_bench("paper")
    far = Readings(counter=0, torque_nm=(1000.0, 1000.0), speed_rad_s=(10.0, 10.0))
    running = LimitChecker(bench).check(
        far, (1000.0, 1000.0), (1000.0, 1000.0), (4.0, 4.0), 0.002, True
    )
    assert running.level == "estop"  # 6 rad/s beyond the 5 rad/s e-stop threshold
    stopping = LimitChecker(bench).check(
        far, (1000.0, 1000.0), (1000.0, 1000.0), (4.0, 4.0), 0.002, False
    )
    assert stopping.level is None


def test_controlled_stop_brakes_at_the_stop_deceleration() -> None:
    """T_D* = T_d + J_t a - B omega, with a = 10 rad/s^2 (the bench's stop deceleration)."""
    bench = load_bench("paper")
    (left, right), at_rest = stop_command(READINGS, bench)
    jt, b = bench.inertia.total_kg_m2, bench.damping_nm_s_rad
    expected = 1000.0 + jt * 10.0 - b * 10.0
    assert left == pytest.approx(expected) and right == pytest.approx(expected)
    assert not at_rest
    # near rest the deceleration tapers off: |omega| / 0.2 s
    slow = Readings(counter=0, torque_nm=(0.0, 0.0), speed_rad_s=(0.5, -0.5))
    (left, right), _ = stop_command(slow, bench)
    assert left == pytest.approx(jt * 2.5 - b * 0.5)
    assert right == pytest.approx(-(jt * 2.5 - b * 0.5))
    still = Readings(counter=0, torque_nm=(10.0, 10.0), speed_rad_s=(0.01, 0.0))
    assert stop_command(still, bench)[1]


def test_a_controlled_stop_moves_its_command_within_half_the_slope_limit() -> None:
    """The default bench e-stops at 5e6 N m/s of command slope: at 500 Hz a stop's command
    moves at most 5000 N m a sample (half of it), from the emulation's last command on."""
    bench = load_bench("paper")
    assert stop_step_nm(bench) == pytest.approx(0.5 * 5e6 / 500.0)
    assert slew((5000.0, -300.0), (-5431.0, 0.0), 5000.0) == (-431.0, -300.0)
    no_limit = bench.model_copy(
        update={"limits": bench.limits.model_copy(update={"command_slope_nm_s": Threshold()})}
    )
    assert stop_step_nm(no_limit) == math.inf
    # the ramp to rest starts from where the command was
    ramp = RampToRest(bench, 25, prev_cmd=(-9000.0, -9000.0))
    target = stop_command(READINGS, bench)[0][0]  # 6146.5 N m
    steps = [ramp.step(READINGS)[0][0] for _ in range(4)]
    assert steps == pytest.approx([-4000.0, 1000.0, 6000.0, target])


def test_safe_state_needs_both_drives_off_at_rest() -> None:
    off = (DRIVE_OFF, DRIVE_OFF)
    rest = Readings(0, (0.0, 0.0), (0.0, 0.0), drive_speed_rad_s=(0.01, 0.0), drive_status=off)
    assert drives_at_rest(rest)
    one_on = Readings(
        0, (0.0, 0.0), (0.0, 0.0), drive_speed_rad_s=(0.0, 0.0), drive_status=(0, DRIVE_RUNNING)
    )
    assert not drives_at_rest(one_on)
    turning = Readings(0, (0.0, 0.0), (0.0, 0.0), drive_speed_rad_s=(1.0, 0.0), drive_status=off)
    assert not drives_at_rest(turning)
    # off and at rest, but the dynamometer's torque still decaying (its lag): not yet safe
    decaying = Readings(0, (0.0, 0.0), (0.0, 0.0), drive_torque_nm=(7.97, 0.0), drive_status=off)
    assert not drives_at_rest(decaying)
    gone = Readings(0, (0.0, 0.0), (0.0, 0.0), drive_torque_nm=(0.99, -0.99), drive_status=off)
    assert drives_at_rest(gone)


def test_ramp_to_rest_brakes_then_settles_with_torque_off() -> None:
    """Braking (the controlled stop's command) until at rest and unloaded; from then torque
    off, and done after ``settle_ticks`` ticks of it."""
    bench = load_bench("paper")
    moving = Readings(counter=0, torque_nm=(500.0, -500.0), speed_rad_s=(2.0, -2.0))
    # a stop under way: its command is where the stop law has it
    ramp = RampToRest(bench, settle_ticks=3, prev_cmd=stop_command(moving, bench)[0])
    still = Readings(counter=0, torque_nm=(10.0, 10.0), speed_rad_s=(0.01, 0.0))
    assert ramp.step(moving) == (stop_command(moving, bench)[0], False, False)
    assert ramp.step(moving) == (stop_command(moving, bench)[0], False, False)
    assert ramp.step(still) == ((0.0, 0.0), True, False)  # at rest: torque off, tick 1
    assert ramp.step(moving) == ((0.0, 0.0), True, False)  # settling, whatever is read: 2
    assert ramp.step(still) == ((0.0, 0.0), True, True)  # 3: done
