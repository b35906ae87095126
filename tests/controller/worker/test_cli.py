"""``ddtv controller --server`` (controller.worker.cli): its options, and stopping the worker
(cancelling it, as SIGINT and SIGTERM do) during a run."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
from pathlib import Path

import pytest
from websockets.asyncio.server import serve

from controller import protocol as p
from controller.cli import build_parser
from controller.data.errors import InputError
from controller.worker.cli import bench_socket_url, run_controller, serve_until_signal
from controller.worker.session import Worker
from tests.controller.worker.conftest import (
    SCENARIO_TIMEOUT_S,
    TOKEN,
    TestServer,
    sim_factory,
    start_on_first_hello,
)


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


def test_run_controller_checks_its_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    parser = build_parser()  # the real ``ddtv controller`` options
    monkeypatch.delenv("DDTV_TOKEN", raising=False)
    args = parser.parse_args(
        ["controller", "--server", "ws://127.0.0.1:1/", "--runs-dir", str(tmp_path)]
    )
    assert args.bench == "sim"
    with pytest.raises(InputError, match="--token"):
        run_controller(args)
    args = parser.parse_args(["controller", "--server", "http://x", "--token", "t"])
    with pytest.raises(InputError, match="--server"):
        run_controller(args)
    args = parser.parse_args(["controller", "--token", "t"])
    with pytest.raises(InputError, match="--server"):
        run_controller(args)


@pytest.mark.parametrize(
    ("given", "used"),
    [
        ("ws://127.0.0.1:8000", "ws://127.0.0.1:8000/ws/bench"),
        ("ws://127.0.0.1:8000/", "ws://127.0.0.1:8000/ws/bench"),
        ("wss://bench-server.lab", "wss://bench-server.lab/ws/bench"),
        ("ws://127.0.0.1:8000/ws/bench", "ws://127.0.0.1:8000/ws/bench"),
        ("ws://proxy:80/ddtv/ws/bench", "ws://proxy:80/ddtv/ws/bench"),
        ("ws://h:1/?x=1", "ws://h:1/?x=1"),
    ],
)
def test_a_server_url_without_a_path_means_its_bench_socket(given: str, used: str) -> None:
    """``--server ws://HOST:PORT`` is the server; a URL with a path is taken as it is."""
    assert bench_socket_url(given) == used


def test_a_server_url_that_cannot_work_is_refused_naming_the_option() -> None:
    with pytest.raises(InputError, match="--server"):
        bench_socket_url("http://127.0.0.1:8000")
