"""Road load of a tracked vehicle, eq. (2), as a torque at the drive wheels.

    F_R = m g f cos(theta) sgn(v) + m g sin(theta) + 1/2 rho C_D A v |v|        (eq. 2)
    T_R = F_R R,  v = omega R

Corrections to the printed equation (docs/physics.md §2.2, §2.3):

* the aero term is in newtons only with ``v`` in m/s (the text says km/h; read literally the
  drag would be 3.6^2 = 12.96 times too large);
* rolling resistance and drag oppose motion, so they carry the sign of ``v``: ``sgn(v)`` is
  smoothly regularised as ``tanh(v / v_s)`` (``constants.SIGN_SPEED_M_S``) and drag is
  ``v |v|``. Braking to rest and reversing therefore work, and going downhill gives a negative
  road load (gravity drives the vehicle).

A profile may give its road load as coastdown coefficients instead (``road_load``:
F = A sgn(v) cos(theta) + B v + C v |v| + m g sin(theta)); :func:`road_terms` turns either
form into the terms these functions take (docs/physics.md §2.5).

The functions are compiled with numba and accept floats or numpy arrays alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from controller.data.profile import VehicleProfile
from controller.jit import jit
from controller.physics.constants import GRAVITY_M_S2

FloatOrArray = TypeVar("FloatOrArray", float, npt.NDArray[np.float64])


@jit
def road_load_force_n(
    speed_m_s: FloatOrArray,
    slope_rad: FloatOrArray,
    mass_kg: float,
    rolling_resistance: float,
    drag_area_m2: float,
    air_density_kg_m3: float,
    gravity_m_s2: float,
    sign_speed_m_s: float,
    linear_n_s_m: float = 0.0,
) -> FloatOrArray:
    """Total road resistance force F_R (N), eq. (2), positive when it opposes forward motion.

    ``drag_area_m2`` is C_D * A. ``slope_rad`` is positive uphill. ``linear_n_s_m`` is a
    coastdown's B term (B v; 0 for the physical parameters, docs/physics.md §2.5).
    """
    sgn = np.tanh(speed_m_s / sign_speed_m_s)
    rolling = mass_kg * gravity_m_s2 * rolling_resistance * np.cos(slope_rad) * sgn
    grade = mass_kg * gravity_m_s2 * np.sin(slope_rad)
    aero = 0.5 * air_density_kg_m3 * drag_area_m2 * speed_m_s * np.abs(speed_m_s)
    if linear_n_s_m != 0.0:
        return rolling + grade + aero + linear_n_s_m * speed_m_s  # type: ignore[no-any-return]
    return rolling + grade + aero  # type: ignore[no-any-return]


@jit
def road_load_torque_nm(
    speed_rad_s: FloatOrArray,
    slope_rad: FloatOrArray,
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
    drag_area_m2: float,
    air_density_kg_m3: float,
    gravity_m_s2: float,
    sign_speed_m_s: float,
    linear_n_s_m: float = 0.0,
) -> FloatOrArray:
    """Road-load torque T_R (N m) at both drive wheels together, eqs. (2)-(3): T_R = F_R R.

    ``speed_rad_s`` is the drive-wheel speed; the vehicle speed is ``speed_rad_s * radius_m``.
    """
    force = road_load_force_n(
        speed_rad_s * radius_m,
        slope_rad,
        mass_kg,
        rolling_resistance,
        drag_area_m2,
        air_density_kg_m3,
        gravity_m_s2,
        sign_speed_m_s,
        linear_n_s_m,
    )
    return force * radius_m


@dataclass(frozen=True)
class RoadTerms:
    """What eq. (2) is computed with for a profile (docs/physics.md §2.5)."""

    rolling_resistance: float
    """f (from a coastdown: A / (m g))."""
    drag_area_m2: float
    """C_D A (from a coastdown: C, with ``air_density_kg_m3`` 2, so 1/2 rho C_D A = C)."""
    air_density_kg_m3: float
    linear_n_s_m: float
    """B (0 for the physical parameters)."""


def road_terms(profile: VehicleProfile, gravity_m_s2: float = GRAVITY_M_S2) -> RoadTerms:
    """The profile's road-load terms: its ``road_load`` coefficients when it has them,
    otherwise its physical parameters."""
    rl = profile.road_load
    if rl is None:
        # the profile's validator requires these without road_load
        f, cda, rho = profile.rolling_resistance, profile.drag_area_m2, profile.air_density_kg_m3
        assert f is not None and cda is not None and rho is not None
        return RoadTerms(f, cda, rho, 0.0)
    return RoadTerms(rl.a_n / (profile.mass_kg * gravity_m_s2), rl.c_n_s2_m2, 2.0, rl.b_n_s_m)
