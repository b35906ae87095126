"""The reruns of a test that a contended machine failed (``tests/conftest.py``): a failure
with an overrun burst in evidence is run again, any other failure is final at once."""

from __future__ import annotations

import pytest

from tests.conftest import REPO

pytest_plugins = ["pytester"]

CONFTEST = """
import tests.conftest as shared
from tests.conftest import (
    pytest_collection_modifyitems,
    pytest_runtest_makereport,
    pytest_runtest_setup,
)

shared.REALTIME_RERUN_DELAY_S = 0.0
"""

TESTS = """
import json
from pathlib import Path

ATTEMPTS = Path(__file__).with_name("attempts")


def attempt(name):
    seen = ATTEMPTS / name
    seen.parent.mkdir(exist_ok=True)
    seen.write_text(seen.read_text() + "x" if seen.exists() else "x")
    return len(seen.read_text())


def test_burst_in_the_failure():
    assert attempt("failure") >= 2, "run 3 aborted (fault): loop overrun burst"


def test_burst_in_a_run_record(tmp_path):
    if attempt("record") < 3:
        (tmp_path / "run").mkdir()
        (tmp_path / "run" / "meta.json").write_text(json.dumps({"detail": "loop overrun burst"}))
        assert False, "the run ended aborted (fault)"


def test_burst_in_the_captured_output(capsys):
    if attempt("output") < 2:
        import sys
        print("stopping at sample 164: loop overrun burst", file=sys.stderr)
        assert False, "speed reference did not grow"


def test_burst_every_time():
    attempt("always")
    assert False, "loop overrun burst"


def test_another_failure():
    attempt("other")
    assert False, "the run ended aborted (e-stop)"
"""


def test_only_a_failure_with_an_overrun_burst_in_evidence_is_rerun(
    pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PYTHONPATH", str(REPO))  # the project's tests package
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(test_cases=TESTS)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-rR")
    outcomes = result.parseoutcomes()
    # failure 1 then pass; record 2 then pass; output 1 then pass; always 3 reruns
    assert outcomes.get("passed") == 3 and outcomes.get("failed") == 2, outcomes
    assert outcomes.get("rerun") == 1 + 2 + 1 + 3, outcomes
    attempts = pytester.path / "attempts"
    assert (attempts / "always").read_text() == "xxxx"  # the first attempt and 3 reruns
    assert (attempts / "other").read_text() == "x"  # no evidence: final at once
