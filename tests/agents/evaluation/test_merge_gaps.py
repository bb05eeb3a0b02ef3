"""The gap envelope of hmdp-mpc-safe (agents/evaluation/merge_gaps.py): the gaps it reports are the
edge of what the planner and the shield accept, and what an assumption costs shows in them."""

from __future__ import annotations

import pytest

from agents.evaluation.merge_gaps import accepted, envelope, smallest_gap
from hmdp_gym.constants import VEHICLE_LENGTH


@pytest.mark.parametrize("decider", ["planner", "shield"])
def test_the_smallest_gap_is_the_edge_of_acceptance(decider):
    """Accepted at the gap found, refused a tolerance below it."""
    gap = smallest_gap(20.0, "both", decider, tolerance=1.0)
    side = 0.5 * (gap - VEHICLE_LENGTH)
    assert accepted(20.0, side, side, decider)
    assert not accepted(20.0, side - 0.5, side - 0.5, decider)


def test_a_larger_acceleration_surprise_asks_for_a_larger_gap():
    """Followers that may accelerate harder before they react need more room behind the ego."""
    default = smallest_gap(20.0, "both", tolerance=1.0)
    symmetric = smallest_gap(20.0, "both", assumptions={"acceleration_surprise": 5.0}, tolerance=1.0)
    assert symmetric > default + 2.0


def test_the_shield_completes_where_the_planner_begins():
    """The planner begins a lane change only where its whole horizon keeps a verified fallback, the
    shield lets one through as long as each step does: it accepts no larger gap."""
    assert smallest_gap(25.0, "both", "shield", tolerance=1.0) <= smallest_gap(25.0, "both", tolerance=1.0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speeds": [0.5]}, "speeds[0]"),
        ({"speeds": [20.0, 50.0]}, "speeds[1]"),
        ({"speeds": []}, "speeds"),
        ({"speeds": [20.0], "decider": "oracle"}, "decider"),
        ({"speeds": [20.0], "assumptions": {"surprise": -1.0}}, "assumptions.surprise"),
        ({"speeds": [20.0], "assumptions": {"hurry": 1.0}}, "assumptions.hurry"),
        ({"speeds": [20.0], "tolerance": 0.0}, "tolerance"),
        ({"speeds": [20.0], "low_level": "pid"}, "low_level"),
    ],
)
def test_bad_input_is_named_before_any_work(kwargs, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        envelope(**kwargs)
