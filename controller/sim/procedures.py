"""The bench procedures in the batch simulation of the simulated bench (pace fast): their
runs (:class:`SimulatedRuns`, a :class:`~controller.procedures.runs.CheckRuns`) simulate the
bench's true plant (``nonideal`` included), from rest, with the CAN signals' resolution.
``ddtv bench identify|verify`` at pace fast, and the server's jobs on a simulated bench.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from controller.data.bench import BenchConfig
from controller.data.builtin import load_profile
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_TORQUE
from controller.physics.plant import DYNO_TORQUE
from controller.procedures.experiments import Experiment, ExperimentRecord
from controller.procedures.identification import (
    BenchIdentification,
    ExperimentProgress,
    identify,
)
from controller.procedures.runs import TRUE_SPEED, CheckNotMeasuredError, CheckRuns, LoopTally
from controller.procedures.verification import CheckProgress, verify
from controller.sim.hardware import build_hardware
from controller.sim.summarised import simulate_summary
from controller.vocabulary import ControlLaw

FloatArray = npt.NDArray[np.float64]

Resolution = tuple[float, float, float, float]
"""The CAN signals' resolution (``controller.hw.dbc.can_resolution``); zeros: none."""
NO_RESOLUTION: Resolution = (0.0, 0.0, 0.0, 0.0)


def run_experiment(
    bench: BenchConfig,
    experiment: Experiment,
    resolution: Resolution = NO_RESOLUTION,
) -> ExperimentRecord:
    """The experiment on the simulated bench ``bench`` (its true plant, ``nonideal``
    included), from rest; ``resolution`` as the CAN signals have it."""
    # the test object is off: which vehicle it would be does not matter
    hw = build_hardware(load_profile("20t"), bench, 0.0, (0.0, 0.0), resolution=resolution)
    commands = experiment.commands_nm(bench.sample_rate_hz)
    n = commands.shape[0]
    mode = np.array([DEMAND_TORQUE, DEMAND_TORQUE], dtype=np.int64)
    off = np.zeros(2)
    reported = np.empty((n, 2))
    speed = np.empty((n, 2))
    step = resolution[2]
    for k in range(n):
        seen = hw.sense(k, mode, off)
        speed[k] = seen[2:4]
        reported[k] = hw.x[:, DYNO_TORQUE]
        cmd = float(commands[k]) if step <= 0 else round(float(commands[k]) / step) * step
        hw.actuate(k, cmd, cmd)
    return ExperimentRecord(
        experiment.name,
        experiment.description,
        experiment.side_commands_nm(bench.sample_rate_hz),
        reported,
        speed,
        bench.sample_time_s,
    )


class SimulatedRuns:
    """A procedure's runs as batch simulations of the simulated bench (pace fast): the
    experiments on its true plant, the cycles' runs of ``profile`` with ``law``;
    ``omega_act`` is the simulated shaft's true speed."""

    speed_reference = TRUE_SPEED

    def __init__(
        self,
        profile: VehicleProfile,
        bench: BenchConfig,
        law: str = ControlLaw.SPEED_TRACKING,
        resolution: Resolution = NO_RESOLUTION,
    ) -> None:
        self.profile, self.bench, self.law, self.resolution = profile, bench, law, resolution
        self.loop = LoopTally()  # batch simulations: no deadlines

    def cycle(self, label: str, cycle: Cycle, initial_speed_kmh: float | None) -> FloatArray:
        chunks: list[FloatArray] = []
        run, _ = simulate_summary(
            self.profile,
            self.bench,
            cycle,
            self.law,
            initial_speed_kmh=initial_speed_kmh,
            sink=chunks.append,
            resolution=self.resolution,
        )
        rows = np.vstack(chunks)
        if run.status != "completed":
            raise CheckNotMeasuredError(f"the run went {run.status}")
        return rows

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        return run_experiment(self.bench, experiment, self.resolution)


def identify_bench(
    bench: BenchConfig,
    resolution: Resolution = NO_RESOLUTION,
    progress: ExperimentProgress | None = None,
) -> BenchIdentification:
    """Run the experiments on the simulated bench and fit each side."""
    # the test object is off: which vehicle it would be does not matter
    return identify(
        bench, SimulatedRuns(load_profile("20t"), bench, resolution=resolution), progress
    )


def verify_bench(
    profile: VehicleProfile,
    bench: BenchConfig,
    law: str = ControlLaw.SPEED_TRACKING,
    resolution: Resolution = NO_RESOLUTION,
    progress: CheckProgress | None = None,
    daily_only: bool = False,
    runs: CheckRuns | None = None,
) -> dict[str, Any]:
    """:func:`~controller.procedures.verification.verify` with its runs in the batch
    simulation (:class:`SimulatedRuns` of ``law`` and ``resolution``) unless ``runs`` says
    where else they go."""
    runs = runs or SimulatedRuns(profile, bench, law, resolution)
    return verify(profile, bench, runs, progress, daily_only)
