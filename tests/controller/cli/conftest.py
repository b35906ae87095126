"""The one ``ddtv simulate`` run of the slopes cycle that several commands' tests read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.controller.cli.helpers import run_quiet, strict_json


@pytest.fixture(scope="package")
def slopes_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any], Path]:
    """``ddtv simulate --profile 30t --cycle slopes --json --out run.csv``, run once."""
    out = tmp_path_factory.mktemp("cli") / "run.csv"
    code, stdout = run_quiet(
        "simulate", "--profile", "30t", "--cycle", "slopes", "--json", "--out", str(out)
    )
    return code, strict_json(stdout), out
