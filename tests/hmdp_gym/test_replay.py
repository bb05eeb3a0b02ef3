"""Recorded vehicles: "log" and "reactive" replay, lane entry and exit, and vehicles of their own size."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym import observation
from hmdp_gym.hmdp import Mode

DT = 0.1  # T_l [s]
# A recorded car 12 m behind the ego in the target lane, 2 m/s faster and speeding up: positions
# that are not the integral of the speeds (a recording is what it is), sampled every T_l.
TIMES = np.round(np.arange(0.0, 8.01, DT), 10)
REAR_X = -12.0 + 27.0 * TIMES + 0.4 * TIMES**2
REAR_V = 27.0 + 0.75 * TIMES
REAR = {
    "name": "Rec",
    "lane": "left",
    "behavior": "replay",
    "trajectory": [[float(t), float(x), float(v)] for t, x, v in zip(TIMES, REAR_X, REAR_V, strict=True)],
}
SCENARIO = {"ego": {"x": 0.0, "speed": 25.0}, "vehicles": [REAR], "duration": 8.0}


def _records(scenario: dict, plan, **config) -> tuple[list[dict], dict]:
    """Every low-level record of ``plan`` (one mode per decision) and the last info."""
    env = gym.make(
        hmdp_gym.ENV_ID,
        config={"scenario": scenario, "low_level": "ideal", "record_low_level": True, **config},
    )
    env.reset(seed=0)
    records = []
    for mode in plan:
        _, _, terminated, truncated, info = env.step(int(mode))
        records += info["low_level"]
        if terminated or truncated:
            break
    env.close()
    return records, info


def test_a_log_vehicle_follows_its_recording_whatever_the_ego_does():
    records, info = _records(SCENARIO, [Mode.QLC] * 10, replay="log")
    for r in records:
        assert r["vehicles"]["Rec"]["x"] == pytest.approx(np.interp(r["time"], TIMES, REAR_X), abs=1e-9)
        assert r["vehicles"]["Rec"]["speed"] == pytest.approx(np.interp(r["time"], TIMES, REAR_V), abs=1e-9)
    # It drives into the ego that changed lanes in front of it: not the ego's fault.
    metrics = info["metrics"]
    assert metrics["collision"] and metrics["collision_with"] == "Rec" and not metrics["collision_at_fault"]


def test_a_reactive_vehicle_switches_to_idm_when_the_ego_cuts_in_front():
    records, info = _records(SCENARIO, [Mode.QLC] * 6 + [Mode.CRUISE] * 12)
    half_body, line = 2.5 / 2, 3.8 / 2
    # The traffic reacts to the ego's state at the start of each step: the previous record's.
    lats = [0.0] + [r["ego"]["y"] for r in records[:-1]]
    first = next(k for k, lat in enumerate(lats) if lat + half_body > line)
    for r in records[:first]:
        assert r["vehicles"]["Rec"]["x"] == pytest.approx(np.interp(r["time"], TIMES, REAR_X), abs=1e-9)
    speeds = [r["vehicles"]["Rec"]["speed"] for r in records]
    recorded = np.interp([r["time"] for r in records], TIMES, REAR_V)
    assert speeds[first] < recorded[first] - 0.5, "from the cut-in on it brakes for the ego (IDM)"
    assert not info["crashed"] and info["success"]


def test_a_reactive_vehicle_behind_a_switched_one_leaves_its_recording_too():
    follower = {
        **REAR,
        "name": "Behind",
        "trajectory": [[t, x - 14.0, v] for t, x, v in REAR["trajectory"]],
    }
    records, info = _records({**SCENARIO, "vehicles": [REAR, follower]}, [Mode.QLC] * 6 + [Mode.CRUISE] * 12)
    times = [r["time"] for r in records]
    off_log = [
        abs(r["vehicles"]["Behind"]["x"] - np.interp(r["time"], TIMES, REAR_X - 14.0)) > 1e-6 for r in records
    ]
    assert any(off_log) and not info["crashed"]
    assert min(r["vehicles"]["Rec"]["x"] - r["vehicles"]["Behind"]["x"] for r in records) > 5.0, times[-1]


def test_vehicles_exist_only_between_entering_and_leaving_their_lane():
    scenario = {
        "ego": {"x": 0.0, "speed": 20.0},
        "vehicles": [
            {"name": "Late", "lane": "left", "x": 40.0, "speed": 20.0, "enter": 1.0, "exit": 2.0},
            {"name": "Always", "lane": "right", "x": 100.0, "speed": 20.0},
        ],
    }
    env = gym.make(
        hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal", "record_low_level": True}
    )
    obs, _ = env.reset(seed=0)
    assert len(observation.decode(obs).dx) == 1
    seen = {}
    for _ in range(8):
        obs, _, _, _, info = env.step(int(Mode.CRUISE))
        for r in info["low_level"]:
            seen[round(r["time"], 1)] = set(r["vehicles"])
    assert all(names == {"Always"} for t, names in seen.items() if t < 1.0 or t >= 2.0)
    assert all(names == {"Always", "Late"} for t, names in seen.items() if 1.0 <= t < 2.0)
    env.close()
    # It enters where its x says, at the speed its profile has then.
    records, _ = _records(scenario, [Mode.CRUISE] * 4)
    late = next(r for r in records if "Late" in r["vehicles"])
    assert late["time"] == pytest.approx(1.0) and late["vehicles"]["Late"]["x"] == pytest.approx(40.0)


def test_vehicle_sizes_set_gaps_and_collisions():
    def run(length: float) -> tuple[list[dict], dict]:
        truck = {
            "name": "Truck",
            "lane": "right",
            "x": 60.0,
            "speed": 0.0,
            "behavior": "profile",
            "length": length,
        }
        scenario = {"ego": {"x": 0.0, "speed": 20.0}, "vehicles": [truck]}
        return _records(scenario, [Mode.CRUISE] * 10, emergency_braking=False)  # the crash must happen

    _, car_info = run(5.0)
    _, truck_info = run(15.0)
    # Bumpers meet once the centres are (5 + L) / 2 apart: at 2.75 s for the car, 2.5 s for the 15 m
    # truck (5 m nearer at 20 m/s); touching is not a collision, so the step after.
    assert car_info["metrics"]["collision_time"] == pytest.approx(2.8)
    assert truck_info["metrics"]["collision_time"] == pytest.approx(2.6)
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": {"ego": {"x": 0.0, "speed": 20.0}, "vehicles": [
        {"name": "Truck", "lane": "right", "x": 60.0, "speed": 0.0, "behavior": "profile", "length": 15.0}]},
        "low_level": "ideal", "emergency_braking": False})  # fmt: skip
    env.reset(seed=0)
    obs, _, _, _, info = env.step(int(Mode.CRUISE))
    assert info["gaps"]["Or"] == pytest.approx(60.0 - 20.0 * 0.4 - 10.0)  # bumper to bumper: (5 + 15) / 2
    assert observation.decode(obs).others_length.tolist() == [15.0]  # observed, for the planners
    env.close()
