"""The baseline policy of ``hmdp-mpc-safe``: begin a lane change only into a gap that survives the
worst case, brake to drop back behind one that does not, stop in time behind the obstacle.

The paper's baseline (Zhang's rule with the minimum safety spacing) accepts gaps that the fail-safe
check then rejects, so its cost-to-go J̄ would promise a goal the planner can never take. This one
uses the same :class:`~agents.planning.safety.SafetyAssumptions`, in closed form around the
nominal prediction of the vehicles at the instant of the rollout (the planner will look again
then): the lane change, driven at constant speed, must keep the margin to the worst case of the
target-lane vehicle ahead (braking harder than it does now by the surprise bound) and of the one
behind (accelerating harder until it reacts, then braking). Batched over hypotheses like
:func:`agents.planning.rule_based.baseline_modes`.
"""

from __future__ import annotations

import numpy as np

from agents.planning.abstract_model import (
    ALLOWED,
    BRAKING,
    CRUISE,
    QLC,
    RETURN,
    EgoBatch,
    ModelParameters,
)
from agents.planning.fallback import Ending
from agents.planning.prediction import OthersPrediction
from agents.planning.rule_based import _Q, _S, _nearest
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.braking import STOP_MARGIN
from hmdp_gym.constants import MAX_SPEED


def _travel(v0, a, tau):
    """Distance [m] and speed [m/s] after ``tau`` at acceleration ``a``, speed kept in [0, MAX_SPEED]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t = np.minimum(tau, np.maximum(limit, 0.0))
    v1 = v0 + a * t
    return v0 * t + 0.5 * a * t * t + v1 * (tau - t), v1


class GapAcceptance:
    """Whether beginning a QLC now from the right lane survives the worst case, batched.

    :param p: model parameters; ``s``: the safety assumptions; ``ending``: what follows the goal
    """

    def __init__(self, p: ModelParameters, s: SafetyAssumptions, ending: Ending) -> None:
        self.p, self.s, self.ending = p, s, ending
        periods = int(np.ceil(p.t_qlc / p.period - 1e-9))
        self.goal_time = (periods + 1) * p.period  # the QLC, then the Cruise period that is the goal [s]
        line = 0.5 * (p.lane_width - p.vehicle_width) - s.lateral_margin  # centre offset of entry [m]
        self.enter_time = float(np.interp(line / p.lane_width, _Q, _S)) * p.t_qlc  # body reaches the line [s]
        self.reaction = self.enter_time + s.reaction_time
        window = ending.window if ending.after_goal == "idm" else 0.0
        self.tau = p.dt * np.arange(int(np.ceil((self.goal_time + window) / p.dt)) + 1)[:, None]  # (T, 1)
        self.before_goal = self.tau[:, 0] <= self.goal_time + 1e-9
        self.delay = p.dt if ending.after_goal == "idm" else p.period  # braking starts this late [s]

    def front_clear(self, gap, v, v_j, a_j) -> np.ndarray:
        """``(B,)``: the ego, in a lane change at speed ``v``, stays clear of the worst case of the
        vehicle ahead (``gap`` [m] bumper, speed ``v_j``, sensed acceleration ``a_j``)."""
        s = self.s
        a_low = np.clip(a_j - s.surprise, -s.max_deceleration, s.max_acceleration)
        if self.ending.emergency_braking:  # the low level brakes as soon as the worst case needs it
            return self._stop_clear(gap - s.margin - v * self.p.dt, v, v_j, a_low)
        lead, _ = _travel(v_j, a_low, self.tau[self.before_goal])
        ok = np.all(gap + lead - v * self.tau[self.before_goal] >= s.margin, axis=0)
        if self.ending.after_goal == "terminate":
            return ok
        t = self.goal_time
        lead_t, v_lead = _travel(v_j, a_low, np.array([[t]]))
        room = gap + lead_t[0] - v * t - s.margin - v * self.delay
        return ok & self._stop_clear(room, v, v_lead[0], a_low)

    def _stop_clear(self, room, v, v_lead, a_low) -> np.ndarray:
        """The ego braking at the emergency limit stops (or matches speed) within ``room`` [m]."""
        braking = np.maximum(-a_low, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lead_stop = np.where(braking > 0.0, v_lead**2 / (2.0 * braking), np.inf)
        limit = 2.0 * abs(self.ending.emergency)
        ego_stop = v * v / limit
        chase = np.maximum(v - v_lead, 0.0) ** 2 / limit
        return room >= np.where(np.isfinite(lead_stop), ego_stop - lead_stop, chase)

    def rear_clear(self, gap, v, v_j, a_j) -> np.ndarray:
        s = self.s
        a_high = np.clip(a_j + s.surprise, -s.max_deceleration, s.max_acceleration)
        first = np.minimum(self.tau, self.reaction)
        d1, v1 = _travel(v_j, a_high, first)
        d2, _ = _travel(v1, np.minimum(a_high, -s.response_deceleration), self.tau - first)
        return np.all(gap + v * self.tau - (d1 + d2) >= s.margin, axis=0)

    def nominal_clear(self, gap, v, v_j, a_j, ahead: bool) -> np.ndarray:
        """``(B,)``: at constant speed ``v``, the lane change keeps the margin to the vehicle's
        nominal path (its sensed acceleration held) until the goal: no braking needed."""
        other, _ = _travel(v_j, a_j, self.tau[self.before_goal])
        ego = v * self.tau[self.before_goal]
        apart = gap + other - ego if ahead else gap + ego - other
        return np.all(apart >= self.s.margin, axis=0)

    def blockers(self, x, v, k, others: OthersPrediction) -> tuple[np.ndarray, np.ndarray]:
        """``(B,)`` each: the target-lane vehicle ahead, and the one behind, forbid a QLC begun now at
        the ego positions ``x`` and speeds ``v`` (grid index k): in the worst case or nominally."""
        left = others.lane_view(1)
        blocked = [np.zeros(len(x), dtype=bool), np.zeros(len(x), dtype=bool)]
        if not left.m:
            return blocked[0], blocked[1]
        for side, ahead in enumerate((True, False)):
            j, gap = _nearest(left, k, x, ahead=ahead)
            present = np.isfinite(gap)
            gap = np.where(present, gap, 0.0)  # bumper to bumper
            v_j, a_j = left.v_low[j, k], _pick(left.acceleration_at(k), j)
            worst = self.front_clear if ahead else self.rear_clear
            ok = worst(gap, v, v_j, a_j) & self.nominal_clear(gap, v, v_j, a_j, ahead)
            blocked[side] = present & ~ok
        return blocked[0], blocked[1]

    def accept(self, x, v, k, others: OthersPrediction) -> np.ndarray:
        """``(B,)``: a QLC begun now at the ego positions ``x`` and speeds ``v`` (grid index k) is safe."""
        front, rear = self.blockers(x, v, k, others)
        left = others.lane_view(1)
        alongside = np.zeros(len(x), dtype=bool)
        if left.m:
            alongside = np.logical_or.reduce(
                left.distance(k, x) - left.reach[:, None] <= self.s.margin, axis=0
            )
        return ~front & ~rear & ~alongside

    def must_brake(self, x, v, k, others: OthersPrediction) -> np.ndarray:
        """``(B,)``: after one more period at this speed, Braking at de could no longer stop the ego
        behind the worst case of the vehicle ahead in the right lane."""
        right = others.lane_view(0)
        if not right.m:
            return np.zeros(len(x), dtype=bool)
        j, gap = _nearest(right, k, x, ahead=True)
        present = np.isfinite(gap)
        gap = np.where(present, gap, np.inf)  # bumper to bumper
        v_j = right.v_low[j, k]
        a_low = np.clip(
            _pick(right.acceleration_at(k), j) - self.s.surprise,
            -self.s.max_deceleration,
            self.s.max_acceleration,
        )
        braking = np.maximum(-a_low, 1e-9)
        lead_stop = np.where(a_low < 0.0, v_j**2 / (2.0 * braking), np.inf)
        room = gap - self.s.margin - v * self.p.period + np.minimum(lead_stop, 1e6)
        return present & (v * v / (2.0 * abs(self.p.de)) > room)


def comfortable(ego: EgoBatch, k, others: OthersPrediction, p: ModelParameters) -> np.ndarray:
    """``(B,)``: an ego in the right lane can still stop at de behind the vehicle ahead there (its
    nominal path), keeping the Braking mode's margin: no emergency braking needed."""
    right = others.lane_view(0)
    if not right.m:
        return np.ones(len(ego), dtype=bool)
    j, gap = _nearest(right, k, ego.x, ahead=True)
    present = np.isfinite(gap) & (ego.lat() < 0.5 * p.lane_width)
    gap = np.where(present, gap, np.inf)  # bumper to bumper
    v_j = right.v_low[j, k]
    room = gap - STOP_MARGIN + v_j * v_j / (2.0 * abs(p.de))
    return ~present | (ego.v * ego.v / (2.0 * abs(p.de)) <= room)


def safe_baseline_modes(
    ego: EgoBatch, k, others: OthersPrediction, p: ModelParameters, gaps: GapAcceptance
) -> np.ndarray:
    """π̄ of ``hmdp-mpc-safe`` for each hypothesis at grid index k, ``(B,)``.

    A lane change under way is finished, a Return carried through (both recover once complete);
    in the right lane: Initiate into an accepted gap; else Wait (brake) if the obstacle ahead
    needs it or the target-lane vehicle ahead is what forbids the change (too close, or slower
    than the ego: braking drops back and matches its speed); else keep cruising.
    """
    mode = ego.mode
    ego.settle(p)
    at_target = ego.at_target(p)
    result = np.where(ego.lateral_complete(), CRUISE, mode)
    settled = ~at_target & ~ego.m_active & (ego.lane == 0)
    if np.count_nonzero(settled):
        rows = np.flatnonzero(settled)
        x, v = ego.x[rows], ego.v[rows]
        kk = k if np.ndim(k) == 0 else k[rows]
        front, rear = gaps.blockers(x, v, kk, others)
        initiate = gaps.accept(x, v, kk, others) & ALLOWED[mode[rows], QLC]
        brake = gaps.must_brake(x, v, kk, others) | front
        result[rows] = np.where(initiate, QLC, np.where(brake, BRAKING, CRUISE))
    result = np.where((mode == RETURN) & ~ego.lateral_complete(), RETURN, result)
    return np.where(at_target, CRUISE, result).astype(np.int64)


def _pick(table: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Row j of a per-vehicle value for each hypothesis: ``table`` ``(m,)`` or ``(m, B)``, j ``(B,)``."""
    return table[j] if table.ndim == 1 else table[j, np.arange(len(j))]
