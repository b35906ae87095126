"""Fixtures for real-time runs on the simulated bench."""

from __future__ import annotations

import numpy as np

from controller.data.builtin import load_cycle
from controller.data.cycle import Cycle, validate_cycle
from controller.data.rundata import RUN_FILE_COLUMNS

K_COL = RUN_FILE_COLUMNS.index("k")
"""The sample index column of a run's rows."""


def part_of(name: str, seconds: float) -> Cycle:
    """The first ``seconds`` of a built-in cycle (fast-pace runs cost ~1.3 ms a sample)."""
    full = load_cycle(name)
    n = round(seconds * 500) + 1
    return validate_cycle(
        f"{name}[:{seconds:g}s]",
        {
            "t_s": np.array(full.t_s[:n]),
            "slope_deg": np.array(full.slope_deg[:n]),
            "v_target_kmh": np.array(full.v_target_kmh[:n])
            if full.v_target_kmh is not None
            else np.zeros(n),
        },
    )
