"""The simulated bench: drives, sensors and the vehicle's drive, a CAN node of its own.

It runs in a process of its own (:mod:`controller.hw.sim_process`), as real hardware is its
own node, and exchanges the bench's CAN frames (``bench.dbc``, :mod:`controller.hw.sim_frames`)
with the controller over a bus that crosses processes (:mod:`controller.hw.unixbus`). Its
physics is ``controller.sim.hardware``: the same compiled functions as the batch simulator.

Pace ``realtime``: the hardware ticks at 500 Hz on its own clock, holding the latest command
and demand, as real hardware does (the samples of deadlines its process missed are stepped
through late, so the bench's time keeps up with the clock, and only the newest sample's
frames go out); it holds its initial state until the controller's first frame, so the time
a run takes to start does not count. Pace ``lockstep``: the hardware
steps when the controller's frames of a sample have arrived, so a run over the bus
reproduces the batch run.

Each simulated drive behaves like an industrial drive: it follows valid torque commands
while enabled; ``DriveEnable = 0`` means torque off; ``BenchEStop`` makes it bring its shaft
to rest with its own speed loop within its torque limit, then torque off; and its watchdog
turns the torque off when no valid command arrives within ``watchdog_s``. So the bench goes
to its safe state by itself when the controller dies, and an e-stop from whoever is still
on the bus (the worker) brings the vehicle's drive to zero demand.

The node ends when its owner says so (``stop`` on the control pipe, or SIGTERM), or when its
owner is gone and the drives are off at rest (or :data:`ORPHAN_LIMIT_S` later).

:func:`~controller.hw.sim_process.serve_standalone` (``ddtv sim-bench``) runs the node on its
own, with no owner, on a ``ddtv_unix`` bus directory: a bench to address as hardware
(``--bench can`` / ``--backend can`` with ``--can-interface ddtv_unix --can-channel DIR``),
for rehearsing the CAN path and the identification without a bench. It starts at rest,
keeps its state from run to run as hardware does, and ends on SIGINT or SIGTERM; an e-stop it
received stays latched until it is restarted (as a bench's e-stop needs a reset by hand).
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

import can
import numpy as np

from controller.clock.pacer import Pacer
from controller.clock.sched import try_realtime
from controller.data.signals import DEMAND_ZERO, quantise
from controller.hw import codec
from controller.hw.can_port import FramePort
from controller.hw.counter import AliveCounter
from controller.hw.dbc import FrameError
from controller.hw.interface import (
    COUNTER_MOD,
    DRIVE_OFF,
    DRIVE_RUNNING,
    DRIVE_WATCHDOG,
    RUN_STATE,
    RunSetup,
)
from controller.hw.sim_frames import COMMAND, DEMAND, receivers, transmit
from controller.physics.plant import DYNO_TORQUE, OMEGA
from controller.sim.hardware import build_hardware
from controller.vocabulary import Pace

log = logging.getLogger("ddtv.sim")

STOP_GAIN_NM_S_RAD = 20_000.0
"""Speed-loop gain of a drive's own stop ramp (N m per rad/s)."""
DRIVE_REST_RAD_S = 0.02
"""Below this the simulated drive's own stop ramp counts its shaft at rest and turns off
(rad/s): below the controller's ``REST_RAD_S`` (0.05), so a drive that turned off reads at
rest to the loop, as a real drive's firmware threshold sits below the bench software's."""
SIM_PRIORITY = 49
"""SCHED_FIFO priority of the simulated bench's process in realtime pace (the loop has 50)."""
SIM_CPU = 0
"""The simulated bench runs on CPU 0; the loop has the last CPU to itself."""
CONTROL_POLL_TICKS = 25
"""How often (ticks, 50 ms) the clocked node looks at its control pipe."""
ORPHAN_LIMIT_S = 60.0
"""A node whose owner died ends this long after, safe or not (it cannot be stopped else)."""
HELLO_REPEAT_S = 0.01
"""Lockstep: the present readings are repeated this often until the controller speaks."""
TORQUE_SENSOR_RANGE_NM = 50_000.0
"""Beyond this the torque sensor reports overrange (its CAN signal goes to 100 kN m)."""


@dataclass
class Faults:
    """Faults to inject (for tests and demonstrations), by hardware sample index."""

    silence_sensors_at: int | None = None
    """From this sample on the torque and speed sensors send nothing."""
    freeze_at: int | None = None
    """From this sample on the whole simulated bench stops (no frames at all)."""


@dataclass
class NodeConfig:
    """Everything the simulated bench's process needs (picklable)."""

    channel: str
    setup: RunSetup
    """The run: profile, bench, initial state, replay or not, pace."""
    watchdog_s: float
    resolution: tuple[float, float, float, float]
    faults: Faults = field(default_factory=Faults)
    owner_pid: int = 0


@dataclass(frozen=True)
class NodeSnapshot:
    """The simulated hardware's state, as an inspection port shows it.

    ``omega_rad_s`` and ``dyno_torque_nm`` per side (rad/s, N m), ``mode`` the vehicle
    drive's demand mode per side, ``status`` the drives' ``DRIVE_*``, ``estop`` whether
    ``BenchEStop`` was received, ``sample`` the hardware's sample index.
    """

    omega_rad_s: tuple[float, float]
    dyno_torque_nm: tuple[float, float]
    mode: tuple[int, int]
    status: tuple[int, int]
    estop: bool
    sample: int
    priority: tuple[int, int]
    """(scheduling policy, real-time priority) of the node's process."""


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class SimBench:
    """The simulated bench hardware on its own CAN node."""

    def __init__(self, config: NodeConfig, bus: can.BusABC, control: Connection | None) -> None:
        setup = config.setup
        hardware = build_hardware(
            setup.profile,
            setup.bench,
            setup.initial_speed_rad_s,
            setup.initial_drive_torque_nm,
            motor_lag=not setup.replay,
            resolution=config.resolution,
        )
        self.bus = bus
        self.control = control
        self.hardware = hardware
        self.pace = Pace(setup.pace)
        self.owner_pid = config.owner_pid
        self.watchdog_samples = max(1, round(config.watchdog_s / hardware.h))
        self.faults = config.faults
        self.running = True
        self.j = 0  # hardware sample index
        self.mode = np.zeros(2, dtype=np.int64)
        self.value = np.zeros(2)
        self.command = [float(hardware.x[0, DYNO_TORQUE]), float(hardware.x[1, DYNO_TORQUE])]
        self.enable = [True, True]
        self.status = [DRIVE_RUNNING, DRIVE_RUNNING]
        self.estop = False
        self.last_valid_cmd = 0
        self.cmd_counter = 0
        self.heard = False  # a frame from the controller has arrived
        self._orphaned_at: float | None = None
        self._pending_demand: dict[int, tuple[int, float, int]] = {}
        self._pending_cmd: dict[int, tuple[float, int, int]] = {}
        self._alive = AliveCounter.for_signal("Heartbeat_Bench", "AliveCounter")
        self._out: list[tuple[int, bytes]] = []
        self.port = FramePort(bus)
        self._priority = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)

    # --- the node's life ------------------------------------------------------------------

    def run(self) -> None:
        self._send_feedback()  # present readings, before sample 0
        self._send_sensors(COUNTER_MOD - 1)
        self._flush()
        if self.pace == Pace.LOCKSTEP:
            self._run_lockstep()
        else:
            self._run_clocked()

    def _run_clocked(self) -> None:
        # the bench holds its initial state (repeating its readings) until the controller
        # speaks: the run's clock starts with the controller's first frame
        while self.running and not self.heard:
            frames = self.port.recv(HELLO_REPEAT_S)
            if frames:
                self.heard = True
                for _, fid, data in frames:
                    self._handle(fid, data, clocked=True)
            else:
                self._send_feedback()
                self._send_sensors(COUNTER_MOD - 1)
                self._flush()
                self._look_after_self()
        pacer = Pacer(self.hardware.h)
        pacer.start()
        ticks = 0
        while self.running:
            tick = pacer.wait()
            while frames := self.port.recv(0.0):
                for _, fid, data in frames:
                    self._handle(fid, data, clocked=True)
            # hardware does not pause while its simulator's process waits for a CPU: the
            # samples of skipped deadlines are lived too, late, with the commands held
            for late in range(tick.skipped, -1, -1):
                if self.j > 0:
                    self._actuate()
                self._sense(send=late == 0)
                ticks += 1
                if ticks % CONTROL_POLL_TICKS == 0:
                    self._look_after_self()
                if not self.running:
                    break

    def _run_lockstep(self) -> None:
        last_hello = time.monotonic()
        while self.running:
            frames = self.port.recv(0.05 if self.heard else HELLO_REPEAT_S)
            if frames:
                self.heard = True
                for _, fid, data in frames:
                    self._handle(fid, data, clocked=False)
            else:
                if not self.heard and time.monotonic() - last_hello >= HELLO_REPEAT_S:
                    self._send_feedback()
                    self._send_sensors(COUNTER_MOD - 1)
                    self._flush()
                    last_hello = time.monotonic()
                self._look_after_self()

    def _look_after_self(self) -> None:
        """Answer the owner; end when told to, or when orphaned and safe."""
        if self.control is not None:
            try:
                while self.control.poll():
                    request = self.control.recv()
                    if request == "snapshot":
                        self.control.send(self.snapshot())
                    elif request == "stop":
                        self.control.send(self.snapshot())  # how it was left
                        self.running = False
            except (EOFError, OSError):
                self.control = None  # the owner is gone
        if self.owner_pid and not owner_alive(self.owner_pid) and self._orphaned_at is None:
            log.warning("simulated bench: its owner died; drives go to their safe state")
            self._orphaned_at = time.monotonic()
        if self._orphaned_at is not None:
            safe = all(s != DRIVE_RUNNING for s in self.status) and all(
                abs(float(w)) < DRIVE_REST_RAD_S for w in self.hardware.x[:, OMEGA]
            )
            if safe or time.monotonic() - self._orphaned_at > ORPHAN_LIMIT_S:
                self.running = False

    def take_realtime(self) -> None:
        """Drives and sensors answer by themselves: SCHED_FIFO one step below the loop, on a
        CPU that is not the loop's (where there are two or more), where the system allows."""
        cpus = sorted(os.sched_getaffinity(0))
        try_realtime(priority=SIM_PRIORITY, cpu=cpus[0] if len(cpus) > 1 else None)
        self._priority = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)

    def snapshot(self) -> NodeSnapshot:
        x = self.hardware.x
        return NodeSnapshot(
            omega_rad_s=(float(x[0, OMEGA]), float(x[1, OMEGA])),
            dyno_torque_nm=(float(x[0, DYNO_TORQUE]), float(x[1, DYNO_TORQUE])),
            mode=(int(self.mode[0]), int(self.mode[1])),
            status=(self.status[0], self.status[1]),
            estop=self.estop,
            sample=self.j,
            priority=self._priority,
        )

    # --- frames in ------------------------------------------------------------------------

    def _handle(self, fid: int, data: bytes, clocked: bool) -> None:
        receiver = receivers().get(fid)
        if receiver is None:
            return  # not a frame the drives and the vehicle drive obey
        kind, side, decoder = receiver
        try:
            values = decoder.decode(data)
        except FrameError:
            return  # an invalid frame is no command (the watchdog keeps counting)
        if kind == DEMAND:
            mode, value, counter = values
            demand = (int(mode), float(value), int(counter))
            if clocked:
                self.mode[side], self.value[side] = demand[0], demand[1]
            else:
                self._pending_demand[side] = demand
                if len(self._pending_demand) == 2:
                    for s, (m, v, _) in self._pending_demand.items():
                        self.mode[s], self.value[s] = m, v
                    self._pending_demand.clear()
                    self._sense()
        elif kind == COMMAND:
            torque, enable, counter = values
            cmd = (float(torque), int(enable), int(counter))
            if clocked:
                self._take_command(side, cmd)
                self.last_valid_cmd = self.j
            else:
                self._pending_cmd[side] = cmd
                if len(self._pending_cmd) == 2:
                    for s, c in self._pending_cmd.items():
                        self._take_command(s, c)
                    self._pending_cmd.clear()
                    self.last_valid_cmd = self.j
                    self._actuate()
        elif int(values[0]):  # ESTOP: EStopActive
            self.estop = True

    def _take_command(self, side: int, cmd: tuple[float, int, int]) -> None:
        self.command[side], enable, self.cmd_counter = cmd[0], cmd[1], cmd[2]
        self.enable[side] = bool(enable)
        if self.status[side] == DRIVE_OFF and enable and not self.estop:
            self.status[side] = DRIVE_RUNNING

    # --- the drives and the plant ---------------------------------------------------------

    def _drive_torque(self, side: int) -> float:
        """What drive ``side`` asks of its motor this sample (its own state machine)."""
        hw = self.hardware
        omega = float(hw.x[side, OMEGA])
        limit = hw.bench.dynamometer.torque_limit_nm
        if self.estop:  # stop category 1: brake to rest with the drive's own speed loop
            if abs(omega) < DRIVE_REST_RAD_S:
                self.status[side] = DRIVE_OFF
                return 0.0
            self.status[side] = DRIVE_RUNNING
            return _clip(STOP_GAIN_NM_S_RAD * omega, limit)
        if (
            self.status[side] == DRIVE_RUNNING
            and self.j - self.last_valid_cmd > self.watchdog_samples
        ):
            self.status[side] = DRIVE_WATCHDOG
        if not self.enable[side] and self.status[side] == DRIVE_RUNNING:
            self.status[side] = DRIVE_OFF
        if self.status[side] != DRIVE_RUNNING:
            return 0.0
        return self.command[side]

    def _actuate(self) -> None:
        torque = [self._drive_torque(0), self._drive_torque(1)]
        lockstep = self.pace == Pace.LOCKSTEP
        self.hardware.actuate(self.j if lockstep else self.j - 1, torque[0], torque[1])
        if lockstep:
            self.j += 1

    def _sense(self, send: bool = True) -> None:
        """The sample's sensing and, if ``send``, its frames (feedback, sensors, every 5th
        sample the heartbeat)."""
        if self.estop:
            self.mode[:] = DEMAND_ZERO  # the vehicle drive obeys the e-stop too
        self.hardware.sense(self.j, self.mode, self.value)
        if self.faults.freeze_at is not None and self.j >= self.faults.freeze_at:
            self.running = False
            return
        if not send:
            self.j += 1
            return
        silent = self.faults.silence_sensors_at is not None and (
            self.j >= self.faults.silence_sensors_at
        )
        self._send_feedback()  # before the sensors: a complete set of sensor frames
        if not silent:  # then comes with current drive feedback
            self._send_sensors(self.j % COUNTER_MOD)
        if self.j % 5 == 0:
            state = RUN_STATE["estop"] if self.estop else RUN_STATE["running"]
            self._send(transmit().heartbeat, self._alive.next(), state)
        self._flush()
        if self.pace != Pace.LOCKSTEP:
            self.j += 1

    # --- frames out -----------------------------------------------------------------------

    def _send(self, encoder: codec.Encoder, *values: float) -> None:
        """Queue ``encoder``'s frame of ``values`` (in its field order); :meth:`_flush` sends
        what a sample produced, in one go."""
        self._out.append((encoder.frame_id, encoder.encode(*values)))

    def _flush(self) -> None:
        if self._out:
            self.port.send(self._out, time.time())
            self._out = []

    def _send_sensors(self, counter: int) -> None:
        seen = (
            self.hardware.seen
            if self.j > 0 or counter != COUNTER_MOD - 1
            else self.hardware.meas_ring[0]
        )
        for i, (torque_sensor, speed_sensor) in enumerate(transmit().sensors):
            torque = float(seen[i])
            speed = float(seen[2 + i])
            self._send(
                torque_sensor,
                _clip(torque, 100_000.0),
                counter,
                1 if abs(torque) > TORQUE_SENSOR_RANGE_NM else 0,
            )
            self._send(speed_sensor, _clip(speed, 2147.0), counter, 0)

    def _send_feedback(self) -> None:
        x = self.hardware.x
        for i, feedback in enumerate(transmit().feedback):
            self._send(
                feedback,
                _clip(quantise(float(x[i, DYNO_TORQUE]), 0.01), 83_000.0),  # ActualTorque
                _clip(float(x[i, OMEGA]), 838.0),  # ActualSpeed
                self.status[i],  # DriveStatus
                0,  # FaultCode
                self.cmd_counter,  # Counter
            )


def owner_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
