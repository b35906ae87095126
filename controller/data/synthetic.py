"""Build target-speed cycles from segments (for tests, benchmarks and quick experiments).

A segment holds for ``duration_s`` and moves the target speed linearly from the value the
previous segment ended at to ``v_kmh`` over ``ramp_s`` (0 = a step; a ramp longer than its
segment stops part way and the next segment continues from there); the slope steps to
``slope_deg`` at the segment's start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.data.cycle import Cycle, validate_cycle


@dataclass(frozen=True)
class Segment:
    duration_s: float
    v_kmh: float
    slope_deg: float = 0.0
    ramp_s: float = 0.0


def build_cycle(
    name: str, segments: list[Segment], v0_kmh: float = 0.0, sample_rate_hz: float = 500.0
) -> Cycle:
    """A validated target-speed :class:`Cycle` made of ``segments``, starting at ``v0_kmh``."""
    h = 1.0 / sample_rate_hz
    speeds, slopes = [], []
    v_prev = v0_kmh
    for seg in segments:
        n = round(seg.duration_s * sample_rate_hz)
        tau = np.arange(n) * h
        if seg.ramp_s > 0:
            v = v_prev + (seg.v_kmh - v_prev) * np.clip(tau / seg.ramp_s, 0.0, 1.0)
        else:
            v = np.full(n, seg.v_kmh)
        speeds.append(v)
        slopes.append(np.full(n, seg.slope_deg))
        if n:
            v_prev = float(v[-1])
    v_all = np.concatenate(speeds).astype(np.float64)
    t = np.arange(v_all.shape[0], dtype=np.float64) * h
    return validate_cycle(
        name,
        {"t_s": t, "slope_deg": np.concatenate(slopes).astype(np.float64), "v_target_kmh": v_all},
        sample_rate_hz,
    )


def demanding_cycle(repeat: int = 1) -> Cycle:
    """Speed steps, stops to rest and downhill sections: the fidelity target beyond the
    shared cycles. ``repeat`` concatenates it (about 150 s each) for long runs."""
    base = [
        Segment(3, 0),
        Segment(12, 20),
        Segment(10, 35),
        Segment(8, 10),
        Segment(6, 0),
        Segment(4, 0),  # stop to rest and stand
        Segment(10, 25, 0, 4),
        Segment(15, 25, -8),
        Segment(10, 15, -12),  # downhill
        Segment(8, 0, -5),
        Segment(4, 0, 0),  # stop on a downhill, then flat
        Segment(10, 30, 6, 3),
        Segment(12, 30, 12),
        Segment(10, 5, 3),
        Segment(12, 40, 0),
        Segment(10, 0, 0, 6),
        Segment(6, 0),
    ]
    return build_cycle("demanding", base * repeat)
