"""``ddtv_unix``: a CAN bus between processes of one machine, over Unix-domain sockets.

A python-can interface plugin, registered the python-can way (the ``can.interface`` entry
point in ``pyproject.toml``), so ``can.Bus(interface="ddtv_unix", channel=DIR)`` opens it.
The channel is a directory: every node on the bus binds one datagram socket in it
(``<pid>-<random>.sock``) and a frame sent by one node reaches every other node, as on a
CAN bus (a node does not receive its own frames unless ``receive_own_messages``). Nothing
leaves the machine: there is no address but the file system.

Why this transport (README, "The simulated bench"): python-can's ``virtual`` interface does
not cross processes; ``udp_multicast`` needs a multicast group (never allowed here);
``python-can-remote`` puts a websocket server and JSON per frame in between;
``can-cannelloni`` is UDP to one peer. A datagram per frame on a Unix socket costs one
system call each way and keeps every frame's boundary, and a directory of sockets is a bus
with any number of nodes (the worker, the simulated bench, a logger).

Wire format of one frame (22 bytes, little endian): timestamp (float64, s), arbitration id
(uint32), flags (uint8: 1 extended id), DLC (uint8), 8 data bytes. Classic data frames
only (the bench uses nothing else). :meth:`UnixBus.send_raw` and :meth:`UnixBus.recv_raw`
carry the same frames without python-can's ``Message`` objects (the 500 Hz loop's path).
A datagram may carry several frames back to back (:meth:`UnixBus.send_batch`: the frames a
node sends in one sample cost one system call and one wake-up of each receiver); they are
received one by one, in order. A node announces itself to the others when it joins (one
byte ``J``) and when it leaves (``L``), so a new node receives frames from its first moment
on.

Sending never blocks: a node whose receive queue is full (a stalled or stopped process)
loses the frame, counted in the sender's :attr:`UnixBus.tx_dropped`, as a CAN controller
whose receive FIFO is full loses new frames; a node that has gone away is dropped from the
peer list. The queue holds ``net.unix.max_dgram_qlen`` datagrams (10 by default on Linux),
so a node that stops reading for a while first reads what was queued when it stopped.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import select
import socket
import struct
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can
from can.typechecking import CanFilters

__all__ = ["INTERFACE", "UnixBus"]

INTERFACE = "ddtv_unix"
"""The interface name (``can.Bus(interface=INTERFACE, channel=directory)``)."""

_FRAME = struct.Struct("<dIBB8s")
_JOIN, _LEAVE = b"J", b"L"
_EXTENDED, _REMOTE, _ERROR = 1, 2, 4
_EXTENDED_BIT = 1 << 31
_SOCKET_BUFFER_BYTES = 1 << 20
"""Receive buffer per node: about 47,000 frames, 3.6 s of the bench's traffic."""
RawFrame = tuple[float, int, bytes]
"""A standard-id data frame as :meth:`UnixBus.recv_raw` gives it: (timestamp s, id, data)."""
_MAX_DATAGRAM = 64 * _FRAME.size
"""The most frames one datagram carries."""
_RESCAN_S = 0.5
"""How often a node looks for peers it has not heard join (one started before it bound)."""


class UnixBus(can.BusABC):
    """One node on a bus of Unix-domain datagram sockets in the directory ``channel``."""

    def __init__(
        self,
        channel: str | os.PathLike[str],
        can_filters: CanFilters | None = None,
        receive_own_messages: bool = False,
        **kwargs: Any,
    ) -> None:
        unknown = set(kwargs) - {"bitrate", "fd", "data_bitrate"}
        if unknown:
            raise can.CanInitializationError(
                f"{INTERFACE}: unknown option(s) {', '.join(sorted(unknown))}"
            )
        self.directory = Path(channel)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.channel_info = f"{INTERFACE} {self.directory}"
        self.receive_own_messages = receive_own_messages
        self.tx_dropped = 0
        self._path = self.directory / f"{os.getpid()}-{secrets.token_hex(4)}.sock"
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _SOCKET_BUFFER_BYTES)
            self._sock.bind(str(self._path))
        except OSError as err:
            self._sock.close()
            raise can.CanInitializationError(
                f"{INTERFACE}: cannot bind {self._path}: {err}"
            ) from err
        self._sock.setblocking(False)
        self._own: list[can.Message] = []
        self._pending: deque[RawFrame] = deque()
        self._peers: set[str] = set()
        self._scanned = 0.0
        self._scan()
        for peer in list(self._peers):
            self._sendto(_JOIN, peer)
        super().__init__(channel=str(self.directory), can_filters=can_filters, **kwargs)

    # --- peers --------------------------------------------------------------------------

    def _scan(self) -> None:
        own = str(self._path)
        with contextlib.suppress(FileNotFoundError):
            self._peers = {
                entry.path
                for entry in os.scandir(self.directory)
                if entry.name.endswith(".sock") and entry.path != own
            }
        self._scanned = time.monotonic()

    def _sendto(self, data: bytes, peer: str) -> None:
        try:
            self._sock.sendto(data, peer)
        except BlockingIOError:
            self.tx_dropped += 1
        except (FileNotFoundError, ConnectionRefusedError):
            self._peers.discard(peer)  # gone: its file is stale or removed
            with contextlib.suppress(OSError):
                if not Path(peer).exists():
                    return
                # a socket file nobody listens on: the node died without leaving
                probe = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                try:
                    probe.connect(peer)
                except ConnectionRefusedError:
                    os.unlink(peer)
                finally:
                    probe.close()
        except OSError as err:
            if err.errno in (errno.ENOBUFS, errno.EAGAIN):
                self.tx_dropped += 1
            else:
                raise can.CanOperationError(f"{INTERFACE}: send to {peer}: {err}") from err

    # --- BusABC ---------------------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.send_batch((msg,))

    def send_batch(self, msgs: Sequence[can.Message]) -> None:
        """Send ``msgs`` in one datagram to every other node (they receive them in order)."""
        frames = []
        for msg in msgs:
            data = bytes(msg.data)
            if msg.is_fd or len(data) > 8 or msg.is_remote_frame or msg.is_error_frame:
                raise can.CanOperationError(
                    f"{INTERFACE}: classic CAN data frames only (8 bytes at most)"
                )
            flags = _EXTENDED if msg.is_extended_id else 0
            frames.append(
                _FRAME.pack(
                    msg.timestamp or time.time(),
                    msg.arbitration_id,
                    flags,
                    msg.dlc or len(data),
                    data,
                )
            )
            if self.receive_own_messages:
                self._own.append(
                    can.Message(
                        timestamp=msg.timestamp,
                        arbitration_id=msg.arbitration_id,
                        is_extended_id=msg.is_extended_id,
                        dlc=msg.dlc,
                        data=data,
                        is_rx=False,
                        channel=self.channel_info,
                    )
                )
        datagram = b"".join(frames)
        if not self._peers or time.monotonic() - self._scanned > _RESCAN_S:
            self._scan()
        for peer in list(self._peers):
            self._sendto(datagram, peer)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._own:
            return self._own.pop(0), False
        if not self._pending and not self._fill(timeout):
            return None, False
        ts, arbitration_id, data = self._pending.popleft()
        msg = can.Message(
            timestamp=ts,
            arbitration_id=arbitration_id & 0x1FFFFFFF,
            is_extended_id=bool(arbitration_id & _EXTENDED_BIT),
            dlc=len(data),
            data=data,
            channel=self.channel_info,
            check=False,
        )
        return msg, False

    # --- the raw frame path: the same frames without python-can's Message objects --------

    def send_raw(self, frames: Sequence[tuple[int, bytes]], timestamp_s: float) -> None:
        """Send standard-id data frames ``(id, data)`` in one datagram (as :meth:`send_batch`)."""
        datagram = b"".join(
            _FRAME.pack(timestamp_s, fid, 0, len(data), data) for fid, data in frames
        )
        if not self._peers or time.monotonic() - self._scanned > _RESCAN_S:
            self._scan()
        for peer in list(self._peers):
            self._sendto(datagram, peer)

    def recv_raw(self, timeout: float | None) -> list[RawFrame]:
        """Every frame that has arrived (waiting up to ``timeout`` s for the first), oldest
        first, as ``(timestamp s, id, data)``; extended ids carry bit 31 (``1 << 31``)."""
        if not self._pending and not self._fill(timeout):
            return []
        while self._fill(0.0):
            pass
        frames = list(self._pending)
        self._pending.clear()
        return frames

    def _fill(self, timeout: float | None) -> bool:
        """Read one datagram into the pending frames; False when none came in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                data = self._sock.recv(_MAX_DATAGRAM)
            except BlockingIOError:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                ready, _, _ = select.select([self._sock], [], [], remaining)
                if not ready:
                    return False
                continue
            except OSError as err:
                raise can.CanOperationError(f"{INTERFACE}: receive: {err}") from err
            if data and len(data) % _FRAME.size == 0:
                for ts, arbitration_id, flags, dlc, payload in _FRAME.iter_unpack(data):
                    if flags & (_REMOTE | _ERROR):
                        continue  # the bench has neither; a raw reader wants data frames
                    fid = arbitration_id | (_EXTENDED_BIT if flags & _EXTENDED else 0)
                    self._pending.append((ts, fid, payload[:dlc]))
                return True
            self._control(data)

    def _control(self, data: bytes) -> None:
        # peers announce themselves; the announcement says nothing of where from, so rescan
        if data in (_JOIN, _LEAVE):
            self._scan()

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        with contextlib.suppress(OSError):
            os.unlink(self._path)
        for peer in list(self._peers):
            with contextlib.suppress(OSError):
                self._sock.sendto(_LEAVE, peer)
        self._sock.close()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        return []
