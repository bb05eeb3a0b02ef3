"""The ego under the worst case: the env's low level replayed on hypotheses, and the fallbacks.

The kernels of :mod:`agents.planning.fallback_kernels` step ego hypotheses on the T_l grid as the
env's low level executes their modes — Braking's stop rule and the emergency brake of every mode
(:mod:`hmdp_gym.braking`), the IDM car-follower of the post-goal window — against the vehicles
ahead at their worst (:class:`agents.planning.safety.WorstCase`).

Two fallbacks, each a policy over the HMDP's modes that f allows:

* ``"stop"``: abandon a lane change in progress (Return), recover once back, then brake to a
  standstill in the lane;
* ``"complete"``: finish a lane change in progress, then what follows the goal: the env's
  post-goal window (``after_goal="idm"``), the end of the episode (``"terminate"``), or braking
  to a standstill (``"agent"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.planning.abstract_model import ModelParameters
from hmdp_gym.constants import IDM_MAX_ACCELERATION, MAX_SPEED
from hmdp_gym.models import LEADER_MAX_DECELERATION, STOP_MARGIN

FALLBACKS = ("stop", "complete")


@dataclass(frozen=True)
class Ending:
    """The env's low level and what follows the goal: ``after_goal``, the window's length [s],
    de and the emergency limit [m/s²], whether every mode may brake in an emergency."""

    after_goal: str = "idm"
    window: float = 5.0
    de: float = -4.0
    emergency: float = -8.0
    emergency_braking: bool = True


def driver_constants(p: ModelParameters, ending: Ending) -> np.ndarray:
    """The constants the worst-case driver's kernels take (the layout of fallback_kernels' ``c``)."""
    return np.array(
        [
            p.lane_width,
            p.vehicle_width,
            p.dt,
            p.t_qlc,
            ending.de,
            ending.emergency,
            float(ending.emergency_braking),
            STOP_MARGIN,
            LEADER_MAX_DECELERATION,
            MAX_SPEED,
            *p.acceleration,
            IDM_MAX_ACCELERATION,
        ]
    )
