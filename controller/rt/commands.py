"""Where a tick's dynamometer command comes from: one command source per phase.

Each source is an object with one method, ``command(tick) -> Command``: from what the loop
read and knows of the tick (:class:`TickContext`) it gives the two torques (N m, positive
braking), whether the drives are enabled, whether the ``BenchEStop`` frame goes out, and
what it found that moves the run (a :class:`Report`: a trigger of
:func:`~controller.rt.phases.transition`, with its reason and detail). A source changes no
phase itself and touches no bus or clock: the loop (:mod:`controller.rt.loop`) applies the
report, limits, quantises and sends; the time comes in the tick (``now_s``).

- :class:`ControlLaw`: ``controller_step`` on the sensors' readings (running);
- :class:`OpenLoop`: an open-loop experiment's schedule (running);
- :class:`SpinUpHold`: the spin-up's speed loop (:class:`~controller.rt.spinup.SpinUp`),
  handing over or failing at its last tick;
- :class:`ControlledStop`: braking at the bench's stop deceleration to rest
  (:func:`~controller.rt.safety.stop_command`), at most a slew step a tick, within the
  bench's stop timeout;
- :class:`EStop`: zero torque, drives disabled, ``BenchEStop``, until the drives report
  rest (or the bench is gone, or :data:`ESTOP_TIMEOUT_S` passed);
- :class:`Settling`: torque off at rest for :data:`SETTLE_TICKS`, the drives confirming off;
- :class:`TorqueOff`: zero torque, drives disabled (the safe state; a source missing).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from controller.control.course import course_lookup, sprocket_target_rad_s
from controller.control.records import Record
from controller.control.setup import controller_start
from controller.control.step import controller_step
from controller.data.bench import BenchConfig
from controller.hw.interface import DRIVE_OFF, Readings
from controller.rt.hull import HullView
from controller.rt.phases import Trigger
from controller.rt.safety import drives_at_rest, slew, stop_command
from controller.rt.spinup import SpinUp
from controller.vocabulary import Reason

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]
Pair = tuple[float, float]
"""A value per side (index 0 left, 1 right)."""

ESTOP_TIMEOUT_S = 30.0
"""An e-stop whose drives have not confirmed rest within this has not reached the safe state."""
SETTLE_TICKS = 25
"""Torque off at rest for this long (50 ms), drives confirming off, before the run ends."""


class TickContext(NamedTuple):
    """What a command source sees of a tick (a tuple: one is made every tick)."""

    tick: int
    """The loop's tick k (from 0: frame counters, the spin-up's ticks)."""
    sample: int
    """The cycle's sample of the tick (``tick`` - the spin-up's length; negative in it)."""
    schedule_index: int
    """The cycle's sample whose values the tick uses (``sample`` clamped to the cycle)."""
    readings: Readings | None
    """The newest readings, fresh or not (None: none yet)."""
    prev_cmd_nm: Pair
    """The command sent last tick (N m, quantised)."""
    dt_s: float
    """The time step of the tick (s): the true elapsed time in real time, h in lockstep."""
    now_s: float
    """The monotonic clock (s), for the stop paths' timeouts."""
    run_reason: Reason | None = None
    """The run's reason so far (None: none yet)."""
    bench_gone: bool = False
    """Whether the simulated bench's process is gone (its drives without power)."""


class Report(NamedTuple):
    """What a source found that moves the run (:func:`~controller.rt.phases.transition`)."""

    trigger: Trigger
    reason: Reason | None = None
    detail: str = ""


class Command(NamedTuple):
    """A tick's dynamometer command, before limits and quantisation."""

    torque_nm: Pair
    """Per side (N m, positive braking)."""
    enable: bool = True
    """Whether the drives are enabled."""
    estop: bool = False
    """Whether ``BenchEStop`` goes out (first: the drives brake with their own speed loop)."""
    report: Report | None = None
    """What moves the run, if anything."""


TORQUE_OFF = Command((0.0, 0.0), enable=False)
"""Zero torque, drives disabled."""
ESTOP_COMMAND = Command((0.0, 0.0), enable=False, estop=True)
"""The e-stop's command: ``BenchEStop``, zero torque, drives disabled."""


class CommandSource(Protocol):
    """Where a phase's commands come from."""

    def command(self, tick: TickContext) -> Command: ...


class ControlLaw:
    """Running: the control law (``controller_step``, the emulation core's step, the one the
    batch simulator runs) on the sensors' readings, with the tick's ``dt_s`` and the cycle's
    slope (rad) at its sample. ``params``: ``controller_params``'s record. Its state begins
    at the bench's readings (``controller_start``, bumpless): at the run's start (``first``),
    and again when the loop says so (:meth:`start`: after a spin-up).

    ``course`` (a course's table, ``controller.data.course_run``; empty: none): every tick
    the slope, the targets and the terrain are looked up at the hull's distance
    (:attr:`looked`: left and right target rad/s, slope rad, curvature 1/m, terrain row,
    target km/h), as the batch simulator does; ``tread_m`` for the curvature."""

    def __init__(
        self,
        params: Record,
        slope_rad: Sequence[float],
        first: Readings,
        course: FloatArray | None = None,
        tread_m: float = 0.0,
    ) -> None:
        self.params = params
        self.slope_rad = slope_rad
        self.state: Record = None
        self.course = course if course is not None and course.shape[0] else None
        self.tread_m = tread_m
        self.looked = np.zeros(6)
        self._cursor = 0
        self.hull: HullView
        """The state's vehicle fields, read fast (made anew with each state)."""
        self.start(first)

    def start(self, r: Readings) -> None:
        """The emulation's state from the bench's readings ``r`` (bumpless)."""
        slope0 = self.slope_rad[0] if self.course is None else float(self.course[0, 1])
        self.state = controller_start(
            self.params, (*r.torque_nm, *r.speed_rad_s), r.drive_torque_nm, slope0
        )
        self.hull = HullView(self.state, self.params)
        if self.course is not None:
            self.look_up()

    def look_up(self) -> None:
        """The course at the hull's distance into :attr:`looked` (and the terrain's row)."""
        assert self.course is not None
        self._cursor = course_lookup(
            self.course, self.hull.hull[1], self._cursor, self.tread_m, self.looked
        )
        self.hull.terrain_index = int(self.looked[4])

    @property
    def course_end_reached(self) -> bool:
        """On a course: the hull has reached its last ``s_m``."""
        return self.course is not None and self.hull.hull[1] >= self.course[-1, 0]

    def hull_targets(self, value: Pair) -> Pair:
        """The driver's sprocket targets for hull targets ``value`` (rad/s): on soil each
        side's :func:`~controller.control.course.sprocket_target_rad_s` of its slip and thrust
        (the vehicle's state the controller sends, ``VehicleState``; the batch simulator's
        driver the same); on hard ground ``value`` itself."""
        if not self.hull.soil:
            return value
        slip, thrust = self.hull.slip, self.hull.thrust_n
        return (
            float(sprocket_target_rad_s(value[0], float(slip[0]), float(thrust[0]))),
            float(sprocket_target_rad_s(value[1], float(slip[1]), float(thrust[1]))),
        )

    @property
    def reference_rad_s(self) -> Pair:
        """Each side's reference speed (rad/s) as the state has it (before this tick's step)."""
        return self.hull.reference_rad_s

    def command(self, tick: TickContext) -> Command:
        r = tick.readings
        if r is None:
            return TORQUE_OFF
        (tl, tr), (wl, wr) = r.torque_nm, r.speed_rad_s
        if self.course is not None:
            self.look_up()
            slope = float(self.looked[2])
        else:
            slope = self.slope_rad[tick.schedule_index]
        return Command(controller_step(self.state, self.params, tl, tr, wl, wr, slope, tick.dt_s))


class OpenLoop:
    """Running an open-loop experiment: the schedule's torques (N m per side) at the tick's
    sample, drives enabled, whatever the readings."""

    def __init__(self, schedule_nm: Sequence[Pair]) -> None:
        self.schedule_nm = schedule_nm

    @classmethod
    def of(cls, schedule_nm: FloatArray, n_samples: int) -> OpenLoop:
        """The source of a schedule ((n, 2) N m) for a cycle of ``n_samples``: its length."""
        if schedule_nm.shape != (n_samples, 2):
            raise ValueError(
                f"open_loop_nm: shape {schedule_nm.shape}, the cycle needs ({n_samples}, 2)"
            )
        return cls([(float(a), float(b)) for a, b in schedule_nm])

    def command(self, tick: TickContext) -> Command:
        return Command(self.schedule_nm[tick.schedule_index])


class SpinUpHold:
    """The spin-up: the speed loop's commands (:meth:`~controller.rt.spinup.SpinUp.command`),
    moved at most ``step_nm`` a tick; its last tick (sample -1) hands over to running when
    both shafts are at their start speed (:attr:`Trigger.SPIN_UP_DONE`), and stops the run
    otherwise (:attr:`Trigger.SPIN_UP_FAILED`)."""

    def __init__(self, spin: SpinUp, step_nm: float) -> None:
        self.spin = spin
        self.step_nm = step_nm

    def reference_rad_s(self, tick: int) -> Pair:
        """Each side's reference speed (rad/s) at spin-up tick ``tick``."""
        return self.spin.reference(tick, 0)[0], self.spin.reference(tick, 1)[0]

    def command(self, tick: TickContext) -> Command:
        r = tick.readings
        if r is None:
            return TORQUE_OFF
        cmd = slew(self.spin.command(tick.tick, r.speed_rad_s), tick.prev_cmd_nm, self.step_nm)
        if tick.sample != -1:
            return Command(cmd)
        if self.spin.reached(r.speed_rad_s):
            log.warning("spin-up done at %.2f/%.2f rad/s", *r.speed_rad_s)
            return Command(cmd, report=Report(Trigger.SPIN_UP_DONE))
        (wl, wr), (tl, tr) = r.speed_rad_s, self.spin.targets
        detail = (
            f"the spin-up did not reach the start speed: shafts at {wl:.3f}/{wr:.3f} rad/s,"
            f" start speed {tl:.3f}/{tr:.3f} rad/s"
        )
        return Command(cmd, report=Report(Trigger.SPIN_UP_FAILED, Reason.FAULT, detail))


class StopWatch:
    """When the run's stop began (monotonic s): the first tick of its controlled stop or of
    its e-stop. An e-stop after a controlled stop counts from the controlled stop's start."""

    def __init__(self) -> None:
        self.started_s: float | None = None

    def elapsed_s(self, now_s: float) -> float:
        """Seconds since the stop began (starting it now if it has not)."""
        if self.started_s is None:
            self.started_s = now_s
        return now_s - self.started_s


class ControlledStop:
    """The controlled stop: brake each shaft at the bench's stop deceleration
    (:func:`~controller.rt.safety.stop_command`), at most ``step_nm`` a tick from the last
    command, drives enabled; at rest and unloaded, :attr:`Trigger.AT_REST`; not at rest
    within the bench's ``safety.stop_timeout_s``, :attr:`Trigger.STOP_TIMEOUT`."""

    def __init__(self, bench: BenchConfig, step_nm: float, watch: StopWatch) -> None:
        self.bench = bench
        self.step_nm = step_nm
        self.watch = watch

    def command(self, tick: TickContext) -> Command:
        r = tick.readings
        if r is None:
            return TORQUE_OFF
        elapsed_s = self.watch.elapsed_s(tick.now_s)
        cmd, at_rest = stop_command(r, self.bench)
        cmd = slew(cmd, tick.prev_cmd_nm, self.step_nm)
        if at_rest:
            return TORQUE_OFF._replace(report=Report(Trigger.AT_REST))
        if elapsed_s > self.bench.safety.stop_timeout_s:
            # the event carries the run's reason: an operator's stop that timed out
            reason = tick.run_reason or Reason.FAULT
            return Command(
                cmd, report=Report(Trigger.STOP_TIMEOUT, reason, "controlled stop timed out")
            )
        return Command(cmd)


class EStop:
    """The e-stop: ``BenchEStop``, zero torque, drives disabled (each drive brakes its shaft
    with its own speed loop) until both drives report off at rest
    (:func:`~controller.rt.safety.drives_at_rest`: :attr:`Trigger.AT_REST`); a bench that is
    gone is safe (:attr:`Trigger.BENCH_GONE`); no rest within ``timeout_s`` of the stop's
    start, :attr:`Trigger.ESTOP_TIMEOUT`."""

    def __init__(self, watch: StopWatch, timeout_s: float = ESTOP_TIMEOUT_S) -> None:
        self.watch = watch
        self.timeout_s = timeout_s

    def command(self, tick: TickContext) -> Command:
        elapsed_s = self.watch.elapsed_s(tick.now_s)
        r = tick.readings
        if tick.bench_gone:
            gone = Report(
                Trigger.BENCH_GONE, None, "the bench is gone: its drives are without power"
            )
            return ESTOP_COMMAND._replace(report=gone)
        if r is not None and drives_at_rest(r):
            return ESTOP_COMMAND._replace(report=Report(Trigger.AT_REST))
        if elapsed_s > self.timeout_s:
            timeout = Report(Trigger.ESTOP_TIMEOUT, None, "safe state not confirmed (no feedback)")
            return ESTOP_COMMAND._replace(report=timeout)
        return ESTOP_COMMAND


class Settling:
    """Settling: torque off at rest; after ``ticks`` ticks of it with both drives reporting
    off, :attr:`Trigger.SETTLED`. A run settles once (the count starts at its first tick)."""

    def __init__(self, ticks: int = SETTLE_TICKS) -> None:
        self.ticks = ticks
        self.count = 0

    def command(self, tick: TickContext) -> Command:
        self.count += 1
        r = tick.readings
        if (
            self.count >= self.ticks
            and r is not None
            and all(s == DRIVE_OFF for s in r.drive_status)
        ):
            return TORQUE_OFF._replace(report=Report(Trigger.SETTLED))
        return TORQUE_OFF


class TorqueOff:
    """Zero torque, drives disabled (the safe state)."""

    def command(self, tick: TickContext) -> Command:
        return TORQUE_OFF
