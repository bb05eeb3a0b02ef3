"""Recorded traffic: the CommonRoad importer on the shipped NGSIM US-101 files, and its errors.

The expectations are computed from the recordings here, with commonroad-io and shapely directly
(not with the importer's own projection), then compared with what the importer made of them.
"""

from __future__ import annotations

import json
import re

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("commonroad")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from shapely.geometry import LineString, Point  # noqa: E402

import hmdp_gym  # noqa: E402
from hmdp_gym.hmdp import Mode  # noqa: E402
from hmdp_gym.scenarios import NoLaneChangeError, from_commonroad, shipped_files  # noqa: E402
from hmdp_gym.scenarios.commonroad import DATA_DIR  # noqa: E402

FILES = {path.stem: path for path in shipped_files()}
SITUATIONS = {stem: from_commonroad(path) for stem, path in FILES.items() if stem != "USA_US101-5_1_T-1"}


def _chain(network, lanelet_id: int) -> list[int]:
    """The lanelets of the lane a lanelet is on, predecessors first."""
    lanelet = network.find_lanelet_by_id(lanelet_id)
    while lanelet.predecessor:
        lanelet = network.find_lanelet_by_id(lanelet.predecessor[0])
    chain = [lanelet.lanelet_id]
    while lanelet.successor:
        lanelet = network.find_lanelet_by_id(lanelet.successor[0])
        chain.append(lanelet.lanelet_id)
    return chain


def _centre_line(network, chain: list[int]) -> LineString:
    return LineString(np.vstack([network.find_lanelet_by_id(i).center_vertices for i in chain]))


def _states(obstacle) -> list:
    return [obstacle.initial_state] + list(obstacle.prediction.trajectory.state_list)


def _ids(description: str) -> tuple[list[int], list[int]]:
    """The ego's and the target lane's lanelets, as the situation's description names them."""
    lanes = re.findall(r"lanelets \[([\d, ]+)\]", description)
    return [int(i) for i in lanes[0].split(",")], [int(i) for i in lanes[1].split(",")]


def test_the_shipped_files_and_their_provenance_ship_with_the_package():
    names = sorted(p.name for p in DATA_DIR.iterdir())
    provenance = (DATA_DIR / "provenance.tsv").read_text().splitlines()
    gzipped = [line.split("\t")[0] + ".gz" for line in provenance[1:]]
    licences = {line.split("\t")[5] for line in provenance[1:]}
    assert len(gzipped) == 34 and all(name in names for name in gzipped)
    assert all(name in names for name in licences)
    assert [name for name in names if name.endswith(".xml")] == [
        "USA_US101-3_1_T-1.xml", "USA_US101-3_3_T-1.xml", "USA_US101-4_1_T-1.xml", "USA_US101-5_1_T-1.xml",
    ]  # fmt: skip
    readme = (DATA_DIR / "README.md").read_text()
    assert "NGSIM" in readme and all(name in readme for name in gzipped)


def test_the_number_of_situations_per_file():
    # 3_1: its planning problem (lanelet 31 -> 33) and vehicles 394 and 397; 3_3: vehicle 394 (its
    # planning problem's goal is its own lanelet); 4_1: vehicle 389 (373 was mid-change already at
    # its first sample); 5_1: none.
    names = {stem: sorted(s["name"] for s in found) for stem, found in SITUATIONS.items()}
    assert names == {
        "USA_US101-3_1_T-1": ["USA_US101-3_1_T-1/394", "USA_US101-3_1_T-1/396", "USA_US101-3_1_T-1/397"],
        "USA_US101-3_3_T-1": ["USA_US101-3_3_T-1/394"],
        "USA_US101-4_1_T-1": ["USA_US101-4_1_T-1/389"],
    }


@pytest.mark.parametrize("stem", sorted(SITUATIONS))
def test_the_ego_starts_where_and_as_fast_as_the_recording_has_it(stem):
    scenario, problems = CommonRoadFileReader(str(FILES[stem])).open()
    network = scenario.lanelet_network
    for situation in SITUATIONS[stem]:
        ident = int(situation["name"].split("/")[1])
        step = round(situation["reference"]["recording_start"] / scenario.dt)
        if ident in problems.planning_problem_dict:
            state = problems.planning_problem_dict[ident].initial_state
        else:
            obstacle = scenario.obstacle_by_id(ident)
            state = next(s for s in _states(obstacle) if s.time_step == step)
            assert all(v["name"] != str(ident) for v in situation["vehicles"]), "the ego left the traffic"
            reference = situation["reference"]
            first = _states(obstacle)[0].time_step
            assert reference["start"] >= 2.0 - 1e-9 or step == first  # 2 s before, where the recording allows
            assert reference["start"] < reference["crossing"]
        chain, _ = _ids(situation["description"])
        assert abs(_centre_line(network, chain).project(Point(state.position)) - situation["ego"]["x"]) < 0.5
        assert abs(state.velocity - situation["ego"]["speed"]) < 0.2
        end = max(
            o.prediction.final_time_step for o in scenario.dynamic_obstacles if o.prediction is not None
        )
        assert situation["duration"] == pytest.approx((end - step) * scenario.dt)  # to the recording's end


def test_a_vehicle_that_changes_lanes_appears_and_leaves_at_the_recorded_times():
    """In the planning problem of 3_1 (lanelet 31 -> 33), vehicle 397 moves from 31 to 33: it leaves
    the ego's lane and enters the target lane when the recording puts its centre in lanelet 33."""
    scenario, _ = CommonRoadFileReader(str(FILES["USA_US101-3_1_T-1"])).open()
    network = scenario.lanelet_network
    target = set(_chain(network, 33))
    states = _states(scenario.obstacle_by_id(397))
    crossing = next(
        s.time_step for s in states if set(network.find_lanelet_by_position([s.position])[0]) & target
    )
    situation = next(s for s in SITUATIONS["USA_US101-3_1_T-1"] if s["name"].endswith("/396"))
    stays = {v["lane"]: v for v in situation["vehicles"] if v["name"] == "397"}
    t_cross = crossing * scenario.dt
    assert set(stays) == {"right", "left"}
    assert stays["right"]["trajectory"][0][0] == 0.0 and stays["left"]["trajectory"][0][0] == pytest.approx(
        t_cross
    )
    env = gym.make(
        hmdp_gym.ENV_ID,
        config={"scenario": situation, "low_level": "ideal", "record_low_level": True},
    )
    env.reset(seed=0)
    lanes = {}
    for _ in range(20):  # the ego brakes in its lane; 397, behind it, drives IDM: its lanes stay recorded
        _, _, terminated, truncated, info = env.step(int(Mode.BRAKING))
        lanes.update({r["time"]: r["vehicles"].get("397", {}).get("lane") for r in info["low_level"]})
        if terminated or truncated:
            break
    env.close()
    assert {lane for t, lane in lanes.items() if t < t_cross - 1e-9} == {"right"}
    assert {lane for t, lane in lanes.items() if t >= t_cross - 1e-9 and t < 7.5} == {"left"}


# ----------------------------------------------------------------------------- errors name the file
def test_a_file_without_a_lane_change_says_so():
    path = FILES["USA_US101-5_1_T-1"]
    with pytest.raises(NoLaneChangeError, match=rf"{re.escape(str(path))}: no lane change in it"):
        from_commonroad(path)


def test_what_is_not_a_commonroad_file_is_named(tmp_path):
    missing = tmp_path / "missing.xml"
    with pytest.raises(ValueError, match=rf"{re.escape(str(missing))}: no such CommonRoad file"):
        from_commonroad(missing)
    for name, text in (("plain.xml", "<road><lane/></road>"), ("scenario.xml", json.dumps({"ego": {}}))):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ValueError, match=rf"{re.escape(str(path))}: not a CommonRoad scenario file"):
            from_commonroad(path)


def test_lanes_that_are_not_neighbours_are_named_with_the_vehicle(tmp_path):
    """Without the adjacency of lanelets 33/35 and 27/26, vehicle 394's move is not between neighbours."""
    text = FILES["USA_US101-3_1_T-1"].read_text()
    for side, ref in (("Right", 35), ("Right", 26), ("Left", 33), ("Left", 27)):
        text, count = re.subn(rf'\s*<adjacent{side} drivingDir="same" ref="{ref}"/>', "", text)
        assert count == 1
    path = tmp_path / "cut.xml"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"{re.escape(str(path))}: vehicle 394 moves from lanelets \[35, 26\] "
                       r"to lanelets \[33, 27\], which are not neighbouring lanes"):  # fmt: skip
        from_commonroad(path)


def test_a_file_with_a_nan_coordinate_names_the_file_and_the_vehicle(tmp_path):
    text = FILES["USA_US101-3_1_T-1"].read_text()
    start = text.index("<x>", text.index("<trajectory>", text.index('<obstacle id="302">')))
    start = text.index("<x>", start + 1)
    path = tmp_path / "nan.xml"
    path.write_text(text[: start + 3] + "nan" + text[text.index("</x>", start) :])
    with pytest.raises(
        ValueError,
        match=rf"^{re.escape(str(path))}: vehicle 302: its state at time step 2 is not finite \(position \[nan, ",
    ):
        from_commonroad(path)


def test_the_benchmark_names_the_nan_file_and_vehicle_before_any_episode(tmp_path, capsys):
    from agents.evaluation.cli import main

    text = FILES["USA_US101-3_1_T-1"].read_text()
    start = text.index("<y>", text.index("<trajectory>", text.index('<obstacle id="302">')))
    path = tmp_path / "nan.xml"
    path.write_text(text[: start + 3] + "nan" + text[text.index("</y>", start) :])
    with pytest.raises(SystemExit) as error:
        main(
            ["--agents", "rule-based", "--suite", str(path), "--out", str(tmp_path / "out"), "--no-progress"]
        )
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert f"--suite: {path}: {path.resolve()}: vehicle 302: its state at time step 1 is not finite" in err
    assert "GEOSException" not in err and not (tmp_path / "out" / "episodes.jsonl").exists()
