"""The 500 Hz control loop, as it runs in its own process (:mod:`controller.rt.loop_process`).

Per tick k (``Pacer``: absolute deadlines; lockstep: no waiting, same code path):

1. the drive demand of sample k goes to the vehicle's drive controller (``DriverDemand``);
2. the sensor readings of sample k are read (``BenchBackend.read``);
3. ``controller_step`` (the emulation core's step, the one the batch simulator runs) gives
   the dynamometer commands, with the true elapsed time as dt;
4. the limits are checked on what was read and commanded (:mod:`controller.rt.safety`);
5. the commands go out (``DynoTorqueCmd``); every 5th tick a heartbeat;
6. the row (run-file columns, then the tick's timing) goes into the shared-memory ring.

Nothing else happens here: the recorder, the analysis, telemetry and the server link are
the worker's, in another process, reading the ring. Requests (stop, e-stop) and events
(phase changes, alarms) cross on a pipe that the loop only polls.

Phases: [``spin-up``: a run that starts at speed on a bench that is not there yet, the
dynamometers bring the shafts to it first, :mod:`controller.rt.spinup`] ``running`` ->
``stopping`` (controlled stop: brake at the bench's
``safety.stop_deceleration_rad_s2``) or ``estop`` (``BenchEStop``: every drive brakes its
shaft with its own speed loop) -> ``settling`` (torque off at rest for 50 ms, drives
confirming off) -> ``safe``. What moves a run between them, and what each phase commands,
is :mod:`controller.rt.phases`.
"""

from __future__ import annotations

import logging
import math
import select
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from controller.clock.pacer import make_pacer
from controller.control.setup import controller_params, controller_start
from controller.control.step import controller_step
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle, check_turns
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_COLUMNS, RUN_FILE_COLUMNS
from controller.data.signals import DEMAND_SPEED, DEMAND_TORQUE, DEMAND_ZERO, R_COMMAND, quantise
from controller.hw.interface import DRIVE_OFF, BenchBackend, Readings
from controller.physics.steering import side_target_speeds_rad_s
from controller.rt.limits import Violation
from controller.rt.phases import ACTION, STATE_CODE, Action, Trigger, transition
from controller.rt.ring import RowRing
from controller.rt.safety import LimitChecker, drives_at_rest, slew, stop_command, stop_step_nm
from controller.rt.spinup import SpinUp, needed
from controller.rt.stats import TIMING_COLUMNS, OverrunBurst
from controller.vocabulary import Pace, Phase, Reason, RunStateCode

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]

HEARTBEAT_TICKS = 5
"""The controller's heartbeat goes out every this many ticks (10 ms)."""
ESTOP_TIMEOUT_S = 30.0
"""An e-stop whose drives have not confirmed rest within this has not reached the safe state."""
SETTLE_TICKS = 25
"""Torque off at rest for this long (50 ms), drives confirming off, before the run ends."""
LOCKSTEP_FEEDBACK_TIMEOUT_S = 2.0
"""Lockstep: how long a sample's sensor frames may take (the simulated bench's speed, not
the bus's: a lockstep run has no clock to keep)."""
LOCKSTEP_ESTOP_WAIT_S = 0.005
"""Lockstep, in an e-stop: the sensors may be silent; wait this long for them per sample."""
SHUTDOWN_READ_WAIT_S = 0.002
"""The emergency shutdown waits this long per sample for the sensors (one tick's worth)."""
LOCKSTEP_SHUTDOWN_READ_WAIT_S = 0.02
"""Lockstep's emergency shutdown: the simulated bench steps only when asked; wait longer."""
RING_STOP_FILL = 0.75
"""Ring this full (the worker's reader is behind or dead): controlled stop, before any loss."""
RING_CHECK_TICKS = 25
"""How often (ticks: 50 ms) the loop looks at the row ring's fill."""
ALARM_MEMORY = 20
"""An alarm repeats only when none of the last 20 alarms had its quantity and level."""

OVERRUN_BURST_DETAIL = "loop overrun burst"
"""The stop detail of a run that an overrun burst stopped (its record, log and events)."""

RING_COLUMNS = (*RUN_FILE_COLUMNS, *TIMING_COLUMNS)
"""A ring row: the run file's columns, then the tick's timing (the worker's LoopStats)."""
_N_RUN = len(RUN_COLUMNS)
_N_FILE = len(RUN_FILE_COLUMNS)


def run_file_row(
    k: int,
    t_s: float,
    slope_deg: float,
    v_target_kmh: float,
    curvature_1_m: float,
    omega_ref_rad_s: tuple[float, float],
    r: Readings | None,
    cmd_nm: tuple[float, float],
    state: int,
) -> tuple[float, ...]:
    """Sample k as the run file records it (``RUN_FILE_COLUMNS``; the load columns ``T_ref``,
    ``T_act`` and ``mu`` are the recorder's): on a bench the speed and torque columns hold
    the sensors' readings, ``T_D`` the drives' reported torque; ``omega_ref_rad_s`` is each
    side's reference speed (the ``omega_ref_rad_s`` column their mean)."""
    nan = math.nan
    sl: float
    sr: float
    if r is not None:
        (tl, tr), (wl, wr) = r.torque_nm, r.speed_rad_s
        (dl, dr), (sl, sr) = r.drive_torque_nm, r.drive_status
        vl, vr = r.drive_speed_rad_s
    else:
        tl = tr = wl = wr = dl = dr = sl = sr = vl = vr = nan
    # t, slope, v_target, omega_ref, omega_act l r, omega_meas l r, T_d l r, T_d_meas l r,
    # T_D_cmd l r, T_D l r, T_ref_total, T_act_total, mu, curvature, omega_ref l r,
    # T_ref l r, T_act l r, mu l r, k, state, drive status l r, drive speed l r
    ref_l, ref_r = omega_ref_rad_s
    return (
        t_s,
        slope_deg,
        v_target_kmh,
        0.5 * (ref_l + ref_r),
        wl,
        wr,
        wl,
        wr,
        tl,
        tr,
        tl,
        tr,
        cmd_nm[0],
        cmd_nm[1],
        dl,
        dr,
        nan,
        nan,
        nan,
        curvature_1_m,
        ref_l,
        ref_r,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        k,
        int(state),
        sl,
        sr,
        vl,
        vr,
    )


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
    """Runs ``cycle`` on an opened ``backend``, rows into ``ring``, talk on ``conn``.

    ``open_loop_nm`` ((n, 2), N m, the cycle's length): an open-loop experiment (the bench
    identification's, :mod:`controller.rt.experiments`): while running, the dynamometers are
    commanded this schedule instead of the control law's output, and there is no reference
    speed to track (the ``omega_ref`` columns are NaN, the tracking-error limit is not
    checked). Every other limit, phase and stop path is the same.

    ``start_speed_rad_s`` (rad/s, the shafts' mean; in a turn each side's in the ratio of
    the cycle's first target speeds): where the cycle starts. When the bench's shafts
    are elsewhere (a bench at rest, a run that starts at 45 km/h), the run begins with a
    spin-up (:class:`~controller.rt.spinup.SpinUp`): its rows have negative ``t_s`` and
    ``k`` and ``run_state`` spin-up, and a spin-up that does not reach the start speed stops
    the run (controlled stop) before the cycle's first sample. None: no spin-up (the bench
    starts where it is; an open-loop experiment).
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
    ) -> None:
        self.backend, self.profile, self.bench, self.cycle = backend, profile, bench, cycle
        self.pace = pace
        self.ring, self.conn = ring, conn
        self.h = bench.sample_time_s
        check_turns(cycle, profile.steering.tread_m if profile.steering else None)
        self.cp = controller_params(profile, bench, law, steer=cycle.turns)
        self.burst = OverrunBurst(bench.safety.overrun_limit, bench.safety.overrun_window)
        self.phase = Phase.RUNNING
        self.reason: Reason | None = None
        self.detail = ""
        self.alarms: list[dict[str, Any]] = []
        self.k = 0
        """The tick (from 0: frame counters, lockstep's samples)."""
        self.k0 = 0
        """Ticks before the cycle's first sample (the spin-up's): tick k is sample k - k0."""
        self._spin: SpinUp | None = None
        self._start_speed = start_speed_rad_s
        self.bench_gone = False
        self._prev_cmd = (0.0, 0.0)
        self._row = np.full(len(RING_COLUMNS), math.nan)
        slope = np.radians(cycle.slope_deg)
        self._slope = [float(v) for v in slope]
        self._slope_deg = [float(v) for v in cycle.slope_deg]
        self._target = (
            [
                (float(left), float(right))
                for left, right in side_target_speeds_rad_s(
                    profile, cycle.v_target_kmh, cycle.curvature_1_m
                )
            ]
            if cycle.v_target_kmh is not None
            else None
        )
        self._v_target = (
            [float(v) for v in cycle.v_target_kmh] if cycle.v_target_kmh is not None else None
        )
        self._curvature = (
            (
                [float(c) for c in cycle.curvature_1_m]
                if cycle.curvature_1_m is not None
                else [0.0] * cycle.n_samples
            )
            if cycle.v_target_kmh is not None
            else None
        )
        self._replay = (
            [(float(a), float(b)) for a, b in cycle.drive_torque_nm]
            if cycle.drive_torque_nm is not None
            else None
        )
        self._open_loop: list[tuple[float, float]] | None = None
        if open_loop_nm is not None:
            if open_loop_nm.shape != (cycle.n_samples, 2):
                raise ValueError(
                    f"open_loop_nm: shape {open_loop_nm.shape}, the cycle needs"
                    f" ({cycle.n_samples}, 2)"
                )
            self._open_loop = [(float(a), float(b)) for a, b in open_loop_nm]
        self._step = backend.resolution[R_COMMAND]
        self._limit_checker = LimitChecker(bench)
        self._stop_step = stop_step_nm(bench)
        self._poller = select.poll()
        if conn is not None:
            self._poller.register(conn.fileno(), select.POLLIN | select.POLLHUP)

    # --- requests and events ----------------------------------------------------------

    def _take_requests(self) -> None:
        if ControlLoop.pending_signal is not None:
            _, reason, detail = ControlLoop.pending_signal
            ControlLoop.pending_signal = None
            self._on(Trigger.ESTOP, Reason(reason), detail)
        conn = self.conn
        if conn is None or not self._poller.poll(0):
            return  # one poll(2) a tick (Connection.poll builds a selector each call)
        try:
            while conn.poll():
                kind, reason, detail = conn.recv()
                trigger = Trigger(kind)
                if trigger == Trigger.BENCH_LOST:
                    self.bench_gone = True
                self._on(trigger, Reason(reason), detail)
        except (EOFError, OSError):
            # the worker is gone: nobody records this run any more; bring the bench down
            self.conn = None
            self._on(Trigger.WORKER_GONE, Reason.FAULT, "the worker's process is gone")

    def _side_speeds(self, omega_rad_s: float) -> tuple[float, float]:
        """Each side's start speed for a mean of ``omega_rad_s`` (rad/s)."""
        if self._target is None:
            return omega_rad_s, omega_rad_s
        left, right = self._target[0]
        mean = 0.5 * (left + right)
        if abs(mean) < 1e-9:  # a pivot turn, or at rest: the cycle's own
            return left, right
        return omega_rad_s * left / mean, omega_rad_s * right / mean

    @property
    def sample(self) -> int:
        """The cycle's sample of this tick (negative in the spin-up)."""
        return self.k - self.k0

    def _event(self, kind: str, data: dict[str, Any]) -> None:
        if self.conn is not None:
            try:
                self.conn.send(("event", kind, {"k": max(self.sample, 0), **data}))
            except (OSError, ValueError):
                self.conn = None

    def _on(self, trigger: Trigger, reason: Reason | None, detail: str) -> None:
        """What ``trigger`` does to the run (:func:`~controller.rt.phases.transition`): a
        new phase, told to the worker, or only the run's reason (the first one stays)."""
        step = transition(self.phase, trigger)
        if step.keeps_reason and reason is not None and self.reason is None:
            self.reason = reason
        if step.phase is None:
            return
        log.warning("%s at sample %d: %s", step.phase, self.sample, detail)
        self.phase = step.phase
        self.detail = detail if not self.detail else f"{self.detail}; {detail}"
        self._event(
            "state",
            {"phase": str(step.phase), "reason": str(reason) if reason else None, "detail": detail},
        )

    def _alarm(self, v: Violation) -> None:
        key = (v.quantity, v.level)
        if any((a["quantity"], a["level"]) == key for a in self.alarms[-ALARM_MEMORY:]):
            return  # one alarm per quantity and level while it lasts
        alarm = {
            "k": max(self.sample, 0),
            "t_s": self.sample * self.h,
            "quantity": v.quantity,
            "level": v.level,
            "value": v.value,
            "threshold": v.threshold,
        }
        self.alarms.append(alarm)
        self._event("alarm", alarm)

    # --- the loop ---------------------------------------------------------------------

    def run(self, first: Readings) -> LoopResult:
        cycle, backend = self.cycle, self.backend
        n = cycle.n_samples
        lockstep = self.pace == Pace.LOCKSTEP
        cs = controller_start(
            self.cp,
            (*first.torque_nm, *first.speed_rad_s),
            first.drive_torque_nm,
            self._slope[0],
        )
        self._prev_cmd = first.drive_torque_nm
        start = None if self._start_speed is None else self._side_speeds(self._start_speed)
        if start is not None and needed(first.speed_rad_s, start):
            self._spin = SpinUp(self.bench, first.speed_rad_s, start)
            self.k0 = self._spin.ticks
            self.phase = Phase.SPIN_UP
            log.warning(
                "spin-up from %.2f/%.2f to %.2f/%.2f rad/s in %d ticks",
                *first.speed_rad_s,
                *start,
                self.k0,
            )
            self._event("spin-up", {"ticks": self.k0, "targets_rad_s": list(start)})
        spin = self._spin
        pacer = make_pacer(self.pace, self.h)
        safety = self.bench.safety
        feedback_timeout = safety.feedback_timeout_s
        if lockstep:
            feedback_timeout = max(feedback_timeout, LOCKSTEP_FEEDBACK_TIMEOUT_S)
        last_fresh = time.perf_counter_ns()
        stop_started: float | None = None
        settle = 0
        latest: Readings | None = first
        backend.send_demand(0, *self._demand(-self.k0, self.phase == Phase.RUNNING))
        pacer.start()
        while self.phase != Phase.SAFE:
            tick = pacer.wait()
            t_work = time.perf_counter_ns()
            k = self.k
            kc = k - self.k0
            self._take_requests()
            if kc == n:
                self._on(Trigger.CYCLE_END, None, "cycle complete")
            running = self.phase == Phase.RUNNING
            kk = min(max(kc, 0), n - 1)
            controlling = ACTION[self.phase] in (Action.CONTROL, Action.CONTROLLED_STOP)
            wait = 0.0
            if lockstep:  # in an e-stop the sensors may be silent
                wait = feedback_timeout if controlling else LOCKSTEP_ESTOP_WAIT_S
            readings = backend.read(k, wait)
            now = time.perf_counter_ns()
            if readings is not None:
                last_fresh = now
                latest = readings
            else:
                if controlling and (now - last_fresh) / 1e9 >= feedback_timeout:
                    self._on(
                        Trigger.FEEDBACK_LOST,
                        Reason.FAULT,
                        f"lost CAN feedback: no sensor frame for {(now - last_fresh) / 1e6:.0f} ms",
                    )
                latest = backend.latest()
            if kc == 0 and spin is not None and running and latest is not None:
                # after the spin-up the emulation starts where the bench is (bumpless)
                cs = controller_start(
                    self.cp,
                    (*latest.torque_nm, *latest.speed_rad_s),
                    latest.drive_torque_nm,
                    self._slope[0],
                )
            side_ref = cs["omega_ref_side_rad_s"]
            omega_ref_side = (
                (float(side_ref[0]), float(side_ref[1]))
                if self._open_loop is None
                else (math.nan, math.nan)
            )
            if spin is not None and kc < 0:
                omega_ref_side = (spin.reference(k, 0)[0], spin.reference(k, 1)[0])
            slope_k = self._slope[kk]
            dt = self.h if lockstep else tick.elapsed_s
            enable = True
            cmd: tuple[float, float]
            action = ACTION[self.phase]
            if action == Action.SPEED_HOLD and spin is not None and latest is not None:
                cmd = slew(spin.command(k, latest.speed_rad_s), self._prev_cmd, self._stop_step)
                if kc == -1:  # the spin-up's last tick: hand over, or stop
                    if spin.reached(latest.speed_rad_s):
                        log.warning("spin-up done at %.2f/%.2f rad/s", *latest.speed_rad_s)
                        self.phase = Phase.RUNNING
                    else:
                        self._on(
                            Trigger.SPIN_UP_FAILED,
                            Reason.FAULT,
                            "the spin-up did not reach the start speed: shafts at"
                            f" {latest.speed_rad_s[0]:.3f}/{latest.speed_rad_s[1]:.3f} rad/s,"
                            f" start speed {spin.targets[0]:.3f}/{spin.targets[1]:.3f} rad/s",
                        )
            elif action == Action.CONTROL and self._open_loop is not None:
                cmd = self._open_loop[kk]
            elif action == Action.CONTROL and latest is not None:
                cmd = controller_step(
                    cs,
                    self.cp,
                    latest.torque_nm[0],
                    latest.torque_nm[1],
                    latest.speed_rad_s[0],
                    latest.speed_rad_s[1],
                    slope_k,
                    dt,
                )
            elif action == Action.CONTROLLED_STOP and latest is not None:
                if stop_started is None:
                    stop_started = time.monotonic()
                cmd, at_rest = stop_command(latest, self.bench)
                cmd = slew(cmd, self._prev_cmd, self._stop_step)
                if at_rest:
                    cmd, enable = (0.0, 0.0), False
                    self.phase, settle = Phase.SETTLING, 0
                elif time.monotonic() - stop_started > safety.stop_timeout_s:
                    self._on(
                        Trigger.STOP_TIMEOUT,
                        self.reason or Reason.FAULT,
                        "controlled stop timed out",
                    )
            else:
                cmd, enable = (0.0, 0.0), False
            if self.phase == Phase.ESTOP:
                cmd, enable = (0.0, 0.0), False
                if stop_started is None:
                    stop_started = time.monotonic()
                if self.bench_gone:
                    # the simulated bench's process is gone: its drives are de-energised
                    self.detail += "; the bench is gone: its drives are without power"
                    self.phase = Phase.SAFE
                elif latest is not None and drives_at_rest(latest):
                    self.phase, settle = Phase.SETTLING, 0
                elif time.monotonic() - stop_started > ESTOP_TIMEOUT_S:
                    self.detail += "; safe state not confirmed (no feedback)"
                    break
            if self.phase == Phase.SETTLING:
                cmd, enable = (0.0, 0.0), False
                settle += 1
                if (
                    settle >= SETTLE_TICKS
                    and latest is not None
                    and all(s == DRIVE_OFF for s in latest.drive_status)
                ):
                    self.phase = Phase.SAFE
            if latest is not None:
                self._limits(latest, cmd, omega_ref_side, dt)
            estop = ACTION[self.phase] == Action.ESTOP
            if estop:  # the e-stop frame first: the drives brake
                cmd, enable = (0.0, 0.0), False
            cmd = (quantise(cmd[0], self._step), quantise(cmd[1], self._step))
            # one batch: the commands of k and the demand of k + 1 (what the vehicle's drive
            # applies at its next sample), the heartbeat every 5th tick
            mode, value = self._demand(kc + 1, self.phase == Phase.RUNNING)
            backend.send_tick(
                k,
                cmd,
                enable,
                mode,
                value,
                int(STATE_CODE[self.phase]) if k % HEARTBEAT_TICKS == 0 else None,
                estop,
            )
            self._prev_cmd = cmd
            if running and self.phase == Phase.RUNNING:
                state = RunStateCode.RUNNING
            elif self.phase == Phase.RUNNING:  # the spin-up's last tick, handing over
                state = RunStateCode.SPIN_UP
            else:
                state = STATE_CODE[self.phase]
            self._fill_row(kc, latest, omega_ref_side, cmd, state)
            if k % RING_CHECK_TICKS == 0 and self.ring.fill() >= RING_STOP_FILL:
                self._on(
                    Trigger.RING_NEAR_FULL,
                    Reason.FAULT,
                    "the row ring is about to overflow (the worker's reader is behind)",
                )
            row = self._row
            row[_N_FILE] = tick.period_error_ns
            row[_N_FILE + 2] = latest.rtt_ns if latest is not None and latest.rtt_ns else math.nan
            row[_N_FILE + 3] = float(tick.overrun)
            row[_N_FILE + 4] = tick.skipped
            row[_N_FILE + 1] = time.perf_counter_ns() - t_work
            self.ring.push(row)
            if self.burst.update(tick.overrun):
                self._on(Trigger.OVERRUN_BURST, Reason.FAULT, OVERRUN_BURST_DETAIL)
            self.k += 1
        return self.result()

    def result(self) -> LoopResult:
        """How the loop stands (at its end: how it ended)."""
        return LoopResult(
            phase=self.phase,
            reason=self.reason,
            detail=self.detail,
            ticks=self.k,
            safe=self.phase == Phase.SAFE,
            alarms=self.alarms,
            ring_lost=self.ring.lost,
        )

    def abort(self, err: Exception) -> LoopResult:
        """After an exception in the loop: the emergency stop, keeping the data."""
        self._on(Trigger.LOOP_EXCEPTION, Reason.FAULT, f"exception in the loop: {err!r}")
        self.emergency_shutdown()
        return self.result()

    def _demand(self, k: int, running: bool) -> tuple[tuple[int, int], tuple[float, float]]:
        """The vehicle drive's demand of sample k: the cycle's while running, else zero."""
        n = self.cycle.n_samples
        if running and 0 <= k < n:
            if self._target is not None:
                return (DEMAND_SPEED, DEMAND_SPEED), self._target[k]
            if self._replay is not None:
                return (DEMAND_TORQUE, DEMAND_TORQUE), self._replay[k]
        return (DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0)

    def _limits(
        self, r: Readings, cmd: tuple[float, float], omega_ref: tuple[float, float], dt: float
    ) -> None:
        tracking = self.phase == Phase.RUNNING and self._open_loop is None
        check = self._limit_checker.check(r, cmd, self._prev_cmd, omega_ref, dt, tracking)
        if check.level is None:
            return
        for v in check.violations:
            self._alarm(v)
        if check.level == "estop":
            self._on(Trigger.LIMIT_ESTOP, Reason.LIMIT, check.detail)
        elif check.level == "stop":
            self._on(Trigger.LIMIT_STOP, Reason.LIMIT, check.detail)

    def _fill_row(
        self,
        k: int,
        r: Readings | None,
        omega_ref: tuple[float, float],
        cmd: tuple[float, float],
        state: RunStateCode,
    ) -> None:
        """Sample ``k``'s row (negative in the spin-up) into the ring's row buffer."""
        kk = min(max(k, 0), self.cycle.n_samples - 1)
        running = state == RunStateCode.RUNNING
        v_target = self._v_target[kk] if self._v_target is not None and running else math.nan
        curvature = self._curvature[kk] if self._curvature is not None and running else math.nan
        self._row[:_N_FILE] = run_file_row(
            k, k * self.h, self._slope_deg[kk], v_target, curvature, omega_ref, r, cmd, state
        )

    def emergency_shutdown(self) -> None:
        """After an exception in the loop: e-stop frames, zero demand, torque off, until the
        drives report rest (bounded in time); lockstep keeps the simulated bench stepping."""
        lockstep = self.pace == Pace.LOCKSTEP
        deadline = time.monotonic() + ESTOP_TIMEOUT_S
        settle = -1
        while time.monotonic() < deadline:
            try:
                self.backend.send_estop()
                self.backend.send_demand(self.k, (DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0))
                r = self.backend.read(
                    self.k, LOCKSTEP_SHUTDOWN_READ_WAIT_S if lockstep else SHUTDOWN_READ_WAIT_S
                )
                self.backend.send_command(self.k, (0.0, 0.0), False)
                latest = r if r is not None else self.backend.latest()
                self._fill_row(
                    self.sample, latest, (math.nan, math.nan), (0.0, 0.0), STATE_CODE[self.phase]
                )
                self._row[_N_FILE:] = math.nan
                self.ring.push(self._row)
                if settle < 0 and latest is not None and drives_at_rest(latest):
                    settle = 0
                if settle >= 0:
                    settle += 1
                    if settle >= SETTLE_TICKS:
                        self.phase = Phase.SAFE
                        return
                self.k += 1
                if not lockstep:
                    time.sleep(self.h)
            except Exception:
                log.exception("emergency shutdown: bus unusable")
                return
