"""The baseline policy of ``hmdp-mpc-safe``: begin a lane change only into a gap that survives the
worst case, brake to drop back behind one that does not, stop in time behind the obstacle.

The paper's baseline (Zhang's rule with the minimum safety spacing) accepts gaps that the fail-safe
check then rejects, so its cost-to-go J̄ would promise a goal the planner can never take. This one
uses the same :class:`~agents.planning.safety.SafetyAssumptions`, in closed form around the
nominal prediction of the vehicles at the instant of the rollout (the planner will look again
then): the lane change, driven at constant speed, must keep the margin to the worst case of the
target-lane vehicle ahead (braking harder than it does now by the surprise bound) and of the one
behind (accelerating harder by the acceleration surprise until it reacts, then braking), and to
their nominal paths.

:func:`gap_mode` is the policy on one hypothesis (compiled, like
:func:`agents.planning.rule_based.rule_mode`); :class:`GapAcceptance` derives its constants, and
:class:`GapAcceptancePolicy` holds them as the kernels take them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from agents.planning.abstract_model import ModelParameters
from agents.planning.ego_kernels import at_target, complete, lat, settle
from agents.planning.fallback import Ending
from agents.planning.prediction import nearest, within
from agents.planning.rule_based import QUINTIC_FRACTION, QUINTIC_PROGRESS
from agents.planning.safety import SafetyAssumptions, rise_bound
from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.hmdp import Mode
from hmdp_gym.models import STOP_MARGIN


class GapAcceptancePolicy(NamedTuple):
    """The gap acceptance as :func:`gap_mode` takes it (:meth:`GapAcceptance.kernel_policy`)."""

    surprise: float
    """:class:`~agents.planning.safety.SafetyAssumptions`' surprise [m/s²]."""
    acceleration_surprise: float
    """... acceleration_surprise [m/s²]."""
    max_deceleration: float
    """... max_deceleration [m/s²]."""
    max_acceleration: float
    """... max_acceleration [m/s²]."""
    reaction: float
    """Reaction delay of a follower from the QLC's start (its entry, then its reaction) [s]."""
    response_deceleration: float
    """... response_deceleration [m/s²]."""
    margin: float
    """... margin [m]."""
    emergency_deceleration: float
    """The ego's emergency limit [m/s²] (< 0)."""
    emergency_braking: bool
    """Every mode may brake in an emergency."""
    terminate: bool
    """The episode ends at the goal."""
    goal_time: float
    """When the goal is reached after a QLC begins [s]."""
    delay: float
    """How late the ego's braking starts [s]."""
    hold: float
    """How long the others' sensed acceleration is held [s]."""
    max_speed: float
    """Highest speed of any vehicle [m/s]."""
    tau: np.ndarray
    """The instants checked after the QLC's start [s] ``(T,)``."""
    before_goal: np.ndarray
    """Which of them come before the goal ``(T,)`` bool."""


class GapAcceptance:
    """The constants of the gap acceptance for one model, assumptions and ending.

    :param p: model parameters; ``s``: the safety assumptions; ``ending``: what follows the goal
    """

    def __init__(self, p: ModelParameters, s: SafetyAssumptions, ending: Ending) -> None:
        self.p, self.s, self.ending = p, s, ending
        periods = int(np.ceil(p.t_qlc / p.period - 1e-9))
        self.goal_time = (periods + 1) * p.period  # the QLC, then the Cruise period that is the goal [s]
        line = 0.5 * (p.lane_width - p.vehicle_width) - s.lateral_margin  # centre offset of entry [m]
        progress = np.interp(line / p.lane_width, QUINTIC_FRACTION, QUINTIC_PROGRESS)
        self.enter_time = float(progress) * p.t_qlc  # body reaches the line [s]
        self.reaction = self.enter_time + s.reaction_time
        window = ending.window if ending.after_goal == "idm" else 0.0
        self.tau = p.dt * np.arange(int(np.ceil((self.goal_time + window) / p.dt)) + 1)[:, None]  # (T, 1)
        self.before_goal = self.tau[:, 0] <= self.goal_time + 1e-9
        self.delay = p.dt if ending.after_goal == "idm" else p.period  # braking starts this late [s]

    def kernel_policy(self, hold: float) -> GapAcceptancePolicy:
        """This gap acceptance as :func:`gap_mode` takes it, the others' sensed acceleration held
        ``hold`` seconds."""
        s, ending = self.s, self.ending
        return GapAcceptancePolicy(
            surprise=float(s.surprise),
            acceleration_surprise=float(s.acceleration_surprise),
            max_deceleration=float(s.max_deceleration),
            max_acceleration=float(s.max_acceleration),
            reaction=float(self.reaction),
            response_deceleration=float(s.response_deceleration),
            margin=float(s.margin),
            emergency_deceleration=float(ending.emergency),
            emergency_braking=bool(ending.emergency_braking),
            terminate=ending.after_goal == "terminate",
            goal_time=float(self.goal_time),
            delay=float(self.delay),
            hold=float(hold),
            max_speed=MAX_SPEED,
            tau=np.ascontiguousarray(self.tau[:, 0]),
            before_goal=np.ascontiguousarray(self.before_goal),
        )


@njit(cache=True)
def comfortable(h, k, others, model):
    """An ego (hypothesis h) in the right lane can still stop at de behind the vehicle ahead there
    (its nominal path at grid index k), keeping the Braking mode's margin: no emergency braking
    needed."""
    j, gap = nearest(k, h.x, 0, True, others)
    if j < 0 or not (np.isfinite(gap) and lat(h, model.lane_width) < 0.5 * model.lane_width):
        return True
    v_j = others.low_speed[j, k]
    room = gap - STOP_MARGIN + v_j * v_j / (2.0 * abs(model.de))
    return h.speed * h.speed / (2.0 * abs(model.de)) <= room


@njit(cache=True)
def travel(v0, a, tau, max_speed):
    """Distance [m] and speed [m/s] after ``tau`` [s] at acceleration ``a`` [m/s²], speed kept in
    [0, ``max_speed``]."""
    limit = v0 / -a if a < 0.0 else ((max_speed - v0) / a if a > 0.0 else np.inf)
    t = min(tau, max(limit, 0.0))
    v1 = v0 + a * t
    return v0 * t + 0.5 * a * t * t + v1 * (tau - t), v1


@njit(cache=True)
def stop_clear(room, v, v_lead, a_low, policy):
    """The ego braking at the emergency limit stops (or matches speed) within ``room`` [m]."""
    braking = max(-a_low, 0.0)
    lead_stop = (v_lead * v_lead) / (2.0 * braking) if braking > 0.0 else np.inf
    limit = 2.0 * abs(policy.emergency_deceleration)
    if np.isfinite(lead_stop):
        return room >= v * v / limit - lead_stop
    chase = max(v - v_lead, 0.0)
    return room >= (chase * chase) / limit


@njit(cache=True)
def bounded(a, policy):
    """An acceleration [m/s²] kept within the assumptions' limits."""
    return min(max(a, -policy.max_deceleration), policy.max_acceleration)


@njit(cache=True)
def front_clear(gap, v, v_j, a_j, model, policy):
    """Clear of the worst case of the target-lane vehicle ahead (gap [m], speed [m/s],
    acceleration [m/s²]) for an ego at speed v."""
    tau, before_goal, margin, top = policy.tau, policy.before_goal, policy.margin, policy.max_speed
    a_low = bounded(a_j - policy.surprise, policy)
    if policy.emergency_braking:
        return stop_clear(gap - margin - v * model.dt, v, v_j, a_low, policy)
    for i in range(len(tau)):
        if before_goal[i] and not gap + travel(v_j, a_low, tau[i], top)[0] - v * tau[i] >= margin:
            return False
    if policy.terminate:
        return True
    t = policy.goal_time
    lead_t, v_lead = travel(v_j, a_low, t, top)
    room = gap + lead_t - v * t - margin - v * policy.delay
    return stop_clear(room, v, v_lead, a_low, policy)


@njit(cache=True)
def rear_clear(gap, v, v_j, a_j, policy):
    """Clear of the follower accelerating until it reacts, then braking."""
    tau, top = policy.tau, policy.max_speed
    a_high = bounded(rise_bound(a_j, policy.surprise, policy.acceleration_surprise), policy)
    for i in range(len(tau)):
        first = min(tau[i], policy.reaction)
        d1, v1 = travel(v_j, a_high, first, top)
        d2, _ = travel(v1, min(a_high, -policy.response_deceleration), tau[i] - first, top)
        if not gap + v * tau[i] - (d1 + d2) >= policy.margin:
            return False
    return True


@njit(cache=True)
def nominal_clear(gap, v, v_j, a_j, ahead, policy):
    """The margin kept to the vehicle's nominal path until the goal."""
    tau, before_goal = policy.tau, policy.before_goal
    for i in range(len(tau)):
        if before_goal[i]:
            other = travel(v_j, a_j, tau[i], policy.max_speed)[0]
            ego = v * tau[i]
            apart = gap + other - ego if ahead else gap + ego - other
            if not apart >= policy.margin:
                return False
    return True


@njit(cache=True)
def held_acceleration(k, j, others, model, policy):
    """Vehicle j's sensed acceleration while the prediction holds it, then 0 [m/s²]."""
    return others.low_acceleration[j] if k * model.dt < policy.hold - 1e-9 else 0.0


@njit(cache=True)
def blocked(k, x, v, ahead, others, model, policy):
    """One side of the gap: the target-lane vehicle ahead (or behind) forbids a QLC."""
    j, gap = nearest(k, x, 1, ahead, others)
    if j < 0 or not np.isfinite(gap):
        return False
    v_j, a_j = others.low_speed[j, k], held_acceleration(k, j, others, model, policy)
    if ahead:
        worst = front_clear(gap, v, v_j, a_j, model, policy)
    else:
        worst = rear_clear(gap, v, v_j, a_j, policy)
    return not (worst and nominal_clear(gap, v, v_j, a_j, ahead, policy))


@njit(cache=True)
def must_brake(k, x, v, others, model, policy):
    """After one more period at this speed, Braking at de could no longer stop behind the worst
    case of the vehicle ahead in the right lane."""
    j, gap = nearest(k, x, 0, True, others)
    if j < 0 or not np.isfinite(gap):
        return False
    v_j = others.low_speed[j, k]
    a = bounded(held_acceleration(k, j, others, model, policy) - policy.surprise, policy)
    braking = max(-a, 1e-9)
    lead_stop = (v_j * v_j) / (2.0 * braking) if a < 0.0 else np.inf
    room = gap - policy.margin - v * model.period + min(lead_stop, 1e6)
    return v * v / (2.0 * abs(model.de)) > room


@njit(cache=True, inline="always")
def gap_mode(h, k, others, model, policy):
    """π̄ of ``hmdp-mpc-safe`` for hypothesis h at grid index k (settles h).

    :param others: :class:`agents.planning.prediction.PredictionTables`
    :param model: :class:`agents.planning.abstract_model.SearchModel`
    :param policy: :class:`GapAcceptancePolicy`
    """
    mode = h.mode
    settle(h, model.lane_width)
    target = at_target(h)
    result = Mode.CRUISE if complete(h) else mode
    if not target and not h.manoeuvring and h.lane == 0:
        x, v = h.x, h.speed
        front = blocked(k, x, v, True, others, model, policy)
        rear = blocked(k, x, v, False, others, model, policy)
        alongside = within(k, x, 1, policy.margin, others)
        if not front and not rear and not alongside and model.transitions[mode, Mode.QLC]:
            result = Mode.QLC
        elif front or must_brake(k, x, v, others, model, policy):
            result = Mode.BRAKING
        else:
            result = Mode.CRUISE
    if mode == Mode.RETURN and not complete(h):
        result = Mode.RETURN
    return Mode.CRUISE if target else result
