"""The cost curves script, with tiny settings: every curve measured, plotted and tabulated."""

from __future__ import annotations

import json

import pytest

from agents.evaluation.cost_curves import crowded_scenario, main
from hmdp_gym.scenarios.schema import parse_scenario


def test_crowded_scenarios_hold_the_vehicles_asked_for_without_overlaps():
    for n in (8, 64, 1000):
        scenario = parse_scenario(crowded_scenario(n, spacing=None if n <= 64 else 30.0))  # overlaps raise
        assert len(scenario.vehicles) == n
    near = crowded_scenario(64)["vehicles"]
    assert max(abs(v["x"]) for v in near) <= 200.0  # all within the perception distance


@pytest.mark.slow
def test_the_script_writes_every_plot_and_the_table(tmp_path):
    argv = ["--out", str(tmp_path), "--vehicles", "8", "16", "--horizons", "3", "4", "--episodes", "1",
            "--decisions", "2", "--road", "10", "30", "--steps", "3", "--benchmark-episodes", "1",
            "--rounds", "1", "--memory-episodes", "1"]  # fmt: skip
    assert main(argv) == 0
    for name in (
        "decision_time_vs_vehicles",
        "decision_time_vs_horizon",
        "env_step_vs_vehicles",
        "benchmark_vs_workers",
    ):
        assert (tmp_path / f"{name}.png").stat().st_size > 0
    results = json.loads((tmp_path / "cost_curves.json").read_text())
    assert {r["vehicles"] for r in results["vehicles"]} == {8, 16} and len(results["vehicles"]) == 6
    assert {r["horizon"] for r in results["horizon"]} == {3, 4}
    assert [r["workers"] for r in results["workers"]] == [1, 2]
    assert all(r["peak_mib"] > 0 for r in results["memory"])
    table = (tmp_path / "cost_curves.md").read_text()
    assert "## Peak memory of a benchmark worker" in table and "hmdp-mpc-safe" in table
