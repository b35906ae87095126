"""The bench interface: what the control loop needs of the hardware, and nothing more.

Backends are chosen by name (:func:`open_backend`): ``sim`` (the default: simulated drives,
sensors and vehicle drive speaking the bench's CAN messages over python-can's ``virtual``
interface) and ``can`` (any python-can interface and channel). The loop calls the same five
methods whichever it is; nothing outside this package knows which backend runs.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile

BACKENDS: dict[str, str] = {
    "sim": "controller.hw.sim_backend:SimBackend",
    "can": "controller.hw.can_backend:CanBackend",
}
"""Backend name -> ``module:Class``, imported on first use."""

RUN_STATE = {"idle": 0, "running": 1, "stopping": 2, "estop": 3, "fault": 4}
"""Heartbeat ``RunState`` / ``BenchState`` values (the DBC's value table)."""

DRIVE_OFF, DRIVE_READY, DRIVE_RUNNING, DRIVE_FAULT, DRIVE_WATCHDOG = 0, 1, 2, 3, 4
DRIVE_STATUS = {0: "off", 1: "ready", 2: "running", 3: "fault", 4: "watchdog"}


@dataclass(frozen=True)
class Readings:
    """One sample of what the bench reports, per side (index 0 left, 1 right).

    ``torque_nm``/``speed_rad_s``: torque and speed sensors; ``drive_*``: the drives' own
    feedback (actual torque N m, speed rad/s, status ``DRIVE_*``); ``counter``: the sensors'
    frame counter; ``rtt_ns``: CAN round trip of the last command the drives echoed (None if
    not known); ``received_ns``: when the newest sensor frame arrived (perf_counter_ns).
    """

    counter: int
    torque_nm: tuple[float, float]
    speed_rad_s: tuple[float, float]
    drive_torque_nm: tuple[float, float] = (0.0, 0.0)
    drive_speed_rad_s: tuple[float, float] = (0.0, 0.0)
    drive_status: tuple[int, int] = (DRIVE_OFF, DRIVE_OFF)
    received_ns: int = 0
    rtt_ns: int | None = None


@dataclass(frozen=True)
class RunSetup:
    """What a backend may need to prepare a run (the simulator uses all of it)."""

    profile: VehicleProfile
    bench: BenchConfig
    initial_speed_rad_s: float
    initial_drive_torque_nm: tuple[float, float]
    replay: bool
    pace: str  # "realtime" or "fast"
    extra: dict[str, Any] = field(default_factory=dict)


class BenchBackend(ABC):
    """Hardware behind one interface. Frame counters run modulo 16 (the DBC's 4 bits)."""

    name: str = "abstract"

    @property
    @abstractmethod
    def resolution(self) -> tuple[float, float, float, float]:
        """Steps of (torque sensor, speed sensor, dynamometer command, drive demand)."""

    @abstractmethod
    def capabilities(self) -> dict[str, Any]:
        """What the server and operator should know: backend, bitrate, bus load, paces."""

    @abstractmethod
    def open(self, setup: RunSetup) -> Readings:
        """Connect and prepare a run; returns the bench's present readings."""

    @abstractmethod
    def send_demand(self, k: int, mode: tuple[int, int], value: tuple[float, float]) -> None:
        """Drive demand of sample k to the vehicle's drive controller (``DriverDemand``)."""

    @abstractmethod
    def read(self, k: int, timeout_s: float) -> Readings | None:
        """Sensor readings for sample k: in lockstep (fast pace) those with k's counter,
        otherwise the newest. None when nothing fresh arrived within ``timeout_s``."""

    @abstractmethod
    def send_command(self, k: int, torque_nm: tuple[float, float], enable: bool) -> None:
        """Dynamometer torque commands of sample k (``DynoTorqueCmd``)."""

    @abstractmethod
    def send_estop(self) -> None:
        """``BenchEStop``: every node goes to its own safe state (drives ramp to rest)."""

    @abstractmethod
    def heartbeat(self, run_state: int) -> None:
        """``Heartbeat_Ctrl`` with the next alive counter."""

    def bench_alive(self) -> bool:
        """Whether the bench's heartbeat is current (always true where there is none)."""
        return True

    @abstractmethod
    def close(self) -> None:
        """Release the bus; also ends the simulated hardware."""


def open_backend(name: str, **options: Any) -> BenchBackend:
    """Instantiate backend ``name`` with ``options`` (see each backend)."""
    from controller.data.errors import InputError

    try:
        target = BACKENDS[name]
    except KeyError:
        raise InputError(
            "--bench", name, f"unknown bench backend (known: {', '.join(BACKENDS)})"
        ) from None
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    backend: BenchBackend = cls(**options)
    return backend
