"""The bench's signal definitions that more than the CAN codec needs: demand modes and the
resolution of values that cross CAN.

``bench.dbc`` (``controller.hw``) is where the CAN layouts are defined; the batch simulator
models the same resolution (``resolution`` arguments), so it needs these without the bus.
"""

from __future__ import annotations

import numpy as np

from controller.jit import jit

DEMAND_ZERO, DEMAND_SPEED, DEMAND_TORQUE = 0, 1, 2
"""Drive demand modes (the DBC's DriverDemand.DemandMode): zero, target speed (rad/s at the
drive wheel, the driver model follows it), drive torque (N m at the wheel, replayed)."""

R_TORQUE, R_SPEED, R_COMMAND, R_DEMAND = 0, 1, 2, 3
"""Indices into a resolution tuple: steps of (torque sensor N m, speed sensor rad/s,
dynamometer command N m, drive demand); 0 means the value is exact."""


@jit
def quantise(value: float, step: float) -> float:
    """``value`` as it comes out of a CAN signal with scale ``step`` (0: unchanged).

    Same arithmetic as cantools: raw = round(value / scale) (half to even), value = raw scale.
    """
    if step <= 0.0:
        return value
    return float(np.rint(value / step)) * step
