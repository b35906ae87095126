"""The safety actions as pure functions: what to command in a controlled stop (tick by tick
to rest: :class:`RampToRest`), when the shafts count as at rest, and what the limits say. No
bus, no clock: testable alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.data.bench import BenchConfig
from controller.hw.interface import Readings, side_safe
from controller.rt.limits import Violation, check_limits, worst_level
from controller.vocabulary import REST_RAD_S

REST_TORQUE_NM = 100.0
"""Drive torque (N m) below which a side at rest counts as unloaded."""
STOP_SOFTENING_S = 0.2
"""A controlled stop decelerates at most |omega| / this (rad/s^2): the last 0.2 s of the
ramp taper off exponentially instead of braking through zero."""
STOP_SLOPE_FRACTION = 0.5
"""A controlled stop's command moves at most this fraction of the bench's lowest
``command_slope_nm_s`` threshold: the step from the emulation's last command to the stop
law's (a 9 kN m replay ending, say) must not itself cross the command-slope limit."""


def stop_step_nm(bench: BenchConfig) -> float:
    """How far (N m per sample) a controlled stop's command may move per sample: half the
    lowest command-slope threshold (warn, stop or e-stop), unlimited without one."""
    slope = bench.limits.command_slope_nm_s
    given = [v for v in (slope.warn, slope.stop, slope.estop) if v is not None]
    return STOP_SLOPE_FRACTION * min(given) * bench.sample_time_s if given else math.inf


def slew(
    cmd: tuple[float, float], prev: tuple[float, float], step_nm: float
) -> tuple[float, float]:
    """``cmd`` (N m per side) moved at most ``step_nm`` from ``prev``."""
    return (
        max(prev[0] - step_nm, min(prev[0] + step_nm, cmd[0])),
        max(prev[1] - step_nm, min(prev[1] + step_nm, cmd[1])),
    )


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


class RampToRest:
    """A controlled stop to rest on the readings alone, tick by tick (pace fast's stop after
    the cycle, on the simulated hardware): brake with :func:`stop_command` (from ``prev_cmd``,
    N m, at most :func:`stop_step_nm` a sample) until both shafts are at rest and unloaded,
    then torque off for ``settle_ticks`` ticks."""

    def __init__(
        self, bench: BenchConfig, settle_ticks: int, prev_cmd: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        self.bench = bench
        self.settle_ticks = settle_ticks
        self._settled = -1  # ticks with torque off at rest; -1: still braking
        self._prev = prev_cmd
        self._step = stop_step_nm(bench)

    def step(self, r: Readings) -> tuple[tuple[float, float], bool, bool]:
        """This tick's commands (N m), whether the torque is off, whether the stop is done."""
        cmd = (0.0, 0.0)
        if self._settled < 0:
            cmd, at_rest = stop_command(r, self.bench)
            cmd = self._prev = slew(cmd, self._prev, self._step)
            if at_rest:
                self._settled = 0
        if self._settled >= 0:
            cmd = (0.0, 0.0)
            self._settled += 1
        return cmd, self._settled >= 0, self._settled >= self.settle_ticks


def drives_at_rest(r: Readings) -> bool:
    """Both drives report off, their shafts at rest and their torque gone (the safe state,
    :func:`~controller.hw.interface.side_safe`)."""
    speeds = r.drive_speed_rad_s if any(r.drive_speed_rad_s) else r.speed_rad_s
    return all(side_safe(r.drive_status[i], speeds[i], r.drive_torque_nm[i]) for i in (0, 1))


@dataclass(frozen=True)
class LimitCheck:
    """What the limits say about one tick: the violations, and the reaction to them."""

    violations: tuple[Violation, ...]
    level: str | None
    detail: str


WITHIN_LIMITS = LimitCheck((), None, "")
"""A tick that crosses no threshold (one object for all of them)."""


class LimitChecker:
    """The bench's limits, read once, checked per tick (most ticks break none: they cost a
    handful of comparisons; :class:`LimitCheck` objects are made only when one is crossed).

    The command slope is taken per nominal sample at least: a tick that comes early after a
    late one (jitter) must not turn an ordinary step into a huge slope.
    """

    def __init__(self, bench: BenchConfig) -> None:
        self.bench = bench
        self.h = bench.sample_time_s
        limits = bench.limits
        lowest = {}
        for quantity in type(limits).model_fields:
            threshold = getattr(limits, quantity)
            levels = [getattr(threshold, level) for level in ("warn", "stop", "estop")]
            given = [v for v in levels if v is not None]
            lowest[quantity] = min(given) if given else math.inf
        self._speed = lowest["shaft_speed_rad_s"]
        self._torque = lowest["dyno_torque_nm"]
        self._power = lowest["dyno_power_w"]
        self._slope = lowest["command_slope_nm_s"]
        self._tracking = lowest["tracking_error_rad_s"]

    def check(
        self,
        r: Readings,
        cmd: tuple[float, float],
        prev_cmd: tuple[float, float],
        omega_ref_rad_s: tuple[float, float],
        dt_s: float,
        running: bool,
    ) -> LimitCheck:
        """What the limits say (:data:`WITHIN_LIMITS` when no threshold is crossed);
        ``omega_ref_rad_s`` is each side's reference speed (equal in a straight line)."""
        wl, wr = r.speed_rad_s
        cl, cr = cmd
        speed = max(abs(wl), abs(wr))
        torque = max(abs(cl), abs(cr))
        power = max(abs(cl * wl), abs(cr * wr))
        slope = max(abs(cl - prev_cmd[0]), abs(cr - prev_cmd[1])) / max(dt_s, self.h)
        ref_l, ref_r = omega_ref_rad_s
        tracking = max(abs(wl - ref_l), abs(wr - ref_r)) if running else 0.0
        if (
            speed <= self._speed
            and torque <= self._torque
            and power <= self._power
            and slope <= self._slope
            and tracking <= self._tracking
        ):
            return WITHIN_LIMITS
        values = {
            "shaft_speed_rad_s": speed,
            "dyno_torque_nm": torque,
            "dyno_power_w": power,
            "command_slope_nm_s": slope,
        }
        if running:
            values["tracking_error_rad_s"] = tracking
        violations = check_limits(self.bench.limits, values)
        level = worst_level(violations)
        if level is None:
            return WITHIN_LIMITS
        detail = "; ".join(v.message() for v in violations if v.level == level)
        return LimitCheck(tuple(violations), level, detail)
