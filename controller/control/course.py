"""A course looked up at the hull's distance, and the driver's target on soft soil: what
the batch simulator's loop and the real-time loop's control law do the same way each sample
(docs/physics.md §18.10)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from controller.data.course_run import K_CURV, K_OMEGA, K_ROW, K_S, K_SLOPE, K_VKMH
from controller.jit import jit

FloatArray = npt.NDArray[np.float64]

MAX_DEMAND_SLIP = 0.9
"""The driver's sprocket target is the hull target / (1 - slip), the slip capped here (a
spinning track asks ten times the target at most)."""


@jit
def course_lookup(
    course: FloatArray, s_m: float, cursor: int, tread_m: float, out: FloatArray
) -> int:
    """A course's values at distance ``s_m`` (rows of ``K_*``) into ``out`` = [left and
    right sprocket target (rad/s), slope (rad), curvature (1/m), terrain row, target speed
    (km/h)]: numbers interpolated linearly in s (held before the first row and past the
    last), the terrain the segment's (the row at or before s). Returns the segment's index,
    searched from ``cursor`` (the hull moves little between samples)."""
    n = course.shape[0]
    i = min(max(cursor, 0), n - 2)
    while i > 0 and s_m < course[i, K_S]:
        i -= 1
    while i < n - 2 and s_m >= course[i + 1, K_S]:
        i += 1
    a, b = course[i], course[i + 1]
    w = min(max((s_m - a[K_S]) / (b[K_S] - a[K_S]), 0.0), 1.0)
    omega = a[K_OMEGA] + w * (b[K_OMEGA] - a[K_OMEGA])
    curv = a[K_CURV] + w * (b[K_CURV] - a[K_CURV])
    half = curv * tread_m / 2.0
    out[0] = omega * (1.0 - half)
    out[1] = omega * (1.0 + half)
    out[2] = a[K_SLOPE] + w * (b[K_SLOPE] - a[K_SLOPE])
    out[3] = curv
    out[4] = b[K_ROW] if s_m >= b[K_S] else a[K_ROW]
    out[5] = a[K_VKMH] + w * (b[K_VKMH] - a[K_VKMH])
    return i


@jit
def sprocket_target_rad_s(target_rad_s: float, slip: float, thrust_n: float) -> float:
    """The driver's sprocket target on soil for a side whose track should meet the ground at
    ``target_rad_s`` (as a sprocket speed), the slip capped at ``MAX_DEMAND_SLIP``: a side
    that drives (thrust >= 0) slips, w = omega R (1 - s), so its target is divided by
    (1 - slip); a side whose thrust brakes (a turn's inner track, every track downhill)
    skids, omega R = w (1 - s), so its target is multiplied by (1 - slip)
    (docs/physics.md §18.11)."""
    s = min(slip, MAX_DEMAND_SLIP)
    if thrust_n < 0.0:
        return target_rad_s * (1.0 - s)
    return target_rad_s / (1.0 - s)
