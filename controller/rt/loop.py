"""The 500 Hz control loop, as it runs in its own process (:mod:`controller.rt.loop_process`).

Per tick k (the pace's pacer: absolute deadlines; lockstep: no waiting, same code path,
:mod:`controller.rt.pacing`):

1. the requests (stop, e-stop) on the pipe are taken;
2. the sensor readings of sample k are read (``BenchBackend.read``);
3. the phase's command source (:mod:`controller.rt.commands`: the control law, the
   open-loop schedule, the spin-up, the controlled stop, the e-stop, settling) gives the
   dynamometer commands, with the pace's dt; what it reports moves the run;
4. the limits are checked on what was read and commanded (:mod:`controller.rt.safety`);
5. the commands, quantised, go out (``DynoTorqueCmd``) with the drive demand of sample
   k + 1 (``DriverDemand``); every 5th tick a heartbeat;
6. the row (run-file columns, then the tick's timing: :mod:`controller.rt.rows`) goes into
   the shared-memory ring.

Nothing else happens here: the recorder, analysis, telemetry and server link are the
worker's, reading the ring. Requests and events cross on a pipe the loop only polls.

Phases: [``spin-up``, :mod:`controller.rt.spinup`] ``running`` -> ``stopping`` (controlled
stop) or ``estop`` (every drive brakes its shaft) -> ``settling`` (torque off at rest) ->
``safe``. What moves a run between them, and what each phase commands, is
:mod:`controller.rt.phases`: every phase change here is one of its transitions.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from controller.clock.pacer import Tick
from controller.control.setup import controller_params
from controller.data.bench import BenchConfig
from controller.data.course_run import HARD_GROUND, Ground
from controller.data.cycle import Cycle, check_turns
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_SPEED, R_COMMAND, quantise
from controller.hw.interface import BenchBackend, Readings
from controller.rt.alarms import Alarms
from controller.rt.commands import (
    ESTOP_COMMAND,
    SETTLE_TICKS,
    Command,
    CommandSource,
    ControlLaw,
    ControlledStop,
    EStop,
    OpenLoop,
    Settling,
    SpinUpHold,
    StopWatch,
    TickContext,
    TorqueOff,
)
from controller.rt.hull import NO_VEHICLE
from controller.rt.link import WorkerLink
from controller.rt.pacing import loop_pace
from controller.rt.phases import ACTION, AT_ONCE, STATE_CODE, Action, Trigger, transition
from controller.rt.ring import RowRing
from controller.rt.rows import RingRow, TickTiming
from controller.rt.safety import LimitChecker, stop_step_nm
from controller.rt.schedule import CycleSchedule
from controller.rt.shutdown import drive_to_rest
from controller.rt.spinup import SpinUp, needed
from controller.rt.stats import OverrunBurst
from controller.vocabulary import Pace, Phase, Reason, RunStateCode

__all__ = [
    "HEARTBEAT_TICKS",
    "OVERRUN_BURST_DETAIL",
    "RING_CHECK_TICKS",
    "RING_STOP_FILL",
    "SETTLE_TICKS",
    "VEHICLE_STATE_TICKS",
    "ControlLoop",
    "LoopResult",
]

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]
Pair = tuple[float, float]

HEARTBEAT_TICKS = 5
"""The controller's heartbeat goes out every this many ticks (10 ms)."""
VEHICLE_STATE_TICKS = 10
"""``VehicleState`` (the emulated hull) goes out every this many ticks (20 ms: 50 Hz)."""
RING_STOP_FILL = 0.75
"""Ring this full (the worker's reader is behind or dead): controlled stop, before any loss."""
RING_CHECK_TICKS = 25
"""How often (ticks: 50 ms) the loop looks at the row ring's fill."""

OVERRUN_BURST_DETAIL = "loop overrun burst"
"""The stop detail of a run that an overrun burst stopped (its record, log and events)."""

_WATCHES_FEEDBACK = frozenset({Action.SPEED_HOLD, Action.CONTROL, Action.CONTROLLED_STOP})
"""The actions during which silent sensors are lost feedback: every one that commands
torque from what the sensors read (the spin-up's speed loop too: on stale speeds it would
drive the shafts blind). In an e-stop or with the torque off they may be silent."""
_NO_REFERENCE = (math.nan, math.nan)


@dataclass
class LoopResult:
    """How the loop ended (sent to the worker at the end)."""

    phase: Phase
    reason: Reason | None
    detail: str
    ticks: int
    safe: bool
    alarms: list[dict[str, Any]] = field(default_factory=list)
    ring_lost: int = 0


class ControlLoop:
    """Runs ``cycle`` on an opened ``backend``, rows into ``ring``, talk on ``conn``
    (:class:`~controller.rt.link.WorkerLink`).

    ``open_loop_nm`` ((n, 2), N m, the cycle's length): an open-loop experiment (the bench
    identification's, :mod:`controller.rt.experiments`): while running, the dynamometers are
    commanded this schedule instead of the control law's output, and there is no reference
    speed to track (the ``omega_ref`` columns are NaN, the tracking-error limit is not
    checked). Every other limit, phase and stop path is the same.

    ``start_speed_rad_s`` (rad/s, the shafts' mean; None: the bench starts where it is):
    where the cycle starts. Shafts elsewhere are first brought to it by a spin-up
    (:class:`~controller.rt.spinup.SpinUp`: rows with negative ``t_s`` and ``k``; one that
    does not reach the speed stops the run before the cycle's first sample).
    """

    pending_signal: ClassVar[tuple[str, str, str] | None] = None
    """A request a signal handler left for the loop (the handler may not do more)."""

    def __init__(
        self,
        backend: BenchBackend,
        profile: VehicleProfile,
        bench: BenchConfig,
        cycle: Cycle,
        law: str,
        pace: Pace,
        ring: RowRing,
        conn: Connection | None,
        open_loop_nm: FloatArray | None = None,
        start_speed_rad_s: float | None = None,
        ground: Ground = HARD_GROUND,
    ) -> None:
        self.backend, self.profile, self.bench, self.cycle = backend, profile, bench, cycle
        self.pace = pace
        self._pace = loop_pace(pace, bench)
        self.ring = ring
        self._link = WorkerLink(conn)
        self.h = bench.sample_time_s
        check_turns(cycle, profile.steering.tread_m if profile.steering else None)
        self.ground = ground
        terrains = ground.terrains
        self.cp = controller_params(
            profile,
            bench,
            law,
            steer=cycle.turns,
            terrains=terrains.soils if terrains.soft else (),
            terrain_codes=terrains.codes,
        )
        self.burst = OverrunBurst(bench.safety.overrun_limit, bench.safety.overrun_window)
        self.phase = Phase.RUNNING
        self.reason: Reason | None = None
        self.detail = ""
        self.alarms = Alarms()
        self.k = 0
        """The tick (from 0: frame counters, lockstep's samples)."""
        self.k0 = 0
        """Ticks before the cycle's first sample (the spin-up's): tick k is sample k - k0."""
        self._start_speed = start_speed_rad_s
        self.bench_gone = False
        self._ended = False  # the loop gave up (the safe state not confirmed)
        self._prev_cmd = (0.0, 0.0)
        self._schedule = CycleSchedule(profile, cycle)
        self._row = RingRow(self._schedule, self.h)
        self._open_loop = (
            OpenLoop.of(open_loop_nm, cycle.n_samples) if open_loop_nm is not None else None
        )
        self._step = backend.resolution[R_COMMAND]
        self._limit_checker = LimitChecker(bench)
        self._stop_step = stop_step_nm(bench)
        self._spin: SpinUpHold | None = None
        self._law: ControlLaw | None = None
        self._sources: dict[Phase, CommandSource] = {}
        self._last_fresh_ns = 0

    # --- requests and events ----------------------------------------------------------

    def _take_requests(self) -> None:
        if ControlLoop.pending_signal is not None:
            _, reason, detail = ControlLoop.pending_signal
            ControlLoop.pending_signal = None
            self._on(Trigger.ESTOP, Reason(reason), detail)
        for trigger, reason, detail in self._link.requests():
            if trigger == Trigger.BENCH_LOST:
                self.bench_gone = True
            self._on(trigger, reason, detail)

    @property
    def conn(self) -> Connection | None:
        """The pipe to the worker (None: the worker is gone, or there is none)."""
        return self._link.conn

    @property
    def sample(self) -> int:
        """The cycle's sample of this tick (negative in the spin-up)."""
        return self.k - self.k0

    def _event(self, kind: str, data: dict[str, Any]) -> None:
        self._link.send(kind, {"k": max(self.sample, 0), **data})

    def _on(self, trigger: Trigger, reason: Reason | None, detail: str) -> None:
        """What ``trigger`` does to the run (:func:`~controller.rt.phases.transition`): a
        new phase, told to the worker, or only the run's reason (the first one stays); the
        run's own progress is not told (its detail, if any, is a note on the run's)."""
        step = transition(self.phase, trigger)
        if step.keeps_reason and reason is not None and self.reason is None:
            self.reason = reason
        self._ended = self._ended or step.final
        if not step.announced:
            if detail:
                self.detail += f"; {detail}"
            if step.phase is not None:
                self.phase = step.phase
            return
        if step.phase is None:
            return
        log.warning("%s at sample %d: %s", step.phase, self.sample, detail)
        self.phase = step.phase
        self.detail = detail if not self.detail else f"{self.detail}; {detail}"
        self._event(
            "state",
            {"phase": str(step.phase), "reason": str(reason) if reason else None, "detail": detail},
        )

    # --- the loop ---------------------------------------------------------------------

    def run(self, first: Readings) -> LoopResult:
        self._begin(first)
        pacer = self._pace.pacer()
        self._last_fresh_ns = time.perf_counter_ns()
        self.backend.latest()  # what queued since open(): a full queue drops the answer
        self.backend.send_demand(0, *self._schedule.demand(-self.k0, self.phase == Phase.RUNNING))
        pacer.start()
        while self.phase != Phase.SAFE:
            if not self._tick(pacer.wait()):
                break  # the e-stop's safe state not confirmed
        return self.result()

    def _begin(self, first: Readings) -> None:
        """The run's start from the bench's readings ``first``: the control law's state, the
        spin-up if the shafts are off the start speed, each phase's command source."""
        tread = self.profile.steering.tread_m if self.profile.steering is not None else 0.0
        law = self._law = ControlLaw(
            self.cp, self._schedule.slope_rad, first, self.ground.table, tread
        )
        self._prev_cmd = first.drive_torque_nm
        speed = self._start_speed
        start = None if speed is None else self._schedule.start_speeds(speed)
        if start is not None and needed(first.speed_rad_s, start):
            spin = SpinUp(self.bench, first.speed_rad_s, start)
            self._spin = SpinUpHold(spin, self._stop_step)
            self.k0 = spin.ticks
            self._on(Trigger.SPIN_UP_NEEDED, None, "")
            log.warning(
                "spin-up from %.2f/%.2f to %.2f/%.2f rad/s in %d ticks",
                *first.speed_rad_s,
                *start,
                self.k0,
            )
            self._event("spin-up", {"ticks": self.k0, "targets_rad_s": list(start)})
        watch = StopWatch()  # one stop: an e-stop after a controlled stop counts from its start
        self._sources = {
            Phase.SPIN_UP: TorqueOff() if self._spin is None else self._spin,
            Phase.RUNNING: law if self._open_loop is None else self._open_loop,
            Phase.STOPPING: ControlledStop(self.bench, self._stop_step, watch),
            Phase.ESTOP: EStop(watch),
            Phase.SETTLING: Settling(),
            Phase.SAFE: TorqueOff(),
        }

    def _tick(self, tick: Tick) -> bool:
        """One tick; False: the loop gives up (the e-stop's safe state not confirmed)."""
        t_work = time.perf_counter_ns()
        k = self.k
        sample = k - self.k0
        if sample > 0:  # the cycle's clock starts at its first sample
            self._row.late_ticks += tick.skipped
        self._take_requests()
        self._cycle_end(sample)
        entered = self.phase
        latest = self._read(k)
        law = self._law
        assert law is not None, "run() begins the run"
        spun_up = self._spin is not None
        if sample == 0 and entered == Phase.RUNNING and spun_up and latest is not None:
            law.start(latest)  # after the spin-up the emulation starts where the bench is
        reference = self._reference(k, sample, law)
        hull = law.hull.hull  # before the step
        dt = self._pace.dt_s(tick)
        command = self._command(self._context(k, sample, latest, dt))
        if self._ended:
            return False
        if latest is not None:
            self._limits(latest, command.torque_nm, reference, dt)
        if ACTION[self.phase] == Action.ESTOP:  # a limit's e-stop too: the drives brake now
            command = ESTOP_COMMAND
        cmd = self._send(k, sample, command)
        handing_over = self.phase == Phase.RUNNING and entered != Phase.RUNNING
        state = RunStateCode.SPIN_UP if handing_over else STATE_CODE[self.phase]
        self._put_row(sample, latest, reference, cmd, state, law, hull)
        self._record(tick, t_work, k, latest)
        self.k += 1
        return True

    def _cycle_end(self, sample: int) -> None:
        """The cycle's end: its last sample done; on a course the hull at its last ``s_m``
        (completed) or, at the course's time limit, a limit stop saying where it stuck."""
        law, course = self._law, self.ground.course
        if course is not None and law is not None and self.phase == Phase.RUNNING:
            if law.course_end_reached:
                self._on(Trigger.CYCLE_END, None, "course complete")
            elif sample == self._schedule.n:
                state = law.state
                detail = course.stuck_detail(state.s_hull_m, state.v_hull_m_s * 3.6)
                self._on(Trigger.LIMIT_STOP, Reason.LIMIT, detail)
        elif sample == self._schedule.n:
            self._on(Trigger.CYCLE_END, None, "cycle complete")

    def _put_row(
        self,
        sample: int,
        latest: Readings | None,
        reference: Pair,
        cmd: Pair,
        state: RunStateCode,
        law: ControlLaw,
        hull: Pair,
    ) -> None:
        """The tick's run-file row, with the emulated vehicle's columns (the hull's speed
        and distance ``hull`` at the tick, as ``omega_ref``; the slips and thrusts of its
        step) and, while running, a course's looked-up slope, target and curvature."""
        vehicle = NO_VEHICLE if self._open_loop is not None else law.hull.columns(hull)
        course = None
        if law.course is not None and state == RunStateCode.RUNNING:
            looked = law.looked
            course = (math.degrees(looked[2]), float(looked[5]), float(looked[3]))
        self._row.put_sample(sample, latest, reference, cmd, state, vehicle, course)

    def _read(self, k: int) -> Readings | None:
        """Tick k's readings (the newest ones if none came); no fresh ones for the pace's
        feedback timeout while the loop controls the shafts: lost feedback."""
        controlling = ACTION[self.phase] in _WATCHES_FEEDBACK
        readings = self.backend.read(k, self._pace.read_wait_s(controlling))
        now = time.perf_counter_ns()
        if readings is not None:
            self._last_fresh_ns = now
            return readings
        silent_ns = now - self._last_fresh_ns
        if controlling and silent_ns / 1e9 >= self._pace.feedback_timeout_s:
            self._on(
                Trigger.FEEDBACK_LOST,
                Reason.FAULT,
                f"lost CAN feedback: no sensor frame for {silent_ns / 1e6:.0f} ms",
            )
        return self.backend.latest()

    def _reference(self, k: int, sample: int, law: ControlLaw) -> Pair:
        """Each side's reference speed (rad/s) of tick k: the spin-up's before the cycle,
        then the control law's (before its step); none in an open-loop experiment."""
        if self._spin is not None and sample < 0:
            return self._spin.reference_rad_s(k)
        return law.reference_rad_s if self._open_loop is None else _NO_REFERENCE

    def _context(self, k: int, sample: int, latest: Readings | None, dt: float) -> TickContext:
        return TickContext(
            tick=k,
            sample=sample,
            schedule_index=self._schedule.index(sample),
            readings=latest,
            prev_cmd_nm=self._prev_cmd,
            dt_s=dt,
            now_s=time.monotonic(),
            run_reason=self.reason,
            bench_gone=self.bench_gone,
        )

    def _command(self, tick: TickContext) -> Command:
        """The phase's command source's command; what it reports moves the run, and a run
        moved into a phase that turns the torque off gets that phase's command at once."""
        command = self._sources[self.phase].command(tick)
        while command.report is not None:
            before = self.phase
            self._on(*command.report)
            if self._ended or self.phase == before or self.phase not in AT_ONCE:
                break
            command = self._sources[self.phase].command(tick)
        return command

    def _send(self, k: int, sample: int, command: Command) -> Pair:
        """Tick k's batch: the commands, quantised, and the demand of the next sample (what
        the vehicle's drive applies at its next sample), the heartbeat every 5th tick,
        ``VehicleState`` every 10th; the commands sent."""
        torque = command.torque_nm
        cmd = (quantise(torque[0], self._step), quantise(torque[1], self._step))
        running = self.phase == Phase.RUNNING
        mode, value = self._schedule.demand(sample + 1, running)
        law = self._law
        if running and law is not None and mode[0] == DEMAND_SPEED:
            if law.course is not None:
                value = (float(law.looked[0]), float(law.looked[1]))
            value = law.hull_targets(value)
        heartbeat = int(STATE_CODE[self.phase]) if k % HEARTBEAT_TICKS == 0 else None
        vehicle = None
        if law is not None and self._open_loop is None and k % VEHICLE_STATE_TICKS == 0:
            vehicle = law.hull.vehicle_state()
        self.backend.send_tick(
            k, cmd, command.enable, mode, value, heartbeat, command.estop, vehicle
        )
        self._prev_cmd = cmd
        return cmd

    def _record(self, tick: Tick, t_work_ns: int, k: int, latest: Readings | None) -> None:
        """The row of tick k, with its timing, into the ring; the ring's fill and the
        overruns watched."""
        if k % RING_CHECK_TICKS == 0 and self.ring.fill() >= RING_STOP_FILL:
            self._on(
                Trigger.RING_NEAR_FULL,
                Reason.FAULT,
                "the row ring is about to overflow (the worker's reader is behind)",
            )
        rtt = latest.rtt_ns if latest is not None and latest.rtt_ns else math.nan
        timing = TickTiming(
            period_error_ns=tick.period_error_ns,
            can_rtt_ns=rtt,
            overrun=float(tick.overrun),
            skipped=tick.skipped,
            compute_ns=time.perf_counter_ns() - t_work_ns,
        )
        self._row.put_timing(timing)
        self.ring.push(self._row.values)
        if self.burst.update(tick.overrun):
            self._on(Trigger.OVERRUN_BURST, Reason.FAULT, OVERRUN_BURST_DETAIL)

    def result(self) -> LoopResult:
        """How the loop stands (at its end: how it ended)."""
        return LoopResult(
            phase=self.phase,
            reason=self.reason,
            detail=self.detail,
            ticks=self.k,
            safe=self.phase == Phase.SAFE,
            alarms=self.alarms.raised,
            ring_lost=self.ring.lost,
        )

    def abort(self, err: Exception) -> LoopResult:
        """After an exception in the loop: the emergency stop, keeping the data."""
        self._on(Trigger.LOOP_EXCEPTION, Reason.FAULT, f"exception in the loop: {err!r}")
        self.emergency_shutdown()
        return self.result()

    def _limits(self, r: Readings, cmd: Pair, omega_ref: Pair, dt: float) -> None:
        tracking = self.phase == Phase.RUNNING and self._open_loop is None
        check = self._limit_checker.check(r, cmd, self._prev_cmd, omega_ref, dt, tracking)
        if check.level is None:
            return
        for v in check.violations:
            alarm = self.alarms.of(v, self.sample, self._row.time_s(self.sample))
            if alarm is not None:
                self._event("alarm", alarm)
        if check.level == "estop":
            self._on(Trigger.LIMIT_ESTOP, Reason.LIMIT, check.detail)
        elif check.level == "stop":
            self._on(Trigger.LIMIT_STOP, Reason.LIMIT, check.detail)

    def emergency_shutdown(self) -> None:
        """After an exception in the loop: e-stop frames, zero demand, torque off, until the
        drives report rest (bounded in time: :func:`~controller.rt.shutdown.drive_to_rest`),
        each sample's row kept."""
        self.k, settled = drive_to_rest(self.backend, self._pace, self.k, self._shutdown_row)
        if settled:
            self._on(Trigger.SETTLED, None, "")

    def _shutdown_row(self, k: int, latest: Readings | None) -> None:
        self._row.put_sample(k - self.k0, latest, _NO_REFERENCE, (0.0, 0.0), STATE_CODE[self.phase])
        self._row.put_timing(None)
        self.ring.push(self._row.values)
