"""The nuPlan-style closed-loop score: its multipliers and weighted terms on hand-made episodes."""

from __future__ import annotations

import pytest

from agents.evaluation.columns import glossary
from agents.evaluation.score import EXPERT_TIME_TO_GOAL, episode_score, expert_time_to_goal
from agents.evaluation.statistics import summarise

CALM = {"collision": False, "collision_at_fault": False, "success": True, "time_to_goal": 2.8, "min_ttc": 3.0,
        "max_jerk": 0.0, "max_lateral_acceleration": 1.0}  # fmt: skip


@pytest.mark.parametrize(
    "change, score",
    [
        ({}, 1.0),
        ({"time_to_goal": 5.6}, (5 * 0.5 + 5 + 2) / 12),  # half the expert's progress
        ({"min_ttc": 0.5}, (5 + 0 + 2) / 12),  # below nuPlan's 0.95 s
        ({"min_ttc": None}, 1.0),  # never closing on anything
        ({"max_jerk": 40.0}, (5 + 5 + 0) / 12),  # not comfortable
        ({"max_lateral_acceleration": 5.0}, (5 + 5 + 0) / 12),
        ({"collision": True, "collision_at_fault": True, "success": False, "time_to_goal": None}, 0.0),
        ({"success": False, "time_to_goal": None}, 0.0),  # no progress
        ({"time_to_goal": 14.5}, 0.0),  # progress 2.8 / 14.5 < 0.2
        ({"time_to_goal": 13.9}, (5 * 2.8 / 13.9 + 5 + 2) / 12),
    ],
)
def test_the_score_multiplies_and_weighs_as_defined(change, score):
    assert episode_score({**CALM, **change}) == pytest.approx(score)


def test_a_collision_the_ego_is_not_at_fault_for_does_not_zero_it_by_itself():
    rear_ended_after_goal = {**CALM, "collision": True, "collision_at_fault": False}
    assert episode_score(rear_ended_after_goal) == pytest.approx(1.0)


def test_the_expert_is_the_quickest_lane_change_the_env_allows():
    assert EXPERT_TIME_TO_GOAL == 2.8 == expert_time_to_goal(2.4, 2.5)
    assert expert_time_to_goal(2.0, 2.5) == 2.4  # 5 periods of QLC, then the goal


def test_the_summary_and_the_glossary_carry_the_score():
    records = [{"key": f"a|random|s|{i}", "agent": "a", "suite": "random", "metrics": {**CALM, **extra, "aborts": 0,
                "min_gap_rear_during_change": None, "rss_seconds": 0.0, "mean_speed": 20.0, "cost": 10.0,
                "min_gap_Or": 10.0, "min_gap_Og": None, "min_gap_Ob": None}}
               for i, extra in enumerate([{}, {"success": False, "time_to_goal": None}])]  # fmt: skip
    (row,) = summarise(records)
    assert row["score_mean"] == pytest.approx(0.5)
    assert "nuPlan" in glossary()["score (nuPlan-style)"]
