"""Stability of sampled IMD control (eq. 16) against the emulated inertia (docs/physics.md §8.8).

Linearised single side, B = 0, no road load: the bench inertia J_t, a dynamometer with
first-order lag tau integrated exactly over a zero-order-hold sample h, ``delay`` whole
samples on the command path, and the derivative-form IMD law

    T_D*[k] = (J_e - J_t) (omega[k] - omega[k-1]) / h .

The closed loop is a linear recurrence; it is stable when every eigenvalue other than the
free-speed mode z = 1 lies inside the unit circle. With tau = 0 and no delay the
characteristic polynomial is (z - 1)(z + r), r = J_e/J_t - 1, so IMD is stable only for
J_e < 2 J_t, which is the paper's statement; with tau = 1 ms and h = 2 ms the limits are about
4.37, 2.37, 2.17 and 2.10 for 0, 1, 2 and 3 samples of delay.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


def imd_closed_loop_matrix(
    inertia_ratio: float, time_constant_s: float, sample_time_s: float, delay_samples: int
) -> npt.NDArray[np.float64]:
    """State matrix of the sampled loop; state [omega[k], omega[k-1], T_D[k], u[k-1..k-d]]."""
    h, tau, d = sample_time_s, time_constant_s, delay_samples
    a = math.exp(-h / tau) if tau > 0 else 0.0
    lag_integral = tau * (1.0 - a)  # integral over the sample of the lag's free response
    n = 3 + d
    eye = np.eye(n)
    gain = np.zeros(n)
    gain[0], gain[1] = (inertia_ratio - 1.0) / h, -(inertia_ratio - 1.0) / h  # J_t = 1
    applied = gain if d == 0 else eye[3 + d - 1]
    m = np.zeros((n, n))
    if tau > 0:
        m[0] = eye[0] - (lag_integral * eye[2] + (h - lag_integral) * applied)
        m[2] = a * eye[2] + (1.0 - a) * applied
    else:
        m[0] = eye[0] - h * applied
        m[2] = applied
    m[1] = eye[0]
    if d > 0:
        m[3] = gain
        for i in range(1, d):
            m[3 + i] = eye[3 + i - 1]
    return m


def imd_spectral_radius(
    inertia_ratio: float, time_constant_s: float, sample_time_s: float, delay_samples: int
) -> float:
    """Largest |eigenvalue| of the sampled IMD loop, the free-speed mode z = 1 excluded."""
    ev = np.linalg.eigvals(
        imd_closed_loop_matrix(inertia_ratio, time_constant_s, sample_time_s, delay_samples)
    )
    ev = ev[np.abs(ev - 1.0) > 1e-9]
    return float(np.max(np.abs(ev))) if ev.size else 0.0


def imd_stability_limit(
    time_constant_s: float = 0.001,
    sample_time_s: float = 0.002,
    delay_samples: int = 0,
    upper: float = 50.0,
) -> float:
    """Largest stable J_e,side / J_t for IMD (bisection to 1e-9 on the first crossing)."""
    grid = np.linspace(1.0, upper, 4001)
    radius = [imd_spectral_radius(r, time_constant_s, sample_time_s, delay_samples) for r in grid]
    unstable = np.nonzero(np.array(radius) >= 1.0)[0]
    if unstable.size == 0:
        return math.inf
    lo, hi = float(grid[unstable[0] - 1]), float(grid[unstable[0]])
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        if imd_spectral_radius(mid, time_constant_s, sample_time_s, delay_samples) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo
