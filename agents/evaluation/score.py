"""One closed-loop score per episode and per agent, in the style of nuPlan's closed-loop score (CLS).

nuPlan (Caesar et al. 2021; nuplan-devkit's ``closed_loop_*`` metric weights) multiplies the
weighted average of its scoring metrics by multiplier metrics that zero a failed episode. Here:

    score = at_fault_multiplier * progress_multiplier
            * (5 * progress + 5 * ttc_within_bound + 2 * comfortable) / 12

* ``at_fault_multiplier``: 0 after a collision the ego is at fault for (``collision_at_fault``),
  else 1 (nuPlan: ``no_ego_at_fault_collisions``; its 0.5 for objects does not arise here);
* ``progress`` in [0, 1]: :data:`EXPERT_TIME_TO_GOAL` / the episode's time to goal, capped at 1,
  and 0 without the goal; the "expert" is the quickest lane change the env allows (nuPlan:
  ``ego_progress_along_expert_route``, distance against the recorded expert's);
* ``progress_multiplier``: 0 if ``progress`` < 0.2 (nuPlan's ``ego_is_making_progress`` threshold),
  else 1;
* ``ttc_within_bound``: 1 if the episode's smallest TTC is at least 0.95 s or never defined
  (nuPlan's ``time_to_collision_within_bound``, ``least_min_ttc`` = 0.95 s), else 0;
* ``comfortable``: 1 if the largest |longitudinal jerk| is at most 4.13 m/s³ and the largest
  |lateral acceleration| at most 4.89 m/s² (nuPlan's ``ego_is_comfortable`` bounds), else 0.

Deviations from nuPlan: its drivable-area and driving-direction multipliers are always 1 on this
road and are left out, as is its speed-limit compliance (weight 4; the road has no speed limit),
so the weights 5, 5, 2 are normalised by 12; its comfort metric also bounds the longitudinal
acceleration (-4.05..2.40 m/s²), the yaw rate and acceleration, which the episode metrics do not
hold; the jerk here is the raw difference of 0.1 s steps (nuPlan filters it first), so a mode
change already exceeds 4.13 m/s³.
"""

from __future__ import annotations

import math

from hmdp_gym.config import env_defaults

WEIGHTS = {"progress": 5.0, "ttc_within_bound": 5.0, "comfortable": 2.0}
"""nuPlan's weights of the scoring metrics kept here."""
MIN_PROGRESS = 0.2  # [-]: nuPlan's ego_is_making_progress threshold
LEAST_MIN_TTC = 0.95  # [s]: nuPlan's time_to_collision_within_bound
MAX_ABS_JERK = 4.13  # [m/s³]: nuPlan's ego_is_comfortable, longitudinal jerk
MAX_ABS_LATERAL_ACCELERATION = 4.89  # [m/s²]: nuPlan's ego_is_comfortable


def expert_time_to_goal(t_qlc: float, policy_frequency: float) -> float:
    """The quickest time to goal [s]: a QLC initiated at t = 0 lasts ⌈t_qlc / T_h⌉ periods, and the
    goal (Cruise, lane change complete) is the period after."""
    period = 1.0 / policy_frequency
    return round(period * (math.ceil(t_qlc / period - 1e-9) + 1), 9)


_DEFAULTS = env_defaults()
EXPERT_TIME_TO_GOAL = expert_time_to_goal(_DEFAULTS["t_qlc"], _DEFAULTS["policy_frequency"])
"""[s]: 2.8 s under the default t_qlc = 2.4 s and T_h = 0.4 s."""


def episode_score(metrics: dict) -> float:
    """The score of one episode from its metrics (``info["metrics"]``), in [0, 1]."""
    at_fault = 0.0 if metrics["collision_at_fault"] else 1.0
    time_to_goal = metrics["time_to_goal"] if metrics["success"] else None
    progress = 0.0 if not time_to_goal else min(1.0, EXPERT_TIME_TO_GOAL / time_to_goal)
    making_progress = 1.0 if progress >= MIN_PROGRESS else 0.0
    ttc = metrics["min_ttc"]
    scores = {
        "progress": progress,
        "ttc_within_bound": 1.0 if ttc is None or ttc >= LEAST_MIN_TTC else 0.0,
        "comfortable": 1.0
        if metrics["max_jerk"] <= MAX_ABS_JERK
        and metrics["max_lateral_acceleration"] <= MAX_ABS_LATERAL_ACCELERATION
        else 0.0,
    }
    weighted = sum(WEIGHTS[key] * value for key, value in scores.items()) / sum(WEIGHTS.values())
    return at_fault * making_progress * weighted
