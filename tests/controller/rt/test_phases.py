"""A run's phases without a bus: every trigger in every phase against a table written out by
hand, what each phase commands, and how an ended run is counted."""

from __future__ import annotations

import pytest

from controller.rt.phases import (
    ACTION,
    AT_ONCE,
    STATE_CODE,
    Action,
    Transition,
    Trigger,
    end_status,
    transition,
)
from controller.vocabulary import EndStatus, Phase, Reason, RunStateCode

PHASES = (Phase.SPIN_UP, Phase.RUNNING, Phase.STOPPING, Phase.ESTOP, Phase.SETTLING, Phase.SAFE)

STOPS = Transition(Phase.STOPPING, keeps_reason=True)
ESTOPS = Transition(Phase.ESTOP, keeps_reason=True)
REASON = Transition(None, keeps_reason=True)  # the phase stays, the reason counts
STAYS = Transition(None, keeps_reason=False)  # nothing happens
# the run's own progress: no reason, not announced (no state event)
SPINS = Transition(Phase.SPIN_UP, keeps_reason=False, announced=False)
RUNS = Transition(Phase.RUNNING, keeps_reason=False, announced=False)
SETTLES = Transition(Phase.SETTLING, keeps_reason=False, announced=False)
SAFES = Transition(Phase.SAFE, keeps_reason=False, announced=False)
GIVES_UP = Transition(None, keeps_reason=False, announced=False, final=True)

# per trigger, what it does in:  spin-up  running  stopping  estop   settling  safe
EXPECTED: dict[Trigger, tuple[Transition, ...]] = {
    Trigger.STOP:           (STOPS,  STOPS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.CYCLE_END:      (STAYS,  STOPS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.SPIN_UP_FAILED: (STOPS,  STAYS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.LIMIT_STOP:     (STOPS,  STOPS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.OVERRUN_BURST:  (STOPS,  STOPS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.RING_NEAR_FULL: (STOPS,  STOPS,  STAYS,  STAYS,  REASON, REASON),
    Trigger.ESTOP:          (ESTOPS, ESTOPS, ESTOPS, REASON, REASON, REASON),
    Trigger.BENCH_LOST:     (ESTOPS, ESTOPS, ESTOPS, REASON, REASON, REASON),
    Trigger.WORKER_GONE:    (ESTOPS, ESTOPS, ESTOPS, REASON, REASON, REASON),
    Trigger.LIMIT_ESTOP:    (ESTOPS, ESTOPS, ESTOPS, REASON, REASON, REASON),
    Trigger.LOOP_EXCEPTION: (ESTOPS, ESTOPS, ESTOPS, REASON, REASON, REASON),
    Trigger.FEEDBACK_LOST:  (ESTOPS, ESTOPS, ESTOPS, STAYS,  STAYS,  STAYS),
    Trigger.STOP_TIMEOUT:   (STAYS,  STAYS,  ESTOPS, STAYS,  STAYS,  STAYS),
    Trigger.LOOP_DIED:      (ESTOPS, ESTOPS, ESTOPS, ESTOPS, ESTOPS, ESTOPS),
    Trigger.UNSTABLE:       (ESTOPS, ESTOPS, ESTOPS, ESTOPS, ESTOPS, ESTOPS),
    Trigger.SPIN_UP_NEEDED: (STAYS,  SPINS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.SPIN_UP_DONE:   (RUNS,   STAYS,  STAYS,  STAYS,  STAYS,  STAYS),
    Trigger.AT_REST:        (STAYS,  STAYS,  SETTLES, SETTLES, STAYS, STAYS),
    Trigger.SETTLED:        (SAFES,  SAFES,  SAFES,  SAFES,  SAFES,  STAYS),
    Trigger.BENCH_GONE:     (STAYS,  STAYS,  STAYS,  SAFES,  STAYS,  STAYS),
    Trigger.ESTOP_TIMEOUT:  (STAYS,  STAYS,  STAYS,  GIVES_UP, STAYS, STAYS),
}  # fmt: skip
PROGRESS = (
    Trigger.SPIN_UP_NEEDED,
    Trigger.SPIN_UP_DONE,
    Trigger.AT_REST,
    Trigger.SETTLED,
    Trigger.BENCH_GONE,
    Trigger.ESTOP_TIMEOUT,
)


def test_the_table_covers_every_trigger_and_phase() -> None:
    assert set(EXPECTED) == set(Trigger)
    assert set(PHASES) == set(Phase)


@pytest.mark.parametrize("trigger", list(EXPECTED))
def test_every_trigger_in_every_phase(trigger: Trigger) -> None:
    got = tuple(transition(phase, trigger) for phase in PHASES)
    assert got == EXPECTED[trigger]


def test_only_the_runs_own_progress_goes_unannounced() -> None:
    """Every phase change a stop, an e-stop or a finding asks for is told to the worker (a
    state event) with its reason; the run's own progress (spin-up, hand-over, at rest,
    settled, a gone bench, the e-stop's timeout) carries no reason and is not told."""
    for trigger in Trigger:
        for phase in PHASES:
            step = transition(phase, trigger)
            if trigger in PROGRESS:
                assert not step.keeps_reason
                if step.phase is not None or step.final:
                    assert not step.announced
            else:
                assert step.announced and not step.final
                assert step.phase is None or step.keeps_reason


def test_the_run_goes_through_its_own_progress_to_safe() -> None:
    phase = Phase.RUNNING
    for trigger, after in [
        (Trigger.SPIN_UP_NEEDED, Phase.SPIN_UP),
        (Trigger.SPIN_UP_DONE, Phase.RUNNING),
        (Trigger.CYCLE_END, Phase.STOPPING),
        (Trigger.AT_REST, Phase.SETTLING),
        (Trigger.SETTLED, Phase.SAFE),
    ]:
        phase = transition(phase, trigger).phase or phase
        assert phase == after
    # an e-stop settles, or is safe at once when its bench is gone
    assert transition(Phase.ESTOP, Trigger.AT_REST).phase == Phase.SETTLING
    assert transition(Phase.ESTOP, Trigger.BENCH_GONE).phase == Phase.SAFE
    # an e-stop that times out ends the loop in the e-stop
    timeout = transition(Phase.ESTOP, Trigger.ESTOP_TIMEOUT)
    assert timeout.phase is None and timeout.final


def test_the_torque_goes_off_in_the_tick_a_run_enters_its_torque_off_phases() -> None:
    assert {Phase.ESTOP, Phase.SETTLING, Phase.SAFE} == AT_ONCE
    assert all(ACTION[p] in (Action.ESTOP, Action.TORQUE_OFF) for p in AT_ONCE)


def test_requests_cross_the_pipe_as_plain_strings() -> None:
    assert Trigger("stop") is Trigger.STOP
    assert Trigger("estop") is Trigger.ESTOP
    assert Trigger("bench-lost") is Trigger.BENCH_LOST


def run_through(*events: tuple[Trigger, Reason | None]) -> tuple[Phase, Reason | None]:
    """A run's phase and reason after ``events``, applied as the loop applies them."""
    phase, reason = Phase.RUNNING, None
    for trigger, given in events:
        step = transition(phase, trigger)
        if step.keeps_reason and reason is None:
            reason = given
        phase = step.phase or phase
    return phase, reason


def test_the_first_reason_stays() -> None:
    # an operator stop that then times out: an e-stop, still the operator's run
    assert run_through((Trigger.STOP, Reason.OPERATOR), (Trigger.STOP_TIMEOUT, Reason.FAULT)) == (
        Phase.ESTOP,
        Reason.OPERATOR,
    )
    # an e-stop during a limit stop
    assert run_through((Trigger.LIMIT_STOP, Reason.LIMIT), (Trigger.ESTOP, Reason.ESTOP)) == (
        Phase.ESTOP,
        Reason.LIMIT,
    )


def test_a_completed_cycle_stays_completed_unless_an_estop_comes() -> None:
    after_cycle = [(Trigger.CYCLE_END, None)]
    # a stop request while the cycle's stop is under way changes nothing
    phase, reason = run_through(*after_cycle, (Trigger.STOP, Reason.OPERATOR))
    assert (phase, reason) == (Phase.STOPPING, None)
    assert end_status(reason) == EndStatus.COMPLETED
    # an e-stop does: the run is aborted
    phase, reason = run_through(*after_cycle, (Trigger.ESTOP, Reason.ESTOP))
    assert (phase, reason) == (Phase.ESTOP, Reason.ESTOP)
    assert end_status(reason) == EndStatus.ABORTED


def test_each_phase_commands_its_safety_action() -> None:
    assert dict(ACTION) == {
        Phase.SPIN_UP: Action.SPEED_HOLD,
        Phase.RUNNING: Action.CONTROL,
        Phase.STOPPING: Action.CONTROLLED_STOP,
        Phase.ESTOP: Action.ESTOP,
        Phase.SETTLING: Action.TORQUE_OFF,
        Phase.SAFE: Action.TORQUE_OFF,
    }


def test_run_state_codes() -> None:
    # the run file's and the DBC's table: 0 idle, 1 running, 2 stopping, 3 estop, 5 spin-up
    assert {phase: int(STATE_CODE[phase]) for phase in PHASES} == {
        Phase.SPIN_UP: 5,
        Phase.RUNNING: 1,
        Phase.STOPPING: 2,
        Phase.ESTOP: 3,
        Phase.SETTLING: 2,
        Phase.SAFE: 0,
    }
    assert STATE_CODE[Phase.SAFE] is RunStateCode.IDLE


def test_end_status() -> None:
    assert end_status(None) == EndStatus.COMPLETED
    assert end_status(Reason.OPERATOR) == EndStatus.ABORTED
    assert end_status("lost link") == EndStatus.ABORTED
