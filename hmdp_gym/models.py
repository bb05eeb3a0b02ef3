"""The world's models, as the planners and other decision makers may use them.

Each is one compiled function (numba; callable from Python and from other kernels) that the env
runs too, so a planner's prediction of the ego and of the drivers around it is the env's own
arithmetic:

* :func:`~hmdp_gym.idm.idm_acceleration`: the Intelligent Driver Model of the traffic and of the
  ego's post-goal window;
* :func:`~hmdp_gym.braking.braking_acceleration` and
  :func:`~hmdp_gym.braking.emergency_acceleration`: the low level's Braking and emergency brake;
* :func:`~hmdp_gym.longitudinal.longitudinal_step`: the ideal longitudinal execution of a mode;
* :func:`~hmdp_gym.bicycle.bicycle_step`: the kinematic bicycle model the MPC low level drives;
* :func:`~hmdp_gym.lateral.quintic`, :func:`~hmdp_gym.lateral.lateral_position`,
  :func:`~hmdp_gym.lateral.manoeuvre_duration`, :func:`~hmdp_gym.lateral.manoeuvre_time`: the
  lane change's lateral path and its timing.

A package whose own compiled kernels call these keeps numba's caches consistent with
:func:`~hmdp_gym.kernel_cache.drop_stale_caches_of`.
"""

from __future__ import annotations

from hmdp_gym.bicycle import bicycle_step
from hmdp_gym.braking import (
    LEADER_MAX_DECELERATION,
    STOP_MARGIN,
    braking_acceleration,
    emergency_acceleration,
)
from hmdp_gym.idm import idm_acceleration
from hmdp_gym.kernel_cache import drop_stale_caches_of
from hmdp_gym.lateral import lateral_position, manoeuvre_duration, manoeuvre_time, quintic
from hmdp_gym.longitudinal import longitudinal_step

__all__ = [
    "LEADER_MAX_DECELERATION",
    "STOP_MARGIN",
    "bicycle_step",
    "braking_acceleration",
    "drop_stale_caches_of",
    "emergency_acceleration",
    "idm_acceleration",
    "lateral_position",
    "longitudinal_step",
    "manoeuvre_duration",
    "manoeuvre_time",
    "quintic",
]
