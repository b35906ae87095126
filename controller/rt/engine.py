"""One test run on the bench: the worker's side of it.

:class:`RunEngine` prepares the bench (the simulator starts its hardware's process), starts
the 500 Hz loop in a process of its own (:mod:`controller.rt.loop_process`, from the
worker's fork server: everything compiled), and while the loop runs it reads the loop's rows
from a bounded shared-memory ring (:mod:`controller.rt.ring`) into the recorder (run file,
analysis, telemetry) and the loop statistics, forwards stop and e-stop requests, and watches
both children. The loop never waits on this process: a slow reader makes the ring fill up,
and a ring about to overflow makes the loop stop the run in a controlled way.

Stop paths, all ending in the safe state (driver demand zero, shafts brought to rest within
the dynamometers' limits, then torque off), each with its reason in the outcome and in the
run file (``run_state`` column): operator stop, limit ``stop``, overrun bursts, a ring about
to overflow and a lost server link (controlled stop); e-stop (server, CLI, signal), limit
``estop``, lost CAN feedback, an exception in the loop (emergency stop). If the loop's
process dies (SIGKILL), this process brings the bench to its safe state itself
(:meth:`~controller.hw.interface.BenchBackend.bring_to_safe_state`; the drives' watchdog
has turned their torque off already) and the run ends ``aborted (fault)`` with every row
up to the kill. If the simulated bench's process dies, the loop sees its feedback stop and
e-stops; its drives are without power, which is their safe state.

Pace ``fast`` runs the batch simulator here instead (the same compiled step and plant as
``ddtv simulate``), then the same controlled stop to rest (:mod:`controller.rt.fast`): the
same run directory and telemetry, about a hundred times faster than real time. ``lockstep``
is the loop's process stepping with the simulated bench over the bus, frame for frame.

What moves the run between phases is :mod:`controller.rt.phases`: the loop decides, and this
process follows what the loop tells it, except when the loop cannot tell (its process died)
and at pace fast. The run's CAN log is written by :mod:`controller.rt.canlog`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.analysis.load import LoadModel
from controller.analysis.summary import run_header_fields
from controller.control.records import LAWS
from controller.data.bench import BenchConfig
from controller.data.course_run import CourseRun, Ground
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL, RUN_COLUMNS, RUN_FILE_COLUMNS
from controller.data.signals import R_COMMAND
from controller.data.terrain import Terrain
from controller.hw.interface import BenchBackend, RunSetup
from controller.procs import process_context
from controller.rt.canlog import CanLogWriter
from controller.rt.fast import FAST_BLOCK_ROWS, bench_rows, stop_to_rest
from controller.rt.loop import LoopResult
from controller.rt.loop_process import (
    LoopJob,
    loop_main,
    pipe_holds_message,
    process_death,
    run_job,
    send_to_loop,
)
from controller.rt.phases import Trigger, end_status
from controller.rt.recorder import Recorder
from controller.rt.ring import FrameRing, RowRing
from controller.rt.rows import RING_COLUMNS
from controller.rt.rundir import ESTOP_FILE as ESTOP_FILE  # the engine's names, as before
from controller.rt.rundir import STOP_FILE as STOP_FILE
from controller.rt.rundir import Outcome as Outcome
from controller.rt.rundir import (
    RunInfo,
    clear_control_files,
    take_control_file,
    write_meta,
    write_summary,
)
from controller.rt.stats import LoopStats
from controller.rt.status import RunStatus
from controller.sim.run import BatchSimulator, start_state
from controller.vocabulary import ControlLaw, Pace, Phase, Reason

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]

BLOCK_TICKS = 25
"""Rows handed to the recorder at a time, at most: 50 ms at 500 Hz, so telemetry (and the
console's live plots) get 20 updates a second."""
RING_SECONDS = 60.0
"""The row ring holds this much of the run (s): the loop stops the run at 3/4 of it."""
FRAME_RING_FRAMES = 1 << 18
"""CAN frames the log ring holds (about 40 s of the bench's traffic)."""
READER_PERIOD_S = 0.01
"""How often the worker looks at the ring, the pipe and its children."""
LOOP_START_TIMEOUT_S = 30.0
"""The loop's process has this long (s) to open the bench and say it is ready."""
LOOP_JOIN_TIMEOUT_S = 10.0
"""At the end of a run, how long (s) the loop's process (or thread) has to exit."""
SAFE_STATE_TIMEOUT_S = 30.0
"""The survivor's stop path gives the drives this long (s) to report off at rest."""
CONTROL_FILE_PERIOD_S = 0.05
"""How often (s) the run directory is looked at for the command line's stop and e-stop."""

ABORT_REASONS = tuple(str(r) for r in Reason)


@dataclass
class Progress:
    """Where a run is: samples done of the cycle's, its phase, mu so far (for a terminal)."""

    k: int
    n: int
    phase: str
    mu_within_2pct: float | None


class RunEngine(RunStatus):
    """Runs ``cycle`` on ``backend`` and records it in ``out_dir``.

    Thread-safe requests from anywhere (server commands, signal handlers, the CLI):
    :meth:`request_stop` (controlled stop) and :meth:`request_estop`; the run's phase,
    reason, detail, alarms and samples as :class:`~controller.rt.status.RunStatus` follows
    them.

    ``loop_in``: ``"process"`` (the default: the loop alone in its process) or
    ``"thread"`` (the same loop in a thread of this process, for tests that inject faults
    into its code; without the real-time properties).

    ``open_loop_nm``: an open-loop experiment's dynamometer commands instead of the control
    law (:class:`~controller.rt.loop.ControlLoop`; the bench identification's).

    ``terrain``: the ground (None: hard); ``course``: a course by distance (``cycle`` is then
    its clock, ``course.cycle``), ending ``completed`` at its last ``s_m`` or by a limit
    stop at its time limit.
    """

    def __init__(
        self,
        backend: BenchBackend,
        profile: VehicleProfile,
        bench: BenchConfig,
        cycle: Cycle,
        out_dir: Path,
        *,
        law: str = ControlLaw.SPEED_TRACKING,
        pace: Pace | str = Pace.REALTIME,
        initial_speed_kmh: float | None = None,
        on_rows: Callable[[FloatArray], None] | None = None,
        on_event: Callable[[str, dict[str, Any]], None] | None = None,
        loop_in: str = "process",
        open_loop_nm: FloatArray | None = None,
        terrain: Terrain | None = None,
        course: CourseRun | None = None,
    ) -> None:
        if law not in LAWS:
            raise ValueError(f"unknown controller {law!r}")
        if loop_in not in ("process", "thread"):
            raise ValueError(f"loop_in: 'process' or 'thread', not {loop_in!r}")
        if course is not None:
            cycle = course.cycle
        self.ground = Ground.of(terrain, course)
        self.backend, self.profile, self.bench, self.cycle = backend, profile, bench, cycle
        self.out_dir, self.law, self.pace = out_dir, law, Pace(pace)
        if self.pace not in backend.paces:
            raise ValueError(
                f"pace {self.pace}: this bench runs at {', '.join(map(str, backend.paces))}"
            )
        if open_loop_nm is not None and self.pace == Pace.FAST:
            raise ValueError(
                "an open-loop experiment runs on the bench (pace realtime or lockstep), not fast"
            )
        self.open_loop_nm = open_loop_nm
        self.h = bench.sample_time_s
        self.load = LoadModel.from_profile(
            profile, steer=cycle.turns, terrains=self.ground.terrains
        )
        self.stats = LoopStats()
        super().__init__(on_event)
        self.on_rows = on_rows
        self.initial_speed_kmh = initial_speed_kmh
        self.loop_in = loop_in
        self.loop_pid: int | None = None
        """The loop's process id while it runs (None in thread mode and at pace fast)."""
        self.startup_s: float | None = None
        """Seconds from the start of :meth:`run` to the loop's first tick."""
        self._recorder: Recorder | None = None

    def progress(self) -> Progress:
        rec = self._recorder
        return Progress(
            self.k,
            self.cycle.n_samples,
            str(self.phase),
            rec.running_within_2pct() if rec is not None else None,
        )

    # --- the run ----------------------------------------------------------------------

    def run(self) -> Outcome:
        t0 = time.perf_counter()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        clear_control_files(self.out_dir)
        setup = self._setup()
        self._write_meta(Phase.RUNNING, None)
        recorder = Recorder(
            self.out_dir / "run.csv",
            self.profile,
            self.bench,
            self.load,
            self.on_rows,
            self.ground.terrains,
        )
        self._recorder = recorder
        recorder.start()
        failed: str | None = None
        safe = False
        try:
            if self.pace == Pace.FAST:
                safe = self._run_fast(setup, recorder, t0)
            else:
                safe, failed = self._run_loop(setup, recorder, t0)
        finally:
            recorder.finish()
            self.stats.write_json(self.out_dir / "loop_stats.json")
        status = end_status(self.reason)
        if failed is not None:
            log.error("the loop failed: %s", failed)
        summary = {
            **run_header_fields(
                self.profile, self.bench, self.cycle, self.law, recorder.cycle_rows, str(status)
            ),
            **recorder.result(),
            "loop_stats": self.stats.snapshot(),
        }
        if self.startup_s is not None:
            summary["startup_s"] = round(self.startup_s, 3)
        outcome = Outcome(
            str(status),
            self.reason,
            self.detail,
            recorder.rows_written,
            recorder.cycle_rows,
            safe,
            self.out_dir,
            summary,
            self.alarms,
        )
        write_summary(self.out_dir, summary)
        self._write_meta(outcome.label, outcome)
        return outcome

    def _setup(self) -> RunSetup:
        omega0, td0 = start_state(self.profile, self.load, self.cycle, self.initial_speed_kmh)
        return RunSetup(
            self.profile, self.bench, omega0, td0, self.cycle.drive_torque_nm is not None, self.pace
        )

    # --- the loop in its process ------------------------------------------------------

    def _run_loop(self, setup: RunSetup, recorder: Recorder, t0: float) -> tuple[bool, str | None]:
        """Run the loop's process and read its rows; (safe state reached, failure)."""
        capacity = round(RING_SECONDS / self.h)
        ring = RowRing.create(capacity, len(RING_COLUMNS))
        log_path = self.backend.log_path
        frames = FrameRing.create(FRAME_RING_FRAMES) if log_path is not None else None
        can_log = CanLogWriter(frames, log_path) if frames and log_path else None
        ctx = process_context()
        ours, theirs = ctx.Pipe()
        job = LoopJob(
            self.backend,
            self.profile,
            self.bench,
            self.cycle,
            self.law,
            self.pace,
            setup,
            str(ring.path),
            str(frames.path) if frames is not None else None,
            self.open_loop_nm,
            self.ground,
        )
        result: LoopResult | None = None
        failure: str | None = None
        proc: Any = None
        self._ready = False
        safe = False
        try:
            self.backend.prepare(setup)
            proc = self._start_loop(ctx, job, theirs)
            result, failure = self._supervise(proc, ours, ring, recorder, t0)
        finally:
            if proc is not None:
                proc.join(timeout=LOOP_JOIN_TIMEOUT_S)
            self._drain(ring, recorder, final=True)
            safe = self._loop_ended(result, proc)
            self.backend.close()
            if can_log is not None:
                can_log.close()
            ours.close()
            ring.close()
            ring.unlink()
            if frames is not None:
                frames.close()
                frames.unlink()
        self.loop_pid = None
        return safe, failure

    def _start_loop(self, ctx: Any, job: LoopJob, theirs: Connection) -> Any:
        """The loop started in its process (or, ``loop_in`` thread, in a thread)."""
        if self.loop_in == "process":
            proc = ctx.Process(target=loop_main, args=(job, theirs), name="ddtv-loop")
            proc.daemon = True
            proc.start()
            theirs.close()
            self.loop_pid = proc.pid
            return proc
        thread = threading.Thread(
            target=run_job,
            args=(job, theirs),
            kwargs={"own_process": False},
            name="ddtv-loop",
            daemon=True,
        )
        thread.start()
        return thread

    def _loop_ended(self, result: LoopResult | None, proc: Any) -> bool:
        """Whether the bench reached its safe state: as the loop said, or, when its process
        died after it was up, as the survivors' stop path brought it."""
        if result is None and self._ready:
            # the loop's process died: the survivors bring the bench to its safe state
            self._fail(Trigger.LOOP_DIED, f"the loop's process died ({process_death(proc)})")
            safe = self.backend.bring_to_safe_state(SAFE_STATE_TIMEOUT_S)
            self.detail += (
                "; bench brought to its safe state by the worker"
                if safe
                else "; safe state not confirmed"
            )
            return safe
        if result is None:
            return False
        if result.ring_lost:
            self.detail += f"; {result.ring_lost} rows lost (row ring full)"
        return result.safe

    def _supervise(
        self, proc: Any, conn: Connection, ring: RowRing, recorder: Recorder, t0: float
    ) -> tuple[LoopResult | None, str | None]:
        started = time.monotonic()
        ready = False
        lost_said = False
        next_files = 0.0
        while True:
            self._drain(ring, recorder)
            for trigger, reason, detail in self._take_requests():
                send_to_loop(conn, (str(trigger), str(reason), detail))
            now = time.monotonic()
            if now >= next_files:
                next_files = now + CONTROL_FILE_PERIOD_S
                self._check_control_files()
            if not lost_said and (lost := self.backend.bench_lost()) is not None:
                lost_said = True
                send_to_loop(conn, (str(Trigger.BENCH_LOST), str(Reason.FAULT), lost))
            try:
                message = conn.recv() if conn.poll(READER_PERIOD_S) else None
            except (EOFError, OSError):
                message = None
                if not proc.is_alive():
                    return None, None
            if message is None:
                if not proc.is_alive():
                    # it may have sent its result and ended between the poll and this
                    # look: read what it left before calling it dead
                    if pipe_holds_message(conn):
                        continue
                    return None, None
                if not ready and time.monotonic() - started > LOOP_START_TIMEOUT_S:
                    raise ConnectionError("the loop's process did not start")
                continue
            kind = message[0]
            if kind == "ready":
                ready = self._ready = True
                self.startup_s = time.perf_counter() - t0
                log.info("loop up after %.2f s: %s", self.startup_s, message[1])
            elif kind == "event":
                self._on_loop_event(message[1], message[2])
            elif kind == "error":
                raise ConnectionError(message[1])
            elif kind == "result":
                result: LoopResult = message[1]
                self.phase, self.k = result.phase, max(self.k, result.ticks)
                if result.reason is not None and self.reason is None:
                    self.reason = str(result.reason)
                self.detail = result.detail
                self.alarms = result.alarms
                return result, message[2]

    def _on_loop_event(self, kind: str, data: dict[str, Any]) -> None:
        if kind == "state":
            reason = data.get("reason")
            phase, detail = Phase(data["phase"]), data["detail"]
            self._enter(phase, Reason(reason) if reason else None, detail, data.get("k"))
            return
        if kind == "alarm":
            self.alarms.append(data)
        self._event(kind, data)

    def _drain(self, ring: RowRing, recorder: Recorder, *, final: bool = False) -> None:
        """Hand the ring's rows to the recorder in blocks of ``BLOCK_TICKS`` (a telemetry
        batch each: 20 a second); at the end, what is left too."""
        n_file = len(RUN_FILE_COLUMNS)
        while ring.available >= BLOCK_TICKS or (final and ring.available):
            rows = ring.take(BLOCK_TICKS)
            self.stats.record_timing(rows[:, n_file:])
            self.k = max(int(rows[-1, len(RUN_COLUMNS)]) + 1, 0)  # < 0: the spin-up
            recorder.put(np.ascontiguousarray(rows[:, :n_file]))

    def _check_control_files(self) -> None:
        """``ddtv controller stop|estop DIR`` leaves a file in the run directory."""
        trigger = take_control_file(self.out_dir)
        if trigger == Trigger.ESTOP:
            self.request_estop(Reason.ESTOP, "e-stop from the command line")
        elif trigger == Trigger.STOP:
            self.request_stop(Reason.OPERATOR, "stop from the command line")

    # --- pace fast: the batch simulator -----------------------------------------------

    def _run_fast(self, setup: RunSetup, recorder: Recorder, t0: float) -> bool:
        """The cycle in batch, then a controlled stop to rest; whether it reached rest."""
        sim = BatchSimulator(
            self.profile,
            self.bench,
            self.cycle,
            self.law,
            initial_speed_kmh=self.initial_speed_kmh,
            resolution=self.backend.resolution,
            terrain=self.ground.terrains.soils[0] if self.ground.course is None else None,
            course=self.ground.course,
        )
        self.startup_s = time.perf_counter() - t0
        omega_ref = (math.nan, math.nan)
        estop = False
        while sim.running:
            for trigger, reason, detail in self._take_requests():
                estop = estop or trigger == Trigger.ESTOP
                if self.reason is None:  # the first request decides
                    self._on(trigger, reason, detail)
            self._check_control_files()
            if self.reason is not None:
                break
            raw = sim.raw_rows()
            if raw.shape[0] == 0:
                break
            rows = bench_rows(raw, self.k)
            omega_ref = (
                float(raw[-1, COL["omega_ref_l_rad_s"]]),
                float(raw[-1, COL["omega_ref_r_rad_s"]]),
            )
            for start in range(0, rows.shape[0], FAST_BLOCK_ROWS):  # one batch a second
                block = rows[start : start + FAST_BLOCK_ROWS]
                self.k += block.shape[0]
                recorder.put(block)
        if sim.unstable:
            self._fail(Trigger.UNSTABLE, f"unstable at {self.k * self.h:.3f} s")
        elif self.reason is None and sim.limit_reached:
            self._on(Trigger.LIMIT_STOP, Reason.LIMIT, sim.limit_detail())
        elif self.reason is None:
            done = "course complete" if self.ground.course is not None else "cycle complete"
            self._on(Trigger.CYCLE_END, None, done)
        self.k, safe = stop_to_rest(
            sim,
            self.bench,
            self.backend.resolution[R_COMMAND],
            self.k,
            float(self.cycle.slope_deg[-1]),
            omega_ref,
            estop,
            recorder.put,
        )
        if safe:
            self.phase = Phase.SAFE
        else:
            self.detail += "; controlled stop timed out"
        return safe

    # --- the record -------------------------------------------------------------------

    def _write_meta(self, status: str, outcome: Outcome | None) -> None:
        caps = self.backend.capabilities()
        info = RunInfo(self.profile, self.bench, self.cycle, self.law, str(self.pace), caps)
        write_meta(self.out_dir, info, status, outcome, self.startup_s)
