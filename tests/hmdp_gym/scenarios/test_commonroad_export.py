"""Episodes out as CommonRoad files: commonroad-io reads them back and draws them; recorded
situations keep their file's road, ids and time steps."""

from __future__ import annotations

import json

import gymnasium as gym
import matplotlib
import numpy as np
import pytest

pytest.importorskip("commonroad")
matplotlib.use("Agg")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.visualization.mp_renderer import MPRenderer  # noqa: E402

import hmdp_gym  # noqa: E402
from agents import make_agent  # noqa: E402
from agents.evaluation.cli import main  # noqa: E402
from agents.evaluation.commonroad_out import export_episode  # noqa: E402
from hmdp_gym.recording import Recording, RecordTrajectories  # noqa: E402
from hmdp_gym.scenarios import from_commonroad  # noqa: E402
from hmdp_gym.scenarios.commonroad import shipped_file  # noqa: E402
from hmdp_gym.scenarios.commonroad_export import to_commonroad  # noqa: E402

PRECISION = 1e-3  # [m]: the writer keeps 4 decimals


def _read(path):
    return CommonRoadFileReader(str(path)).open()


def test_an_episode_is_read_back_with_every_trajectory_and_drawn(tmp_path):
    env = RecordTrajectories(
        gym.make(hmdp_gym.ENV_ID, config={"scenario": "random", "traffic_settings": ["medium-calm-stopped"]})
    )
    path = tmp_path / "episode.xml"
    episode, ids = export_episode(env, make_agent("rule-based", env), 4, path)
    recording = env.recording
    scenario, problems = _read(path)
    assert {o.obstacle_id for o in scenario.dynamic_obstacles} == set(ids.values())
    ego = scenario.obstacle_by_id(ids["ego"])
    assert (
        ego.prediction.final_time_step
        == recording.steps - 1
        == round(episode.metrics["duration"] / recording.dt)
    )
    for k in (0, recording.steps // 2, recording.steps - 1):
        x, lat, heading, speed = recording.ego[k]
        state = ego.state_at_time(k)
        assert np.allclose(state.position, [x, lat], atol=PRECISION) and state.velocity == pytest.approx(
            speed, abs=1e-3
        )
    for name, steps in recording.vehicles.items():
        obstacle = scenario.obstacle_by_id(ids[name])
        k = max(steps)
        assert np.allclose(obstacle.state_at_time(k).position, steps[k][:2], atol=PRECISION)
        assert (obstacle.obstacle_shape.length, obstacle.obstacle_shape.width) == pytest.approx(
            recording.sizes[name]
        )
    (problem,) = problems.planning_problem_dict.values()
    assert problem.initial_state.time_step == 0 and np.allclose(
        problem.initial_state.position, recording.ego[0][:2], atol=PRECISION
    )
    assert problem.goal.lanelets_of_goal_position == {0: [2]}  # the target (left) lane
    assert {lanelet.lanelet_id for lanelet in scenario.lanelet_network.lanelets} == {1, 2}
    renderer = MPRenderer(figsize=(12, 3))
    renderer.draw_params.time_begin = recording.steps // 2
    scenario.draw(renderer)
    problems.draw(renderer)
    png = tmp_path / "episode.png"
    renderer.render(filename=str(png))
    image = matplotlib.pyplot.imread(png)
    assert (
        image.shape[1] > 300 and len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 10
    )  # drawn, not blank


@pytest.mark.parametrize("name", ["USA_US101-3_1_T-1/394", "USA_US101-3_1_T-1/396"])
def test_a_recorded_situation_keeps_its_road_ids_and_time_steps(name, tmp_path):
    source = shipped_file(name.partition("/")[0])
    situation = next(s for s in from_commonroad(source, report=[]) if s["name"] == name)
    original, original_problems = _read(source)
    env = RecordTrajectories(gym.make(hmdp_gym.ENV_ID, config={"scenario": situation}))
    _, ids = export_episode(
        env, make_agent("rule-based", env), 0, tmp_path / "situation.xml", recorded_from=source
    )
    scenario, problems = _read(tmp_path / "situation.xml")
    assert {x.lanelet_id for x in scenario.lanelet_network.lanelets} == {
        x.lanelet_id for x in original.lanelet_network.lanelets
    }
    assert str(scenario.scenario_id) == str(original.scenario_id)
    start = round(situation["reference"]["recording_start"] / original.dt)
    recorded = {str(o.obstacle_id): o for o in original.dynamic_obstacles}
    for vehicle, obstacle_id in ids.items():
        if vehicle == "ego" or "#" in vehicle:
            continue
        assert obstacle_id == int(vehicle) and vehicle in recorded  # the recording's own ids
        exported = scenario.obstacle_by_id(obstacle_id)
        k = exported.initial_state.time_step
        assert k >= start  # the recording's time steps
        # on its lane's centre line, so within a lane of where it was recorded
        assert (
            np.linalg.norm(exported.initial_state.position - recorded[vehicle].state_at_time(k).position)
            < 2.5
        )
    ego = scenario.obstacle_by_id(ids["ego"])
    assert ego.initial_state.time_step == start
    if name.endswith("/394"):  # a recorded vehicle's change: the ego keeps its id
        assert ids["ego"] == 394 and 394 not in {
            o.obstacle_id for o in scenario.dynamic_obstacles if o is not ego
        }
        assert (
            np.linalg.norm(
                ego.initial_state.position - original.obstacle_by_id(394).state_at_time(start).position
            )
            < 2.5
        )
    else:  # a planning problem: it is the file's own
        assert list(problems.planning_problem_dict) == [396]
        assert (
            problems.planning_problem_dict[396].goal.state_list[0].time_step
            == original_problems.planning_problem_dict[396].goal.state_list[0].time_step
        )


def test_a_recorded_situation_maps_lateral_positions_back_onto_its_road(tmp_path):
    """Vehicle 397 of 3_1's planning problem (lanelet 31 -> 33, to the right) driven as the ego
    along its imported x and y: the export puts it where the recording has it, through its change;
    the other vehicles on their lanes' centre lines, their recorded ids and time steps."""
    source = shipped_file("USA_US101-3_1_T-1")
    situation = next(s for s in from_commonroad(source, report=[]) if s["name"].endswith("/396"))
    original, _ = _read(source)
    recording = Recording(dt=0.1, lane_width=3.8, ego_width=2.5, ego_length=5.0,
                          scenario={"name": situation["name"], "reference": situation["reference"]})  # fmt: skip
    track = next(v for v in situation["vehicles"] if v["name"] == "397")
    recording.ego = [(x, y, 0.0, v) for _, x, v, y in track["trajectory"]]
    for vehicle in situation["vehicles"][:8]:
        if vehicle["name"] != "397":
            recording.vehicles[vehicle["name"]] = {
                round(t / 0.1): (x, y, 0.0, v) for t, x, v, y in vehicle["trajectory"]
            }
            recording.sizes[vehicle["name"]] = (vehicle["length"], vehicle["width"])
    ids = to_commonroad(recording, tmp_path / "situation.xml", recorded_from=source)
    scenario, problems = _read(tmp_path / "situation.xml")
    ego, recorded = scenario.obstacle_by_id(ids["ego"]), original.obstacle_by_id(397)
    errors = [
        np.linalg.norm(ego.state_at_time(k).position - recorded.state_at_time(k).position)
        for k in range(0, len(recording.ego), 5)
    ]
    assert max(errors) < 0.1  # [m], through its lane change (4 cm on this one)
    for name in recording.vehicles:
        exported, k = scenario.obstacle_by_id(ids[name]), min(recording.vehicles[name])
        assert ids[name] == int(name) and exported.initial_state.time_step == k
        assert np.linalg.norm(exported.initial_state.position - original.obstacle_by_id(int(name)).state_at_time(k).position) < 2.5  # fmt: skip
    assert list(problems.planning_problem_dict) == [396]


def test_a_vehicle_that_leaves_and_comes_back_is_one_obstacle_per_stay(tmp_path):
    recording = Recording(
        dt=0.1, lane_width=3.8, ego_width=2.5, ego_length=5.0, scenario={"name": "custom", "reference": None}
    )
    recording.ego = [(k * 2.0, 0.0, 0.0, 20.0) for k in range(6)]
    recording.vehicles = {"A": {k: (30.0 + 2.0 * k, 3.8, 0.0, 20.0) for k in (0, 1, 4, 5)}}
    recording.sizes = {"A": (5.0, 2.5)}
    ids = to_commonroad(recording, tmp_path / "stays.xml")
    scenario, _ = _read(tmp_path / "stays.xml")
    assert set(ids) == {"ego", "A", "A#1"}
    assert scenario.obstacle_by_id(ids["A"]).prediction.final_time_step == 1
    assert scenario.obstacle_by_id(ids["A#1"]).initial_state.time_step == 4


def test_the_benchmark_exports_every_episode(tmp_path):
    out, xml = tmp_path / "out", tmp_path / "xml"
    assert main(["--agents", "rule-based", "idm-mobil", "--suite", "paper", "--low-level", "ideal", "--workers", "1",
                 "--no-plots", "--no-progress", "--out", str(out), "--export-commonroad", str(xml)]) == 0  # fmt: skip
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(p.name for p in xml.iterdir()) == [
        "idm-mobil__paper__paper__0.xml",
        "rule-based__paper__paper__0.xml",
    ]
    for record in records:
        scenario, _ = _read(record["commonroad_file"])
        assert len(scenario.dynamic_obstacles) == 4  # the ego, Or, Og and Ob


def test_export_into_a_file_is_refused_before_any_episode(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as error:
        main(
            [
                "--agents",
                "rule-based",
                "--suite",
                "paper",
                "--out",
                str(tmp_path / "out"),
                "--export-commonroad",
                str(blocker),
            ]
        )
    assert error.value.code == 2 and "--export-commonroad: cannot write to" in capsys.readouterr().err


def test_an_exported_episode_imported_again_keeps_the_scripted_lane_changes(tmp_path):
    """Four lanes, A from lane 3 into lane 2 over 4 s from 1 s, B from lane 0 into lane 1 over 3 s
    from 1.5 s (both cross their lane line at 3 s): the importer finds both changes in the file,
    crossing when they did, and replays each in the other's situation along its recorded lateral
    path, every lane where it was."""
    scenario = {
        "lanes_count": 4,
        "ego": {"lane": 2, "target_lane": 1, "x": 0.0, "speed": 20.0},
        "vehicles": [
            {"name": "Or", "lane": 2, "x": 150.0, "speed": 0.0},
            {"name": "A", "lane": 3, "x": 15.0, "speed": 20.0, "behavior": "profile",
             "lane_changes": [[1.0, 2, 4.0]]},
            {"name": "B", "lane": 0, "x": -20.0, "speed": 20.0, "behavior": "profile",
             "lane_changes": [[1.5, 1, 3.0]]},
        ],
        "duration": 8.0,
    }  # fmt: skip
    env = RecordTrajectories(gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal"}))
    env.reset(seed=0)
    for _ in range(18):
        env.step(0)  # Cruise
    recording = env.recording
    path = tmp_path / "changes.xml"
    ids = to_commonroad(recording, path)
    written, problems = _read(path)
    assert {lanelet.lanelet_id for lanelet in written.lanelet_network.lanelets} == {1, 2, 3, 4}
    names = {str(obstacle_id): name for name, obstacle_id in ids.items()}
    situations = {s["name"].rpartition("/")[2]: s for s in from_commonroad(path, report=[])}
    changes = {"A": (3, 2), "B": (0, 1)}
    for mover, other in (("A", "B"), ("B", "A")):
        situation = situations[str(ids[mover])]
        reference = situation["reference"]
        assert (situation["ego"]["lane"], situation["ego"]["target_lane"]) == changes[mover]
        assert reference["recording_start"] + reference["crossing"] == pytest.approx(3.0, abs=0.11)
        replayed = {names[v["name"]]: v for v in situation["vehicles"]}
        assert replayed[other]["lane"] == changes[other][0]
        recorded = recording.vehicles[other]
        path_y = [
            (y, recorded[round((t + reference["recording_start"]) / recording.dt)][1])
            for t, _, _, y in replayed[other]["trajectory"]
        ]
        imported, original = np.array(path_y).T
        assert np.ptp(original) == pytest.approx(recording.lane_width)  # its whole change is in the situation
        np.testing.assert_allclose(imported, original, atol=PRECISION)
    # The planning problem is the ego's own lane change, its recorded ego not in its traffic.
    (problem_id,) = problems.planning_problem_dict
    own = situations[str(problem_id)]
    assert (own["ego"]["lane"], own["ego"]["target_lane"]) == (2, 1)
    assert str(ids["ego"]) not in {v["name"] for v in own["vehicles"]}
    assert {names[v["name"]] for v in own["vehicles"]} >= {"A", "B", "Or"}
