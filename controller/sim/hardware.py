"""The simulated bench hardware: test object, sensors, delays and plant of both sides.

Everything the real bench does between the controller's CAN frames: the vehicle's drive
(driver model or torque demand, motors), the torque and speed sensors (noise, encoder, the
resolution of their CAN signals), the transport delays, and the two dynamometer shafts. The
batch simulator and the worker's ``sim`` backend run these same compiled functions, so a run
over the virtual CAN bus reproduces the batch run sample for sample.

Per sample k: :func:`hw_sense` applies the drive demand of sample k and returns the sensor
readings (after the measurement delay); :func:`hw_actuate` takes the dynamometer commands of
sample k (through the command delay) and advances the plant to k + 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.signals import (
    DEMAND_SPEED,
    DEMAND_TORQUE,
    R_COMMAND,
    R_SPEED,
    R_TORQUE,
    quantise,
)
from controller.jit import jit
from controller.physics.drive import drive_torque_limit_nm, driver_step
from controller.physics.plant import (
    COULOMB_SPEED_RAD_S,
    DRIVE_TORQUE,
    OMEGA,
    THETA,
    PlantSide,
    discretise,
    plant_advance,
)
from controller.physics.sensors import encoder_count, encoder_speed_rad_s, torque_noise_nm

FloatArray = npt.NDArray[np.float64]

# hardware scalars kept between samples
H_PREV_COUNT = 0  # +side: encoder counts at the previous sample
H_DRIVER_INT = 2  # +side: driver PI integral (N m)
N_HW = 4

NOISE_BLOCK = 10_000


@jit
def hw_sense(
    k: int,
    mode: npt.NDArray[np.int64],
    value: FloatArray,
    noise_l: float,
    noise_r: float,
    x: FloatArray,
    hw: FloatArray,
    driver: FloatArray,
    meas_ring: FloatArray,
    resolution: FloatArray,
    encoder_ppr: int,
    h: float,
    plant_flags: npt.NDArray[np.bool_],
    now: FloatArray,
    seen: FloatArray,
) -> None:
    """Sample k: the test object applies its demand, the sensors read the shafts.

    ``now`` gets the sensor readings of sample k, ``seen`` what reaches the controller after
    the measurement delay (both [T_l, T_r, omega_l, omega_r], N m and rad/s, quantised like
    their CAN signals). ``driver`` = [kp, ki, motor torque limit, motor power limit, ratio].
    """
    for side in range(2):
        m = mode[side]
        if m == DEMAND_TORQUE:
            demand = value[side]
        elif m == DEMAND_SPEED:
            limit = drive_torque_limit_nm(x[side, OMEGA], driver[2], driver[3], driver[4])
            demand, hw[H_DRIVER_INT + side] = driver_step(
                hw[H_DRIVER_INT + side],
                value[side],
                x[side, OMEGA],
                driver[0],
                driver[1],
                limit,
                h,
            )
        else:
            demand = 0.0
            hw[H_DRIVER_INT + side] = 0.0
        hw_demand = demand
        # the motor's torque demand is its input; without lag it is the shaft torque at once
        if plant_flags[side, 1]:
            x[side, DRIVE_TORQUE] = hw_demand
        hw[N_HW + side] = hw_demand
    now[0] = quantise(x[0, DRIVE_TORQUE] + noise_l, resolution[R_TORQUE])
    now[1] = quantise(x[1, DRIVE_TORQUE] + noise_r, resolution[R_TORQUE])
    for side in range(2):
        if encoder_ppr > 0:
            count = encoder_count(x[side, THETA], encoder_ppr)
            speed = encoder_speed_rad_s(count, hw[H_PREV_COUNT + side], encoder_ppr, h)
            hw[H_PREV_COUNT + side] = count
        else:
            speed = x[side, OMEGA]
        now[2 + side] = quantise(speed, resolution[R_SPEED])
    n = meas_ring.shape[0]
    w = k % n
    for i in range(4):
        meas_ring[w, i] = now[i]
    r = (k + 1) % n
    for i in range(4):
        seen[i] = meas_ring[r, i]


@jit
def hw_actuate(
    k: int,
    cmd_l: float,
    cmd_r: float,
    x: FloatArray,
    hw: FloatArray,
    cmd_ring: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
    plant_scalars: FloatArray,
    plant_flags: npt.NDArray[np.bool_],
    substeps: int,
) -> None:
    """Sample k: the dynamometer commands pass the command delay; both shafts advance."""
    n = cmd_ring.shape[0]
    w = k % n
    cmd_ring[w, 0] = cmd_l
    cmd_ring[w, 1] = cmd_r
    r = (k + 1) % n
    for side in range(2):
        plant_advance(
            x[side],
            phi[side],
            gamma[side],
            cmd_ring[r, side],
            hw[N_HW + side],
            plant_scalars[side, 0],
            plant_scalars[side, 1],
            substeps,
            plant_flags[side, 0],
            plant_flags[side, 1],
        )


@dataclass
class SimHardware:
    """State of the simulated bench hardware (both sides), owned by one run."""

    bench: BenchConfig
    h: float
    x: FloatArray  # (2, 4) plant state per side: theta, omega, T_D, T_d
    phi: FloatArray
    gamma: FloatArray
    plant_scalars: FloatArray  # (2, 2) Coulomb friction, dynamometer torque limit
    plant_flags: npt.NDArray[np.bool_]  # (2, 2) instant dynamometer, instant motor
    substeps: int
    meas_ring: FloatArray
    cmd_ring: FloatArray
    hw: FloatArray  # H_* scalars, then the drive demand per side
    driver: FloatArray
    resolution: FloatArray
    encoder_ppr: int
    now: FloatArray = field(default_factory=lambda: np.zeros(4))
    seen: FloatArray = field(default_factory=lambda: np.zeros(4))
    _noise: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    _noise_start: int = 0

    def noise(self, k: int) -> tuple[float, float]:
        """Torque-sensor noise of sample k (N m), drawn in seeded, position-fixed blocks."""
        if not self._noise_start <= k < self._noise_start + self._noise.shape[0]:
            start = k - k % NOISE_BLOCK
            self._noise = torque_noise_nm(
                self.bench.seed, NOISE_BLOCK, self.bench.nonideal.torque_noise_nm, start
            )
            self._noise_start = start
        row = self._noise[k - self._noise_start]
        return float(row[0]), float(row[1])

    def sense(self, k: int, mode: npt.NDArray[np.int64], value: FloatArray) -> FloatArray:
        """Readings that reach the controller at sample k: [T_l, T_r, omega_l, omega_r]."""
        nl, nr = self.noise(k)
        hw_sense(
            k,
            mode,
            value,
            nl,
            nr,
            self.x,
            self.hw,
            self.driver,
            self.meas_ring,
            self.resolution,
            self.encoder_ppr,
            self.h,
            self.plant_flags,
            self.now,
            self.seen,
        )
        return self.seen

    def actuate(self, k: int, cmd_l_nm: float, cmd_r_nm: float) -> None:
        hw_actuate(
            k,
            cmd_l_nm,
            cmd_r_nm,
            self.x,
            self.hw,
            self.cmd_ring,
            self.phi,
            self.gamma,
            self.plant_scalars,
            self.plant_flags,
            self.substeps,
        )


def build_hardware(
    profile: VehicleProfile,
    bench: BenchConfig,
    omega0_rad_s: float,
    drive_torque0_nm: tuple[float, float],
    *,
    motor_lag: bool = True,
    resolution: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
) -> SimHardware:
    """Hardware in steady state at ``omega0_rad_s`` with the given drive torques.

    ``motor_lag=False`` makes the drive torque follow its demand at once (torque replay).
    ``resolution`` = (torque sensor, speed sensor, dynamometer command, drive demand) steps.
    """
    ni, to = bench.nonideal, bench.test_object
    h = bench.sample_time_s
    side = PlantSide(
        inertia_kg_m2=bench.inertia.total_kg_m2 * ni.true_inertia_factor,
        damping_nm_s_rad=bench.damping_nm_s_rad,
        dyno_time_constant_s=bench.dynamometer.time_constant_s,
        motor_time_constant_s=to.motor_time_constant_s if motor_lag else 0.0,
        dyno_torque_limit_nm=bench.dynamometer.torque_limit_nm,
        coulomb_friction_nm=ni.coulomb_friction_nm,
        viscous_friction_nm_s_rad=ni.viscous_friction_nm_s_rad,
    )
    dp = discretise(side, h, bench.substeps)
    friction0 = (bench.damping_nm_s_rad + ni.viscous_friction_nm_s_rad) * omega0_rad_s + (
        ni.coulomb_friction_nm * math.tanh(omega0_rad_s / COULOMB_SPEED_RAD_S)
    )
    td0 = drive_torque0_nm
    tD0 = (td0[0] - friction0, td0[1] - friction0)
    d = bench.delays
    hw = np.zeros(N_HW + 2)
    hw[H_DRIVER_INT : H_DRIVER_INT + 2] = td0
    hw[N_HW : N_HW + 2] = td0
    res = np.array(resolution, dtype=np.float64)
    q_t = [float(quantise(v, res[R_TORQUE])) for v in td0]
    q_w = float(quantise(omega0_rad_s, res[R_SPEED]))
    q_c = [float(quantise(v, res[R_COMMAND])) for v in tD0]
    return SimHardware(
        bench=bench,
        h=h,
        x=np.array([[0.0, omega0_rad_s, tD0[s], td0[s]] for s in (0, 1)]),
        phi=np.ascontiguousarray(np.stack([dp.phi, dp.phi])),
        gamma=np.ascontiguousarray(np.stack([dp.gamma, dp.gamma])),
        plant_scalars=np.array([[dp.coulomb_friction_nm, dp.dyno_torque_limit_nm]] * 2),
        plant_flags=np.array([[dp.instant_dyno, dp.instant_motor]] * 2),
        substeps=dp.substeps,
        meas_ring=np.array([[q_t[0], q_t[1], q_w, q_w]] * (d.measurement_samples + 1)),
        cmd_ring=np.array([q_c] * (d.command_samples + 1)),
        hw=hw,
        driver=np.array(
            [
                to.driver_kp_nm_s_rad,
                to.driver_ki_nm_rad,
                to.motor_torque_limit_nm,
                to.motor_power_limit_w,
                profile.wheel_reducer_ratio,
            ]
        ),
        resolution=res,
        encoder_ppr=ni.encoder_pulses_per_rev,
    )
