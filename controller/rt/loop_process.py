"""The loop's process: it opens the bench, runs :class:`~controller.rt.loop.ControlLoop`
and does nothing else.

Before the first tick of a realtime run it takes what the system allows, and logs what it
does not: the garbage collector frozen and disabled (nothing the loop allocates per tick
needs it; a collection pass would be a pause), memory locked (``mlockall``), SCHED_FIFO 50
on the last CPU (the simulated bench and the rest of the worker run on the others).

Messages to the worker on the pipe: ``("ready", info)``, ``("event", kind, data)`` (phase
changes and alarms, from the loop), and last ``("result", LoopResult, failure)``, where
``failure`` is the repr of an exception in the loop (after which the loop e-stopped the
bench) or None; ``("error", text)`` if the bench could not be opened.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.clock.sched import RealtimeReport, lock_memory, restore, try_realtime
from controller.cpus import loop_cpu
from controller.data.bench import BenchConfig
from controller.data.course_run import HARD_GROUND, Ground
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.hw.interface import BenchBackend, RunSetup
from controller.rt.loop import ControlLoop
from controller.rt.phases import Trigger
from controller.rt.ring import FrameRing, RowRing
from controller.vocabulary import Pace, Reason

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]

LOOP_PRIORITY = 50
"""SCHED_FIFO priority of the loop (the simulated bench has 49)."""
GIL_SWITCH_S = 0.0005
"""The interpreter's switch interval in the loop's process when it shares it with threads
(the thread mode of :class:`~controller.rt.engine.RunEngine`, for tests): a thread holding
the interpreter lock lets the loop have it within this."""


@dataclass
class LoopJob:
    """Everything the loop's process needs (picklable)."""

    backend: BenchBackend
    profile: VehicleProfile
    bench: BenchConfig
    cycle: Cycle
    law: str
    pace: Pace
    setup: RunSetup
    ring_path: str
    frames_path: str | None
    open_loop_nm: FloatArray | None = None
    """An open-loop experiment's dynamometer commands ((n, 2) N m), or None."""
    ground: Ground = HARD_GROUND
    """The terrain, or the course, the run drives on."""


def _go_realtime(info: dict[str, Any]) -> RealtimeReport:
    """This process made ready for the realtime loop (no garbage collection pauses, memory
    locked, SCHED_FIFO on the last CPU where allowed); what it got goes into ``info``."""
    gc.collect()
    gc.freeze()
    gc.disable()
    info["messages"] += lock_memory()
    rt = try_realtime(priority=LOOP_PRIORITY, cpu=loop_cpu())
    info["messages"] += rt.messages
    info["fifo"] = rt.fifo
    info["cpu"] = rt.affinity
    return rt


def run_job(job: LoopJob, conn: Connection, *, own_process: bool) -> None:
    """Open the bench, run the loop, report on ``conn``; always close the bench."""
    ring = RowRing.attach(job.ring_path)
    frames = FrameRing.attach(job.frames_path) if job.frames_path else None
    backend = job.backend
    if frames is not None:
        backend.frame_sink = frames.push
    loop: ControlLoop | None = None
    rt = None
    try:
        try:
            first = backend.open(job.setup)
            loop = ControlLoop(
                backend,
                job.profile,
                job.bench,
                job.cycle,
                job.law,
                job.pace,
                ring,
                conn,
                open_loop_nm=job.open_loop_nm,
                ground=job.ground,
                # an open-loop experiment starts where the bench is (it must be at rest)
                start_speed_rad_s=(
                    job.setup.initial_speed_rad_s if job.open_loop_nm is None else None
                ),
            )
        except Exception as err:
            log.exception("the bench could not be opened")
            conn.send(("error", f"{type(err).__name__}: {err}"))
            return
        info: dict[str, Any] = {"pid": os.getpid(), "messages": []}
        if job.pace == Pace.REALTIME and own_process:
            rt = _go_realtime(info)
        conn.send(("ready", info))
        failure: str | None = None
        try:
            result = loop.run(first)
        except Exception as err:  # exception in the loop: emergency stop, keep the data
            log.exception("exception in the control loop")
            failure = repr(err)
            result = loop.abort(err)
        if rt is not None:
            restore(rt)
        conn.send(("result", result, failure))
    finally:
        if own_process:
            gc.enable()
        backend.close()
        ring.close()
        if frames is not None:
            frames.close()


def loop_main(job: LoopJob, conn: Connection) -> None:
    """The loop's process (a child of the worker's fork server)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the worker's to handle
    # SIGTERM: an e-stop request from outside, as the worker would send it
    signal.signal(
        signal.SIGTERM,
        lambda _s, _f: _estop_self(conn),
    )
    t0 = time.perf_counter()
    run_job(job, conn, own_process=True)
    log.debug("loop process done after %.1f s", time.perf_counter() - t0)


def _estop_self(conn: Connection) -> None:
    # the request arrives like the worker's, through the loop's own reading of the pipe
    ControlLoop.pending_signal = (
        str(Trigger.ESTOP),
        str(Reason.ESTOP),
        "SIGTERM to the loop's process",
    )


def pipe_holds_message(conn: Connection) -> bool:
    """Whether a pipe whose other end is gone still holds a message."""
    try:
        return conn.poll(0)
    except (EOFError, OSError):
        return False


def send_to_loop(conn: Connection, message: tuple[Any, ...]) -> None:
    """A message to the loop's process, logged (not raised) if its pipe is closed."""
    try:
        conn.send(message)
    except (OSError, ValueError):
        log.warning("the loop's pipe is closed: %r not delivered", message[0])


def process_death(proc: Any) -> str:
    """How the loop's process ended, in words (its exit status or signal)."""
    code = getattr(proc, "exitcode", None)
    if code is None:
        return "no result"
    return f"killed by signal {-code}" if code < 0 else f"exit status {code}"
