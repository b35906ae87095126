"""Recorded bench data for model validation (Section 6.2).

Recorded-run CSV: one row per sample at the bench rate with ``t_s, slope_deg``, drive torque
per side and bench speed per side. Column names accepted (first match wins):

* torque: ``T_d_l_Nm``/``T_d_r_Nm`` or ``T_d_meas_l_Nm``/``T_d_meas_r_Nm``;
* speed: ``omega_l_rad_s``/``omega_r_rad_s``, ``omega_meas_l_rad_s``/``omega_meas_r_rad_s`` or
  ``omega_act_l_rad_s``/``omega_act_r_rad_s``.

So a ``ddtv simulate --out`` file is itself a valid recording. Other columns are ignored.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.data.cycle import validate_cycle
from controller.data.errors import InputError

FloatArray = npt.NDArray[np.float64]

TORQUE_NAMES = (("T_d_l_Nm", "T_d_r_Nm"), ("T_d_meas_l_Nm", "T_d_meas_r_Nm"))
SPEED_NAMES = (
    ("omega_l_rad_s", "omega_r_rad_s"),
    ("omega_meas_l_rad_s", "omega_meas_r_rad_s"),
    ("omega_act_l_rad_s", "omega_act_r_rad_s"),
)


@dataclass(frozen=True)
class Recording:
    t_s: FloatArray
    slope_deg: FloatArray
    drive_torque_nm: FloatArray  # (n, 2)
    omega_rad_s: FloatArray  # (n, 2)


def _pick(
    source: str, names: list[str], options: tuple[tuple[str, str], ...], what: str
) -> tuple[int, int]:
    for left, right in options:
        if left in names and right in names:
            return names.index(left), names.index(right)
    wanted = " or ".join("/".join(pair) for pair in options)
    raise InputError(source, what, f"required columns are missing: {wanted}")


def parse_recorded(source: str, data: bytes, sample_rate_hz: float = 500.0) -> Recording:
    text = data.decode("utf-8-sig", errors="replace")
    header, _, body = text.partition("\n")
    names = [h.strip() for h in header.strip().split(",")]
    for required in ("t_s", "slope_deg"):
        if required not in names:
            raise InputError(source, required, "required column is missing")
    tq = _pick(source, names, TORQUE_NAMES, "drive torque")
    sp = _pick(source, names, SPEED_NAMES, "bench speed")
    try:
        table = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise InputError(
            source, "(rows)", f"every row must hold {len(names)} numbers: {exc}"
        ) from None
    if table.shape[0] < 2:
        raise InputError(source, "t_s", "a recording needs at least 2 samples")
    cols = {
        "t_s": table[:, names.index("t_s")],
        "slope_deg": table[:, names.index("slope_deg")],
        "T_d_l_Nm": table[:, tq[0]],
        "T_d_r_Nm": table[:, tq[1]],
    }
    cols = {k: np.ascontiguousarray(v) for k, v in cols.items()}
    cycle = validate_cycle(source, cols, sample_rate_hz)
    omega = np.ascontiguousarray(table[:, list(sp)])
    if not np.isfinite(omega).all():
        raise InputError(source, names[sp[0]], "speed values must be finite numbers")
    assert cycle.drive_torque_nm is not None
    return Recording(cycle.t_s, cycle.slope_deg, cycle.drive_torque_nm, omega)


def load_recorded(path: Path, sample_rate_hz: float = 500.0) -> Recording:
    if not path.is_file():
        raise InputError(str(path), "(file)", "no such file")
    return parse_recorded(str(path), path.read_bytes(), sample_rate_hz)
