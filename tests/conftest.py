"""Shared test fixtures: the shared reference data folder and built-in objects."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO / "tests" / "data" / "reference"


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
