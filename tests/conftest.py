"""Shared test fixtures (the shared reference data folder and built-in objects), and the
reruns of a test that a contended machine failed.

A test fails on the machine rather than on the code when a real-time run it needs is
stopped by an overrun burst (the loop missed its deadlines: the bench's default safety
setting, more than 50 late ticks in 500, did its job). On a shared virtual machine that
happens while the host takes the CPUs away (steal time), whatever the code. Such a test is
run again, up to :data:`REALTIME_RERUNS` times :data:`REALTIME_RERUN_DELAY_S` apart
(pytest-rerunfailures), with the same settings; the rerun shows as ``R`` and in the
summary. A failure without that evidence is final at once. The evidence is
:data:`~controller.rt.loop.OVERRUN_BURST_DETAIL` in the failure, in the test's captured
output or logs, or in a small text file (a run's ``meta.json``, a process's log) under the
test's ``tmp_path``.
"""

from __future__ import annotations

import time
from collections.abc import Generator
from functools import partial
from pathlib import Path

import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile
from controller.rt.loop import OVERRUN_BURST_DETAIL

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO / "tests" / "data" / "reference"

REALTIME_RERUNS = 3
"""Attempts after the first for a test that failed with an overrun burst in evidence."""
REALTIME_RERUN_DELAY_S = 20.0
"""Pause before each rerun (s): a host's busy spell often passes."""
EVIDENCE_SUFFIXES = frozenset({".json", ".jsonl", ".log", ".txt"})
EVIDENCE_MAX_BYTES = 2_000_000
"""Text files under ``tmp_path`` looked at for the evidence: these kinds, up to this size."""

BURST_SEEN = pytest.StashKey[bool]()
"""On an item: its current attempt failed with an overrun burst in evidence."""
ATTEMPT_STARTED_S = pytest.StashKey[float]()
"""On an item: when its current attempt began (``time.time()``)."""


def _burst_in_files(root: Path, since_s: float) -> bool:
    for path in root.rglob("*"):
        try:
            if path.suffix not in EVIDENCE_SUFFIXES or not path.is_file():
                continue
            status = path.stat()
            if (
                status.st_mtime >= since_s  # written by this attempt, not an earlier one
                and status.st_size <= EVIDENCE_MAX_BYTES
                and OVERRUN_BURST_DETAIL in path.read_text(errors="replace")
            ):
                return True
        except OSError:
            continue
    return False


def burst_evidence(report: pytest.TestReport, tmp_path: Path | None, since_s: float) -> bool:
    """Whether a failed phase's report, or the files its test wrote since ``since_s``
    (``time.time()``), show that a real-time run was stopped by an overrun burst."""
    texts = [str(report.longrepr), *(text for _, text in report.sections)]
    if any(OVERRUN_BURST_DETAIL in text for text in texts):
        return True
    return tmp_path is not None and tmp_path.is_dir() and _burst_in_files(tmp_path, since_s)


def _burst_seen(item: pytest.Item) -> bool:
    return item.stash.get(BURST_SEEN, False)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        item.add_marker(
            pytest.mark.flaky(
                reruns=REALTIME_RERUNS,
                reruns_delay=REALTIME_RERUN_DELAY_S,
                condition=partial(_burst_seen, item),
            )
        )


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    item.stash[BURST_SEEN] = False  # each attempt is judged on its own evidence
    item.stash[ATTEMPT_STARTED_S] = time.time() - 1.0  # file times are coarse on some systems


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    report = yield
    if report.failed:
        tmp_path = getattr(item, "funcargs", {}).get("tmp_path")
        since_s = item.stash.get(ATTEMPT_STARTED_S, 0.0)
        if burst_evidence(report, tmp_path if isinstance(tmp_path, Path) else None, since_s):
            item.stash[BURST_SEEN] = True
    return report


@pytest.fixture
def reference_dir() -> Path:
    """Outputs of the independent reference simulation (copied from shared/reference)."""
    return REFERENCE


@pytest.fixture
def profile_30t() -> VehicleProfile:
    return load_profile("30t")


@pytest.fixture
def profile_20t() -> VehicleProfile:
    return load_profile("20t")


@pytest.fixture
def paper_bench() -> BenchConfig:
    return load_bench("paper")


# --- suite time per directory --------------------------------------------------------------

SUITE_TIME: dict[str, float] = {}
"""Seconds spent per test directory (setup, call and teardown of every test in it)."""


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    folder = str(Path(report.location[0]).parent)
    SUITE_TIME[folder] = SUITE_TIME.get(folder, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """The suite's time per directory, slowest first: where a run's minutes go."""
    if not SUITE_TIME:
        return
    terminalreporter.section("suite time per directory")
    total = sum(SUITE_TIME.values())
    for folder, seconds in sorted(SUITE_TIME.items(), key=lambda kv: -kv[1]):
        terminalreporter.write_line(f"{seconds:8.1f} s  {100 * seconds / total:5.1f} %  {folder}")
    terminalreporter.write_line(f"{total:8.1f} s  total")
