"""The server's local study cluster: a worker per CPU but the loop's, pinned to them (one
worker, unpinned, when the server has one CPU)."""

from __future__ import annotations

import os

from server.studies import local_worker_cpus, local_workers


def test_the_workers_get_every_cpu_but_the_loops() -> None:
    allowed = sorted(os.sched_getaffinity(0))
    workers = local_worker_cpus()
    if len(allowed) == 1:
        assert workers is None and local_workers() == 1
    else:
        assert workers == allowed[:-1] and local_workers() == len(allowed) - 1


def test_a_server_held_to_one_cpu_pins_nothing() -> None:
    before = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {min(before)})
        assert local_worker_cpus() is None and local_workers() >= 1
    finally:
        os.sched_setaffinity(0, before)
