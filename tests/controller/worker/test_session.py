"""The worker's link to the server (controller.worker.session) against a test server of its
own: telemetry delivered exactly once across dropped connections, the lost-link stop, bounded
memory when nothing is acknowledged, the token, the reconnect backoff."""

from __future__ import annotations

import asyncio
import contextlib
import json
from pathlib import Path

import pytest
from websockets.asyncio.server import ServerConnection, serve

from controller import protocol as p
from controller.vocabulary import Pace
from controller.worker.outbox import Outbox
from controller.worker.session import LINK_WATCH_S, Worker
from tests.controller.worker.conftest import (
    TOKEN,
    TestServer,
    assert_delivered_exactly,
    scenario,
    sim_factory,
    start_msg,
    start_on_first_hello,
)


def test_dropped_connection_resends_every_batch_once(tmp_path: Path) -> None:
    """The server acks nothing on the first connection and drops it after a few batches,
    then refuses connections for a while (longer than the link timeout: the bench says
    "finish"); the outbox keeps 5 batches in memory, so the resend reads most of them
    back from run.csv. In the end the server holds every seq once, and the rows are
    run.csv's."""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello) and server.connections == 1:
            start = start_msg("run-2", on_server_link_lost="finish", server_link_timeout_s=0.2)
            await ws.send(p.encode(start))
        if isinstance(msg, p.Telemetry) and server.connections == 1 and msg.seq == 5:
            server.refuse = True
            await ws.close()
            await asyncio.sleep(1.0)
            server.refuse = False

    server = TestServer(hook)
    server.ack = False
    worker = Worker(tmp_path / "runs", outbox_limit=5)

    boxes: list[Outbox] = []

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: worker.outbox("run-2") is not None)
        box = worker.outbox("run-2")
        assert box is not None
        boxes.append(box)
        await server.wait_for(lambda: server.connections >= 2)
        server.ack = True
        await server.wait_for(lambda: "run-2" in server.ends and "run-2" not in worker.runs)

    scenario(server, worker, body)
    assert server.refused >= 1
    assert worker.connections >= 2
    assert boxes[0].spilled_total > 10 and boxes[0].peak == 5  # resent from run.csv
    assert boxes[0].complete
    end = server.ends["run-2"]
    assert end.status == "completed" and end.safe_state  # "finish": the run went on
    assert_delivered_exactly(server, worker, "run-2")
    second = [m for conn, m in server.messages if conn == 2 and isinstance(m, p.Telemetry)]
    seqs = [m.seq for m in second]
    assert seqs[0] == 0 and seqs == sorted(set(seqs))  # resent from seq 0, in order
    assert seqs[-1] == end.batches - 1
    assert server.duplicates >= 1  # seqs the server had came again; stored once
    hellos = [m for _, m in server.messages if isinstance(m, p.Hello)]
    assert len(hellos) == server.connections


def test_server_gone_with_stop_policy_aborts_with_lost_link(tmp_path: Path) -> None:
    """The run is paced in real time, so its 3 s of cycle take 3 s on any machine: the link
    is gone at about 0.2 s (batch 4), and the stop is due 0.3 s later. (At lockstep a fast
    machine finished the cycle before the stop could act.)"""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            start = start_msg(
                "run-3",
                pace=Pace.REALTIME,
                on_server_link_lost="stop",
                server_link_timeout_s=0.3,
            )
            await ws.send(p.encode(start))
        if isinstance(msg, p.Telemetry) and msg.seq == 4:
            assert server.server is not None
            server.server.close()  # closes the connections and stops accepting

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        while "run-3" not in worker.outcomes:
            await asyncio.sleep(0.05)

    scenario(server, worker, body)
    outcome = worker.outcomes["run-3"]
    assert outcome.status == "aborted" and outcome.reason == "lost link"
    assert "server link lost" in outcome.detail
    assert outcome.safe_state
    assert outcome.cycle_samples < 1500  # stopped before the cycle's end
    meta = json.loads((tmp_path / "runs" / "run-3" / "meta.json").read_text())
    assert meta["reason"] == "lost link" and meta["safe_state"] is True
    assert server.connections == 1
    # the end waits for a server: it is still in the worker's keeping
    assert worker.runs["run-3"].end is not None
    assert worker.runs["run-3"].end.reason == "lost link"


def test_a_run_that_ended_is_named_until_its_end_is_sent(tmp_path: Path) -> None:
    """The link drops mid-run and the run ends while the server is away. Coming back, the
    worker still owes the server the run's rest and end, so its hello and every heartbeat
    before the end name the run (the server's rejoin grace would otherwise end it with a
    lost link while it is still being delivered); once the end is sent, they name none."""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello) and server.connections == 1:
            start = start_msg("run-9", on_server_link_lost="finish", server_link_timeout_s=0.1)
            await ws.send(p.encode(start))
        if isinstance(msg, p.Telemetry) and server.connections == 1 and msg.seq == 3:
            server.refuse = True
            await ws.close()

    server = TestServer(hook, ack=False)
    worker = Worker(tmp_path / "runs", stats_interval_s=0.02)

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: "run-9" in worker.outcomes)
        assert worker.active is None  # ended here, not delivered: still named
        named = worker.runs.named(worker.connections)
        assert named is not None and named.run_id == "run-9"
        server.refuse = False
        await server.wait_for(lambda: "run-9" in server.ends)
        assert worker.runs.named(worker.connections) is None  # its end is on its way
        server.ack = True
        end_at = len(server.messages)
        await server.wait_for(
            lambda: any(isinstance(m, p.Heartbeat) for _, m in server.messages[end_at:])
        )

    scenario(server, worker, body)
    assert worker.outcomes["run-9"].status == "completed"
    second = [m for conn, m in server.messages if conn == 2]
    hello = second[0]
    assert isinstance(hello, p.Hello) and hello.active_run_id == "run-9"
    end = next(i for i, m in enumerate(second) if isinstance(m, p.RunEnd))
    assert any(isinstance(m, p.Telemetry) for m in second[2:end])  # the rest came after
    before = [m for m in second[:end] if isinstance(m, p.Heartbeat)]
    after = [m for m in second[end:] if isinstance(m, p.Heartbeat)]
    assert all(m.active_run_id == "run-9" for m in before)
    assert after and all(m.active_run_id is None for m in after)
    assert_delivered_exactly(server, worker, "run-9")


def test_outbox_memory_stays_bounded_when_the_server_never_acks(tmp_path: Path) -> None:
    limit = 8
    server = TestServer(start_on_first_hello("run-7"), ack=False)
    worker = Worker(tmp_path / "runs", outbox_limit=limit)
    lengths: list[int] = []

    async def body(server: TestServer, worker: Worker) -> None:
        while worker.outbox("run-7") is None:
            await asyncio.sleep(0.001)
        outbox = worker.outbox("run-7")
        assert outbox is not None
        while "run-7" not in server.ends:
            lengths.append(len(outbox))
            await asyncio.sleep(0.005)
        lengths.append(len(outbox))
        assert outbox.peak <= limit
        assert outbox.spilled_total > 0 and outbox.spilled == outbox.next_seq - limit
        assert outbox.acked == -1 and not outbox.complete

    scenario(server, worker, body)
    assert max(lengths) == limit  # full, never more
    end = server.ends["run-7"]
    assert end.status == "completed"
    # the connection stayed up, so everything went out once, in order
    assert [t.seq for t in server.of_type(p.Telemetry)] == list(range(end.batches))
    assert_delivered_exactly(server, worker, "run-7")
    assert "run-7" in worker.runs  # nothing acknowledged: kept for the next connection


def test_token_goes_in_the_authorization_header_and_bad_ones_are_retried(
    tmp_path: Path,
) -> None:
    server = TestServer()
    worker = Worker(tmp_path / "runs", backoff_initial_s=0.05, backoff_max_s=0.1)

    async def main() -> None:
        async with serve(
            server.handler, "127.0.0.1", 0, process_request=server.process_request
        ) as ws_server:
            port = next(iter(ws_server.sockets)).getsockname()[1]
            url = f"ws://127.0.0.1:{port}/"
            task = asyncio.create_task(worker.serve(url, "wrong", "b", sim_factory))
            try:
                while server.refused < 3:
                    await asyncio.sleep(0.01)
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    asyncio.run(asyncio.wait_for(main(), 10))
    assert server.connections == 0 and not server.messages
    assert worker.connections == 0


def test_backoff_doubles_to_its_limit(tmp_path: Path) -> None:
    """Nobody listens: attempts 0.5 s, 1 s, 2 s ... apart, at most 5 s (here scaled)."""
    import socket

    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    worker = Worker(tmp_path / "runs", backoff_initial_s=0.03, backoff_max_s=0.12)
    sleeps: list[float] = []

    async def main() -> None:
        real_sleep = asyncio.sleep

        async def fake_sleep(delay: float) -> None:
            if delay != LINK_WATCH_S:  # not the link watch's
                sleeps.append(delay)
            await real_sleep(0)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("controller.worker.session.asyncio.sleep", fake_sleep)
            task = asyncio.create_task(
                worker.serve(f"ws://127.0.0.1:{port}/", TOKEN, "b", sim_factory)
            )
            while len(sleeps) < 5:
                await real_sleep(0.01)
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    asyncio.run(asyncio.wait_for(main(), 10))
    assert sleeps[:5] == pytest.approx([0.03, 0.06, 0.12, 0.12, 0.12])
    assert (Worker().backoff_initial_s, Worker().backoff_max_s) == (0.5, 5.0)


ORDER = "0123456789abcdef0123456789abcdef"


def test_an_estop_order_is_confirmed_once_the_loop_is_in_its_estop(tmp_path: Path) -> None:
    """The confirmation is the loop's word that it is in its e-stop (its run_state estop,
    which the confirmation overtakes on the way to the server), and the run ends aborted,
    e-stop, in its safe state."""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            await ws.send(p.encode(start_msg("run-e", seconds=30.0)))
        if isinstance(msg, p.Telemetry) and msg.seq == 3:
            await ws.send(p.encode(p.EStop(detail="big red button", order_id=ORDER)))

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: "run-e" in server.ends)

    scenario(server, worker, body)
    (ack,) = server.of_type(p.EStopAck)
    assert (ack.order_id, ack.run_id, ack.outcome) == (ORDER, "run-e", "estop")
    states = [m for _, m in server.messages if isinstance(m, p.RunState)]
    assert any(m.state == "estop" and m.detail == "big red button" for m in states)
    end = server.ends["run-e"]
    assert (end.status, end.reason, end.safe_state) == ("aborted", "e-stop", True)
    assert end.samples < 30 * 500


def test_an_estop_order_on_an_idle_bench_is_confirmed_idle(tmp_path: Path) -> None:
    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            await ws.send(p.encode(p.EStop(order_id=ORDER)))

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: bool(server.of_type(p.EStopAck)))

    scenario(server, worker, body)
    (ack,) = server.of_type(p.EStopAck)
    assert (ack.order_id, ack.run_id, ack.outcome) == (ORDER, None, "idle")
