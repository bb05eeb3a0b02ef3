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
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from agents.planning.abstract_model import ModelParameters
from hmdp_gym.constants import IDM_MAX_ACCELERATION

FALLBACKS = ("stop", "complete")


class AfterGoal(IntEnum):
    """What follows the goal, as the kernels take it: the value is its index in
    :data:`hmdp_gym.settings.AFTER_GOAL`."""

    IDM = 0
    """The env's post-goal window: the ego handed to an IDM car-follower."""
    TERMINATE = 1
    """The episode ends."""
    AGENT = 2
    """The agent drives on."""


@dataclass(frozen=True)
class Ending:
    """The env's low level and what follows the goal: ``after_goal``, the window's length [s],
    de and the emergency limit [m/s²], whether every mode may brake in an emergency, and the low
    level (``"mpc"`` or ``"ideal"``)."""

    after_goal: str = "idm"
    window: float = 5.0
    de: float = -4.0
    emergency: float = -8.0
    emergency_braking: bool = True
    low_level: str = "mpc"


class LowLevelModel(NamedTuple):
    """The env's low level as the kernels of :mod:`agents.planning.fallback_kernels` replay it
    (:func:`low_level_model`)."""

    lane_width: float
    """[m]"""
    vehicle_width: float
    """The ego's width [m]."""
    dt: float
    """T_l [s]."""
    t_qlc: float
    """Duration of a full lane change [s]."""
    de: float
    """Braking's deceleration [m/s²] (< 0)."""
    emergency_deceleration: float
    """The ego's hardest braking [m/s²] (< 0)."""
    emergency_braking: bool
    """Every mode may brake in an emergency."""
    acceleration: np.ndarray
    """Longitudinal acceleration per mode [m/s²] ``(5,)``."""
    idm_max_acceleration: float
    """The post-goal window's IDM a_max [m/s²]."""
    tracking_lateral: float
    """The low level's lateral tracking error bound [m] (0 for the ideal low level)."""


def low_level_model(p: ModelParameters, ending: Ending, tracking_lateral: float = 0.0) -> LowLevelModel:
    """The env's low level of these model parameters and this ending, as the kernels take it
    (``tracking_lateral`` [m]: its lateral tracking error bound)."""
    return LowLevelModel(
        lane_width=p.lane_width,
        vehicle_width=p.vehicle_width,
        dt=p.dt,
        t_qlc=p.t_qlc,
        de=float(ending.de),
        emergency_deceleration=float(ending.emergency),
        emergency_braking=bool(ending.emergency_braking),
        acceleration=np.array(p.acceleration),
        idm_max_acceleration=IDM_MAX_ACCELERATION,
        tracking_lateral=float(tracking_lateral),
    )
