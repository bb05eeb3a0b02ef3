"""The Intelligent Driver Model (Treiber et al. 2000) with highway-env's ``IDMVehicle`` parameters.

One compiled function (numba, cached; callable from Python too) that the traffic, the ego's
post-goal window and the planners' worst-case driver all call. The acceleration exponent δ = 4
is written as two squarings, so the result does not depend on the C library's ``pow``.
"""

from __future__ import annotations

import math

from numba import njit

from hmdp_gym.numpy_rules import np_max, np_min

COMFORT_DECELERATION = 5.0
"""b, the comfortable deceleration of the desired gap [m/s²] (highway-env's ``COMFORT_ACC_MIN``)."""
BRAKE_LIMIT = 9.0
"""The traffic's hardest braking [m/s²] (physical limit; highway-env leaves the IDM unbounded)."""
JAM_DISTANCE = 5.0
"""s0, the bumper gap kept at standstill [m] (highway-env's ``DISTANCE_WANTED``)."""
TIME_HEADWAY = 1.5
"""T, the desired time headway [s] (highway-env's ``TIME_WANTED``)."""
MIN_DESIRED_SPEED = 1e-3
"""A desired speed below this is raised to it: the free-road term divides by it [m/s]."""
MIN_GAP = 1e-2
"""A gap below this is raised to it: the interaction term divides by it [m]."""


@njit(cache=True)
def desired_gap(speed, leader_speed, max_acceleration):
    """The IDM's desired bumper gap s* = s0 + vT + v(v - v_leader) / (2 sqrt(a_max b)) [m]."""
    v = np_max(speed, 0.0)
    denominator = 2.0 * math.sqrt(max_acceleration * COMFORT_DECELERATION)
    return JAM_DISTANCE + v * TIME_HEADWAY + v * (v - leader_speed) / denominator


@njit(cache=True)
def idm_acceleration(speed, desired_speed, gap, leader_speed, max_acceleration, brake_limit):
    """IDM acceleration [m/s²], bounded to [-brake_limit, max_acceleration].

    :param speed: [m/s] (a negative one counts as 0)
    :param desired_speed: v0 [m/s]
    :param gap: bumper-to-bumper gap to the leader [m] (inf: no leader, no interaction term)
    :param leader_speed: the leader's speed [m/s]
    :param max_acceleration: a_max [m/s²]; ``brake_limit`` > 0 [m/s²]
    """
    v = np_max(speed, 0.0)
    ratio = v / np_max(desired_speed, MIN_DESIRED_SPEED)
    acc = max_acceleration * (1.0 - (ratio * ratio) * (ratio * ratio))  # δ = 4
    interaction = desired_gap(v, leader_speed, max_acceleration) / np_max(gap, MIN_GAP)
    acc = acc - max_acceleration * (interaction * interaction)
    return np_min(np_max(acc, -brake_limit), max_acceleration)
