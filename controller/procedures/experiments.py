"""The open-loop experiments: the identification's (docs/physics.md §17.1) and the
verification checks' runs of the dynamometer alone; what each commands, and its record.

Each experiment is a dynamometer-command schedule, the same on both sides, with the drive
torque off (the test object demands 0 N m): the dynamometer alone accelerates and brakes
the shafts. Recorded per sample and side (:class:`ExperimentRecord`): the command sent, the
torque the dynamometer reports, and the speed-sensor reading, as a bench puts them on CAN.
Where an experiment runs is a runner's business (:mod:`controller.procedures.runs`).

* ``torque steps``: steps of known torque from rest, through both directions of rotation:
  the inertia (acceleration under a known torque), the dynamometer's delay and lag (its
  reported torque after each step), the sign of the friction;
* ``coastdown``: spun up to about 40 rad/s, then the dynamometer torque off: the
  deceleration at each speed is the Coulomb friction plus the viscous damping.

The bench model has no backlash, so the slow torque reversal at standstill that would
measure one is not run (docs/physics.md §17.1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from controller.data.cycle import Cycle, parse_cycle_csv
from controller.vocabulary import REST_RAD_S

FloatArray = npt.NDArray[np.float64]

Schedule = tuple[tuple[float, float], ...]
"""(duration s, dynamometer command N m) pieces; negative torque drives the shaft forward."""

TORQUE_STEPS: Schedule = (
    (0.5, 0.0),
    (1.5, -6000.0),
    (1.0, -2000.0),
    (1.0, 0.0),
    (2.0, 3000.0),
    (1.5, 1500.0),
    (1.0, 0.0),
    (1.0, -1500.0),
    (1.0, 0.0),
)
COASTDOWN: Schedule = ((0.5, 0.0), (3.0, -8000.0), (25.0, 0.0))


class Purpose(StrEnum):
    """What a job's runs on a bench are for (and their cycles' name prefix)."""

    IDENTIFICATION = "identification"
    VERIFICATION = "verification"


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    schedule: Schedule
    purpose: Purpose = Purpose.IDENTIFICATION
    """What its runs are for (a verification check's open-loop run, or identification)."""

    def commands_nm(self, sample_rate_hz: float) -> FloatArray:
        return np.concatenate(
            [np.full(round(s * sample_rate_hz), torque) for s, torque in self.schedule]
        )

    def side_commands_nm(self, sample_rate_hz: float) -> FloatArray:
        """The schedule per side, (n, 2): both sides get the same command."""
        commands = self.commands_nm(sample_rate_hz)
        return np.column_stack([commands, commands])

    @property
    def slug(self) -> str:
        """The name as a file or cycle name part (``torque-steps``)."""
        return self.name.replace(" ", "-")


EXPERIMENTS = (
    Experiment(
        "torque steps",
        "steps of known dynamometer torque from rest, both directions: inertia, delay, lag",
        TORQUE_STEPS,
    ),
    Experiment(
        "coastdown",
        "spun up to about 40 rad/s, then the dynamometer torque off: friction and damping",
        COASTDOWN,
    ),
)


RESPONSE = Experiment(
    "response",
    "a step in the dynamometer's torque command from rest: the response-time check",
    ((0.1, 0.0), (0.5, -4000.0)),
    Purpose.VERIFICATION,
)
PARASITIC = Experiment(
    "parasitic",
    "spun up, then the dynamometer torque off: the parasitic-loss check",
    ((3.0, -8000.0), (20.0, 0.0)),
    Purpose.VERIFICATION,
)
CHECK_EXPERIMENTS = (RESPONSE, PARASITIC)
"""The verification checks' open-loop runs (docs/physics.md §17.4)."""
OPEN_LOOP_EXPERIMENTS = EXPERIMENTS + CHECK_EXPERIMENTS
"""Every experiment a run may command open loop (protocol ``start.open_loop``)."""


def experiment_named(name: str) -> Experiment:
    """The open-loop experiment ``name`` (KeyError naming the known ones if none)."""
    for experiment in OPEN_LOOP_EXPERIMENTS:
        if experiment.name == name:
            return experiment
    known = ", ".join(e.name for e in OPEN_LOOP_EXPERIMENTS)
    raise KeyError(f"no experiment {name!r} (known: {known})")


def experiment_cycle_name(experiment: Experiment) -> str:
    """The name of the experiment's cycle (a run of it on a bench: ``identification-...``,
    ``verification-...``)."""
    return f"{experiment.purpose}-{experiment.slug}"


def experiment_cycle_csv(experiment: Experiment, sample_rate_hz: float) -> bytes:
    """The experiment's cycle as a cycle CSV: level ground, the test object's drive torque
    0 N m throughout (a torque replay of zeros), the experiment's length. A run of it with
    the experiment's schedule open loop is the experiment on a bench."""
    n = experiment.commands_nm(sample_rate_hz).shape[0]
    lines = ["t_s,slope_deg,T_d_l_Nm,T_d_r_Nm"]
    lines += [f"{k / sample_rate_hz:.6f},0,0,0" for k in range(n)]
    return ("\n".join(lines) + "\n").encode("ascii")


def experiment_cycle(experiment: Experiment, sample_rate_hz: float) -> Cycle:
    """:func:`experiment_cycle_csv`, parsed."""
    return parse_cycle_csv(
        experiment_cycle_name(experiment),
        experiment_cycle_csv(experiment, sample_rate_hz),
        sample_rate_hz,
    )


@dataclass(frozen=True)
class ExperimentRecord:
    """One experiment's record, (n, 2) per quantity: left, right."""

    name: str
    description: str
    command_nm: FloatArray
    reported_nm: FloatArray
    speed_rad_s: FloatArray
    sample_time_s: float

    @property
    def duration_s(self) -> float:
        return int(self.command_nm.shape[0]) * self.sample_time_s

    @classmethod
    def from_run_rows(
        cls, experiment: Experiment, rows: FloatArray, columns: Sequence[str], sample_time_s: float
    ) -> ExperimentRecord:
        """The record in a run of ``experiment`` on a bench: of its rows (``columns``: the
        run file's names) the schedule's samples, the command sent (``T_D_cmd``), the
        drives' reported torque (``T_D``) and the speed sensor (``omega_meas``), on the
        bench's own time grid. A realtime run whose loop skipped deadlines has rows more
        than one period apart (their ``t_s``); the record puts them back on the grid of
        ``sample_time_s``, as the bench lived them: each command held until the next one
        was sent (the drives hold the latest command), the measured columns interpolated
        linearly over the periods that have no row."""
        n = experiment.commands_nm(1.0 / sample_time_s).shape[0]
        if rows.shape[0] < n:
            raise ValueError(f"rows: {rows.shape[0]} of the experiment's {n} samples")
        index = {name: i for i, name in enumerate(columns)}
        t_s = rows[:n, index["t_s"]]
        period = np.rint((t_s - t_s[0]) / sample_time_s).astype(np.int64)
        on_grid = bool(np.all(np.diff(period) == 1))
        grid = np.arange(int(period[-1]) + 1)
        held = np.searchsorted(period, grid, side="right") - 1

        def pair(quantity: str, unit: str, hold: bool = False) -> FloatArray:
            values = rows[:n, [index[f"{quantity}_l_{unit}"], index[f"{quantity}_r_{unit}"]]]
            if on_grid:
                return values
            if hold:
                return values[held]
            return np.stack([np.interp(grid, period, values[:, i]) for i in (0, 1)], axis=1)

        return cls(
            experiment.name,
            experiment.description,
            pair("T_D_cmd", "Nm", hold=True),
            pair("T_D", "Nm"),
            pair("omega_meas", "rad_s"),
            sample_time_s,
        )

    @property
    def started_at_rest(self) -> bool:
        """Both shafts at rest at the first sample (the fits simulate from rest)."""
        return bool(np.all(np.abs(self.speed_rad_s[0]) < REST_RAD_S))
