"""Per-episode metrics (README, The benchmark: metrics), computed once here for the env's ``info`` and the benchmark.

:class:`EpisodeMetrics` is fed every low-level step by the environment (true simulator state)
and every decision; :meth:`EpisodeMetrics.summary` returns a flat dict of JSON-able numbers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from hmdp_gym.roles import ROLES, role_slots

# RSS safe longitudinal distance (Shalev-Shwartz et al. 2017), same-direction traffic.
RSS_RESPONSE_TIME = 0.5  # ρ: response time of the rear vehicle [s]
RSS_ACCEL_MAX = 3.0  # a_accel,max: rear vehicle's worst acceleration during ρ [m/s²]
RSS_BRAKE_MIN = 4.0  # b_min: rear vehicle's guaranteed braking [m/s²]
RSS_BRAKE_MAX = 8.0  # b_max: front vehicle's hardest braking [m/s²]


@njit(cache=True)
def rss_safe_distance(v_rear: float, v_front: float) -> float:
    """RSS minimum safe gap [m] between a rear and a front vehicle in one lane, speeds [m/s]."""
    rho, a, b_min, b_max = RSS_RESPONSE_TIME, RSS_ACCEL_MAX, RSS_BRAKE_MIN, RSS_BRAKE_MAX
    w = v_rear + rho * a
    d = v_rear * rho + 0.5 * a * (rho * rho) + w * w / (2 * b_min) - v_front * v_front / (2 * b_max)
    return d if d > 0.0 else 0.0


def lanes_overlapped(lat: float, lane_width: float, vehicle_width: float) -> tuple[bool, bool]:
    """Which lanes (0 right, 1 left) the ego's body at lateral position ``lat`` overlaps [m]."""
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
    if changing or lanes_overlapped(lat, lane_width, vehicle_width)[1]:
        return "during-change"
    return "before-change"


class StepGeometry(NamedTuple):
    """What the per-step metrics need of the road and the ego."""

    lane_width: float
    """[m]"""
    ego_length: float
    """[m]"""
    ego_width: float
    """[m]"""
    dt: float
    """The low-level step [s]."""


ACCUMULATORS = np.dtype(
    [
        ("min_gap", np.float64, (3,)),
        ("min_gap_rear", np.float64),
        ("min_ttc", np.float64),
        ("rss_seconds", np.float64),
        ("after_goal_min_gap", np.float64),
        ("after_goal_min_ttc", np.float64),
        ("steps", np.float64),
        ("speed_sum", np.float64),
        ("max_jerk", np.float64),
        ("max_lateral_acceleration", np.float64),
        ("previous_acceleration", np.float64),
        ("previous_lat", np.float64),
        ("previous_lat_rate", np.float64),
    ],
    align=True,
)
"""The per-step accumulators of :class:`EpisodeMetrics`: the minimum gap to Or, Og, Ob [m]; the
minimum gap to the rear vehicle of the target lane during the change [m]; the minimum TTC [s]; the
time under the RSS distance [s]; the post-goal minimum gap [m] and TTC [s]; the steps driven by
the agent, the sum of its speeds [m/s], its largest jerk [m/s³] and lateral acceleration [m/s²];
its acceleration [m/s²], lat [m] and lateral speed [m/s] at the previous step."""


@njit(cache=True)
def _py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)``: the first unless the second is smaller (so ``min(0.0, -0.0)`` is 0.0)."""
    return b if b < a else a


@njit(cache=True)
def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)``: the first unless the second is larger."""
    return b if b > a else a


@njit(cache=True)
def _update_motion(ego, acc, dt, accumulators) -> None:
    """Jerk, lateral acceleration and mean speed of one step of the agent's own driving.

    :param ego: ``[x, lat, heading, speed]``; ``acc``: its acceleration [m/s²]; ``dt`` [s]
    :param accumulators: ``(1,)`` :data:`ACCUMULATORS`, updated
    """
    a = accumulators[0]
    lat, speed = ego[1], ego[3]
    a.steps += 1.0
    a.speed_sum += speed
    if a.steps >= 2.0:
        a.max_jerk = _py_max(a.max_jerk, abs(acc - a.previous_acceleration) / dt)
    a.previous_acceleration = acc
    if a.steps >= 2.0:
        lat_rate = (lat - a.previous_lat) / dt
        if a.steps >= 3.0:
            a.max_lateral_acceleration = _py_max(
                a.max_lateral_acceleration, abs(lat_rate - a.previous_lat_rate) / dt
            )
        a.previous_lat_rate = lat_rate
    a.previous_lat = lat


@njit(cache=True)
def _update_gaps(ego, others, lanes, lengths, slots, geometry, after_goal, accumulators) -> None:
    """Role gaps, the rear gap over the lane line, TTC and RSS of one step against ``others``.

    :param ego: ``[x, lat, heading, speed]``; ``others``: rows ``[x, lat, speed]`` ``(m, 3+)``;
        ``lanes``, ``lengths`` [m]: theirs ``(m,)``
    :param slots: the rows of Or, Og and Ob (:func:`hmdp_gym.roles.role_slots`; -1: none)
    :param geometry: :class:`StepGeometry`; ``after_goal``: the goal was reached
    :param accumulators: ``(1,)`` :data:`ACCUMULATORS`, updated
    """
    a = accumulators[0]
    lane_width, ego_length, ego_width, dt = geometry
    m = others.shape[0]
    dx, reach = np.empty(m), np.empty(m)
    for j in range(m):
        dx[j] = others[j, 0] - ego[0]
        reach[j] = 0.5 * ego_length + 0.5 * lengths[j]
    ego_lat, ego_speed = ego[1], ego[3]
    right = ego_lat - 0.5 * ego_width < 0.5 * lane_width
    left = ego_lat + 0.5 * ego_width > 0.5 * lane_width
    for role in range(3):
        j = slots[role]
        if j >= 0 and (right if role == 0 else left):
            a.min_gap[role] = _py_min(a.min_gap[role], abs(dx[j]) - reach[j])
    if left and ego_lat > 0.5 * ego_width:  # body over the lane line, not just touching
        rear = -1
        for j in range(m):
            if (
                lanes[j] == 1
                and dx[j] < 0
                and (rear < 0 or dx[j] > dx[rear] or (dx[j] == dx[rear] and reach[j] > reach[rear]))
            ):
                rear = j
        if rear >= 0:
            a.min_gap_rear = _py_min(a.min_gap_rear, -dx[rear] - reach[rear])
    mine, unsafe = False, False
    step_gap = step_ttc = math.inf
    for j in range(m):
        if not ((lanes[j] == 0 and right) or (lanes[j] == 1 and left)):
            continue
        mine = True
        d, v = dx[j], others[j, 2]
        gap = abs(d) - reach[j]
        step_gap = _py_min(step_gap, gap)
        if d >= 0:  # the ego is the rear vehicle
            closing, v_rear, v_front = ego_speed - v, ego_speed, v
        else:
            closing, v_rear, v_front = v - ego_speed, v, ego_speed
        if closing > 1e-9:
            step_ttc = _py_min(step_ttc, _py_max(gap, 0.0) / closing)
        unsafe = unsafe or gap < rss_safe_distance(v_rear, v_front)
    if mine:
        a.min_ttc = _py_min(a.min_ttc, step_ttc)
        if unsafe:
            a.rss_seconds += dt
        if after_goal:
            a.after_goal_min_gap = _py_min(a.after_goal_min_gap, step_gap)
            a.after_goal_min_ttc = _py_min(a.after_goal_min_ttc, step_ttc)


class EpisodeMetrics:
    """Accumulates one episode's metrics.

    The minimum gap to a role (Or, Og, Ob) counts only while the ego's body overlaps that role's
    lane: a vehicle alongside in the other lane is not a gap. After the goal (:meth:`record_goal`)
    the safety metrics go on and the post-goal minimum gap and TTC are also kept apart; the motion
    metrics (jerk, lateral acceleration, mean speed) describe the agent's driving, so they stop
    when the ego is handed to the IDM of the post-goal window (:meth:`start_window`). The
    per-step accumulators (:data:`ACCUMULATORS`) are updated by compiled kernels.

    :param lane_width: [m]
    :param vehicle_length: the ego's length [m]
    :param vehicle_width: the ego's width [m]
    :param dt: low-level step [s]
    """

    def __init__(self, lane_width: float, vehicle_length: float, vehicle_width: float, dt: float) -> None:
        self.dt = dt
        self._geometry = StepGeometry(
            float(lane_width), float(vehicle_length), float(vehicle_width), float(dt)
        )
        self.collision = False
        self.collision_at_fault = False
        self.collision_time: float | None = None
        self.collision_with: str | None = None
        self.collision_phase: str | None = None
        self.goal_time: float | None = None
        self.in_window = False
        self.success = False
        self.time_to_goal: float | None = None
        self.aborts = 0
        self.cost = 0.0
        self.time = 0.0
        self._accumulators = np.zeros(1, dtype=ACCUMULATORS)
        for never_observed in (
            "min_gap",
            "min_gap_rear",
            "min_ttc",
            "after_goal_min_gap",
            "after_goal_min_ttc",
        ):
            self._accumulators[never_observed] = math.inf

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
        :param others: ``(n, 3)`` rows ``[x, lat, speed]`` (more columns are ignored)
        :param lanes: ``(n,)`` lane of each vehicle
        :param lengths: ``(n,)`` length of each vehicle [m]
        """
        self.time = t
        ego = np.asarray(ego, dtype=float)
        if not self.in_window:
            _update_motion(ego, float(ego_acceleration), self.dt, self._accumulators)
        if len(others) == 0:
            return
        others = np.asarray(others, dtype=float)
        lanes = np.asarray(lanes, dtype=np.int64)
        lengths = np.asarray(lengths, dtype=float)
        slots = role_slots(others[:, 0], float(ego[0]), lanes)
        _update_gaps(
            ego, others, lanes, lengths, slots, self._geometry, self.goal_time is not None, self._accumulators
        )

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
        state = self._accumulators[0]

        def finite(value: float) -> float | None:
            return None if math.isinf(value) else value

        result = {
            "collision": self.collision,
            "collision_at_fault": self.collision_at_fault,
            "collision_time": None if self.collision_time is None else round(self.collision_time, 10),
            "collision_with": self.collision_with,
            "collision_phase": self.collision_phase,
            "success": self.success,
            "time_to_goal": self.time_to_goal,
            "aborts": self.aborts,
            "min_ttc": finite(float(state["min_ttc"])),
            "rss_seconds": round(float(state["rss_seconds"]), 10),
            "max_jerk": float(state["max_jerk"]),
            "max_lateral_acceleration": float(state["max_lateral_acceleration"]),
            "mean_speed": float(state["speed_sum"]) / max(int(state["steps"]), 1),
            "cost": float(self.cost),
            "min_gap_rear_during_change": finite(float(state["min_gap_rear"])),
            "duration": self.time,
            "after_goal_time": None if self.goal_time is None else round(self.time - self.goal_time, 10),
            "after_goal_min_gap": finite(float(state["after_goal_min_gap"])),
            "after_goal_min_ttc": finite(float(state["after_goal_min_ttc"])),
        }
        for k, role in enumerate(ROLES):
            result[f"min_gap_{role}"] = finite(float(state["min_gap"][k]))
        return result
