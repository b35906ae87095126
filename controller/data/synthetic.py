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
from controller.vocabulary import SAMPLE_RATE_HZ


@dataclass(frozen=True)
class Segment:
    duration_s: float
    v_kmh: float
    slope_deg: float = 0.0
    ramp_s: float = 0.0


def build_cycle(
    name: str, segments: list[Segment], v0_kmh: float = 0.0, sample_rate_hz: float = SAMPLE_RATE_HZ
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


TURN_SPEED_KMH = 15.0
"""The ``turns`` cycle's speed: moderate, low lateral acceleration (0.06-0.12 g)."""
LANE_CHANGE_CURVATURE_1_M = 0.035
LANE_CHANGE_S = 6.0
"""A full sine of curvature over 6 s at 15 km/h moves the vehicle 3.5 m sideways."""


def turning_cycle(sample_rate_hz: float = SAMPLE_RATE_HZ) -> Cycle:
    """The built-in ``turns`` cycle (``builtin/cycles/turns.csv`` is this, written out): at
    15 km/h on level ground, 5 s straight, then steady turns left and right at 30 m and at
    15 m radius (each: curvature ramped in over 3 s, held 10 s, ramped out over 3 s, 4 s
    straight), then a lane change (one sine period of curvature, 6 s) and 5 s straight."""
    h = 1.0 / sample_rate_hz
    pieces: list[np.ndarray] = [np.zeros(round(5.0 * sample_rate_hz))]
    for kappa in (1 / 30, -1 / 30, 1 / 15, -1 / 15):
        ramp = np.linspace(0.0, kappa, round(3.0 * sample_rate_hz), endpoint=False)
        pieces += [
            ramp,
            np.full(round(10.0 * sample_rate_hz), kappa),
            kappa - ramp,
            np.zeros(round(4.0 * sample_rate_hz)),
        ]
    tau = np.arange(round(LANE_CHANGE_S * sample_rate_hz)) * h
    pieces.append(LANE_CHANGE_CURVATURE_1_M * np.sin(2 * np.pi * tau / LANE_CHANGE_S))
    pieces.append(np.zeros(round(5.0 * sample_rate_hz) + 1))
    curvature = np.concatenate(pieces).astype(np.float64)
    n = curvature.shape[0]
    return validate_cycle(
        "turns",
        {
            "t_s": np.arange(n, dtype=np.float64) * h,
            "slope_deg": np.zeros(n),
            "v_target_kmh": np.full(n, TURN_SPEED_KMH),
            "curvature_1_m": curvature,
        },
        sample_rate_hz,
    )


PIVOT_SPEED_KMH = 3.0
"""Centre speed of the ``pivot`` cycle's turns (km/h): the outer track runs at twice it."""
PIVOT_CURVATURE_1_M = 0.784313725
"""The tightest curvature a cycle may ask of the built-in profiles, 2 / B = 2 / 2.55 m
(written to 9 digits, rounded down): the inner track stands still and the vehicle pivots
about it."""


def pivot_cycle(sample_rate_hz: float = SAMPLE_RATE_HZ) -> Cycle:
    """The built-in ``pivot`` cycle (``builtin/cycles/pivot.csv`` is this, written out), on
    level ground: 2 s at rest, then a pivot turn to the left from standstill and one to the
    right, each at the tightest curvature 2 / B (the inner track stands: docs/physics.md
    §16.7): the centre speed ramped from 0 to 3 km/h over 3 s, held 6 s, ramped back to rest
    over 3 s, 2 s at rest; the curvature is set at rest, before the vehicle moves."""
    h = 1.0 / sample_rate_hz
    rest = np.zeros(round(2.0 * sample_rate_hz))
    up = np.linspace(0.0, PIVOT_SPEED_KMH, round(3.0 * sample_rate_hz), endpoint=False)
    turn = np.concatenate(
        [up, np.full(round(6.0 * sample_rate_hz), PIVOT_SPEED_KMH), PIVOT_SPEED_KMH - up]
    )
    speed = [rest]
    curvature = [rest]
    for kappa in (PIVOT_CURVATURE_1_M, -PIVOT_CURVATURE_1_M):
        speed += [turn, rest]
        curvature += [np.full(turn.shape[0] + rest.shape[0], kappa)]
    speed.append(np.zeros(1))
    curvature.append(np.zeros(1))
    v = np.concatenate(speed).astype(np.float64)
    n = v.shape[0]
    return validate_cycle(
        "pivot",
        {
            "t_s": np.arange(n, dtype=np.float64) * h,
            "slope_deg": np.zeros(n),
            "v_target_kmh": v,
            "curvature_1_m": np.concatenate(curvature).astype(np.float64),
        },
        sample_rate_hz,
    )
