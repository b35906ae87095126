"""The simulated bench's process is scheduled like the hardware it stands in for."""

from __future__ import annotations

import os

import pytest

from controller.clock.sched import try_realtime
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.hw.interface import RunSetup
from controller.hw.sim_backend import SIM_PRIORITY, SimBackend
from controller.vocabulary import Pace

LINUX_SCHED = hasattr(os, "sched_getscheduler") and hasattr(os, "sched_setscheduler")


def policy_of(native_id: int) -> tuple[int, int]:
    return os.sched_getscheduler(native_id), os.sched_getparam(native_id).sched_priority


def fifo_allowed() -> bool:
    """Whether this process may use SCHED_FIFO at all (root, CAP_SYS_NICE, RLIMIT_RTPRIO)."""
    import threading

    got: list[bool] = []

    def probe() -> None:  # in a throwaway thread, so this one's policy is untouched
        got.append(try_realtime(priority=1, cpu=min(os.sched_getaffinity(0))).fifo)

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return got[0]


@pytest.mark.skipif(not LINUX_SCHED, reason="Linux scheduling calls")
@pytest.mark.parametrize("pace", ["realtime", "lockstep"])
def test_the_simulated_bench_runs_fifo_below_the_loop_in_realtime_pace(
    pace: str, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    if pace == "realtime" and not fifo_allowed():
        pytest.skip("SCHED_FIFO is not permitted to this process")
    backend = SimBackend(pace=Pace(pace))
    backend.open(RunSetup(profile_30t, paper_bench, 5.0, (1000.0, 1000.0), False, Pace(pace)))
    try:
        pid = backend.node_pid  # the simulated bench is a process of its own
        assert pid is not None and pid != os.getpid()
        got = policy_of(pid)
        snapshot = backend.snapshot()
        assert snapshot is not None and snapshot.priority == got  # as the node reads it
    finally:
        backend.close()
    if pace == "realtime":
        # one step below the control loop's SCHED_FIFO 50: the loop always comes first
        assert got == (os.SCHED_FIFO, SIM_PRIORITY) and SIM_PRIORITY == 49
    else:  # lockstep: no clock to keep, an ordinary process
        assert got == (os.SCHED_OTHER, 0)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's thread is untouched
