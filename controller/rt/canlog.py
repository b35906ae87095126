"""The run's CAN log (``.blf``, ``.asc``, ...), written from the loop's frame ring by a process
of its own: a few thousand frames a second through python-can's writers is a quarter of a
core here; in the worker's interpreter it would hold up the telemetry."""

from __future__ import annotations

import contextlib
import logging
import signal
from multiprocessing.connection import Connection
from pathlib import Path

import can

from controller.procs import process_context
from controller.rt.ring import FrameRing

log = logging.getLogger("ddtv.rt")

POLL_S = 0.05
"""How often (s) the writer takes what the ring holds (and looks for the end)."""
CLOSE_TIMEOUT_S = 60.0
"""How long (s) closing waits for the writer to write what is left and close the file."""


class CanLogWriter:
    """Starts the writer's process on ``frames`` into ``path``; :meth:`close` finishes it."""

    def __init__(self, frames: FrameRing, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.frames = frames
        ctx = process_context()
        self._conn, theirs = ctx.Pipe()
        self._proc = ctx.Process(
            target=write_can_log, args=(str(frames.path), str(path), theirs), name="ddtv-can-log"
        )
        self._proc.daemon = True
        self._proc.start()
        theirs.close()

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._conn.send("finish")
        self._proc.join(timeout=CLOSE_TIMEOUT_S)
        if self._proc.is_alive():
            self._proc.terminate()
        self._conn.close()
        if self.frames.lost:
            log.warning("CAN log: %d frames lost (frame ring full)", self.frames.lost)


def write_can_log(frames_path: str, log_path: str, conn: Connection) -> None:
    """The CAN log writer's process: frames from the ring into the log file, until told to
    finish (then what is left, and the file closed)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    frames = FrameRing.attach(frames_path)
    writer = can.Logger(log_path)
    try:
        while True:
            finishing = conn.poll(POLL_S)
            for ts, fid, data, received in frames.take():
                writer.on_message_received(
                    can.Message(
                        timestamp=ts,
                        arbitration_id=fid,
                        is_extended_id=False,
                        data=data,
                        is_rx=received,
                    )
                )
            if finishing:
                return
    finally:
        writer.stop()
        frames.close()
