"""The ego under the worst case: the env's low level replayed on hypotheses, and the fallbacks.

:class:`WorstCaseDriver` steps ego hypotheses on the T_l grid as the env's low level executes
their modes — Braking's stop rule and the emergency brake of every mode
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

from agents.planning import fallback_kernels as kernels
from agents.planning.abstract_model import BRAKING, CRUISE, QLC, RETURN, EgoBatch, ModelParameters
from agents.planning.safety import WorstCase
from hmdp_gym.braking import LEADER_MAX_DECELERATION, STOP_MARGIN
from hmdp_gym.constants import IDM_MAX_ACCELERATION, MAX_SPEED
from hmdp_gym.traffic import IDM_DELTA, IDM_DISTANCE_WANTED, IDM_TIME_WANTED, idm_denominator

FALLBACKS = ("stop", "complete")
AFTER_GOAL = ("idm", "terminate", "agent")
IDM_DENOMINATOR = idm_denominator(IDM_MAX_ACCELERATION)


@dataclass(frozen=True)
class Ending:
    """The env's low level and what follows the goal: ``after_goal``, the window's length [s],
    de and the emergency limit [m/s²], whether every mode may brake in an emergency."""

    after_goal: str = "idm"
    window: float = 5.0
    de: float = -4.0
    emergency: float = -8.0
    emergency_braking: bool = True


@dataclass
class Run:
    """Ego positions on the grid after a start, ``(H, B)``, and how the hypotheses ended.

    ``active``: the step still matters (not past the post-goal window or the episode's end);
    ``at_rest``: stopped in a lane (followers must stop behind it); ``x_rest``, ``lane_rest``:
    where; ``modes[i]``: the mode of the i-th decision period, ``(P, B)``.
    """

    xs: np.ndarray
    lats: np.ndarray
    active: np.ndarray
    at_rest: np.ndarray
    x_rest: np.ndarray
    lane_rest: np.ndarray
    modes: np.ndarray


def stop_modes(batch: EgoBatch) -> np.ndarray:
    """The ``"stop"`` policy: abandon or finish the lateral motion, then brake to a standstill
    (batched; the paper planner's safe stop uses it, the kernels apply the same rule per step)."""
    complete = batch.lateral_complete()
    moving_laterally = ((batch.mode == QLC) | (batch.mode == RETURN)) & ~complete
    return np.where(
        moving_laterally,
        RETURN,
        np.where((batch.mode == QLC) | (batch.mode == RETURN), CRUISE, BRAKING),
    ).astype(np.int64)


class WorstCaseDriver:
    """Executes the modes of ego hypotheses on the grid as the env's low level would, the vehicles
    ahead at their worst.

    :param worst: the vehicles' bounds; ``p``: model parameters; ``ending``: the env's low level
    """

    def __init__(self, worst: WorstCase, p: ModelParameters, ending: Ending) -> None:
        self.worst, self.p, self.ending = worst, p, ending
        self._constants = np.array(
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
                IDM_DENOMINATOR,
                IDM_DISTANCE_WANTED,
                IDM_TIME_WANTED,
                IDM_DELTA,
            ]
        )

    def _state(self, batch: EgoBatch) -> tuple:
        """The batch's arrays as the kernels take them (changed in place)."""
        for name in ("x", "v", "m_start", "m_target", "m_elapsed", "m_duration"):
            setattr(batch, name, np.ascontiguousarray(getattr(batch, name), dtype=np.float64))
        for name in ("mode", "lane"):
            setattr(batch, name, np.ascontiguousarray(getattr(batch, name), dtype=np.int64))
        batch.m_active = np.ascontiguousarray(batch.m_active, dtype=np.bool_)
        return tuple(getattr(batch, name) for name in EgoBatch.FIELDS)

    def _vehicles(self) -> tuple:
        worst = self.worst
        return worst.low, worst.low_speed, worst.lane, worst.half_length, self._constants

    def period(self, batch: EgoBatch, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """One decision period of the current modes from grid index k0: x and lat per step, ``(n, B)``."""
        return kernels.drive_period(k0, self.p.substeps, *self._state(batch), *self._vehicles())

    def fallback(self, batch: EgoBatch, k0: int, policy: str) -> Run:
        """Run ``policy`` from a decision instant (grid index ``k0``) to its end; consumes the batch.

        It ends at rest (stopped in a lane after Braking), at the end of the post-goal window, at
        the goal under ``"terminate"``, or at the end of the grid.
        """
        xs, lats, active, rest, modes = kernels.drive_fallback(
            k0,
            self.worst.steps - k0,
            policy == "complete",
            AFTER_GOAL.index(self.ending.after_goal),
            int(round(self.ending.window / self.p.dt)),
            self.p.substeps,
            *self._state(batch),
            *self._vehicles(),
        )
        return Run(xs, lats, active, rest, batch.x.copy(), batch.lane.copy(), modes)
