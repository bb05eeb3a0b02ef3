"""The rule-based lane change of the paper's comparison (Zhang et al. 2022), with the minimum
safety spacing (MSS) of Jula, Kosmatopoulos & Ioannou (IEEE TVT 2000).

If the MSS to Og, Ob and Or hold for a lane change of duration t_qlc, Initiate and never reverse;
else Wait (brake) if the ego can stop d_safe behind Or; else Speed up. The same function,
:func:`rule_mode` (compiled, on one hypothesis row of :mod:`agents.planning.ego_kernels`), is the
HMDP-MPC planner's baseline policy π̄ in its rollouts.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from numba import njit

from agents.base import Agent
from agents.planning.abstract_model import ALLOWED, parameters_from_config
from agents.planning.ego_kernels import (
    ACCELERATION,
    BRAKING,
    CRUISE,
    D_SAFE,
    DE,
    LANE_WIDTH,
    MODE,
    QLC,
    RETURN,
    T_QLC,
    VEHICLE_WIDTH,
    V,
    X,
    at_target,
    complete,
    from_scene,
    lat,
    settle,
)
from agents.planning.prediction import OthersPrediction, nearest, within
from hmdp_gym.hmdp import Mode
from hmdp_gym.models import quintic
from hmdp_gym.observation import decode

_S = np.linspace(0.0, 1.0, 2001)
_Q = np.array([quintic(s) for s in _S.tolist()])  # the quintic sampled, inverted by interpolation


@njit(cache=True)
def mss(dv, da, t0, t1):
    """Minimum safety spacing: max over t in [t0, t1] of dv·t + da·t²/2, at least 0 [m]."""
    best = max(dv * t0 + 0.5 * da * (t0 * t0), dv * t1 + 0.5 * da * (t1 * t1))
    vertex = -dv / da if da < 0.0 else t0
    if vertex > t0 and vertex < t1:
        best = max(best, dv * vertex + 0.5 * da * (vertex * vertex))
    return max(best, 0.0)


@njit(cache=True)
def crossing_time(start_lat, c, q, s):
    """t_c: time into a QLC from ``start_lat`` when the ego's corner crosses the lane line [s]."""
    line = 0.5 * (c[LANE_WIDTH] - c[VEHICLE_WIDTH])
    span = max(c[LANE_WIDTH] - start_lat, 1e-9)
    fraction = min(max((line - start_lat) / span, 0.0), 1.0)
    duration = c[T_QLC] * span / c[LANE_WIDTH]
    return np.interp(fraction, q, s) * duration


@njit(cache=True)
def rule_mode(h, k, vehicles, c, transitions, respect_d_safe, policy):
    """The rule's mode for hypothesis row h at grid index k (settles h).

    ``respect_d_safe`` also waits while a target-lane vehicle is within d_safe (the HMDP's own
    QLC constraint), which the planner's baseline needs so that its rollouts stay feasible;
    ``policy``: :func:`rule_policy`.
    """
    _, _, v_low, v_high, a_low, a_high, lanes, _, _ = vehicles
    q, s = policy[0], policy[1]
    mode = int(h[MODE])
    y = lat(h, c[LANE_WIDTH])
    settle(h, c[LANE_WIDTH])
    target = at_target(h)
    result = CRUISE if complete(h) else mode
    if target or mode == QLC:
        return CRUISE if target else result
    x, v = h[X], h[V]
    duration = c[T_QLC] * max(c[LANE_WIDTH] - y, 0.0) / c[LANE_WIDTH]
    t_c = crossing_time(y, c, q, s)
    t_end = max(duration, t_c)
    ok = True
    j, gap = nearest(k, x, 1, True, vehicles)  # Og: the ego follows it over the change window
    if j >= 0:
        ok &= not np.isfinite(gap) or gap >= mss(v - v_low[j, k], -a_low[j], t_c, t_end)
        j, gap = nearest(k, x, 1, False, vehicles)  # Ob: follows the ego
        ok &= not np.isfinite(gap) or gap >= mss(v_high[j, k] - v, a_high[j], t_c, t_end)
    lead, gap_or, v_or, a_or = False, 0.0, 0.0, 0.0
    j, gap = nearest(k, x, 0, True, vehicles)  # Or: the ego follows it until its corner crosses
    if j >= 0:
        lead, gap_or, v_or, a_or = True, gap, v_low[j, k], a_low[j]
        ok &= not np.isfinite(gap) or gap >= mss(v - v_or, -a_or, 0.0, t_c)
    if respect_d_safe and within(k, x, 1, c[D_SAFE], vehicles):
        ok = False
    if ok and transitions[mode, QLC]:
        return QLC
    if mode == RETURN:
        return result
    return BRAKING if can_stop(v, lead, gap_or, v_or, a_or, c) else ACCELERATION


@njit(cache=True)
def can_stop(v, lead, gap_or, v_or, a_j, c):
    """The ego can brake to a stop d_safe behind Or (True if there is none)."""
    if not lead:
        return True
    de = c[DE]
    a_or = min(a_j, 0.0)
    t_stop = v / -de
    if a_or < 0.0:
        travel = min(v_or * t_stop + 0.5 * a_or * (t_stop * t_stop), (v_or * v_or) / max(-2.0 * a_or, 1e-9))
    else:
        travel = v_or * t_stop
    return gap_or + max(travel, 0.0) - (v * v) / (-2.0 * de) >= c[D_SAFE]


class RuleBasedAgent(Agent):
    """Zhang's rule with Jula's MSS, deciding from the observation.

    :param env: the env (static config only)
    :param t_qlc: lane-change duration the rule plans with [s] (default: the env's)
    :param d_safe: safety distance for the Wait rule [m] (default: the env's)
    """

    name = "rule-based"

    def __init__(self, env: gym.Env, t_qlc: float | None = None, d_safe: float | None = None) -> None:
        super().__init__(env)
        overrides = {key: value for key, value in (("t_qlc", t_qlc), ("d_safe", d_safe)) if value is not None}
        self.params = parameters_from_config(self.config, **overrides)
        self._scalars = self.params.scalars(goal_cost=0.0)
        self._policy = rule_policy()

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        scene = decode(self.checked(obs))
        ego = from_scene(scene, self.params)
        others = OthersPrediction(scene, self.params, steps=0).tables()
        mode = rule_mode(ego, 0, others, self._scalars, ALLOWED, False, self._policy)
        self.diagnostics = {"decision_time_s": time.perf_counter() - start, "mode": Mode(mode).label}
        return mode


def rule_policy() -> tuple:
    """What :func:`rule_mode` takes as ``policy``: (Q, S) and the three slots the gap acceptance
    fills (:meth:`agents.planning.gap_acceptance.GapAcceptance.kernel_policy`), unused here."""
    return _Q, _S, np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.bool_)
