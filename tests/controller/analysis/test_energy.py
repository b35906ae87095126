"""Drive and regenerated energy per side: the integral of T_d omega over the run's time."""

from __future__ import annotations

import numpy as np
import pytest

from controller.analysis.energy import EnergyAccumulator

H = 0.002


def test_a_row_before_skipped_deadlines_is_held_through_them() -> None:
    """Left drives at 5000 N m x 10 rad/s = 50 kW, right brakes at -20 kW. Rows at periods
    0, 1, 2, 5, 6, 9 (gaps of 2 and 2 periods, one between the chunks): 10 periods of
    bench time, so 10 h of each power, not the 6 h of the six rows."""
    t_s = np.array([0, 1, 2, 5, 6, 9]) * H
    torque = np.tile([5000.0, -2000.0], (6, 1))
    omega = np.full((6, 2), 10.0)
    acc = EnergyAccumulator(H)
    acc.add(torque[:3], omega[:3], t_s[:3])
    acc.add(torque[3:], omega[3:], t_s[3:])
    e = acc.result()
    assert e["drive_l_kwh"] == pytest.approx(50e3 * 10 * H / 3.6e6, rel=1e-12)
    assert e["regen_r_kwh"] == pytest.approx(20e3 * 10 * H / 3.6e6, rel=1e-12)
    assert e["regen_l_kwh"] == 0.0 and e["drive_r_kwh"] == 0.0


def test_regular_rows_give_the_rectangle_rule_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    torque, omega = rng.normal(0, 3000, (50, 2)), rng.normal(5, 2, (50, 2))
    timed, plain = EnergyAccumulator(H), EnergyAccumulator(H)
    timed.add(torque, omega, np.arange(50, dtype=np.float64) * H)
    plain.add(torque, omega)
    assert timed.result() == plain.result()
    p = torque * omega
    assert plain.result()["drive_l_kwh"] == pytest.approx(
        p[p[:, 0] > 0, 0].sum() * H / 3.6e6, rel=1e-12
    )
