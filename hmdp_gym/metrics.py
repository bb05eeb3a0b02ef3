"""Per-episode metrics (README, The benchmark: metrics), computed once here for the env's ``info`` and the benchmark.

:class:`EpisodeMetrics` is fed every low-level step by the environment (true simulator state)
and every decision; :meth:`EpisodeMetrics.summary` returns a flat dict of JSON-able numbers.
"""

from __future__ import annotations

import math

import numpy as np

from hmdp_gym.roles import ROLE_LANES, ROLES, role_gaps

# RSS safe longitudinal distance (Shalev-Shwartz et al. 2017), same-direction traffic.
RSS_RESPONSE_TIME = 0.5  # ρ: response time of the rear vehicle [s]
RSS_ACCEL_MAX = 3.0  # a_accel,max: rear vehicle's worst acceleration during ρ [m/s²]
RSS_BRAKE_MIN = 4.0  # b_min: rear vehicle's guaranteed braking [m/s²]
RSS_BRAKE_MAX = 8.0  # b_max: front vehicle's hardest braking [m/s²]


def rss_safe_distance(v_rear: np.ndarray, v_front: np.ndarray) -> np.ndarray:
    """RSS minimum safe gap [m] between a rear and a front vehicle in one lane (elementwise)."""
    rho, a, b_min, b_max = RSS_RESPONSE_TIME, RSS_ACCEL_MAX, RSS_BRAKE_MIN, RSS_BRAKE_MAX
    d = v_rear * rho + 0.5 * a * rho**2 + (v_rear + rho * a) ** 2 / (2 * b_min) - v_front**2 / (2 * b_max)
    return np.maximum(d, 0.0)


def _rss_safe_distance_scalar(v_rear: float, v_front: float) -> float:
    """:func:`rss_safe_distance` for two floats, the same arithmetic in the same order [m]."""
    rho, a, b_min, b_max = RSS_RESPONSE_TIME, RSS_ACCEL_MAX, RSS_BRAKE_MIN, RSS_BRAKE_MAX
    w = v_rear + rho * a
    d = v_rear * rho + 0.5 * a * rho**2 + w * w / (2 * b_min) - v_front * v_front / (2 * b_max)
    return d if d > 0.0 else 0.0


def _lanes_overlapped(lat: float, lane_width: float, vehicle_width: float) -> tuple[bool, bool]:
    """:func:`lanes_overlapped` as a tuple of two bools (no array allocation)."""
    half = 0.5 * vehicle_width
    return (lat - half < 0.5 * lane_width, lat + half > 0.5 * lane_width)


COLLISION_PHASES = ("before-change", "during-change", "after-goal")
"""Phases of a collision (README, The benchmark: metrics), see :func:`collision_phase`."""


def collision_phase(
    goal_reached: bool, changing: bool, lat: float, lane_width: float, vehicle_width: float
) -> str:
    """The ego's phase at a collision: ``"after-goal"`` once the goal was reached; else
    ``"during-change"`` while a QLC or Return is in progress (``changing``) or the ego's body
    overlaps the target lane; else ``"before-change"``."""
    if goal_reached:
        return "after-goal"
    if changing or _lanes_overlapped(lat, lane_width, vehicle_width)[1]:
        return "during-change"
    return "before-change"


def lanes_overlapped(lat: float, lane_width: float, vehicle_width: float) -> np.ndarray:
    """Which lanes (0 right, 1 left) the ego's body overlaps laterally, bool shape ``(2,)``."""
    half = 0.5 * vehicle_width
    return np.array(
        [lat - half < 0.5 * lane_width, lat + half > 0.5 * lane_width],
        dtype=bool,
    )


class EpisodeMetrics:
    """Accumulates one episode's metrics.

    The minimum gap to a role (Or, Og, Ob) counts only while the ego's body overlaps that role's
    lane: a vehicle alongside in the other lane is not a gap. After the goal (:meth:`record_goal`)
    the safety metrics go on and the post-goal minimum gap and TTC are also kept apart; the motion
    metrics (jerk, lateral acceleration, mean speed) describe the agent's driving, so they stop
    when the ego is handed to the IDM of the post-goal window (:meth:`start_window`).

    :param lane_width: [m]
    :param vehicle_length: the ego's length [m]
    :param vehicle_width: the ego's width [m]
    :param dt: low-level step [s]
    """

    def __init__(self, lane_width: float, vehicle_length: float, vehicle_width: float, dt: float) -> None:
        self.lane_width = lane_width
        self.length = vehicle_length
        self.width = vehicle_width
        self.dt = dt
        self.collision = False
        self.collision_at_fault = False
        self.collision_time: float | None = None
        self.collision_with: str | None = None
        self.collision_phase: str | None = None
        self.goal_time: float | None = None
        self.after_goal_min_gap = math.inf
        self.after_goal_min_ttc = math.inf
        self.in_window = False
        self.success = False
        self.time_to_goal: float | None = None
        self.aborts = 0
        self.min_gap = {role: math.inf for role in ROLES}
        self.min_gap_rear_during_change = math.inf
        self.min_ttc = math.inf
        self.rss_seconds = 0.0
        self.max_jerk = 0.0
        self.max_lateral_acceleration = 0.0
        self.cost = 0.0
        self._speed_sum = 0.0
        self._steps = 0
        self._prev_acc: float | None = None
        self._prev_lat: float | None = None
        self._prev_lat_rate: float | None = None
        self.time = 0.0

    def update_low_level(
        self,
        t: float,
        ego: np.ndarray,
        ego_acceleration: float,
        others: np.ndarray,
        lanes: np.ndarray,
        lengths: np.ndarray,
    ) -> None:
        """One low-level step; gaps are bumper to bumper with each vehicle's length.

        :param ego: ``[x, lat, heading, speed]``
        :param others: ``(n, 3)`` rows ``[x, lat, speed]``
        :param lanes: ``(n,)`` lane of each vehicle
        :param lengths: ``(n,)`` length of each vehicle [m]
        """
        self.time = t
        after_goal = self.goal_time is not None
        if not self.in_window:
            self._steps += 1
            self._speed_sum += ego[3]
            self._update_motion(ego, ego_acceleration)
        if len(others) == 0:
            return
        # Plain loops over lists: with a dozen vehicles they beat numpy's per-call overhead.
        ego_x, ego_lat = float(ego[0]), float(ego[1])
        dx = [x - ego_x for x in others[:, 0].tolist()]
        lane_list = lanes.tolist() if isinstance(lanes, np.ndarray) else list(lanes)
        half = 0.5 * self.length
        reach = [half + 0.5 * length for length in np.asarray(lengths).tolist()]
        overlapped = _lanes_overlapped(ego_lat, self.lane_width, self.width)
        for role, gap in role_gaps(dx, lane_list, reach).items():
            if gap is not None and overlapped[ROLE_LANES[role]]:
                self.min_gap[role] = min(self.min_gap[role], gap)
        if overlapped[1] and ego_lat > 0.5 * self.width:  # body over the lane line, not just touching
            rear_left = [
                (d, r) for d, r, lane in zip(dx, reach, lane_list, strict=True) if lane == 1 and d < 0
            ]
            if rear_left:
                d, r = max(rear_left)
                self.min_gap_rear_during_change = min(self.min_gap_rear_during_change, -d - r)
        mine = [i for i, lane in enumerate(lane_list) if overlapped[lane]]
        if mine:
            speeds = others[:, 2].tolist()
            gap, ttc = self._update_ttc_rss_lists(
                [dx[i] for i in mine], [speeds[i] for i in mine], [reach[i] for i in mine], float(ego[3])
            )
            if after_goal:
                self.after_goal_min_gap = min(self.after_goal_min_gap, gap)
                self.after_goal_min_ttc = min(self.after_goal_min_ttc, ttc)

    def _update_motion(self, ego: np.ndarray, acc: float) -> None:
        if self._prev_acc is not None:
            self.max_jerk = max(self.max_jerk, abs(acc - self._prev_acc) / self.dt)
        self._prev_acc = acc
        if self._prev_lat is not None:
            lat_rate = (ego[1] - self._prev_lat) / self.dt
            if self._prev_lat_rate is not None:
                lat_acc = abs(lat_rate - self._prev_lat_rate) / self.dt
                self.max_lateral_acceleration = max(self.max_lateral_acceleration, lat_acc)
            self._prev_lat_rate = lat_rate
        self._prev_lat = ego[1]

    def _update_ttc_rss_lists(
        self, dx: list[float], speeds: list[float], reach: list[float], ego_speed: float
    ) -> tuple[float, float]:
        """TTC and RSS of one step over vehicles at ``dx`` [m] with ``speeds`` [m/s], touching the
        ego at centre distance ``reach`` [m]; returns the step's smallest bumper gap [m] and TTC [s]."""
        unsafe = False
        step_gap = step_ttc = math.inf
        for d, v, r in zip(dx, speeds, reach, strict=True):
            gap = abs(d) - r
            step_gap = min(step_gap, gap)
            if d >= 0:  # the ego is the rear vehicle
                closing, v_rear, v_front = ego_speed - v, ego_speed, v
            else:
                closing, v_rear, v_front = v - ego_speed, v, ego_speed
            if closing > 1e-9:
                step_ttc = min(step_ttc, max(gap, 0.0) / closing)
            unsafe = unsafe or gap < _rss_safe_distance_scalar(v_rear, v_front)
        self.min_ttc = min(self.min_ttc, step_ttc)
        if unsafe:
            self.rss_seconds += self.dt
        return step_gap, step_ttc

    def update_decision(self, mode_cost: float, abandoned: bool) -> None:
        """One decision period: its HMDP cost J and whether it was an Abandon."""
        self.cost += mode_cost
        self.aborts += int(abandoned)

    def record_goal(self, t: float) -> None:
        """The goal was reached at t [s]; later steps are after the goal."""
        if self.time_to_goal is None and not self.collision:
            self.time_to_goal = t
            self.success = True
            self.goal_time = t

    def start_window(self) -> None:
        """The ego is handed to the post-goal window's IDM: the motion metrics stop."""
        self.in_window = True

    def record_collision(self, at_fault: bool, t: float, partner: str, phase: str) -> None:
        """The ego collided at t [s] with the vehicle named ``partner``, in ``phase`` (COLLISION_PHASES)."""
        if not self.collision:
            self.collision_time, self.collision_with, self.collision_phase = t, partner, phase
        self.collision = True
        self.collision_at_fault = self.collision_at_fault or at_fault
        self.success = False

    def summary(self) -> dict[str, float | int | bool | None]:
        """Flat dict of the episode's metrics; infinities (never observed) become None."""

        def finite(value: float) -> float | None:
            return None if math.isinf(value) else float(value)

        result = {
            "collision": self.collision,
            "collision_at_fault": self.collision_at_fault,
            "collision_time": None if self.collision_time is None else round(self.collision_time, 10),
            "collision_with": self.collision_with,
            "collision_phase": self.collision_phase,
            "success": self.success,
            "time_to_goal": self.time_to_goal,
            "aborts": self.aborts,
            "min_ttc": finite(self.min_ttc),
            "rss_seconds": round(self.rss_seconds, 10),
            "max_jerk": float(self.max_jerk),
            "max_lateral_acceleration": float(self.max_lateral_acceleration),
            "mean_speed": float(self._speed_sum / max(self._steps, 1)),
            "cost": float(self.cost),
            "min_gap_rear_during_change": finite(self.min_gap_rear_during_change),
            "duration": self.time,
            "after_goal_time": None if self.goal_time is None else round(self.time - self.goal_time, 10),
            "after_goal_min_gap": finite(self.after_goal_min_gap),
            "after_goal_min_ttc": finite(self.after_goal_min_ttc),
        }
        for role in ROLES:
            result[f"min_gap_{role}"] = finite(self.min_gap[role])
        return result
