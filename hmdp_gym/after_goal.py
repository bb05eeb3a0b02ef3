"""The post-goal window (config ``after_goal="idm"``): the ego handed to an IDM car-follower.

When a step reaches the goal, the env goes on simulating ``after_goal_duration`` seconds inside
that step with the ego driven by :class:`EgoFollower` in the lane it holds: the Intelligent
Driver Model with highway-env's parameters (as :mod:`hmdp_gym.traffic` uses them), a_max
3 m/s², braking bounded by the ego's own limit (the MPC's lower acceleration bound, −8 m/s²),
towards the speed the ego had at the goal (on a free road the window continues the goal's mode,
Cruise at a = 0, unchanged). The ego keeps its lateral position; the other vehicles drive as
before and IDM drivers still react to it. A collision in the window is the agent's.
"""

from __future__ import annotations

import math

import numpy as np

from hmdp_gym.constants import IDM_MAX_ACCELERATION
from hmdp_gym.idm import idm_acceleration
from hmdp_gym.longitudinal import longitudinal_step


class EgoFollower:
    """The ego as an IDM car-follower in one lane.

    :param lane: the lane it follows in (0 right, 1 left)
    :param desired_speed: the IDM's desired speed [m/s]
    :param brake_limit: the hardest braking, > 0 [m/s²]
    :param length: the ego's length [m]
    """

    def __init__(self, lane: int, desired_speed: float, brake_limit: float, length: float) -> None:
        self.lane = lane
        self.desired_speed = desired_speed
        self.brake_limit = brake_limit
        self.length = length
        self.max_acceleration = IDM_MAX_ACCELERATION

    def acceleration(
        self, x: float, speed: float, others_x, others_speed, others_lane, others_length
    ) -> float:
        """IDM acceleration [m/s²] behind the nearest vehicle ahead in the lane (centre at or ahead).

        :param others_x, others_speed, others_lane, others_length: the other vehicles, shape ``(n,)``
        """
        gap, lead_speed = math.inf, 0.0
        for xj, vj, lane, length in zip(others_x, others_speed, others_lane, others_length, strict=True):
            if lane == self.lane and xj >= x:
                gap_j = xj - x - 0.5 * (self.length + length)
                if gap_j < gap:
                    gap, lead_speed = gap_j, vj
        return idm_acceleration(
            speed, self.desired_speed, gap, lead_speed, self.max_acceleration, self.brake_limit
        )

    def step(self, state: np.ndarray, acceleration: float, dt: float) -> tuple[np.ndarray, float]:
        """The ego state ``[x, lat, heading, speed]`` after ``dt`` at ``acceleration`` (exact double
        integrator with a standstill stop), lateral position held, heading along the lane; and the
        acceleration applied [m/s²]."""
        x1, v1, applied = longitudinal_step(float(state[0]), float(state[3]), acceleration, dt)
        return np.array([x1, float(state[1]), 0.0, v1]), applied


def window_steps(duration: float, dt: float) -> int:
    """Low-level steps of a window of ``duration`` [s]: rounded up to whole steps of ``dt`` [s]."""
    return max(math.ceil(duration / dt - 1e-9), 0)
