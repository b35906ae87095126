"""The run vocabulary: one name for one thing, used by the worker, the protocol, the server
and (through ``/api/meta``) the console.

Every value is a ``StrEnum`` (or ``IntEnum`` for codes that travel on CAN and in run files),
so it compares equal to, and serialises as, the plain string or number it always was.
"""

from __future__ import annotations

from enum import IntEnum, StrEnum
from typing import Final

__all__ = [
    "MU_EXCLUSION_NM",
    "QUEUED",
    "ControlLaw",
    "EndStatus",
    "Pace",
    "Phase",
    "Reason",
    "RunStateCode",
]


class Pace(StrEnum):
    """How a run is paced.

    ``realtime``: the 500 Hz loop on its own clock, against real or simulated hardware.
    ``lockstep``: the loop steps with the simulated bench over the bus, frame for frame,
    as fast as both go (the real-time code path, without the clock).
    ``fast``: the batch simulator inside the worker (``ddtv simulate``'s compiled step and
    plant), about a hundred times real time; simulated benches only.
    """

    REALTIME = "realtime"
    LOCKSTEP = "lockstep"
    FAST = "fast"


class ControlLaw(StrEnum):
    """The control laws a run may use (``--controller``; the codes the compiled step knows
    them by: ``controller.control.records.LAWS``).

    ``speed-tracking``: the default, speed tracking with drive-torque feedforward
    (docs/physics.md §8.2); ``speed-tracking-paper``: eq. (17) as the paper has it (§8.6);
    ``imd``: see docs/physics.md §8.
    """

    SPEED_TRACKING = "speed-tracking"
    SPEED_TRACKING_PAPER = "speed-tracking-paper"
    IMD = "imd"


QUEUED: Final = "queued"
"""A run's state on the server from its creation until a worker starts it (then a
:class:`Phase`, then an :class:`EndStatus`)."""


class Phase(StrEnum):
    """The control loop's phase (``run_state`` messages carry these, plus the end states)."""

    SPIN_UP = "spin-up"
    """Before a run that starts at speed: the dynamometers bring the shafts to it
    (:mod:`controller.rt.spinup`); the loop's own phase, the server sees the run running."""
    RUNNING = "running"
    STOPPING = "stopping"
    ESTOP = "estop"
    SETTLING = "settling"
    SAFE = "safe"


class EndStatus(StrEnum):
    """How a run ended."""

    COMPLETED = "completed"
    ABORTED = "aborted"
    FAILED = "failed"


class Reason(StrEnum):
    """Why a run stopped early."""

    OPERATOR = "operator"
    ESTOP = "e-stop"
    LIMIT = "limit"
    FAULT = "fault"
    LOST_LINK = "lost link"


class RunStateCode(IntEnum):
    """``run_state`` in run files and ``RunState``/``BenchState`` on CAN (the DBC's table)."""

    IDLE = 0
    RUNNING = 1
    STOPPING = 2
    ESTOP = 3
    FAULT = 4
    SPIN_UP = 5
    """The spin-up before the cycle (rows with negative ``t_s``)."""


MU_EXCLUSION_NM = 1000.0
"""Samples with |T_ref| below this (N m, whole vehicle) are left out of mu (docs/physics.md)."""
SAMPLE_RATE_HZ = 500.0
"""The bench's sample rate (Hz): Table 1's 500 Hz, h = 2 ms; the default of every format."""
REST_RAD_S = 0.05
"""A shaft slower than this (rad/s) is at rest: the safe state, and where an experiment on a
bench must start."""
