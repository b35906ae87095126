"""``python -m bench.can_codec``: cost of the bench's CAN frames. Prints figures; asserts nothing.

Per message of ``bench.dbc``, in one run: the cantools path (``message.encode(...,
scaling=True, strict=True)`` / ``message.decode(..., scaling=True)``, plus the CRC-8 in
byte 7 where the message has a ``Checksum``: what ``codec.encode`` / ``codec.decode`` did
before the compiled layouts, without their dict handling) against the compiled path
(``codec.encoder(name).encode(*values)`` / ``codec.decoder(name).decode(data)``, every
signal), with the ratio, and the dict forms ``codec.encode`` / ``codec.decode`` (now on the
compiled path too). Each figure is the best of 5 timings of 400 calls, in us per call.

Then the traffic of one 2 ms tick of a run with the simulated bench: the controller encodes
the two demands and the two torque commands and decodes six sensor / feedback frames, the
simulated bench decodes those four and encodes the six (heartbeats, every 10 ms, aside).
Takes about 2 s.
"""

from __future__ import annotations

import timeit
from collections.abc import Callable

from controller.hw import codec
from controller.hw.crc import CHECKSUM_BYTE, CHECKSUM_SIGNAL, crc8_j1850
from controller.hw.dbc import FrameError, MessageLayout, load_database, message_layout

REPEATS = 15
CALLS = 100

# The frames of one 2 ms tick, each encoded once and decoded once (by the other node).
TICK = [
    f"{kind}_{side}"
    for kind in ("DriverDemand", "DynoTorqueCmd", "TorqueSensor", "SpeedSensor", "DriveFeedback")
    for side in "LR"
]


def per_call_us(fn: Callable[[], object]) -> float:
    """Best of :data:`REPEATS` timings of :data:`CALLS` calls, in us per call."""
    return min(timeit.repeat(fn, number=CALLS, repeat=REPEATS)) / CALLS * 1e6


def sample_values(layout: MessageLayout) -> dict[str, float | int]:
    """Mid-range values (not zero: all the bits of a frame in play) for every field."""
    values: dict[str, float | int] = {}
    for signal in layout.signals:
        if signal.is_checksum:
            continue
        raw = (signal.to_raw(signal.minimum) + 2 * signal.to_raw(signal.maximum)) // 3
        values[signal.name] = signal.to_physical(raw)
    return values


def measure(name: str) -> dict[str, float]:
    layout = message_layout(name)
    message = load_database().get_message_by_name(name)
    values = sample_values(layout)
    positional = tuple(values.values())
    encoder, decoder = codec.encoder(name), codec.decoder(name)
    data = encoder.encode(*positional)
    ident = layout.frame_id

    if layout.has_checksum:
        with_zero = {**values, CHECKSUM_SIGNAL: 0}

        def cantools_encode() -> bytes:
            raw = message.encode(with_zero, scaling=True, padding=False, strict=True)
            covered = raw[:CHECKSUM_BYTE]
            return covered + bytes((crc8_j1850(covered),))

        def cantools_decode() -> object:
            if data[CHECKSUM_BYTE] != crc8_j1850(data[:CHECKSUM_BYTE]):
                raise FrameError("bad checksum")
            return message.decode(data, decode_choices=False, scaling=True)
    else:

        def cantools_encode() -> bytes:
            return bytes(message.encode(values, scaling=True, padding=False, strict=True))

        def cantools_decode() -> object:
            return message.decode(data, decode_choices=False, scaling=True)

    assert cantools_encode() == data  # the same bytes, or the figures mean nothing
    return {
        "enc_cantools": per_call_us(cantools_encode),
        "enc_compiled": per_call_us(lambda: encoder.encode(*positional)),
        "enc_dict": per_call_us(lambda: codec.encode(name, values)),
        "dec_cantools": per_call_us(cantools_decode),
        "dec_compiled": per_call_us(lambda: decoder.decode(data)),
        "dec_dict": per_call_us(lambda: codec.decode(ident, data)),
    }


def main() -> None:
    print(
        "CAN codec: us per frame, cantools vs the compiled layouts (same run; best of"
        f" {REPEATS} x {CALLS} calls)\n"
    )
    header = (
        f"{'message':<16} {'encode: cantools':>16} {'compiled':>9} {'ratio':>6} {'dict':>6}"
        f"   {'decode: cantools':>16} {'compiled':>9} {'ratio':>6} {'dict':>6}"
    )
    print(header)
    results: dict[str, dict[str, float]] = {}
    for message in load_database().messages:
        r = results[message.name] = measure(message.name)
        print(
            f"{message.name:<16} {r['enc_cantools']:>16.2f} {r['enc_compiled']:>9.2f}"
            f" {r['enc_cantools'] / r['enc_compiled']:>5.1f}x {r['enc_dict']:>6.2f}"
            f"   {r['dec_cantools']:>16.2f} {r['dec_compiled']:>9.2f}"
            f" {r['dec_cantools'] / r['dec_compiled']:>5.1f}x {r['dec_dict']:>6.2f}"
        )
    before = sum(results[n]["enc_cantools"] + results[n]["dec_cantools"] for n in TICK)
    after = sum(results[n]["enc_compiled"] + results[n]["dec_compiled"] for n in TICK)
    print(
        f"\none 2 ms tick with the simulated bench ({len(TICK)} frames, each encoded and"
        f" decoded once): cantools {before:.1f} us, compiled {after:.1f} us"
        f" ({before / after:.1f}x; {100 * before / 2000:.1f} % -> {100 * after / 2000:.1f} %"
        " of the 2 ms period)"
    )


if __name__ == "__main__":
    main()
