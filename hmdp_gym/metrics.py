"""Per-episode metrics (README, The benchmark: metrics), computed once here for the env's ``info`` and the benchmark.

:class:`EpisodeMetrics` is fed every low-level step by the environment (true simulator state)
and every decision; :meth:`EpisodeMetrics.summary` returns a flat dict of JSON-able numbers.
"""

from __future__ import annotations

import math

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


# The per-step accumulators of EpisodeMetrics, entries of its state vector.
_MIN_GAP = 0  # 0, 1, 2: the minimum gap to Or, Og, Ob [m]
_REAR, _TTC, _RSS, _AFTER_GAP, _AFTER_TTC = 3, 4, 5, 6, 7  # [m, s, s, m, s]
_STEPS, _SPEED_SUM, _JERK, _LATERAL = 8, 9, 10, 11  # [-, m/s, m/s³, m/s²]
_PREVIOUS_ACC, _PREVIOUS_LAT, _PREVIOUS_LAT_RATE = 12, 13, 14  # [m/s², m, m/s]
_STATE_SIZE = 15


@njit(cache=True)
def _py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)``: the first unless the second is smaller (so ``min(0.0, -0.0)`` is 0.0)."""
    return b if b < a else a


@njit(cache=True)
def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)``: the first unless the second is larger."""
    return b if b > a else a


@njit(cache=True)
def _update_motion(ego, acc, dt, state) -> None:
    """Jerk, lateral acceleration and mean speed of one step of the agent's own driving."""
    state[_STEPS] += 1.0
    state[_SPEED_SUM] += ego[3]
    if state[_STEPS] >= 2.0:
        state[_JERK] = _py_max(state[_JERK], abs(acc - state[_PREVIOUS_ACC]) / dt)
    state[_PREVIOUS_ACC] = acc
    if state[_STEPS] >= 2.0:
        lat_rate = (ego[1] - state[_PREVIOUS_LAT]) / dt
        if state[_STEPS] >= 3.0:
            state[_LATERAL] = _py_max(state[_LATERAL], abs(lat_rate - state[_PREVIOUS_LAT_RATE]) / dt)
        state[_PREVIOUS_LAT_RATE] = lat_rate
    state[_PREVIOUS_LAT] = ego[1]


@njit(cache=True)
def _update_gaps(ego, others, lanes, lengths, slots, params, after_goal, state) -> None:
    """Role gaps, the rear gap over the lane line, TTC and RSS of one step against ``others``.

    :param slots: the rows of Or, Og and Ob (:func:`hmdp_gym.roles.role_slots`; -1: none)
    :param params: ``[lane width, ego length, ego width, dt]`` [m, m, m, s]
    """
    lane_width, ego_length, ego_width, dt = params[0], params[1], params[2], params[3]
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
            state[_MIN_GAP + role] = _py_min(state[_MIN_GAP + role], abs(dx[j]) - reach[j])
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
            state[_REAR] = _py_min(state[_REAR], -dx[rear] - reach[rear])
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
        state[_TTC] = _py_min(state[_TTC], step_ttc)
        if unsafe:
            state[_RSS] += dt
        if after_goal:
            state[_AFTER_GAP] = _py_min(state[_AFTER_GAP], step_gap)
            state[_AFTER_TTC] = _py_min(state[_AFTER_TTC], step_ttc)


class EpisodeMetrics:
    """Accumulates one episode's metrics.

    The minimum gap to a role (Or, Og, Ob) counts only while the ego's body overlaps that role's
    lane: a vehicle alongside in the other lane is not a gap. After the goal (:meth:`record_goal`)
    the safety metrics go on and the post-goal minimum gap and TTC are also kept apart; the motion
    metrics (jerk, lateral acceleration, mean speed) describe the agent's driving, so they stop
    when the ego is handed to the IDM of the post-goal window (:meth:`start_window`). The
    per-step accumulators live in one state vector updated by compiled kernels.

    :param lane_width: [m]
    :param vehicle_length: the ego's length [m]
    :param vehicle_width: the ego's width [m]
    :param dt: low-level step [s]
    """

    def __init__(self, lane_width: float, vehicle_length: float, vehicle_width: float, dt: float) -> None:
        self.dt = dt
        self._params = np.array([lane_width, vehicle_length, vehicle_width, dt])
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
        self._state = np.zeros(_STATE_SIZE)
        self._state[[_MIN_GAP, _MIN_GAP + 1, _MIN_GAP + 2, _REAR, _TTC, _AFTER_GAP, _AFTER_TTC]] = math.inf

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
            _update_motion(ego, float(ego_acceleration), self.dt, self._state)
        if len(others) == 0:
            return
        others = np.asarray(others, dtype=float)
        lanes = np.asarray(lanes, dtype=np.int64)
        lengths = np.asarray(lengths, dtype=float)
        slots = role_slots(others[:, 0], float(ego[0]), lanes)
        _update_gaps(
            ego, others, lanes, lengths, slots, self._params, self.goal_time is not None, self._state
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
        state = self._state.tolist()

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
            "min_ttc": finite(state[_TTC]),
            "rss_seconds": round(state[_RSS], 10),
            "max_jerk": state[_JERK],
            "max_lateral_acceleration": state[_LATERAL],
            "mean_speed": state[_SPEED_SUM] / max(int(state[_STEPS]), 1),
            "cost": float(self.cost),
            "min_gap_rear_during_change": finite(state[_REAR]),
            "duration": self.time,
            "after_goal_time": None if self.goal_time is None else round(self.time - self.goal_time, 10),
            "after_goal_min_gap": finite(state[_AFTER_GAP]),
            "after_goal_min_ttc": finite(state[_AFTER_TTC]),
        }
        for k, role in enumerate(ROLES):
            result[f"min_gap_{role}"] = finite(state[_MIN_GAP + k])
        return result
