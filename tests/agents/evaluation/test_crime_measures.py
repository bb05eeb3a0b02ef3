"""The field's measures from the field's library: commonroad-crime on exported episodes, our own
min TTC and RSS metrics cross-checked against it, and crime's measures in the benchmark's records
and report."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import logging

import gymnasium as gym
import pytest

pytest.importorskip("commonroad_crime")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad_crime.data_structure.configuration import CriMeConfiguration  # noqa: E402
from commonroad_crime.measure import HW, TTC  # noqa: E402

import hmdp_gym  # noqa: E402
from agents.base import Agent  # noqa: E402
from agents.evaluation.cli import main  # noqa: E402
from agents.evaluation.columns import CRIME_MEASURES  # noqa: E402
from agents.evaluation.commonroad_out import export_episode  # noqa: E402
from agents.evaluation.criticality import CRIME_KEYS, crime_measures  # noqa: E402
from hmdp_gym.metrics import rss_safe_distance  # noqa: E402
from hmdp_gym.recording import RecordTrajectories  # noqa: E402


class _Cruise(Agent):
    """Keeps its lane at constant speed: the ego closes on the leader at a constant speed."""

    mode = 0

    def act(self, obs, info=None) -> int:
        return self.mode


class _Accelerate(_Cruise):
    """Keeps its lane accelerating at ac = 4 m/s²."""

    mode = 3


def _follow(tmp_path, leader_x: float, leader_speed, duration: float, agent=_Cruise):
    """An episode of the ego (25 m/s) behind a scripted leader in its lane, exported; the
    recording, the metrics, the file and the ego's id."""
    scenario = {"ego": {"lane": "right", "x": 0.0, "speed": 25.0}, "duration": duration,
                "vehicles": [{"name": "L", "lane": "right", "x": leader_x, "speed": leader_speed, "behavior": "profile"}]}  # fmt: skip
    env = RecordTrajectories(
        gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal", "after_goal": "agent"})
    )
    path = tmp_path / "follow.xml"
    episode, ids = export_episode(env, agent(env), 0, path)
    return env.recording, episode.metrics, path, ids


def _crime(path, ego_id: int):
    logging.getLogger("commonroad_crime").setLevel(logging.ERROR)
    scenario, _ = CommonRoadFileReader(str(path)).open(lanelet_assignment=True)
    config = CriMeConfiguration()
    config.update(ego_id=ego_id, sce=scenario)
    return scenario, config


def test_our_min_ttc_is_crimes_where_both_define_it_alike(tmp_path):
    """Constant speeds in one lane: crime's constant-acceleration TTC is ours (gap / closing speed)."""
    recording, metrics, path, ids = _follow(tmp_path, 60.0, 15.0, 2.0)
    scenario, config = _crime(path, ids["ego"])
    ttc = TTC(config)
    with contextlib.redirect_stdout(io.StringIO()):
        series = [ttc.compute(ids["L"], k, verbose=False) for k in range(1, recording.steps)]
    assert metrics["min_ttc"] == pytest.approx(3.5, abs=1e-9)  # 35 m at 10 m/s at the end
    assert min(series) == pytest.approx(metrics["min_ttc"], abs=0.005)  # crime rounds to 0.01 s
    assert crime_measures(path, ids["ego"])["crime_ttc_min"] == pytest.approx(metrics["min_ttc"], abs=0.005)


def test_crimes_constant_acceleration_ttc_is_below_ours_when_the_ego_accelerates(tmp_path):
    """The ego accelerates at 4 m/s² towards the leader: crime's TTC foresees it, our
    constant-speed TTC does not. (A braking leader would not show it: crime takes the other
    vehicle's acceleration as a magnitude, so its braking counts as speeding up.)"""
    recording, metrics, path, ids = _follow(tmp_path, 120.0, 15.0, 1.6, _Accelerate)
    assert recording.ego[-1][3] == pytest.approx(25.0 + 4.0 * 1.6)  # no emergency brake: the model holds
    measures = crime_measures(path, ids["ego"])
    assert measures["crime_ttc_min"] < metrics["min_ttc"] - 0.5


def test_our_rss_seconds_follow_from_crimes_headway(tmp_path):
    """rss_seconds counts the steps closer than the RSS safe distance; with crime's headway (its
    bumper gap along the lane) in place of ours, the count is the same, and the gaps agree."""
    recording, metrics, path, ids = _follow(tmp_path, 125.0, 15.0, 4.0)
    scenario, config = _crime(path, ids["ego"])
    headway = HW(config)
    unsafe = 0
    with contextlib.redirect_stdout(io.StringIO()):
        for k in range(1, recording.steps):  # the metrics look after each low-level step
            gap = headway.compute(ids["L"], k, verbose=False)
            x_ego, x_leader = recording.ego[k][0], recording.vehicles["L"][k][0]
            assert gap == pytest.approx(x_leader - x_ego - 5.0, abs=1e-3)
            unsafe += gap < float(rss_safe_distance(recording.ego[k][3], recording.vehicles["L"][k][3]))
    assert 0.0 < metrics["rss_seconds"] < 4.0  # it crosses the safe distance during the episode
    assert metrics["rss_seconds"] == pytest.approx(unsafe * recording.dt, abs=1e-9)


@pytest.mark.slow
def test_the_benchmark_records_and_reports_crimes_measures(tmp_path):
    out = tmp_path / "out"
    assert main(["--agents", "rule-based", "--suite", "paper", "--crime", "--workers", "1", "--no-plots",
                 "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    (record,) = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert set(record["crime"]) == set(CRIME_KEYS)
    assert record["crime"]["crime_pet_min"] is None  # crime defines PET at intersections only
    assert 0.0 < record["crime"]["crime_ttc_min"] < 20.0 and record["crime"]["crime_thw_min"] > 0.0
    assert "commonroad_file" not in record  # the export made for crime is not kept
    report = (out / "report.html").read_text()
    for header in (
        "TTC, CriMe [s] median / worst",
        "time headway, CriMe [s] median / worst",
        "TET [s] / TIT [s²], CriMe, mean",
    ):
        assert header in report
    glossary = report[report.index('id="glossary-crime"') :]
    assert all(key in glossary for key in CRIME_KEYS) and set(CRIME_MEASURES) == set(CRIME_KEYS)
    assert "score (nuPlan-style)" in (out / "summary.md").read_text()
    run = json.loads((out / "run.json").read_text())
    assert run["arguments"]["crime"] is True  # a --resume must keep it


def test_crime_without_the_extra_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "commonroad_crime" else real(name, *a)
    )
    with pytest.raises(SystemExit) as error:
        main(["--agents", "rule-based", "--suite", "paper", "--crime", "--out", str(tmp_path)])
    assert error.value.code == 2
    assert (
        "--crime: commonroad-crime is not installed: pip install 'hmdp-gym[crime]'" in capsys.readouterr().err
    )
