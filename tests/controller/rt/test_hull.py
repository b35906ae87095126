"""The loop's fast views of the emulated vehicle's state: they show what the compiled step
wrote into the record, step after step, and the record's own fields agree."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.records import CONTROLLER_STATE_DTYPE, new_record
from controller.rt.hull import HullView


def _params(soil: int) -> np.void:
    dtype = np.dtype([("soil", np.int64), ("terrain_code", np.int64, (8,))])
    p: np.void = np.zeros(1, dtype=dtype)[0]
    p["soil"] = soil
    p["terrain_code"] = (0, 3, 5, 0, 0, 0, 0, 0)
    return p


def test_views_follow_the_record_written_in_place() -> None:
    state = new_record(CONTROLLER_STATE_DTYPE)
    view = HullView(state, _params(1))
    state.v_hull_m_s = 2.5  # what controller_step does, field by field
    state.s_hull_m = 12.0
    state.slip[:] = (0.04, 0.07)
    state.thrust_n[:] = (1500.0, 1800.0)
    state.terrain_index = 2
    state.omega_ref_side_rad_s[:] = (7.0, 8.0)
    assert view.hull == (2.5, 12.0)
    assert view.slip == (0.04, 0.07) and view.thrust_n == (1500.0, 1800.0)
    assert view.reference_rad_s == (7.0, 8.0)
    assert view.columns((2.0, 11.0)) == (7.2, 11.0, 0.04, 0.07, 1500.0, 1800.0, 5.0)
    assert view.vehicle_state() == pytest.approx((9.0, 0.04, 0.07, 12.0))
    assert view.soil
    view.terrain_index = 1
    assert int(state.terrain_index) == 1 and view.columns((0.0, 0.0))[6] == 3.0


def test_a_record_without_its_own_array_is_refused() -> None:
    loose = np.zeros(3, dtype=CONTROLLER_STATE_DTYPE).view(np.recarray)[1]
    with pytest.raises(TypeError, match="one-element array"):
        HullView(loose, _params(0))
    assert not HullView(new_record(CONTROLLER_STATE_DTYPE), _params(0)).soil
