"""Scenario schema (hmdp_gym.scenarios.schema) and the named scenario generators (hmdp_gym.scenarios)."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmdp_gym import scenarios
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.scenarios import generators, multilane
from hmdp_gym.scenarios.schema import load_scenario_file, parse_scenario, scenario_to_dict
from hmdp_gym.scenarios.vehicle_schema import SpeedProfile, parse_profile

PAPER = scenarios.paper_scenario()

# ----------------------------------------------------------------------------- schema round trip

finite = st.floats(-500.0, 500.0, allow_nan=False, allow_infinity=False)
speeds = st.floats(0.0, MAX_SPEED, allow_nan=False)


@st.composite
def profiles(draw):
    if draw(st.booleans()):
        return draw(speeds)
    times = sorted(set(draw(st.lists(st.floats(0.0, 30.0, allow_nan=False), min_size=1, max_size=5))))
    return [[t, draw(speeds)] for t in times]


@st.composite
def scenario_dicts(draw):
    """Valid schema dicts: vehicles spaced along their lane so none overlap at t = 0."""
    vehicles = []
    occupied = {"right": [0.0], "left": []}  # the ego at x = 0 in the right lane
    for i in range(draw(st.integers(0, 6))):
        lane = draw(st.sampled_from(["right", "left"]))
        x = draw(finite)
        if any(abs(x - other) < 5.0 for other in occupied[lane]):
            continue
        occupied[lane].append(x)
        behavior = draw(st.sampled_from(["idm", "profile"]))
        vehicle = {"name": f"V{i}", "lane": lane, "x": x, "speed": draw(profiles()), "behavior": behavior}
        if behavior == "idm" and draw(st.booleans()):
            vehicle["max_acceleration"] = draw(st.floats(0.1, 10.0))
        if draw(st.booleans()):  # a size of its own, a time in its lane: still no overlap at t = 0
            vehicle.update(length=draw(st.floats(1.0, 5.0)), width=draw(st.floats(0.5, 3.7)))
            vehicle.update(
                enter=draw(st.floats(0.0, 5.0)), exit=draw(st.one_of(st.none(), st.floats(6.0, 9.0)))
            )
        vehicles.append(vehicle)
    for i in range(draw(st.integers(0, 2))):  # recorded vehicles entering after t = 0
        times = sorted(
            draw(st.lists(st.floats(0.5, 30.0, allow_nan=False), min_size=2, max_size=5, unique=True))
        )
        samples = [[t, draw(finite), draw(speeds)] for t in times]
        vehicles.append({"name": f"R{i}", "lane": draw(st.sampled_from(["right", "left"])), "behavior": "replay",
                         "trajectory": samples, "length": draw(st.floats(1.0, 20.0))})  # fmt: skip
    return {
        "name": draw(st.text(min_size=1, max_size=8)),
        "ego": {"lane": "right", "x": 0.0, "speed": draw(speeds)},
        "vehicles": vehicles,
        "duration": draw(st.floats(0.1, 60.0)),
        "reference": draw(st.one_of(st.none(), st.fixed_dictionaries(
            {"start": st.one_of(st.none(), st.floats(0.0, 9.0)), "crossing": st.floats(0.0, 9.0),
             "end": st.one_of(st.none(), st.floats(0.0, 9.0))}))),
    }  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(scenario_dicts())
def test_schema_round_trip(data):
    scenario = parse_scenario(data)
    as_dict = scenario_to_dict(scenario)
    assert parse_scenario(as_dict) == scenario
    assert json.loads(json.dumps(as_dict)) == as_dict  # JSON-able
    assert scenario_to_dict(parse_scenario(as_dict)) == as_dict
    assert len(scenario.vehicles) == len(data["vehicles"])
    for spec, raw in zip(scenario.vehicles, data["vehicles"], strict=True):
        assert spec.behavior == raw["behavior"] and spec.length == raw.get("length", VEHICLE_LENGTH)
        if spec.behavior == "replay":  # enters with its first sample, leaves with its last
            assert (spec.enter, spec.exit, spec.x) == tuple(
                raw["trajectory"][0][:1] + raw["trajectory"][-1][:1] + raw["trajectory"][0][1:2]
            )
            continue
        assert spec.x == raw["x"] and spec.enter == raw.get("enter", 0.0)
        first = raw["speed"] if not isinstance(raw["speed"], list) else raw["speed"][0][1]
        assert spec.profile.speeds[0] == first


def test_paper_scenario_parses_and_round_trips(tmp_path):
    scenario = parse_scenario(PAPER, name="paper")
    assert [v.name for v in scenario.vehicles] == ["Or", "Og", "Ob"]
    assert scenario.ego_speed == 25.0 and scenario.duration == 11.0
    file = tmp_path / "paper.json"
    file.write_text(json.dumps(PAPER))
    assert load_scenario_file(file) == scenario


# ----------------------------------------------------------------------------- speed profiles


def test_speed_profile_interpolates_and_integrates_exactly():
    profile = parse_profile([[0.0, 20.0], [0.8, 20.0], [2.0, 34.0]], "p")
    assert profile.speed(0.0) == 20.0 and profile.speed(0.8) == 20.0
    assert profile.speed(1.4) == pytest.approx(27.0)
    assert profile.speed(10.0) == 34.0  # held after the last breakpoint
    assert profile.acceleration(1.0) == pytest.approx(14.0 / 1.2)
    assert profile.acceleration(0.5) == 0.0 and profile.acceleration(3.0) == 0.0
    # ∫ v dt: 0.8 s at 20, a trapezoid (20 -> 34) over 1.2 s, then 1 s at 34.
    assert profile.distance(0.0, 3.0) == pytest.approx(16.0 + 1.2 * 27.0 + 34.0)
    t = np.linspace(0.3, 2.7, 200001)
    v = np.interp(t, profile.times, profile.speeds)
    assert profile.distance(0.3, 2.7) == pytest.approx(np.trapezoid(v, t), abs=1e-6)
    assert SpeedProfile((0.0,), (5.0,)).is_constant and not profile.is_constant


# ----------------------------------------------------------------------------- errors name the path


def _with(change) -> dict:
    data = copy.deepcopy(PAPER)
    change(data)
    return data


BAD_SCENARIOS = [
    (
        lambda d: d["vehicles"][2].update(lane="middle"),
        r"scenario\.vehicles\[2\]\.lane: expected a lane number 0\.\.1 or \"right\" / \"left\", got 'middle'",
    ),
    (lambda d: d["vehicles"][0].update(colour="red"), r"scenario\.vehicles\[0\]\.colour: unknown field"),
    (lambda d: d.update(weather="rain"), r"scenario\.weather: unknown field"),
    (lambda d: d["vehicles"][1].update(speed=-1.0), r"scenario\.vehicles\[1\]\.speed: must be >= 0"),
    (lambda d: d["vehicles"][1].update(speed=50.0), r"scenario\.vehicles\[1\]\.speed: must be <= 45"),
    (lambda d: d["ego"].update(speed=math.nan), r"scenario\.ego\.speed: expected a finite number"),
    (lambda d: d["vehicles"][0].update(x=math.nan), r"scenario\.vehicles\[0\]\.x: expected a finite number"),
    (lambda d: d["vehicles"][1].update(x="far"), r"scenario\.vehicles\[1\]\.x: expected a number"),
    (
        lambda d: d["vehicles"][2]["speed"][1].__setitem__(1, math.nan),
        r"scenario\.vehicles\[2\]\.speed\[1\]\[1\]",
    ),
    (
        lambda d: d["vehicles"][2]["speed"][2].__setitem__(0, 0.4),
        r"scenario\.vehicles\[2\]\.speed\[2\]\[0\]: profile times must be strictly increasing",
    ),
    (
        lambda d: d["vehicles"][2]["speed"][0].__setitem__(0, -1.0),
        r"scenario\.vehicles\[2\]\.speed\[0\]\[0\]",
    ),
    (lambda d: d["vehicles"][2].update(speed=[]), r"scenario\.vehicles\[2\]\.speed: a speed profile needs"),
    (
        lambda d: d["vehicles"][2].update(speed=[[0.0]]),
        r"scenario\.vehicles\[2\]\.speed\[0\]: expected a \[t, v\]",
    ),
    (lambda d: d.update(duration=0.0), r"scenario\.duration: must be > 0"),
    (lambda d: d.update(duration=-3.0), r"scenario\.duration: must be > 0"),
    (lambda d: d.update(duration=math.inf), r"scenario\.duration: expected a finite number"),
    (lambda d: d["vehicles"][0].update(behavior="aggressive"), r"scenario\.vehicles\[0\]\.behavior"),
    (lambda d: d["vehicles"][1].update(max_acceleration=2.0), r"scenario\.vehicles\[1\]\.max_acceleration"),
    (
        lambda d: d["ego"].update(lane="left"),
        r"scenario\.ego\.target_lane: the ego starts in lane 1, the leftmost",
    ),
    (lambda d: d["ego"].update(lane=2), r"scenario\.ego\.lane: expected a lane number 0\.\.1"),
    (
        lambda d: d.update(lanes_count=6),
        r"scenario\.lanes_count: expected a whole number of lanes 2\.\.5, got 6",
    ),
    (lambda d: d.update(lanes_count=3.0), r"scenario\.lanes_count: expected a whole number of lanes"),
    (
        lambda d: (d.update(lanes_count=4), d["ego"].update(lane=1, target_lane=3)),
        r"scenario\.ego\.target_lane: expected a lane next to the ego's lane 1 \(0 or 2\), got 3",
    ),
    (
        lambda d: d["vehicles"][2].update(lane_changes=[[1.0, 0], [2.0, 1]]),
        r"scenario\.vehicles\[2\]\.lane_changes\[1\]\[0\]: begins at 2\.0 s, before the change before it ends \(4\.0 s\)",
    ),
    (
        lambda d: (d.update(lanes_count=3), d["vehicles"][2].update(lane=0, lane_changes=[[1.0, 2]])),
        r"scenario\.vehicles\[2\]\.lane_changes\[0\]\[1\]: a lane change goes to a neighbouring lane of lane 0, got 2",
    ),
    (
        lambda d: d["vehicles"][2].update(lane_changes=[[1.0, 0, 0.5]]),
        r"scenario\.vehicles\[2\]\.lane_changes\[0\]\[2\]: must be >= 1\.0",
    ),
    (
        lambda d: d["vehicles"][0].update(behavior="mobil", lane_changes=[[1.0, 1]]),
        r"scenario\.vehicles\[0\]\.lane_changes: only an \"idm\" or \"profile\" vehicle has scripted lane changes",
    ),
    (
        lambda d: d["vehicles"][0].update(politeness=0.5),
        r"scenario\.vehicles\[0\]\.politeness: only a \"mobil\" vehicle",
    ),
    (
        lambda d: d["vehicles"][0].update(behavior="mobil", politeness=1.5),
        r"scenario\.vehicles\[0\]\.politeness: must be <= 1\.0, got 1\.5",
    ),
    (lambda d: d["ego"].pop("x"), r"scenario\.ego\.x: missing required field"),
    (lambda d: d.update(vehicles={}), r"scenario\.vehicles: expected a list"),
    (
        lambda d: d["vehicles"][1].update(lane="right", x=3.0),
        r"scenario\.vehicles\[1\]\.x: overlaps scenario\.ego",
    ),
    (
        lambda d: d["vehicles"][2].update(x=d["vehicles"][1]["x"] - 4.9),
        r"scenario\.vehicles\[2\]\.x: overlaps",
    ),
    (  # a 12 m truck reaches 8.5 m ahead of its centre and behind it: Ob's 5 m body is 6 m off
        lambda d: d["vehicles"][2].update(x=d["vehicles"][1]["x"] - 8.0, length=12.0),
        r"scenario\.vehicles\[2\]\.x: overlaps scenario\.vehicles\[1\] at t = 0 .*closer than 8\.5 m",
    ),
    (
        lambda d: d["vehicles"][0].update(length=0.0),
        r"scenario\.vehicles\[0\]\.length: must be > 0, got 0\.0",
    ),
    (lambda d: d["vehicles"][0].update(length=31.0), r"scenario\.vehicles\[0\]\.length: must be < 30\.0 m"),
    (
        lambda d: d["vehicles"][0].update(width=4.0),
        r"scenario\.vehicles\[0\]\.width: must be < 3\.8 m, got 4\.0",
    ),
    (lambda d: d["vehicles"][0].update(enter=-1.0), r"scenario\.vehicles\[0\]\.enter: must be >= 0\.0"),
    (
        lambda d: d["vehicles"][0].update(enter=3.0, exit=2.0),
        r"scenario\.vehicles\[0\]\.exit: must be after enter \(3\.0 s\), got 2\.0",
    ),
    (
        lambda d: (
            d["vehicles"][0].update(behavior="replay"),
            d["vehicles"][0].pop("x"),
            d["vehicles"][0].pop("speed"),
        ),
        r"scenario\.vehicles\[0\]\.trajectory: missing required field",
    ),
    (
        lambda d: d["vehicles"].append(
            {"lane": "left", "behavior": "replay", "trajectory": [[0.0, 50.0, 20.0]], "x": 1.0}
        ),
        r"scenario\.vehicles\[3\]\.x: unknown field",
    ),
    (
        lambda d: d["vehicles"].append(
            {"lane": "left", "behavior": "replay", "trajectory": [[1.0, 50.0, 20.0], [0.5, 60.0, 20.0]]}
        ),
        r"scenario\.vehicles\[3\]\.trajectory\[1\]\[0\]: sample times must be strictly increasing, got 0\.5 after 1\.0",
    ),
    (
        lambda d: d["vehicles"].append(
            {"lane": "left", "behavior": "replay", "trajectory": [[0.0, 50.0, 46.0], [1.0, 9.0, 9.0]]}
        ),
        r"scenario\.vehicles\[3\]\.trajectory\[0\]\[2\]: must be <= 45",
    ),
    (
        lambda d: d["vehicles"].append(
            {"lane": "left", "behavior": "replay", "trajectory": [[0.0, 50.0], [1.0, 60.0, 20.0]]}
        ),
        r"scenario\.vehicles\[3\]\.trajectory\[0\]: expected a \[t, x, v\] or \[t, x, v, y\] sample like the first, got \[0\.0, 50\.0\]",
    ),
    (
        lambda d: d["vehicles"].append(
            {
                "lane": "left",
                "behavior": "replay",
                "exit": 5.0,
                "trajectory": [[0.0, 50.0, 20.0], [1.0, 70.0, 20.0]],
            }
        ),
        r"scenario\.vehicles\[3\]\.trajectory: must cover the vehicle's time on the road, enter 0\.0 s to exit 5\.0 s",
    ),
    (
        lambda d: d.update(reference={"start": -1.0}),
        r"scenario\.reference\.start: must be >= 0\.0, got -1\.0",
    ),
    (lambda d: d.update(reference={"finish": 1.0}), r"scenario\.reference\.finish: unknown field"),
    (
        lambda d: d.update(reference={"goal_time": [3.0]}),
        r"scenario\.reference\.goal_time: expected \[earliest, latest\]",
    ),
]


@pytest.mark.parametrize("change, message", BAD_SCENARIOS)
def test_bad_scenario_names_the_path(change, message):
    with pytest.raises(ValueError, match=message):
        parse_scenario(_with(change))


def test_touching_vehicles_are_not_overlapping():
    data = _with(lambda d: d["vehicles"][1].update(lane="right", x=5.0))  # bumper to bumper
    assert parse_scenario(data).vehicles[1].x == 5.0


def test_recorded_vehicles_side_by_side_in_one_lane_do_not_overlap_and_one_may_go_on_past_its_recording():
    """Recorded lateral positions: two cars abreast in a wide lane are apart across; a replay
    vehicle with ``exit: null`` is on the road past its last sample (a recording's end)."""
    track = lambda y: [[0.0, 40.0, 10.0, y], [1.0, 50.0, 10.0, y]]  # noqa: E731
    data = {
        "lanes_count": 3,
        "ego": {"lane": 0, "x": 0.0, "speed": 10.0},
        "vehicles": [
            {"name": "A", "lane": 1, "behavior": "replay", "trajectory": track(2.9), "width": 1.8},
            {
                "name": "B",
                "lane": 1,
                "behavior": "replay",
                "trajectory": track(4.9),
                "width": 1.8,
                "exit": None,
            },
        ],
        "recording_end": 1.0,
    }
    scenario = parse_scenario(data)
    assert scenario.vehicles[0].exit == 1.0 and scenario.vehicles[1].exit == math.inf
    assert parse_scenario(scenario_to_dict(scenario)) == scenario
    data["vehicles"][1]["trajectory"] = track(4.6)  # 1.7 m apart across: their bodies overlap
    with pytest.raises(
        ValueError, match=r"scenario\.vehicles\[1\]\.x: overlaps scenario\.vehicles\[0\] at t = 0"
    ):
        parse_scenario(data)
    data["vehicles"][1].update(trajectory=track(4.9), exit=2.0)  # a given exit is within the recording
    with pytest.raises(ValueError, match=r"scenario\.vehicles\[1\]\.trajectory: must cover"):
        parse_scenario(data)


def test_scenario_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario_file(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"ego": {"x": 0.0,')
    with pytest.raises(ValueError, match=r"broken\.json.*not valid JSON"):
        load_scenario_file(broken)
    not_object = tmp_path / "list.json"
    not_object.write_text("[1, 2]")
    with pytest.raises(ValueError, match="scenario: expected an object"):
        load_scenario_file(not_object)
    bad_field = tmp_path / "bad.json"
    bad_field.write_text(json.dumps(_with(lambda d: d["vehicles"][0].update(lane="up"))))
    with pytest.raises(ValueError, match=r"scenario\.vehicles\[0\]\.lane"):
        load_scenario_file(bad_field)


# ----------------------------------------------------------------------------- generators


@pytest.mark.parametrize("setting", generators.two_lane_settings())
def test_random_scenarios_are_valid_and_seeded(setting):
    data = scenarios.random_scenario(np.random.default_rng(3), setting)
    again = scenarios.random_scenario(np.random.default_rng(3), setting)
    assert data == again
    scenario = parse_scenario(data, name=setting)
    density, surge, obstacle = setting.split("-")
    lanes = [v.lane for v in scenario.vehicles]
    assert lanes.count(1) >= 2, "a platoon in the target lane"
    obstacle_spec = scenario.vehicles[0]
    assert obstacle_spec.name == "Or" and obstacle_spec.lane == 0 and obstacle_spec.x > 0
    assert (obstacle_spec.initial_speed == 0.0) == (obstacle == "stopped")
    surging = [v for v in scenario.vehicles if not v.profile.is_constant]
    assert len(surging) == (0 if surge == "calm" else 1)
    low, high = generators.DENSITIES[density]
    left = sorted(v.x for v in scenario.vehicles if v.lane == 1)
    gaps = np.diff(left) - VEHICLE_LENGTH
    assert np.all(gaps >= low - 1e-9) and np.all(gaps <= high + 1e-9)


def test_random_scenarios_differ_between_seeds():
    a = scenarios.random_scenario(np.random.default_rng(0), "dense-sudden-slow")
    b = scenarios.random_scenario(np.random.default_rng(1), "dense-sudden-slow")
    assert a != b


def test_traffic_settings():
    names = scenarios.traffic_settings()
    assert len(names) == len(set(names)) == 26
    assert names[:18] == generators.two_lane_settings()  # the old ones first, in their order
    assert scenarios.validate_settings(None) == names
    assert scenarios.validate_settings("sparse-calm-slow") == ["sparse-calm-slow"]
    for name in names:
        assert scenarios.describe_setting(name)
    with pytest.raises(
        ValueError, match=r"traffic_settings\[1\]: unknown traffic setting 'dense-calm-parked'"
    ):
        scenarios.validate_settings(["dense-calm-slow", "dense-calm-parked"])
    with pytest.raises(ValueError, match="traffic_settings: unknown traffic setting"):
        scenarios.validate_settings("heavy")
    with pytest.raises(ValueError, match="traffic_settings: expected a setting name or a non-empty list"):
        scenarios.validate_settings([])


@pytest.mark.parametrize("seed", range(5))
def test_nominal_scenarios_have_constant_accelerations(seed):
    scenario = parse_scenario(scenarios.nominal_scenario(np.random.default_rng(seed)))
    for vehicle in scenario.vehicles:
        assert vehicle.behavior == "profile"
        p = vehicle.profile
        assert len(p.times) <= 2  # one linear piece: constant acceleration over the episode
        assert p.acceleration(0.0) == p.acceleration(scenario.duration / 2)
        assert min(p.speeds) >= (0.0 if vehicle.name == "Or" else 1.0)


@pytest.mark.parametrize("setting", multilane.multilane_settings())
def test_multilane_scenarios_are_valid_and_seeded(setting):
    road, density, traffic, obstacle = setting.split("-")
    for seed in range(6):
        data = scenarios.random_scenario(np.random.default_rng(seed), setting)
        assert data == scenarios.random_scenario(np.random.default_rng(seed), setting)
        scenario = parse_scenario(data, name=setting)
        assert (
            scenario.lanes_count == multilane.ROADS[road]
            and abs(scenario.target_lane - scenario.ego_lane) == 1
        )
        obstacle_spec = scenario.vehicles[0]
        assert obstacle_spec.name == "Or" and obstacle_spec.lane == scenario.ego_lane and obstacle_spec.x > 0
        assert (obstacle_spec.initial_speed == 0.0) == (obstacle == "stopped")
        others = scenario.vehicles[1:]
        assert all((v.behavior == "mobil") == (traffic == "mobil") for v in others if v.name != "C")
        assert {v.lane for v in others} == set(range(scenario.lanes_count))  # traffic in every lane
        cut_ins = [v for v in others if v.lane_changes]
        far = scenario.target_lane + scenario.direction
        if traffic == "cutin" and 0 <= far < scenario.lanes_count:
            assert (
                len(cut_ins) == 1
                and cut_ins[0].lane == far
                and cut_ins[0].lane_changes[0].lane == scenario.target_lane
            )
        else:
            assert not cut_ins
        low, high = generators.DENSITIES[density]
        target = sorted(v.x for v in others if v.lane == scenario.target_lane)
        assert np.all(np.diff(target) - VEHICLE_LENGTH >= low - 1e-9)


def test_multilane_scenarios_change_lanes_to_both_sides():
    directions = {
        parse_scenario(
            scenarios.random_scenario(np.random.default_rng(seed), "3lane-medium-cutin-stopped")
        ).direction
        for seed in range(20)
    }
    assert directions == {-1, 1}
