"""The metrics' compiled per-step kernels give the bits of a plain Python version.

``ReferenceMetrics`` is ``EpisodeMetrics.update_low_level`` written with lists and Python's
``min`` / ``max``; drawn episodes of steps go through both and every summary entry must agree to
the last bit (signed zeros included).
"""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.metrics import EpisodeMetrics, rss_safe_distance
from hmdp_gym.roles import ROLE_LANES, ROLES, role_gaps

LANE_WIDTH, WIDTH, DT = 3.8, 2.5, 0.1


class ReferenceMetrics:
    """The per-step part of the old EpisodeMetrics, verbatim in its arithmetic."""

    def __init__(self) -> None:
        self.goal_time = None
        self.in_window = False
        self.min_gap = dict.fromkeys(ROLES, math.inf)
        self.min_gap_rear_during_change = self.min_ttc = math.inf
        self.after_goal_min_gap = self.after_goal_min_ttc = math.inf
        self.rss_seconds = self.max_jerk = self.max_lateral_acceleration = self._speed_sum = 0.0
        self._steps = 0
        self._prev_acc = self._prev_lat = self._prev_lat_rate = None

    def update(self, ego, acc, others, lanes, lengths) -> None:
        if not self.in_window:
            self._steps += 1
            self._speed_sum += ego[3]
            if self._prev_acc is not None:
                self.max_jerk = max(self.max_jerk, abs(acc - self._prev_acc) / DT)
            self._prev_acc = acc
            if self._prev_lat is not None:
                lat_rate = (ego[1] - self._prev_lat) / DT
                if self._prev_lat_rate is not None:
                    lat_acc = abs(lat_rate - self._prev_lat_rate) / DT
                    self.max_lateral_acceleration = max(self.max_lateral_acceleration, lat_acc)
                self._prev_lat_rate = lat_rate
            self._prev_lat = ego[1]
        if len(others) == 0:
            return
        ego_x, ego_lat = float(ego[0]), float(ego[1])
        dx = [x - ego_x for x in others[:, 0].tolist()]
        lane_list = lanes.tolist()
        reach = [0.5 * VEHICLE_LENGTH + 0.5 * length for length in lengths.tolist()]
        half = 0.5 * WIDTH
        overlapped = (ego_lat - half < 0.5 * LANE_WIDTH, ego_lat + half > 0.5 * LANE_WIDTH)
        for role, gap in role_gaps(dx, lane_list, reach).items():
            if gap is not None and overlapped[ROLE_LANES[role]]:
                self.min_gap[role] = min(self.min_gap[role], gap)
        if overlapped[1] and ego_lat > 0.5 * WIDTH:
            rear_left = [
                (d, r) for d, r, lane in zip(dx, reach, lane_list, strict=True) if lane == 1 and d < 0
            ]
            if rear_left:
                d, r = max(rear_left)
                self.min_gap_rear_during_change = min(self.min_gap_rear_during_change, -d - r)
        mine = [i for i, lane in enumerate(lane_list) if overlapped[lane]]
        if mine:
            unsafe, step_gap, step_ttc, ego_speed = False, math.inf, math.inf, float(ego[3])
            for i in mine:
                d, v, r = dx[i], others[i, 2].item(), reach[i]
                gap = abs(d) - r
                step_gap = min(step_gap, gap)
                closing, v_rear, v_front = (
                    (ego_speed - v, ego_speed, v) if d >= 0 else (v - ego_speed, v, ego_speed)
                )
                if closing > 1e-9:
                    step_ttc = min(step_ttc, max(gap, 0.0) / closing)
                unsafe = unsafe or gap < rss_safe_distance(v_rear, v_front)
            self.min_ttc = min(self.min_ttc, step_ttc)
            if unsafe:
                self.rss_seconds += DT
            if self.goal_time is not None:
                self.after_goal_min_gap = min(self.after_goal_min_gap, step_gap)
                self.after_goal_min_ttc = min(self.after_goal_min_ttc, step_ttc)

    def summary(self) -> dict:
        def finite(value):
            return None if math.isinf(value) else float(value)

        result = {
            "min_ttc": finite(self.min_ttc),
            "rss_seconds": round(self.rss_seconds, 10),
            "max_jerk": float(self.max_jerk),
            "max_lateral_acceleration": float(self.max_lateral_acceleration),
            "mean_speed": float(self._speed_sum / max(self._steps, 1)),
            "min_gap_rear_during_change": finite(self.min_gap_rear_during_change),
            "after_goal_min_gap": finite(self.after_goal_min_gap),
            "after_goal_min_ttc": finite(self.after_goal_min_ttc),
        }
        for role in ROLES:
            result[f"min_gap_{role}"] = finite(self.min_gap[role])
        return result


step = st.tuples(
    st.tuples(st.floats(-5.0, 5.0), st.one_of(st.floats(-1.0, 4.8), st.sampled_from([0.0, 1.25, 1.9, 3.8]))),
    st.one_of(st.floats(-8.0, 6.0), st.sampled_from([0.0, -4.0])),
    st.lists(
        st.tuples(
            st.one_of(st.floats(-60.0, 60.0), st.integers(-6, 6).map(lambda k: k * 5.0)),
            st.sampled_from([0, 1]),
            st.one_of(st.floats(0.0, 40.0), st.sampled_from([0.0, 20.0])),
            st.sampled_from([5.0, 10.0]),
        ),
        max_size=8,
    ),
    st.booleans(),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(step, min_size=1, max_size=12), st.integers(0, 12), st.integers(0, 12))
def test_metrics_kernels_match_the_python_loops(steps, goal_at, window_at):
    fast = EpisodeMetrics(LANE_WIDTH, VEHICLE_LENGTH, WIDTH, DT)
    slow = ReferenceMetrics()
    for k, ((x, lat), acc, cars, _) in enumerate(steps):
        if k == goal_at:
            fast.record_goal(k * DT)
            slow.goal_time = k * DT
        if k == window_at:
            fast.start_window()
            slow.in_window = True
        ego = np.array([x, lat, 0.0, 20.0])
        others = np.array([[cx, lane * LANE_WIDTH, v] for cx, lane, v, _ in cars]).reshape(-1, 3)
        lanes = np.array([lane for _, lane, _, _ in cars], dtype=np.int64)
        lengths = np.array([length for *_, length in cars])
        fast.update_low_level((k + 1) * DT, ego, acc, others, lanes, lengths)
        slow.update(ego, acc, others, lanes, lengths)
    got = fast.summary()
    expected = slow.summary()
    assert json.dumps({key: got[key] for key in expected}) == json.dumps(expected)  # reprs: every bit
