"""Keeping a local cluster's workers off some CPUs (a bench PC's loop core): a Dask worker
plugin that sets the CPU affinity of every thread of each worker process, also of a worker
the nanny restarts. Imported only when asked for (it needs ``distributed``)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["PinWorkers", "thread_affinities"]


def _pin_process(cpus: frozenset[int]) -> None:
    """Every thread of this process onto ``cpus`` (threads made later inherit it)."""
    for tid in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(tid), cpus)


def thread_affinities() -> list[list[int]]:
    """Each thread's allowed CPUs, in this process (a test asks a worker for it)."""
    return [sorted(os.sched_getaffinity(int(t))) for t in sorted(os.listdir("/proc/self/task"))]


class PinWorkers(WorkerPlugin):
    """Pins each worker process, every thread, to ``cpus``."""

    name = "ddtv-pin-workers"

    def __init__(self, cpus: Sequence[int]) -> None:
        self.cpus = frozenset(cpus)

    def setup(self, worker: Any) -> None:
        _pin_process(self.cpus)
