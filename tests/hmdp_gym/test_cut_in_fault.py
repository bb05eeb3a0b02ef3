"""Whose fault a collision is, through the env: a cut-in that hits an ego keeping its lane is the
cutter's; the same cut-in during the ego's own lane change, or a rear-end by the ego, the ego's."""

from __future__ import annotations

import gymnasium as gym
import pytest

import hmdp_gym
from hmdp_gym.hmdp import Mode

CUT_IN_START, CUT_IN_DURATION = 0.2, 1.5  # [s]


def _cut_in(ego_lane: int = 0) -> dict:
    """A profile car 2 m ahead of the ego in the lane beside it cuts into the ego's lane at the
    ego's speed: alongside, it hits the ego's side unless the ego gets away."""
    beside = ego_lane + 1
    return {
        "lanes_count": 3,
        "ego": {"lane": ego_lane, "target_lane": beside, "x": 0.0, "speed": 20.0},
        "vehicles": [
            {"name": "C", "lane": beside, "x": 2.0, "speed": 20.0, "behavior": "profile",
             "lane_changes": [[CUT_IN_START, ego_lane, CUT_IN_DURATION]]},
        ],
        "duration": 6.0,
    }  # fmt: skip


def _episode(scenario: dict, mode: Mode) -> tuple[dict, list[bool]]:
    """Hold ``mode`` until the episode ends: its metrics, and per decision whether the cutter was
    changing lanes."""
    env = gym.make(
        hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal", "emergency_braking": False}
    )
    try:
        env.reset(seed=0)
        changing = []
        for _ in range(100):
            _, _, terminated, truncated, info = env.step(int(mode))
            changing.append(bool(env.unwrapped.world.traffic.changing[0]))
            if terminated or truncated:
                return info["metrics"], changing
    finally:
        env.close()
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("mode", [Mode.CRUISE, Mode.BRAKING], ids=["cruise", "braking"])
@pytest.mark.parametrize("ego_lane", [0, 1])
def test_a_cut_in_that_hits_an_ego_keeping_its_lane_is_not_the_egos_fault(mode, ego_lane):
    """``collision_at_fault`` says whether the collision is the ego's (metrics.record_collision
    from World._at_fault): here the cutter's, as nuPlan counts a cut-in."""
    metrics, changing = _episode(_cut_in(ego_lane), mode)
    assert metrics["collision"] and metrics["collision_with"] == "C"
    assert CUT_IN_START < metrics["collision_time"] < CUT_IN_START + CUT_IN_DURATION and changing[-1]
    assert metrics["collision_at_fault"] is False
    assert metrics["collision_phase"] == "before-change"


def test_the_same_cut_in_while_the_ego_changes_lanes_is_the_egos_fault():
    """The ego heads for the lane the cutter leaves (a QLC): both change lanes, nuPlan counts it
    against the ego."""
    metrics, changing = _episode(_cut_in(), Mode.QLC)
    assert metrics["collision"] and metrics["collision_with"] == "C" and changing[-1]
    assert metrics["collision_at_fault"] is True
    assert metrics["collision_phase"] == "during-change"


def test_a_rear_end_by_the_ego_into_its_leader_is_the_egos_fault():
    scenario = {
        "ego": {"lane": 0, "x": 0.0, "speed": 20.0},
        "vehicles": [{"name": "Or", "lane": 0, "x": 30.0, "speed": 0.0, "behavior": "profile"}],
        "duration": 6.0,
    }
    metrics, changing = _episode(scenario, Mode.CRUISE)
    assert metrics["collision"] and metrics["collision_with"] == "Or" and not any(changing)
    assert metrics["collision_at_fault"] is True
    assert metrics["collision_phase"] == "before-change"


def test_a_rear_end_into_the_ego_by_its_follower_is_not_the_egos_fault():
    """The contrast to the ego's rear-end: hit from behind in its own lane."""
    scenario = {
        "ego": {"lane": 0, "x": 0.0, "speed": 10.0},
        "vehicles": [{"name": "Ob", "lane": 0, "x": -20.0, "speed": 25.0, "behavior": "profile"}],
        "duration": 6.0,
    }
    metrics, _ = _episode(scenario, Mode.CRUISE)
    assert metrics["collision"] and metrics["collision_with"] == "Ob"
    assert metrics["collision_at_fault"] is False
