"""Roles (Or, Og, Ob) found from positions, and the per-episode metrics fed by the environment."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.metrics import EpisodeMetrics, rss_safe_distance
from hmdp_gym.roles import role_gaps, role_indices


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 1), st.integers(-6, 6).map(float), st.floats(3.0, 15.0)), max_size=10)
)
def test_roles_match_their_definition(cars):
    """Or / Og: nearest at or ahead in the right / left lane; Ob: nearest behind in the left lane;
    gaps bumper to bumper with each vehicle's own length."""
    lanes = np.array([lane for lane, _, _ in cars], dtype=np.int64)
    dx = np.array([x for _, x, _ in cars])
    reach = np.array([0.5 * (VEHICLE_LENGTH + length) for _, _, length in cars])
    found = role_indices(dx, lanes)
    assert list(found) == ["Or", "Og", "Ob"]
    for role, lane, ahead in (("Or", 0, True), ("Og", 1, True), ("Ob", 1, False)):
        candidates = [
            i for i, (car_lane, x, _) in enumerate(cars) if car_lane == lane and (x >= 0 if ahead else x < 0)
        ]
        if not candidates:
            assert found[role] is None
            continue
        best = min(abs(cars[i][1]) for i in candidates)
        assert found[role] == min(i for i in candidates if abs(cars[i][1]) == best)  # ties: lowest index
    gaps = role_gaps(dx, lanes, reach)
    for role, index in found.items():
        length = None if index is None else cars[index][2]
        assert gaps[role] == (None if index is None else abs(dx[index]) - 0.5 * (VEHICLE_LENGTH + length))
    assert role_indices(dx.tolist(), lanes.tolist()) == found  # lists work too


def test_rss_safe_distance_closed_form():
    # d = v_r ρ + ½ a ρ² + (v_r + ρ a)² / (2 b_min) - v_f² / (2 b_max), ρ 0.5, a 3, b_min 4, b_max 8
    assert rss_safe_distance(25.0, 20.0) == pytest.approx(12.5 + 0.375 + 26.5**2 / 8 - 400 / 16)
    assert rss_safe_distance(0.0, 40.0) == 0.0  # never negative


def _metrics() -> EpisodeMetrics:
    return EpisodeMetrics(lane_width=3.8, vehicle_length=VEHICLE_LENGTH, vehicle_width=2.5, dt=0.1)


def test_metrics_of_one_low_level_step():
    m = _metrics()
    ego = np.array([0.0, 0.0, 0.0, 25.0])
    # [x, lat, speed]: a slower car 30 m ahead in the ego's lane, a faster one 40 m behind in the left lane.
    others = np.array([[30.0, 0.0, 20.0], [-40.0, 3.8, 30.0], [60.0, 3.8, 10.0]])
    m.update_low_level(0.1, ego, 0.0, others, np.array([0, 1, 1]), np.full(3, VEHICLE_LENGTH))
    s = m.summary()
    assert s["min_ttc"] == pytest.approx(25.0 / 5.0)  # only the ego's lane: gap 25 m closing at 5 m/s
    assert s["min_gap_Or"] == pytest.approx(25.0)
    assert s["min_gap_Og"] is None and s["min_gap_Ob"] is None  # the ego's body is not over the left lane
    assert s["min_gap_rear_during_change"] is None
    assert s["rss_seconds"] == pytest.approx(0.1)  # 25 m < the RSS distance at 25 -> 20 m/s
    # Half over the lane line: the left lane counts now.
    m.update_low_level(
        0.2, np.array([2.5, 1.9, 0.1, 25.0]), 0.0, others, np.array([0, 1, 1]), np.full(3, 5.0)
    )
    s = m.summary()
    assert (
        s["min_gap_Ob"] == pytest.approx(42.5 - VEHICLE_LENGTH)
        and s["min_gap_rear_during_change"] == s["min_gap_Ob"]
    )
    assert s["min_gap_Og"] == pytest.approx(57.5 - VEHICLE_LENGTH)
    assert s["min_gap_Or"] == pytest.approx(27.5 - VEHICLE_LENGTH)
    assert s["min_ttc"] == pytest.approx(
        min((27.5 - VEHICLE_LENGTH) / 5.0, (42.5 - VEHICLE_LENGTH) / 5.0, (57.5 - VEHICLE_LENGTH) / 15.0)
    )
    assert s["mean_speed"] == pytest.approx(25.0) and s["duration"] == pytest.approx(0.2)
    assert s["max_lateral_acceleration"] == 0.0  # two samples of lat give one rate, no acceleration yet
