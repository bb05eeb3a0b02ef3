"""The baseline policy of ``hmdp-mpc-safe``: begin a lane change only into a gap that survives the
worst case, brake to drop back behind one that does not, stop in time behind the obstacle.

The paper's baseline (Zhang's rule with the minimum safety spacing) accepts gaps that the fail-safe
check then rejects, so its cost-to-go J̄ would promise a goal the planner can never take. This one
uses the same :class:`~agents.planning.safety.SafetyAssumptions`, in closed form around the
nominal prediction of the vehicles at the instant of the rollout (the planner will look again
then): the lane change, driven at constant speed, must keep the margin to the worst case of the
target-lane vehicle ahead (braking harder than it does now by the surprise bound) and of the one
behind (accelerating harder until it reacts, then braking), and to their nominal paths.

:func:`gap_mode` is the policy on one hypothesis row (compiled, like
:func:`agents.planning.rule_based.rule_mode`); :class:`GapAcceptance` holds its constants.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.planning.abstract_model import ModelParameters
from agents.planning.ego_kernels import (
    ACTIVE,
    BRAKING,
    CRUISE,
    DE,
    DT,
    LANE,
    LANE_WIDTH,
    MODE,
    PERIOD,
    QLC,
    RETURN,
    V,
    X,
    at_target,
    complete,
    lat,
    settle,
)
from agents.planning.fallback import Ending
from agents.planning.prediction import nearest, within
from agents.planning.rule_based import _Q, _S
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.models import STOP_MARGIN

# Layout of the gap acceptance's ``g``: the SafetyAssumptions' surprise, max_deceleration,
# max_acceleration, reaction delay of a follower from the QLC's start (entry + reaction) [s],
# response_deceleration, margin; the ending's emergency limit [m/s²], emergency braking (0/1),
# terminate after the goal (0/1); the goal's time [s]; the braking delay [s]; how long the others'
# sensed acceleration is held [s].
SURPRISE, MAX_DEC, MAX_ACC, REACTION, RESPONSE, S_MARGIN = range(6)
EMERGENCY, EMERGENCY_BRAKING, TERMINATE, GOAL_TIME, DELAY, HOLD = range(6, 12)
MAX_SPEED_G = 12
GAP_CONSTANTS = 13  # len(g)


class GapAcceptance:
    """The constants of the gap acceptance for one model, assumptions and ending.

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

    def kernel_policy(self, hold: float) -> tuple:
        """This gap acceptance as :func:`gap_mode` takes it, the others' sensed acceleration held
        ``hold`` seconds: (Q, S, g, tau, before_goal)."""
        s, ending = self.s, self.ending
        g = np.zeros(GAP_CONSTANTS)
        g[SURPRISE], g[MAX_DEC], g[MAX_ACC] = s.surprise, s.max_deceleration, s.max_acceleration
        g[REACTION], g[RESPONSE], g[S_MARGIN] = self.reaction, s.response_deceleration, s.margin
        g[EMERGENCY], g[EMERGENCY_BRAKING] = ending.emergency, float(ending.emergency_braking)
        g[TERMINATE] = float(ending.after_goal == "terminate")
        g[GOAL_TIME], g[DELAY], g[HOLD], g[MAX_SPEED_G] = self.goal_time, self.delay, hold, MAX_SPEED
        return _Q, _S, g, np.ascontiguousarray(self.tau[:, 0]), np.ascontiguousarray(self.before_goal)


@njit(cache=True)
def comfortable(h, k, vehicles, c):
    """An ego (row h) in the right lane can still stop at de behind the vehicle ahead there (its
    nominal path at grid index k), keeping the Braking mode's margin: no emergency braking needed."""
    v_low = vehicles[2]
    j, gap = nearest(k, h[X], 0, True, vehicles)
    if j < 0 or not (np.isfinite(gap) and lat(h, c[LANE_WIDTH]) < 0.5 * c[LANE_WIDTH]):
        return True
    v_j = v_low[j, k]
    room = gap - STOP_MARGIN + v_j * v_j / (2.0 * abs(c[DE]))
    return h[V] * h[V] / (2.0 * abs(c[DE])) <= room


@njit(cache=True)
def travel(v0, a, tau, max_speed):
    """Distance [m] and speed [m/s] after ``tau`` at acceleration ``a``, speed kept in [0, MAX_SPEED]."""
    limit = v0 / -a if a < 0.0 else ((max_speed - v0) / a if a > 0.0 else np.inf)
    t = min(tau, max(limit, 0.0))
    v1 = v0 + a * t
    return v0 * t + 0.5 * a * t * t + v1 * (tau - t), v1


@njit(cache=True)
def stop_clear(room, v, v_lead, a_low, g):
    """The ego braking at the emergency limit stops (or matches speed) within ``room`` [m]."""
    braking = max(-a_low, 0.0)
    lead_stop = (v_lead * v_lead) / (2.0 * braking) if braking > 0.0 else np.inf
    limit = 2.0 * abs(g[EMERGENCY])
    if np.isfinite(lead_stop):
        return room >= v * v / limit - lead_stop
    chase = max(v - v_lead, 0.0)
    return room >= (chase * chase) / limit


@njit(cache=True)
def front_clear(gap, v, v_j, a_j, c, policy):
    """GapAcceptance.front_clear: clear of the worst case of the target-lane vehicle ahead."""
    g, tau, before_goal = policy[2], policy[3], policy[4]
    a_low = min(max(a_j - g[SURPRISE], -g[MAX_DEC]), g[MAX_ACC])
    if g[EMERGENCY_BRAKING] > 0.5:
        return stop_clear(gap - g[S_MARGIN] - v * c[DT], v, v_j, a_low, g)
    for i in range(len(tau)):
        if (
            before_goal[i]
            and not gap + travel(v_j, a_low, tau[i], g[MAX_SPEED_G])[0] - v * tau[i] >= g[S_MARGIN]
        ):
            return False
    if g[TERMINATE] > 0.5:
        return True
    t = g[GOAL_TIME]
    lead_t, v_lead = travel(v_j, a_low, t, g[MAX_SPEED_G])
    room = gap + lead_t - v * t - g[S_MARGIN] - v * g[DELAY]
    return stop_clear(room, v, v_lead, a_low, g)


@njit(cache=True)
def rear_clear(gap, v, v_j, a_j, policy):
    """GapAcceptance.rear_clear: clear of the follower accelerating until it reacts, then braking."""
    g, tau = policy[2], policy[3]
    a_high = min(max(a_j + g[SURPRISE], -g[MAX_DEC]), g[MAX_ACC])
    for i in range(len(tau)):
        first = min(tau[i], g[REACTION])
        d1, v1 = travel(v_j, a_high, first, g[MAX_SPEED_G])
        d2, _ = travel(v1, min(a_high, -g[RESPONSE]), tau[i] - first, g[MAX_SPEED_G])
        if not gap + v * tau[i] - (d1 + d2) >= g[S_MARGIN]:
            return False
    return True


@njit(cache=True)
def nominal_clear(gap, v, v_j, a_j, ahead, policy):
    """GapAcceptance.nominal_clear: the margin kept to the vehicle's nominal path until the goal."""
    g, tau, before_goal = policy[2], policy[3], policy[4]
    for i in range(len(tau)):
        if before_goal[i]:
            other = travel(v_j, a_j, tau[i], g[MAX_SPEED_G])[0]
            ego = v * tau[i]
            apart = gap + other - ego if ahead else gap + ego - other
            if not apart >= g[S_MARGIN]:
                return False
    return True


@njit(cache=True)
def held_acceleration(k, j, a_low, c, g):
    """Vehicle j's sensed acceleration while the prediction holds it, then 0 [m/s²]."""
    return a_low[j] if k * c[DT] < g[HOLD] - 1e-9 else 0.0


@njit(cache=True)
def blocked(k, x, v, ahead, vehicles, c, policy):
    """GapAcceptance.blockers, one side: the target-lane vehicle ahead (or behind) forbids a QLC."""
    _, _, v_low, _, a_low, _, _, _, _ = vehicles
    j, gap = nearest(k, x, 1, ahead, vehicles)
    if j < 0 or not np.isfinite(gap):
        return False
    v_j, a_j = v_low[j, k], held_acceleration(k, j, a_low, c, policy[2])
    worst = front_clear(gap, v, v_j, a_j, c, policy) if ahead else rear_clear(gap, v, v_j, a_j, policy)
    return not (worst and nominal_clear(gap, v, v_j, a_j, ahead, policy))


@njit(cache=True)
def must_brake(k, x, v, vehicles, c, policy):
    """GapAcceptance.must_brake: after one more period at this speed, Braking at de could no
    longer stop behind the worst case of the vehicle ahead in the right lane."""
    _, _, v_low, _, a_low, _, _, _, _ = vehicles
    g = policy[2]
    j, gap = nearest(k, x, 0, True, vehicles)
    if j < 0 or not np.isfinite(gap):
        return False
    v_j = v_low[j, k]
    a = min(max(held_acceleration(k, j, a_low, c, g) - g[SURPRISE], -g[MAX_DEC]), g[MAX_ACC])
    braking = max(-a, 1e-9)
    lead_stop = (v_j * v_j) / (2.0 * braking) if a < 0.0 else np.inf
    room = gap - g[S_MARGIN] - v * c[PERIOD] + min(lead_stop, 1e6)
    return v * v / (2.0 * abs(c[DE])) > room


@njit(cache=True)
def gap_mode(h, k, vehicles, c, transitions, policy):
    """π̄ of ``hmdp-mpc-safe`` (gap_acceptance.safe_baseline_modes) for row h at grid index k."""
    g = policy[2]
    mode = int(h[MODE])
    settle(h, c[LANE_WIDTH])
    target = at_target(h)
    result = CRUISE if complete(h) else mode
    if not target and h[ACTIVE] < 0.5 and h[LANE] == 0.0:
        x, v = h[X], h[V]
        front = blocked(k, x, v, True, vehicles, c, policy)
        rear = blocked(k, x, v, False, vehicles, c, policy)
        alongside = within(k, x, 1, g[S_MARGIN], vehicles)
        if not front and not rear and not alongside and transitions[mode, QLC]:
            result = QLC
        elif front or must_brake(k, x, v, vehicles, c, policy):
            result = BRAKING
        else:
            result = CRUISE
    if mode == RETURN and not complete(h):
        result = RETURN
    return CRUISE if target else result
