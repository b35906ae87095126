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
import sys
from collections.abc import Sequence
from pathlib import Path

from websockets.exceptions import InvalidURI
from websockets.uri import parse_uri

from controller.data.errors import InputError
from controller.hw.interface import BenchBackend, open_backend
from controller.rt.cli import add_backend_arguments, backend_options
from controller.vocabulary import Pace
from controller.worker.session import Worker
from controller.worker.start import BackendFactory

log = logging.getLogger("ddtv.worker")

EXIT_OK, EXIT_INPUT = 0, 2
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def add_controller_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``ddtv controller`` (serving a server)."""
    add_backend_arguments(parser)
    parser.add_argument("--server", help="campaign server websocket URL (ws:// or wss://)")
    parser.add_argument("--token", help="the bench's access token (default: $DDTV_TOKEN)")
    parser.add_argument("--runs-dir", default="runs", help="where run directories are written")
    parser.add_argument(
        "--name", default=None, help="this bench's name for the server (default: host name)"
    )


def _open_backend(args: argparse.Namespace, pace: str, log_path: Path | None) -> BenchBackend:
    return open_backend(args.bench, **backend_options(args, pace, log_path))


def run_controller(args: argparse.Namespace) -> int:
    """``ddtv controller --server URL --token T ...``: serve until SIGINT or SIGTERM."""
    server = getattr(args, "server", None)
    token = getattr(args, "token", None) or os.environ.get("DDTV_TOKEN")
    if not server:
        raise InputError("command line", "--server", "the server's websocket URL is required")
    if not token:
        raise InputError("command line", "--token", "required (or set DDTV_TOKEN)")
    try:
        parse_uri(server)
    except InvalidURI as err:
        raise InputError("command line", "--server", str(err)) from None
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


def main_controller(argv: Sequence[str] | None = None) -> int:
    """``ddtv controller`` on its own (exit 2 with one line on stderr for bad input)."""
    parser = argparse.ArgumentParser(prog="ddtv controller")
    add_controller_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_controller(args)
    except InputError as err:
        print(f"ddtv: error: {err}", file=sys.stderr)
        return EXIT_INPUT
