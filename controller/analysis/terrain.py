"""The summary's ``terrain`` and ``traction_limited_s``: how each terrain of a run was
driven (docs/physics.md §18.9).

Per terrain used (by its run-data code): samples, mean and peak slip per side, the peak
share of the traction ceiling F_max each side's thrust reached, and the mean compaction
resistance R_c per track; and the time with either side above 95 % of its ceiling (the
run was traction-limited). Hard ground has no ceiling: its share and R_c are null and 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.data.profile import VehicleProfile
from controller.data.run_terrain import HARD_ONLY, RunTerrains
from controller.data.rundata import COL
from controller.physics.constants import GRAVITY_M_S2
from controller.physics.soil_table import soil_row

FloatArray = npt.NDArray[np.float64]

TRACTION_LIMIT_SHARE = 0.95
"""A side above this share of its ceiling is traction-limited."""


@dataclass
class _Terrain:
    samples: int = 0
    slip_sum: FloatArray = field(default_factory=lambda: np.zeros(2))
    slip_peak: FloatArray = field(default_factory=lambda: np.zeros(2))
    share_peak: FloatArray = field(default_factory=lambda: np.zeros(2))
    compaction_sum: float = 0.0


class TerrainAccumulator:
    """Accumulates the terrain part of the summary from rows of ``SIM_COLUMNS``."""

    def __init__(self, profile: VehicleProfile, terrains: RunTerrains | None, h: float) -> None:
        self.terrains = terrains or HARD_ONLY
        self.h = h
        self.mass_kg = profile.mass_kg
        tracks = profile.tracks
        self.patch = None if tracks is None else (tracks.width_m, tracks.contact_length_m)
        self._by_code = self.terrains.by_code()
        self._acc: dict[int, _Terrain] = {}
        self._limited = 0

    def add(self, rows: FloatArray) -> None:
        if rows.shape[0] == 0 or rows.shape[1] <= COL["terrain"]:
            return
        codes = rows[:, COL["terrain"]]
        slope = np.radians(rows[:, COL["slope_deg"]])
        slip = rows[:, [COL["slip_l"], COL["slip_r"]]]
        thrust = np.abs(rows[:, [COL["thrust_l_N"], COL["thrust_r_N"]]])
        for code in np.unique(codes[np.isfinite(codes)]):
            pick = codes == code
            acc = self._acc.setdefault(int(code), _Terrain())
            s = slip[pick]
            acc.samples += int(pick.sum())
            acc.slip_sum += s.sum(axis=0)
            acc.slip_peak = np.maximum(acc.slip_peak, s.max(axis=0))
            soil = self._by_code.get(int(code))
            if soil is None or self.patch is None:
                continue
            ceiling, compaction = self._ceiling(soil_row(soil), slope[pick])
            share = thrust[pick] / ceiling[:, None]
            acc.share_peak = np.maximum(acc.share_peak, share.max(axis=0))
            acc.compaction_sum += float(compaction.sum())
            self._limited += int(np.count_nonzero((share > TRACTION_LIMIT_SHARE).any(axis=1)))

    def _ceiling(self, row: tuple[float, ...], slope: FloatArray) -> tuple[FloatArray, FloatArray]:
        """F_max and R_c per track (N) at each sample's slope (docs/physics.md §18.2)."""
        assert self.patch is not None
        b, length = self.patch
        n, k_c, k_phi, c, tan_phi, _ = row
        load = 0.5 * self.mass_kg * GRAVITY_M_S2 * np.cos(slope)
        modulus = k_c / b + k_phi
        z0 = (np.maximum(load, 0.0) / (b * length) / modulus) ** (1.0 / n)
        return b * length * c + load * tan_phi, b * modulus * z0 ** (n + 1.0) / (n + 1.0)

    def result(self) -> dict[str, Any]:
        """``{"terrain": {name: ...}, "terrain_table": [...], "traction_limited_s": s}``: the
        table is every terrain the run could use, by code (``RunTerrains.as_dict``)."""
        names = dict(zip(self.terrains.codes, self.terrains.names, strict=True))
        out: dict[str, Any] = {}
        for code, acc in sorted(self._acc.items()):
            soft = self._by_code.get(code) is not None and self.patch is not None
            n = max(acc.samples, 1)
            out[names.get(code, str(code))] = {
                "code": code,
                "samples": acc.samples,
                "slip_mean": {"left": acc.slip_sum[0] / n, "right": acc.slip_sum[1] / n},
                "slip_peak": {"left": acc.slip_peak[0], "right": acc.slip_peak[1]},
                "thrust_share_peak": (
                    {"left": acc.share_peak[0], "right": acc.share_peak[1]} if soft else None
                ),
                "compaction_resistance_n": acc.compaction_sum / n if soft else 0.0,
            }
        return {
            "terrain": out,
            "terrain_table": self.terrains.as_dict(),
            "traction_limited_s": self._limited * self.h,
        }
