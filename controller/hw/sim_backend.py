"""The ``sim`` backend: a simulated bench that speaks the bench's CAN messages.

The simulated drives, torque and speed sensors and the vehicle's drive run in a thread of
the worker process with their own clock, exchanging real CAN frames with the controller over
python-can's ``virtual`` interface (which does not cross processes). Their physics is
``controller.sim.hardware``: the same compiled functions as the batch simulator.

Pace ``realtime``: the hardware ticks at 500 Hz on its own clock, holding the latest command
and demand, as real hardware does. Pace ``fast``: the hardware steps when the controller's
frames of a sample have arrived (lockstep), so a run over the bus reproduces the batch run.

Each simulated drive behaves like an industrial drive: it follows valid torque commands
while enabled; ``DriveEnable = 0`` means torque off; ``BenchEStop`` makes it bring its shaft
to rest with its own speed loop within its torque limit, then torque off; and its watchdog
turns the torque off when no valid command arrives within ``watchdog_s``.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from controller.hw import codec
from controller.hw.can_backend import COUNTER_MOD, SIDES, CanBackend
from controller.hw.interface import (
    DRIVE_OFF,
    DRIVE_RUNNING,
    DRIVE_WATCHDOG,
    RUN_STATE,
    Readings,
    RunSetup,
)
from controller.physics.plant import DYNO_TORQUE, OMEGA
from controller.rt.pacer import Pacer
from controller.rt.sched import try_realtime
from controller.sim.hardware import DEMAND_ZERO, SimHardware, build_hardware, quantise

log = logging.getLogger("ddtv.sim")

STOP_GAIN_NM_S_RAD = 20_000.0
"""Speed-loop gain of a drive's own stop ramp (N m per rad/s)."""
REST_RAD_S = 0.02
"""Below this a drive's shaft counts as at rest."""


@dataclass
class Faults:
    """Faults to inject (for tests and demonstrations), by hardware sample index."""

    silence_sensors_at: int | None = None
    """From this sample on the torque and speed sensors send nothing."""
    freeze_at: int | None = None
    """From this sample on the whole simulated bench stops (no frames at all)."""


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


SIM_PRIORITY = 49
"""SCHED_FIFO priority of the simulated bench's thread in realtime pace (the loop has 50)."""

# what a received frame is to the simulated bench (the dispatch on its id, :func:`_receivers`)
_DEMAND, _COMMAND, _ESTOP = range(3)


def _receivers() -> dict[int, tuple[int, int, codec.Decoder]]:
    """``{CAN id: (kind, side, decoder of the signals read)}`` of the controller's frames the
    simulated bench obeys; the decoders return, in order, what ``_handle`` unpacks."""
    table: dict[int, tuple[int, int, codec.Decoder]] = {}
    for side, name in enumerate(SIDES):
        for kind, decoder in (
            (
                _DEMAND,
                codec.decoder(f"DriverDemand_{name}", "DemandMode", "DemandValue", "Counter"),
            ),
            (
                _COMMAND,
                codec.decoder(f"DynoTorqueCmd_{name}", "TorqueCmd", "DriveEnable", "Counter"),
            ),
        ):
            table[decoder.frame_id] = (kind, side, decoder)
    estop = codec.decoder("BenchEStop", "EStopActive")
    table[estop.frame_id] = (_ESTOP, 0, estop)
    return table


class SimBenchThread(threading.Thread):
    """The simulated bench hardware on its own CAN node."""

    def __init__(
        self, channel: str, hardware: SimHardware, pace: str, watchdog_s: float, faults: Faults
    ) -> None:
        super().__init__(name="sim-bench", daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.hardware = hardware
        self.pace = pace
        self.watchdog_samples = max(1, round(watchdog_s / hardware.h))
        self.faults = faults
        self.stop_event = threading.Event()
        self.j = 0  # hardware sample index
        self.mode = np.zeros(2, dtype=np.int64)
        self.value = np.zeros(2)
        self.command = [float(hardware.x[0, DYNO_TORQUE]), float(hardware.x[1, DYNO_TORQUE])]
        self.enable = [True, True]
        self.status = [DRIVE_RUNNING, DRIVE_RUNNING]
        self.estop = False
        self.last_valid_cmd = 0
        self.cmd_counter = 0
        self.error: BaseException | None = None
        self._pending_demand: dict[int, tuple[int, float, int]] = {}
        self._pending_cmd: dict[int, tuple[float, int, int]] = {}
        self._alive = codec.AliveCounter.for_signal("Heartbeat_Bench", "AliveCounter")
        self.lock = threading.Lock()
        self._rx = _receivers()
        # the frames sent, compiled once (values in the order given here)
        self._tx_sensors = tuple(
            (
                codec.encoder(f"TorqueSensor_{side}", "Torque", "Counter", "SensorStatus"),
                codec.encoder(f"SpeedSensor_{side}", "Speed", "Counter", "SensorStatus"),
            )
            for side in SIDES
        )
        self._tx_feedback = tuple(
            codec.encoder(
                f"DriveFeedback_{side}",
                "ActualTorque",
                "ActualSpeed",
                "DriveStatus",
                "FaultCode",
                "Counter",
            )
            for side in SIDES
        )
        self._tx_heartbeat = codec.encoder("Heartbeat_Bench", "AliveCounter", "BenchState")

    # --- thread ---------------------------------------------------------------------------

    def run(self) -> None:
        if self.pace != "fast":
            # The simulated hardware stands in for drives and sensors that answer by
            # themselves: with the controller's loop it gets SCHED_FIFO (one step below it)
            # on the loop's CPU, where it was allowed. As a normal thread, any busy process
            # on the PC (a browser drawing the live plots) delayed its frames past the
            # loop's deadline: overruns doubled with the console open (bench/console.py).
            try_realtime(priority=SIM_PRIORITY)
        try:
            self._send_feedback()  # present readings, before sample 0
            self._send_sensors(COUNTER_MOD - 1)
            if self.pace == "fast":
                self._run_lockstep()
            else:
                self._run_clocked()
        except BaseException as err:  # the hardware falls silent; the controller sees it
            log.exception("simulated bench failed")
            self.error = err
        finally:
            self.bus.shutdown()

    def _run_clocked(self) -> None:
        # its own clock, half a period out of phase with the controller's (which starts as
        # this thread does): the two do not wake at the same instant and wait on each other
        time.sleep(0.5 * self.hardware.h)
        pacer = Pacer(self.hardware.h)
        pacer.start()
        while not self.stop_event.is_set():
            pacer.wait()
            while (msg := self.bus.recv(0.0)) is not None:
                self._handle(msg, clocked=True)
            with self.lock:
                if self.j > 0:
                    self._actuate()
                self._sense()

    def _run_lockstep(self) -> None:
        while not self.stop_event.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                self._handle(msg, clocked=False)

    # --- frames in ------------------------------------------------------------------------

    def _handle(self, msg: can.Message, clocked: bool) -> None:
        receiver = self._rx.get(msg.arbitration_id)
        if receiver is None:
            return  # not a frame the drives and the vehicle drive obey
        kind, side, decoder = receiver
        try:
            values = decoder.decode(msg.data)
        except codec.FrameError:
            return  # an invalid frame is no command (the watchdog keeps counting)
        if kind == _DEMAND:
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
                    with self.lock:
                        self._sense()
        elif kind == _COMMAND:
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
                    with self.lock:
                        self._actuate()
        elif int(values[0]):  # _ESTOP: EStopActive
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
            if abs(omega) < REST_RAD_S:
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
        self.hardware.actuate(self.j - 1 if self.pace != "fast" else self.j, torque[0], torque[1])
        if self.pace == "fast":
            self.j += 1

    def _sense(self) -> None:
        if self.estop:
            self.mode[:] = DEMAND_ZERO  # the vehicle drive obeys the e-stop too
        self.hardware.sense(self.j, self.mode, self.value)
        if self.faults.freeze_at is not None and self.j >= self.faults.freeze_at:
            self.stop_event.set()
            return
        silent = self.faults.silence_sensors_at is not None and (
            self.j >= self.faults.silence_sensors_at
        )
        self._send_feedback()  # before the sensors: a complete set of sensor frames
        if not silent:  # then comes with current drive feedback
            self._send_sensors(self.j % COUNTER_MOD)
        if self.j % 5 == 0:
            state = RUN_STATE["estop"] if self.estop else RUN_STATE["running"]
            self._send(self._tx_heartbeat, self._alive.next(), state)
        if self.pace != "fast":
            self.j += 1

    # --- frames out -----------------------------------------------------------------------

    def _send(self, encoder: codec.Encoder, *values: float) -> None:
        """Sends ``encoder``'s frame of ``values`` (in the encoder's field order)."""
        self.bus.send(
            can.Message(
                arbitration_id=encoder.frame_id,
                is_extended_id=False,
                data=encoder.encode(*values),
                timestamp=time.time(),
            )
        )

    def _send_sensors(self, counter: int) -> None:
        seen = (
            self.hardware.seen
            if self.j > 0 or counter != COUNTER_MOD - 1
            else self.hardware.meas_ring[0]
        )
        for i, (torque_sensor, speed_sensor) in enumerate(self._tx_sensors):
            torque = float(seen[i])
            speed = float(seen[2 + i])
            self._send(
                torque_sensor,
                _clip(torque, 100_000.0),
                counter,
                1 if abs(torque) > 50_000.0 else 0,
            )
            self._send(speed_sensor, _clip(speed, 2147.0), counter, 0)

    def _send_feedback(self) -> None:
        x = self.hardware.x
        for i, feedback in enumerate(self._tx_feedback):
            self._send(
                feedback,
                _clip(quantise(float(x[i, DYNO_TORQUE]), 0.01), 83_000.0),  # ActualTorque
                _clip(float(x[i, OMEGA]), 838.0),  # ActualSpeed
                self.status[i],  # DriveStatus
                0,  # FaultCode
                self.cmd_counter,  # Counter
            )


class SimBackend(CanBackend):
    """``sim``: :class:`CanBackend` on a private virtual channel plus the simulated bench.

    Options: ``pace`` (``realtime`` or ``fast``), ``log_path``, ``watchdog_s`` (the drives'
    command timeout; default: the bench's safety.drive_watchdog_s), ``faults`` (:class:`Faults`).
    """

    name = "sim"

    def __init__(
        self,
        *,
        pace: str = "realtime",
        log_path: Path | None = None,
        watchdog_s: float | None = None,
        faults: Faults | None = None,
        **_: Any,
    ) -> None:
        # no trailing digits: log writers read those as a channel number (BLF: 16 bits)
        self.channel = f"ddtv-sim-{uuid.uuid4().hex[:8]}-bus"
        super().__init__(interface="virtual", channel=self.channel, pace=pace, log_path=log_path)
        self.config["receive_own_messages"] = False
        self.watchdog_s = watchdog_s
        self.faults = faults or Faults()
        self.thread: SimBenchThread | None = None

    def capabilities(self) -> dict[str, Any]:
        caps = super().capabilities()
        caps["simulated"] = True
        return caps

    def open(self, setup: RunSetup) -> Readings:
        hardware = build_hardware(
            setup.profile,
            setup.bench,
            setup.initial_speed_rad_s,
            setup.initial_drive_torque_nm,
            motor_lag=not setup.replay,
            resolution=self.resolution,
        )
        self.bus = self._make_bus()
        if self.log_path is not None:
            from controller.hw.can_backend import CanLog

            self.can_log = CanLog(self.log_path)
        self.thread = SimBenchThread(
            self.channel,
            hardware,
            self.pace,
            self.watchdog_s if self.watchdog_s is not None else setup.bench.safety.drive_watchdog_s,
            self.faults,
        )
        self.thread.start()
        first = self.read(-1, 1.0)
        if first is None:
            raise ConnectionError("the simulated bench sent nothing")
        return first

    @property
    def hardware(self) -> SimHardware:
        assert self.thread is not None
        return self.thread.hardware

    def close(self) -> None:
        if self.thread is not None:
            self.thread.stop_event.set()
            self.thread.join(timeout=5)
        super().close()
