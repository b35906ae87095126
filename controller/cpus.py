"""Whose CPU is whose on a bench PC: the realtime loop takes the last CPU this process may
run on; other work that shares the PC (a study's workers) keeps off it."""

from __future__ import annotations

import os

__all__ = ["allowed_cpus", "loop_cpu"]


def allowed_cpus() -> list[int] | None:
    """The CPUs this process may run on, sorted; None where the platform cannot say."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def loop_cpu() -> int | None:
    """The CPU the realtime loop takes (``controller.clock.sched.try_realtime``'s default):
    the last of :func:`allowed_cpus`; None where the platform has no CPU affinity."""
    allowed = allowed_cpus()
    return allowed[-1] if allowed else None
