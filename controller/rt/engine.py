"""One test run on the bench in real time (or fast, on the simulator): the control loop.

Per tick k (``Pacer``: absolute deadlines; ``PacingFast``: no waiting, same code path):

1. the drive demand of sample k goes to the vehicle's drive controller (``DriverDemand``);
2. the sensor readings of sample k are read (``BenchBackend.read``);
3. ``controller_step`` (the emulation core's step, the one the batch simulator runs) gives
   the dynamometer commands, with the true elapsed time as dt;
4. the limits are checked on what was read and commanded;
5. the commands go out (``DynoTorqueCmd``); every 5th tick a heartbeat;
6. the row goes to the recorder (in blocks; it writes, analyses and publishes).

Stop paths, all ending in the safe state (driver demand zero, shafts brought to rest within
the dynamometers' limits, then torque off), each with its reason in the outcome and in the
run file (``run_state`` column): operator stop and limit ``stop`` and overrun bursts and a
lost server link (``controlled stop``: the loop brakes the shafts at the bench's
``safety.stop_deceleration_rad_s2``); e-stop (server, CLI, signal), limit ``estop``, lost CAN
feedback and an exception in the loop (``emergency stop``: ``BenchEStop`` makes every drive
bring its shaft to rest with its own speed loop, then torque off, and the vehicle drive
drops its demand). The end of the cycle is followed by a controlled stop as well.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller import __version__
from controller.analysis.load import LoadModel
from controller.analysis.summary import run_header_fields
from controller.control.records import LAWS
from controller.control.setup import controller_params, controller_start
from controller.control.step import controller_step
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL, RUN_COLUMNS
from controller.hw.interface import DRIVE_OFF, RUN_STATE, BenchBackend, Readings, RunSetup
from controller.jsonsafe import json_safe
from controller.rt.limits import Violation, check_limits, worst_level
from controller.rt.pacer import make_pacer
from controller.rt.recorder import RUN_FILE_COLUMNS, Recorder
from controller.rt.sched import restore, try_realtime
from controller.rt.stats import LoopStats, OverrunBurst
from controller.sim.hardware import (
    DEMAND_SPEED,
    DEMAND_TORQUE,
    DEMAND_ZERO,
    R_COMMAND,
    quantise,
)

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]

GIL_SWITCH_S = 0.0005
"""The interpreter's thread switch interval during a realtime run (Python's default is 5 ms).
A thread that holds the interpreter lock (the recorder formatting a block, the telemetry
encoding one) is asked to let go of it after this long when the loop wakes up and wants it:
at 5 ms, one such wait made the 2 ms period overrun."""

BLOCK_TICKS = 25
"""Rows handed to the recorder at a time: 50 ms at 500 Hz, so telemetry (and the console's
live plots) get 20 updates a second; at 0.1 s a live page could not redraw 10 times a second."""
REST_RAD_S = 0.05
REST_TORQUE_NM = 100.0
HEARTBEAT_TICKS = 5
ESTOP_TIMEOUT_S = 30.0

RUNNING, STOPPING, ESTOP, SETTLING, SAFE = "running", "stopping", "estop", "settling", "safe"
SETTLE_TICKS = 25
"""Torque off at rest for this long (50 ms), drives confirming off, before the run ends."""
STATE_CODE = {
    RUNNING: RUN_STATE["running"],
    STOPPING: RUN_STATE["stopping"],
    ESTOP: RUN_STATE["estop"],
    SETTLING: RUN_STATE["stopping"],
    SAFE: RUN_STATE["idle"],
}

ABORT_REASONS = ("operator", "e-stop", "limit", "fault", "lost link")
STOP_FILE, ESTOP_FILE = "STOP", "ESTOP"
FAST_FEEDBACK_TIMEOUT_S = 2.0
FAST_ESTOP_WAIT_S = 0.005


@dataclass
class Outcome:
    """How a run ended. ``status``: completed, aborted (with ``reason``) or failed."""

    status: str
    reason: str | None
    detail: str
    samples: int
    cycle_samples: int
    safe_state: bool
    out_dir: Path
    summary: dict[str, Any] = field(default_factory=dict)
    alarms: list[dict[str, Any]] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.status} ({self.reason})" if self.reason else self.status


class RunEngine:
    """Runs ``cycle`` on ``backend`` and records it in ``out_dir``.

    Thread-safe requests from anywhere (server commands, signal handlers, the CLI):
    :meth:`request_stop` (controlled stop) and :meth:`request_estop`.
    """

    def __init__(
        self,
        backend: BenchBackend,
        profile: VehicleProfile,
        bench: BenchConfig,
        cycle: Cycle,
        out_dir: Path,
        *,
        law: str = "speed-tracking",
        pace: str = "realtime",
        initial_speed_kmh: float | None = None,
        on_rows: Any = None,
        on_event: Any = None,
    ) -> None:
        if law not in LAWS:
            raise ValueError(f"unknown controller {law!r}")
        self.backend, self.profile, self.bench, self.cycle = backend, profile, bench, cycle
        self.out_dir, self.law, self.pace = out_dir, law, pace
        self.h = bench.sample_time_s
        self.cp = controller_params(profile, bench, law)
        self.load = LoadModel.from_profile(profile)
        self.stats = LoopStats()
        self.burst = OverrunBurst(bench.safety.overrun_limit, bench.safety.overrun_window)
        self.on_rows, self.on_event = on_rows, on_event
        self.initial_speed_kmh = initial_speed_kmh
        self._lock = threading.Lock()
        self._request: tuple[str, str, str] | None = None  # (phase, reason, detail)
        self.phase = RUNNING
        self.reason: str | None = None
        self.detail = ""
        self.alarms: list[dict[str, Any]] = []
        self.k = 0
        self._prev_cmd = (0.0, 0.0)
        self._block: list[list[float]] = []  # rows not yet handed to the recorder

    # --- requests ---------------------------------------------------------------------

    def request_stop(self, reason: str = "operator", detail: str = "operator stop") -> None:
        with self._lock:
            if self._request is None or self._request[0] == STOPPING:
                self._request = (STOPPING, reason, detail)

    def request_estop(self, reason: str = "e-stop", detail: str = "emergency stop") -> None:
        with self._lock:
            self._request = (ESTOP, reason, detail)

    # --- the run ----------------------------------------------------------------------

    def run(self) -> Outcome:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for name in (STOP_FILE, ESTOP_FILE):
            (self.out_dir / name).unlink(missing_ok=True)
        setup = self._setup()
        self._write_meta("running", None)
        first = self.backend.open(setup)
        recorder = Recorder(
            self.out_dir / "run.csv", self.profile, self.bench, self.load, self.on_rows
        )
        recorder.start()
        failed: BaseException | None = None
        rt = try_realtime() if self.pace == "realtime" else None
        switch_s = sys.getswitchinterval()
        if rt is not None:
            sys.setswitchinterval(GIL_SWITCH_S)
        try:
            self._loop(first, recorder)
        except BaseException as err:  # exception in the loop: emergency stop, keep the data
            failed = err
            log.exception("exception in the control loop")
            self._set(ESTOP, "fault", f"exception in the loop: {err!r}")
            self._emergency_shutdown(recorder)
        finally:
            if rt is not None:
                restore(rt)
                sys.setswitchinterval(switch_s)
            safe = self.phase == SAFE
            self.backend.close()
            if self._block:  # every row measured, up to the fault
                recorder.put(np.array(self._block))
                self._block.clear()
            recorder.finish()
            self.stats.write_json(self.out_dir / "loop_stats.json")
        status = (
            "failed"
            if failed is not None and not isinstance(failed, Exception)
            else ("completed" if self.reason is None else "aborted")
        )
        summary = {
            **run_header_fields(
                self.profile, self.bench, self.cycle, self.law, recorder.cycle_rows, status
            ),
            **recorder.result(),
            "loop_stats": self.stats.snapshot(),
        }
        outcome = Outcome(
            status,
            self.reason,
            self.detail,
            recorder.rows_written,
            recorder.cycle_rows,
            safe,
            self.out_dir,
            summary,
            self.alarms,
        )
        (self.out_dir / "summary.json").write_text(json.dumps(json_safe(summary), indent=2))
        self._write_meta(outcome.label, outcome)
        return outcome

    def _setup(self) -> RunSetup:
        c = self.cycle
        R = self.profile.drive_wheel_radius_m
        if self.initial_speed_kmh is not None:
            v0 = self.initial_speed_kmh
        else:
            v0 = float(c.v_target_kmh[0]) if c.v_target_kmh is not None else 0.0
        omega0 = v0 / 3.6 / R
        if c.drive_torque_nm is not None:
            td0 = (float(c.drive_torque_nm[0, 0]), float(c.drive_torque_nm[0, 1]))
        else:
            road = float(self.load.road_load_nm(np.array([omega0]), np.radians(c.slope_deg[:1]))[0])
            td0 = (0.5 * road, 0.5 * road)
        return RunSetup(
            self.profile, self.bench, omega0, td0, c.drive_torque_nm is not None, self.pace
        )

    def _loop(self, first: Readings, recorder: Recorder) -> None:
        c = self.cycle
        n = c.n_samples
        slope = np.radians(c.slope_deg)
        R = self.profile.drive_wheel_radius_m
        cs = controller_start(
            self.cp, (*first.torque_nm, *first.speed_rad_s), first.drive_torque_nm, float(slope[0])
        )
        self._prev_cmd = first.drive_torque_nm
        pacer = make_pacer("fast" if self.pace == "fast" else "realtime", self.h)
        block = self._block
        last_fresh = time.perf_counter_ns()
        feedback_timeout = self.bench.safety.feedback_timeout_s
        if self.pace == "fast":
            # lockstep with the simulator: waiting is another thread's speed, not the bus's
            feedback_timeout = max(feedback_timeout, FAST_FEEDBACK_TIMEOUT_S)
        stop_started: float | None = None
        settle = 0
        pacer.start()
        while self.phase != SAFE:
            tick = pacer.wait()
            t_work = time.perf_counter_ns()
            k = self.k
            self._take_request()
            if self.phase == RUNNING and k >= n:
                self._set(STOPPING, None, "cycle complete")
            running = self.phase == RUNNING
            if running:
                kk = min(k, n - 1)
                if c.v_target_kmh is not None:
                    v = float(c.v_target_kmh[kk]) / 3.6 / R
                    mode, value = (DEMAND_SPEED, DEMAND_SPEED), (v, v)
                else:
                    assert c.drive_torque_nm is not None
                    mode = (DEMAND_TORQUE, DEMAND_TORQUE)
                    value = (float(c.drive_torque_nm[kk, 0]), float(c.drive_torque_nm[kk, 1]))
            else:
                mode, value = (DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0)
            self.backend.send_demand(k, mode, value)
            controlling = self.phase in (RUNNING, STOPPING)  # these need fresh readings
            wait = 0.0
            if self.pace == "fast":  # lockstep; in an e-stop the sensors may be silent
                wait = feedback_timeout if controlling else FAST_ESTOP_WAIT_S
            readings = self.backend.read(k, wait)
            now = time.perf_counter_ns()
            if readings is not None:
                last_fresh = now
            elif controlling and (now - last_fresh) / 1e9 >= feedback_timeout:
                self._set(
                    ESTOP,
                    "fault",
                    f"lost CAN feedback: no sensor frame for {(now - last_fresh) / 1e6:.0f} ms",
                )
            latest = readings if readings is not None else self._latest()
            omega_ref = float(cs["omega_ref_rad_s"])
            slope_k = float(slope[min(k, n - 1)])
            dt = tick.elapsed_s if self.pace != "fast" else self.h
            enable = True
            if self.phase == RUNNING and latest is not None:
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
            elif self.phase == STOPPING and latest is not None:
                if stop_started is None:
                    stop_started = time.monotonic()
                cmd, at_rest = self._stop_command(latest)
                if at_rest:
                    cmd, enable = (0.0, 0.0), False
                    self.phase, settle = SETTLING, 0
                elif time.monotonic() - stop_started > self.bench.safety.stop_timeout_s:
                    self._set(ESTOP, self.reason or "fault", "controlled stop timed out")
            else:
                cmd, enable = (0.0, 0.0), False
            if self.phase == ESTOP:
                cmd, enable = (0.0, 0.0), False
                if stop_started is None:
                    stop_started = time.monotonic()
                if latest is not None and self._drives_at_rest(latest):
                    self.phase, settle = SETTLING, 0
                elif time.monotonic() - stop_started > ESTOP_TIMEOUT_S:
                    self.detail += "; safe state not confirmed (no feedback)"
                    break
            if self.phase == SETTLING:
                cmd, enable = (0.0, 0.0), False
                settle += 1
                if (
                    settle >= SETTLE_TICKS
                    and latest is not None
                    and all(s == DRIVE_OFF for s in latest.drive_status)
                ):
                    self.phase = SAFE
            self._check_limits(latest, cmd, omega_ref, dt)
            if self.phase == ESTOP:  # the e-stop frame first: the drives brake, then torque off
                cmd, enable = (0.0, 0.0), False
                self.backend.send_estop()
            step = self.backend.resolution[R_COMMAND]  # record the command as it is sent
            cmd = (quantise(float(cmd[0]), step), quantise(float(cmd[1]), step))
            self.backend.send_command(k, cmd, enable)
            if k % HEARTBEAT_TICKS == 0:
                self.backend.heartbeat(STATE_CODE[self.phase])
            self._prev_cmd = (float(cmd[0]), float(cmd[1]))
            block.append(self._row(k, latest, omega_ref, cmd, running and self.phase == RUNNING))
            if len(block) >= BLOCK_TICKS:
                recorder.put(np.array(block))
                block.clear()
                self._check_control_files()
            compute = time.perf_counter_ns() - t_work
            self.stats.record_tick(tick, compute, latest.rtt_ns if latest else None)
            if self.burst.update(tick.overrun) and self.phase == RUNNING:
                self._set(STOPPING, "fault", "loop overrun burst")
            self.k += 1

    # --- pieces -----------------------------------------------------------------------

    def _check_control_files(self) -> None:
        """``ddtv controller stop|estop DIR`` leaves a file in the run directory."""
        if (self.out_dir / ESTOP_FILE).exists():
            self.request_estop("e-stop", "e-stop from the command line")
        elif (self.out_dir / STOP_FILE).exists():
            self.request_stop("operator", "stop from the command line")

    def _latest(self) -> Readings | None:
        latest = getattr(self.backend, "latest", None)
        return latest() if callable(latest) else None

    def _take_request(self) -> None:
        with self._lock:
            request, self._request = self._request, None
        if request is None:
            return
        phase, reason, detail = request
        if phase == ESTOP and self.phase != ESTOP:
            self._set(ESTOP, reason, detail)
        elif phase == STOPPING and self.phase == RUNNING:
            self._set(STOPPING, reason, detail)

    def _set(self, phase: str, reason: str | None, detail: str) -> None:
        if self.phase in (SAFE, SETTLING) or (phase == ESTOP and self.phase == ESTOP):
            if reason is not None and self.reason is None:
                self.reason = reason  # at rest with torque off already: the safe state
            return
        if phase == ESTOP or self.phase == RUNNING:
            log.warning("%s at sample %d: %s", phase, self.k, detail)
            self.phase = phase
            if reason is not None and self.reason is None:
                self.reason = reason
            self.detail = detail if not self.detail else f"{self.detail}; {detail}"
            self._event("state", {"phase": phase, "reason": reason, "detail": detail})

    def _event(self, kind: str, data: dict[str, Any]) -> None:
        if self.on_event is not None:
            try:
                self.on_event(kind, {"k": self.k, **data})
            except Exception:
                log.exception("event sink failed")

    def _stop_command(self, r: Readings) -> tuple[tuple[float, float], bool]:
        """Controlled stop: brake each shaft at the stop deceleration, torque-limited."""
        a = self.bench.safety.stop_deceleration_rad_s2
        jt = self.bench.inertia.total_kg_m2
        b = self.bench.damping_nm_s_rad
        limit = self.bench.dynamometer.torque_limit_nm
        cmds = []
        for side in (0, 1):
            w = r.speed_rad_s[side]
            decel = min(a, abs(w) / 0.2) * math.copysign(1.0, w)
            t = r.torque_nm[side] + jt * decel - b * w
            cmds.append(max(-limit, min(limit, t)))
        at_rest = all(abs(w) < REST_RAD_S for w in r.speed_rad_s) and all(
            abs(t) < REST_TORQUE_NM for t in r.torque_nm
        )
        return (cmds[0], cmds[1]), at_rest

    @staticmethod
    def _drives_at_rest(r: Readings) -> bool:
        speeds = r.drive_speed_rad_s if any(r.drive_speed_rad_s) else r.speed_rad_s
        return all(s == DRIVE_OFF for s in r.drive_status) and all(
            abs(w) < REST_RAD_S for w in speeds
        )

    def _check_limits(
        self, r: Readings | None, cmd: tuple[float, float], omega_ref: float, dt: float
    ) -> None:
        if r is None:
            return
        values = {
            "shaft_speed_rad_s": max(abs(w) for w in r.speed_rad_s),
            "dyno_torque_nm": max(abs(t) for t in cmd),
            "dyno_power_w": max(abs(t * w) for t, w in zip(cmd, r.speed_rad_s, strict=True)),
            # per nominal sample at least: a tick that comes early after a late one (jitter)
            # must not turn an ordinary step into a huge slope
            "command_slope_nm_s": max(abs(a - b) for a, b in zip(cmd, self._prev_cmd, strict=True))
            / max(dt, self.h),
        }
        if self.phase == RUNNING:
            values["tracking_error_rad_s"] = max(abs(w - omega_ref) for w in r.speed_rad_s)
        violations = check_limits(self.bench.limits, values)
        level = worst_level(violations)
        if level is None:
            return
        for v in violations:
            self._alarm(v)
        detail = "; ".join(v.message() for v in violations if v.level == level)
        if level == "estop":
            self._set(ESTOP, "limit", detail)
        elif level == "stop" and self.phase == RUNNING:
            self._set(STOPPING, "limit", detail)

    def _alarm(self, v: Violation) -> None:
        key = (v.quantity, v.level)
        if any((a["quantity"], a["level"]) == key for a in self.alarms[-20:]):
            return  # one alarm per quantity and level while it lasts (the last ones)
        alarm = {
            "k": self.k,
            "t_s": self.k * self.h,
            "quantity": v.quantity,
            "level": v.level,
            "value": v.value,
            "threshold": v.threshold,
        }
        self.alarms.append(alarm)
        self._event("alarm", alarm)

    def _row(
        self, k: int, r: Readings | None, omega_ref: float, cmd: tuple[float, float], running: bool
    ) -> list[float]:
        row = [math.nan] * len(RUN_FILE_COLUMNS)
        c = self.cycle
        kk = min(k, c.n_samples - 1)
        row[COL["t_s"]] = k * self.h
        row[COL["slope_deg"]] = float(c.slope_deg[kk])
        if c.v_target_kmh is not None and running:
            row[COL["v_target_kmh"]] = float(c.v_target_kmh[kk])
        row[COL["omega_ref_rad_s"]] = omega_ref
        if r is not None:
            for i, side in enumerate("lr"):
                row[COL[f"omega_act_{side}_rad_s"]] = r.speed_rad_s[i]
                row[COL[f"omega_meas_{side}_rad_s"]] = r.speed_rad_s[i]
                row[COL[f"T_d_{side}_Nm"]] = r.torque_nm[i]
                row[COL[f"T_d_meas_{side}_Nm"]] = r.torque_nm[i]
                row[COL[f"T_D_{side}_Nm"]] = r.drive_torque_nm[i]
        row[COL["T_D_cmd_l_Nm"]], row[COL["T_D_cmd_r_Nm"]] = cmd
        n = len(RUN_COLUMNS)
        row[n] = k
        row[n + 1] = STATE_CODE[RUNNING] if running else STATE_CODE.get(self.phase, 0)
        if r is not None:
            row[n + 2], row[n + 3] = r.drive_status
        return row

    def _emergency_shutdown(self, recorder: Recorder) -> None:
        """After an exception: e-stop frames, zero demand, torque off, until the drives
        report rest (bounded in time); the lockstep simulator keeps stepping meanwhile."""
        deadline = time.monotonic() + ESTOP_TIMEOUT_S
        settle = -1
        while time.monotonic() < deadline:
            try:
                self.backend.send_estop()
                self.backend.send_demand(self.k, (DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0))
                r = self.backend.read(self.k, 0.02 if self.pace == "fast" else 0.002)
                self.backend.send_command(self.k, (0.0, 0.0), False)
                latest = r if r is not None else self._latest()
                self._block.append(self._row(self.k, latest, math.nan, (0.0, 0.0), False))
                if settle < 0 and latest is not None and self._drives_at_rest(latest):
                    settle = 0
                if settle >= 0:
                    settle += 1
                    if settle >= SETTLE_TICKS:
                        self.phase = SAFE
                        return
                self.k += 1
                if self.pace != "fast":
                    time.sleep(self.h)
            except Exception:
                log.exception("emergency shutdown: bus unusable")
                return

    def _write_meta(self, status: str, outcome: Outcome | None) -> None:
        meta: dict[str, Any] = {
            "software_version": __version__,
            "status": status,
            "written_at": datetime.now(UTC).isoformat(),
            "profile": self.profile.model_dump(),
            "bench": self.bench.model_dump(),
            "cycle": {
                "name": self.cycle.name,
                "sha256": self.cycle.sha256,
                "samples": self.cycle.n_samples,
            },
            "controller": self.law,
            "pace": self.pace,
            "seed": self.bench.seed,
            "backend": self.backend.capabilities(),
            "columns": list(RUN_FILE_COLUMNS),
        }
        if outcome is not None:
            meta.update(
                {
                    "reason": outcome.reason,
                    "detail": outcome.detail,
                    "samples": outcome.samples,
                    "cycle_samples": outcome.cycle_samples,
                    "safe_state": outcome.safe_state,
                    "alarms": outcome.alarms,
                }
            )
        (self.out_dir / "meta.json").write_text(json.dumps(json_safe(meta), indent=2))
