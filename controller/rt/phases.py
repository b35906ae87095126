"""A run's phases as pure decisions: what each trigger does to a run in each phase, what the
bench is commanded in each phase, and how a run that ended is counted. No bus, clock or
process: the control loop (:mod:`controller.rt.loop`) and the worker's run engine
(:mod:`controller.rt.engine`) act on these, tests check them alone.

Phases (:class:`~controller.vocabulary.Phase`): [``spin-up`` ->] ``running`` -> ``stopping``
(controlled stop) or ``estop`` -> ``settling`` (torque off at rest) -> ``safe``. A trigger
either moves the run to another phase, or only gives the run its reason (the first reason a
run is given stays: it is why the run ended), or does nothing:

- a controlled stop (stop request, cycle end, limit ``stop``, overrun burst, a spin-up that
  did not reach the start speed) acts only on a running run or one spinning up; once it
  stops or e-stops, the stop is under way already;
- an e-stop (request, signal, limit ``estop``, lost bench or worker, exception in the loop)
  acts in any phase: it interrupts a controlled stop; a run in an e-stop already, settling or
  safe (at rest with torque off) keeps its phase and takes the reason;
- a row ring about to overflow asks for a controlled stop in any phase (a settling run takes
  its reason: its rows are at risk);
- lost feedback e-stops a run only while the loop controls the shafts (spin-up, running,
  stopping):
  in an e-stop the sensors may be silent; a controlled stop that times out e-stops;
- the worker's own findings (the loop's process died; the batch simulation went unstable)
  make the worker's view of the run an e-stop whatever the loop last said: nobody controls
  the bench any more.

The run's own progress moves it too, without a reason and without telling the worker (no
``state`` event: the worker learns it from the rows and the loop's result): a run whose
shafts are off the cycle's start speed begins with the spin-up, which hands over to running
when it reached the start speed; a controlled stop or an e-stop whose shafts are at rest
settles; a settled run (settling, or wherever the emergency shutdown after an exception in
the loop found it), or an e-stop whose bench is gone (its drives without power), is safe;
an e-stop whose drives do not confirm rest in time ends the loop where it is
(:attr:`Transition.final`: the safe state not confirmed).
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum
from typing import NamedTuple

from controller.vocabulary import EndStatus, Phase, Reason, RunStateCode

__all__ = [
    "ACTION",
    "AT_ONCE",
    "STATE_CODE",
    "Action",
    "Transition",
    "Trigger",
    "end_status",
    "transition",
]


class Trigger(StrEnum):
    """What can change a run's phase. The three requests' values are what the worker's
    requests carry on the pipe to the loop (``(trigger, reason, detail)``)."""

    STOP = "stop"
    """A stop request: operator, server, command line, lost server link."""
    ESTOP = "estop"
    """An e-stop request: server, command line, signal."""
    BENCH_LOST = "bench-lost"
    """The simulated bench's process is gone (the worker saw it die)."""
    WORKER_GONE = "worker gone"
    """The loop's pipe to the worker closed: nobody records the run any more."""
    CYCLE_END = "cycle end"
    """The cycle's last sample is done."""
    LIMIT_STOP = "limit stop"
    """A limit's ``stop`` threshold is crossed."""
    LIMIT_ESTOP = "limit estop"
    """A limit's ``estop`` threshold is crossed."""
    OVERRUN_BURST = "overrun burst"
    """Too many late ticks in the window (:class:`~controller.rt.stats.OverrunBurst`)."""
    RING_NEAR_FULL = "ring near full"
    """The row ring is about to overflow (the worker's reader is behind or dead)."""
    FEEDBACK_LOST = "feedback lost"
    """No sensor frame within the bench's feedback timeout."""
    STOP_TIMEOUT = "stop timeout"
    """The controlled stop did not reach rest within the bench's stop timeout."""
    SPIN_UP_FAILED = "spin-up failed"
    """The spin-up's last tick found a shaft off its start speed (:mod:`controller.rt.spinup`)."""
    LOOP_EXCEPTION = "loop exception"
    """An exception in the loop's code."""
    LOOP_DIED = "loop died"
    """The loop's process ended without a result (killed): the worker's finding."""
    UNSTABLE = "unstable"
    """Pace fast: the batch simulation went unstable (the worker's finding)."""
    SPIN_UP_NEEDED = "spin-up needed"
    """At the run's start the shafts are off the cycle's start speed
    (:func:`~controller.rt.spinup.needed`)."""
    SPIN_UP_DONE = "spin-up done"
    """The spin-up's last tick found both shafts at their start speed: the hand-over."""
    AT_REST = "at rest"
    """A controlled stop's or an e-stop's shafts are at rest (and unloaded, or the drives
    report off at rest)."""
    SETTLED = "settled"
    """Torque off at rest long enough, the drives confirming off."""
    BENCH_GONE = "bench gone"
    """In an e-stop: the simulated bench's process is gone, its drives without power."""
    ESTOP_TIMEOUT = "estop timeout"
    """The e-stop's drives did not confirm rest within the loop's e-stop timeout."""


class Transition(NamedTuple):
    """What a trigger does to a run in a phase."""

    phase: Phase | None
    """The phase the run enters; None: it stays in its phase."""
    keeps_reason: bool
    """Whether the trigger's reason becomes the run's, if the run has none yet."""
    announced: bool = True
    """Whether the loop tells the worker of the new phase (a ``state`` event, and the
    trigger's detail joins the run's); the run's own progress is not announced (its detail,
    if any, is a note on the run's detail)."""
    final: bool = False
    """Whether the loop ends here, in its phase (the safe state not confirmed)."""


_STAY = Transition(None, keeps_reason=False)
_REASON_ONLY = Transition(None, keeps_reason=True)

_ANY = frozenset(Phase)
_RUNNING = frozenset({Phase.SPIN_UP, Phase.RUNNING})
_CONTROLLING = frozenset({Phase.SPIN_UP, Phase.RUNNING, Phase.STOPPING})
_AT_REST = frozenset({Phase.SETTLING, Phase.SAFE})

# per trigger: the phase it asks for, and the phases in which it is heard at all
_ASKS: Mapping[Trigger, tuple[Phase, frozenset[Phase]]] = {
    Trigger.STOP: (Phase.STOPPING, _RUNNING),
    Trigger.ESTOP: (Phase.ESTOP, _ANY),
    Trigger.BENCH_LOST: (Phase.ESTOP, _ANY),
    Trigger.WORKER_GONE: (Phase.ESTOP, _ANY),
    Trigger.CYCLE_END: (Phase.STOPPING, frozenset({Phase.RUNNING})),
    Trigger.SPIN_UP_FAILED: (Phase.STOPPING, frozenset({Phase.SPIN_UP})),
    Trigger.LIMIT_STOP: (Phase.STOPPING, _RUNNING),
    Trigger.LIMIT_ESTOP: (Phase.ESTOP, _ANY),
    Trigger.OVERRUN_BURST: (Phase.STOPPING, _RUNNING),
    Trigger.RING_NEAR_FULL: (Phase.STOPPING, _ANY),
    Trigger.FEEDBACK_LOST: (Phase.ESTOP, _CONTROLLING),
    Trigger.STOP_TIMEOUT: (Phase.ESTOP, frozenset({Phase.STOPPING})),
    Trigger.LOOP_EXCEPTION: (Phase.ESTOP, _ANY),
}
_WORKER_FINDINGS = frozenset({Trigger.LOOP_DIED, Trigger.UNSTABLE})


def _progress(phase: Phase | None, final: bool = False) -> Transition:
    return Transition(phase, keeps_reason=False, announced=False, final=final)


# the run's own progress: per trigger, per phase it is heard in, what it does there
_PROGRESS: Mapping[Trigger, Mapping[Phase, Transition]] = {
    Trigger.SPIN_UP_NEEDED: {Phase.RUNNING: _progress(Phase.SPIN_UP)},
    Trigger.SPIN_UP_DONE: {Phase.SPIN_UP: _progress(Phase.RUNNING)},
    Trigger.AT_REST: {
        Phase.STOPPING: _progress(Phase.SETTLING),
        Phase.ESTOP: _progress(Phase.SETTLING),
    },
    # settled in any phase: the emergency shutdown after an exception in the loop settles the
    # run where the exception found it (an e-stop, mostly)
    Trigger.SETTLED: {phase: _progress(Phase.SAFE) for phase in Phase if phase != Phase.SAFE},
    Trigger.BENCH_GONE: {Phase.ESTOP: _progress(Phase.SAFE)},
    Trigger.ESTOP_TIMEOUT: {Phase.ESTOP: _progress(None, final=True)},
}


def transition(phase: Phase, trigger: Trigger) -> Transition:
    """What ``trigger`` does to a run in ``phase`` (the rules: this module's docstring)."""
    if trigger in _WORKER_FINDINGS:
        return Transition(Phase.ESTOP, keeps_reason=True)
    if trigger in _PROGRESS:
        return _PROGRESS[trigger].get(phase, _STAY)
    asked, heard_in = _ASKS[trigger]
    if phase not in heard_in:
        return _STAY
    if phase in _AT_REST or (asked == Phase.ESTOP and phase == Phase.ESTOP):
        return _REASON_ONLY
    if asked == Phase.ESTOP or phase in _RUNNING:
        return Transition(asked, keeps_reason=True)
    return _STAY  # a controlled stop asked for while stopping or in an e-stop


class Action(StrEnum):
    """What the loop commands the bench in a phase."""

    SPEED_HOLD = "speed hold"
    """The spin-up's speed loop (:class:`~controller.rt.spinup.SpinUp`), drives enabled, the
    test object's drives asked for nothing."""
    CONTROL = "control"
    """The control law's torques, drives enabled."""
    CONTROLLED_STOP = "controlled stop"
    """Brake each shaft at the stop deceleration (:func:`~controller.rt.safety.stop_command`),
    drives enabled."""
    ESTOP = "e-stop"
    """The ``BenchEStop`` frame, zero torque, drives disabled: each drive brakes its shaft
    with its own speed loop."""
    TORQUE_OFF = "torque off"
    """Zero torque, drives disabled (the shafts are at rest)."""


ACTION: Mapping[Phase, Action] = {
    Phase.SPIN_UP: Action.SPEED_HOLD,
    Phase.RUNNING: Action.CONTROL,
    Phase.STOPPING: Action.CONTROLLED_STOP,
    Phase.ESTOP: Action.ESTOP,
    Phase.SETTLING: Action.TORQUE_OFF,
    Phase.SAFE: Action.TORQUE_OFF,
}
"""The bench's command in each phase."""

AT_ONCE: frozenset[Phase] = frozenset(
    phase for phase, action in ACTION.items() if action in (Action.ESTOP, Action.TORQUE_OFF)
)
"""The phases that turn the torque off (e-stop, settling, safe): their command takes over in
the tick the run enters them, so the command source that moved the run there does not
command one more tick. A run entering any other phase gets its command from the next tick."""

STATE_CODE: Mapping[Phase, RunStateCode] = {
    Phase.SPIN_UP: RunStateCode.SPIN_UP,
    Phase.RUNNING: RunStateCode.RUNNING,
    Phase.STOPPING: RunStateCode.STOPPING,
    Phase.ESTOP: RunStateCode.ESTOP,
    Phase.SETTLING: RunStateCode.STOPPING,
    Phase.SAFE: RunStateCode.IDLE,
}
"""Each phase's ``run_state`` code (run file column, ``RunState`` on CAN)."""


def end_status(reason: Reason | str | None) -> EndStatus:
    """How a run that ended is counted: completed without a reason, else aborted."""
    return EndStatus.COMPLETED if reason is None else EndStatus.ABORTED
