"""Browser streams on a live server during realtime runs of the real worker.

``/ws/runs/{id}?hz=N`` sends a run's telemetry decimated to N rows per second of run time
(first ``history``), ``/ws/events`` every run's and bench's events. A browser that does not
keep up is decimated further and then dropped, without slowing the others, the hub or the
run.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import socket
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from controller.data.rundata import COL, RUN_FILE_COLUMNS
from server.db.runstore import read_rows
from server.fanout import Subscriber
from server.settings import Settings
from tests.server.conftest import (
    LiveServer,
    WorkerThread,
    free_port,
    upload_cycle,
    wait_for,
    wait_run,
)
from tests.server.runs import H

ENDED = ("completed", "aborted", "failed")
BENCH_PARAMETERS = {"base": "combined"}
"""The combined bench at its default safety settings."""


# --- clients ---------------------------------------------------------------------------


class Reader:
    """A browser that reads everything, in a thread, noting when each message came."""

    def __init__(self, url: str, token: str) -> None:
        self._stack = contextlib.ExitStack()  # websockets 17 wants connect() entered
        self.ws: ClientConnection = self._stack.enter_context(
            connect(url, additional_headers={"Authorization": f"Bearer {token}"}, compression=None)
        )
        self.messages: list[tuple[float, dict[str, Any]]] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        try:
            for text in self.ws:
                self.messages.append((time.monotonic(), json.loads(text)))
        except ConnectionClosed:
            pass

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [m for _, m in list(self.messages) if m.get("type") == kind]

    def close(self) -> None:
        self._stack.close()
        self.thread.join(10)


class StalledClient:
    """A browser that stops reading: a raw websocket on a socket with a small receive
    buffer (so the server's buffers fill in seconds, not minutes), read only on demand."""

    def __init__(self, port: int, path: str, token: str) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                f"Sec-WebSocket-Version: 13\r\nAuthorization: Bearer {token}\r\n\r\n"
            ).encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self.sock.recv(4096)
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head

    def congest(self, live: LiveServer) -> None:
        """Cap the server's kernel send buffer of this connection too (Linux grows it to
        4 MB, which a 100 kB/s stream takes 40 s to fill): a congested link to the browser."""
        port = self.sock.getsockname()[1]
        for conn in list(live.server.server_state.connections):
            client = getattr(conn, "client", None)
            if client is not None and client[1] == port:
                sock = conn.transport.get_extra_info("socket")
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 8192)
                return
        raise AssertionError("no server connection for the stalled browser")

    def drain(self, seconds: float) -> list[tuple[int, bytes]]:
        """Read whatever arrives for ``seconds`` (or until the server closes): frames as
        (opcode, payload)."""
        self.sock.settimeout(0.2)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(1 << 16)
            except TimeoutError:
                continue
            if not data:
                break
            self.buf += data
        return self._frames()

    def _frames(self) -> list[tuple[int, bytes]]:
        out, buf = [], self.buf
        while len(buf) >= 2:
            opcode, n, at = buf[0] & 0x0F, buf[1] & 0x7F, 2
            if n == 126:
                (n,), at = struct.unpack(">H", buf[2:4]), 4
            elif n == 127:
                (n,), at = struct.unpack(">Q", buf[2:10]), 10
            if len(buf) < at + n:
                break
            out.append((opcode, buf[at : at + n]))
            buf = buf[at + n :]
        self.buf = buf
        return out

    def close(self) -> None:
        self.sock.close()


def rows_k(messages: list[dict[str, Any]]) -> np.ndarray:
    """The sample index ``k`` of every row of telemetry (or history) messages, in order (not
    ``t_s``: on the bench's clock a skipped deadline adds a period, the rows do not)."""
    k: list[float] = []
    for m in messages:
        col = m["columns"].index("k")
        k.extend(row[col] for row in m["rows"])
    return np.array(k, dtype=float)


def first_of_each_bucket(live: LiveServer, run_id: int, hz: float) -> np.ndarray:
    """``k`` of the stored rows a stream at ``hz`` picks: the first row of every ``1/hz`` s
    of the bench's time. A row's ``t_s`` is a whole number of periods (a skipped deadline
    adds one without a row), so the buckets are counted in periods, not floats."""
    rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))  # row i is sample k=i
    periods = np.rint(rows[:, COL["t_s"]] / H).astype(np.int64)
    buckets = periods // round(1 / (hz * H))
    return np.flatnonzero(np.diff(buckets, prepend=-1) > 0).astype(float)


def subscriber(live: LiveServer, run_id: int, hz: float) -> Subscriber | None:
    for sub in list(live.ctx.hub.fanout.subscribers):
        if sub.topic == ("run", run_id) and sub.hz == hz:
            return sub
    return None


def start_run(live: LiveServer, seconds: float) -> int:
    def post(url: str, **kw: Any) -> httpx.Response:
        return live.http.post(url, headers=live.headers(), **kw)

    name = f"slopes-{seconds:g}s"
    upload_cycle(post, name, seconds)
    r = post(
        "/api/runs",
        json={"profile": "30t", "cycle": name, "bench_parameters": BENCH_PARAMETERS},
    )
    assert r.status_code == 201, r.text
    run_id: int = r.json()["id"]
    return run_id


# --- fixtures --------------------------------------------------------------------------


@pytest.fixture
def tight(tmp_path: Path) -> Iterator[tuple[LiveServer, WorkerThread]]:
    """A live server whose browsers get short queues (4 messages) and 1 s to catch up,
    and a live worker."""
    settings = Settings(
        data_dir=tmp_path / "data",
        port=free_port(),
        lost_link_s=2.0,
        rejoin_grace_s=1.0,
        client_queue=4,
        client_stall_s=1.0,
    )
    live = LiveServer(settings).start()
    worker = WorkerThread(live.ws_url, live.bench_token("sim-1"), "sim-1", tmp_path / "runs")
    try:
        worker.start()
        wait_for(lambda: live.ctx.hub.links, "the worker to connect")
        yield live, worker
    finally:
        worker.stop()
        live.stop()


# --- tests -----------------------------------------------------------------------------


def test_stalled_browser_is_decimated_and_dropped_while_a_reader_keeps_its_rate(
    tight: tuple[LiveServer, WorkerThread],
) -> None:
    live, _ = tight
    viewer = live.tokens["viewer"]
    base = f"ws://127.0.0.1:{live.port}"
    events = Reader(f"{base}/ws/events", viewer)
    run_id = start_run(live, 8.0)
    reader = Reader(f"{base}/ws/runs/{run_id}?hz=50", viewer)
    stalled = StalledClient(live.port, f"/ws/runs/{run_id}?hz=500", viewer)
    try:
        slow = wait_for(lambda: subscriber(live, run_id, 500.0), "the stalled browser")
        stalled.congest(live)
        fast = wait_for(lambda: subscriber(live, run_id, 50.0), "the reading browser")
        # the stalled browser's queue fills: it is decimated, then dropped
        wait_for(lambda: slow.closed, "the stalled browser to be dropped", 20)
        assert slow.dropped > 0 and slow.slowdown > 1
        done = wait_run(live, run_id, ENDED, 40)
        assert done["state"] == "completed", done
        assert done["stored_rows"] == done["samples"]
        # what the stalled browser got once it read again: the start of the stream at full
        # rate, then the close frame of the drop (1013: try again later)
        frames = stalled.drain(5.0)
        texts = [json.loads(p) for op, p in frames if op == 0x1]
        closes = [p for op, p in frames if op == 0x8]
        assert closes and struct.unpack(">H", closes[0][:2])[0] == 1013, frames[-3:]
        k_slow = rows_k([m for m in texts if m["type"] == "telemetry"])
        assert k_slow.size > 0
        assert k_slow[-1] < done["samples"] - 1000  # it never got near the end (2 s)
        wait_for(lambda: slow not in live.ctx.hub.fanout.subscribers, "the drop to finish")
        wait_for(lambda: reader.of_type("run_end"), "the reader to see the run's end", 10)
    finally:
        stalled.close()
        reader.close()
        events.close()
    # the reader kept 50 Hz of run time from its first row to the last, no gap, no repeat
    assert fast.slowdown == 1 and fast.dropped == 0
    telemetry = reader.of_type("telemetry")
    k = rows_k(telemetry)
    assert k.size > 300
    picks = first_of_each_bucket(live, run_id, 50.0)  # about every 10th row (20 ms)
    np.testing.assert_array_equal(k, picks[(picks >= k[0]) & (picks <= k[-1])])
    arrivals = np.array([at for at, m in reader.messages if m["type"] == "telemetry"])
    assert np.diff(arrivals).max() < 2.0  # never held up while the other one stalled
    assert k[-1] >= done["samples"] - 1 - 10  # up to the last sample
    # /ws/events: the run's states and its end (no telemetry)
    kinds = [(m.get("type"), m.get("run_id")) for _, m in events.messages]
    assert ("telemetry", run_id) not in kinds
    states = [m["state"] for m in events.of_type("run_state") if m["run_id"] == run_id]
    assert "running" in states and "completed" in states
    ends = [m for m in events.of_type("run_end") if m["run_id"] == run_id]
    assert len(ends) == 1 and ends[0]["status"] == "completed"
    assert ends[0]["samples"] == done["samples"]


def test_late_subscriber_gets_history_then_the_live_stream(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    viewer = live.tokens["viewer"]
    run_id = start_run(live, 6.0)
    wait_for(
        lambda: (
            live.http.get(f"/api/runs/{run_id}", headers=live.headers("viewer")).json()[
                "stored_rows"
            ]
            >= 1000
        ),
        "two seconds of the run",
        30,
    )
    reader = Reader(f"ws://127.0.0.1:{live.port}/ws/runs/{run_id}", viewer)
    try:
        sub = wait_for(lambda: subscriber(live, run_id, 50.0), "the subscription")
        done = wait_run(live, run_id, ENDED, 60)
        wait_for(lambda: reader.of_type("run_end"), "the run's end on the stream", 20)
    finally:
        reader.close()
    assert done["state"] == "completed", done
    # it kept up (else it would rightly be decimated: see the test above)
    assert sub.dropped == 0 and sub.slowdown == 1, (sub.dropped, sub.slowdown)
    first = reader.messages[0][1]
    assert first["type"] == "history"
    assert first["run_id"] == run_id
    history = rows_k([first])
    assert history[0] == 0 and history[-1] >= 750  # from the start to about now (1.5 s)
    live_rows = rows_k(reader.of_type("telemetry"))
    assert live_rows[0] > history[-1]
    # history and stream join up at the default 50 Hz: no gap, no repeat
    picks = first_of_each_bucket(live, run_id, 50.0)
    np.testing.assert_array_equal(
        np.concatenate([history, live_rows]), picks[picks <= live_rows[-1]]
    )
    assert [m["type"] for _, m in reader.messages].count("history") == 1


def refusal(url: str, headers: dict[str, str]) -> tuple[int, str]:
    """How the server refuses a browser socket: (close code, reason) after the handshake,
    before any message; (HTTP status, "") if it refuses the handshake itself."""
    try:
        with connect(url, additional_headers=headers, compression=None) as ws:
            try:
                message = ws.recv(timeout=10)
            except ConnectionClosed as closed:
                assert closed.rcvd is not None
                return closed.rcvd.code, closed.rcvd.reason
            raise AssertionError(f"a refused browser got a message: {message!r}")
    except InvalidStatus as err:
        return err.response.status_code, ""


def test_browser_sockets_need_a_signed_in_user(live: LiveServer) -> None:
    base = f"ws://127.0.0.1:{live.port}"
    bench_token = live.bench_token("sim-x")
    for path in ("/ws/events", "/ws/runs/1", "/ws/benches/1"):
        for headers in (
            {},
            {"Authorization": "Bearer nonsense"},
            {"Authorization": f"Bearer {bench_token}"},  # a bench's token is no user
        ):
            assert refusal(f"{base}{path}", headers) == (1008, "sign in first"), (path, headers)
    # signed in, but no such run or bench: refused as well
    assert refusal(f"{base}/ws/runs/999", live.headers("viewer")) == (1008, "no such run")
    assert refusal(f"{base}/ws/benches/999", live.headers("viewer")) == (1008, "no such bench")
    # signed in: served (the first message on /ws/events comes with the first event)
    with connect(f"{base}/ws/events", additional_headers=live.headers("viewer"), compression=None):
        assert any(
            s.topic == ("all", None)
            for s in wait_for(lambda: list(live.ctx.hub.fanout.subscribers), "the subscription")
        )
