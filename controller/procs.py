"""The worker's child processes: the 500 Hz loop and the simulated bench.

They start from a fork server (``multiprocessing``'s ``forkserver``) that has imported and
compiled the emulation core once (:mod:`controller.warm`), so a run's processes start in
milliseconds with every numba function compiled: the first run after start-up pays no
compilation inside its loop. The fork server is a fresh single-threaded process, so forking
it is safe even though the worker has threads.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.context
import os
import time
from collections.abc import Iterator
from functools import cache
from multiprocessing import forkserver

PRELOAD = ["controller.warm"]
"""Modules the fork server imports before it forks anything (they compile on import)."""
SINGLE_THREADED = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The children's numerical libraries use no thread pools: a pool's spinning worker thread
inherits SCHED_FIFO and the CPU of a real-time process and starves it (seen: the simulated
bench stuck in scipy's expm at 100 % of its CPU)."""


@cache
def process_context() -> multiprocessing.context.ForkServerContext:
    """The context every child of the worker comes from (fork server, core preloaded)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    with single_threaded_children():
        forkserver.ensure_running()  # it takes its environment from here, now
    return ctx


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """:data:`SINGLE_THREADED` in this process' environment while the block starts child
    processes (they import their numerical libraries with it), then the environment as it
    was."""
    saved = {key: os.environ.get(key) for key in SINGLE_THREADED}
    os.environ.update(SINGLE_THREADED)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def start_fork_server() -> float:
    """Start the fork server now (it compiles the core); seconds it took to be ready."""
    t0 = time.perf_counter()
    # the preload runs before the server answers: a throwaway child shows it is done
    ctx = process_context()
    child = ctx.Process(target=_nothing, name="ddtv-warm-probe")
    child.start()
    child.join()
    return time.perf_counter() - t0


def _nothing() -> None:
    """A child that does nothing (the fork server's readiness probe)."""
