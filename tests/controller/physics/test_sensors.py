"""Torque-sensor noise and encoder quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.physics.sensors import encoder_count, encoder_speed_rad_s, torque_noise_nm


def test_noise_is_seeded_and_chunk_independent() -> None:
    whole = torque_noise_nm(7, 200_000, 50.0)
    pieces = np.vstack(
        [torque_noise_nm(7, 70_001, 50.0, 0), torque_noise_nm(7, 129_999, 50.0, 70_001)]
    )
    np.testing.assert_array_equal(whole, pieces)
    assert not np.array_equal(whole, torque_noise_nm(8, 200_000, 50.0))
    assert whole.std() == pytest.approx(50.0, rel=0.01)
    assert abs(np.corrcoef(whole[:, 0], whole[:, 1])[0, 1]) < 0.01  # sides independent
    assert not torque_noise_nm(7, 10, 0.0).any()


def test_encoder_speed_resolution() -> None:
    ppr, h = 1024, 0.002
    quantum = 2 * math.pi / (ppr * h)  # one count per sample, rad/s
    assert encoder_speed_rad_s(11.0, 10.0, ppr, h) == pytest.approx(quantum)
    # a true 10 rad/s shaft: counts per sample alternate so the mean speed is right
    theta = 10.0 * h * np.arange(5001)
    counts = np.array([encoder_count(float(a), ppr) for a in theta])
    speeds = np.array(
        [
            encoder_speed_rad_s(float(c), float(p), ppr, h)
            for c, p in zip(counts[1:], counts[:-1], strict=True)
        ]
    )
    assert set(np.round(speeds / quantum).astype(int)) <= {3, 4}
    assert speeds.mean() == pytest.approx(10.0, abs=quantum / 5000 * 2)
