"""Whose CPU is whose: the loop takes the last CPU this process may run on."""

from __future__ import annotations

import os

from controller.cpus import allowed_cpus, loop_cpu


def test_the_loop_takes_the_last_allowed_cpu() -> None:
    allowed = sorted(os.sched_getaffinity(0))
    assert allowed_cpus() == allowed
    assert loop_cpu() == allowed[-1]


def test_a_process_held_to_one_cpu_gives_that_one() -> None:
    before = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {max(before)})
        assert allowed_cpus() == [max(before)] and loop_cpu() == max(before)
    finally:
        os.sched_setaffinity(0, before)
