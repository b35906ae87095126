"""What differs between a realtime and a lockstep loop: one object per pace.

The loop (:mod:`controller.rt.loop`) runs the same code at every pace; its pace object
(:func:`loop_pace`) gives it

- the pacer (:func:`~controller.clock.pacer.make_pacer`: absolute deadlines in real time,
  no waiting in lockstep);
- how long a tick waits for the sensors' frames (:meth:`LoopPace.read_wait_s`) and after
  how long without them the feedback counts as lost (``feedback_timeout_s``);
- the tick's time step (:meth:`LoopPace.dt_s`): the true elapsed time in real time, the
  nominal ``h`` in lockstep (the simulated bench steps only when asked: its time is the
  samples', not the clock's);
- the emergency shutdown's read wait and its pause between samples.

In real time the bus delivers on its own clock: a tick reads what arrived, without waiting.
In lockstep the simulated bench steps frame for frame: a tick waits for its sample's frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from controller.clock.pacer import Pacer, PacingFast, Tick, make_pacer
from controller.data.bench import BenchConfig
from controller.vocabulary import Pace

Sleep = Callable[[float], object]

LOCKSTEP_FEEDBACK_TIMEOUT_S = 2.0
"""Lockstep: how long a sample's sensor frames may take (the simulated bench's speed, not
the bus's: a lockstep run has no clock to keep)."""
LOCKSTEP_ESTOP_WAIT_S = 0.005
"""Lockstep, in an e-stop: the sensors may be silent; wait this long for them per sample."""
SHUTDOWN_READ_WAIT_S = 0.002
"""The emergency shutdown waits this long per sample for the sensors (one tick's worth)."""
LOCKSTEP_SHUTDOWN_READ_WAIT_S = 0.02
"""Lockstep's emergency shutdown: the simulated bench steps only when asked; wait longer."""


class LoopPace(Protocol):
    """What the loop asks of its pace."""

    pace: Pace
    feedback_timeout_s: float
    """No fresh sensor frame for this long (s) while controlling: the feedback is lost."""
    shutdown_read_wait_s: float
    """The emergency shutdown's wait (s) per sample for the sensors."""

    def pacer(self) -> Pacer | PacingFast:
        """A new pacer for the loop's ticks."""
        ...

    def read_wait_s(self, controlling: bool) -> float:
        """How long (s) a tick waits for its sensor frames; ``controlling``: whether the loop
        controls the shafts (else it is in an e-stop or torque off: the sensors may be
        silent)."""
        ...

    def dt_s(self, tick: Tick) -> float:
        """The tick's time step (s), the controller's and the limits' dt."""
        ...

    def shutdown_pause(self) -> None:
        """Between two samples of the emergency shutdown."""
        ...


class RealtimePace:
    """Real time: the pacer's deadlines; no waiting for frames (the bus brings them on its
    own clock); the true elapsed time as dt; the emergency shutdown paced by sleeping a
    sample. Also what a loop at ``pace`` fast would do (unpaced: :class:`PacingFast`); the
    run engine runs the batch simulator at that pace instead."""

    def __init__(
        self, bench: BenchConfig, pace: Pace = Pace.REALTIME, sleep: Sleep = time.sleep
    ) -> None:
        self.pace = pace
        self.h = bench.sample_time_s
        self.feedback_timeout_s = bench.safety.feedback_timeout_s
        self.shutdown_read_wait_s = SHUTDOWN_READ_WAIT_S
        self._sleep = sleep

    def pacer(self) -> Pacer | PacingFast:
        return make_pacer(self.pace, self.h)

    def read_wait_s(self, controlling: bool) -> float:
        return 0.0

    def dt_s(self, tick: Tick) -> float:
        return tick.elapsed_s

    def shutdown_pause(self) -> None:
        self._sleep(self.h)


class LockstepPace:
    """Lockstep: no pacing; a tick waits for its sample's frames (at least
    :data:`LOCKSTEP_FEEDBACK_TIMEOUT_S` while controlling, :data:`LOCKSTEP_ESTOP_WAIT_S`
    otherwise); ``h`` as dt; the emergency shutdown keeps the simulated bench stepping,
    without pausing."""

    pace = Pace.LOCKSTEP

    def __init__(self, bench: BenchConfig) -> None:
        self.h = bench.sample_time_s
        self.feedback_timeout_s = max(bench.safety.feedback_timeout_s, LOCKSTEP_FEEDBACK_TIMEOUT_S)
        self.shutdown_read_wait_s = LOCKSTEP_SHUTDOWN_READ_WAIT_S

    def pacer(self) -> Pacer | PacingFast:
        return make_pacer(self.pace, self.h)

    def read_wait_s(self, controlling: bool) -> float:
        return self.feedback_timeout_s if controlling else LOCKSTEP_ESTOP_WAIT_S

    def dt_s(self, tick: Tick) -> float:
        return self.h

    def shutdown_pause(self) -> None:
        return None


def loop_pace(pace: Pace | str, bench: BenchConfig) -> LoopPace:
    """The loop's pace object for ``pace`` (realtime, lockstep; fast: unpaced)."""
    if pace == Pace.LOCKSTEP:
        return LockstepPace(bench)
    return RealtimePace(bench, Pace(pace))
