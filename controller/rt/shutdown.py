"""The loop's last resort: after an exception in the loop, the drives brought to rest with
nothing but the bus (e-stop frames, zero demand, torque off), bounded in time."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from controller.data.signals import DEMAND_ZERO
from controller.hw.interface import BenchBackend, Readings
from controller.rt.commands import ESTOP_TIMEOUT_S, SETTLE_TICKS
from controller.rt.pacing import LoopPace
from controller.rt.safety import drives_at_rest

__all__ = ["drive_to_rest"]

log = logging.getLogger("ddtv.rt")


def drive_to_rest(
    backend: BenchBackend,
    pace: LoopPace,
    k: int,
    record: Callable[[int, Readings | None], None],
) -> tuple[int, bool]:
    """From tick ``k``, every sample: ``BenchEStop``, zero drive demand, torque off, and the
    readings (the newest ones if none came) to ``record(tick, readings)``, until the drives
    have reported rest for ``SETTLE_TICKS`` samples or ``ESTOP_TIMEOUT_S`` has passed; the
    pace's wait and pause (lockstep keeps the simulated bench stepping). Returns the last
    tick and whether the drives settled; a bus that fails ends it at once (logged)."""
    deadline = time.monotonic() + ESTOP_TIMEOUT_S
    settle = -1
    while time.monotonic() < deadline:
        try:
            backend.send_estop()
            backend.send_demand(k, (DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0))
            r = backend.read(k, pace.shutdown_read_wait_s)
            backend.send_command(k, (0.0, 0.0), False)
            latest = r if r is not None else backend.latest()
            record(k, latest)
            if settle < 0 and latest is not None and drives_at_rest(latest):
                settle = 0
            if settle >= 0:
                settle += 1
                if settle >= SETTLE_TICKS:
                    return k, True
            k += 1
            pace.shutdown_pause()
        except Exception:
            log.exception("emergency shutdown: bus unusable")
            return k, False
    return k, False
