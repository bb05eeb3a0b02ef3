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

from agents.planning.abstract_model import BRAKING, CRUISE, QLC, RETURN, EgoBatch, ModelParameters
from agents.planning.safety import WorstCase
from hmdp_gym.braking import braking_acceleration, emergency_acceleration
from hmdp_gym.constants import ELAPSED_DECIMALS, IDM_MAX_ACCELERATION
from hmdp_gym.ego import longitudinal_step
from hmdp_gym.traffic import idm_acceleration, idm_denominator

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
    """The ``"stop"`` policy: abandon or finish the lateral motion, then brake to a standstill."""
    complete = batch.lateral_complete()
    moving_laterally = ((batch.mode == QLC) | (batch.mode == RETURN)) & ~complete
    return np.where(
        moving_laterally,
        RETURN,
        np.where((batch.mode == QLC) | (batch.mode == RETURN), CRUISE, BRAKING),
    ).astype(np.int64)


def complete_modes(batch: EgoBatch) -> np.ndarray:
    """The ``"complete"`` policy: finish a QLC in progress, recover, then brake; else as ``"stop"``."""
    changing = (batch.mode == QLC) & ~batch.lateral_complete()
    return np.where(changing, QLC, stop_modes(batch)).astype(np.int64)


class WorstCaseDriver:
    """Executes the modes of ego hypotheses on the grid as the env's low level would, the vehicles
    ahead at their worst.

    :param worst: the vehicles' bounds; ``p``: model parameters; ``ending``: the env's low level
    """

    def __init__(self, worst: WorstCase, p: ModelParameters, ending: Ending) -> None:
        self.worst, self.p, self.ending = worst, p, ending

    def acceleration(self, batch: EgoBatch, k: int, window: np.ndarray, v_goal: np.ndarray) -> np.ndarray:
        """The acceleration each hypothesis applies at grid index k [m/s²], ``(B,)``."""
        e, worst = self.ending, self.worst
        acc = self.p.acceleration[batch.mode].copy()
        braking = (batch.mode == BRAKING) & ~window
        if braking.any():
            gap, speed = worst.leader(k, batch.x, batch.lane == 0, batch.lane == 1)
            acc = np.where(braking, braking_acceleration(batch.v, gap, speed, e.de, e.emergency), acc)
        if window.any():
            gap, speed = worst.leader(
                k, batch.x, np.zeros(len(batch), dtype=bool), np.ones(len(batch), dtype=bool)
            )
            follow = idm_acceleration(
                np.maximum(batch.v, 0.0),
                np.maximum(v_goal, 1e-3),
                gap,
                speed,
                IDM_MAX_ACCELERATION,
                IDM_DENOMINATOR,
                -e.emergency,
            )
            acc = np.where(window, follow, acc)
        if e.emergency_braking:
            lat = batch.lat()
            half, line = 0.5 * self.p.vehicle_width, 0.5 * self.p.lane_width
            gap, speed = worst.leader(k, batch.x, lat - half < line, lat + half > line)
            acc = emergency_acceleration(acc, batch.v, gap, speed, self.p.dt, e.emergency)
        return acc

    def step(
        self, batch: EgoBatch, k: int, moving: np.ndarray, window: np.ndarray, v_goal: np.ndarray
    ) -> None:
        """One T_l step from grid index k of the hypotheses that are ``moving``."""
        x1, v1, _ = longitudinal_step(
            batch.x, batch.v, self.acceleration(batch, k, window, v_goal), self.p.dt
        )
        batch.x, batch.v = np.where(moving, x1, batch.x), np.where(moving, v1, batch.v)
        lateral = batch.m_active & moving
        if lateral.any():
            batch.m_elapsed = np.where(
                lateral, np.round(batch.m_elapsed + self.p.dt, ELAPSED_DECIMALS), batch.m_elapsed
            )

    def period(self, batch: EgoBatch, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """One decision period of the current modes from grid index k0: x and lat per step, ``(n, B)``."""
        n, b = self.p.substeps, len(batch)
        xs, lats = np.empty((n, b)), np.empty((n, b))
        still, window = np.ones(b, dtype=bool), np.zeros(b, dtype=bool)
        for step in range(n):
            self.step(batch, k0 + step, still, window, batch.v)
            xs[step], lats[step] = batch.x, batch.lat()
        batch.settle(self.p)
        return xs, lats

    def fallback(self, batch: EgoBatch, k0: int, policy: str) -> Run:
        """Run ``policy`` from a decision instant (grid index ``k0``) to its end; consumes the batch.

        It ends at rest (stopped in a lane after Braking), at the end of the post-goal window, at
        the goal under ``"terminate"``, or at the end of the grid.
        """
        choose = stop_modes if policy == "stop" else complete_modes
        n, b = self.p.substeps, len(batch)
        horizon = self.worst.steps - k0
        xs, lats = np.empty((horizon, b)), np.empty((horizon, b))
        active = np.zeros((horizon, b), dtype=bool)
        done, rest = np.zeros(b, dtype=bool), np.zeros(b, dtype=bool)
        window_left = np.full(b, -1, dtype=np.int64)  # post-goal steps left (-1: not in the window)
        v_goal, modes = np.zeros(b), []
        for step in range(horizon):
            if step % n == 0:
                modes.append(self._decide(batch, choose, done, window_left, v_goal))
            window = window_left > 0
            self.step(batch, k0 + step, ~done & ~rest, window, v_goal)
            xs[step], lats[step], active[step] = batch.x, batch.lat(), ~done
            window_left = np.where(window, window_left - 1, window_left)
            done |= window_left == 0
            rest |= (batch.mode == BRAKING) & (batch.v <= 0.0) & ~batch.m_active & ~done
            if (done | rest).all():
                xs, lats, active = xs[: step + 1], lats[: step + 1], active[: step + 1]
                break
        batch.settle(self.p)
        return Run(xs, lats, active, rest, batch.x.copy(), batch.lane.copy(), np.array(modes))

    def _decide(self, batch: EgoBatch, choose, done, window_left, v_goal) -> np.ndarray:
        """A decision instant: the goal hands over (or ends the episode), else the policy chooses."""
        p, ending = self.p, self.ending
        batch.settle(p)
        goal = (batch.mode == CRUISE) & batch.at_target(p) & (window_left < 0) & ~done
        if goal.any():
            if ending.after_goal == "idm":
                window_left[goal] = int(round(ending.window / p.dt))
                v_goal[goal] = batch.v[goal]
            elif ending.after_goal == "terminate":
                done[goal] = True
        choice = np.where((window_left >= 0) | done, batch.mode, choose(batch))
        batch.switch(choice, p)
        return choice
