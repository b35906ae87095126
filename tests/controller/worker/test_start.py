"""Starts that do not run (controller.worker.start): the worker reports the bad field and
runs nothing."""

from __future__ import annotations

from pathlib import Path

from websockets.asyncio.server import ServerConnection

from controller import protocol as p
from controller.data.builtin import load_profile
from controller.worker.session import Worker
from tests.controller.worker.conftest import TestServer, scenario, start_msg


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
