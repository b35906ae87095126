"""Discrete PID terms with conditional-integration anti-windup.

Shared by the dynamometer controller (``controller.control.step``) and the driver model of
the simulated test object (``controller.physics.drive``).
"""

from __future__ import annotations

from controller.jit import jit


@jit
def filtered_derivative(
    prev_derivative: float, error: float, prev_error: float, kd: float, filter_s: float, dt_s: float
) -> float:
    """Kd * de/dt through a first-order filter (backward Euler): D = (Tf D' + Kd de)/(Tf + dt)."""
    return (filter_s * prev_derivative + kd * (error - prev_error)) / (filter_s + dt_s)


@jit
def clamp(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


@jit
def integrate_unless_winding_up(
    integral: float, ki: float, error: float, dt_s: float, unsaturated: float, saturated: float
) -> float:
    """Conditional integration: hold the integral while the output is saturated and the
    error would drive it further into saturation (``unsaturated`` and ``saturated`` are the
    output before and after the limit). Otherwise ``integral + ki * error * dt``."""
    step = ki * error * dt_s
    if unsaturated != saturated and (step > 0.0) == (unsaturated > saturated):
        return integral
    return integral + step
