"""Frames between the controller and a python-can bus: :class:`FramePort` (batches in and
out, without ``Message`` objects where the bus allows) and :class:`CanLog` (the run's CAN
log, written from its own thread so the control loop never waits on the disk)."""

from __future__ import annotations

import queue
import threading
from pathlib import Path

import can

__all__ = ["EXTENDED_BIT", "LOG_QUEUE_FRAMES", "CanLog", "Frame", "FramePort", "frame_message"]

LOG_QUEUE_FRAMES = 200_000
"""Frames the CAN log's queue holds before it drops (and counts) what comes."""

Frame = tuple[float, int, bytes]
"""A received frame: (timestamp s, arbitration id, with bit 31 set for an extended id; data)."""
EXTENDED_BIT = 1 << 31


class FramePort:
    """Frames in and out of a python-can bus, in batches, without ``Message`` objects where
    the bus offers that (``ddtv_unix``: one datagram a batch); any other bus frame by frame.
    """

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self._send_raw = getattr(bus, "send_raw", None)
        self._recv_raw = getattr(bus, "recv_raw", None)

    def send(self, frames: list[tuple[int, bytes]], timestamp_s: float) -> None:
        """Standard-id data frames ``(id, data)``, in order."""
        if self._send_raw is not None:
            self._send_raw(frames, timestamp_s)
            return
        for fid, data in frames:
            self.bus.send(
                can.Message(
                    arbitration_id=fid, is_extended_id=False, data=data, timestamp=timestamp_s
                )
            )

    def recv(self, timeout_s: float) -> list[Frame]:
        """What has arrived (waiting up to ``timeout_s`` for the first), oldest first."""
        if self._recv_raw is not None:
            frames: list[Frame] = self._recv_raw(timeout_s)
            return frames
        msg = self.bus.recv(timeout_s)
        if msg is None:
            return []
        fid = msg.arbitration_id | (EXTENDED_BIT if msg.is_extended_id else 0)
        return [(msg.timestamp, fid, bytes(msg.data))]


def frame_message(timestamp_s: float, fid: int, data: bytes, received: bool) -> can.Message:
    """A python-can ``Message`` of a frame (for the log writers)."""
    return can.Message(
        timestamp=timestamp_s,
        arbitration_id=fid & 0x1FFFFFFF,
        is_extended_id=bool(fid & EXTENDED_BIT),
        data=data,
        is_rx=received,
    )


class CanLog:
    """Writes frames to a python-can log file from its own thread (bounded queue)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._writer = can.Logger(str(path))
        self._queue: queue.Queue[can.Message | None] = queue.Queue(LOG_QUEUE_FRAMES)
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="can-log", daemon=True)
        self._thread.start()

    def put(self, msg: can.Message) -> None:
        try:
            self._queue.put_nowait(msg)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while (msg := self._queue.get()) is not None:
            self._writer.on_message_received(msg)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=10)
        self._writer.stop()
