"""The emulated vehicle's fields of a controller state record, read at the loop's rate.

Reading a ``np.record`` field by attribute costs about 3.5 us on this machine kind (by name
about 1 us); the loop reads eight of them a tick (the hull's speed and distance, each
track's slip and thrust, the terrain, each side's reference speed). A :class:`HullView`
keeps live numpy views of them, made once per state record, each read about 0.15 us. The
compiled step writes the record in place, so the views always show its newest values.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control.records import Record

__all__ = ["NO_VEHICLE", "HullView", "Vehicle", "VehicleState"]

Pair = tuple[float, float]
Vehicle = tuple[float, float, float, float, float, float, float]
"""The emulated vehicle's run-file columns (``VEHICLE_COLUMNS``): hull km/h, m, slip l/r,
thrust l/r N, terrain code."""
NO_VEHICLE: Vehicle = (math.nan,) * 7
"""No emulated vehicle (no control law running): NaN."""
VehicleState = tuple[float, float, float, float]
"""What ``VehicleState`` carries: hull speed km/h, slip left, slip right, distance m."""


def _field(base: Any, name: str) -> npt.NDArray[Any]:
    """Field ``name`` of a one-record array ``base``: a live view, (1,) or (1, 2)."""
    view: npt.NDArray[Any] = base.view(np.ndarray)[name]
    return view


class HullView:
    """Live views of a ``CONTROLLER_STATE_DTYPE`` record's vehicle fields (``state``, made by
    ``new_record``: a record viewing its own one-element array) and the constants of its
    ``CONTROLLER_PARAMS_DTYPE`` record ``params`` that the loop asks for every tick."""

    def __init__(self, state: Record, params: Record) -> None:
        base = state.base
        if not isinstance(base, np.ndarray) or base.shape != (1,):
            raise TypeError("a HullView needs a record viewing its own one-element array")
        self._v = _field(base, "v_hull_m_s")
        self._s = _field(base, "s_hull_m")
        self._slip = _field(base, "slip")[0]
        self._thrust = _field(base, "thrust_n")[0]
        self._terrain = _field(base, "terrain_index")
        self._reference = _field(base, "omega_ref_side_rad_s")[0]
        self.soil = bool(params["soil"])
        """The run is on soft soil (each track slips)."""
        self._codes = tuple(float(c) for c in params["terrain_code"])

    @property
    def hull(self) -> Pair:
        """The hull's speed (m/s) and distance travelled (m)."""
        return float(self._v[0]), float(self._s[0])

    @property
    def reference_rad_s(self) -> Pair:
        """Each side's reference speed (rad/s)."""
        side = self._reference
        return float(side[0]), float(side[1])

    @property
    def terrain_index(self) -> int:
        """The row of the terrain under the hull (in ``params``' terrain table)."""
        return int(self._terrain[0])

    @terrain_index.setter
    def terrain_index(self, index: int) -> None:
        self._terrain[0] = index

    @property
    def slip(self) -> Pair:
        """Each track's slip (1)."""
        return float(self._slip[0]), float(self._slip[1])

    @property
    def thrust_n(self) -> Pair:
        """Each track's thrust (N)."""
        return float(self._thrust[0]), float(self._thrust[1])

    def columns(self, hull: Pair) -> Vehicle:
        """The run-file's vehicle columns, with the hull's speed (m/s) and distance (m)
        ``hull`` as the tick saw them, the slips, thrusts and terrain as they are now."""
        slip, thrust = self._slip, self._thrust
        return (
            hull[0] * 3.6,
            hull[1],
            float(slip[0]),
            float(slip[1]),
            float(thrust[0]),
            float(thrust[1]),
            self._codes[int(self._terrain[0])],
        )

    def vehicle_state(self) -> VehicleState:
        """What ``VehicleState`` carries now: hull km/h, slip l/r, distance m."""
        slip = self._slip
        return float(self._v[0]) * 3.6, float(slip[0]), float(slip[1]), float(self._s[0])
