"""A small websocket server of the tests' own (127.0.0.1, port 0) for the controller
worker, which runs against it on the simulated bench at lockstep pace."""

from __future__ import annotations

import asyncio
import contextlib
import http
from collections import defaultdict
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.http11 import Request, Response

from controller import protocol as p
from controller.data.builtin import load_bench, load_profile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import BenchBackend
from controller.hw.sim_backend import SimBackend
from controller.vocabulary import Pace
from controller.worker.session import Worker
from tests.helpers import cycle_csv_text

T = TypeVar("T")
TOKEN = "s3cret-token"
SCENARIO_TIMEOUT_S = 30.0


def sim_factory(pace: str, log_path: Path | None) -> BenchBackend:
    return SimBackend(pace=pace, log_path=log_path)


def slopes_csv(seconds: float = 3.0) -> str:
    """The first ``seconds`` of the built-in ``slopes`` cycle as cycle CSV text."""
    return cycle_csv_text(seconds)


def start_msg(
    run_id: str,
    limits: dict[str, Any] | None = None,
    seconds: float = 3.0,
    pace: Pace = Pace.LOCKSTEP,
    **safety: Any,
) -> p.Start:
    """Start ``run_id``: 30t on the paper bench (with changed ``safety`` and ``limits``),
    ``seconds`` of slopes as CSV text, by default lockstep (the loop's process and the
    simulated bench's process over the bus, frame for frame, as fast as both go: on a quick
    machine 3 s of cycle take a fraction of a second). A test whose outcome needs the run
    to last a given wall time asks for ``Pace.REALTIME``."""
    bench = load_bench("paper").model_dump()
    bench["safety"].update(safety)
    bench["limits"].update(limits or {})
    return p.Start(
        run_id=run_id,
        profile=load_profile("30t").model_dump(),
        bench=bench,
        cycle=p.CycleSpec(csv=slopes_csv(seconds), name=f"slopes[:{seconds:g}s]"),
        controller="speed-tracking",
        pace=pace,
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
