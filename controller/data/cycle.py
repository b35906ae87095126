"""Driving cycles: what the test object is asked to do, sampled at the bench rate.

Cycle CSV (public format), one row per sample at 500 Hz, one of two header sets:

* target speed: ``t_s, slope_deg, v_target_kmh`` -- the simulated driver follows it;
* drive-torque replay: ``t_s, slope_deg, T_d_l_Nm, T_d_r_Nm`` -- measured drive torques per
  side are replayed as the test object's output (model validation, Section 6.2).

Rules (each broken rule is an :class:`InputError` naming the file, the column and the rule):
exactly one of the header sets; at least 2 rows; every value a finite number; ``t_s``
strictly increasing with a constant step equal to 1 / sample rate (within 1 us);
|slope_deg| <= 45; |v_target_kmh| <= 150; |T_d| <= 1e6 N m.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.data.errors import InputError

FloatArray = npt.NDArray[np.float64]

TARGET_COLUMNS = ("t_s", "slope_deg", "v_target_kmh")
REPLAY_COLUMNS = ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm")
TIME_TOLERANCE_S = 1e-6
MAX_SLOPE_DEG = 45.0
MAX_SPEED_KMH = 150.0
MAX_TORQUE_NM = 1e6


@dataclass(frozen=True)
class Cycle:
    """A validated cycle. Exactly one of ``v_target_kmh`` and ``drive_torque_nm`` is set."""

    name: str
    t_s: FloatArray
    slope_deg: FloatArray
    v_target_kmh: FloatArray | None = None
    drive_torque_nm: FloatArray | None = None  # (n, 2): left, right
    sha256: str = ""

    @property
    def kind(self) -> str:
        return "target" if self.v_target_kmh is not None else "replay"

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def sample_time_s(self) -> float:
        return float(self.t_s[1] - self.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def validate_cycle(
    source: str,
    columns: dict[str, FloatArray],
    sample_rate_hz: float = 500.0,
    sha256: str = "",
) -> Cycle:
    """Check ``columns`` against the rules above and build a :class:`Cycle`."""
    names = tuple(columns)
    if names not in (TARGET_COLUMNS, REPLAY_COLUMNS):
        _raise_for_header(source, names)
    n = len(columns["t_s"])
    if n < 2:
        raise InputError(source, "t_s", "a cycle needs at least 2 samples")
    for name, values in columns.items():
        bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.argmax(bad)) + 2
            raise InputError(source, name, f"row {row}: value is not a finite number")
    t = columns["t_s"]
    dt = np.diff(t)
    if (dt <= 0).any():
        row = int(np.argmax(dt <= 0)) + 3
        raise InputError(source, "t_s", f"row {row}: time must increase strictly")
    expected = 1.0 / sample_rate_hz
    off = np.abs(dt - expected) > TIME_TOLERANCE_S
    if off.any():
        if np.abs(np.median(dt) - expected) > TIME_TOLERANCE_S:
            raise InputError(
                source,
                "t_s",
                f"sample rate is {1.0 / float(np.median(dt)):.6g} Hz, "
                f"must be {sample_rate_hz:g} Hz",
            )
        row = int(np.argmax(off)) + 3
        raise InputError(
            source,
            "t_s",
            f"row {row}: irregular time step {dt[row - 3]:.6g} s, must be {expected:g} s",
        )
    _check_range(source, "slope_deg", columns["slope_deg"], MAX_SLOPE_DEG)
    if names == TARGET_COLUMNS:
        _check_range(source, "v_target_kmh", columns["v_target_kmh"], MAX_SPEED_KMH)
        return Cycle(
            source, t, columns["slope_deg"], v_target_kmh=columns["v_target_kmh"], sha256=sha256
        )
    for name in ("T_d_l_Nm", "T_d_r_Nm"):
        _check_range(source, name, columns[name], MAX_TORQUE_NM)
    torque = np.column_stack([columns["T_d_l_Nm"], columns["T_d_r_Nm"]])
    return Cycle(source, t, columns["slope_deg"], drive_torque_nm=torque, sha256=sha256)


def _raise_for_header(source: str, names: tuple[str, ...]) -> None:
    expected = TARGET_COLUMNS if "v_target_kmh" in names else REPLAY_COLUMNS
    for name in names:
        if name not in TARGET_COLUMNS + REPLAY_COLUMNS:
            raise InputError(source, name, "unknown column")
    for name in expected:
        if name not in names:
            raise InputError(source, name, "required column is missing")
    raise InputError(
        source,
        "(header)",
        f"columns must be exactly {', '.join(TARGET_COLUMNS)} or {', '.join(REPLAY_COLUMNS)}",
    )


def _check_range(source: str, name: str, values: FloatArray, limit: float) -> None:
    bad = np.abs(values) > limit
    if bad.any():
        row = int(np.argmax(bad)) + 2
        raise InputError(source, name, f"row {row}: |value| must be <= {limit:g}")


def parse_cycle_csv(source: str, data: bytes, sample_rate_hz: float = 500.0) -> Cycle:
    """Parse and validate cycle CSV ``data`` (bytes of the file); ``source`` names it."""
    digest = hashlib.sha256(data).hexdigest()
    text = data.decode("utf-8-sig", errors="replace")
    header, _, body = text.partition("\n")
    names = [h.strip() for h in header.strip().split(",")]
    if not header.strip() or any(not n for n in names):
        raise InputError(source, "(header)", "first line must name the columns")
    if len(set(names)) != len(names):
        raise InputError(source, "(header)", "duplicate column name")
    try:
        table = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise InputError(
            source, "(rows)", f"every row must hold {len(names)} numbers: {exc}"
        ) from None
    if table.shape[0] > 0 and table.shape[1] != len(names):
        raise InputError(source, "(rows)", f"every row must hold {len(names)} numbers")
    columns = {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(names)}
    if table.shape[0] == 0:
        columns = {name: np.zeros(0) for name in names}
    return validate_cycle(source, columns, sample_rate_hz, digest)


def load_cycle(path: Path, sample_rate_hz: float = 500.0) -> Cycle:
    """Read and validate the cycle CSV at ``path``."""
    return parse_cycle_csv(str(path), path.read_bytes(), sample_rate_hz)
