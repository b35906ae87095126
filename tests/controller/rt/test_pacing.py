"""What differs between a realtime and a lockstep loop, per pace, without a bus or a clock."""

from __future__ import annotations

import time

import pytest

from controller.clock.pacer import Pacer, PacingFast, Tick
from controller.data.bench import BenchConfig
from controller.rt.pacing import (
    LOCKSTEP_ESTOP_WAIT_S,
    LOCKSTEP_FEEDBACK_TIMEOUT_S,
    LOCKSTEP_SHUTDOWN_READ_WAIT_S,
    SHUTDOWN_READ_WAIT_S,
    LockstepPace,
    RealtimePace,
    loop_pace,
)
from controller.vocabulary import Pace
from tests.helpers import bench_with

LATE = Tick(index=7, deadline_ns=0, woke_ns=0, period_error_ns=0, elapsed_s=0.0031, overrun=True)


def test_realtime_reads_what_arrived_and_takes_the_true_time(paper_bench: BenchConfig) -> None:
    pace = RealtimePace(paper_bench)
    assert pace.pace == Pace.REALTIME
    assert isinstance(pace.pacer(), Pacer)
    assert pace.pacer().period_s == paper_bench.sample_time_s
    # the bus brings the frames on its own clock: a tick never waits for them
    assert pace.read_wait_s(controlling=True) == 0.0
    assert pace.read_wait_s(controlling=False) == 0.0
    assert pace.feedback_timeout_s == paper_bench.safety.feedback_timeout_s
    assert pace.dt_s(LATE) == 0.0031  # the true elapsed time, late tick or not
    assert pace.shutdown_read_wait_s == SHUTDOWN_READ_WAIT_S


def test_realtime_shutdown_sleeps_a_sample(paper_bench: BenchConfig) -> None:
    slept: list[float] = []
    RealtimePace(paper_bench, sleep=slept.append).shutdown_pause()
    assert slept == [paper_bench.sample_time_s]


def test_lockstep_waits_for_its_samples_and_takes_h(
    paper_bench: BenchConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    pace = LockstepPace(paper_bench)
    assert pace.pace == Pace.LOCKSTEP
    assert isinstance(pace.pacer(), PacingFast)
    # the simulated bench may be slow: at least 2 s for a sample's frames while controlling
    assert paper_bench.safety.feedback_timeout_s < LOCKSTEP_FEEDBACK_TIMEOUT_S
    assert pace.feedback_timeout_s == LOCKSTEP_FEEDBACK_TIMEOUT_S
    assert pace.read_wait_s(controlling=True) == LOCKSTEP_FEEDBACK_TIMEOUT_S
    # in an e-stop or with the torque off the sensors may be silent: a short wait
    assert pace.read_wait_s(controlling=False) == LOCKSTEP_ESTOP_WAIT_S
    assert pace.dt_s(LATE) == paper_bench.sample_time_s  # the samples' time, not the clock's
    assert pace.shutdown_read_wait_s == LOCKSTEP_SHUTDOWN_READ_WAIT_S
    slept: list[float] = []
    monkeypatch.setattr(time, "sleep", slept.append)
    pace.shutdown_pause()
    assert slept == []  # the simulated bench steps when asked: no pause


def test_lockstep_keeps_a_longer_feedback_timeout(paper_bench: BenchConfig) -> None:
    slow = bench_with(
        paper_bench, safety={**paper_bench.safety.model_dump(), "feedback_timeout_s": 3.0}
    )
    pace = LockstepPace(slow)
    assert pace.feedback_timeout_s == 3.0
    assert pace.read_wait_s(controlling=True) == 3.0


@pytest.mark.parametrize(
    ("pace", "kind", "pacer"),
    [
        (Pace.REALTIME, RealtimePace, Pacer),
        ("realtime", RealtimePace, Pacer),
        (Pace.LOCKSTEP, LockstepPace, PacingFast),
        ("lockstep", LockstepPace, PacingFast),
        (Pace.FAST, RealtimePace, PacingFast),  # unpaced: the engine runs the batch instead
    ],
)
def test_each_pace_has_its_object(
    paper_bench: BenchConfig, pace: str, kind: type, pacer: type
) -> None:
    got = loop_pace(pace, paper_bench)
    assert isinstance(got, kind)
    assert isinstance(got.pacer(), pacer)


def test_an_unknown_pace_is_refused(paper_bench: BenchConfig) -> None:
    with pytest.raises(ValueError, match="slow"):
        loop_pace("slow", paper_bench)
