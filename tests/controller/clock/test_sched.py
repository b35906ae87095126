"""try_realtime never raises and reports what it really got; restore goes back."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator

import pytest

from controller.clock.sched import RealtimeReport, restore, try_realtime

LINUX_SCHED = hasattr(os, "sched_setscheduler") and hasattr(os, "sched_getaffinity")


@pytest.fixture
def back_to_normal() -> Iterator[None]:
    """Whatever a test does, leave this thread under SCHED_OTHER on its original CPUs."""
    if not LINUX_SCHED:
        yield
        return
    affinity = os.sched_getaffinity(0)
    yield
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.sched_setaffinity(0, affinity)


def coherent(report: RealtimeReport) -> None:
    assert isinstance(report.fifo, bool)
    assert all(isinstance(m, str) and m for m in report.messages)
    if report.fifo:
        assert report.priority >= 1
        assert not any(m.startswith("SCHED_FIFO") for m in report.messages)
    else:
        assert report.priority == 0
        assert any("SCHED_FIFO" in m for m in report.messages)
    if LINUX_SCHED:
        assert report.affinity == sorted(os.sched_getaffinity(0))
        assert (os.sched_getscheduler(0) == os.SCHED_FIFO) == report.fifo


@pytest.mark.usefixtures("back_to_normal")
def test_try_realtime_reports_what_it_got_and_restore_goes_back(
    caplog: pytest.LogCaptureFixture,
) -> None:
    before = sorted(os.sched_getaffinity(0)) if LINUX_SCHED else None
    with caplog.at_level(logging.INFO, logger="ddtv.rt"):
        report = try_realtime(priority=10)
    coherent(report)
    assert report.previous_affinity == before
    if report.fifo:  # root on the bench PC
        assert report.priority == 10 and report.messages == []
        assert report.affinity == [max(before or [0])]
        assert any(r.levelno == logging.INFO and "granted" in r.message for r in caplog.records)
    else:
        assert any("running without SCHED_FIFO" in r.message for r in caplog.records)
    assert restore(report) == []
    if LINUX_SCHED:
        assert os.sched_getscheduler(0) == os.SCHED_OTHER
        assert sorted(os.sched_getaffinity(0)) == before


@pytest.mark.skipif(not LINUX_SCHED, reason="Linux scheduling calls")
@pytest.mark.skipif(
    LINUX_SCHED and os.geteuid() != 0, reason="needs root (the bench PC) to get SCHED_FIFO"
)
@pytest.mark.usefixtures("back_to_normal")
def test_root_gets_fifo_on_the_requested_cpu() -> None:
    cpu = min(os.sched_getaffinity(0))
    report = try_realtime(priority=50, cpu=cpu)
    try:
        assert report.fifo and report.priority == 50 and report.affinity == [cpu]
        assert report.messages == []
        assert os.sched_getparam(0).sched_priority == 50
    finally:
        restore(report)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.skipif(not LINUX_SCHED, reason="Linux scheduling calls")
@pytest.mark.usefixtures("back_to_normal")
def test_not_permitted_is_reported_not_raised(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level(logging.WARNING, logger="ddtv.rt"):
        report = try_realtime()
    assert not report.fifo and report.priority == 0
    assert report.messages[0].startswith(
        "SCHED_FIFO not permitted: [Errno 1] Operation not permitted"
    )
    assert any(
        r.levelno == logging.WARNING and r.message.startswith("running without SCHED_FIFO: ")
        for r in caplog.records
    )
    coherent(report)
    monkeypatch.undo()
    restore(report)


@pytest.mark.skipif(not LINUX_SCHED, reason="Linux scheduling calls")
@pytest.mark.usefixtures("back_to_normal")
def test_bad_priority_and_bad_cpu_are_reported_not_raised() -> None:
    before = sorted(os.sched_getaffinity(0))
    report = try_realtime(priority=1000, cpu=10_000)
    coherent(report)
    assert not report.fifo
    assert any("priority 1000" in m for m in report.messages)
    assert any(m.startswith("CPU affinity {10000} not set") for m in report.messages)
    assert report.affinity == before
    restore(report)


def test_platform_without_scheduling_calls(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    for name in ("sched_setscheduler", "sched_setaffinity", "sched_getaffinity"):
        monkeypatch.delattr(os, name, raising=False)
    with caplog.at_level(logging.WARNING, logger="ddtv.rt"):
        report = try_realtime()
    assert not report.fifo and report.affinity == []
    assert any("not available" in m for m in report.messages)
    assert any("running without SCHED_FIFO" in r.message for r in caplog.records)
    assert restore(report) == []
