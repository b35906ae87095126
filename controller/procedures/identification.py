"""The bench identification (docs/physics.md §17.1): every identification experiment
(:data:`~controller.procedures.experiments.EXPERIMENTS`) in turn on a runner
(:class:`~controller.procedures.runs.ExperimentRuns`: the batch simulation, the run engine or
the server's queue), then the fits of each side from their records.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from controller.analysis.identify import SideIdentification, identify_side
from controller.data.bench import BenchConfig
from controller.procedures.experiments import EXPERIMENTS, Experiment, ExperimentRecord
from controller.procedures.runs import ExperimentRuns

ExperimentProgress = Callable[[int, int, Experiment], None]
"""``progress(i, n, experiment)``: before experiment ``i`` of ``n`` (from 1)."""


@dataclass(frozen=True)
class BenchIdentification:
    """Both sides identified from the experiments' records."""

    left: SideIdentification
    right: SideIdentification
    records: list[ExperimentRecord]

    def side(self, index: int) -> SideIdentification:
        return self.left if index == 0 else self.right

    def as_dict(self) -> dict[str, Any]:
        """``ddtv bench identify --json``: ``identified`` per side (value and standard error),
        ``experiments`` (what ran, and each side's fit residuals)."""
        experiments = [
            {
                "name": r.name,
                "description": r.description,
                "duration_s": r.duration_s,
                "samples": int(r.command_nm.shape[0]),
            }
            for r in self.records
        ]
        experiments.append(
            {
                "name": "slow torque reversal",
                "description": "not run: the bench model has no backlash",
                "duration_s": 0.0,
                "samples": 0,
            }
        )
        fits = {
            name: {
                "dynamometer_residual_rms_nm": ident.dynamometer.residual_rms_nm,
                "speed_residual_rms_rad_s": ident.shaft.residual_rms_rad_s,
                "measurement_delay_samples": ident.shaft.measurement_delay_samples,
            }
            for name, ident in (("left", self.left), ("right", self.right))
        }
        return {
            "identified": {"left": self.left.as_dict(), "right": self.right.as_dict()},
            "fit": fits,
            "experiments": experiments,
        }

    def model_section(self, source: str) -> dict[str, Any]:
        """The bench JSON ``model`` section of the identified values."""
        return {
            "left": self.left.model_values(),
            "right": self.right.model_values(),
            "source": source,
        }


def identify_records(bench: BenchConfig, records: list[ExperimentRecord]) -> BenchIdentification:
    """Fit each side from the experiments' records, wherever they ran; the nominal plant
    values are the fits' start."""
    start = (bench.inertia.total_kg_m2, bench.damping_nm_s_rad, 0.0)
    sides = [
        identify_side(
            [(r.command_nm[:, i], r.reported_nm[:, i], r.speed_rad_s[:, i]) for r in records],
            bench.sample_time_s,
            start,
        )
        for i in range(2)
    ]
    return BenchIdentification(sides[0], sides[1], records)


def identify(
    bench: BenchConfig, runs: ExperimentRuns, progress: ExperimentProgress | None = None
) -> BenchIdentification:
    """Every identification experiment on ``runs`` in turn, then the fits of
    :func:`identify_records`; what a run that did not complete raises, passes through (the
    records so far are no identification)."""
    records = []
    for i, experiment in enumerate(EXPERIMENTS):
        if progress is not None:
            progress(i + 1, len(EXPERIMENTS), experiment)
        records.append(runs.experiment(experiment))
    return identify_records(bench, records)
