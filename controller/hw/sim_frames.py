"""The simulated bench's CAN frames (``bench.dbc``): which of the controller's frames it
obeys, and the encoders of those it sends, each compiled once."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from controller.hw import codec
from controller.hw.interface import SIDES

DEMAND, COMMAND, ESTOP = range(3)
"""What a received frame is to the simulated bench (the dispatch on its id, :func:`receivers`)."""


@cache
def receivers() -> dict[int, tuple[int, int, codec.Decoder]]:
    """``{CAN id: (kind, side, decoder of the signals read)}`` of the controller's frames the
    simulated bench obeys; the decoders return, in order, what the node unpacks."""
    table: dict[int, tuple[int, int, codec.Decoder]] = {}
    for side, name in enumerate(SIDES):
        for kind, decoder in (
            (
                DEMAND,
                codec.decoder(f"DriverDemand_{name}", "DemandMode", "DemandValue", "Counter"),
            ),
            (
                COMMAND,
                codec.decoder(f"DynoTorqueCmd_{name}", "TorqueCmd", "DriveEnable", "Counter"),
            ),
        ):
            table[decoder.frame_id] = (kind, side, decoder)
    estop = codec.decoder("BenchEStop", "EStopActive")
    table[estop.frame_id] = (ESTOP, 0, estop)
    return table


@dataclass(frozen=True)
class Transmit:
    """The simulated bench's frames, compiled once (values in the order given)."""

    sensors: tuple[tuple[codec.Encoder, codec.Encoder], ...]
    feedback: tuple[codec.Encoder, ...]
    heartbeat: codec.Encoder


@cache
def transmit() -> Transmit:
    """The encoders of the frames the simulated bench sends."""
    return Transmit(
        sensors=tuple(
            (
                codec.encoder(f"TorqueSensor_{side}", "Torque", "Counter", "SensorStatus"),
                codec.encoder(f"SpeedSensor_{side}", "Speed", "Counter", "SensorStatus"),
            )
            for side in SIDES
        ),
        feedback=tuple(
            codec.encoder(
                f"DriveFeedback_{side}",
                "ActualTorque",
                "ActualSpeed",
                "DriveStatus",
                "FaultCode",
                "Counter",
            )
            for side in SIDES
        ),
        heartbeat=codec.encoder("Heartbeat_Bench", "AliveCounter", "BenchState"),
    )
