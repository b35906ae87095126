"""The ``can`` backend: the bench's CAN messages over any python-can interface.

Options: ``interface`` and ``channel`` (socketcan, pcan, kvaser, vector, virtual, ...),
``bitrate`` (default 1 Mbit/s), or ``config_file`` (a python-can configuration file), plus
``pace`` and ``log_path`` (the run's CAN log: ``.blf`` or ``.asc``, every frame sent and
received, written by a thread so the control loop never waits on the disk).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import can

from controller.data.signals import DEMAND_ZERO
from controller.hw import codec
from controller.hw.busload import BUS_LOAD_WARNING, bus_load
from controller.hw.can_port import CanLog, Frame, FramePort, frame_message
from controller.hw.counter import AliveCounter
from controller.hw.dbc import FrameError, can_resolution, frame_id
from controller.hw.interface import (
    COUNTER_MOD,
    SIDES,
    BenchBackend,
    Readings,
    RunSetup,
    side_safe,
)
from controller.vocabulary import Pace

log = logging.getLogger("ddtv.hw")

DEFAULT_BITRATE = 1_000_000
SAFE_STATE_PERIOD_S = 0.002

# what a received frame is to the controller (the dispatch on its id, :func:`_receivers`)
_TORQUE_SENSOR, _SPEED_SENSOR, _DRIVE_FEEDBACK, _BENCH_HEARTBEAT = range(4)


@cache
def _receivers() -> dict[int, tuple[int, int, codec.Decoder]]:
    """``{CAN id: (kind, side, decoder of the signals read)}`` of the frames the controller
    reads; the decoders return, in order, the values :meth:`CanBackend._handle` unpacks."""
    table: dict[int, tuple[int, int, codec.Decoder]] = {}
    for side, name in enumerate(SIDES):
        for kind, decoder in (
            (_TORQUE_SENSOR, codec.decoder(f"TorqueSensor_{name}", "Torque", "Counter")),
            (_SPEED_SENSOR, codec.decoder(f"SpeedSensor_{name}", "Speed", "Counter")),
            (
                _DRIVE_FEEDBACK,
                codec.decoder(
                    f"DriveFeedback_{name}", "ActualTorque", "ActualSpeed", "DriveStatus", "Counter"
                ),
            ),
        ):
            table[decoder.frame_id] = (kind, side, decoder)
    heartbeat = codec.decoder("Heartbeat_Bench", "BenchState")
    table[heartbeat.frame_id] = (_BENCH_HEARTBEAT, 0, heartbeat)
    return table


@dataclass(frozen=True)
class _Transmit:
    """The controller's frames, compiled once per process (values in the order given;
    strict range checks: a command that does not fit raises SignalError, never a clipped
    frame)."""

    demand: tuple[codec.Encoder, ...]
    command: tuple[codec.Encoder, ...]
    estop: codec.Encoder
    heartbeat: codec.Encoder
    vehicle: codec.Encoder


@cache
def _transmit() -> _Transmit:
    return _Transmit(
        demand=tuple(
            codec.encoder(f"DriverDemand_{side}", "DemandValue", "DemandMode", "Counter")
            for side in SIDES
        ),
        command=tuple(
            codec.encoder(f"DynoTorqueCmd_{side}", "TorqueCmd", "DriveEnable", "Counter")
            for side in SIDES
        ),
        estop=codec.encoder("BenchEStop", "EStopActive", "Counter"),
        heartbeat=codec.encoder("Heartbeat_Ctrl", "AliveCounter", "RunState"),
        vehicle=codec.encoder("VehicleState", "HullSpeed", "SlipL", "SlipR", "Distance", "Counter"),
    )


class CanBackend(BenchBackend):
    """Talks to the bench's drives, sensors and vehicle drive through the DBC's frames."""

    name = "can"

    def __init__(
        self,
        *,
        interface: str | None = None,
        channel: str | None = None,
        bitrate: int = DEFAULT_BITRATE,
        config_file: str | None = None,
        pace: Pace | str = Pace.REALTIME,
        log_path: Path | None = None,
    ) -> None:
        self.config: dict[str, Any] = dict(
            can.util.load_config(path=config_file) if config_file else {}
        )
        if interface:
            self.config["interface"] = interface
        if channel:
            self.config["channel"] = channel
        self.config.setdefault("bitrate", bitrate)
        self.bitrate = int(self.config["bitrate"])
        self.pace = Pace(pace)
        if self.pace not in self.paces:
            raise ValueError(f"pace {self.pace!r}: this bench runs at {', '.join(self.paces)}")
        self.log_path = log_path
        self.bus: can.BusABC | None = None
        self._port: FramePort | None = None
        self.can_log: CanLog | None = None
        self._torque = [0.0, 0.0]
        self._speed = [0.0, 0.0]
        self._sensor_counter = [[-1, -1], [-1, -1]]  # [torque L, R], [speed L, R]
        self._drive_torque = [0.0, 0.0]
        self._drive_speed = [0.0, 0.0]
        self._drive_status = [0, 0]
        self._received_ns = 0
        self._last_returned_ns = 0
        self._sent_ns: dict[int, int] = {}
        self._rtt_ns: int | None = None
        self._alive = AliveCounter.for_signal("Heartbeat_Ctrl", "AliveCounter")
        self._estop_counter = AliveCounter.for_signal("BenchEStop", "Counter")
        self._vehicle_counter = 0
        self.rx_errors = 0

    # --- BenchBackend ---------------------------------------------------------------------

    @property
    def resolution(self) -> tuple[float, float, float, float]:
        return can_resolution()

    def capabilities(self) -> dict[str, Any]:
        load = bus_load(self.bitrate)
        return {
            "backend": self.name,
            "interface": self.config.get("interface"),
            "channel": self.config.get("channel"),
            "bitrate_bps": self.bitrate,
            "bus_load": load,
            "bus_load_warning": load > BUS_LOAD_WARNING,
            "paces": [str(p) for p in self.paces],
            "sides": 2,
            "resolution": list(self.resolution),
        }

    def open(self, setup: RunSetup) -> Readings:
        load = bus_load(self.bitrate)
        if load > BUS_LOAD_WARNING:
            log.warning(
                "bus load %.0f %% at %d bit/s is above %.0f %%",
                100 * load,
                self.bitrate,
                100 * BUS_LOAD_WARNING,
            )
        self.bus = self._make_bus()
        if self.log_path is not None and self.frame_sink is None:
            self.can_log = CanLog(self.log_path)
        first = self.read(-1, 0.5)
        if first is None:
            raise ConnectionError("no sensor frames from the bench within 0.5 s")
        return first

    def _make_bus(self) -> can.BusABC:
        bus = can.Bus(**self.config)
        self._port = FramePort(bus)
        return bus

    def send_demand(self, k: int, mode: tuple[int, int], value: tuple[float, float]) -> None:
        counter = k % COUNTER_MOD
        left, right = _transmit().demand
        self._send((left, (value[0], mode[0], counter)), (right, (value[1], mode[1], counter)))

    def send_command(self, k: int, torque_nm: tuple[float, float], enable: bool) -> None:
        counter = k % COUNTER_MOD
        on = int(enable)
        left, right = _transmit().command
        self._send((left, (torque_nm[0], on, counter)), (right, (torque_nm[1], on, counter)))
        self._sent_ns[counter] = time.perf_counter_ns()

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
        tx = _transmit()
        counter = k % COUNTER_MOD
        on = int(enable)
        after = (k + 1) % COUNTER_MOD
        frames: list[tuple[codec.Encoder, tuple[float, ...]]] = []
        if estop:
            frames.append((tx.estop, (1, self._estop_counter.next())))
        frames.append((tx.command[0], (torque_nm[0], on, counter)))
        frames.append((tx.command[1], (torque_nm[1], on, counter)))
        frames.append((tx.demand[0], (next_value[0], next_mode[0], after)))
        frames.append((tx.demand[1], (next_value[1], next_mode[1], after)))
        if run_state is not None:
            frames.append((tx.heartbeat, (self._alive.next(), run_state)))
        if vehicle is not None:
            frames.append((tx.vehicle, self._vehicle_values(*vehicle)))
        self._send(*frames)
        self._sent_ns[counter] = time.perf_counter_ns()

    def send_estop(self) -> None:
        self._send((_transmit().estop, (1, self._estop_counter.next())))

    def send_vehicle_state(
        self, hull_speed_kmh: float, slip: tuple[float, float], distance_m: float
    ) -> None:
        """``VehicleState`` on its own (the loop sends it in its tick's batch)."""
        values = self._vehicle_values(hull_speed_kmh, *slip, distance_m)
        self._send((_transmit().vehicle, values))

    def _vehicle_values(
        self, hull_speed_kmh: float, slip_l: float, slip_r: float, distance_m: float
    ) -> tuple[float, ...]:
        """``VehicleState``'s values, clamped to the signals' ranges (a spinning track's slip
        can pass 1 for a moment; a hull that rolls back from its start, below 0 m), with the
        next counter."""
        speed = min(max(hull_speed_kmh, -327.68), 327.67)
        distance = min(max(distance_m, 0.0), 104857.5)
        self._vehicle_counter = (self._vehicle_counter + 1) % COUNTER_MOD
        return (
            speed,
            min(max(slip_l, 0.0), 1.023),
            min(max(slip_r, 0.0), 1.023),
            distance,
            self._vehicle_counter,
        )

    def heartbeat(self, run_state: int) -> None:
        self._send((_transmit().heartbeat, (self._alive.next(), run_state)))

    def bring_to_safe_state(self, timeout_s: float) -> bool:
        """On a bus of its own: e-stop, zero demand and torque off every 2 ms until both
        drives report off at rest with their torque gone (``DriveFeedback``,
        :func:`~controller.hw.interface.side_safe`), or ``timeout_s`` passes."""
        bus = self._make_bus()
        estop = AliveCounter.for_signal("BenchEStop", "Counter")
        status = [-1, -1]
        speed = [float("inf"), float("inf")]
        torque = [float("inf"), float("inf")]
        deadline = time.monotonic() + timeout_s
        k = 0
        try:
            while time.monotonic() < deadline:
                frames: list[tuple[str, dict[str, float | int]]] = [
                    ("BenchEStop", {"EStopActive": 1, "Counter": estop.next()})
                ]
                for side in SIDES:
                    frames.append(
                        (
                            f"DriverDemand_{side}",
                            {"DemandValue": 0.0, "DemandMode": DEMAND_ZERO, "Counter": k},
                        )
                    )
                    frames.append(
                        (
                            f"DynoTorqueCmd_{side}",
                            {"TorqueCmd": 0.0, "DriveEnable": 0, "Counter": k},
                        )
                    )
                for name, signals in frames:
                    bus.send(
                        can.Message(
                            arbitration_id=frame_id(name),
                            is_extended_id=False,
                            data=codec.encode(name, signals),
                        )
                    )
                k = (k + 1) % COUNTER_MOD
                until = time.monotonic() + SAFE_STATE_PERIOD_S
                while (left := until - time.monotonic()) > 0:
                    msg = bus.recv(left)
                    if msg is None:
                        break
                    try:
                        name, sig = codec.decode(msg.arbitration_id, bytes(msg.data))
                    except FrameError:
                        continue
                    if name.startswith("DriveFeedback_"):
                        i = SIDES.index(name[-1])
                        status[i] = int(sig["DriveStatus"])
                        speed[i] = float(sig["ActualSpeed"])
                        torque[i] = float(sig["ActualTorque"])
                if all(side_safe(status[i], speed[i], torque[i]) for i in (0, 1)):
                    log.warning("survivor stop path: drives off at rest, torque gone")
                    return True
            log.error("survivor stop path: drives not confirmed off within %.1f s", timeout_s)
            return False
        finally:
            bus.shutdown()

    def read(self, k: int, timeout_s: float) -> Readings | None:
        deadline = time.perf_counter_ns() + int(timeout_s * 1e9)
        want = None if (self.pace != Pace.LOCKSTEP or k < 0) else k % COUNTER_MOD
        while True:
            if want is not None and self._complete(want):
                break
            remaining = (deadline - time.perf_counter_ns()) / 1e9
            block = want is not None or self._received_ns <= self._last_returned_ns
            frames = self._recv(max(0.0, remaining) if block else 0.0)
            if frames:
                for _, fid, data in frames:
                    self._handle(fid, data)
                continue
            if want is None and self._complete(None):
                break
            if remaining <= 0:
                return None
        self._last_returned_ns = self._received_ns
        return self._readings()

    def latest(self) -> Readings | None:
        if self.bus is not None:
            while frames := self._recv(0.0):
                for _, fid, data in frames:
                    self._handle(fid, data)
        if min(self._sensor_counter[0] + self._sensor_counter[1]) < 0:
            return None
        return self._readings()

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
            self._port = None
        if self.can_log is not None:
            self.can_log.close()
            self.can_log = None

    # --- frames ---------------------------------------------------------------------------

    def _send(self, *frames: tuple[codec.Encoder, tuple[float, ...]]) -> None:
        """Encode and send ``frames`` (encoder, values in its field order), in one go where
        the bus can."""
        assert self._port is not None, "backend not open"
        now = time.time()
        payloads = [(encoder.frame_id, encoder.encode(*values)) for encoder, values in frames]
        self._port.send(payloads, now)
        if self.frame_sink is not None:
            self.frame_sink(now, payloads, False)
        elif self.can_log is not None:
            for fid, data in payloads:
                self.can_log.put(frame_message(now, fid, data, False))

    def _recv(self, timeout_s: float) -> list[Frame]:
        assert self._port is not None, "backend not open"
        frames = self._port.recv(timeout_s)
        if not frames:
            return frames
        if self.frame_sink is not None:
            self.frame_sink(frames[0][0], [(fid, data) for _, fid, data in frames], True)
        elif self.can_log is not None:
            for ts, fid, data in frames:
                self.can_log.put(frame_message(ts, fid, data, True))
        return frames

    def _complete(self, want: int | None) -> bool:
        if want is None:
            return (
                self._received_ns > self._last_returned_ns
                and min(self._sensor_counter[0] + self._sensor_counter[1]) >= 0
            )
        return all(c == want for pair in self._sensor_counter for c in pair)

    def _handle(self, fid: int, data: bytes) -> None:
        receiver = _receivers().get(fid)
        if receiver is None:  # not read here; still an error if no valid frame of the DBC
            try:
                codec.decode(fid, data)
            except FrameError:
                self.rx_errors += 1
            return
        kind, side, decoder = receiver
        try:
            values = decoder.decode(data)
        except FrameError:  # wrong DLC or bad checksum
            self.rx_errors += 1
            return
        now = time.perf_counter_ns()
        if kind == _TORQUE_SENSOR:
            torque, counter = values
            self._torque[side] = float(torque)
            self._sensor_counter[0][side] = int(counter)
            self._received_ns = now
        elif kind == _SPEED_SENSOR:
            speed, counter = values
            self._speed[side] = float(speed)
            self._sensor_counter[1][side] = int(counter)
            self._received_ns = now
        elif kind == _DRIVE_FEEDBACK:
            torque, speed, status, counter = values
            self._drive_torque[side] = float(torque)
            self._drive_speed[side] = float(speed)
            self._drive_status[side] = int(status)
            sent = self._sent_ns.get(int(counter))
            if sent is not None and side == 1:
                self._rtt_ns = now - sent
        # _BENCH_HEARTBEAT: checked (a bad one counts in rx_errors); the loop's own feedback
        # timeout watches the bench, so nothing more is kept of it

    def _readings(self) -> Readings:
        c = self._sensor_counter[0][0]
        return Readings(
            counter=c,
            torque_nm=(self._torque[0], self._torque[1]),
            speed_rad_s=(self._speed[0], self._speed[1]),
            drive_torque_nm=(self._drive_torque[0], self._drive_torque[1]),
            drive_speed_rad_s=(self._drive_speed[0], self._drive_speed[1]),
            drive_status=(self._drive_status[0], self._drive_status[1]),
            received_ns=self._received_ns,
            rtt_ns=self._rtt_ns,
        )
