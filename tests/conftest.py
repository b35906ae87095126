"""Shared test fixtures: the shared reference data folder and built-in objects."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile

REPO = Path(__file__).resolve().parents[1]
SHARED_REFERENCE = REPO.parent / "shared" / "reference"


@pytest.fixture
def reference_dir() -> Path:
    """``../shared/reference`` beside the project (CI has it too); skip if it is absent."""
    if not SHARED_REFERENCE.is_dir():
        pytest.skip("../shared/reference is not present")
    return SHARED_REFERENCE


@pytest.fixture
def profile_30t() -> VehicleProfile:
    return load_profile("30t")


@pytest.fixture
def profile_20t() -> VehicleProfile:
    return load_profile("20t")


@pytest.fixture
def paper_bench() -> BenchConfig:
    return load_bench("paper")
