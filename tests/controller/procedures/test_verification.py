"""The verification checks (docs/physics.md §17.4) on benches built to pass and to
fail them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.cli import main as cli_main
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile
from controller.hw.dbc import can_resolution
from controller.procedures.experiments import (
    Experiment,
    ExperimentRecord,
    experiment_cycle_name,
    experiment_named,
)
from controller.protocol import CycleSpec, Start
from controller.sim.procedures import SimulatedRuns, verify_bench


def bench_with(base: str, **sections: dict[str, object]) -> BenchConfig:
    doc = load_bench(base).model_dump()
    for name, values in sections.items():
        doc[name] = values if doc.get(name) is None else {**doc[name], **values}
    return BenchConfig.model_validate(doc)


def by_word(doc: dict[str, object], word: str) -> dict[str, object]:
    checks = doc["checks"]
    assert isinstance(checks, list)
    (check,) = [c for c in checks if word in c["name"]]
    return check  # type: ignore[no-any-return]


@pytest.mark.parametrize("mass", ["20t", "30t"])
def test_the_paper_bench_passes_every_check(mass: str) -> None:
    doc = verify_bench(load_profile(mass), load_bench("paper"), resolution=can_resolution())
    failed = [c["name"] for c in doc["checks"] if not c["passed"]]
    assert failed == [] and doc["passed"] is True
    names = " ".join(c["name"] for c in doc["checks"])
    for word in ("response", "inertia", "coastdown"):
        assert word in names
    assert len(doc["checks"]) == 7


class RecordingRuns(SimulatedRuns):
    """The batch runs, noting every open-loop experiment a check asks for."""

    def __init__(self, profile: VehicleProfile, bench: BenchConfig) -> None:
        super().__init__(profile, bench)
        self.asked: list[Experiment] = []

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        self.asked.append(experiment)
        return super().experiment(experiment)


def test_every_open_loop_run_a_check_asks_for_can_be_sent_to_a_bench() -> None:
    """A bench that is not simulated gets a check's open-loop run as a ``start`` naming the
    experiment; its worker rebuilds the schedule from the name. Every experiment the full
    verification asks for must pass the protocol and come back the same."""
    profile, bench = load_profile("20t"), load_bench("paper")
    runs = RecordingRuns(profile, bench)
    assert verify_bench(profile, bench, runs=runs)["passed"] is True
    assert {e.name for e in runs.asked} == {"response", "parasitic"}
    for experiment in runs.asked:
        start = Start(
            run_id="r-1",
            profile=profile.model_dump(mode="json"),
            bench=bench.model_dump(mode="json"),
            cycle=CycleSpec(builtin="straight"),
            open_loop=experiment.name,
        )
        assert experiment_named(str(start.open_loop)) == experiment
        assert experiment_cycle_name(experiment) == f"verification-{experiment.slug}"


def test_120_ms_of_command_delay_fails_the_response_check() -> None:
    slow = bench_with("paper", delays={"command_samples": 60})  # 60 x 2 ms
    doc = verify_bench(load_profile("20t"), slow, resolution=can_resolution())
    response = by_word(doc, "response")
    assert response["passed"] is False
    assert response["measured"] == pytest.approx(0.120, abs=0.005)
    assert doc["passed"] is False


def test_a_model_5_percent_off_in_inertia_with_imd_fails_the_inertia_check() -> None:
    """IMD has no speed feedback: T_D* = (J_e - J_t,model) alpha + ..., so a model inertia
    5 % high (27 kg m^2 of 541.65) leaves the shaft 27 / 979.65 = 2.8 % short of J_total / 2
    (20 t). The true model passes."""
    side = {"viscous_damping_nm_s_rad": 27.0}
    off = bench_with(
        "paper",
        model={
            "left": {**side, "inertia_kg_m2": 541.65 * 1.05},
            "right": {**side, "inertia_kg_m2": 541.65 * 1.05},
        },
    )
    doc = verify_bench(load_profile("20t"), off, "imd", can_resolution())
    inertia = by_word(doc, "inertia")
    assert inertia["passed"] is False
    assert inertia["measured"] == pytest.approx(100 * 0.05 * 541.65 / 979.65, rel=0.05)
    right = bench_with(
        "paper",
        model={
            "left": {**side, "inertia_kg_m2": 541.65},
            "right": {**side, "inertia_kg_m2": 541.65},
        },
    )
    assert by_word(verify_bench(load_profile("20t"), right, "imd", can_resolution()), "inertia")[
        "passed"
    ]


def test_identify_then_verify_the_combined_bench(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without a model the combined bench's friction is unknown to the controller: the
    parasitic-loss check fails (exit 6). Identified, every check passes (exit 0)."""
    assert cli_main(["bench", "verify", "--bench", "combined", "--profile", "30t", "--json"]) == 6
    doc = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in doc["checks"] if not c["passed"]] == ["parasitic loss"]
    out = tmp_path / "combined-identified.json"
    assert cli_main(["bench", "identify", "--bench", "combined", "--out", str(out), "--json"]) == 0
    ident = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert written["model"]["left"]["command_delay_samples"] == 2
    assert written["model"]["source"].startswith("identified ")
    assert written["nonideal"] == load_bench("combined").model_dump(mode="json")["nonideal"]
    assert ident["identified"]["right"]["inertia_kg_m2"]["value"] == pytest.approx(
        written["model"]["right"]["inertia_kg_m2"]
    )
    assert cli_main(["bench", "verify", "--bench", str(out), "--profile", "30t"]) == 0
    assert "all checks passed" in capsys.readouterr().out


def test_a_can_bench_that_cannot_be_opened_ends_the_identification(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """``--backend can`` on a channel where python-can finds no such interface: nothing
    runs, nothing is fitted, and the message says why (exit 5: the bench was not reached)."""
    code = cli_main(
        [
            "bench",
            "identify",
            "--bench",
            "paper",
            "--backend",
            "can",
            "--can-interface",
            "no-such-interface",
            "--can-channel",
            "can0",
            "--runs-dir",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err
    assert code == 5, err
    assert "could not be opened" in err and "no-such-interface" in err


def test_the_can_backend_runs_at_realtime_only(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(["bench", "identify", "--bench", "paper", "--backend", "can", "--pace", "fast"])
    assert code == 2
    assert "--pace" in capsys.readouterr().err
