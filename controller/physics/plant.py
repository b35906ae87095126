"""Bench plant of one side, eqs. (21)-(23), integrated exactly.

State x = [theta (rad), omega_t (rad/s), T_D (N m), T_d (N m)], inputs held over a sub-step
u = [T_D* (dynamometer command, after its transport delay), T_d* (drive-motor torque demand
at the wheel), T_f (Coulomb friction torque)]::

    d theta/dt   = omega_t
    J d omega_t/dt = T_d - T_D - T_f - (B + b_v) omega_t           eq. (21) with T_n
    tau_D dT_D/dt  = T_D* - T_D                                   eq. (23)
    tau_m dT_d/dt  = T_d* - T_d                                   drive-motor torque lag

The linear part is discretised exactly for a zero-order-hold input (matrix exponential of
the augmented system, computed once per configuration). The only nonlinearity, Coulomb
friction T_c tanh(omega / omega_c), is re-evaluated at every sub-step, so the result
converges to the continuous solution as the number of sub-steps grows (tests show it).
A zero time constant means the torque follows its input at once.

``theta`` feeds the encoder model; J is the *true* bench inertia, which may differ from the
J_t the controller uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from controller.jit import jit

N_STATE = 4
N_INPUT = 3
THETA, OMEGA, DYNO_TORQUE, DRIVE_TORQUE = 0, 1, 2, 3

FloatArray = npt.NDArray[np.float64]

COULOMB_SPEED_RAD_S = 0.01
"""Speed scale of the regularised Coulomb friction sign (rad/s)."""


@dataclass(frozen=True)
class PlantSide:
    """Physical parameters of one bench side (true values, not the controller's)."""

    inertia_kg_m2: float
    damping_nm_s_rad: float
    dyno_time_constant_s: float
    motor_time_constant_s: float
    dyno_torque_limit_nm: float
    coulomb_friction_nm: float = 0.0
    viscous_friction_nm_s_rad: float = 0.0


@dataclass(frozen=True)
class DiscretePlant:
    """Exact ZOH discretisation of :class:`PlantSide` over one sub-step."""

    phi: FloatArray  # (4, 4)
    gamma: FloatArray  # (4, 3)
    substeps: int
    instant_dyno: bool
    instant_motor: bool
    coulomb_friction_nm: float
    dyno_torque_limit_nm: float


def discretise(side: PlantSide, sample_time_s: float, substeps: int) -> DiscretePlant:
    """Matrix-exponential discretisation of ``side`` over ``sample_time_s / substeps``."""
    h = sample_time_s / substeps
    b_total = side.damping_nm_s_rad + side.viscous_friction_nm_s_rad
    J = side.inertia_kg_m2
    a = np.zeros((N_STATE, N_STATE))
    b = np.zeros((N_STATE, N_INPUT))
    a[THETA, OMEGA] = 1.0
    a[OMEGA, OMEGA] = -b_total / J
    a[OMEGA, DYNO_TORQUE] = -1.0 / J
    a[OMEGA, DRIVE_TORQUE] = 1.0 / J
    b[OMEGA, 2] = -1.0 / J
    instant_dyno = side.dyno_time_constant_s <= 0.0
    instant_motor = side.motor_time_constant_s <= 0.0
    if not instant_dyno:
        a[DYNO_TORQUE, DYNO_TORQUE] = -1.0 / side.dyno_time_constant_s
        b[DYNO_TORQUE, 0] = 1.0 / side.dyno_time_constant_s
    if not instant_motor:
        a[DRIVE_TORQUE, DRIVE_TORQUE] = -1.0 / side.motor_time_constant_s
        b[DRIVE_TORQUE, 1] = 1.0 / side.motor_time_constant_s
    aug = np.zeros((N_STATE + N_INPUT, N_STATE + N_INPUT))
    aug[:N_STATE, :N_STATE] = a
    aug[:N_STATE, N_STATE:] = b
    m = expm(aug * h)
    return DiscretePlant(
        phi=np.ascontiguousarray(m[:N_STATE, :N_STATE]),
        gamma=np.ascontiguousarray(m[:N_STATE, N_STATE:]),
        substeps=substeps,
        instant_dyno=instant_dyno,
        instant_motor=instant_motor,
        coulomb_friction_nm=side.coulomb_friction_nm,
        dyno_torque_limit_nm=side.dyno_torque_limit_nm,
    )


@jit
def plant_advance(
    x: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
    dyno_command_nm: float,
    drive_demand_nm: float,
    coulomb_friction_nm: float,
    dyno_torque_limit_nm: float,
    substeps: int,
    instant_dyno: bool,
    instant_motor: bool,
) -> None:
    """Advance the state ``x`` (modified in place) by one sample of ``substeps`` sub-steps.

    The dynamometer saturates its own torque at ``dyno_torque_limit_nm`` whatever it is asked.
    """
    u0 = min(max(dyno_command_nm, -dyno_torque_limit_nm), dyno_torque_limit_nm)
    if instant_dyno:
        x[DYNO_TORQUE] = u0
    if instant_motor:
        x[DRIVE_TORQUE] = drive_demand_nm
    y = np.empty(N_STATE)
    for _ in range(substeps):
        u2 = coulomb_friction_nm * np.tanh(x[OMEGA] / COULOMB_SPEED_RAD_S)
        for i in range(N_STATE):
            acc = gamma[i, 0] * u0 + gamma[i, 1] * drive_demand_nm + gamma[i, 2] * u2
            for j in range(N_STATE):
                acc += phi[i, j] * x[j]
            y[i] = acc
        for i in range(N_STATE):
            x[i] = y[i]
