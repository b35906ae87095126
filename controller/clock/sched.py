"""Real-time scheduling for the loop thread: SCHED_FIFO and a CPU of its own, if allowed.

:func:`try_realtime` asks Linux for the SCHED_FIFO policy at ``priority`` and pins the caller
to one CPU (by default the last one it may run on). Both calls act on the *calling thread*
(pid 0), so call it from the thread that runs the loop. It never raises: whatever it could
not get is explained in the report's ``messages`` and logged (logger ``ddtv.rt``), and the
loop runs anyway, only with worse timing (on the 2-core bench PC under load, p99 period
error about 1.6 ms without SCHED_FIFO, about 260 us with it).

SCHED_FIFO needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of at least ``priority``. The
kernel's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default)
keeps a runaway FIFO thread from locking up the machine; the pacer sleeps most of each
period anyway.

:func:`restore` goes back to SCHED_OTHER and the CPU set the thread had before.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

from controller.cpus import loop_cpu

__all__ = ["RealtimeReport", "restore", "try_realtime"]

log = logging.getLogger("ddtv.rt")


@dataclass(frozen=True)
class RealtimeReport:
    """What :func:`try_realtime` got, read back from the kernel afterwards.

    ``fifo``: the thread runs under SCHED_FIFO; ``priority``: its real-time priority now
    (0 under SCHED_OTHER); ``affinity``: the CPUs it may run on now; ``messages``: what
    failed and why (empty when everything was granted). ``requested_priority``,
    ``requested_cpu`` and ``previous_affinity`` are what was asked and what :func:`restore`
    goes back to.
    """

    fifo: bool
    priority: int
    affinity: list[int]
    messages: list[str] = field(default_factory=list)
    requested_priority: int = 0
    requested_cpu: int | None = None
    previous_affinity: list[int] | None = None


def _affinity() -> list[int] | None:
    try:
        return sorted(os.sched_getaffinity(0))
    except Exception:
        return None


def _policy() -> tuple[bool, int]:
    """(runs under SCHED_FIFO, real-time priority); (False, 0) if unknown."""
    try:
        fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
        return fifo, int(os.sched_getparam(0).sched_priority)
    except Exception:
        return False, 0


def try_realtime(priority: int = 50, cpu: int | None = None) -> RealtimeReport:
    """Try SCHED_FIFO at ``priority`` and pinning to ``cpu`` (default: the last allowed
    CPU). Never raises; returns what was granted, with the reasons for what was not."""
    messages: list[str] = []
    previous_affinity = _affinity()

    if not (hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO")):
        messages.append("SCHED_FIFO not available on this platform (os.sched_setscheduler)")
    else:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError as exc:
            messages.append(
                f"SCHED_FIFO not permitted: {exc} (needs root, CAP_SYS_NICE or"
                f" RLIMIT_RTPRIO >= {priority})"
            )
        except Exception as exc:
            try:
                valid = (
                    f"; valid priorities {os.sched_get_priority_min(os.SCHED_FIFO)}"
                    f"..{os.sched_get_priority_max(os.SCHED_FIFO)}"
                )
            except Exception:
                valid = ""
            messages.append(f"SCHED_FIFO at priority {priority!r} failed: {exc}{valid}")

    target = cpu
    if not hasattr(os, "sched_setaffinity"):
        messages.append("CPU affinity not available on this platform (os.sched_setaffinity)")
    else:
        try:
            target = loop_cpu() if target is None else target
            if target is None:
                raise OSError("the CPUs this process may use are unknown")
            os.sched_setaffinity(0, {target})
        except Exception as exc:
            messages.append(f"CPU affinity {{{target}}} not set: {exc}")

    fifo, got_priority = _policy()
    affinity = _affinity() or []
    report = RealtimeReport(
        fifo=fifo,
        priority=got_priority,
        affinity=affinity,
        messages=messages,
        requested_priority=priority,
        requested_cpu=target,
        previous_affinity=previous_affinity,
    )
    if fifo:
        log.info("SCHED_FIFO granted: priority %d, CPUs %s", got_priority, affinity)
        for message in messages:
            log.warning("real-time setup incomplete: %s", message)
    else:
        log.warning(
            "running without SCHED_FIFO: %s (CPUs %s)",
            "; ".join(messages) or "policy did not change",
            affinity,
        )
    return report


def restore(report: RealtimeReport) -> list[str]:
    """Go back to SCHED_OTHER and the CPU set from before :func:`try_realtime`. Never
    raises; returns what failed (empty on success), each also logged as a warning."""
    messages: list[str] = []
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_OTHER"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except Exception as exc:
            messages.append(f"SCHED_OTHER not restored: {exc}")
    if report.previous_affinity and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, set(report.previous_affinity))
        except Exception as exc:
            messages.append(f"CPU affinity {report.previous_affinity} not restored: {exc}")
    for message in messages:
        log.warning("%s", message)
    if not messages:
        log.info("back to SCHED_OTHER, CPUs %s", _affinity())
    return messages


MCL_CURRENT, MCL_FUTURE = 1, 2


def lock_memory() -> list[str]:
    """``mlockall``: keep this process's pages in RAM (no page fault in the loop).

    Current and future pages where the memory-lock limit allows (root, or an unlimited
    RLIMIT_MEMLOCK), current ones only otherwise. Returns what could not be done (logged).
    """
    import ctypes
    import resource

    messages: list[str] = []
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        flags = MCL_CURRENT | MCL_FUTURE
        if soft != resource.RLIM_INFINITY and os.geteuid() != 0:
            flags = MCL_CURRENT
            messages.append(f"RLIMIT_MEMLOCK {soft} bytes: future pages are not locked")
        if libc.mlockall(flags) != 0:
            err = ctypes.get_errno()
            messages.append(f"mlockall failed: {os.strerror(err)}")
    except (OSError, AttributeError) as exc:
        messages.append(f"mlockall not available: {exc}")
    for message in messages:
        log.warning("memory lock: %s", message)
    return messages
