"""The controller worker against a small websocket server of the test's own (127.0.0.1,
port 0): hello, runs started by the server on the simulated bench at lockstep pace, telemetry
delivered exactly once across dropped connections, stop paths, bounded memory."""

from __future__ import annotations

import asyncio
import contextlib
import http
import io
import json
import os
import signal
from collections import defaultdict
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.http11 import Request, Response

from controller import protocol as p
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import BenchBackend
from controller.hw.sim_backend import SimBackend
from controller.vocabulary import Pace
from controller.worker import (
    LINK_WATCH_S,
    Outbox,
    RunFileReader,
    Worker,
    run_controller,
    serve_until_signal,
)

T = TypeVar("T")
TOKEN = "s3cret-token"
SCENARIO_TIMEOUT_S = 30.0


def sim_factory(pace: str, log_path: Path | None) -> BenchBackend:
    return SimBackend(pace=pace, log_path=log_path)


def slopes_csv(seconds: float = 3.0) -> str:
    """The first ``seconds`` of the built-in ``slopes`` cycle as cycle CSV text."""
    full = load_cycle("slopes")
    assert full.v_target_kmh is not None
    n = round(seconds * 500) + 1
    out = io.StringIO()
    out.write("t_s,slope_deg,v_target_kmh\n")
    table = np.column_stack([full.t_s[:n], full.slope_deg[:n], full.v_target_kmh[:n]])
    np.savetxt(out, table, fmt="%.9g", delimiter=",")
    return out.getvalue()


def start_msg(run_id: str, limits: dict[str, Any] | None = None, **safety: Any) -> p.Start:
    """Start ``run_id``: 30t on the paper bench (with changed ``safety`` and ``limits``),
    3 s of slopes as CSV text, lockstep (the loop's process and the simulated bench's
    process over the bus, frame for frame)."""
    bench = load_bench("paper").model_dump()
    bench["safety"].update(safety)
    bench["limits"].update(limits or {})
    return p.Start(
        run_id=run_id,
        profile=load_profile("30t").model_dump(),
        bench=bench,
        cycle=p.CycleSpec(csv=slopes_csv(), name="slopes[:3s]"),
        controller="speed-tracking",
        pace=Pace.LOCKSTEP,
    )


Hook = Callable[["TestServer", ServerConnection, p.WorkerMessage], Awaitable[None]]


class TestServer:
    """Records what the worker says, stores telemetry once per seq, acks (if told to)."""

    __test__ = False

    def __init__(self, hook: Hook | None = None, *, ack: bool = True) -> None:
        self.hook = hook
        self.ack = ack
        self.messages: list[tuple[int, p.WorkerMessage]] = []  # (connection, message)
        self.connections = 0
        self.refused = 0
        self.refuse = False
        self.stored: dict[str, dict[int, p.Telemetry]] = defaultdict(dict)
        self.duplicates = 0
        self.ends: dict[str, p.RunEnd] = {}
        self.changed = asyncio.Event()
        self.server: Server | None = None

    def process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        if request.headers.get("Authorization") != f"Bearer {TOKEN}":
            self.refused += 1
            return connection.respond(http.HTTPStatus.UNAUTHORIZED, "bad token\n")
        if self.refuse:
            self.refused += 1
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, "not now\n")
        return None

    def contiguous(self, run_id: str) -> int:
        seq = -1
        while seq + 1 in self.stored[run_id]:
            seq += 1
        return seq

    async def handler(self, ws: ServerConnection) -> None:
        self.connections += 1
        conn = self.connections
        async for text in ws:
            msg = p.decode_from_worker(text)
            self.messages.append((conn, msg))
            if isinstance(msg, p.Telemetry):
                store = self.stored[msg.run_id]
                if msg.seq in store:
                    self.duplicates += 1
                else:
                    store[msg.seq] = msg
                if self.ack:
                    ended = msg.run_id in self.ends
                    await ws.send(
                        p.encode(
                            p.Ack(run_id=msg.run_id, seq=self.contiguous(msg.run_id), ended=ended)
                        )
                    )
            elif isinstance(msg, p.RunEnd):
                self.ends[msg.run_id] = msg
                if self.ack:
                    seq = self.contiguous(msg.run_id)
                    await ws.send(p.encode(p.Ack(run_id=msg.run_id, seq=seq, ended=True)))
            self.changed.set()
            if self.hook is not None:
                await self.hook(self, ws, msg)

    def of_type(self, kind: type[T]) -> list[T]:
        return [m for _, m in self.messages if isinstance(m, kind)]

    async def wait_for(self, condition: Callable[[], bool], timeout: float = 20.0) -> None:
        async with asyncio.timeout(timeout):
            while not condition():
                self.changed.clear()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(0.05):
                        await self.changed.wait()


def scenario(
    server: TestServer,
    worker: Worker,
    body: Callable[[TestServer, Worker], Awaitable[None]],
) -> None:
    """Serve ``server`` on 127.0.0.1 (port 0), run ``worker`` against it, then ``body``;
    afterwards the worker is cancelled and everything closed."""

    async def main() -> None:
        async with serve(
            server.handler,
            "127.0.0.1",
            0,
            process_request=server.process_request,
            compression=None,
            max_size=2**24,
        ) as ws_server:
            server.server = ws_server
            port = next(iter(ws_server.sockets)).getsockname()[1]
            url = f"ws://127.0.0.1:{port}/worker"
            task = asyncio.create_task(worker.serve(url, TOKEN, "test-bench", sim_factory))
            try:
                async with asyncio.timeout(SCENARIO_TIMEOUT_S):
                    await body(server, worker)
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
                assert worker.active is None

    asyncio.run(main())


def start_on_first_hello(run_id: str, **safety: Any) -> Hook:
    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello) and server.connections == 1:
            await ws.send(p.encode(start_msg(run_id, **safety)))

    return hook


def run_file(worker: Worker, run_id: str) -> np.ndarray[Any, np.dtype[np.float64]]:
    path = worker.runs_dir / run_id / "run.csv"
    assert path.read_text().splitlines()[0] == ",".join(RUN_FILE_COLUMNS)
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def assert_delivered_exactly(server: TestServer, worker: Worker, run_id: str) -> None:
    """The server holds seqs 0..n-1 once each, consecutive rows, together run.csv."""
    stored = server.stored[run_id]
    end = server.ends[run_id]
    assert sorted(stored) == list(range(end.batches))
    k = 0
    for seq in range(end.batches):
        batch = stored[seq]
        assert batch.columns == list(RUN_FILE_COLUMNS)
        assert batch.first_k == k
        k += len(batch.rows)
    rows = np.vstack([p.rows_to_array(stored[s].rows) for s in range(end.batches)])
    expected = run_file(worker, run_id)
    assert rows.shape == expected.shape == (end.samples, len(RUN_FILE_COLUMNS))
    np.testing.assert_array_equal(rows, expected)  # NaN where NaN, values to the digit


# --- runs ------------------------------------------------------------------------------


def test_full_run(tmp_path: Path) -> None:
    server = TestServer(start_on_first_hello("run-1"))
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: "run-1" in server.ends)
        await server.wait_for(lambda: "run-1" not in worker.runs)  # all acked: forgotten

    scenario(server, worker, body)
    hello = server.messages[0][1]
    assert isinstance(hello, p.Hello)
    assert hello.protocol_version == p.PROTOCOL_VERSION and hello.bench == "test-bench"
    assert hello.capabilities["backend"] == "sim" and "fast" in hello.capabilities["paces"]
    states = [(m.state, m.reason) for m in server.of_type(p.RunState)]
    assert states[0] == ("running", None)
    assert ("stopping", None) in states  # the controlled stop after the cycle
    assert states[-1] == ("completed", None)
    telemetry = server.of_type(p.Telemetry)
    assert [t.seq for t in telemetry] == list(range(len(telemetry)))  # in order, no resends
    assert server.duplicates == 0
    end = server.ends["run-1"]
    assert end.status == "completed" and end.reason is None and end.safe_state is True
    assert end.batches == len(telemetry)
    assert sum(len(t.rows) for t in telemetry) == end.samples == len(run_file(worker, "run-1"))
    assert end.summary["status"] == "completed" and "mu" in end.summary
    assert_delivered_exactly(server, worker, "run-1")
    kinds = [type(m) for _, m in server.messages]
    assert kinds.index(p.RunEnd) > max(i for i, k in enumerate(kinds) if k is p.Telemetry)
    assert server.of_type(p.LoopStatsMsg)  # about once a second
    assert all(m.run_id == "run-1" for m in server.of_type(p.LoopStatsMsg))
    meta = json.loads((tmp_path / "runs" / "run-1" / "meta.json").read_text())
    assert meta["status"] == "completed" and meta["cycle"]["name"] == "slopes[:3s]"
    assert (tmp_path / "runs" / "run-1" / "can.asc").is_file()
    assert worker.outcomes["run-1"].status == "completed"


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
    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            start = start_msg("run-3", on_server_link_lost="stop", server_link_timeout_s=0.3)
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


def test_estop_from_the_server(tmp_path: Path) -> None:
    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            warn_early = {"shaft_speed_rad_s": {"warn": 1.0, "stop": 70.0, "estop": 80.0}}
            await ws.send(p.encode(start_msg("run-4", limits=warn_early)))
        if isinstance(msg, p.Telemetry) and msg.seq == 3:
            await ws.send(p.encode(p.EStop(run_id=None, detail="red button")))

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: "run-4" in server.ends)

    scenario(server, worker, body)
    end = server.ends["run-4"]
    assert end.status == "aborted" and end.reason == "e-stop" and end.safe_state
    assert "red button" in end.detail
    states = [(m.state, m.reason) for m in server.of_type(p.RunState)]
    assert ("estop", "e-stop") in states and states[-1] == ("aborted", "e-stop")
    assert end.samples < 1500
    alarms = server.of_type(p.Alarm)
    assert alarms and alarms[0].quantity == "shaft_speed_rad_s" and alarms[0].level == "warn"
    assert alarms[0].threshold == 1.0 and alarms[0].value > 1.0
    assert alarms[0].t_s == pytest.approx(alarms[0].k * 0.002)


def test_stop_and_busy(tmp_path: Path) -> None:
    """A second start while running is refused ("bench busy"); a repeated start of the
    running run is ignored; stop ends the run aborted by the operator."""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            await ws.send(p.encode(start_msg("run-5")))
        if isinstance(msg, p.Telemetry) and msg.seq == 2:
            await ws.send(p.encode(start_msg("run-6")))
            await ws.send(p.encode(start_msg("run-5")))
            await ws.send(p.encode(p.Stop(run_id="other")))
            await ws.send(p.encode(p.Ping()))
        if isinstance(msg, p.RunState) and msg.run_id == "run-6":
            await ws.send(p.encode(p.Stop(run_id="run-5")))

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: "run-5" in server.ends)

    scenario(server, worker, body)
    busy = [m for m in server.of_type(p.RunState) if m.run_id == "run-6"]
    assert [(m.state, m.detail) for m in busy] == [("failed", "bench busy")]
    assert "run-6" not in server.ends and not (tmp_path / "runs" / "run-6").exists()
    end = server.ends["run-5"]
    assert end.status == "aborted" and end.reason == "operator" and end.safe_state
    assert len([m for m in server.of_type(p.RunState) if m.state == "running"]) == 1
    beats = server.of_type(p.Heartbeat)
    assert beats and any(b.active_run_id == "run-5" for b in beats)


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


@pytest.mark.parametrize("how", ["cancel", "SIGTERM"])
def test_stopping_the_worker_estops_the_run_and_waits(tmp_path: Path, how: str) -> None:
    """Cancelling ``serve`` (what SIGINT and SIGTERM do in ``ddtv controller``) during a run
    e-stops it and returns once the run has reached its safe state."""
    server = TestServer(start_on_first_hello("run-9"))
    worker = Worker(tmp_path / "runs")

    async def main() -> None:
        async with serve(server.handler, "127.0.0.1", 0) as ws_server:
            port = next(iter(ws_server.sockets)).getsockname()[1]
            url = f"ws://127.0.0.1:{port}/"
            if how == "cancel":
                task = asyncio.create_task(worker.serve(url, TOKEN, "b", sim_factory))
            else:
                task = asyncio.create_task(serve_until_signal(worker, url, TOKEN, "b", sim_factory))
            async with asyncio.timeout(SCENARIO_TIMEOUT_S):
                await server.wait_for(lambda: len(server.of_type(p.Telemetry)) >= 3)
                if how == "cancel":
                    task.cancel()
                else:
                    os.kill(os.getpid(), signal.SIGTERM)
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    asyncio.run(main())
    assert worker.active is None
    outcome = worker.outcomes["run-9"]
    assert outcome.label == "aborted (e-stop)" and outcome.safe_state
    assert "worker shut down" in outcome.detail
    assert outcome.cycle_samples < 1500
    if how == "SIGTERM":  # the handlers are gone again
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# --- starts that do not run, authentication ----------------------------------------------


def test_bad_start_fails_with_the_field(tmp_path: Path) -> None:
    profile = load_profile("30t").model_dump()
    bad = [
        start_msg("bad-1").model_copy(update={"profile": {**profile, "mass_kg": -1}}),
        start_msg("bad-2").model_copy(
            update={"cycle": p.CycleSpec(csv="t_s,slope_deg,v_target_kmh\n0,0,0\n")}
        ),
        start_msg("bad-3").model_copy(update={"cycle": p.CycleSpec(builtin="/etc/passwd")}),
    ]

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            await ws.send('{"type": "start", "run_id": 7}')  # not a message: ignored
        if isinstance(msg, p.Hello | p.RunEnd) and bad:
            await ws.send(p.encode(bad.pop(0)))

    server = TestServer(hook)
    worker = Worker(tmp_path / "runs")

    async def body(server: TestServer, worker: Worker) -> None:
        await server.wait_for(lambda: len(server.ends) == 3)

    scenario(server, worker, body)
    ends = server.ends
    assert all(e.status == "failed" and e.samples == 0 and e.batches == 0 for e in ends.values())
    assert "profile: mass_kg" in ends["bad-1"].detail
    assert "cycle of run bad-2" in ends["bad-2"].detail
    assert "no built-in cycle '/etc/passwd'" in ends["bad-3"].detail
    failed = {m.run_id: m.detail for m in server.of_type(p.RunState)}
    assert failed["bad-1"] == ends["bad-1"].detail
    assert not server.of_type(p.Telemetry)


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
            mp.setattr("controller.worker.asyncio.sleep", fake_sleep)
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


# --- pieces --------------------------------------------------------------------------------


def _rows(first: int, n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.arange(first, first + n, dtype=np.float64).reshape(n, 1)


def test_outbox_spills_oldest_and_trims_on_ack() -> None:
    pokes: list[int] = []
    box = Outbox(limit=3, on_put=lambda: pokes.append(1))
    for i in range(5):
        box.put(_rows(10 * i, 10))
    box.put(_rows(50, 0))  # empty blocks are no batch
    assert len(box) == 3 and box.spilled == 2 and box.peak == 3 and len(pokes) == 5
    sent = []
    while (b := box.next_batch()) is not None:
        sent.append((b.seq, b.first_k, b.count, b.rows is None))
        box.sent(b.seq)
    assert sent == [
        (0, 0, 10, True),
        (1, 10, 10, True),
        (2, 20, 10, False),
        (3, 30, 10, False),
        (4, 40, 10, False),
    ]
    box.ack(1)
    assert box.spilled == 0 and len(box) == 3
    box.rewind()
    first = box.next_batch()
    assert first is not None and first.seq == 2 and first.rows is not None
    box.ack(3)
    assert len(box) == 1
    box.ack(2)  # older acks change nothing
    assert box.acked == 3
    box.spill_all()
    assert len(box) == 0 and box.spilled == 1
    last = box.next_batch()
    assert last is not None and (last.seq, last.first_k, last.rows) == (4, 40, None)
    assert not box.all_sent
    box.close()
    box.sent(4)
    assert box.all_sent and not box.complete
    box.ack(99)  # beyond what exists: clamped
    assert box.complete and box.acked == 4 and box.next_batch() is None
    with pytest.raises(ValueError):
        Outbox(limit=0)


def test_run_file_reader_reads_complete_lines_only(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    reader = RunFileReader(path)
    assert reader.read(0, 1) is None  # no file yet
    path.write_bytes(b"a,b\n1,nan\n2,3\n4,5")  # the last line is being written
    rows = reader.read(0, 2)
    assert rows is not None
    np.testing.assert_array_equal(rows, [[1.0, np.nan], [2.0, 3.0]])
    assert reader.read(2, 1) is None
    with path.open("ab") as f:
        f.write(b"e-05\n6,7\n")
    rows = reader.read(2, 2)
    assert rows is not None
    np.testing.assert_array_equal(rows, [[4.0, 5e-05], [6.0, 7.0]])
    again = reader.read(1, 1)  # backwards: reads from the start again
    assert again is not None
    np.testing.assert_array_equal(again, [[2.0, 3.0]])
    reader.close()


def test_run_file_reader_goes_back_by_its_index(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("k,x\n" + "".join(f"{i},{i / 7:.9g}\n" for i in range(100)))
    reader = RunFileReader(path)
    reader.INDEX_EVERY = 8
    for first in (0, 50, 90, 41, 3, 97, 64):
        rows = reader.read(first, 3)
        assert rows is not None
        np.testing.assert_array_equal(rows[:, 0], [first, first + 1, first + 2])
        reader.close()  # as at the end of a connection: the index stays
    assert reader.read(99, 2) is None  # row 100 does not exist (yet)
    last = reader.read(99, 1)
    assert last is not None and last[0, 0] == 99
    reader.close()


def test_run_controller_checks_its_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import argparse

    from controller.data.errors import InputError
    from controller.worker import add_controller_arguments

    parser = argparse.ArgumentParser()
    add_controller_arguments(parser)
    monkeypatch.delenv("DDTV_TOKEN", raising=False)
    args = parser.parse_args(["--server", "ws://127.0.0.1:1/", "--runs-dir", str(tmp_path)])
    assert args.bench == "sim"
    with pytest.raises(InputError, match="--token"):
        run_controller(args)
    args = parser.parse_args(["--server", "http://x", "--token", "t"])
    with pytest.raises(InputError, match="--server"):
        run_controller(args)
    args = parser.parse_args(["--token", "t"])
    with pytest.raises(InputError, match="--server"):
        run_controller(args)
