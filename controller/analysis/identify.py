"""Identification of a bench side's own dynamics from open-loop experiments
(docs/physics.md §17.1-§17.2).

The record of an experiment: the dynamometer command T_D* sent each sample, the torque the
dynamometer reports T_D, and the speed-sensor reading omega, with the drive torque off. Two
fits, per side:

1. **Dynamometer: command delay d and time constant tau.** Eq. (23) with a ZOH command is
   exactly T_D[k+1] - T_D*[k-d] = a (T_D[k] - T_D*[k-d]), a = exp(-h / tau). Step by step
   where the record has steps of command (three or more): each step's delay is where the
   reported torque first moves, its a the least-squares a of its own response; d is the
   (low) median of the steps' delays and tau the median of their time constants, with the
   steps' spread as its standard error. On a bus whose clocks are not locked (real drives,
   the simulated bench at realtime) a step now and then reaches the drive a sample late;
   the medians see that step as late, where one fit over the whole record would see a
   slower dynamometer. Without steps: for every d in 0..``max_delay`` (100) the
   least-squares a over the whole record and its residual; the d of the smallest residual
   wins, tau = -h / ln a.
2. **Shaft: inertia J, total viscous damping B, Coulomb friction T_c.** Output error: eq.
   (21) J omega' = -T_D - B omega - T_c tanh(omega / omega_c) is simulated with the
   dynamometer of fit 1 and the plant's own exact discretisation
   (``controller.physics.plant``) from the recorded commands, and (J, B, T_c) are the
   least-squares fit of the simulated speed to the measured one (``scipy.optimize``). A
   measurement delay of the speed sensor (0..``max_delay`` samples) is fitted by the same
   search as d.

Standard errors come from the fits' Jacobians, s^2 (J^T J)^-1 with s^2 the residual variance.
Output-error residuals are correlated from sample to sample, so these are lower bounds;
:func:`identify_side` also reports the fit's residual RMS.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from controller.jit import jit
from controller.physics.plant import OMEGA, PlantSide, discretise, plant_advance

FloatArray = npt.NDArray[np.float64]

MAX_DELAY_SAMPLES = 100
"""The longest command or measurement delay the search considers (samples)."""
MIN_STEPS = 3
"""Fewer steps of command than this: the dynamometer fit runs over the whole record."""
STEP_MIN_SHARE = 0.05
"""A change of command counts as a step when it is this share of the largest |command|."""
MOVE_SHARE = 0.01
"""The reported torque has moved when it is this share of the step away from before it."""


@dataclass(frozen=True)
class Estimate:
    """A fitted value with its standard error (same unit)."""

    value: float
    standard_error: float

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "standard_error": self.standard_error}


@dataclass(frozen=True)
class DynamometerFit:
    command_delay_samples: int
    time_constant_s: Estimate
    residual_rms_nm: float


@dataclass(frozen=True)
class ShaftFit:
    inertia_kg_m2: Estimate
    viscous_damping_nm_s_rad: Estimate
    coulomb_friction_nm: Estimate
    measurement_delay_samples: int
    residual_rms_rad_s: float
    simulated_rad_s: list[FloatArray]
    """The fitted model's speed per segment (for the measured-against-fitted plots)."""


def _time_constant(a: float, se_a: float, sample_time_s: float) -> Estimate:
    """tau = -h / ln a, and its standard error from a's."""
    if a <= 1e-12:  # the torque follows its command within a sample
        return Estimate(0.0, sample_time_s * se_a)
    a = min(a, 1.0 - 1e-12)
    return Estimate(-sample_time_s / math.log(a), sample_time_s * se_a / (a * math.log(a) ** 2))


def step_responses(
    command_nm: FloatArray, reported_nm: FloatArray, max_delay: int = MAX_DELAY_SAMPLES
) -> list[tuple[int, float]]:
    """Per step of command: (its delay in samples, its a = exp(-h / tau)), from the
    reported torque until the next step (module docstring, fit 1)."""
    c, t = command_nm, reported_nm
    n = c.shape[0]
    big = float(np.max(np.abs(c))) if n else 0.0
    if big <= 0.0:
        return []
    changes = np.flatnonzero(np.abs(np.diff(c)) >= STEP_MIN_SHARE * big) + 1
    ends = [*changes[1:].tolist(), n]
    out = []
    for s, e in zip(changes.tolist(), ends, strict=True):
        new, jump = float(c[s]), float(c[s] - c[s - 1])
        moved = np.flatnonzero(np.abs(t[s:e] - t[s - 1]) > MOVE_SHARE * abs(jump))
        if moved.size == 0:
            continue
        first = s + int(moved[0])
        delay = first - s - 1
        if not 0 <= delay <= max_delay or first + 1 >= e:
            continue
        x = t[first - 1 : e - 1] - new
        y = t[first:e] - new
        sxx = float(np.dot(x, x))
        if sxx > 0.0:
            out.append((delay, float(np.dot(x, y)) / sxx))
    return out


def fit_dynamometer(
    command_nm: FloatArray,
    reported_nm: FloatArray,
    sample_time_s: float,
    max_delay: int = MAX_DELAY_SAMPLES,
) -> DynamometerFit:
    """Fit 1 of the module docstring on one side's record."""
    c = np.asarray(command_nm, dtype=np.float64)
    t = np.asarray(reported_nm, dtype=np.float64)
    n = c.shape[0]
    steps = step_responses(c, t, max_delay)
    if len(steps) >= MIN_STEPS:
        d = int(statistics.median_low([delay for delay, _ in steps]))
        taus = np.array([_time_constant(a, 0.0, sample_time_s).value for _, a in steps])
        # the median's standard error, sqrt(pi / 2) sigma / sqrt(n) for a normal spread
        se = math.sqrt(math.pi / 2.0) * float(np.std(taus, ddof=1)) / math.sqrt(taus.size)
        tau = Estimate(float(np.median(taus)), se)
        a = math.exp(-sample_time_s / tau.value) if tau.value > 0 else 0.0
        applied = c[: n - 1 - d]
        r = (t[d + 1 : n] - applied) - a * (t[d : n - 1] - applied)
        return DynamometerFit(d, tau, math.sqrt(float(np.dot(r, r)) / max(r.shape[0], 1)))
    best: tuple[float, int, float, float, int] | None = None  # rss, d, a, se_a, m
    for d in range(min(max_delay, n - 3) + 1):
        applied = c[: n - 1 - d]  # T_D*[k - d] for k = d .. n - 2
        x = t[d : n - 1] - applied
        y = t[d + 1 : n] - applied
        sxx = float(np.dot(x, x))
        if sxx <= 0.0:
            continue
        a = float(np.dot(x, y)) / sxx
        rss = float(np.dot(y - a * x, y - a * x))
        m = x.shape[0]
        se = math.sqrt(rss / max(m - 1, 1) / sxx)
        if best is None or rss < best[0]:
            best = (rss, d, a, se, m)
    if best is None:
        raise ValueError("command_nm: the record has no change of command to fit")
    rss, d, a, se_a, m = best
    return DynamometerFit(d, _time_constant(a, se_a, sample_time_s), math.sqrt(rss / m))


@jit
def _simulate_speed(
    phi: FloatArray,
    gamma: FloatArray,
    command_nm: FloatArray,
    delay: int,
    coulomb_nm: float,
    torque_limit_nm: float,
    substeps: int,
    instant_dyno: bool,
    omega0_rad_s: float,
    torque0_nm: float,
) -> FloatArray:
    """The shaft's speed per sample under the commands (applied ``delay`` samples late),
    drive torque off, from rest torque ``torque0_nm`` and speed ``omega0_rad_s``."""
    n = command_nm.shape[0]
    out = np.empty(n)
    x = np.zeros(4)
    x[OMEGA] = omega0_rad_s
    x[2] = torque0_nm
    for k in range(n):
        out[k] = x[OMEGA]
        applied = command_nm[k - delay] if k >= delay else torque0_nm
        plant_advance(
            x, phi, gamma, applied, 0.0, coulomb_nm, torque_limit_nm, substeps, instant_dyno, True
        )
    return out


def _model_speed(
    params: FloatArray,
    command_nm: FloatArray,
    dyno: DynamometerFit,
    sample_time_s: float,
    substeps: int,
    omega0_rad_s: float,
    torque0_nm: float,
) -> FloatArray:
    inertia, damping, coulomb = (float(v) for v in params)
    side = PlantSide(
        inertia_kg_m2=inertia,
        damping_nm_s_rad=damping,
        dyno_time_constant_s=dyno.time_constant_s.value,
        motor_time_constant_s=0.0,
        dyno_torque_limit_nm=1e12,
        coulomb_friction_nm=coulomb,
    )
    dp = discretise(side, sample_time_s, substeps)
    return np.asarray(
        _simulate_speed(
            dp.phi,
            dp.gamma,
            command_nm,
            dyno.command_delay_samples,
            coulomb,
            1e12,
            substeps,
            dp.instant_dyno,
            omega0_rad_s,
            torque0_nm,
        )
    )


@dataclass(frozen=True)
class Segment:
    """One experiment's record of one side: commands sent, speeds read (from its own start)."""

    command_nm: FloatArray
    speed_rad_s: FloatArray
    torque0_nm: float = 0.0


def fit_shaft(
    segments: list[Segment],
    dyno: DynamometerFit,
    sample_time_s: float,
    start: tuple[float, float, float],
    *,
    substeps: int = 8,
    max_delay: int = 5,
) -> ShaftFit:
    """Fit 2 of the module docstring over every segment at once (each simulated from its own
    first reading); ``start`` = initial (J, B, T_c), e.g. the nominal plant's."""
    scale = np.array([max(abs(v), 1.0) for v in start])
    commands = [np.ascontiguousarray(seg.command_nm, dtype=np.float64) for seg in segments]
    speeds = [np.asarray(seg.speed_rad_s, dtype=np.float64) for seg in segments]

    def simulate(values: FloatArray, m: int) -> list[FloatArray]:
        return [
            _model_speed(values, c, dyno, sample_time_s, substeps, float(w[m]), seg.torque0_nm)[
                : w.shape[0] - m
            ]
            for c, w, seg in zip(commands, speeds, segments, strict=True)
        ]

    best = None
    for m in range(max_delay + 1):

        def residual(u: FloatArray, m: int = m) -> FloatArray:
            sims = simulate(u * scale, m)
            return np.concatenate([sim - w[m:] for sim, w in zip(sims, speeds, strict=True)])

        fit = least_squares(
            residual,
            np.asarray(start) / scale,
            bounds=(np.array([1e-3, 0.0, 0.0]), np.array([np.inf, np.inf, np.inf])),
            x_scale="jac",
        )
        rss = float(np.dot(fit.fun, fit.fun))
        if best is None or rss < best[0]:
            best = (rss, m, fit)
    assert best is not None
    rss, m, fit = best
    n, p = fit.fun.shape[0], 3
    jac = fit.jac / scale  # d residual / d parameter in physical units
    try:
        cov = np.linalg.inv(jac.T @ jac) * rss / max(n - p, 1)
        errors = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        errors = np.full(3, np.nan)
    values = fit.x * scale
    simulated = [np.concatenate([np.full(m, np.nan), sim]) for sim in simulate(values, m)]
    return ShaftFit(
        inertia_kg_m2=Estimate(float(values[0]), float(errors[0])),
        viscous_damping_nm_s_rad=Estimate(float(values[1]), float(errors[1])),
        coulomb_friction_nm=Estimate(float(values[2]), float(errors[2])),
        measurement_delay_samples=m,
        residual_rms_rad_s=math.sqrt(rss / n),
        simulated_rad_s=simulated,
    )


@dataclass(frozen=True)
class SideIdentification:
    """Everything identified of one side."""

    dynamometer: DynamometerFit
    shaft: ShaftFit

    def as_dict(self) -> dict[str, dict[str, float]]:
        """The ``identified.left`` / ``.right`` of ``ddtv bench identify --json``: each model
        value with its standard error."""
        s, d = self.shaft, self.dynamometer
        return {
            "inertia_kg_m2": s.inertia_kg_m2.as_dict(),
            "viscous_damping_nm_s_rad": s.viscous_damping_nm_s_rad.as_dict(),
            "coulomb_friction_nm": s.coulomb_friction_nm.as_dict(),
            "command_delay_samples": {"value": d.command_delay_samples, "standard_error": 0.0},
            "dynamometer_time_constant_s": d.time_constant_s.as_dict(),
        }

    def model_values(self) -> dict[str, float | int]:
        """The bench JSON ``model.left`` / ``.right`` section."""
        s, d = self.shaft, self.dynamometer
        return {
            "inertia_kg_m2": s.inertia_kg_m2.value,
            "viscous_damping_nm_s_rad": s.viscous_damping_nm_s_rad.value,
            "coulomb_friction_nm": s.coulomb_friction_nm.value,
            "command_delay_samples": d.command_delay_samples,
            "dynamometer_time_constant_s": d.time_constant_s.value,
        }


def identify_side(
    segments: list[tuple[FloatArray, FloatArray, FloatArray]],
    sample_time_s: float,
    start: tuple[float, float, float],
) -> SideIdentification:
    """Both fits on one side's records: per experiment (commands, reported torque, speed)."""
    dyno = fit_dynamometer(
        np.concatenate([c for c, _, _ in segments]),
        np.concatenate([t for _, t, _ in segments]),
        sample_time_s,
    )
    shaft = fit_shaft(
        [Segment(c, w, float(t[0])) for c, t, w in segments], dyno, sample_time_s, start
    )
    return SideIdentification(dyno, shaft)
