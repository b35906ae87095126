"""Drive motors (eq. 18) and the driver model."""

from __future__ import annotations

import pytest

from controller.physics.drive import drive_torque_limit_nm, driver_step


def test_torque_then_power_limit_at_the_wheel() -> None:
    # 666.7 N m motor x 30 = 20 kN m at the wheel up to 400 kW / 20 kN m = 20 rad/s
    assert drive_torque_limit_nm(5.0, 2000 / 3, 400e3, 30.0) == pytest.approx(20_000.0)
    assert drive_torque_limit_nm(-5.0, 2000 / 3, 400e3, 30.0) == pytest.approx(20_000.0)
    assert drive_torque_limit_nm(40.0, 2000 / 3, 400e3, 30.0) == pytest.approx(10_000.0)


def test_driver_pi_and_anti_windup() -> None:
    demand, integral = driver_step(0.0, 10.0, 9.0, 4000.0, 3000.0, 20_000.0, 0.002)
    assert demand == pytest.approx(4000.0)
    assert integral == pytest.approx(3000.0 * 1.0 * 0.002)
    # far from target: the output saturates and the integral holds instead of winding up
    demand, integral = driver_step(100.0, 30.0, 0.0, 4000.0, 3000.0, 20_000.0, 0.002)
    assert demand == 20_000.0
    assert integral == 100.0
    # saturated but the error reverses: the integral may unwind
    _, integral = driver_step(30_000.0, 0.0, 1.0, 4000.0, 3000.0, 20_000.0, 0.002)
    assert integral == pytest.approx(30_000.0 - 3000.0 * 0.002)
