"""The loop's safety actions as pure functions: what to command in a controlled stop, when
the shafts count as at rest, and what the limits say. No bus, no clock: testable alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.data.bench import BenchConfig
from controller.hw.interface import DRIVE_OFF, Readings
from controller.rt.limits import Violation, check_limits, worst_level

REST_RAD_S = 0.05
"""Shaft speed (rad/s) below which a side counts as at rest."""
REST_TORQUE_NM = 100.0
"""Drive torque (N m) below which a side at rest counts as unloaded."""
STOP_SOFTENING_S = 0.2
"""A controlled stop decelerates at most |omega| / this (rad/s^2): the last 0.2 s of the
ramp taper off exponentially instead of braking through zero."""


def stop_command(r: Readings, bench: BenchConfig) -> tuple[tuple[float, float], bool]:
    """Controlled stop: brake each shaft at the stop deceleration, torque-limited.

    Per side T_D* = T_d + J_t a - B omega (the bench's own equation of motion, docs/physics.md
    on the bench plant) with a = min(a_stop, |omega| / 0.2 s) sign(omega). Returns the two
    commands (N m) and whether both shafts are at rest and unloaded.
    """
    a = bench.safety.stop_deceleration_rad_s2
    jt = bench.inertia.total_kg_m2
    b = bench.damping_nm_s_rad
    limit = bench.dynamometer.torque_limit_nm
    cmds = []
    for side in (0, 1):
        w = r.speed_rad_s[side]
        decel = min(a, abs(w) / STOP_SOFTENING_S) * math.copysign(1.0, w)
        t = r.torque_nm[side] + jt * decel - b * w
        cmds.append(max(-limit, min(limit, t)))
    at_rest = all(abs(w) < REST_RAD_S for w in r.speed_rad_s) and all(
        abs(t) < REST_TORQUE_NM for t in r.torque_nm
    )
    return (cmds[0], cmds[1]), at_rest


def drives_at_rest(r: Readings) -> bool:
    """Both drives report off and their shafts are at rest (the safe state)."""
    speeds = r.drive_speed_rad_s if any(r.drive_speed_rad_s) else r.speed_rad_s
    return all(s == DRIVE_OFF for s in r.drive_status) and all(abs(w) < REST_RAD_S for w in speeds)


@dataclass(frozen=True)
class LimitCheck:
    """What the limits say about one tick: the violations, and the reaction to them."""

    violations: list[Violation]
    level: str | None
    detail: str


def limit_check(
    bench: BenchConfig,
    r: Readings,
    cmd: tuple[float, float],
    prev_cmd: tuple[float, float],
    omega_ref_rad_s: float,
    dt_s: float,
    running: bool,
) -> LimitCheck:
    """Every limited quantity of one tick against the bench's limits.

    The command slope is taken per nominal sample at least: a tick that comes early after a
    late one (jitter) must not turn an ordinary step into a huge slope.
    """
    h = bench.sample_time_s
    values = {
        "shaft_speed_rad_s": max(abs(w) for w in r.speed_rad_s),
        "dyno_torque_nm": max(abs(t) for t in cmd),
        "dyno_power_w": max(abs(t * w) for t, w in zip(cmd, r.speed_rad_s, strict=True)),
        "command_slope_nm_s": max(abs(a - b) for a, b in zip(cmd, prev_cmd, strict=True))
        / max(dt_s, h),
    }
    if running:
        values["tracking_error_rad_s"] = max(abs(w - omega_ref_rad_s) for w in r.speed_rad_s)
    violations = check_limits(bench.limits, values)
    level = worst_level(violations)
    detail = "; ".join(v.message() for v in violations if v.level == level) if level else ""
    return LimitCheck(violations, level, detail)
