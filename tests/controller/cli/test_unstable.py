"""``ddtv simulate`` of an unstable run (IMD on a heavy vehicle): reported, not a crash."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.data.builtin import load_profile
from controller.physics.eri import eri_breakdown
from tests.controller.cli.helpers import R, profile_doc, read_sim_csv, run, strict_json, write_json

J_T = 491.10 + 42.60 + 7.95  # bench inertia per side, kg m^2


def heavy_profile(tmp_path: Path, ratio: float) -> Path:
    """A 30 t profile made heavier until its per-side ERI is ``ratio`` x the bench inertia.

    Each kg of mass adds R^2 to the total ERI (body term), and a side carries half of it."""
    base_total = eri_breakdown(load_profile("30t")).total
    mass = 30000.0 + (2 * ratio * J_T - base_total) / R**2
    path = write_json(tmp_path / f"heavy{ratio:g}.json", profile_doc(name="heavy", mass_kg=mass))
    side = eri_breakdown(load_profile(str(path))).side
    assert side / J_T == pytest.approx(ratio, rel=1e-9)
    return path


@pytest.mark.parametrize(("ratio", "bench"), [(5.0, "paper"), (4.0, "combined")])
def test_imd_on_a_heavy_vehicle_goes_unstable(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, ratio: float, bench: str
) -> None:
    profile = heavy_profile(tmp_path, ratio)
    out_csv = tmp_path / "unstable.csv"
    code, out, err = run(
        capsys,
        "simulate",
        "--profile",
        str(profile),
        "--cycle",
        "slopes",
        "--controller",
        "imd",
        "--bench",
        bench,
        "--json",
        "--out",
        str(out_csv),
    )
    assert code == 3
    assert err == ""
    summary = strict_json(out)
    assert summary["status"] == "unstable"
    assert summary["controller"] == "imd"
    t_fail = summary["unstable_at_s"]
    assert isinstance(t_fail, float)
    assert 0.0 < t_fail < 100.0
    assert summary["n_samples"] == round(t_fail * 500) + 1 < 50001
    # the CSV stops where the run stopped
    _, table = read_sim_csv(out_csv)
    assert table.shape[0] == summary["n_samples"]
    assert table[-1, 0] == pytest.approx(t_fail)


def test_unstable_run_in_text_mode(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    profile = heavy_profile(tmp_path, 5.0)
    code, out, err = run(
        capsys, "simulate", "--profile", str(profile), "--cycle", "straight", "--controller", "imd"
    )
    assert (code, err) == (3, "")
    assert out.splitlines()[0].startswith("heavy on paper, cycle straight, imd: unstable at t = ")


def test_imd_at_4x_is_still_stable_on_the_ideal_bench(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # docs/physics.md §8.8: with a 1 ms dynamometer lag and no delay the IMD limit is about
    # 4.37 x J_t
    profile = heavy_profile(tmp_path, 4.0)
    code, out, _ = run(
        capsys,
        "simulate",
        "--profile",
        str(profile),
        "--cycle",
        "slopes",
        "--controller",
        "imd",
        "--json",
    )
    assert code == 0
    assert strict_json(out)["status"] == "completed"
