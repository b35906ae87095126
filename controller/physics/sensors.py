"""Bench sensors: torque-sensor noise and speed-sensor (encoder) quantisation."""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt

from controller.jit import jit

NOISE_BLOCK_SAMPLES = 65_536
"""The noise is drawn in blocks of this many samples, each from its own seed ``[seed, b]``."""


@functools.lru_cache(maxsize=4)
def _noise_block(seed: int, b: int) -> npt.NDArray[np.float64]:
    """Block ``b`` of the unit-variance noise of ``seed``, (NOISE_BLOCK_SAMPLES, 2), read-only
    (kept: a run streamed in chunks of a few thousand samples draws each block once, not once
    a chunk)."""
    block = np.random.default_rng([seed, b]).standard_normal((NOISE_BLOCK_SAMPLES, 2))
    block.flags.writeable = False
    return block


def torque_noise_nm(
    seed: int, n_samples: int, sigma_nm: float, offset: int = 0
) -> npt.NDArray[np.float64]:
    """White Gaussian torque-sensor noise (N m), shape (n_samples, 2) for left and right.

    Seeded and chunk-independent: the samples from ``offset`` on are the same whether they are
    drawn in one call or in many (a 1 h run streams in chunks and stays reproducible).
    """
    out = np.zeros((n_samples, 2))
    if sigma_nm <= 0.0 or n_samples == 0:
        return out
    block = NOISE_BLOCK_SAMPLES
    first, last = offset // block, (offset + n_samples - 1) // block
    done = 0
    for b in range(first, last + 1):
        lo = max(offset - b * block, 0)
        hi = min(offset + n_samples - b * block, block)
        np.multiply(_noise_block(seed, b)[lo:hi], sigma_nm, out=out[done : done + hi - lo])
        done += hi - lo
    return out


@jit
def encoder_count(angle_rad: float, pulses_per_rev: int) -> float:
    """Whole encoder counts at shaft angle ``angle_rad`` (the counter's reading)."""
    return math.floor(angle_rad * pulses_per_rev / (2.0 * math.pi))


@jit
def encoder_speed_rad_s(
    count: float, prev_count: float, pulses_per_rev: int, sample_time_s: float
) -> float:
    """Speed from the count difference over one sample (rad/s): resolution 2 pi/(ppr h)."""
    return (count - prev_count) * 2.0 * math.pi / (pulses_per_rev * sample_time_s)
