"""The spin-up before a run that starts at speed (docs/physics.md §17.5), as pure decisions:
no bus, no clock.

A bench at rest cannot start emulating a vehicle at 45 km/h. Before such a run the loop
brings the shafts to the cycle's start speed with the dynamometers alone, the test object's
drives asked for nothing (``DemandMode`` zero): each side follows a speed ramp at the bench's
``safety.stop_deceleration_rad_s2`` (the rate the bench is known to take), then holds the
start speed for :data:`HOLD_S`, under a PI speed loop with the controller's model of the
side as feedforward:

    T_D* = -(J a_ref + B omega_ref + T_c sign(omega_ref)) - K_p e - K_i int e

(e = omega_ref - omega; ``T_D`` positive braking, so a negative command drives the shaft;
J, B, T_c the controller's model: the ``model`` section or the nominal plant,
:meth:`~controller.data.bench.BenchConfig.controller_model`), limited to the dynamometer's
torque and power ratings. The gains place both closed-loop poles at ``-OMEGA_C_RAD_S`` for
the model's inertia: K_p = 2 J w_c, K_i = J w_c^2.

The spin-up lasts a known number of ticks (:attr:`SpinUp.ticks`: ramp plus hold), so its
rows carry negative times ``t_s`` before the cycle's 0. At its last tick the loop hands over
to the emulation if both shafts are within :func:`tolerance_rad_s` of the start speed, and
stops the run otherwise.
"""

from __future__ import annotations

import math

from controller.data.bench import BenchConfig

HOLD_S = 1.0
"""After the ramp, the start speed is held this long (s) before the hand-over."""
OMEGA_C_RAD_S = 8.0
"""The speed loop's closed-loop poles (rad/s): well below the command path's delay and the
dynamometer's lag (a few ms), fast enough to settle within the hold (e^-8 of an error left)."""
TOLERANCE_FRACTION = 0.005
"""The hand-over needs each shaft within 0.5 % of its start speed ..."""
TOLERANCE_MIN_RAD_S = 0.05
"""... or within 0.05 rad/s (the rest threshold), whichever is larger."""


def tolerance_rad_s(target_rad_s: float) -> float:
    """How close (rad/s) a shaft must be to ``target_rad_s`` for the hand-over."""
    return max(TOLERANCE_FRACTION * abs(target_rad_s), TOLERANCE_MIN_RAD_S)


def needed(speeds_rad_s: tuple[float, float], targets_rad_s: tuple[float, float]) -> bool:
    """Whether a run whose start speeds are ``targets_rad_s`` needs a spin-up from the
    bench's present ``speeds_rad_s`` (a shaft outside the hand-over tolerance)."""
    return any(
        abs(w - target) > tolerance_rad_s(target)
        for w, target in zip(speeds_rad_s, targets_rad_s, strict=True)
    )


class SpinUp:
    """The speed ramp and hold from ``start_rad_s`` to ``targets_rad_s``, and the PI loop
    that follows it, per side (index 0 left, 1 right), tick by tick."""

    def __init__(
        self,
        bench: BenchConfig,
        start_rad_s: tuple[float, float],
        targets_rad_s: tuple[float, float],
    ) -> None:
        self.h = bench.sample_time_s
        self.rate_rad_s2 = bench.safety.stop_deceleration_rad_s2
        self.limit_nm = bench.dynamometer.torque_limit_nm
        self.power_w = bench.dynamometer.power_limit_w
        self.start, self.targets = start_rad_s, targets_rad_s
        model = bench.controller_model()
        self._sides = [model.side(i) for i in (0, 1)]
        ramp_s = max(abs(t - s) for s, t in zip(start_rad_s, targets_rad_s, strict=True))
        self.ramp_s = ramp_s / self.rate_rad_s2
        self.ticks = math.ceil((self.ramp_s + HOLD_S) / self.h)
        """The spin-up's length (ticks); its tick ``i`` has ``t_s = (i - ticks) h``."""
        self._integral = [0.0, 0.0]

    def reference(self, i: int, side: int) -> tuple[float, float]:
        """Tick ``i``'s reference speed (rad/s) and acceleration (rad/s^2) of ``side``: both
        sides reach their start speed at the same time (the ramp's length is the longer
        side's)."""
        s, target = self.start[side], self.targets[side]
        t = i * self.h
        if t >= self.ramp_s or self.ramp_s == 0.0:
            return target, 0.0
        a = (target - s) / self.ramp_s
        return s + a * t, a

    def command(self, i: int, speeds_rad_s: tuple[float, float]) -> tuple[float, float]:
        """The dynamometer commands (N m, positive braking) of tick ``i`` for the shafts'
        measured ``speeds_rad_s``."""
        cmds = []
        for side in (0, 1):
            m = self._sides[side]
            j = m.inertia_kg_m2
            w_ref, a_ref = self.reference(i, side)
            err = w_ref - speeds_rad_s[side]
            friction = math.copysign(m.coulomb_friction_nm, w_ref) if w_ref else 0.0
            drive = j * a_ref + m.viscous_damping_nm_s_rad * w_ref + friction
            drive += 2.0 * j * OMEGA_C_RAD_S * err + j * OMEGA_C_RAD_S**2 * self._integral[side]
            cmd = -drive
            w = abs(speeds_rad_s[side])
            limit = min(self.limit_nm, self.power_w / w) if w > 0.0 else self.limit_nm
            if abs(cmd) < limit:  # no wind-up against the ratings
                self._integral[side] += err * self.h
            cmds.append(max(-limit, min(limit, cmd)))
        return cmds[0], cmds[1]

    def reached(self, speeds_rad_s: tuple[float, float]) -> bool:
        """Whether both shafts are at their start speed (within the hand-over tolerance)."""
        return not needed(speeds_rad_s, self.targets)
