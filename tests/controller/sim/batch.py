"""The rows of a batch run, gathered from its sink: what the simulation tests compare."""

from __future__ import annotations

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.builtin import load_cycle
from controller.data.profile import VehicleProfile
from controller.sim import simulate


def rows_of(
    profile: VehicleProfile, bench: BenchConfig, cycle_name: str, **kw: object
) -> np.ndarray:
    chunks: list[np.ndarray] = []
    simulate(profile, bench, load_cycle(cycle_name), sink=chunks.append, **kw)  # type: ignore[arg-type]
    return np.vstack(chunks)
