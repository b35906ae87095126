"""``ddtv controller --server URL --token T [--bench sim|can ...] [--runs-dir DIR]``: the
worker process, serving a campaign server (:class:`~controller.worker.session.Worker`) until
SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import asyncio
import functools
import logging
import os
import signal
import socket
from pathlib import Path

from websockets.exceptions import InvalidURI
from websockets.uri import parse_uri

from controller.data.errors import InputError
from controller.hw.interface import BenchBackend, open_backend
from controller.protocol import BENCH_SOCKET_PATH
from controller.rt.cli import backend_options
from controller.vocabulary import Pace
from controller.worker.session import Worker
from controller.worker.start import BackendFactory

log = logging.getLogger("ddtv.worker")

EXIT_OK, EXIT_INPUT = 0, 2
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _open_backend(args: argparse.Namespace, pace: str, log_path: Path | None) -> BenchBackend:
    return open_backend(args.bench, **backend_options(args, pace, log_path))


def bench_socket_url(server: str) -> str:
    """The server's bench websocket: ``server`` as given, or with the server's ``/ws/bench``
    when it names no path (``ws://host:8000``). An InputError for a URL that cannot work."""
    try:
        uri = parse_uri(server)
    except InvalidURI as err:
        raise InputError("command line", "--server", str(err)) from None
    if uri.path in ("", "/") and not uri.query:
        return server.rstrip("/") + BENCH_SOCKET_PATH
    return server


def run_controller(args: argparse.Namespace) -> int:
    """``ddtv controller --server URL --token T ...``: serve until SIGINT or SIGTERM."""
    server = getattr(args, "server", None)
    token = getattr(args, "token", None) or os.environ.get("DDTV_TOKEN")
    if not server:
        raise InputError("command line", "--server", "the server's websocket URL is required")
    if not token:
        raise InputError("command line", "--token", "required (or set DDTV_TOKEN)")
    server = bench_socket_url(server)
    factory: BackendFactory = functools.partial(_open_backend, args)
    factory(Pace.REALTIME, None).close()  # bad backend options fail here, as InputError
    name = getattr(args, "name", None) or socket.gethostname()
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    worker = Worker(Path(getattr(args, "runs_dir", None) or "runs"))
    asyncio.run(serve_until_signal(worker, server, token, name, factory))
    return EXIT_OK


async def serve_until_signal(
    worker: Worker, url: str, token: str, name: str, factory: BackendFactory
) -> None:
    """``worker.serve(...)`` until SIGINT or SIGTERM (the handlers go again afterwards)."""
    task = asyncio.current_task()
    assert task is not None
    loop = asyncio.get_running_loop()
    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, task.cancel)
    try:
        await worker.serve(url, token, name, factory)
    except asyncio.CancelledError:
        log.info("worker stopped")
    finally:
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
