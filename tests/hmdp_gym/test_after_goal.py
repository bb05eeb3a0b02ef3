"""What follows the goal (config ``after_goal``) and the collision details of ``info["metrics"]``."""

from __future__ import annotations

import gymnasium as gym
import pytest

import hmdp_gym
from hmdp_gym import hmdp
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode

DT = 0.1  # T_l [s]
LANE = 3.8  # [m]
CHANGE = [Mode.QLC] * 6 + [Mode.CRUISE] * 40  # a full lane change (2.4 s), then the goal: Recover at 2.8 s
# A slow scripted car ahead in the target lane: the ego reaches the goal 13 m behind it, closing at
# 15 m/s; stopping that needs 15² / (2·13) = 8.7 m/s², more than the ego's 8 m/s².
SLOW_LEADER = {
    "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
    "vehicles": [{"name": "Slow", "lane": "left", "x": 60.0, "speed": 10.0, "behavior": "profile"}],
    "duration": 15.0,
}
EMPTY = {"ego": {"lane": "right", "x": 0.0, "speed": 25.0}, "vehicles": [], "duration": 15.0}


def _run(scenario: dict, plan, **config):
    """Play ``plan`` (a mode per decision) until the episode ends; the env, every info, every reward.

    The low level's emergency brake is off: these scripted collisions must happen.
    """
    base = {"scenario": scenario, "low_level": "ideal", "record_low_level": True, "emergency_braking": False}
    env = gym.make(hmdp_gym.ENV_ID, config={**base, **config})
    _, info = env.reset(seed=0)
    infos, rewards = [info], []
    for mode in plan:
        _, reward, terminated, truncated, info = env.step(int(mode))
        infos.append(info)
        rewards.append(reward)
        if terminated or truncated:
            return env, infos, rewards, terminated
    raise AssertionError("the episode did not end")


def test_a_goal_reached_into_an_unavoidable_collision_fails_under_idm_and_succeeds_under_terminate():
    _, infos, rewards, terminated = _run(SLOW_LEADER, CHANGE, after_goal="terminate")
    metrics = infos[-1]["metrics"]
    assert terminated and metrics["success"] and not metrics["collision"]
    assert metrics["time_to_goal"] == pytest.approx(2.8) and metrics["after_goal_time"] == 0.0

    _, infos, rewards, terminated = _run(SLOW_LEADER, CHANGE, after_goal="idm")
    last, metrics = infos[-1], infos[-1]["metrics"]
    assert terminated and last["crashed"] and not last["success"]
    assert len(infos) - 1 == 7, "the window runs inside the goal's step"
    assert rewards[-1] == -hmdp.DEFAULT_COSTS["c1"] + -100.0  # the goal's cost and the collision reward
    assert not metrics["success"] and metrics["collision"] and metrics["time_to_goal"] == pytest.approx(2.8)
    assert (metrics["collision_with"], metrics["collision_phase"]) == ("Slow", "after-goal")
    window = [r for r in last["low_level"] if r["after_goal"]]
    assert window[-1]["time"] == metrics["collision_time"] == last["time"]
    assert metrics["after_goal_time"] == pytest.approx(metrics["collision_time"] - 2.8)
    # The ego brakes as its IDM says, bounded by its limit of 8 m/s², and still hits.
    accelerations = [r["ego"]["acceleration"] for r in window]
    assert min(accelerations) == pytest.approx(-8.0) and all(a >= -8.0 - 1e-9 for a in accelerations)
    assert metrics["after_goal_min_gap"] < 0.0 and metrics["after_goal_min_ttc"] == 0.0


@pytest.mark.parametrize("duration, expected", [(5.0, 5.0), (2.35, 2.4)])
def test_the_window_lasts_after_goal_duration_to_the_step(duration, expected):
    env, infos, _, terminated = _run(EMPTY, CHANGE, after_goal="idm", after_goal_duration=duration)
    last, metrics = infos[-1], infos[-1]["metrics"]
    assert terminated and last["success"] and metrics["success"]
    assert metrics["duration"] - metrics["time_to_goal"] == pytest.approx(expected, abs=1e-9)
    assert metrics["after_goal_time"] == pytest.approx(expected, abs=1e-9)
    window = [r for r in last["low_level"] if r["after_goal"]]
    assert len(window) == round(expected / DT) and len(last["low_level"]) == 4 + len(window)
    # On a free road the IDM keeps the speed the ego had at the goal: the goal's Cruise goes on.
    assert {r["ego"]["speed"] for r in window} == {25.0}
    assert all(r["ego"]["y"] == pytest.approx(LANE) for r in window)


def test_agent_mode_decides_to_the_duration_and_terminate_ends_at_the_goal():
    _, infos, _, terminated = _run(EMPTY, CHANGE, after_goal="agent")
    assert not terminated and infos[-1]["time"] == pytest.approx(15.2)  # ⌈15 s / 0.4 s⌉ decisions
    assert infos[-1]["metrics"]["after_goal_time"] == pytest.approx(15.2 - 2.8)
    assert not any(r["after_goal"] for info in infos[1:] for r in info["low_level"])
    _, infos, _, terminated = _run(EMPTY, CHANGE, after_goal="terminate")
    assert terminated and infos[-1]["time"] == pytest.approx(2.8) and len(infos[-1]["low_level"]) == 4


def test_videos_see_the_window_and_its_label():
    """The low-level callback (videos) runs through the window, whose frames say so."""
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": EMPTY, "low_level": "ideal"})
    labels: list[str] = []
    env.unwrapped.set_low_level_callback(lambda e: labels.append(e.snapshot().label))
    env.reset(seed=0)
    for mode in CHANGE:
        _, _, terminated, _, _ = env.step(int(mode))
        if terminated:
            break
    window = [label for label in labels if "post-goal window" in label]
    assert len(labels) == 28 + 50 and len(window) == 50 and labels[28:] == window


# ----------------------------------------------------------------------------- collision details
def _first_overlap(records: list[dict], name: str) -> float:
    """Time of the first low-level record where the ego's and ``name``'s bodies overlap along the road."""
    for r in records:
        if abs(r["vehicles"][name]["x"] - r["ego"]["x"]) < VEHICLE_LENGTH:
            return r["time"]
    raise AssertionError("no overlap")


def test_a_collision_before_the_change_names_the_obstacle():
    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
        "vehicles": [
            {"name": "Parked", "lane": "right", "x": 30.0, "speed": 0.0},
            {"name": "Far", "lane": "left", "x": 200.0, "speed": 25.0},
        ],
    }
    _, infos, _, terminated = _run(scenario, [Mode.CRUISE] * 10)
    metrics = infos[-1]["metrics"]
    records = [r for info in infos[1:] for r in info["low_level"]]
    assert terminated and (metrics["collision_with"], metrics["collision_phase"]) == (
        "Parked",
        "before-change",
    )
    # Bumpers meet at t = 1.0 s (25 m at 25 m/s); touching is not a collision, so the next step.
    assert metrics["collision_time"] == _first_overlap(records, "Parked") == pytest.approx(1.1)
    assert metrics["after_goal_time"] is None


def test_a_collision_during_the_change_names_the_car_alongside():
    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
        "vehicles": [
            {"name": "Alongside", "lane": "left", "x": 2.0, "speed": 25.0, "behavior": "profile"},
            {"name": "Ahead", "lane": "right", "x": 150.0, "speed": 25.0},
        ],
    }
    _, infos, _, terminated = _run(scenario, [Mode.QLC] * 6)
    metrics = infos[-1]["metrics"]
    records = [r for info in infos[1:] for r in info["low_level"]]
    assert terminated and (metrics["collision_with"], metrics["collision_phase"]) == (
        "Alongside",
        "during-change",
    )
    assert metrics["collision_time"] == records[-1]["time"] == infos[-1]["time"]
    # The collision comes once the ego's body (half width 1.25 m) reaches the other's (at 3.8 - 1.25 m).
    lats = [r["ego"]["y"] for r in records]
    assert lats[-1] + 1.25 > LANE - 1.25 and all(lat + 1.25 <= LANE - 1.25 + 0.05 for lat in lats[:-1])


def test_no_collision_leaves_the_details_empty():
    _, infos, _, _ = _run(EMPTY, CHANGE)
    metrics = infos[-1]["metrics"]
    assert (metrics["collision_time"], metrics["collision_with"], metrics["collision_phase"]) == (None,) * 3


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize("value", [True, False])
def test_the_old_key_names_the_new_one(value):
    with pytest.raises(ValueError, match=r"config\.terminate_on_goal: replaced by config\.after_goal"):
        gym.make(hmdp_gym.ENV_ID, config={"terminate_on_goal": value})


@pytest.mark.parametrize(
    "config, message",
    [
        ({"after_goal": "stop"}, r"config\.after_goal: expected one of \['idm', 'terminate', 'agent'\]"),
        ({"after_goal_duration": 0.0}, r"config\.after_goal_duration: must be > 0"),
        ({"after_goal_duration": "long"}, r"config\.after_goal_duration: expected a finite number"),
    ],
)
def test_bad_after_goal_values_are_named(config, message):
    with pytest.raises(ValueError, match=message):
        gym.make(hmdp_gym.ENV_ID, config=config)
