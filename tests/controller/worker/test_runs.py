"""The worker's runs (controller.worker.runs), started by a test server of its own on the
simulated bench at lockstep pace: a full run, e-stop and stop from the server, a busy bench."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from websockets.asyncio.server import ServerConnection

from controller import protocol as p
from controller.worker.session import Worker
from tests.controller.worker.conftest import (
    TestServer,
    assert_delivered_exactly,
    run_file,
    scenario,
    start_msg,
    start_on_first_hello,
)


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


STOPPED_S = 20.0
"""Cycle length (s) of the runs a test stops or e-stops."""


def test_estop_from_the_server(tmp_path: Path) -> None:
    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            warn_early = {"shaft_speed_rad_s": {"warn": 1.0, "stop": 70.0, "estop": 80.0}}
            # long enough that the e-stop, sent on the third telemetry message, comes
            # before the cycle's end however fast lockstep runs
            await ws.send(p.encode(start_msg("run-4", limits=warn_early, seconds=STOPPED_S)))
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
    assert end.samples < STOPPED_S * 500
    alarms = server.of_type(p.Alarm)
    assert alarms and alarms[0].quantity == "shaft_speed_rad_s" and alarms[0].level == "warn"
    assert alarms[0].threshold == 1.0 and alarms[0].value > 1.0
    assert alarms[0].t_s == pytest.approx(alarms[0].k * 0.002)


def test_stop_and_busy(tmp_path: Path) -> None:
    """A second start while running is refused ("bench busy"); a repeated start of the
    running run is ignored; stop ends the run aborted by the operator."""

    async def hook(server: TestServer, ws: ServerConnection, msg: p.WorkerMessage) -> None:
        if isinstance(msg, p.Hello):
            await ws.send(p.encode(start_msg("run-5", seconds=STOPPED_S)))
        if isinstance(msg, p.Telemetry) and msg.seq == 2:
            await ws.send(p.encode(start_msg("run-6")))
            await ws.send(p.encode(start_msg("run-5", seconds=STOPPED_S)))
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
