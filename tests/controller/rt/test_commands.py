"""Each command source alone, without a bus: readings in, a command and a report out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.control.setup import controller_params, controller_start
from controller.control.step import controller_step
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench
from controller.data.profile import VehicleProfile
from controller.hw.interface import DRIVE_OFF, DRIVE_RUNNING, Readings
from controller.rt.commands import (
    ESTOP_COMMAND,
    ESTOP_TIMEOUT_S,
    SETTLE_TICKS,
    TORQUE_OFF,
    Command,
    ControlLaw,
    ControlledStop,
    EStop,
    OpenLoop,
    Report,
    Settling,
    SpinUpHold,
    StopWatch,
    TickContext,
    TorqueOff,
)
from controller.rt.phases import Trigger
from controller.rt.safety import stop_step_nm
from controller.rt.spinup import SpinUp, tolerance_rad_s
from controller.vocabulary import Reason

H = 0.002
AT_SPEED = Readings(
    counter=0,
    torque_nm=(1500.0, 1400.0),
    speed_rad_s=(12.0, 11.5),
    drive_torque_nm=(1450.0, 1350.0),
    drive_speed_rad_s=(12.0, 11.5),
    drive_status=(DRIVE_RUNNING, DRIVE_RUNNING),
)
AT_REST = Readings(
    counter=0,
    torque_nm=(10.0, -10.0),
    speed_rad_s=(0.01, -0.02),
    drive_torque_nm=(0.5, 0.2),
    drive_speed_rad_s=(0.01, -0.02),
    drive_status=(DRIVE_OFF, DRIVE_OFF),
)


def tick(
    readings: Readings | None,
    *,
    k: int = 0,
    sample: int | None = None,
    prev: tuple[float, float] = (0.0, 0.0),
    now_s: float = 100.0,
    reason: Reason | None = None,
    bench_gone: bool = False,
) -> TickContext:
    s = k if sample is None else sample
    return TickContext(
        tick=k,
        sample=s,
        schedule_index=max(s, 0),
        readings=readings,
        prev_cmd_nm=prev,
        dt_s=H,
        now_s=now_s,
        run_reason=reason,
        bench_gone=bench_gone,
    )


# --- running --------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["speed-tracking", "imd"])
def test_the_control_law_is_controller_step_on_the_same_record(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, law: str
) -> None:
    params = controller_params(profile_30t, paper_bench, law)
    slopes = [0.0, 0.01, 0.02]
    first = AT_SPEED
    source = ControlLaw(params, slopes, first)
    # the same record, started the same way, stepped directly
    state = controller_start(
        params, (*first.torque_nm, *first.speed_rad_s), first.drive_torque_nm, slopes[0]
    )
    for k, r in enumerate([AT_SPEED, AT_SPEED._replace(speed_rad_s=(12.1, 11.4))] * 3):
        index = min(k, 2)
        expected = controller_step(state, params, *r.torque_nm, *r.speed_rad_s, slopes[index], H)
        side = (float(state["omega_ref_side_rad_s"][0]), float(state["omega_ref_side_rad_s"][1]))
        got = source.command(tick(r, k=k, sample=k)._replace(schedule_index=index))
        assert got == Command(expected)  # enabled, no e-stop, no report
        assert source.state.tobytes() == state.tobytes()
        # the reference the next tick's row records: the state's, after this step
        assert source.reference_rad_s == side


def test_the_control_law_starts_where_the_bench_is_and_again_when_asked(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    params = controller_params(profile_30t, paper_bench)

    def started(r: Readings) -> bytes:
        state = controller_start(params, (*r.torque_nm, *r.speed_rad_s), r.drive_torque_nm, 0.0)
        return bytes(state.tobytes())

    source = ControlLaw(params, [0.0], AT_REST)
    assert source.state.tobytes() == started(AT_REST)
    source.command(tick(AT_REST))
    source.start(AT_SPEED)  # after a spin-up: where the bench is now (bumpless)
    assert source.state.tobytes() == started(AT_SPEED)


def test_the_control_law_without_readings_turns_the_torque_off(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    source = ControlLaw(controller_params(profile_30t, paper_bench), [0.0], AT_SPEED)
    assert source.command(tick(None)) == TORQUE_OFF


def test_open_loop_returns_the_schedule() -> None:
    schedule = np.array([[100.0, -100.0], [200.0, -200.0], [300.0, -300.0]])
    source = OpenLoop.of(schedule, 3)
    for i in range(3):
        for readings in (AT_SPEED, None):  # whatever the readings
            got = source.command(tick(readings, k=i))
            assert got == Command((schedule[i, 0], schedule[i, 1]))
    with pytest.raises(ValueError, match=r"the cycle needs \(4, 2\)"):
        OpenLoop.of(schedule, 4)


# --- the spin-up ----------------------------------------------------------------------


def spin_up(bench: BenchConfig) -> SpinUpHold:
    spin = SpinUp(bench, (0.0, 0.0), (20.0, 20.0))
    return SpinUpHold(spin, stop_step_nm(bench))


def test_the_spin_up_follows_its_speed_loop_slewed() -> None:
    bench = load_bench("combined")
    source = spin_up(bench)
    at_rest = AT_REST._replace(speed_rad_s=(0.0, 0.0))
    got = source.command(tick(at_rest, k=0, sample=-source.spin.ticks))
    step = stop_step_nm(bench)
    assert got.report is None and got.enable and not got.estop
    assert got.torque_nm == pytest.approx((-step, -step))  # it drives, at most a step a tick
    assert source.reference_rad_s(0) == (0.0, 0.0)
    assert source.reference_rad_s(source.spin.ticks) == (20.0, 20.0)


def test_the_spin_up_hands_over_only_when_reached() -> None:
    bench = load_bench("combined")
    source = spin_up(bench)
    last = source.spin.ticks - 1
    there = AT_SPEED._replace(speed_rad_s=(20.0, 20.0 - 0.5 * tolerance_rad_s(20.0)))
    # at the start speed before the last tick: no hand-over yet
    assert source.command(tick(there, k=last - 1, sample=-2)).report is None
    done = source.command(tick(there, k=last, sample=-1))
    assert done.report == Report(Trigger.SPIN_UP_DONE)
    assert done.enable and done.torque_nm != (0.0, 0.0)  # the speed loop's, this tick
    short = there._replace(speed_rad_s=(20.0, 19.0))
    failed = source.command(tick(short, k=last, sample=-1))
    assert failed.report is not None
    assert failed.report.trigger == Trigger.SPIN_UP_FAILED
    assert failed.report.reason == Reason.FAULT
    assert failed.report.detail == (
        "the spin-up did not reach the start speed: shafts at 20.000/19.000 rad/s,"
        " start speed 20.000/20.000 rad/s"
    )


def test_the_spin_up_without_readings_turns_the_torque_off() -> None:
    assert spin_up(load_bench("combined")).command(tick(None, sample=-1)) == TORQUE_OFF


# --- the controlled stop --------------------------------------------------------------


def test_the_controlled_stop_brakes_toward_rest_at_the_stop_deceleration_slew(
    paper_bench: BenchConfig,
) -> None:
    source = ControlledStop(paper_bench, stop_step_nm(paper_bench), StopWatch())
    jt, b = paper_bench.inertia.total_kg_m2, paper_bench.damping_nm_s_rad
    a = paper_bench.safety.stop_deceleration_rad_s2
    braking = [
        t + jt * a - b * w for t, w in zip(AT_SPEED.torque_nm, AT_SPEED.speed_rad_s, strict=True)
    ]
    # from a last command near it: the stop's command itself
    near = source.command(tick(AT_SPEED, prev=(braking[0] - 1.0, braking[1] + 1.0)))
    assert near.torque_nm == pytest.approx(braking)
    assert near.enable and not near.estop and near.report is None
    # from far away: a slew step toward it
    step = stop_step_nm(paper_bench)
    got = source.command(tick(AT_SPEED, prev=(0.0, 0.0)))
    assert got.torque_nm == (step, step) and got.enable and got.report is None


def test_the_controlled_stop_reports_at_rest(paper_bench: BenchConfig) -> None:
    source = ControlledStop(paper_bench, stop_step_nm(paper_bench), StopWatch())
    got = source.command(tick(AT_REST._replace(drive_status=(DRIVE_RUNNING,) * 2)))
    assert got == Command((0.0, 0.0), enable=False, report=Report(Trigger.AT_REST))


def test_the_controlled_stop_times_out(paper_bench: BenchConfig) -> None:
    watch = StopWatch()
    source = ControlledStop(paper_bench, stop_step_nm(paper_bench), watch)
    timeout = paper_bench.safety.stop_timeout_s
    assert source.command(tick(AT_SPEED, now_s=100.0)).report is None
    assert watch.started_s == 100.0
    assert source.command(tick(AT_SPEED, now_s=100.0 + timeout)).report is None
    late = source.command(tick(AT_SPEED, now_s=100.0 + timeout + 0.01))
    # the run's reason is the event's: an operator's stop that timed out
    assert late.report == Report(Trigger.STOP_TIMEOUT, Reason.FAULT, "controlled stop timed out")
    assert late.enable  # it still brakes this tick; the e-stop takes over
    operator = source.command(tick(AT_SPEED, now_s=200.0, reason=Reason.OPERATOR))
    assert operator.report is not None and operator.report.reason == Reason.OPERATOR


def test_the_controlled_stop_waits_for_readings(paper_bench: BenchConfig) -> None:
    watch = StopWatch()
    source = ControlledStop(paper_bench, stop_step_nm(paper_bench), watch)
    assert source.command(tick(None)) == TORQUE_OFF
    assert watch.started_s is None  # its time starts with its first readings


# --- the e-stop -----------------------------------------------------------------------


def test_the_estop_commands_zero_torque_drives_disabled_and_the_estop_frame() -> None:
    got = EStop(StopWatch()).command(tick(AT_SPEED))
    assert got == ESTOP_COMMAND
    assert got.torque_nm == (0.0, 0.0) and not got.enable and got.estop and got.report is None


def test_the_estop_reports_rest_a_gone_bench_and_its_timeout() -> None:
    watch = StopWatch()
    source = EStop(watch)
    assert source.command(tick(AT_REST)).report == Report(Trigger.AT_REST)
    drives_on = AT_REST._replace(drive_status=(DRIVE_RUNNING, DRIVE_OFF))
    assert source.command(tick(drives_on)).report is None  # the drives must say off
    gone = source.command(tick(None, bench_gone=True))
    assert gone.report == Report(
        Trigger.BENCH_GONE, None, "the bench is gone: its drives are without power"
    )
    start = watch.started_s
    assert start == 100.0
    assert source.command(tick(AT_SPEED, now_s=start + ESTOP_TIMEOUT_S)).report is None
    late = source.command(tick(None, now_s=start + ESTOP_TIMEOUT_S + 0.01))
    assert late.report == Report(
        Trigger.ESTOP_TIMEOUT, None, "safe state not confirmed (no feedback)"
    )
    assert late.estop and not late.enable


def test_an_estop_after_a_controlled_stop_counts_from_the_stop(paper_bench: BenchConfig) -> None:
    watch = StopWatch()
    ControlledStop(paper_bench, stop_step_nm(paper_bench), watch).command(tick(AT_SPEED, now_s=5.0))
    estop = EStop(watch)
    assert estop.command(tick(AT_SPEED, now_s=5.0 + ESTOP_TIMEOUT_S + 1.0)).report == Report(
        Trigger.ESTOP_TIMEOUT, None, "safe state not confirmed (no feedback)"
    )


# --- settling and the safe state ------------------------------------------------------


def test_settling_takes_its_ticks_with_the_drives_off() -> None:
    source = Settling()
    for _ in range(SETTLE_TICKS - 1):
        assert source.command(tick(AT_REST)) == TORQUE_OFF
    on = AT_REST._replace(drive_status=(DRIVE_OFF, DRIVE_RUNNING))
    assert source.command(tick(on)) == TORQUE_OFF  # a drive not off yet
    assert source.command(tick(None)) == TORQUE_OFF  # no readings: not confirmed
    assert source.command(tick(AT_REST)) == TORQUE_OFF._replace(report=Report(Trigger.SETTLED))


def test_the_safe_state_is_torque_off() -> None:
    got = TorqueOff().command(tick(AT_SPEED))
    assert got == TORQUE_OFF and got.torque_nm == (0.0, 0.0) and not got.enable
    assert not got.estop and got.report is None
    assert not math.isnan(got.torque_nm[0])
