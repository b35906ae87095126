"""Bus load: the worst case of all cyclic messages at their ``GenMsgCycleTime``, with
worst-case bit stuffing (:func:`frame_bits`)."""

from __future__ import annotations

from cantools.database.can import Database

from controller.hw.dbc import load_database

__all__ = ["BUS_LOAD_WARNING", "bus_load", "frame_bits"]

#: Bus load (fraction of the bit rate) above which the bench warns.
BUS_LOAD_WARNING = 0.70


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case length in bits of a classic CAN data frame, interframe space included.

    Standard (11-bit id): 44 fixed bits (SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, CRC 15,
    CRC delimiter 1, ACK 2, EOF 7) + 8 DLC data bits + worst-case stuff bits
    floor((34 + 8 DLC - 1) / 4) over the 34 stuffable header/CRC bits and the data, + 3 bits
    interframe space. Extended (29-bit id): 64 fixed and 54 stuffable bits.
    8 bytes: 64 + 44 + floor(97 / 4) = 132, + 3 = 135 (extended: 160).
    """
    if not 0 <= dlc <= 8:
        raise ValueError(f"classic CAN DLC is 0..8, got {dlc}")
    fixed, stuffable = (64, 54) if extended else (44, 34)
    return 8 * dlc + fixed + (stuffable + 8 * dlc - 1) // 4 + 3


def bus_load(bitrate_bps: int, db: Database | None = None) -> float:
    """Worst-case bus load of all cyclic messages at their ``GenMsgCycleTime``.

    Sum of frame_bits / cycle time over messages with a cycle time (event-driven messages,
    cycle 0, are left out), divided by ``bitrate_bps``. A fraction of the bit rate: above
    :data:`BUS_LOAD_WARNING` warn, above 1 the schedule does not fit on the bus.
    """
    if bitrate_bps <= 0:
        raise ValueError(f"bit rate must be positive, got {bitrate_bps}")
    database = load_database() if db is None else db
    bits_per_s = 0.0
    for message in database.messages:
        cycle = message.cycle_time
        if not cycle:
            continue
        bits = frame_bits(int(message.length), bool(message.is_extended_frame))
        bits_per_s += bits * 1000.0 / float(cycle)
    return bits_per_s / bitrate_bps
