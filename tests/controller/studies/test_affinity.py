"""A local cluster asked to keep off some CPUs: every thread of its worker processes runs
only on the CPUs given (a bench PC's loop core stays free), and the study says where."""

from __future__ import annotations

import os

import pytest

from controller.studies.affinity import thread_affinities
from controller.studies.runner import open_client


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_the_workers_threads_keep_to_the_cpus_given() -> None:
    first = min(os.sched_getaffinity(0))
    with open_client(None, 1, [first]) as (client, where):
        client.wait_for_workers(1, timeout=60)
        per_worker = client.run(thread_affinities)
    assert where == f"local (1 worker processes) on CPUs {first}"
    (threads,) = per_worker.values()
    assert threads and all(cpus == [first] for cpus in threads)
    assert len(os.sched_getaffinity(0)) >= 2  # this process is untouched
