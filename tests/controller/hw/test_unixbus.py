"""``ddtv_unix``: a python-can bus between processes over Unix-domain sockets."""

from __future__ import annotations

import multiprocessing
import os
import socket
import time
from pathlib import Path

import can
import pytest

from controller.hw.unixbus import INTERFACE, UnixBus


def frame(i: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=i, is_extended_id=False, data=data)


def echo(channel: str, count: int) -> None:
    """Another process on the bus: says hello, then answers every frame with id + 1."""
    bus = can.Bus(interface=INTERFACE, channel=channel)
    try:
        bus.send(frame(0x7F0))
        for _ in range(count):
            msg = bus.recv(10.0)
            assert msg is not None
            bus.send(frame(msg.arbitration_id + 1, bytes(msg.data)))
    finally:
        bus.shutdown()


def test_is_a_python_can_interface_by_its_entry_point(tmp_path: Path) -> None:
    bus = can.Bus(interface=INTERFACE, channel=str(tmp_path))
    try:
        assert isinstance(bus, UnixBus)
    finally:
        bus.shutdown()


def test_frames_cross_processes_both_ways(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("spawn")
    bus = can.Bus(interface=INTERFACE, channel=str(tmp_path))
    child = ctx.Process(target=echo, args=(str(tmp_path), 20))
    child.start()
    try:
        hello = bus.recv(30.0)  # the child's first frame: it is on the bus
        assert hello is not None and hello.arbitration_id == 0x7F0
        for i in range(20):
            payload = bytes([i, 0xFF - i, 0, 1, 2, 3, 4, 5])
            bus.send(frame(0x100 + i, payload))
            answer = bus.recv(5.0)
            assert answer is not None
            assert answer.arbitration_id == 0x101 + i and bytes(answer.data) == payload
            assert answer.dlc == 8 and not answer.is_extended_id
    finally:
        child.join(10)
        bus.shutdown()
    assert child.exitcode == 0


def test_a_batch_arrives_in_order_as_single_frames(tmp_path: Path) -> None:
    a = UnixBus(tmp_path)
    b = UnixBus(tmp_path)
    try:
        a.send_batch([frame(i, bytes([i])) for i in range(1, 8)])
        got = [b.recv(1.0) for _ in range(7)]
        assert [m.arbitration_id for m in got if m is not None] == list(range(1, 8))
        assert [bytes(m.data) for m in got if m is not None] == [bytes([i]) for i in range(1, 8)]
        assert b.recv(0.0) is None
        assert a.recv(0.0) is None  # a node does not hear itself
    finally:
        a.shutdown()
        b.shutdown()


def test_every_other_node_hears_a_frame(tmp_path: Path) -> None:
    nodes = [UnixBus(tmp_path) for _ in range(3)]
    try:
        nodes[0].send(frame(0x123))
        for node in nodes[1:]:
            msg = node.recv(1.0)
            assert msg is not None and msg.arbitration_id == 0x123
    finally:
        for node in nodes:
            node.shutdown()


def test_a_node_that_does_not_read_never_blocks_the_sender(tmp_path: Path) -> None:
    sender = UnixBus(tmp_path)
    stalled = UnixBus(tmp_path)
    try:
        t0 = time.monotonic()
        for i in range(2000):
            sender.send(frame(i % 0x700))
        assert time.monotonic() - t0 < 5.0
        assert sender.tx_dropped > 0  # counted, not waited for
        first = stalled.recv(0.0)
        assert first is not None and first.arbitration_id == 0  # the oldest were kept
    finally:
        sender.shutdown()
        stalled.shutdown()


def test_a_dead_node_is_dropped_and_its_socket_removed(tmp_path: Path) -> None:
    a = UnixBus(tmp_path)
    ghost = tmp_path / "12345-deadbeef.sock"
    dead = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    dead.bind(str(ghost))
    dead.close()  # the file stays, nobody listens: a node killed without leaving
    b = UnixBus(tmp_path)
    try:
        b.send(frame(0x42))
        msg = a.recv(1.0)
        assert msg is not None and msg.arbitration_id == 0x42
        assert not ghost.exists()
    finally:
        a.shutdown()
        b.shutdown()
    assert not list(tmp_path.glob("*.sock"))  # both left cleanly


def test_own_messages_when_asked(tmp_path: Path) -> None:
    bus = UnixBus(tmp_path, receive_own_messages=True)
    try:
        bus.send(frame(0x55))
        msg = bus.recv(0.5)
        assert msg is not None and msg.arbitration_id == 0x55 and not msg.is_rx
    finally:
        bus.shutdown()


def test_unknown_options_are_refused(tmp_path: Path) -> None:
    with pytest.raises(can.CanInitializationError, match="unknown option"):
        UnixBus(tmp_path, multicast_group="239.0.0.1")
    assert not list(tmp_path.glob("*.sock"))


def test_traffic_is_only_in_the_file_system(tmp_path: Path) -> None:
    """No network address: the node's socket is a Unix socket in the channel directory."""
    bus = UnixBus(tmp_path)
    try:
        sockets = list(tmp_path.glob("*.sock"))
        assert len(sockets) == 1 and sockets[0].name.startswith(f"{os.getpid()}-")
        assert bus.fileno() >= 0
    finally:
        bus.shutdown()
