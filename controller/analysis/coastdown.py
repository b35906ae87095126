"""Road-load coefficients from a coastdown: F = A + B v + C v^2 (docs/physics.md §2.5).

A vehicle rolling out on level ground with no drive torque obeys

    m_e dv/dt = -(A + B v + C v^2),   v > 0

with m_e its effective mass (the vehicle plus its rotating parts, J_total / R^2 for a
tracked vehicle: docs/physics.md §3). The fit is SAE J2263's three-term fit done on the
speed itself: a linear least-squares fit of the deceleration (central differences) gives a
start, then A, B, C and the initial speed are adjusted so that the integrated speed matches
the recorded one (``scipy.optimize.least_squares``). Differentiating noisy speed is what the
second step avoids; the standard errors come from its Jacobian,
cov = s^2 (J^T J)^-1 with s^2 the residual variance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from controller.data.coastdown import KMH_PER_M_S

FloatArray = npt.NDArray[np.float64]

_INTEGRATION_RTOL = 1e-9


@dataclass(frozen=True)
class CoastdownFit:
    """Road-load coefficients (A in N, B in N s/m, C in N s^2/m^2) with standard errors, and
    how well the integrated speed matches the recording."""

    a_n: float
    b_n_s_m: float
    c_n_s2_m2: float
    a_se_n: float
    b_se_n_s_m: float
    c_se_n_s2_m2: float
    effective_mass_kg: float
    n_samples: int
    residual_rms_kmh: float
    residual_max_abs_kmh: float

    def as_dict(self) -> dict[str, object]:
        """``ddtv coastdown-fit --json``: the coefficients under the profile's
        ``road_load`` names, their standard errors, the residuals."""
        return {
            "road_load": {"a_n": self.a_n, "b_n_s_m": self.b_n_s_m, "c_n_s2_m2": self.c_n_s2_m2},
            "standard_error": {
                "a_n": self.a_se_n,
                "b_n_s_m": self.b_se_n_s_m,
                "c_n_s2_m2": self.c_se_n_s2_m2,
            },
            "effective_mass_kg": self.effective_mass_kg,
            "n_samples": self.n_samples,
            "residuals": {
                "rms_kmh": self.residual_rms_kmh,
                "max_abs_kmh": self.residual_max_abs_kmh,
            },
        }


def coastdown_speed_m_s(
    t_s: FloatArray, v0_m_s: float, a_n: float, b_n_s_m: float, c_n_s2_m2: float, mass_kg: float
) -> FloatArray:
    """The speed at ``t_s`` (from ``t_s[0]``, where it is ``v0_m_s``) of a roll-out with road
    load A + B v + C v^2 and effective mass ``mass_kg``."""

    def decel(_: float, v: FloatArray) -> FloatArray:
        return -(a_n + b_n_s_m * v + c_n_s2_m2 * v * v) / mass_kg

    out = solve_ivp(
        decel,
        (float(t_s[0]), float(t_s[-1])),
        [v0_m_s],
        t_eval=t_s,
        rtol=_INTEGRATION_RTOL,
        atol=1e-9,
    )
    speed: FloatArray = out.y[0] if out.success else np.full(t_s.shape, np.nan)
    return speed


def fit_coastdown(t_s: FloatArray, speed_m_s: FloatArray, mass_kg: float) -> CoastdownFit:
    """A, B, C of the road load from a recorded coastdown (speed in m/s, effective mass kg)."""
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(speed_m_s, dtype=np.float64)
    # start: m dv/dt = -(A + B v + C v^2), linear in A, B, C
    accel = np.gradient(v, t)
    design = np.column_stack([np.ones_like(v), v, v * v])
    start, *_ = np.linalg.lstsq(design, -mass_kg * accel, rcond=None)
    scale = np.array([max(abs(start[0]), 1.0), max(abs(start[1]), 0.1), max(abs(start[2]), 0.01)])

    def residuals(x: FloatArray) -> FloatArray:
        a, b, c = x[:3] * scale
        model = coastdown_speed_m_s(t, float(x[3]), float(a), float(b), float(c), mass_kg)
        return np.nan_to_num(model - v, nan=1e3)

    x0 = np.concatenate([start / scale, [v[0]]])
    result = least_squares(residuals, x0, x_scale="jac")
    a, b, c = result.x[:3] * scale
    resid = result.fun
    dof = max(v.size - 4, 1)
    variance = float(resid @ resid) / dof
    jac = result.jac
    try:
        cov = np.linalg.inv(jac.T @ jac) * variance
        se = np.sqrt(np.clip(np.diag(cov)[:3], 0.0, None)) * scale
    except np.linalg.LinAlgError:
        se = np.full(3, np.inf)
    return CoastdownFit(
        a_n=float(a),
        b_n_s_m=float(b),
        c_n_s2_m2=float(c),
        a_se_n=float(se[0]),
        b_se_n_s_m=float(se[1]),
        c_se_n_s2_m2=float(se[2]),
        effective_mass_kg=mass_kg,
        n_samples=int(v.size),
        residual_rms_kmh=float(np.sqrt(np.mean(resid**2)) * KMH_PER_M_S),
        residual_max_abs_kmh=float(np.max(np.abs(resid)) * KMH_PER_M_S),
    )
