"""A start's ``terrain`` and ``course_terrains`` (controller.worker.start): the run engine
gets the terrain, or the course with the terrains it names; a bad one names the field."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from controller import protocol as p
from controller.data.builtin import load_bench, load_profile
from controller.data.errors import InputError
from controller.hw.sim_backend import SimBackend
from controller.rt.engine import RunEngine
from controller.vocabulary import Pace
from controller.worker.start import engine_for

MUD = {
    "name": "mud",
    "n": 0.7,
    "k_c_kn_m_n1": 5.0,
    "k_phi_kn_m_n2": 800.0,
    "cohesion_kpa": 3.0,
    "friction_angle_deg": 20.0,
    "shear_modulus_k_m": 0.02,
}
COURSE = "s_m,slope_deg,v_target_kmh,terrain\n0,0,10,hard\n50,0,10,mud\n100,2,10,snow\n"


def engine(tmp_path: Path, **fields: Any) -> RunEngine:
    profile = load_profile("20t").model_dump()
    bench = load_bench("paper").model_dump()
    cycle = fields.pop("cycle", p.CycleSpec(builtin="straight"))
    msg = p.Start(run_id="r", profile=profile, bench=bench, cycle=cycle, **fields)
    return engine_for(
        msg,
        tmp_path,
        lambda pace, log: SimBackend(pace=Pace(pace)),
        paces=None,
        can_log_name=None,
        on_rows=lambda rows: None,
        on_event=lambda kind, data: None,
    )


def test_a_terrain_by_name_or_as_json(tmp_path: Path) -> None:
    assert engine(tmp_path / "a").ground.terrains.names == ("hard",)
    assert engine(tmp_path / "b", terrain="snow").ground.terrains.codes == (5,)
    mud = engine(tmp_path / "c", terrain=MUD).ground.terrains
    assert mud.names == ("mud",) and mud.codes == (100,) and mud.soft


def test_a_course_with_its_terrains(tmp_path: Path) -> None:
    run = engine(tmp_path, cycle=p.CycleSpec(csv=COURSE, name="c"), course_terrains=[MUD])
    ground = run.ground
    assert ground.course is not None and ground.course.course.length_m == 100.0
    assert ground.terrains.names == ("hard", "snow", "mud")
    assert ground.terrains.codes == (0, 5, 100)
    assert run.cycle.duration_s == pytest.approx(3 * ground.course.course.nominal_duration_s())


def start_text(**fields: Any) -> str:
    """A start message's text with ``fields`` set, unchecked."""
    spec = p.CycleSpec(builtin="straight")
    doc = json.loads(p.encode(p.Start(run_id="r", profile={}, bench={}, cycle=spec)))
    return json.dumps({**doc, **fields})


def test_bad_terrains_name_the_field(tmp_path: Path) -> None:
    with pytest.raises(p.ProtocolError) as err:
        p.decode_from_server(start_text(terrain="quicksand"))
    assert err.value.field == "start.terrain" and "dry-sand" in err.value.rule
    for bad, field in (({**MUD, "n": -1}, "n"), ({**MUD, "name": "snow"}, "name")):
        with pytest.raises(p.ProtocolError) as err:
            p.decode_from_server(start_text(terrain=bad))
        assert err.value.field == "start.terrain" and err.value.rule.startswith(f"{field}:")
        with pytest.raises(p.ProtocolError) as err:
            p.decode_from_server(start_text(course_terrains=[MUD, bad]))
        assert err.value.field == "start.course_terrains"
        assert err.value.rule.startswith(f"1.{field}:")
    with pytest.raises(InputError) as ierr:  # a course naming a terrain nobody gave
        engine(tmp_path, cycle=p.CycleSpec(csv=COURSE, name="c"))
    assert ierr.value.field == "terrain" and "'mud'" in ierr.value.rule
