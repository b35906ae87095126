"""The bench interface: what the control loop needs of the hardware, and nothing more.

Backends are chosen by name (:func:`open_backend`): ``sim`` (the default: simulated drives,
sensors and vehicle drive in a process of their own, speaking the bench's CAN messages over
a bus that crosses processes, :mod:`controller.hw.unixbus`) and ``can`` (any python-can
interface and channel). Nothing outside this package knows which backend runs.

A backend object lives in two processes. In the worker's process it is the bench: it is
asked to :meth:`~BenchBackend.prepare` a run (the simulator starts its hardware's process
there), whether the bench is still there (:meth:`~BenchBackend.bench_lost`), and to bring
the bench to its safe state when the loop's process died
(:meth:`~BenchBackend.bring_to_safe_state`). A copy goes to the loop's process (it pickles),
which opens it and calls the frame methods (:meth:`~BenchBackend.open`,
:meth:`~BenchBackend.read`, the ``send_*`` methods, :meth:`~BenchBackend.heartbeat`).
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from controller.data.bench import BenchConfig
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.vocabulary import REST_RAD_S, Pace, RunStateCode

BACKENDS: dict[str, str] = {
    "sim": "controller.hw.sim_backend:SimBackend",
    "can": "controller.hw.can_backend:CanBackend",
}
"""Backend name -> ``module:Class``, imported on first use."""

RUN_STATE = {code.name.lower(): int(code) for code in RunStateCode}
"""Heartbeat ``RunState`` / ``BenchState`` values (the DBC's value table)."""

DRIVE_OFF, DRIVE_READY, DRIVE_RUNNING, DRIVE_FAULT, DRIVE_WATCHDOG = 0, 1, 2, 3, 4
"""The drives' ``DriveStatus`` (the DBC's value table)."""
COUNTER_MOD = 16
"""Frame counters run modulo 16 (the DBC's 4-bit ``Counter`` signals)."""
SIDES = ("L", "R")
"""Message name suffixes of the two sides (index 0 left, 1 right)."""
TORQUE_GONE_NM = 1.0
"""A drive's reported torque (N m) below which its torque counts as gone: with its status
off and its shaft at rest, the side is in its safe state (the dynamometer's own lag takes
its torque down after the drive turns off, so *off* alone is not yet *no torque*)."""


def side_safe(status: int, speed_rad_s: float, torque_nm: float) -> bool:
    """One side's safe state from its drive's feedback: off, at rest, no torque."""
    return status == DRIVE_OFF and abs(speed_rad_s) < REST_RAD_S and abs(torque_nm) < TORQUE_GONE_NM


FrameSink = Callable[[float, Sequence[tuple[int, bytes]], bool], None]
"""``sink(timestamp_s, [(arbitration_id, data), ...], received)``: where a backend reports the
frames it sends and receives, a batch at a time, for the run's CAN log."""


class Readings(NamedTuple):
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
    pace: Pace


class BenchBackend(ABC):
    """Hardware behind one interface. Frame counters run modulo 16 (the DBC's 4 bits)."""

    name: str = "abstract"
    paces: tuple[Pace, ...] = (Pace.REALTIME,)
    """The paces this bench runs at (``fast`` only where the bench is simulated)."""
    frame_sink: FrameSink | None = None
    """Set in the loop's process: every frame sent and received goes there (the CAN log)."""
    log_path: Path | None = None
    """Where the run's CAN log goes (``.blf``, ``.asc``; None: no log)."""

    # --- in the worker's process ----------------------------------------------------------

    def prepare(self, setup: RunSetup) -> None:  # noqa: B027 (a hook: nothing by default)
        """Make the bench ready for a run before the loop's process opens it."""

    def bench_lost(self) -> str | None:
        """Why the bench is gone for good (its process died), or None while it is there."""
        return None

    @abstractmethod
    def bring_to_safe_state(self, timeout_s: float) -> bool:
        """The survivor's stop path (the loop's process died): e-stop, zero demand, torque
        off, until the drives report off at rest or ``timeout_s`` passes; whether they did."""

    # --- in the loop's process ------------------------------------------------------------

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

    @abstractmethod
    def send_tick(
        self,
        k: int,
        torque_nm: tuple[float, float],
        enable: bool,
        next_mode: tuple[int, int],
        next_value: tuple[float, float],
        run_state: int | None,
        estop: bool,
        vehicle: tuple[float, float, float, float] | None = None,
    ) -> None:
        """What the loop sends at the end of tick k, in this order and in one go where the
        bus allows: ``BenchEStop`` (when ``estop``), the commands of sample k, the drive
        demand of sample k + 1, a heartbeat (when ``run_state`` is given), ``VehicleState``
        (when ``vehicle`` is given: the emulated hull's speed km/h, each track's slip and the
        distance travelled m, for the test object; the loop sends it every 10th tick, 50 Hz;
        a bench without the message ignores it)."""

    @abstractmethod
    def latest(self) -> Readings | None:
        """The newest values received, fresh or not (None before any sensor frame)."""

    @abstractmethod
    def close(self) -> None:
        """Release what this copy holds: the bus; in the worker, the simulated hardware."""


def open_backend(name: str, **options: Any) -> BenchBackend:
    """Instantiate backend ``name`` with ``options`` (see each backend); an unknown option
    is an :class:`InputError` naming it."""
    try:
        target = BACKENDS[name]
    except KeyError:
        raise InputError(
            "--bench", name, f"unknown bench backend (known: {', '.join(BACKENDS)})"
        ) from None
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    try:
        backend: BenchBackend = cls(**options)
    except TypeError as err:  # an option the backend does not take
        raise InputError("--bench", name, f"bad backend option: {err}") from None
    return backend
